"""The Mellinger flights' closed loop given the logged positions alone and given the stream's velocity and
acceleration (``mjquad.sim2real.closed_loop(feedforward=...)``), on the identified model and on the test
airframe, with the release's power constants: per model and choice the tracking-error RMS of the
simulation and of the real flights (range and median per trajectory type), the ratios' range, and the lag
(s) by which the real and the simulated paths trail the setpoints in x and y (the best shift, up to 1 s).

    .venv/bin/python docs/tools/mellinger_setpoints.py --flights FOLDER... --out docs/results/closed_loop/mellinger_setpoints.json
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

MODELS = {"identified": "assets/crazyflie21.xml", "test_airframe": "tests/airframes/crazyflie.xml"}


def trailing(t, pos, setpoint, lags=np.arange(0, 101) * 0.01) -> float:
    """The lag (s) by which ``pos`` (K, 3) best follows ``setpoint`` (K, 3) in x and y."""
    ok = np.isfinite(pos).all(axis=1)
    t, pos, setpoint = t[ok], pos[ok], setpoint[ok]
    dt = float(np.median(np.diff(t)))

    def err(lag):
        k = int(round(lag / dt))
        return float(np.mean((pos[k:, :2] - setpoint[:len(pos) - k, :2]) ** 2))
    return float(min(lags, key=err))


def main(argv=None) -> int:
    from mjquad.flightdata import find_flights, load_nanobench
    from mjquad.sim2real import closed_loop
    from mjquad.sim2real.blocks import trajectory_type
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--flights", nargs="+", required=True)
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    flights = [load_nanobench(f) for f in find_flights(a.flights)]
    flights = [f for f in flights if f.segments and f.controller != "pid"]
    out: dict = {"flights": [f.name for f in flights], "command": "docs/tools/mellinger_setpoints.py "
                 + " ".join(argv or __import__("sys").argv[1:])}
    for key, model in MODELS.items():
        for choice, ff in (("positions", False), ("feedforward", True)):
            res = closed_loop(flights, model, feedforward=ff)
            rows = [{"name": r.name, "type": trajectory_type(f), "status": r.status,
                     "sim_m": r.tracking_rms_sim_m, "real_m": r.tracking_rms_real_m, "ratio": r.ratio,
                     "lag_real_s": trailing(r.t, r.real_pos, r.setpoint),
                     "lag_sim_s": trailing(r.t, r.sim_pos, r.setpoint)} for f, r in zip(flights, res)]
            col = lambda k, rs=rows: [x[k] for x in rs]  # noqa: E731
            by_type = {t: {"flights": len(rs), "sim_median_m": float(np.median(col("sim_m", rs))),
                           "real_median_m": float(np.median(col("real_m", rs)))}
                       for t in sorted({x["type"] for x in rows}) for rs in [[x for x in rows if x["type"] == t]]}
            out[f"{key}:{choice}"] = {
                "model": model, "flights": rows, "types": by_type,
                "sim_min_m": min(col("sim_m")), "sim_max_m": max(col("sim_m")),
                "real_min_m": min(col("real_m")), "real_max_m": max(col("real_m")),
                "ratio_min": min(col("ratio")), "ratio_max": max(col("ratio")),
                "lag_real_median_s": float(np.median(col("lag_real_s"))),
                "lag_sim_median_s": float(np.median(col("lag_sim_s"))),
                "ok": col("status").count("ok")}
            s = out[f"{key}:{choice}"]
            print(f"{key} {choice}: sim {s['sim_min_m']:.3f}-{s['sim_max_m']:.3f} m, real {s['real_min_m']:.3f}-"
                  f"{s['real_max_m']:.3f} m, ratio {s['ratio_min']:.2f}-{s['ratio_max']:.2f}, lag real "
                  f"{s['lag_real_median_s']:.2f} s sim {s['lag_sim_median_s']:.2f} s, {s['ok']} ok")
    Path(a.out).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
