"""The closed loop on the Crazyflie-class test airframe (not an identified model: its motors' thrust from the
firmware's own motor model, so ``validate``, which needs a real vehicle's thrust map, does not take it):
``mjquad.sim2real.blocks.closed_loop_block`` with the release's power constants and the default start, and
the simulated and logged PWM medians of the cf-pid flights.

    .venv/bin/python docs/tools/test_airframe_closed_loop.py --flights FOLDER... --out docs/results/closed_loop/test_airframe.json
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

MODEL = "tests/airframes/crazyflie.xml"


def main(argv=None) -> int:
    from mjquad.flightdata import find_flights, load_nanobench
    from mjquad.io import provenance
    from mjquad.sim2real.blocks import closed_loop_block
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--flights", nargs="+", required=True)
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    flights = [load_nanobench(f) for f in find_flights(a.flights)]
    block, _ = closed_loop_block(flights, MODEL, power="release")
    pid = [e for e in block["flights"].values() if e["controller"] == "cf-pid"]
    block["cf_pid_pwm_median_sim"] = float(np.median([e["pwm_mean_sim"] for e in pid]))
    block["cf_pid_pwm_median_real"] = float(np.median([e["pwm_mean_real"] for e in pid]))
    out = {"closed_loop": block,
           "provenance": provenance(model=MODEL, command="docs/tools/test_airframe_closed_loop.py "
                                    + " ".join(argv if argv is not None else sys.argv[1:]))}
    Path(a.out).write_text(json.dumps(out, indent=1) + "\n")
    for key, row in block["types"].items():
        m = row["model"]
        print(f"{key}: ratio median {m['ratio_median']:.2f} ({m['ratio_min']:.2f}-{m['ratio_max']:.2f}), "
              f"failed {m['failed']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
