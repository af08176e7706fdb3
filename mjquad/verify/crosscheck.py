"""Analytic models vs MuJoCo: named cases with explained tolerances (MODEL_AND_CONTROL.md §2.3-2.5, §8).

Every case compares one quantity, in one unit, between MuJoCo (assets/quadrotor.xml or ``model_path``) and an
independent reference: the closed-form numbers of §8, the analytic models of mjquad.vehicle.dynamics, the mixer, or
AnalyticPlant. The tolerance of each case is computed from the physics and the numerics, never picked to
pass; ``Case.why`` says how. The ingredients:

- Round-off floor: ``ULPS`` units in the last place of the largest term that enters the quantity (e.g.
  l kp Omega_max^2 / Ixx for an angular acceleration, g + 4 kp Omega_max^2 / m for a linear one).
- Rotor armature: the rotor hinges carry an armature A (a stand-in for an ideal speed-controlled motor) that
  couples them to the airframe's yaw: MuJoCo's yaw inertia is Izz - sum Jr^2 / (A + Jr), so its yaw
  acceleration is larger by the factor 1 / (1 - eps), eps = sum Jr^2 / ((A + Jr) Izz) (1.1e-9 here). The
  acceleration cases predict that factor exactly; the ideal RK4 trajectories allow eps * int |r - r0| dt.
- Discretisation: trajectories are run at the MJCF timestep h and at h / 2 with the same zero-order hold; a
  method of order p has error ~ 2^p / (2^p - 1) |X_h - X_h/2| (Richardson). The tolerance is ``MARGIN``
  times the sum of both plants' estimates (the estimate is the leading term only).
- Paper model (§2.4): its rate rows are the exact body-rate equations, so its only error is eta_dot := omega;
  the angle deviation is bounded by int |eta_dot - omega| dt along the true trajectory, an O(A^2) quantity.

Any airframe (``--model``): the inputs are carried from the default vehicle to the model's own hover
commands, directions, accelerations and control range, and the §8 closed forms give way to Newton-Euler with
the full inertia tensor where they do not apply (mjquad.verify.airframe). A case that does not apply is
skipped with the reason (``Case.skip``): the gyroscopic and armature cases need spinning rotor bodies, the
motor-lag cases and lagged trajectories need actuator dynamics, the paper-model trajectories a diagonal
inertia (the products the paper model and the controllers neglect are sized by :func:`neglected_inertia`).
The tolerances follow the same rules.

Foreign models (mjquad.verify.reference): the reference adds the model's fluid forces
where they are MuJoCo's inertia-box model on the vehicle's one rigid body (Menagerie's drones); where it cannot
(the ellipsoid model, fluid forces on rotor bodies) the cases on the vehicle's motion (``Case.motion``) are
skipped with the reason, and so they are when the vehicle touches the scene while hovering at their start.
Attitudes are compared on SO(3), by the geodesic angle (the paper-model cases, whose claim and bound are in
Euler coordinates, compare unwrapped Euler angles). The tolerances are derived for both plants' free flight: a
manoeuvre whose MuJoCo flights touch the scene (a floor the large doublets reach) is scaled down to the
largest size at which none of them does, and the detail says by how much.

Findings measured on MuJoCo 3.17.0 and 4.0.1 that shape the lagged cases: with the Euler and implicitfast
integrators MuJoCo's filterexact activation after one step is exactly c + (a - c) e^(-h/tau), with the thrust
held at the start-of-step activation, which is what AnalyticPlant does. With RK4 the stage activations drive the thrust
(a continuous lag inside the step), but the step's activation update passes the RK4-weighted act_dot through
filterexact's factor tau (1 - e^(-h/tau)) as well: the per-step gain is P(x) (1 - e^(-x)), x = h / tau,
P(x) = 1 - x/2 + x^2/6 - x^3/24, instead of 1 - e^(-x). The motor is then slower (tau_eff = 20.5 ms for
tau = 20 ms at h = 1 ms): a first-order error that vanishes as h -> 0, checked by the lagged RK4 cases.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from functools import partial
from pathlib import Path

import mujoco
import numpy as np

from mjquad.plant import AnalyticPlant, MujocoPlant, hover_state
from mjquad.vehicle import state as S
from mjquad.vehicle.dynamics import exact_derivative, paper_derivative
from mjquad.vehicle.params import QuadParams
from mjquad.verify.airframe import (
    D_SPEED,
    DELTA_W2,
    LARGE,
    SMALL,
    Airframe,
    Manoeuvre,
    rigid_accelerations,
    site_frames,
)
from mjquad.verify.reference import ReferencePlant, attitude_distance, fluid_accelerations, free_scale, scaled
from mjquad.verify.results import CaseResult, counts, format_neglected, ratio, summary, to_json, worst

EPS = float(np.finfo(float).eps)
#: Round-off floor, in units in the last place of the largest term of the quantity compared.
ULPS = 64
#: Factor on leading-order (Richardson) error estimates, for their neglected higher-order remainder.
MARGIN = 1.5
#: Largest relative yaw-inertia error the rotor armature may cause (eps above). The analytic model is the
#: limit A -> infinity; 1e-8 keeps the effect below 1e-8 rad per rad of yaw.
ARMATURE_BUDGET = 1e-8
DURATION = 1.0  # s, every open-loop trajectory
#: Order of MuJoCo's RK4 in a free body's attitude. MuJoCo 3 advances the quaternion by one exponential map
#: of the RK4-weighted angular velocity, which drops the second Magnus term h^3/12 w x dw/dt of each step:
#: second order whenever the rotation axis turns, a global error up to (h^2/12) int |w x dw/dt| dt (measured
#: on 3.17.0: the error falls 4x per halving of h). MuJoCo 4.0.1 is fourth order there.
MUJOCO_RK4_ORDER = 4 if int(mujoco.__version__.split(".")[0]) >= 4 else 2


def _always(ctx: Airframe) -> str | None:
    return None


@dataclasses.dataclass(frozen=True)
class Case:
    """One named comparison. run(ctx) -> (max_error, tolerance, detail), both numbers in ``unit``.

    The tolerance is computed when the case runs (from the vehicle, the timestep and the measured error
    estimates); ``why`` states the rule. ``skip(ctx)`` is the reason the case does not apply to an airframe
    (None: it applies), e.g. the gyroscopic cases on a model without rotor bodies. ``motion``: MuJoCo's side is
    the vehicle's motion (accelerations, trajectories), on which the model's fluid forces and contacts act too
    (:meth:`Airframe.free_motion`: skipped where the reference cannot model them); False for the cases that
    read the actuators alone (mixer, wrench, motor lag).
    """

    name: str
    description: str
    unit: str
    why: str
    run: Callable[[Airframe], tuple[float, float, str]]
    skip: Callable[[Airframe], str | None] = _always
    motion: bool = True


#: The run's vehicle and inputs (kept under its old name for callers of the private API).
_Context = Airframe
__all__ = ["CASES", "Case", "CaseResult", "Manoeuvre", "SMALL", "LARGE", "activation_gain", "counts",
           "expected_accelerations", "format_neglected", "format_table", "neglected_inertia", "ratio",
           "rk4_attitude_defect", "run_all", "summary", "to_json", "worst"]


def _floor(scale: float) -> float:
    return ULPS * EPS * scale


def _maxabs(a) -> float:
    return float(np.max(np.abs(a)))


# --- accelerations at one state (§8 rows, gyro rows, tilted hovers) --------------------------------------
@dataclasses.dataclass(frozen=True)
class _Accel:
    """X: paper state; speeds(ctx): per-rotor commands derived from the airframe (mjquad.verify.airframe);
    expected(p, d, delta): the §8 closed form ([ax, ay, az] world m/s^2, [dp, dq, dr] body rad/s^2) for the
    + layout with the differentials d, delta (other airframes: Newton-Euler, airframe.rigid_accelerations)."""

    X: tuple
    speeds: Callable[[Airframe], tuple]
    expected: Callable[[QuadParams, float, float], tuple]
    gyro: bool = True


def _state(**kw) -> tuple:
    X = hover_state()
    for k, v in kw.items():
        X[getattr(S, k.upper())] = v
    # the analytic models return Euler second derivatives; they equal the body angular accelerations
    # only where W = I with at most one rate (W' eta' = 0), or at rest
    n_rates = np.count_nonzero(X[[S.DPHI, S.DTHETA, S.DPSI]])
    assert n_rates == 0 or (n_rates == 1 and not np.any(X[[S.PHI, S.THETA]])), kw
    return tuple(X)


def _accelerations(ctx: Airframe, spec: _Accel) -> dict:
    p = ctx.params
    X, om = np.array(spec.X), np.array(spec.speeds(ctx))
    ctx.mj.gyro = spec.gyro
    ctx.mj.reset(X, om)
    ctx.mj.forward()
    qacc = ctx.mj.data.qacc[:6].copy()
    out = {"MuJoCo": (ctx.com_origin_shift(qacc), qacc[3:]), "speeds": om}
    for label, f in (("exact", exact_derivative), ("paper", paper_derivative)):
        dX = f(X, om, p, gyro=spec.gyro)
        out[label] = (dX[[S.DX, S.DY, S.DZ]], dX[[S.DPHI, S.DTHETA, S.DPSI]])
    if ctx.c2:
        lin, ang = (np.asarray(v, dtype=float) for v in spec.expected(p, ctx.d, ctx.delta))
        out["closed form"] = out["diagonal form"] = (lin, ang)
    else:
        out["closed form"] = rigid_accelerations(p, X, om, gyro=spec.gyro)
        # what the paper model (and the controllers) keep: the diagonal of J
        out["diagonal form"] = rigid_accelerations(p.replace(products=(0.0, 0.0, 0.0)), X, om, gyro=spec.gyro)
    return out


def _accel_run(spec: _Accel, part: str, ctx: Airframe) -> tuple[float, float, str]:
    res = ctx.once(("accel", id(spec)), lambda: _accelerations(ctx, spec))
    k = 0 if part == "linear" else 1
    ref, diag = res["closed form"][k], res["diagonal form"][k]
    # MuJoCo's yaw acceleration is larger by 1 / (1 - eps_arm) (hinge armature, module doc): predicted exactly
    mj_ref = ref.copy()
    if part == "angular":
        mj_ref[2] = ref[2] / (1.0 - ctx.eps_arm)
    if ctx.fluid_reference is not None:     # MuJoCo's fluid forces at that state (none at rest)
        mj_ref = mj_ref + fluid_accelerations(ctx.fluid_reference, ctx.params, np.array(spec.X))[k]
    errs = {"MuJoCo": _maxabs(res["MuJoCo"][k] - mj_ref),
            "exact": _maxabs(res["exact"][k] - ref), "paper": _maxabs(res["paper"][k] - diag)}
    tol = _floor(ctx.scale_linear() if part == "linear" else ctx.scale_angular())
    unit = "m/s^2" if part == "linear" else "rad/s^2"
    form = "closed form" if ctx.c2 else "Newton-Euler"
    detail = (f"{form} {np.array2string(ref, precision=6)} {unit}; |error| " +
              ", ".join(f"{k}: {v:.2e}" for k, v in errs.items()))
    if not ctx.c2:
        detail += (f" (paper vs its diagonal-inertia form); inputs "
                   f"{np.array2string(res['speeds'], precision=6)} {ctx.params.omega_unit}")
        if any(ctx.params.products):
            detail += f"; the diagonal inertia (paper model, controllers) misses {_maxabs(ref - diag):.3e} {unit}"
    if part == "angular" and ref[2] != 0.0 and ctx.eps_arm:
        detail += f"; armature effect on MuJoCo's yaw: {abs(mj_ref[2] - ref[2]):.3e} rad/s^2 (predicted)"
    return max(errs.values()), tol, detail


def _lin(ax=0.0, ay=0.0, az=0.0):
    return (ax, ay, az)


# closed-form pieces of §8 (w = hover speed, d the speed differential)
def _climb(p, k, d):  # z'' of k rotors at w + d or w - d in pairs, m/s^2
    return k * p.kp * d ** 2 / p.mass


def _tilt(p, angle):  # thrust m g tilted by angle: (horizontal, vertical - g), m/s^2
    return p.g * math.sin(angle), p.g * (math.cos(angle) - 1)


def _roll_acc(p, d):  # rad/s^2
    return 4 * p.arm * p.kp * p.hover_speed * d / p.Ixx


def _yaw_acc(p, d):  # rad/s^2, the yaw differential
    return 8 * p.kd * p.hover_speed * d / p.Izz


def _W(ctx):
    return tuple(float(w) for w in ctx.base)
def _YAW(ctx):
    return ctx.diff("yaw")
_BOTH = ("linear", "angular")
_GYRO = ("gyro_yaw_diff_pitch_rate", "gyro_yaw_diff_roll_rate", "gyro_off_pitch_rate")
_ACCEL_ROWS: tuple[tuple[str, str, _Accel, tuple[str, ...]], ...] = (
    ("hover_level", "Omega_i = w, level: all accelerations 0",
     _Accel(_state(), _W, lambda p, d, e: (_lin(), (0, 0, 0))), _BOTH),
    ("roll_diff", "(w, w-d, w, w+d): phi'' = 4 l kp w d / Ixx, psi'' = -2 kd d^2 / Izz, z'' = 2 kp d^2 / m",
     _Accel(_state(), lambda c: c.diff("roll"),
            lambda p, d, e: (_lin(az=_climb(p, 2, d)), (_roll_acc(p, d), 0, -2 * p.kd * d ** 2 / p.Izz))), _BOTH),
    ("roll_delta", "Omega_4^2 = w^2 + delta, Omega_2^2 = w^2 - delta: phi'' = 2 l kp delta / Ixx, rest 0",
     _Accel(_state(), lambda c: c.delta_diff("roll"),
            lambda p, d, e: (_lin(), (2 * p.arm * p.kp * e / p.Ixx, 0, 0))), _BOTH),
    ("pitch_diff", "(w+d, w, w-d, w): theta'' = 4 l kp w d / Iyy, psi'' = +2 kd d^2 / Izz, z'' = 2 kp d^2 / m",
     _Accel(_state(), lambda c: c.diff("pitch"),
            lambda p, d, e: (_lin(az=_climb(p, 2, d)),
                             (0, _roll_acc(p, d) * p.Ixx / p.Iyy, 2 * p.kd * d ** 2 / p.Izz))),
     _BOTH),
    ("yaw_diff", "(w+d, w-d, w+d, w-d): psi'' = 8 kd w d / Izz, z'' = 4 kp d^2 / m, Omega_r = -4 d",
     _Accel(_state(), _YAW, lambda p, d, e: (_lin(az=_climb(p, 4, d)), (0, 0, _yaw_acc(p, d)))), _BOTH),
    ("gyro_yaw_diff_pitch_rate", "yaw differential with theta' = 1 rad/s: phi'' = -a2 q Omega_r = +4 a2 d",
     _Accel(_state(dtheta=1.0), _YAW,
            lambda p, d, e: (_lin(az=_climb(p, 4, d)), (-p.a2 * 1.0 * (-4 * d), 0, _yaw_acc(p, d)))), ("angular",)),
    ("gyro_yaw_diff_roll_rate", "yaw differential with phi' = 1 rad/s: theta'' = a4 p Omega_r = -4 a4 d",
     _Accel(_state(dphi=1.0), _YAW,
            lambda p, d, e: (_lin(az=_climb(p, 4, d)), (0, p.a4 * 1.0 * (-4 * d), _yaw_acc(p, d)))), ("angular",)),
    ("gyro_off_pitch_rate", "as gyro_yaw_diff_pitch_rate with gyro=False: the gyroscopic term vanishes",
     _Accel(_state(dtheta=1.0), _YAW, lambda p, d, e: (_lin(az=_climb(p, 4, d)), (0, 0, _yaw_acc(p, d))),
            gyro=False),
     ("angular",)),
    ("tilt_theta", "hover speeds, theta = 0.1: x'' = g sin 0.1, z'' = g (cos 0.1 - 1)",
     _Accel(_state(theta=0.1), _W,
            lambda p, d, e: (_lin(ax=_tilt(p, 0.1)[0], az=_tilt(p, 0.1)[1]), (0, 0, 0))),
     _BOTH),
    ("tilt_phi", "hover speeds, phi = 0.1: y'' = -g sin 0.1, z'' = g (cos 0.1 - 1)",
     _Accel(_state(phi=0.1), _W,
            lambda p, d, e: (_lin(ay=-_tilt(p, 0.1)[0], az=_tilt(p, 0.1)[1]), (0, 0, 0))),
     _BOTH),
    ("tilt_phi_yaw", "hover speeds, phi = 0.1, psi = pi/2: x'' = +g sin 0.1, z'' = g (cos 0.1 - 1)",
     _Accel(_state(phi=0.1, psi=math.pi / 2), _W,
            lambda p, d, e: (_lin(ax=_tilt(p, 0.1)[0], ay=-_tilt(p, 0.1)[0] * math.cos(math.pi / 2),
                                  az=_tilt(p, 0.1)[1]), (0, 0, 0))), _BOTH),
)
_ACCEL_WHY = (f"round-off floor {ULPS} ulp of the largest term (l kp Omega_max^2/Ixx + 4 kd Omega_max^2/Izz "
              "for rad/s^2, g + 4 kp Omega_max^2/m for m/s^2; other layouts: max|J^-1| x the largest torque "
              "sum, g + sum of thrusts / m); MuJoCo's yaw value is predicted with the armature factor "
              "1/(1 - eps), so the comparison is exact up to round-off")


def expected_accelerations(name: str, params: QuadParams) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form accelerations of the acceleration case ``name`` (e.g. "roll_diff", §8) for a + layout
    vehicle with the default vehicle's differentials d = D_SPEED, delta = DELTA_W2:
    ([x'', y'', z''] world, m/s^2; [p', q', r'] body, rad/s^2)."""
    spec = next((s for n, _, s, _ in _ACCEL_ROWS if n == name), None)
    if spec is None:
        raise KeyError(f"no acceleration case '{name}' (known: {[n for n, *_ in _ACCEL_ROWS]})")
    lin, ang = spec.expected(params, D_SPEED, DELTA_W2)
    return np.asarray(lin, dtype=float), np.asarray(ang, dtype=float)


def _armature_run(ctx: Airframe) -> tuple[float, float, str]:
    spec = next(s for n, _, s, _ in _ACCEL_ROWS if n == "yaw_diff")
    res = ctx.once(("accel", id(spec)), lambda: _accelerations(ctx, spec))
    measured = float(1.0 - res["exact"][1][2] / res["MuJoCo"][1][2])
    return measured, ARMATURE_BUDGET, f"measured at the yaw differential; predicted sum Jr^2/((A+Jr) Izz) = {ctx.eps_arm:.4e}"


# --- mixer and rotor wrench -------------------------------------------------------------------------------
def _mixer_run(ctx: Airframe) -> tuple[float, float, str]:
    M, Minv = ctx.mixer.matrix, ctx.mixer.inverse
    e_id = _maxabs(M @ Minv - np.eye(4))
    tol = 4 * np.linalg.cond(M) * EPS
    if not ctx.c2:
        return e_id, tol, (f"|M M^-1 - I| = {e_id:.2e} (the §3 closed form is the + layout's; this airframe's "
                           "M comes from its site geometry, which the wrench cases check)")
    kp, kd = ctx.params.kp, ctx.params.kd
    a, b, c = 1 / (4 * kp), 1 / (2 * kp), 1 / (4 * kd)
    closed = np.array([[a, 0, b, c], [a, -b, 0, -c], [a, 0, -b, c], [a, b, 0, -c]])  # §3
    e_inv = _maxabs(Minv - closed) / _maxabs(closed)
    return max(e_id, e_inv), tol, f"|M M^-1 - I| = {e_id:.2e}; |M^-1 - §3 closed form| / max|M^-1| = {e_inv:.2e}"


def _wrenches(ctx: Airframe) -> dict:
    """Body-frame [F (3) N, tau (3) N m about the centre of mass] from MuJoCo's actuator forces and site
    geometry, from MuJoCo's qfrc_actuator on the free joint, and from the mixer, for seeded random commands
    at a tilted attitude."""
    m, d = ctx.mj.model, ctx.mj.data
    rng = np.random.default_rng(20240601)
    X = np.array(_state(phi=0.3, theta=-0.2, psi=1.0))
    out = {"geometry": [], "qfrc_actuator": [], "mixer": []}
    ctx.mj.gyro = True
    lo, hi = ctx.speed_range()
    c = np.array(ctx.params.com_offset)
    for _ in range(5):
        om = rng.uniform(lo, hi, 4)
        ctx.mj.reset(X, om)
        ctx.mj.forward()
        F, T = np.zeros(3), np.zeros(3)
        for Rs, pos, act in site_frames(ctx):
            f = d.actuator_force[act]
            Fi = Rs @ m.actuator_gear[act, :3] * f
            F += Fi
            T += Rs @ m.actuator_gear[act, 3:] * f + np.cross(pos, Fi)
        out["geometry"].append(np.r_[F, T])
        R = d.xmat[ctx.vehicle.body].reshape(3, 3)
        q = d.qfrc_actuator[:6]  # free joint: world force, body-frame torque about the body origin (§2.1)
        Fb, Tb = R.T @ q[:3], q[3:]
        if np.any(c):
            Tb = Tb - np.cross(c, Fb)       # about the centre of mass
        out["qfrc_actuator"].append(np.r_[Fb, Tb])
        U = ctx.mixer.body_wrench(om)
        out["mixer"].append(np.r_[0.0, 0.0, U[0], U[1:]])
    return {k: np.array(v) for k, v in out.items()}


def _wrench_run(part: str, ctx: Airframe) -> tuple[float, float, str]:
    W = ctx.once("wrench", lambda: _wrenches(ctx))
    sl = slice(0, 3) if part == "force" else slice(3, 6)
    ref = W["mixer"][:, sl]
    errs = {k: _maxabs(W[k][:, sl] - ref) for k in ("geometry", "qfrc_actuator")}
    return max(errs.values()), _floor(ctx.scale_wrench(part)), ", ".join(f"{k} vs M w: {v:.2e}" for k, v in errs.items())


# --- motor lag: one activation step response -------------------------------------------------------------
def activation_gain(x: float, integrator: str) -> float:
    """Fraction of the gap (ctrl - act) that MuJoCo's filterexact activation closes in one step, x = h / tau.

    euler / implicitfast: the exact 1 - e^-x. rk4: the RK4-weighted act_dot, (ctrl - act) P(x) / tau with
    P(x) = 1 - x/2 + x^2/6 - x^3/24, is passed through filterexact's tau (1 - e^-x) again (measured on
    MuJoCo 3.17.0 and 4.0.1; see the module doc): P(x) (1 - e^-x).
    """
    exact = -math.expm1(-x)
    if integrator == "rk4":
        return (1 - x / 2 + x * x / 6 - x ** 3 / 24) * exact
    return exact


def _lag_run(integrator: str, ctx: Airframe) -> tuple[float, float, str]:
    p = ctx.params
    plant = MujocoPlant(ctx.model_path, integrator=integrator)
    (w0, w1), n = ctx.speed_range(), 60
    plant.reset(hover_state(), np.full(4, w0))
    got = []
    for _ in range(n):
        plant.step(np.full(4, w1))
        got.append(plant.rotor_speeds[0])
    x = plant.timestep / p.motor_tau
    exact_gain = activation_gain(x, "implicitfast")
    gain = activation_gain(x, integrator)
    k = np.arange(1, n + 1)
    a0, c = w0 ** 2, w1 ** 2
    pred = np.sqrt(c + (a0 - c) * (1 - gain) ** k)
    exact = np.sqrt(c + (a0 - c) * np.exp(-k * x))
    err = _maxabs(np.array(got) - pred)
    detail = (f"per-step gain {gain:.7f} (exact filter {exact_gain:.7f}); deviation from the exact lag "
              f"{_maxabs(np.array(got) - exact):.3e} rad/s; tau_eff = {-plant.timestep / math.log(1 - gain) * 1e3:.3f} ms "
              f"for tau = {p.motor_tau * 1e3:.3f} ms")
    return err, _floor(float(w1)), detail      # w1 a rotor speed (needs_lag: not a body wrench's (4,) range)


# --- open-loop trajectories (the doublets: mjquad.verify.airframe.Manoeuvre) ----------------------------
def _fly(ctx: Airframe, kind: str, man: Manoeuvre, ideal: bool, integrator: str | None, sub: int):
    """(X (n+1, 12), rotor speeds (n+1, 4)) at the control instants k h, physics step h / sub; the manoeuvre
    carried to the airframe, scaled into its control range (Airframe.fit) and to where MuJoCo's flights are
    free (:func:`_fitted`)."""
    return _run(ctx, kind, _fitted(ctx, man)[0], ideal, integrator, sub)[:2]


def _run(ctx: Airframe, kind: str, man: Manoeuvre, ideal: bool, integrator: str | None, sub: int):
    """(X, W, touched) of one flight of the manoeuvre as given; touched: MuJoCo found a contact or another
    constraint at some step (always False for the analytic models)."""
    def run():
        h = ctx.h / sub
        if kind == "mujoco":
            plant = MujocoPlant(ctx.model_path, ideal=ideal, integrator=integrator)
            plant.model.opt.timestep = h
            plant.timestep = h
        else:
            plant = ReferencePlant(ctx.params, fluid=ctx.fluid_reference, model=kind, ideal=ideal, timestep=h)
        plant.reset(hover_state())
        n = round(DURATION / ctx.h)
        X, W = np.empty((n + 1, S.SIZE)), np.empty((n + 1, 4))
        X[0], W[0] = plant.state, plant.rotor_speeds
        touched = False
        for k in range(n):
            om = ctx.speeds(man, k * ctx.h)
            for _ in range(sub):
                plant.step(om)
                if isinstance(plant, MujocoPlant):      # kind == "mujoco"
                    touched = touched or plant.data.ncon > 0 or plant.data.nefc > 0
            X[k + 1], W[k + 1] = plant.state, plant.rotor_speeds
        return X, W, touched
    return ctx.once(("fly", kind, man.name, ideal, integrator, sub), run)


def _fitted(ctx: Airframe, man: Manoeuvre) -> tuple[Manoeuvre, float]:
    """(the manoeuvre as flown, the factor that keeps MuJoCo's flights of it free). Airframe.fit carries it to the
    airframe and into its control range; then, on a model where anything can touch the vehicle, its doublets
    are scaled down to the largest size at which none of its MuJoCo flights (every integrator and motor of
    the cases that fly it, at h and h / 2) touches the scene (:func:`mjquad.verify.reference.free_scale`): the
    tolerances are derived for both plants' free flight. The factor is 1.0 when the full size is free, NaN
    when even the hovering flight touches (the detail says so; a vehicle touching at the start is skipped by
    Airframe.free_motion)."""
    fit = ctx.fit(man)
    if not ctx.can_touch:
        return fit, 1.0
    runs = sorted({(ideal, integ) for m, _, integ, ideal, _ in TRAJECTORIES if m.name == man.name})

    def touches(factor: float) -> bool:
        flown = fit if factor == 1.0 else scaled(fit, factor)
        return any(_run(ctx, "mujoco", flown, ideal, integ, sub)[2] for ideal, integ in runs for sub in (1, 2))

    def search():
        factor = free_scale(touches)
        if factor is None:
            return fit, math.nan
        return (fit if factor == 1.0 else scaled(fit, factor)), factor
    return ctx.once(("free", man.name), search)


_QUANTITY = {"attitude": ([S.PHI, S.THETA, S.PSI], "rad"), "position": ([S.Z, S.X, S.Y], "m"),
             "rotors": (None, "rad/s")}


def _pick(XW, quantity: str) -> np.ndarray:
    idx = _QUANTITY[quantity][0]
    return XW[1] if idx is None else XW[0][:, idx]


def _distance(a, b, quantity: str, *, euler: bool = False) -> float:
    """Largest distance over the flight between two runs (X, W) in the quantity: attitudes on SO(3), the geodesic
    angle (:func:`mjquad.verify.reference.attitude_distance`), or with euler=True the largest difference of
    the Euler angles, each unwrapped along the flight (the paper model's comparisons: its claim and its bound
    are in Euler coordinates); positions and rotor speeds component by component."""
    if quantity == "attitude" and not euler:
        return float(np.max(attitude_distance(a[0], b[0])))
    if quantity == "attitude":
        return _maxabs(np.unwrap(_pick(a, quantity), axis=0) - np.unwrap(_pick(b, quantity), axis=0))
    return _maxabs(_pick(a, quantity) - _pick(b, quantity))


def _richardson(ctx, kind, man, ideal, integrator, quantity, *, euler: bool = False) -> float:
    """Leading-order error estimate of one plant at step h, from the run at h / 2 (distance as :func:`_distance`)."""
    order = 1 if not ideal or (kind == "mujoco" and integrator != "rk4") else 4
    if kind == "mujoco" and order == 4:
        order = MUJOCO_RK4_ORDER
    a = _fly(ctx, kind, man, ideal, integrator, 1)
    b = _fly(ctx, kind, man, ideal, integrator, 2)
    return 2 ** order / (2 ** order - 1) * _distance(a, b, quantity, euler=euler)


def _body_rates(X: np.ndarray) -> np.ndarray:
    W = S.euler_rate_matrix(X[:, S.PHI], X[:, S.THETA])
    return np.einsum("nij,nj->ni", W, X[:, [S.DPHI, S.DTHETA, S.DPSI]])


def rk4_attitude_defect(X: np.ndarray, dt: float, h: float) -> float:
    """Bound on the attitude error MuJoCo 3's RK4 adds (MUJOCO_RK4_ORDER), rad: (h^2/12) int |w x dw/dt| dt
    along X ((n+1, 12) states dt s apart, body rates w) at physics step h, s; 0.0 on MuJoCo 4, whose RK4
    keeps that term."""
    if MUJOCO_RK4_ORDER == 4:
        return 0.0
    w = _body_rates(X)
    c = np.linalg.norm(np.cross(w, np.gradient(w, dt, axis=0)), axis=1)
    return h * h / 12 * float(_integral(c, dt)[-1])


def _integral(y: np.ndarray, h: float) -> np.ndarray:
    """Cumulative trapezoid integral along axis 0."""
    return np.concatenate([np.zeros((1,) + y.shape[1:]), np.cumsum(0.5 * h * (y[1:] + y[:-1]), axis=0)])


def _armature_bias(ctx: Airframe, run, quantity: str) -> float:
    """Allowance for MuJoCo's yaw-inertia deficit eps along a trajectory: yaw off by eps int |r - r0| dt
    (rad); a heading error turns the horizontal thrust acceleration a_h, so positions are off by at most
    that times max a_h T^2 / 2 (m); rotor speeds are not affected."""
    X, W = run
    r = _body_rates(X)[:, 2]
    yaw = ctx.eps_arm * float(_integral(np.abs(r - r[0]), ctx.h)[-1])
    if quantity == "attitude":
        return yaw
    if quantity == "position":
        p = ctx.params
        a_h = p.kp * np.sum(W ** 2 * np.asarray(p.thrust_scale), axis=1) / p.mass * np.sqrt(1 - (np.cos(X[:, S.PHI]) * np.cos(X[:, S.THETA])) ** 2)
        return yaw * float(np.max(a_h)) * DURATION ** 2 / 2
    return 0.0


def _traj_run(man: Manoeuvre, ref: str, integrator: str, ideal: bool, quantity: str,
              ctx: Airframe) -> tuple[float, float, str]:
    mj = _fly(ctx, "mujoco", man, ideal, integrator, 1)
    an = _fly(ctx, ref, man, ideal, None, 1)
    euler = ref == "paper"
    err = _distance(mj, an, quantity, euler=euler)
    est_mj = _richardson(ctx, "mujoco", man, ideal, integrator, quantity, euler=euler)
    est_an = _richardson(ctx, ref, man, ideal, None, quantity, euler=euler)
    bias = _armature_bias(ctx, mj, quantity)
    n = len(mj[0]) - 1
    floor = n * EPS * max(_maxabs(_pick(mj, quantity)), 1.0)
    tol = MARGIN * (est_mj + est_an + bias) + floor
    start = tuple(np.broadcast_to(q[:1], q.shape) for q in an)
    extent = _distance(an, start, quantity, euler=euler)
    detail = (f"max excursion {extent:.3g} {_QUANTITY[quantity][1]}"
              f"{' (geodesic angle on SO(3))' if quantity == 'attitude' and not euler else ''}; error estimates "
              f"MuJoCo {est_mj:.2e}, {ref} {est_an:.2e}; armature bias {bias:.2e}{_regime(ctx, man)}")
    if ref == "paper":
        # the paper's rate rows are the exact body-rate equations, so its angles are int omega dt and the
        # deviation int (eta_dot - omega) dt is bounded by int |eta_dot - omega| dt
        g = mj[0][:, [S.DPHI, S.DTHETA, S.DPSI]] - _body_rates(mj[0])
        bound = float(np.max(_integral(np.abs(g), ctx.h)[-1]))
        tol += bound
        detail += f"; kinematic bound int |eta_dot - omega| dt = {bound:.2e} rad"
    return err, tol, detail


def _paper_identity_run(man: Manoeuvre, ctx: Airframe) -> tuple[float, float, str]:
    """(eta_MuJoCo - eta_paper) vs int (eta_dot - omega) dt along MuJoCo's trajectory (trapezoid)."""
    mj = _fly(ctx, "mujoco", man, True, "rk4", 1)
    pa = _fly(ctx, "paper", man, True, None, 1)
    ang = [S.PHI, S.THETA, S.PSI]
    g = mj[0][:, [S.DPHI, S.DTHETA, S.DPSI]] - _body_rates(mj[0])
    pred = _integral(g, ctx.h)
    dev = np.unwrap(mj[0][:, ang], axis=0) - np.unwrap(pa[0][:, ang], axis=0)
    err = _maxabs(dev - pred)
    # trapezoid error ~ h^2: estimate it from the same rule on every other sample (2h), over even instants
    quad = _maxabs(pred[::2] - _integral(g[::2], 2 * ctx.h)) / 3
    est = (_richardson(ctx, "mujoco", man, True, "rk4", "attitude", euler=True)
           + _richardson(ctx, "paper", man, True, None, "attitude", euler=True))
    tol = MARGIN * (quad + est + _armature_bias(ctx, mj, "attitude")) + len(g) * EPS
    return err, tol, (f"deviation up to {_maxabs(dev):.3e} rad; trapezoid error estimate {quad:.2e} rad, "
                      f"integration estimates {est:.2e} rad")


def _regime(ctx: Airframe, man: Manoeuvre) -> str:
    """The detail's note when the doublets were scaled down to keep MuJoCo's flights free (:func:`_fitted`)."""
    factor = _fitted(ctx, man)[1]
    if factor == 1.0:
        return ""
    if math.isnan(factor):
        return ("; MuJoCo's flight touches the scene even without the doublets (hovering from the start): the "
                "comparison is not of free flight")
    return (f"; doublets scaled x{factor:.4f} so that MuJoCo's flights stay free (at full size they touch the "
            "scene: contact forces are in neither reference, and the tolerance is derived for free flight)")


#: The open-loop trajectories: (manoeuvre, analytic reference, MuJoCo integrator, ideal motors, quantities).
TRAJECTORIES = (
    (SMALL, "exact", "rk4", True, ("attitude", "position")),
    (LARGE, "exact", "rk4", True, ("attitude", "position")),
    (SMALL, "exact", "implicitfast", True, ("attitude", "position")),
    (SMALL, "exact", "implicitfast", False, ("attitude", "position", "rotors")),
    (SMALL, "exact", "rk4", False, ("attitude", "position", "rotors")),
    (SMALL, "paper", "rk4", True, ("attitude",)),
)


def _traj_cases() -> list[Case]:
    out = []
    for man, ref, integ, ideal, quantities in TRAJECTORIES:
        for q in quantities:
            motors = "ideal" if ideal else "lagged"
            name = f"traj_{man.name}_{integ}_{motors}" + ("_paper" if ref == "paper" else "") + f"_{q}"
            why = (f"{MARGIN} x (Richardson estimates of both plants' step-h error from runs at h/2 "
                   f"+ armature bias eps int |r - r0| dt) + n eps round-off")
            if ref == "paper":
                why += " + the kinematic bound int |eta_dot - omega| dt of the paper model (§2.5: O(A^2))"
            desc = (f"{DURATION:g} s open loop, {man.name} doublets, MuJoCo {integ} vs AnalyticPlant({ref}), "
                    f"{motors} motors: {q}")
            out.append(Case(name, desc, _QUANTITY[q][1], why, partial(_traj_run, man, ref, integ, ideal, q),
                            _traj_skip(ref, ideal)))
    return out


def _traj_skip(ref: str, ideal: bool) -> Callable[[Airframe], str | None]:
    if not ideal:
        return Airframe.needs_lag
    return Airframe.needs_diagonal if ref == "paper" else _always


def _build_cases() -> tuple[Case, ...]:
    cases = []
    for name, desc, spec, parts in _ACCEL_ROWS:
        for part in parts:
            unit = "m/s^2" if part == "linear" else "rad/s^2"
            cases.append(Case(f"{name}_{part}", f"{desc} ({part}; MuJoCo, exact, paper vs closed form)", unit,
                              _ACCEL_WHY, partial(_accel_run, spec, part),
                              Airframe.needs_rotors if name in _GYRO else
                              Airframe.needs_rotor_channel if name == "roll_delta" else _always))
    cases += [
        Case("rotor_armature", "relative yaw-inertia error of MuJoCo's airframe from the rotor-hinge armature",
             "ratio", f"budget {ARMATURE_BUDGET:g}: the analytic model is the limit A -> infinity", _armature_run,
             Airframe.needs_rotors),
        Case("mixer_inverse", "M M^-1 = I and M^-1 = the §3 closed form", "ratio",
             "4 cond(M) eps: the forward-error bound of a backward-stable 4 x 4 inversion", _mixer_run,
             motion=False),
        Case("wrench_force", "body force from actuator forces x gear at the hub sites, and from qfrc_actuator, "
             "vs [0, 0, U1] of the mixer (5 seeded speed sets, tilted)", "N",
             f"round-off floor {ULPS} ulp of 4 kp Omega_max^2", partial(_wrench_run, "force"), motion=False),
        Case("wrench_torque", "body torque (site geometry, qfrc_actuator) vs [l U2, l U3, U4] of the mixer", "N m",
             f"round-off floor {ULPS} ulp of 4 kp Omega_max^2 (l + kd/kp)", partial(_wrench_run, "torque"),
             motion=False),
        Case("motor_lag_implicitfast", "60-step activation response, MuJoCo implicitfast vs the exact first-order "
             "lag (what AnalyticPlant integrates)", "rad/s", f"{ULPS} ulp of Omega",
             partial(_lag_run, "implicitfast"), Airframe.needs_lag, motion=False),
        Case("motor_lag_rk4", "60-step activation response, MuJoCo RK4 vs the gain P(x)(1 - e^-x) its RK4 applies "
             "(module doc)", "rad/s", f"{ULPS} ulp of Omega", partial(_lag_run, "rk4"), Airframe.needs_lag,
             motion=False),
    ]
    cases += _traj_cases()
    cases.append(Case(f"traj_{SMALL.name}_rk4_ideal_paper_kinematics",
                      f"{DURATION:g} s open loop, {SMALL.name} doublets: eta_MuJoCo - eta_paper = "
                      "int (eta_dot - omega) dt (the paper's only error is eta_dot := omega)", "rad",
                      f"{MARGIN} x (trapezoid h^2 error estimated at 2h + Richardson estimates + armature bias)",
                      partial(_paper_identity_run, SMALL), Airframe.needs_diagonal))
    return tuple(cases)


CASES: tuple[Case, ...] = _build_cases()


def run_all(model_path: str | Path | None = None, *, names: list[str] | None = None) -> list[CaseResult]:
    """Run every case (or those named) on the MJCF at model_path (default assets/quadrotor.xml); a case that
    does not apply to the airframe (Case.skip) is returned skipped, with its reason as detail.

    Raises mjquad.errors.ModelError (an InputError) when the file is missing or not a valid vehicle.
    """
    ctx = Airframe(model_path)
    chosen = [c for c in CASES if names is None or c.name in names]
    results = []
    for case in chosen:
        # the per-rotor channel is sqrt(ctrl): rad/s for Omega^2 motors, sqrt(N) for thrust motors
        unit = ctx.params.omega_unit if case.unit == "rad/s" else case.unit
        reason = case.skip(ctx) or (ctx.free_motion() if case.motion else None)
        if reason is not None:
            results.append(CaseResult(case.name, math.nan, math.nan, unit, False, reason, skipped=True))
            continue
        err, tol, detail = case.run(ctx)
        err, tol = float(err), float(tol)
        results.append(CaseResult(case.name, err, tol, unit, bool(np.isfinite(err) and err <= tol), detail))
    return results


def neglected_inertia(model_path: str | Path | None = None) -> dict:
    """What the controllers (and the paper model) neglect by cancelling the diagonal of the inertia tensor only:

    {"products": [Ixy, Ixz, Iyz] kg m^2, "coupling": max over the body axes of |(J^-1 - diag(J)^-1) e_j| /
    |diag(J)^-1 e_j| (the off-diagonal angular acceleration a pure torque causes, relative to the diagonal
    one), "attitude_rad", "position_m": the largest difference over the 1 s large doublets (carried to this
    airframe) between the exact model with the full J and with its diagonal, RK4 at the model's timestep,
    ideal motors}. All 0 for a diagonal tensor. "fluid": MuJoCo's fluid forces on the vehicle, which the
    controllers neglect too (mjquad.vehicle.fluid.FluidForces.as_dict, with "reference": how the cross-check's
    analytic reference treats them), None without."""
    ctx = Airframe(model_path)
    p = ctx.params
    out = {"products": list(p.products), "coupling": 0.0, "attitude_rad": 0.0, "position_m": 0.0, "fluid": None}
    if ctx.fluid is not None:
        out["fluid"] = ctx.fluid.as_dict(p.mass * p.g)
        out["fluid"]["reference"] = ("in the analytic reference (the same inertia-box model)"
                                     if ctx.fluid_reference is not None else
                                     f"not in the analytic reference ({ctx.fluid.modelled}): the cases on the "
                                     "vehicle's motion are skipped")
    if not any(p.products):
        return out
    J, D = p.inertia, np.diag(np.diag(p.inertia))
    off = np.linalg.inv(J) - np.linalg.inv(D)
    out["coupling"] = float(max(_maxabs(off[:, j]) / _maxabs(np.linalg.inv(D)[:, j]) for j in range(3)))
    runs = [_fly_params(ctx, q, LARGE) for q in (p, p.replace(products=(0.0, 0.0, 0.0)))]
    out["attitude_rad"] = _distance(runs[0], runs[1], "attitude")
    out["position_m"] = _distance(runs[0], runs[1], "position")
    return out


def _fly_params(ctx: Airframe, params: QuadParams, man: Manoeuvre):
    """(X, W) of AnalyticPlant(exact, ideal) with ``params`` along the fitted manoeuvre at step h."""
    man = ctx.fit(man)
    plant = AnalyticPlant(params, model="exact", ideal=True, timestep=ctx.h)
    plant.reset(hover_state())
    n = round(DURATION / ctx.h)
    X, W = np.empty((n + 1, S.SIZE)), np.empty((n + 1, 4))
    X[0], W[0] = plant.state, plant.rotor_speeds
    for k in range(n):
        plant.step(ctx.speeds(man, k * ctx.h))
        X[k + 1], W[k + 1] = plant.state, plant.rotor_speeds
    return X, W


def format_table(results: list[CaseResult], *, verbose: bool = False) -> str:
    """Fixed-width table: case, max error with unit, tolerance with unit, pass (yes / NO / skipped: reason),
    and the details if verbose."""
    why = {c.name: c.why for c in CASES}
    desc = {c.name: c.description for c in CASES}
    w = max([len(r.name) for r in results] + [4])
    lines = [f"{'case':<{w}}  {'max error':<19}  {'tolerance':<19}  pass"]
    for r in results:
        if r.skipped:
            lines.append(f"{r.name:<{w}}  {'-':<19}  {'-':<19}  skipped: {r.detail}")
            continue
        lines.append(f"{r.name:<{w}}  {f'{r.max_error:.3e} {r.unit}':<19}  {f'{r.tolerance:.3e} {r.unit}':<19}  "
                     f"{'yes' if r.passed else 'NO'}")
        if verbose:
            lines.append(f"{'':<{w}}    {desc.get(r.name, '')}")
            lines.append(f"{'':<{w}}    {r.detail}")
            lines.append(f"{'':<{w}}    tolerance: {why.get(r.name, '')}")
    return "\n".join(lines)
