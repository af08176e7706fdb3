"""Why a flight stays out of the closed loop's band: one flight flown as the committed closed loop flies it
(its own power constants, its take-off calibration, the default start) on the identified model, with the
real and the simulated height each second from t0, the real motors over the first seconds after t0 (PWM
per motor, voltage), and the model's thrust at those PWM against the IMU's specific force.

    .venv/bin/python docs/tools/ramp_takeoff.py --flight FILE.csv --out docs/results/closed_loop/ramp_takeoff.json
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

MODEL = "assets/crazyflie21.xml"


def main(argv=None) -> int:
    import mujoco

    from mjquad.flightdata import load_nanobench
    from mjquad.plant.mujoco import MujocoPlant
    from mjquad.sim2real.calibration import takeoff_calibration
    from mjquad.sim2real.closed_loop import closed_loop, flown_segment
    from mjquad.sim2real.power_path import power_constants
    from mjquad.vehicle.thrustmap import ThrustMap
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--flight", required=True)
    p.add_argument("--window", type=float, default=2.0, help="s after t0 over which the motors are averaged")
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    f = load_nanobench(a.flight)
    seg = flown_segment(f)
    cal = takeoff_calibration(f, MODEL)
    r = closed_loop([f], MODEL, power=[c.params for c in power_constants([f])], thrust_scale=[cal.rotor_scales])[0]
    each = [int(np.argmin(np.abs(r.t - k))) for k in range(int(r.t[-1]) + 1)]
    rows = (f.t >= seg.t0) & (f.t < seg.t0 + a.window)
    motor, imu = rows & np.asarray(f.fresh["motor"], bool), rows & np.asarray(f.fresh["imu"], bool)
    pwm, vbat = np.asarray(f.pwm, float)[motor], float(np.mean(np.asarray(f.vbat, float)[rows]))
    model = mujoco.MjModel.from_xml_path(MODEL)
    thrust = np.asarray(ThrustMap.from_model(model)(pwm, np.full(len(pwm), vbat)), float).sum(axis=1)
    mass = MujocoPlant(MODEL).params.mass
    k_real = int(np.nanargmax(r.real_pos[:, 2]))
    out = {"command": "docs/tools/ramp_takeoff.py " + " ".join(argv or __import__("sys").argv[1:]),
           "flight": f.name, "t0_s": seg.t0, "ratio": r.ratio, "status": r.status,
           "seeded_integrals": r.seeded_integrals, "thrust_scale": list(r.thrust_scale),
           "setpoint_z_m": float(r.setpoint[0, 2]),
           "t_s": [float(r.t[k]) for k in each], "real_z_m": [float(r.real_pos[k, 2]) for k in each],
           "sim_z_m": [float(r.sim_pos[k, 2]) for k in each],
           "real_z_max_m": float(r.real_pos[k_real, 2]), "real_z_max_t_s": float(r.t[k_real]),
           "window_s": [seg.t0, seg.t0 + a.window], "vbat_mean_v": vbat,
           "pwm_mean": [float(x) for x in pwm.mean(axis=0)],
           "pwm_m2_m4_over_m1_m3": float((pwm[:, 1] + pwm[:, 3]).mean() / (pwm[:, 0] + pwm[:, 2]).mean()),
           "imu_body_z_mps2": float(np.mean(np.asarray(f.imu_acc, float)[imu, 2])),
           "model_thrust_over_mass_mps2": float(np.mean(thrust) / mass)}
    Path(a.out).write_text(json.dumps(out, indent=1) + "\n")
    print(f"{f.name}: ratio {r.ratio:.3f}; real z {out['real_z_m'][:4]}, sim z {out['sim_z_m'][:4]}; PWM "
          f"{np.round(out['pwm_mean'])} at {vbat:.2f} V; model {out['model_thrust_over_mass_mps2']:.2f} against "
          f"IMU {out['imu_body_z_mps2']:.2f} m/s^2")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
