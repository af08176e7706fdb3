"""The identification problems for ``mujoco.sysid``, in two stages, over candidate MJCFs:

1. :class:`ForceProblem`, the thrust: the body-z specific force the model makes from the logged PWM and
   voltage at each logged state, against the IMU's (with the IMU's bias a parameter of its own) and the
   one Vicon's velocity implies.
2. :class:`WindowProblem`, the rotation: multiple-shooting windows of the real flights, each started from
   the logged state (:mod:`mjquad.identification.replay`) and run ``window`` s open loop, its residual
   sampled every ``sample`` s: position, velocity, attitude (the rotation vector of q_vicon^-1 q_model) and
   body rates, each divided by its scale (:class:`Scales`).

A candidate parameter vector (or a batch of them: ``mujoco.minimize`` finite-differences in batches) becomes
MJCF models through the knobs' modifiers on the spec; all windows of all candidates run in one
``mujoco.rollout`` call.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.signal import savgol_filter

from mjquad.flightdata import Flight
from mjquad.identification.knobs import check_spec, parameter
from mjquad.identification.replay import Replayer, interp, interp_quat


@dataclass(frozen=True)
class Scales:
    """What one unit of residual is, per quantity: m, m/s, rad, rad/s, m/s^2."""
    position: float = 0.01
    velocity: float = 0.05
    attitude: float = 0.02
    rate: float = 0.3
    specific_force: float = 0.2


def quat_conj(q):
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_mul(a, b):
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], -1)


def rotation_error(q_true, q_pred) -> np.ndarray:
    """(..., 3) rad: the rotation vector of q_true^-1 q_pred (body frame), its norm the angle between them."""
    d = quat_mul(quat_conj(q_true), q_pred)
    d = d * np.where(d[..., :1] < 0, -1.0, 1.0)
    s = np.linalg.norm(d[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, d[..., :1])
    return np.where(s > 1e-12, d[..., 1:] * angle / np.maximum(s, 1e-300), 2.0 * d[..., 1:])


#: the Vicon acceleration's Savitzky-Golay derivative of the logged velocity: window (rows), order
SAVGOL_WINDOW, SAVGOL_ORDER = 11, 2
GRAVITY = 9.81


def vicon_acceleration(t: np.ndarray, vel: np.ndarray) -> np.ndarray:
    """(N, 3) m/s^2 world: the Savitzky-Golay derivative of the logged velocity (N, 3) at rows t (N,)."""
    dt = float(np.median(np.diff(t)))
    return np.asarray(savgol_filter(vel, SAVGOL_WINDOW, SAVGOL_ORDER, deriv=1, delta=dt, axis=0))


def specific_force_body(quat: np.ndarray, acc_world: np.ndarray) -> np.ndarray:
    """(N, 3) m/s^2: the body-frame specific force R^T (a + g z) of world accelerations (N, 3) at attitudes
    ``quat`` (N, 4) [w, x, y, z]."""
    f = acc_world + np.array([0.0, 0.0, GRAVITY])
    qv = np.concatenate([np.zeros(f.shape[:-1] + (1,)), f], -1)
    return quat_mul(quat_mul(quat_conj(quat), qv), quat)[..., 1:]


def window_starts(flight: Flight, *, length: float, stride: float) -> np.ndarray:
    """Start times (s) every ``stride`` s through the flying segments, each window of ``length`` s inside
    its segment."""
    out = []
    for s in flight.segments:
        n = int(np.floor((s.t1 - s.t0 - length) / stride + 1e-9)) + 1
        if n > 0:
            out.append(s.t0 + stride * np.arange(n))
    return np.concatenate(out) if out else np.zeros(0)


@dataclass
class Truth:
    """What Vicon and the IMU say at the samples of a flight's windows: (nwin, nsample, ...)."""
    t0: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    quat: np.ndarray
    omega: np.ndarray
    imu_z: np.ndarray

    @classmethod
    def of(cls, flight: Flight, t0: np.ndarray, times: np.ndarray) -> Truth:
        tt = (t0[:, None] + times[None, :]).ravel()
        shape = (len(t0), len(times))
        f = lambda a: interp(tt, flight.t, a).reshape(shape + a.shape[1:])  # noqa: E731
        return cls(t0=t0, pos=f(flight.pos), vel=f(flight.vel),
                   quat=interp_quat(tt, flight.t, flight.quat).reshape(shape + (4,)), omega=f(flight.omega),
                   imu_z=interp(tt, flight.t, flight.imu_acc[:, 2]).reshape(shape))


#: the residual of a parameter vector that makes no valid model (each entry): far worse than any model
INVALID = 1e6


class _Problem:
    """What both stages share: the parameters (``mujoco.sysid`` ParameterDict, ``fixed``: knob -> value
    written into the spec and not identified), candidate models from parameter vectors (a batch of them:
    ``mujoco.minimize`` finite-differences in batches), and the residual function ``optimize`` calls."""

    def __init__(self, spec: mujoco.MjSpec, flights: list[Flight], knobs: list[str], *, imu_bias: bool,
                 fixed: dict | None = None, priors: dict | None = None, nthread: int = 2):
        from mujoco import sysid

        from mjquad.identification.knobs import knob
        check_spec(spec)
        self.spec = spec.copy()
        for name, value in (fixed or {}).items():
            knob(name).write(self.spec, value)
        self.flights = [f for f in flights if f.segments]
        self.params = sysid.ParameterDict()
        for k in knobs:
            self.params.add(parameter(k, self.spec, prior=(priors or {}).get(k)))
        self.imu_bias = imu_bias
        if imu_bias:
            self.params.add(sysid.Parameter("imu_bias_z", nominal=0.0, min_value=-1.0, max_value=1.0))
        model = self.build(self.params)
        self.dt = float(model.opt.timestep)
        self.datas = [mujoco.MjData(model) for _ in range(max(1, nthread))]
        self.evaluations = 0
        self.size: int | None = None        # the residuals' length, set by the subclass from the nominal

    def spec_of(self, params) -> mujoco.MjSpec:
        """The spec of a parameter set: the knobs' modifiers applied to a copy of the starting spec."""
        spec = self.spec.copy()
        for p in params.values():
            p.apply_modifier(spec)
        return spec

    def build(self, params) -> mujoco.MjModel:
        return self.spec_of(params).compile()

    def residuals(self, x: np.ndarray) -> np.ndarray:
        """(nres,) or (nres, k) for x (n,) or (n, k): the scaled residuals of each candidate."""
        X = x[:, None] if x.ndim == 1 else x
        models, biases, valid = [], [], []
        for col in X.T:
            p = self.params.copy()
            p.update_from_vector(col)
            try:
                models.append(self.build(p))
            except ValueError:       # e.g. an inertia that breaks A + B >= C: no such body, a rejected step
                valid.append(False)
                continue
            valid.append(True)
            biases.append(float(p["imu_bias_z"].value[0]) if self.imu_bias else 0.0)
        out = self._evaluate(models, biases) if models else []
        size = out[0].size if out else self.size
        assert size is not None     # set at construction from the nominal parameters, which build (above)
        it = iter(out)
        cols = [next(it) if ok else np.full(size, INVALID) for ok in valid]
        self.evaluations += X.shape[1]
        R = np.stack(cols, axis=1)
        return R[:, 0] if x.ndim == 1 else R

    def _evaluate(self, models, biases) -> list[np.ndarray]:
        raise NotImplementedError

    def __call__(self, x, params=None, **_):
        """The residual function of ``mujoco.sysid.optimize``: ``(x, params) -> ([residuals], None, None)``."""
        return [self.residuals(np.asarray(x, dtype=float))], None, None


class ForceProblem(_Problem):
    """Stage 1, the thrust: the body-z specific force the model makes at each logged state (its own
    accelerometer, the motors' lag state from the logged input) against the IMU's (plus its bias), over the
    flying rows (every ``every``-th); ``vicon_weight`` > 0 adds the one Vicon's velocity implies (off by
    default: its Savitzky-Golay derivative smooths the force like a lag, and biases the fitted lag and delay
    by as much as their intervals -- seen on synthetic flights). Identifies the thrust map, the motor lag
    and the delay; the per-motor gains are not seen by the total force (they are stage 2's)."""

    def __init__(self, spec, flights, knobs, *, every: int = 2, scales: Scales = Scales(), vicon_weight: float = 0.0,
                 fixed: dict | None = None, priors: dict | None = None, nthread: int = 2):
        super().__init__(spec, flights, knobs, imu_bias=True, fixed=fixed, priors=priors, nthread=nthread)
        self.rows = [np.flatnonzero(f.flying_mask)[::every] for f in self.flights]
        self.imu = np.concatenate([f.imu_acc[r, 2] for f, r in zip(self.flights, self.rows)])
        self.vicon = np.concatenate([specific_force_body(f.quat, vicon_acceleration(f.t, f.vel))[r, 2]
                                     for f, r in zip(self.flights, self.rows)])
        self.scale, self.vicon_weight = scales.specific_force, float(vicon_weight)
        self.size = self.residuals(self.params.as_vector()).size

    def _evaluate(self, models, biases):
        out = []
        for m, bias in zip(models, biases):
            r = Replayer(m, datas=self.datas)
            az = np.concatenate([r.specific_force(f, rows)[:, 2] for f, rows in zip(self.flights, self.rows)])
            parts = [(az + bias - self.imu) / self.scale]
            if self.vicon_weight > 0:
                parts.append(self.vicon_weight * (az - self.vicon) / self.scale)
            out.append(np.concatenate(parts))
        return out


class WindowProblem(_Problem):
    """Stage 2, the rotation (and the rest): open-loop windows of ``window`` s every ``stride`` s through the
    flying segments, from the logged state, sampled every ``sample`` s: position, velocity, attitude and body
    rate errors over their scales (module docstring). ``weights`` scale each quantity's share."""

    def __init__(self, spec, flights, knobs, *, window: float = 0.5, stride: float = 1.0, sample: float = 0.02,
                 scales: Scales = Scales(), weights=(1.0, 1.0, 1.0, 1.0), fixed: dict | None = None,
                 priors: dict | None = None, nthread: int = 2):
        super().__init__(spec, flights, knobs, imu_bias=False, fixed=fixed, priors=priors, nthread=nthread)
        self.scales, self.weights = scales, tuple(float(w) for w in weights)
        self.window, self.sample = float(window), float(sample)
        self.nstep = int(round(self.window / self.dt))
        every = int(round(self.sample / self.dt))
        self.sample_steps = np.arange(every, self.nstep + 1, every) - 1      # state after step j: t0 + (j+1) dt
        times = (self.sample_steps + 1) * self.dt
        self.starts = [window_starts(f, length=self.window, stride=stride) for f in self.flights]
        self.nwin = int(sum(len(t) for t in self.starts))
        self.T = _stack_truth([Truth.of(f, t0, times) for f, t0 in zip(self.flights, self.starts)])
        self.size = self.residuals(self.params.as_vector()).size

    def predict(self, models: list[mujoco.MjModel]):
        """Every window of every flight for each model in one ``mujoco.rollout`` call: (replayers, state
        (len(models) * nwin, nstep, nstate))."""
        from mujoco import rollout as mj_rollout
        reps = [Replayer(m, datas=self.datas) for m in models]
        x0, u = [], []
        for r in reps:
            for f, t0 in zip(self.flights, self.starts):
                if len(t0):
                    x0.append(r.initial_states(f, t0))
                    u.append(r.controls(f, t0, self.nstep))
        batch = [r.model for r in reps for _ in range(self.nwin)]
        state, _ = mj_rollout.rollout(batch, self.datas, np.concatenate(x0), np.concatenate(u))
        return reps, state

    def _evaluate(self, models, biases):
        reps, state = self.predict(models)
        return [self._residual(r, state[i * self.nwin:(i + 1) * self.nwin][:, self.sample_steps])
                for i, r in enumerate(reps)]

    def _residual(self, r: Replayer, s: np.ndarray) -> np.ndarray:
        sc, w, T = self.scales, self.weights, self.T
        nq = r.model.nq
        pos = s[..., 1 + r.qadr:1 + r.qadr + 3]
        quat = s[..., 1 + r.qadr + 3:1 + r.qadr + 7]
        quat = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
        vel = s[..., 1 + nq + r.vadr:1 + nq + r.vadr + 3]
        om = s[..., 1 + nq + r.vadr + 3:1 + nq + r.vadr + 6]
        return np.concatenate([(w[0] * (pos - T.pos) / sc.position).ravel(),
                               (w[1] * (vel - T.vel) / sc.velocity).ravel(),
                               (w[2] * rotation_error(T.quat, quat) / sc.attitude).ravel(),
                               (w[3] * (om - T.omega) / sc.rate).ravel()])


def _stack_truth(truths: list[Truth]) -> Truth:
    keep = [t for t in truths if len(t.t0)]
    return Truth(*(np.concatenate([getattr(t, k) for t in keep]) for k in ("t0", "pos", "vel", "quat", "omega",
                                                                            "imu_z")))
