"""The thrust level of one real flight, calibrated on its take-off, before the stretch that is compared.

    cal = takeoff_thrust_scale(flight, "assets/crazyflie21.xml")
    cal.scale, cal.rows, cal.reason
    results = closed_loop(flights, model, thrust_scale=[c.scale for c in cals])

The identified model's thrust is one map of PWM and battery voltage for every flight; the real vehicle's
level differs between flights by a few per cent (each flight's hindsight least-squares scale of the model's
body-z specific force against the IMU's, ``validation.json``'s ``specific_force_r2.thrust_scale``, spans
0.964-1.064 over the held-out flights). A Crazyflie that hovers at 90 % of its PWM range has little
margin to spare: flown closed loop on a model a few per cent short of its thrust, its motors saturate.

What is measured, causally: over the take-off -- the flying rows of the flight's longest flying segment
before its compared stretch starts (t0 of :func:`mjquad.sim2real.closed_loop.flown_segment`) -- the
least-squares factor ``k`` of the model's body-z specific force (from the logged PWM and voltage at the
logged state, :meth:`mjquad.identification.replay.Replayer.specific_force`) against the IMU's
(:func:`mjquad.validation.metrics.scale`, no intercept). Only rows before t0 are used, so nothing of the
compared stretch informs it. With under :data:`MIN_ROWS` such rows (a log that starts airborne) the
scale is 1 and the reason says so.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: fewest take-off rows (about 0.2 s of the logs' 100 Hz) a calibration is made from; fewer: scale 1
MIN_ROWS = 20


@dataclass(frozen=True)
class ThrustCalibration:
    """scale: the factor on the model's thrust (1.0 when none was made); rows: the take-off rows it was
    made from; t_from, t_to: their first and last times, s (NaN for none); reason: one line; calibrated:
    whether a scale was made (False: scale 1, the reason says why)."""
    scale: float
    rows: int
    t_from: float
    t_to: float
    reason: str
    calibrated: bool = True

    def summary(self) -> dict:
        return {"scale": self.scale, "calibrated": self.calibrated, "rows": self.rows,
                "t_from_s": self.t_from if np.isfinite(self.t_from) else None,
                "t_to_s": self.t_to if np.isfinite(self.t_to) else None, "reason": self.reason}


def takeoff_thrust_scale(flight, model) -> ThrustCalibration:
    """The flight's thrust scale calibrated on its take-off (module docstring). flight: a
    :class:`mjquad.flightdata.Flight` with a flying segment; model: an MJCF path or a compiled MjModel of a
    Crazyflie-class vehicle (the model whose thrust is calibrated)."""
    import mujoco

    from mjquad.identification.replay import Replayer
    from mjquad.sim2real.closed_loop import flown_segment
    from mjquad.validation.metrics import scale

    compared = flown_segment(flight)
    seg = max(flight.segments, key=lambda s: s.duration)         # the segment flown_segment starts in
    rows = np.flatnonzero(flight.flying_mask)
    rows = rows[(rows >= seg.start) & (rows < compared.start)]
    if len(rows) < MIN_ROWS:
        return ThrustCalibration(1.0, int(len(rows)), float("nan"), float("nan"),
                                 f"{len(rows)} take-off rows before the compared stretch (fewer than {MIN_ROWS}): "
                                 "not calibrated", calibrated=False)
    m = model if isinstance(model, mujoco.MjModel) else mujoco.MjModel.from_xml_path(str(model))
    pred = Replayer(m).specific_force(flight, rows)[:, 2]
    k = scale(pred, np.asarray(flight.imu_acc, float)[rows, 2])
    t_from, t_to = float(flight.t[rows[0]]), float(flight.t[rows[-1]])
    if not (np.isfinite(k) and k > 0):
        return ThrustCalibration(1.0, int(len(rows)), t_from, t_to,
                                 f"the take-off's scale is {k:.4g} (the model predicts no thrust there): not calibrated",
                                 calibrated=False)
    return ThrustCalibration(float(k), int(len(rows)), t_from, t_to,
                             f"{len(rows)} take-off rows, {t_from:.2f}-{t_to:.2f} s: scale {k:.4f}")
