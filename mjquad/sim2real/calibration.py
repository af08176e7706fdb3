"""One real flight's thrust level and steady roll and pitch moment, calibrated on its take-off, before the
stretch that is compared.

    cal = takeoff_calibration(flight, "assets/crazyflie21.xml")
    cal.scale, cal.moment, cal.rotor_scales, cal.reason
    results = closed_loop(flights, model, thrust_scale=[c.rotor_scales for c in cals])

The identified model is one vehicle for every flight; the real one differs between flights by a few per
cent of thrust (each flight's hindsight least-squares scale of the model's body-z specific force against
the IMU's, ``validation.json``'s ``specific_force_r2.thrust_scale``, spans 0.964-1.064 over the held-out
flights) and carries a steady moment the model lacks (``rotation.flight_moment``: a mean of -9.7 rad/s^2
about y, a spread of 5.8 and 9.5 rad/s^2 about x and y over the flights). A Crazyflie that hovers at 90 %
of its PWM range has little margin for either: flown closed loop on a model a few per cent short of its
thrust, or without the motor differential that moment takes, its motors saturate where the real ones did
not, or do not where they did.

What is measured, causally, over the take-off -- the flight's longest flying segment from its start to the
start of its compared stretch (t0 of :func:`mjquad.sim2real.closed_loop.flown_segment`), so nothing of the
compared stretch informs it:

- ``scale``: the least-squares factor of the model's body-z specific force (from the logged PWM and voltage
  at the logged state, :meth:`mjquad.identification.replay.Replayer.specific_force`) against the IMU's, on
  the take-off's flying rows (:func:`mjquad.validation.metrics.scale`, no intercept);
- ``moment``: the constant angular acceleration (rad/s^2, body frame) that closes the take-off's change of
  Vicon's body rate less the one the model's motors make from the logged PWM, scaled by ``scale`` as they
  are flown (:func:`mjquad.validation.rotation.residual_constant`), up to the last point of the model's
  time grid at or before the last take-off row;
- ``rotor_scales``: the four rotors' factors ``scale (1 + d_i)`` whose differential d (the least-norm one)
  makes that moment's roll and pitch parts, J moment, at the hover thrust (m g / 4 per rotor) and leaves
  the total thrust there unchanged. The moment then grows with the thrust, as a centre of mass off the
  rotors' centre or unequal rotors make it. Its yaw part is left out: through the rotors' small drag
  torque a yaw moment needs a large differential, Izz c_z / (4 T k_q) -- on assets/crazyflie21.xml (Izz
  2.93e-5 kg m^2, T = 0.0662 N, k_q = 0.00298 m) 9.3 % per 2.5 rad/s^2 -- beside the roll and pitch parts'
  few per cent.

With under :data:`MIN_ROWS` take-off rows (a log that starts airborne) nothing is calibrated (scale 1,
moment 0, rotor scales 1) and the reason says so.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: fewest take-off rows (about 0.2 s of the logs' 100 Hz) a calibration is made from; fewer: none
MIN_ROWS = 20


@dataclass(frozen=True)
class TakeoffCalibration:
    """scale: the factor on the model's thrust; moment: (3,) rad/s^2 body frame; rotor_scales: (4,) the
    factors on M1..M4 (module docstring); rows: the take-off rows it was made from; t_from, t_to: their
    first and last times, s (NaN for none); reason: one line; calibrated: whether one was made (False:
    scale 1, moment 0, rotor scales 1, the reason says why)."""
    scale: float
    rows: int
    t_from: float
    t_to: float
    reason: str
    calibrated: bool = True
    moment: tuple = (0.0, 0.0, 0.0)
    rotor_scales: tuple = field(default=(1.0, 1.0, 1.0, 1.0))

    def summary(self) -> dict:
        return {"scale": self.scale, "calibrated": self.calibrated, "rows": self.rows,
                "moment_radps2": list(self.moment), "rotor_scales": list(self.rotor_scales),
                "t_from_s": self.t_from if np.isfinite(self.t_from) else None,
                "t_to_s": self.t_to if np.isfinite(self.t_to) else None, "reason": self.reason}


def rotor_differential(model, moment) -> np.ndarray:
    """(4,) the least-norm differential d of the vehicle's rotor thrusts that, at the hover thrust m g / 4
    per rotor, makes the body moment J moment about x and y (moment (3,) rad/s^2; J the inertia about the
    centre of mass) and no change of the total thrust. model: a compiled MjModel of a four-rotor vehicle
    whose actuators' force is their ctrl along the gear (thrust in N, gear z 1 as on the Crazyflie-class
    models), InputError otherwise."""
    from mjquad.errors import InputError
    from mjquad.validation.rotation import inertia, moment_arms
    from mjquad.vehicle.params import find_vehicle
    vehicle = find_vehicle(model)
    body = vehicle.body
    gear = np.asarray(model.actuator_gear[list(vehicle.actuators)], dtype=float)
    if not np.allclose(np.linalg.norm(gear[:, :3], axis=1), 1.0):
        raise InputError("rotor_differential: the vehicle's actuators must carry their thrust in N along a unit "
                         f"force gear (a Crazyflie-class model), got gears {gear[:, :3].tolist()}")
    per_unit = moment_arms(model, vehicle)                        # (4, 3): each rotor's moment per newton
    hover = float(model.body_subtreemass[body]) * float(np.linalg.norm(model.opt.gravity)) / 4.0
    A = np.vstack([np.ones(4), per_unit[:, :2].T]) * hover     # total thrust change; moment x, y
    rhs = np.concatenate([[0.0], (inertia(model, body) @ np.asarray(moment, dtype=float))[:2]])
    return np.linalg.lstsq(A, rhs, rcond=None)[0]


def takeoff_calibration(flight, model) -> TakeoffCalibration:
    """The flight's take-off calibration (module docstring). flight: a :class:`mjquad.flightdata.Flight`
    with a flying segment; model: an MJCF path or a compiled MjModel of a Crazyflie-class vehicle (the
    model calibrated)."""
    import mujoco

    from mjquad.identification.replay import Replayer
    from mjquad.sim2real.closed_loop import flown_segment
    from mjquad.validation.metrics import scale
    from mjquad.validation.rotation import residual_constant, series

    compared = flown_segment(flight)
    seg = max(flight.segments, key=lambda s: s.duration)         # the segment flown_segment starts in
    rows = np.flatnonzero(flight.flying_mask)
    rows = rows[(rows >= seg.start) & (rows < compared.start)]
    if len(rows) < MIN_ROWS:
        return TakeoffCalibration(1.0, int(len(rows)), float("nan"), float("nan"),
                                  f"{len(rows)} take-off rows before the compared stretch (fewer than {MIN_ROWS}): "
                                  "not calibrated", calibrated=False)
    m = model if isinstance(model, mujoco.MjModel) else mujoco.MjModel.from_xml_path(str(model))
    rep = Replayer(m)
    k = scale(rep.specific_force(flight, rows)[:, 2], np.asarray(flight.imu_acc, float)[rows, 2])
    t_from, t_to = float(flight.t[rows[0]]), float(flight.t[rows[-1]])
    if not (np.isfinite(k) and k > 0):
        return TakeoffCalibration(1.0, int(len(rows)), t_from, t_to,
                                  f"the take-off's thrust scale is {k:.4g} (the model predicts no thrust there): "
                                  "not calibrated", calibrated=False)
    taken = min(series(flight, rep), key=lambda s: abs(s.t[0] - seg.t0))
    # the last point of the model's grid at or before the last take-off row: later ones interpolate the
    # compared stretch's first row
    end = float(taken.t[max(int(np.searchsorted(taken.t, t_to, side="right")) - 1, 1)])
    c = residual_constant(taken, taken.t[0], end, motor_scale=k)
    d = rotor_differential(m, c)
    return TakeoffCalibration(float(k), int(len(rows)), t_from, t_to,
                              f"{len(rows)} take-off rows, {t_from:.2f}-{t_to:.2f} s: thrust scale {k:.4f}, "
                              f"moment ({c[0]:.2f}, {c[1]:.2f}) rad/s^2 about x, y",
                              moment=tuple(float(x) for x in c), rotor_scales=tuple(float(k * (1 + x)) for x in d))
