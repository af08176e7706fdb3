"""Closed-loop sim-to-real: a real flight's logged setpoint stream flown in simulation with the firmware
controller the flight used (cf-pid or cf-mellinger), on a Crazyflie-class model, from the logged initial
state and with the logged battery voltage, compared with the real flight.

    results = closed_loop([load_nanobench(p) for p in paths], "assets/crazyflie21.xml")
    results[0].tracking_rms_sim_m, results[0].tracking_rms_real_m, results[0].ratio

What is flown, per flight (:class:`mjquad.flightdata.Flight`), over its longest flying segment [t0, t1]
from the end of its take-off (t0: the segment's first motion-capture sample at which the vehicle is still,
speed below 0.1 m/s and body rate below 0.3 rad/s; the segment's start if it never is):

- the reference: the logged position setpoint (``Flight.setpoint``) and the yaw setpoint reconstructed from
  the logged yaw rate (``Flight.yaw_setpoint``), held from each fresh sample (the commander's setpoints
  are steps). The log carries positions (and a yaw rate) only, and so, by default, does the setpoint the
  firmware controllers get (velocity and acceleration 0; the yaw rate the stream's, below); with
  ``feedforward`` (default for mjquad's own controllers, which need them) the velocity and acceleration
  come from central differences over +-5 samples (about +-50 ms), as the yaw rate always does. Only
  cf-mellinger and mjquad's own controllers use them: the PID takes none in absolute position mode. The real
  Mellinger flights trail their setpoints by about kd / kp = 0.5 s of the firmware's position gains, as a
  Mellinger law given positions alone does; given the feed-forward it would not;
- the initial state: the motion capture's 12-state at t0 (``Flight.X``);
- the battery: the logged voltage (``Flight.vbat``) at each control time;
- a pre-roll of ``pre_roll`` s (default 3 s) before t0 from that initial state, with the voltage held at its
  t0 value, so the controller's integrals hold the vehicle's weight when the logged stream starts, as the
  real flight's did after its take-off (the real vehicle needed about 55 000-60 000 of thrust command where
  the firmware's thrust base is 36 000). Only the time after the pre-roll is compared. What the pre-roll
  holds, and what the controller carries out of it, is ``start`` (:data:`STARTS`):

  - ``"replay"`` (default): the pre-roll holds the vehicle's own t0 position (motion capture) and the
    first yaw setpoint; at its end, for cf-pid on a flight the PID flew, the position PIDs' integrals
    (:data:`SEEDED`: x, y, z; the release's x and y have ki 0, so z's is the one that acts) are set to the firmware's at t0 as the flight's controller replay recovers
    them from the log (:func:`mjquad.controllers.crazyflie.replay.pid_integrals`: causal, the log up to
    t0; within 0.5 % of the firmware's own on a simulated flight). The take-off winds the z-position
    integral up (0.88-1.21 m s on the shared linear ramps: with ki 0.5 a climb demand of 0.44-0.61 m/s),
    which holds the real vehicle above its setpoint for seconds after t0; a pre-roll alone settles it.
    The velocity PIDs' integrals (the weight, the trim) are the model's own, from the pre-roll. The
    integrals set are the result's ``seeded_integrals`` ({} for other controllers and flights);
  - ``"position"``: the pre-roll holds the t0 position, nothing is set;
  - ``"setpoint"``: the pre-roll holds the first setpoint (a vehicle still climbing at t0 is lifted to it
    before the comparison begins), nothing is set.

The flights are flown together as one batch (one vehicle each, each its own reference; a flight shorter
than the longest holds its last setpoint). Compared per flight, on the real flight's motion-capture
samples in [t0, t1]: the tracking-error RMS (position against the setpoint) of the simulation and of the
real flight and their ratio (sim / real), the RMSE between the simulated and the real path, and the mean
and RMS of the four motor PWM, simulated and logged.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mjquad.controllers.crazyflie.controller import CfMellingerController, CfPidController
from mjquad.controllers.crazyflie.params import PowerParams
from mjquad.errors import InputError
from mjquad.sim2real.setpoint_stream import SetpointStream, held
from mjquad.vehicle import state as S

#: what ``closed_loop(gains=...)`` takes: a gains file path, its parsed content (a mapping), or None
GainsSource = str | Path | Mapping | None
#: controller of each Flight.controller value
CONTROLLER_OF = {"pid": "cf-pid", "other": "cf-mellinger"}
#: the firmware's controllers, which take the logged battery voltage
FIRMWARE = {"cf-pid": CfPidController, "cf-mellinger": CfMellingerController}


@dataclass(frozen=True)
class ClosedLoopResult:
    """One flight flown closed loop (module docstring). t: (K,) s from t0, the compared times; sim_pos,
    real_pos, setpoint: (K, 3) m; pwm_sim: (M, 4) the simulated PWM at the control steps after the pre-roll;
    pwm_real: (R, 4) the logged PWM (fresh samples in [t0, t1]); thrust_scale: the factors (M1..M4) the
    simulated vehicle's rotor thrusts were flown with (``closed_loop(thrust_scale=)``)."""
    name: str
    controller: str
    t0: float
    t1: float
    t: np.ndarray
    sim_pos: np.ndarray
    real_pos: np.ndarray
    setpoint: np.ndarray
    pwm_sim: np.ndarray
    pwm_real: np.ndarray
    status: str
    thrust_scale: tuple = (1.0, 1.0, 1.0, 1.0)
    start: str = "replay"
    seeded_integrals: dict = field(default_factory=dict)

    @property
    def tracking_rms_sim_m(self) -> float:
        """Over the samples the simulation flew (all, unless it failed)."""
        k = self._flown
        return _rms(self.sim_pos[k] - self.setpoint[k])

    @property
    def tracking_rms_real_m(self) -> float:
        """Over the same samples as the simulation's."""
        k = self._flown
        return _rms(self.real_pos[k] - self.setpoint[k])

    @property
    def tracking_rms_real_all_m(self) -> float:
        """The real flight's over every compared sample, whatever the simulation flew."""
        return _rms(self.real_pos - self.setpoint)

    @property
    def flown_fraction(self) -> float:
        """The fraction of the compared samples the simulation flew (1 unless it failed)."""
        return float(np.mean(self._flown)) if len(self.t) else 0.0

    @property
    def ratio(self) -> float:
        """tracking_rms_sim_m / tracking_rms_real_m."""
        return self.tracking_rms_sim_m / self.tracking_rms_real_m

    @property
    def path_rmse_m(self) -> float:
        k = self._flown
        return _rms(self.sim_pos[k] - self.real_pos[k])

    def summary(self) -> dict:
        """The JSON-ready numbers (validation.json's ``closed_loop`` block of one flight). A simulated flight
        that failed (status "crashed" or "diverged") is compared up to its failure: ``flown`` is the
        fraction of the compared samples it flew."""
        return {"controller": self.controller, "status": self.status, "t0_s": self.t0, "t1_s": self.t1,
                "tracking_rms_sim_m": self.tracking_rms_sim_m, "tracking_rms_real_m": self.tracking_rms_real_m,
                "ratio": self.ratio, "path_rmse_m": self.path_rmse_m,
                "pwm_mean_sim": _mean(self.pwm_sim), "pwm_mean_real": _mean(self.pwm_real),
                "pwm_rms_sim": _rms1(self.pwm_sim), "pwm_rms_real": _rms1(self.pwm_real),
                "flown": self.flown_fraction, "thrust_scale": list(self.thrust_scale), "start": self.start,
                "seeded_integrals": dict(self.seeded_integrals)}

    @property
    def _flown(self) -> np.ndarray:
        return np.asarray(np.isfinite(self.sim_pos).all(axis=1))


def _rms(d: np.ndarray) -> float:
    """RMS of the Euclidean norm of the rows of d (K, 3)."""
    return float(np.sqrt(np.mean(np.sum(np.square(d), axis=1)))) if len(d) else float("nan")


def _mean(a: np.ndarray) -> float:
    return float(np.mean(a)) if a.size else float("nan")


def _rms1(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a)))) if a.size else float("nan")


#: still enough to start from: speed (m/s) and body rate (rad/s) below these (the end of the take-off)
STILL_SPEED, STILL_RATE = 0.1, 0.3


def flown_segment(flight):
    """The flight's longest flying segment from its first motion-capture sample at which the vehicle is
    still (STILL_SPEED, STILL_RATE; the segment's start when it never is): every segment begins in the
    take-off's climb (about 1 m/s on the shared flights), which a pre-roll's held position or setpoint would
    turn into a command to stop (cf-mellinger then asks for a thrust <= 0, and the firmware cuts the motors and
    clears its integrals)."""
    from mjquad.flightdata import Segment
    if not flight.segments:
        raise InputError(f"closed_loop: {flight.name} has no flying segment to fly")
    seg = max(flight.segments, key=lambda s: s.duration)
    rows = np.arange(seg.start, seg.stop)
    still = (np.asarray(flight.fresh["vicon"], bool)[rows]
             & (np.linalg.norm(flight.vel[rows], axis=1) < STILL_SPEED)
             & (np.linalg.norm(flight.omega[rows], axis=1) < STILL_RATE))
    start = int(rows[np.argmax(still)]) if still.any() and rows[np.argmax(still)] < seg.stop - 2 else seg.start
    return Segment(start, seg.stop, float(flight.t[start]), seg.t1)


def _rotor_scales(thrust_scale, n: int) -> list[tuple]:
    """closed_loop's thrust_scale as n tuples of four positive factors (InputError otherwise)."""
    if thrust_scale is None:
        return [(1.0,) * 4] * n
    out = []
    try:
        for k in thrust_scale:
            a = np.asarray(k)
            if a.dtype.kind not in "iuf" or a.size not in (1, 4) or a.ndim > 1:
                raise ValueError(k)
            out.append(tuple(float(x) for x in np.broadcast_to(a.astype(float).ravel(), (4,))))
    except (TypeError, ValueError):
        out = []
    if len(out) != n or not all(np.isfinite(x) and x > 0 for k in out for x in k):
        raise InputError(f"closed_loop: thrust_scale must be, per flight ({n}), one positive factor or four "
                         f"(M1..M4), got {thrust_scale!r}")
    return out


#: closed_loop's starts: how the simulation joins the real flight at t0 (module docstring)
STARTS = ("setpoint", "position", "replay")
#: the firmware PID's integrals the "replay" start takes from the log at t0: the position loop's (module
#: docstring; the velocity loop's hold the real vehicle's weight and trim, which the pre-roll finds for the model)
SEEDED = ("x", "y", "z")


def _seeds(group, segs, controller: str) -> list[dict]:
    """Per flight the integrals (SEEDED) the "replay" start sets at the pre-roll's end: the firmware
    PID's at t0 from the flight's controller replay, for cf-pid on a flight the PID flew; {} otherwise."""
    from mjquad.controllers.crazyflie.replay import pid_integrals
    out: list[dict] = [{} for _ in group]
    if controller != "cf-pid":
        return out
    pid = [j for j, f in enumerate(group) if f.controller == "pid"]
    if pid:
        for j, v in zip(pid, pid_integrals([group[j] for j in pid], [segs[j].t0 for j in pid])):
            out[j] = {k: v[k] for k in SEEDED}
    return out


class _Recorder:
    """Wraps a controller: records its motor PWM (a firmware controller's; NaN for others) at every control
    step, and hands on what the loop gives it as the contract does: ``position_loop`` to a reset that takes
    it, the applied commands to its ``observe`` if it has one (LQR's actuator states, back-stepping's
    Omega_r)."""

    def __init__(self, inner, seed: tuple | None = None):
        from mjquad.controllers.contract import takes_keyword
        self.inner, self.name, self.pwm = inner, inner.name, []
        self.seed, self._seeded = seed, False          # (time s, integrals, vehicles): set_integrals then
        self._loop_kw = takes_keyword(inner.reset, "position_loop")
        if getattr(inner, "observe", None) is not None:
            self.observe = inner.observe

    def reset(self, n_vehicles, *, dt, position_loop=True):
        self.pwm, self._seeded = [], False
        self.inner.reset(n_vehicles, dt=dt, **({"position_loop": position_loop} if self._loop_kw else {}))

    def compute(self, t, X, ref):
        if self.seed is not None and not self._seeded and t >= self.seed[0]:
            self.inner.set_integrals(self.seed[1], self.seed[2])
            self._seeded = True
        cmd = self.inner.compute(t, X, ref)
        pwm = getattr(self.inner, "pwm", None)
        self.pwm.append(np.full((len(X), 4), np.nan) if pwm is None else pwm.copy())
        return cmd


def closed_loop(flights, model, *, pre_roll: float = 3.0, control_rate: float = 500.0,
                controller: str | None = None, gains: GainsSource = None,
                power: Sequence[PowerParams] | None = None,
                feedforward: bool | None = None,
                thrust_scale: Sequence[float | Sequence[float]] | None = None,
                start: str = "replay") -> list[ClosedLoopResult]:
    """Fly each flight's setpoint stream closed loop on ``model`` (an MJCF path) and compare it with the
    real flight (module docstring). controller: a controller name for every flight ("cf-pid",
    "cf-mellinger" -- given the logged voltage -- any of ``mjquad.CONTROLLERS``, e.g. "backstepping", "lqr",
    "se3", or a user's "module:Class" built as ``Class(params)``: they report no PWM, NaN); default the one
    each flight used (its ``controller``: "pid" -> cf-pid, else cf-mellinger). Flights of different
    controllers are flown as separate batches. gains: for a compiled built-in controller (backstepping,
    iofl, integral-backstepping), a gains file path or its parsed content
    (:func:`mjquad.factory.controller_with_gains`; None: the controller's defaults); InputError for gains
    of another controller or given to one that brings its own. power: the firmware controllers' power
    constants per flight (one :class:`PowerParams` each, e.g. from
    :func:`mjquad.sim2real.power_path.power_constants`; None: the release's for every flight); flights with
    other constants are flown as separate batches. feedforward: give the controllers the setpoint stream's
    velocity and acceleration (module docstring); None: not to the firmware's (the log carries positions
    only), to mjquad's own. thrust_scale: per flight one factor on the simulated vehicle's four rotor
    thrusts, or four (M1..M4): its actuators' gear (the plant makes that much more thrust than the model
    says, which the controllers are not told), e.g. each flight's take-off calibration's ``rotor_scales``
    (:func:`mjquad.sim2real.calibration.takeoff_calibration`); None: 1 for every flight. start: how the
    flight is joined at t0 (:data:`STARTS`, module docstring). Returns one result per flight, in order."""
    from mjquad.factory import controller_with_gains
    from mjquad.plant.mujoco import MujocoPlant
    from mjquad.plant.perturbations import Perturbation
    from mjquad.sim.loop import simulate

    flights = [flights] if hasattr(flights, "fresh") else list(flights)
    if not flights:
        raise InputError("closed_loop: no flights given")
    if not (np.isfinite(pre_roll) and pre_roll >= 0):
        raise InputError(f"closed_loop: pre_roll must be >= 0 s, got {pre_roll!r}")
    names = [controller or CONTROLLER_OF.get(f.controller, "cf-mellinger") for f in flights]
    powers = [PowerParams()] * len(flights) if power is None else list(power)
    if len(powers) != len(flights) or not all(isinstance(p, PowerParams) for p in powers):
        raise InputError(f"closed_loop: power must be one PowerParams per flight ({len(flights)}), got {power!r}")
    scales = _rotor_scales(thrust_scale, len(flights))
    if not isinstance(start, str) or start not in STARTS:
        raise InputError(f"closed_loop: start must be one of {', '.join(STARTS)}, got {start!r}")
    # a batch per controller and, for the firmware's, per power constants
    batches = [(n, p if n in FIRMWARE else None) for n, p in zip(names, powers)]
    if gains is not None and (controller is None or controller in FIRMWARE):
        raise InputError(f"closed_loop: gains are for mjquad's built-in controllers (backstepping, iofl, "
                         f"integral-backstepping), not the firmware's {controller or 'cf-pid / cf-mellinger'}: "
                         "name the controller they are for")
    results: list[ClosedLoopResult | None] = [None] * len(flights)
    for name, pp in dict.fromkeys(batches):
        idx = [i for i, b in enumerate(batches) if b == (name, pp)]
        group = [flights[i] for i in idx]
        segs = [flown_segment(f) for f in group]
        ff = feedforward if feedforward is not None else name not in FIRMWARE
        X0 = np.array([f.X[s.start] for f, s in zip(group, segs)])
        refs = [SetpointStream(f, s.t0, s.t1, pre_roll, feedforward=ff,
                               hold=None if start == "setpoint" else x[[S.X, S.Y, S.Z]])
                for f, s, x in zip(group, segs, X0)]
        duration = pre_roll + max(s.duration for s in segs) + 2.0 / control_rate     # the last sample too
        seeded = _seeds(group, segs, name) if start == "replay" else [{} for _ in group]
        vb = [(np.asarray(f.fresh["power"], bool), f) for f in group]
        vt = [(f.t[m], np.asarray(f.vbat, float)[m]) for m, f in vb]

        def vbat(t, vt=vt, segs=segs):
            return np.array([np.interp(np.clip(s.t0 + t - pre_roll, s.t0, s.t1), ts, v)
                             for (ts, v), s in zip(vt, segs)])

        plant = MujocoPlant(model, n_vehicles=len(group),
                            perturbation=[None if scales[i] == (1.0,) * 4 else Perturbation(thrust_scale=scales[i])
                                          for i in idx])
        if name in FIRMWARE:
            inner = FIRMWARE[name](plant.params, vbat=vbat, power=pp if pp is not None else PowerParams())
        else:
            inner = controller_with_gains(name, plant.params, gains)
        with_seed = [j for j, v in enumerate(seeded) if v]
        # set at the first control step off the pre-roll's hold (SetpointStream: the same comparison of the same t)
        rec = _Recorder(inner, None if not with_seed else
                        (pre_roll,
                         {k: [seeded[j][k] for j in with_seed] for k in SEEDED}, with_seed))
        log = simulate(plant, rec, refs, duration=duration, control_rate=control_rate, initial_state=X0,
                       position_loop=True)
        time = np.asarray(log.time)
        state = np.asarray(log.state).reshape(len(group), -1, S.SIZE)
        status = np.broadcast_to(np.asarray(log.status), (len(group),))
        t_fail = np.broadcast_to(np.asarray(log.t_fail, dtype=float), (len(group),))
        t_fail = np.where(np.isfinite(t_fail), t_fail, np.inf)
        pwm = np.stack(rec.pwm, axis=1)                                  # (N, steps, 4)
        t_ctrl = np.arange(pwm.shape[1]) / control_rate
        for j, (f, s) in enumerate(zip(group, segs)):
            fresh = np.asarray(f.fresh["vicon"], bool) & (f.t >= s.t0) & (f.t <= s.t1)
            tr = f.t[fresh] - s.t0                                       # from t0
            ts = tr + pre_roll                                           # on the simulation's clock
            sim = np.column_stack([np.interp(ts, time, state[j, :, k]) for k in (S.X, S.Y, S.Z)])
            sim[(ts > time[-1]) | (ts >= t_fail[j])] = np.nan                # not flown: after a failure
            sp = held(f, "setpoint", f.setpoint, f.t[fresh])[:, :3]
            motor = np.asarray(f.fresh["motor"], bool) & (f.t >= s.t0) & (f.t <= s.t1)
            on = (t_ctrl >= pre_roll) & (t_ctrl <= pre_roll + s.duration)
            results[idx[j]] = ClosedLoopResult(
                name=f.name, controller=name, t0=float(s.t0), t1=float(s.t1), t=tr, sim_pos=sim,
                real_pos=np.asarray(f.pos, float)[fresh], setpoint=sp, pwm_sim=pwm[j, on][np.isfinite(pwm[j, on]).all(1)],
                pwm_real=np.asarray(f.pwm, float)[motor], status=str(status[j]), thrust_scale=scales[idx[j]],
                start=start, seeded_integrals=seeded[j])
    done = [r for r in results if r is not None]
    assert len(done) == len(results), "every flight of every group has its result"
    return done
