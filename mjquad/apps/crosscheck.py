"""Analytic models vs MuJoCo: python scripts/crosscheck.py [--json FILE] [--model FILE.xml] [--verbose].

Prints one row per case (max error and tolerance with their units, pass) and a summary line. Exit code 0
when every case passes, 1 when any fails, 2 on bad input (missing or invalid MJCF, unwritable --json).
The cases and their tolerances are in mjquad.verify.crosscheck.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mjquad.apps.cli import ArgumentParser
from mjquad.errors import InputError
from mjquad.io import write_json_atomic
from mjquad.verify import crosscheck


def _parser() -> argparse.ArgumentParser:
    ap = ArgumentParser(
        prog="crosscheck.py",
        description="Cross-check the analytic quadcopter models (MODEL_AND_CONTROL.md §2.3, §2.4) against "
                    "MuJoCo: the §8 reference accelerations, gyroscopic cases, tilted hovers, the mixer and "
                    "rotor wrench, the motor lag, and 1 s open-loop trajectories.")
    ap.add_argument("--json", metavar="FILE", type=Path,
                    help='also write {"cases": [{"name", "max_error", "tolerance", "unit", "passed", "detail"}]} '
                         "to FILE (atomically)")
    ap.add_argument("--model", metavar="FILE.xml", type=Path, default=None,
                    help="vehicle MJCF (default: assets/quadrotor.xml)")
    ap.add_argument("--verbose", action="store_true", help="print each case's detail and tolerance rationale")
    return ap


def _check_output(path: Path) -> None:
    if path.is_dir():
        raise InputError(f"--json {path}: is a directory (expected a file name)")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"--json {path}: directory '{parent}' does not exist")


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.json is not None:
            _check_output(args.json)
        results = crosscheck.run_all(args.model)
    except InputError as exc:
        print(f"crosscheck.py: error: {exc}", file=sys.stderr)
        return 2
    print(crosscheck.format_table(results, verbose=args.verbose))
    if args.json is not None:
        write_json_atomic(args.json, crosscheck.to_json(results))
    n_pass = sum(r.passed for r in results)
    w = crosscheck.worst(results)
    print(f"{n_pass}/{len(results)} cases passed; worst error/tolerance {crosscheck.ratio(w):.3g} "
          f"({w.name}: {w.max_error:.3e} {w.unit} against {w.tolerance:.3e} {w.unit})")
    return 0 if n_pass == len(results) else 1


