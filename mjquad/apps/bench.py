"""The bench command (scripts/bench.py): performance figures as ratios measured in one run."""
from __future__ import annotations

import sys

from mjquad import bench
from mjquad.apps.cli import ArgumentParser
from mjquad.io import write_json_atomic


def main(argv=None) -> int:
    p = ArgumentParser(prog="bench.py", description="Performance figures as ratios measured in one run.")
    p.add_argument("--json", help="write the figures to this JSON file")
    p.add_argument("--quick", action="store_true", help="fewer repeats, shorter runs")
    p.add_argument("--only", help="comma-separated sections (closed_loop,fuzzy,ga,render)")
    a = p.parse_args(argv)
    sections = bench.SECTIONS
    only = sections if not a.only else {k: sections[k] for k in a.only.split(",") if k in sections}
    if a.only and len(only) != len(a.only.split(",")):
        print(f"bench.py: error: --only takes sections from {', '.join(sections)}", file=sys.stderr)
        return 2
    result = {"environment": bench.environment()}
    for name, fn in only.items():
        print(f"[{name}] ...", flush=True)
        result[name] = fn(quick=a.quick)
        for k, v in result[name].items():
            print(f"  {name}.{k} = {v:.4g}" if isinstance(v, float) else f"  {name}.{k} = {v}")
    if a.json:
        write_json_atomic(a.json, result)
    return 0
