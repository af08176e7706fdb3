"""Identify a thrust-motor quadrotor MJCF from real flights with ``mujoco.sysid`` (the ``mujoco[sysid]`` extra):
its parameters with bounds, residuals over MuJoCo rollouts, ``sysid.optimize`` (MuJoCo's Levenberg-Marquardt,
``mujoco.minimize``) and ``sysid.calculate_intervals`` (95 % confidence intervals from the Jacobian at the
optimum). Two stages (:mod:`mjquad.identification.problem`):

0. a first guess of the thrust map: a linear least-squares fit of the IMU's body-z specific force times
   the mass on sum(x^2), sum(x) and 4 (x the voltage-scaled duty with gamma = 1), the lag and delay at
   their literature-free starting values (``Config.start``);
1. the thrust map, motor lag and delay (and the IMU bias) on the specific force at the logged states;
2. the per-motor gains, the inertia and the yaw-moment coefficient on open-loop windows, the stage-1
   parameters fixed;

then 1 and 2 again (``Config.rounds``): the total thrust stage 1 fits depends on the gains of stage 2 (the
controller gives a weaker motor more duty, and the map is not linear). The estimates (and their intervals)
are the last round's, each from its own stage.

``Config.stages`` = ("thrust",) or ("rotation",) refits that stage alone from an already identified starting
model: no first guess (its values are the start), one round, and every other parameter of the default
stages kept as the starting model has it (each an :class:`Estimate` of stage "kept", its interval NaN: not
refitted). The relative bounds are about the starting model's values, so a rotation refit from an
identified model is best kept to the per-motor gains (absolute bounds).

The mass is not identified (the data see thrust over mass only): it stays the starting model's; so does Izz
(yaw sees the yaw-moment coefficient over Izz only: on synthetic flights the two trade). The physical
parameters are bounded about the starting (literature) model's values (``knobs.Knob.relative``). The result
is the starting spec with the identified values written in (``Identification.spec``) and one
:class:`Estimate` per parameter.
"""
from __future__ import annotations

import io
from dataclasses import dataclass, field

import mujoco
import numpy as np

from mjquad.errors import InputError
from mjquad.flightdata import Flight
from mjquad.identification import STAGES
from mjquad.identification.knobs import KNOBS, check_spec, size_history, vehicle_of
from mjquad.identification.problem import ForceProblem, WindowProblem, _Problem
from mjquad.vehicle.params import find_vehicle
from mjquad.vehicle.thrustmap import ThrustMap

#: the parameters of each stage by default
FORCE_KNOBS = ("thrust_a", "thrust_b", "thrust_c", "thrust_gamma", "motor_tau", "delay")
WINDOW_KNOBS = ("gain_m2", "gain_m3", "gain_m4", "Ixx", "Iyy", "yaw_coefficient")


@dataclass(frozen=True)
class Config:
    """What is identified and how. Times in s."""
    force_knobs: tuple = FORCE_KNOBS
    window_knobs: tuple = WINDOW_KNOBS
    start: tuple = (("motor_tau", 0.03), ("delay", 0.02))
    window: float = 0.5
    stride: float = 1.0
    sample: float = 0.02
    force_every: int = 2
    #: weight of Vicon's specific force beside the IMU's in stage 1 (ForceProblem; 0: the IMU alone, whose
    #: free bias leaves the thrust's mean level to the map's shape: with thrust_c fitted, undetermined)
    vicon_weight: float = 0.0
    max_iters: int = 60
    #: stage 1 then 2, this many times: stage 1 sees the total thrust, which depends on the gains stage 2 fits
    rounds: int = 2
    nthread: int = 2
    #: the stages run: both (from a first guess), or ("thrust",): stage 1 alone from the starting model
    stages: tuple = STAGES

    def __post_init__(self):
        for k in (*self.force_knobs, *self.window_knobs):
            if k not in KNOBS:
                raise InputError(f"unknown parameter {k!r}; expected one of {', '.join(KNOBS)}")
        if tuple(self.stages) not in (STAGES, *((s,) for s in STAGES)):
            raise InputError(f"stages must be {' '.join(STAGES)} (both) or one of them (that stage alone, from "
                             f"the starting model), got {' '.join(map(str, self.stages)) or 'none'}")
        if not (0 < self.sample <= self.window) or self.stride <= 0 or self.max_iters < 1 or self.rounds < 1:
            raise InputError("identification needs 0 < sample <= window, stride > 0, max_iters >= 1, rounds >= 1")
        if not (np.isfinite(self.vicon_weight) and self.vicon_weight >= 0):
            raise InputError(f"the Vicon weight must be a number >= 0, got {self.vicon_weight}")


@dataclass(frozen=True)
class Estimate:
    """One identified parameter: value, its 95 % confidence half-width (inf: not determined by the data),
    the starting value, the bounds searched, the unit, the stage that fitted it."""
    name: str
    value: float
    ci95: float
    start: float
    lo: float
    hi: float
    unit: str
    stage: str
    doc: str


@dataclass
class Stage:
    name: str
    residuals: int
    cost_start: float
    cost_end: float
    iterations: int
    evaluations: int
    log: str = ""
    extra: dict = field(default_factory=dict)


@dataclass
class Identification:
    spec: mujoco.MjSpec
    estimates: list[Estimate]
    stages: list[Stage]
    flights: list[str]
    mass: float
    config: Config
    extra: dict = field(default_factory=dict)


def initial_thrust_map(flights: list[Flight], mass: float, start: ThrustMap, *, fit_c: bool = True,
                       fit_gamma: bool = True) -> ThrustMap:
    """The linear least-squares first guess (module docstring, stage 0): a, b (and c when ``fit_c``) of the
    specific force times the mass; gamma = 1 when ``fit_gamma``, else the starting map's, as are the gains
    and v_ref (and c when it is not fitted)."""
    gamma = 1.0 if fit_gamma else start.gamma
    X, Y = [], []
    for f in flights:
        m = f.flying_mask
        x = f.pwm[m] / 65535.0 * (f.vbat[m, None] / start.v_ref) ** gamma
        cols = [(x * x).sum(1), x.sum(1)] + ([np.full(m.sum(), 4.0)] if fit_c else [])
        X.append(np.column_stack(cols))
        Y.append(mass * f.imu_acc[m, 2] - (0.0 if fit_c else 4.0 * start.c))
    X, Y = np.concatenate(X), np.concatenate(Y)
    if len(Y) < 10:
        raise InputError("the training flights have fewer than 10 flying rows: nothing to identify from")
    coef, *_ = np.linalg.lstsq(X, Y, rcond=None)
    c = float(coef[2]) if fit_c else start.c
    return ThrustMap(a=float(coef[0]), b=float(coef[1]), c=c, gamma=gamma, v_ref=start.v_ref, gains=start.gains)


def _kept(name: str, spec: mujoco.MjSpec) -> Estimate:
    """A knob not refitted (stage "kept"): the starting model's value, no interval (NaN)."""
    k, v = KNOBS[name], KNOBS[name].read(spec)
    return Estimate(name=name, value=v, ci95=float("nan"), start=v, lo=v, hi=v, unit=k.unit, stage="kept",
                    doc=k.doc)


def intervals(problem: _Problem, x: np.ndarray, r: np.ndarray) -> np.ndarray:
    """95 % confidence half-widths of the parameters at ``x`` (residual ``r``): ``sysid.calculate_intervals``
    on the finite-difference Jacobian in parameters scaled to order one (then scaled back)."""
    from mujoco import minimize, sysid
    lo, hi = problem.params.get_bounds()
    s = np.where(np.abs(x) > 0, np.abs(x), np.maximum(hi - lo, 1e-12) * 1e-2)

    def scaled(z):
        return problem.residuals(z * (s if z.ndim == 1 else s[:, None]))
    J, _ = minimize.jacobian_fd(scaled, (x / s)[:, None], r[:, None], np.finfo(float).eps ** 0.5, 0,
                                [(lo / s)[:, None], (hi / s)[:, None]])
    _, ci = sysid.calculate_intervals([r], J)
    return np.asarray(ci) * s


def _run(problem: _Problem, name: str, config: Config) -> tuple:
    from mujoco import sysid
    log = io.StringIO()
    x0 = problem.params.as_vector()
    r0 = problem.residuals(x0)
    opt, res = sysid.optimize(problem.params, problem, optimizer="mujoco", verbose=False,
                              max_iters=config.max_iters, x_scale="jac", output=log)
    x = opt.as_vector()
    r = problem.residuals(x)
    ci = intervals(problem, x, r)
    iters = sum(1 for line in log.getvalue().splitlines() if line.startswith("iter:"))
    stage = Stage(name=name, residuals=int(r.size), cost_start=float(0.5 * r0 @ r0), cost_end=float(0.5 * r @ r),
                  iterations=iters, evaluations=problem.evaluations, log=log.getvalue())
    return opt, ci, stage


def identify(spec: mujoco.MjSpec, flights: list[Flight], config: Config = Config()) -> Identification:
    """Identify the parameters of ``spec`` from ``flights`` (module docstring). Deterministic: the same
    inputs give the same result (no random choice anywhere)."""
    from mjquad.errors import ModelError
    try:
        check_spec(spec)
    except InputError:
        raise
    except (ValueError, ModelError) as exc:
        raise InputError(f"the starting model cannot be identified: {exc}") from None
    used = [f for f in flights if f.segments]
    if not used:
        raise InputError("none of the training flights has a flying segment")
    spec = spec.copy()
    model = spec.copy().compile()
    priors = {k: KNOBS[k].read(spec) for k in (*config.force_knobs, *config.window_knobs)}
    mass = float(model.body_subtreemass[find_vehicle(model).body])
    both = tuple(config.stages) == STAGES
    if both:
        tm = initial_thrust_map(used, mass, ThrustMap.from_model(model), fit_c="thrust_c" in config.force_knobs,
                                fit_gamma="thrust_gamma" in config.force_knobs)
        tm.write(spec)
        for k, v in config.start:
            KNOBS[k].write(spec, v)
    stages = []
    for _ in range(config.rounds if both else 1):
        estimates = []

        def record(opt, ci, stage_name):
            for (k, p), w in zip(opt.items(), ci):
                knob = KNOBS.get(k)
                estimates.append(Estimate(name=k, value=float(p.value[0]), ci95=float(w), start=float(p.nominal[0]),
                                          lo=float(p.min_value[0]), hi=float(p.max_value[0]),
                                          unit=knob.unit if knob else "m/s^2", stage=stage_name,
                                          doc=knob.doc if knob else "IMU body-z accelerometer bias (measurement)"))
                if knob:
                    knob.write(spec, float(p.value[0]))

        fitted = []
        if "thrust" in config.stages:
            fp = ForceProblem(spec, used, list(config.force_knobs), every=config.force_every, priors=priors,
                              vicon_weight=config.vicon_weight, nthread=config.nthread)
            opt, ci, st = _run(fp, "thrust (specific force)", config)
            record(opt, ci, st.name)
            st.extra = {"rows": int(fp.imu.size), "round": len(stages) // 2 + 1}
            stages.append(st)
            fitted += config.force_knobs
        if "rotation" in config.stages:
            wp = WindowProblem(spec, used, list(config.window_knobs), window=config.window, stride=config.stride,
                               sample=config.sample, priors=priors, nthread=config.nthread)
            opt, ci, st = _run(wp, "rotation (open-loop windows)", config)
            record(opt, ci, st.name)
            st.extra = {"windows": int(wp.nwin), "round": len(stages) // 2 + 1}
            stages.append(st)
            fitted += config.window_knobs
        if not both:            # the rest of what a full identification reports: as the starting model has it
            estimates += [_kept(k, spec) for k in dict.fromkeys((*FORCE_KNOBS, *WINDOW_KNOBS)) if k not in fitted]
    size_history(spec)
    final = ThrustMap.from_numeric(next(n.data for n in spec.numerics if n.name == "mjquad_thrust_map"))
    for a in vehicle_of(spec)[1]:
        a.ctrlrange = [0.0, final.max_thrust]
    return Identification(spec=spec, estimates=estimates, stages=stages, flights=[f.source for f in used],
                          mass=mass, config=config)
