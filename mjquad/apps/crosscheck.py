"""Analytic models vs MuJoCo: python scripts/crosscheck.py [--json FILE] [--model FILE.xml] [--verbose].

Prints one row per case (max error and tolerance with their units, pass, or skipped with the reason when the
case does not apply to the airframe), the size of what the controllers neglect (products of inertia) and a
summary line with the passed / failed / skipped counts. Exit code 0 when every case run passes, 1 when any
fails, 2 on bad input (missing or invalid MJCF, unwritable --json:
checked before the cases run), 3 when --json cannot be written after all, 130 on SIGINT, 143 on SIGTERM.
The cases and their tolerances are in mjquad.verify.crosscheck.
"""
from __future__ import annotations

import argparse
import sys

from mjquad.apps.cli import ArgumentParser, path_arg, run_command
from mjquad.factory import check_model_path
from mjquad.io import check_writable_file, write_json_atomic
from mjquad.verify import crosscheck


def _parser() -> argparse.ArgumentParser:
    ap = ArgumentParser(
        prog="crosscheck.py",
        description="Cross-check the analytic quadcopter models (MODEL_AND_CONTROL.md §2.3, §2.4) against "
                    "MuJoCo: the §8 reference accelerations, gyroscopic cases, tilted hovers, the mixer and "
                    "rotor wrench, the motor lag, and 1 s open-loop trajectories.")
    ap.add_argument("--json", metavar="FILE", type=path_arg,
                    help='also write {"cases": [{"name", "max_error", "tolerance", "unit", "passed", "detail", '
                         '"skipped", "status"}], "summary": {"passed", "failed", "skipped"}, "neglected": {...}} '
                         "to FILE (atomically)")
    ap.add_argument("--model", metavar="FILE.xml", type=path_arg, default=None,
                    help="vehicle MJCF (default: assets/quadrotor.xml)")
    ap.add_argument("--verbose", action="store_true", help="print each case's detail and tolerance rationale")
    return ap


def main(argv: list[str] | None = None) -> int:
    """crosscheck.py: exit 0 all pass, 1 a case failed, 2 bad input, 3 --json not written, 130/143 signals."""
    return run_command("crosscheck.py", lambda: _main(argv))


def _main(argv) -> int:
    args = _parser().parse_args(argv)
    out = None if args.json is None else check_writable_file(args.json, "--json", folder_must_exist=True)
    model = None if args.model is None else check_model_path(args.model)
    results = crosscheck.run_all(model)
    neglected = crosscheck.neglected_inertia(model)
    print(crosscheck.format_table(results, verbose=args.verbose))
    print(crosscheck.format_neglected(neglected))
    if out is not None:
        write_json_atomic(out, crosscheck.to_json(results, neglected))
    print(crosscheck.summary(results))
    n = crosscheck.counts(results)
    if n["failed"] == 0 and n["passed"] > 0:
        return 0
    print(f"crosscheck.py: {n['failed']} case(s) failed, {n['passed']} passed (the table above says which)",
          file=sys.stderr)
    return 1
