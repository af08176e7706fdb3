"""Where the open-loop rotation's error comes from: the body moment the model's motors make against the one
the flight shows, and what an extra moment of each kind would have bought on the validation's own windows.

The replay (:mod:`mjquad.identification.replay`) integrates the whole vehicle in MuJoCo; its attitude
error is dominated by the body moment the model does not make, integrated twice. This module measures that
moment directly and scores, on the same windows and horizons, the *linearised* open-loop attitude error

    e(s, h) = integral_s^{s+h} [ omega(s) + integral_s^t (alpha_m + b) dt' - omega(t) ] dt      (rad, body frame)

where omega is Vicon's body rate, alpha_m = I^-1 (tau_m - omega x I omega) the angular acceleration the
model's motors give (tau_m: each motor's thrust from the logged PWM and voltage through the model's map,
delay and lag, applied through its actuator's gear at its site about the centre of mass), and b an extra
angular acceleration (rad/s^2) of one of these kinds:

- ``model``: none (b = 0): the replay's rotation, linearised about Vicon's rates;
- ``constant_rate``: the motors left out too (alpha_m = 0): the constant-body-rate baseline;
- ``flight_moment``: one constant per flight, the mean over its flying segments (weighted by their
  durations) of the rate change the motors do not explain (hindsight: it uses the whole flight);
- ``past_moment``: the same constant over the ``past`` s of the same segment before each window's start
  (causal: what an estimator running on the vehicle could have known; a window with less history uses
  what there is, one with under ``MIN_PAST_S`` s none);
- ``velocity_moment``: a per-flight constant plus a moment linear in the body-frame velocity, D v_b,
  with D (3, 3) fitted by least squares on all the flights scored (hindsight: a rotor-drag moment of the
  kind a drag force acting above or below the centre of mass makes).

``slow_moment_slope`` is the least-squares slope, per body axis, of the flight's angular acceleration on
the motors' (both averaged over ``SMOOTH_S`` s, per-flight means removed): 1 when the motors' slow moment
shows in the motion as the model says, near 0 when something the model lacks cancels it.

Error norms |e| (the rotation angle to first order, so only while it is small: it leaves the replay's
once the error grows to a large angle); RMSE over windows as everywhere in the validation. The measured
attitudes' own noise is not in e.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from mjquad.flightdata import Flight
from mjquad.identification.replay import Replayer, interp, interp_quat
from mjquad.validation.metrics import body_to_world

#: s over which the slow angular accelerations are averaged (slope and the velocity fit)
SMOOTH_S = 0.2
#: s of history behind the causal moment; less than MIN_PAST_S of it gives no moment
PAST_S = 1.0
MIN_PAST_S = 0.2
KINDS = ("model", "constant_rate", "flight_moment", "past_moment", "velocity_moment")


@dataclass
class Series:
    """One flying segment on the model's time grid: t (n,) s; omega (n, 3) rad/s (Vicon, body);
    alpha (n, 3) rad/s^2 (the model's motors); vel_body (n, 3) m/s; and their running integrals from the
    segment's start (trapezoidal): W of omega, A1 and A2 (first and second) of alpha, V1 and V2 of vel_body."""
    t: np.ndarray
    omega: np.ndarray
    alpha: np.ndarray
    vel_body: np.ndarray
    W: np.ndarray = field(init=False)
    A1: np.ndarray = field(init=False)
    A2: np.ndarray = field(init=False)
    V1: np.ndarray = field(init=False)
    V2: np.ndarray = field(init=False)

    def __post_init__(self):
        self.W = _cumtrapz(self.omega, self.t)
        self.A1 = _cumtrapz(self.alpha, self.t)
        self.A2 = _cumtrapz(self.A1, self.t)
        self.V1 = _cumtrapz(self.vel_body, self.t)
        self.V2 = _cumtrapz(self.V1, self.t)

    def at(self, name: str, t) -> np.ndarray:
        return interp(np.asarray(t, dtype=float), self.t, getattr(self, name))

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])


def _cumtrapz(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    out = np.zeros_like(y, dtype=float)
    out[1:] = np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t)[:, None], axis=0)
    return out


def motor_moment(model: mujoco.MjModel, replayer: Replayer, force: np.ndarray) -> np.ndarray:
    """(n, 3) N m: the body-frame moment about the centre of mass of the vehicle's motor forces ``force``
    (n, 4) (actuator force: gain times the lagged ctrl), through each actuator's gear at its site."""
    return np.asarray(force, dtype=float) @ moment_arms(model, replayer.vehicle)


def moment_arms(model: mujoco.MjModel, vehicle) -> np.ndarray:
    """(4, 3) m: the body-frame moment about the centre of mass of one newton of each of the vehicle's
    (:func:`mjquad.vehicle.params.find_vehicle`'s) four actuator forces, through its gear at its site."""
    com = model.body_ipos[vehicle.body]
    out = np.zeros((len(vehicle.actuators), 3))
    for k, (a, s) in enumerate(zip(vehicle.actuators, vehicle.sites)):
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, model.site_quat[s])
        R = R.reshape(3, 3)
        g = model.actuator_gear[a]
        out[k] = np.cross(model.site_pos[s] - com, R @ g[:3]) + R @ g[3:6]
    return out


def inertia(model: mujoco.MjModel, body: int) -> np.ndarray:
    """(3, 3) kg m^2: the body's inertia about its centre of mass in the body frame."""
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, model.body_iquat[body])
    R = R.reshape(3, 3)
    return R @ np.diag(model.body_inertia[body]) @ R.T


def series(flight: Flight, replayer: Replayer) -> list[Series]:
    """The flight's flying segments on the model's time grid (module docstring), the motors' lag state at
    each segment's start from the logged input before it (as the replay's windows start)."""
    m = replayer.model
    mot = replayer.motors
    dt = replayer.dt
    J = inertia(m, replayer.vehicle.body)
    Jinv = np.linalg.inv(J)
    acts = list(mot.actuators)
    lo, hi = m.actuator_ctrlrange[acts, 0], m.actuator_ctrlrange[acts, 1]
    limited = np.array([bool(m.actuator_ctrllimited[a]) for a in acts])
    gain = m.actuator_gainprm[acts, 0]
    alpha_f = mot.alpha(dt)
    out = []
    for seg in flight.segments:
        n = int(np.ceil((seg.t1 - seg.t0) / dt - 1e-9)) + 1       # the grid reaches t1 (a window may end there)
        if n < 2:
            continue
        t = seg.t0 + dt * np.arange(n)
        u = mot.thrust(flight, t)
        u = np.where(limited, np.clip(u, lo, hi), u)
        act = u
        if np.any(mot.tau > 0):
            act = np.empty_like(u)
            a0 = mot.lagged(flight, t[:1], dt)[0]
            act[0] = np.where(limited, np.clip(a0, lo, hi), a0)
            for j in range(1, n):        # MuJoCo's act after each step: the ctrl held over the step
                act[j] = act[j - 1] + alpha_f * (u[j - 1] - act[j - 1])
            act = np.where(mot.tau > 0, act, u)
        tau = motor_moment(m, replayer, act * gain)
        omega = interp(t, flight.t, flight.omega)
        Jw = omega @ J.T
        alpha = (tau - np.cross(omega, Jw)) @ Jinv.T
        q = interp_quat(t, flight.t, flight.quat)
        qc = q * np.array([1.0, -1.0, -1.0, -1.0])
        vb = body_to_world(qc, interp(t, flight.t, flight.vel))
        out.append(Series(t=t, omega=omega, alpha=alpha, vel_body=vb))
    return out


def _segment_of(segs: list[Series], t0: np.ndarray) -> np.ndarray:
    starts = np.array([s.t[0] for s in segs])
    k = np.searchsorted(starts, t0 + 1e-9, side="right") - 1
    return np.clip(k, 0, len(segs) - 1)


def residual_constant(s: Series, a: float, b: float, motor_scale: float = 1.0) -> np.ndarray:
    """(3,) rad/s^2: the constant extra angular acceleration that closes the rate change from time a to b
    (the flight's rate change less the motors', their angular acceleration times ``motor_scale``: the
    residual of motors that make that factor of the model's thrust; the small gyroscopic part of the
    motors' term is scaled alike)."""
    return ((s.at("omega", [b])[0] - s.at("omega", [a])[0])
            - motor_scale * (s.at("A1", [b])[0] - s.at("A1", [a])[0])) / (b - a)


@dataclass
class FlightRotation:
    """One flight's linearised rotation errors on the validation's windows: ``errors[kind][h]`` (nwin, 3)
    error vectors for every kind but velocity_moment; ``vterm[h]`` (nwin, 3) the velocity's double integral
    (m s) the velocity moment multiplies; ``flight_moment`` (3,) rad/s^2; ``past_moment`` (nwin, 3) rad/s^2
    each window's causal constant; ``samples``: the averaged angular accelerations (k, 3) ``measured`` and
    ``motors`` and the averaged body velocity ``vel`` (k, 3)."""
    errors: dict
    vterm: dict
    flight_moment: np.ndarray
    past_moment: np.ndarray
    samples: dict


def flight_rotation(flight: Flight, replayer: Replayer, t0: np.ndarray, horizons, *, past: float = PAST_S
                    ) -> FlightRotation | None:
    """The rotation diagnosis of one flight on windows starting at ``t0`` (s; each inside one flying
    segment with room for the longest horizon). None when the flight has no segment on the model's grid."""
    segs = series(flight, replayer)
    if not segs or len(t0) == 0:
        return None
    tot = sum(s.duration for s in segs)
    fm = np.sum([residual_constant(s, s.t[0], s.t[-1]) * s.duration for s in segs], axis=0) / tot
    k = _segment_of(segs, t0)
    errors = {kind: {} for kind in KINDS if kind != "velocity_moment"}
    vterm = {}
    past_b = np.zeros((len(t0), 3))
    for i, (s, ts) in enumerate(zip(k, t0)):
        seg = segs[s]
        a = max(seg.t[0], ts - past)
        if ts - a >= MIN_PAST_S:
            past_b[i] = residual_constant(seg, a, ts)
    for h in horizons:
        e_model, e_cr, vt = np.empty((len(t0), 3)), np.empty((len(t0), 3)), np.empty((len(t0), 3))
        for s in np.unique(k):
            sel = k == s
            seg, ts = segs[s], t0[sel]
            w0 = seg.at("omega", ts)
            dW = seg.at("W", ts + h) - seg.at("W", ts)
            e_cr[sel] = h * w0 - dW
            e_model[sel] = e_cr[sel] + seg.at("A2", ts + h) - seg.at("A2", ts) - h * seg.at("A1", ts)
            vt[sel] = seg.at("V2", ts + h) - seg.at("V2", ts) - h * seg.at("V1", ts)
        errors["model"][h] = e_model
        errors["constant_rate"][h] = e_cr
        errors["flight_moment"][h] = e_model + 0.5 * h * h * fm
        errors["past_moment"][h] = e_model + 0.5 * h * h * past_b
        vterm[h] = vt
    return FlightRotation(errors=errors, vterm=vterm, flight_moment=fm, past_moment=past_b, samples=_samples(segs))


def _samples(segs: list[Series]) -> dict:
    """Angular accelerations and body velocity averaged over SMOOTH_S s, every SMOOTH_S / 4 s."""
    meas, mot, vel = [], [], []
    for s in segs:
        if s.duration < 2 * SMOOTH_S:
            continue
        c = np.arange(s.t[0] + SMOOTH_S / 2, s.t[-1] - SMOOTH_S / 2 + 1e-9, SMOOTH_S / 4)
        a, b = c - SMOOTH_S / 2, c + SMOOTH_S / 2
        meas.append((s.at("omega", b) - s.at("omega", a)) / SMOOTH_S)
        mot.append((s.at("A1", b) - s.at("A1", a)) / SMOOTH_S)
        vel.append((s.at("V1", b) - s.at("V1", a)) / SMOOTH_S)
    z = np.zeros((0, 3))
    return {"measured": np.concatenate(meas) if meas else z, "motors": np.concatenate(mot) if mot else z,
            "vel": np.concatenate(vel) if vel else z}


def fit_velocity_moment(rots: list[FlightRotation]) -> tuple[np.ndarray, list[np.ndarray]]:
    """D (3, 3) rad/s^2 per m/s (row: moment axis, column: body-velocity component) by least squares on the
    averaged residual (measured less the motors') against the averaged body velocity, each flight's means
    removed; and each flight's constant: its samples' mean residual less D times their mean velocity (its
    flight moment when it has too few samples)."""
    X, Y, means = [], [], []
    for r in rots:
        res, v = r.samples["measured"] - r.samples["motors"], r.samples["vel"]
        if len(v) < 2:
            means.append(None)
            continue
        X.append(v - v.mean(0))
        Y.append(res - res.mean(0))
        means.append((res.mean(0), v.mean(0)))
    if not X:
        return np.zeros((3, 3)), [r.flight_moment for r in rots]
    coef, *_ = np.linalg.lstsq(np.concatenate(X), np.concatenate(Y), rcond=None)
    D = coef.T
    consts = [r.flight_moment if m is None else m[0] - D @ m[1] for r, m in zip(rots, means)]
    return D, consts


def slow_slope(rots: list[FlightRotation]) -> list[float]:
    """Per body axis: the least-squares slope of the averaged measured angular acceleration on the motors'
    (each flight's means removed); NaN for an axis the motors never moved."""
    x = [r.samples["motors"] - r.samples["motors"].mean(0) for r in rots if len(r.samples["motors"]) > 1]
    y = [r.samples["measured"] - r.samples["measured"].mean(0) for r in rots if len(r.samples["motors"]) > 1]
    if not x:
        return [float("nan")] * 3
    X, Y = np.concatenate(x), np.concatenate(y)
    den = np.sum(X * X, axis=0)
    return [float(np.sum(X[:, i] * Y[:, i]) / den[i]) if den[i] > 0 else float("nan") for i in range(3)]


def summarise(rots: list[FlightRotation | None], horizons) -> tuple[dict, list[dict | None]]:
    """(pooled block, per-flight blocks) of ``validation.json``'s ``rotation``: attitude RMSE per kind and
    horizon, the velocity moment's D, the flights' moments (their mean and standard deviation over the
    flights) and the slow-moment slope."""
    used = [r for r in rots if r is not None]
    if not used:
        return {}, [None] * len(rots)
    D, consts = fit_velocity_moment(used)
    for r, c in zip(used, consts):
        for h in horizons:
            r.errors.setdefault("velocity_moment", {})[h] = (r.errors["model"][h] + 0.5 * h * h * c
                                                             + r.vterm[h] @ D.T)

    def block(rs):
        return {f"{h:g}": {kind: _rmse(np.concatenate([r.errors[kind][h] for r in rs])) for kind in KINDS}
                for h in horizons}

    per = []
    it = iter(used)
    for r in rots:
        if r is None:
            per.append(None)
            continue
        r = next(it)
        per.append({"attitude_rmse_rad": block([r]), "flight_moment_radps2": [float(v) for v in r.flight_moment]})
    fms = np.array([r.flight_moment for r in used])
    pooled = {"attitude_rmse_rad": block(used),
              "flight_moment_mean_radps2": [float(v) for v in fms.mean(axis=0)],
              "flight_moment_std_radps2": [float(v) for v in fms.std(axis=0)],
              "velocity_moment_radps2_per_mps": [[float(v) for v in row] for row in D],
              "slow_moment_slope": slow_slope(used), "past_s": PAST_S, "smooth_s": SMOOTH_S}
    return pooled, per


def _rmse(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(e * e, axis=-1)))) if len(e) else float("nan")
