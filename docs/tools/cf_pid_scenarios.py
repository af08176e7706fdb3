"""cf-pid on every built-in scenario, on the identified model and on the Crazyflie-class test airframe, each
flown by ``mjquad fly --controller cf-pid --model M --scenario S --no-video`` at its default duration: per
model and scenario the status, where it failed, and the position RMS ``fly`` prints; per model the most
thrust its four motors can make at the battery voltage cf-pid is flown with (3.7 V) over its weight, beside
the 1 / cos(1 rad) a vehicle tilted by the paper's 1 rad roll or pitch step needs to hold its height.

    .venv/bin/python docs/tools/cf_pid_scenarios.py --out docs/results/closed_loop/cf_pid_scenarios.json
"""
from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
MODELS = {"identified": "assets/crazyflie21.xml", "test_airframe": "tests/airframes/crazyflie.xml"}
VBAT = 3.7


def max_thrust_to_weight(model_path: Path) -> float:
    """The four motors' most thrust at full PWM and VBAT over the weight: through the model's thrust map
    where it has one, else its actuators' control range (thrust in N)."""
    import mujoco

    from mjquad.vehicle.params import find_vehicle
    from mjquad.vehicle.thrustmap import NUMERIC, ThrustMap
    m = mujoco.MjModel.from_xml_path(str(model_path))
    v = find_vehicle(m)
    weight = float(m.body_subtreemass[v.body]) * float(np.linalg.norm(m.opt.gravity))
    if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, NUMERIC) >= 0:
        thrust = float(np.sum(ThrustMap.from_model(m)(np.full((1, 4), 65535.0), np.array([VBAT]))))
    else:
        thrust = float(np.sum(m.actuator_ctrlrange[list(v.actuators), 1] * m.actuator_gear[list(v.actuators), 2]))
    return thrust / weight


def main(argv=None) -> int:
    from mjquad.apps.fly import main as fly
    from mjquad.references.scenarios import SCENARIOS
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    out = {"vbat_v": VBAT, "tilt_1rad_needs_thrust_to_weight": 1.0 / float(np.cos(1.0)), "models": {}}
    for key, rel in MODELS.items():
        path = ROOT / rel
        entry = {"model": rel, "max_thrust_to_weight": max_thrust_to_weight(path), "scenarios": {}}
        for name in SCENARIOS:
            with tempfile.TemporaryDirectory() as tmp:
                rc = fly(["--controller", "cf-pid", "--model", str(path), "--scenario", name, "--no-video",
                          "--out", str(Path(tmp) / "run")])
                s = json.loads((Path(tmp) / "run" / "summary.json").read_text())
            entry["scenarios"][name] = {"exit_code": rc, "status": s["status"], "reason": s.get("reason"),
                                        "duration_s": s["duration_s"], "position_rms_m": s.get("position_rms_m")}
            print(key, name, s["status"], s.get("position_rms_m"), flush=True)
        out["models"][key] = entry
    Path(a.out).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
