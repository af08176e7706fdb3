"""The comparison study: which flights to fly (as FlightJobs), and the numbers made from them.

Parts, each a set of jobs run through one Executor:

- ``steps``: the paper's unit steps (phi, theta, psi, z; Figs. 2-4 and 10-12) on the ideal plant (the
  paper's: no motor lag, control every physics step) and the default plant (motor lag, 500 Hz), for
  back-stepping with the GA gains ("ga"), IOFL with the same numbers ("iofl-same"), IOFL with the mapped
  gains ("iofl-mapped"), the fuzzy scheduler on the GA gains ("fuzzy") and the hand-tuned gains ("fixed");
  plus back-stepping vs mapped IOFL on the analytic model (identity check off MuJoCo).
- ``sweep``: the same unit steps with the stepped channel's pair set to (k, k) for k in a list (the other
  channels keep the GA gains), for "bs", "iofl-same" and "fuzzy", on both plants: where a margin flips.
- ``integrator``: the ideal plant's unit steps again with MuJoCo's RK4 integrator instead of the model's
  ``implicitfast`` (preset "ideal-rk4"), for ga, iofl-same and fuzzy: how much of an ISE is the integrator.
- ``robust``: the Monte-Carlo of :mod:`mjquad.study.robust` for the tuners of :data:`TUNERS` (the paper's
  fixed, ga, fuzzy and iofl, i.e. IOFL with the same numbers as the GA gains; and, when the config has
  robust gains, robust, fuzzy-robust, ibs, ibs-fixed, lqr, se3; when it has robust integral gains,
  ibs-robust and fuzzy-ibs-robust), on the helix and on the step set.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from mjquad.controllers.gains import DEFAULT_BACKSTEPPING, DEFAULT_POSITION
from mjquad.errors import InputError, check_seed
from mjquad.plant.conditions import FlightConditions
from mjquad.study import margins, robust
from mjquad.study.jobs import FUZZY, INNER, FlightJob, Vehicle, run_jobs

STEPS = robust.STEP_SET
STEP_PLANTS = ("ideal", "default")
#: label -> (method, which base gains: "ga" file or "fixed" hand-tuned defaults)
STEP_METHODS = {"ga": ("bs", "ga"), "iofl-same": ("iofl-same", "ga"), "iofl-mapped": ("iofl-mapped", "ga"),
                "fuzzy": ("fuzzy", "ga"), "fixed": ("bs", "fixed")}
SWEEP_METHODS = ("bs", "iofl-same", "fuzzy")
#: Monte-Carlo tuners: label -> (method, base gains: "ga" file, "robust" file, "ibs-robust" the robust
#: integral back-stepping file (its k and integral gains), "fixed" hand-tuned defaults, or "none" for the
#: baselines with their own gains). The paper's four come first.
TUNERS = {"fixed": ("bs", "fixed"), "ga": ("bs", "ga"), "fuzzy": ("fuzzy", "ga"), "iofl": ("iofl-same", "ga"),
          "robust": ("bs", "robust"), "fuzzy-robust": ("fuzzy", "robust"), "ibs": ("ibs", "robust"),
          "ibs-fixed": ("ibs", "fixed"), "lqr": ("lqr", "none"), "se3": ("se3", "none"),
          "ibs-robust": ("ibs", "ibs-robust"), "fuzzy-ibs-robust": ("fuzzy-ibs", "ibs-robust")}
#: Steps re-flown on the RK4 ideal plant (the integrator check).
INTEGRATOR_METHODS = ("ga", "iofl-same", "fuzzy")
#: Vehicles per batch of the plain-numpy baselines (their per-step cost is mostly Python overhead).
NUMPY_CHUNK = 26


@dataclasses.dataclass(frozen=True)
class StudyConfig:
    """k, position: the GA gains (8,) and position gains (4,).  runs: Monte-Carlo runs of each random
    condition.  step_horizon, helix_horizon: s.  sweep_k: the (k, k) pairs of the sweep.  seed: of every
    draw.  chunk: vehicles per batch.  conditions, sets: subsets of the robustness study.  model: MJCF
    file (None: assets/quadrotor.xml).  vehicle: the perturbations and disturbances the paper's comparisons
    (the steps and the sweep, on the MuJoCo plants) fly with (compare.py's --mass-scale, ... options; the
    ideal plant keeps no motor lag whatever --motor-tau says, the analytic identity check and the
    robustness Monte-Carlo, which has its own conditions, fly without them).  sensing: (sensor model,
    estimator) the same flights (the steps, their RK4 check and the sweep; not the analytic identity check nor
    the robustness Monte-Carlo) fly on an estimate with (compare.py's --sensors, --estimator), or None."""

    k: tuple
    position: tuple = DEFAULT_POSITION
    runs: int = 50
    step_horizon: float = 5.0
    helix_horizon: float = 15.0
    sweep_k: tuple = (1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0)
    seed: int = 0
    chunk: int = 8
    conditions: tuple = robust.DEFAULT_CONDITIONS
    sets: tuple = tuple(robust.SETS)
    model: str | None = None
    vehicle: FlightConditions = FlightConditions()
    k_robust: tuple | None = None
    position_robust: tuple | None = None
    k_ibs: tuple | None = None
    integral_ibs: tuple | None = None
    sensing: tuple | None = None

    def __post_init__(self):
        if self.k_robust is not None and len(self.k_robust) != 8:
            raise InputError("the robust gains need 8 numbers k")
        if (self.k_ibs is None) != (self.integral_ibs is None) or (
                self.k_ibs is not None and self.integral_ibs is not None
                and (len(self.k_ibs) != 8 or len(self.integral_ibs) != 6)):
            raise InputError("the robust integral gains need 8 numbers k and 6 integral gains")
        if len(self.k) != 8 or len(self.position) != 4:
            raise InputError("the study needs 8 gains k and 4 position gains")
        if int(self.runs) < 1:
            raise InputError(f"runs must be >= 1, got {self.runs}")
        object.__setattr__(self, "seed", check_seed(self.seed))
        for c in self.conditions:
            if c not in robust.CONDITION_NAMES:
                raise InputError(f"unknown condition '{c}'; expected one of "
                                 f"{', '.join(robust.CONDITION_NAMES)}")
        from mjquad.vehicle.params import QuadParams
        if QuadParams.from_mjcf(self.model).wrench:
            raise InputError(f"{self.model}: the study reproduces the paper's four-rotor comparisons (its "
                             "robustness set weakens one rotor, its analysis is the rotors' mixer); this vehicle is "
                             "a body wrench (one thrust and three moment actuators, no rotors): fly it with fly.py, "
                             "tune it with tune.py (without --robust), cross-check it with crosscheck.py")

    def gains(self, which: str) -> tuple:
        """The back-stepping gains k (8,) of the base gains ``which`` (STEP_METHODS, TUNERS); InputError for
        robust gains the study was not given."""
        if which == "robust":
            return tuple(_given(self.k_robust, which, "k_robust"))
        if which == "ibs-robust":
            return tuple(_given(self.k_ibs, which, "k_ibs"))
        return tuple(self.k) if which == "ga" else tuple(DEFAULT_BACKSTEPPING)

    def integral_gains(self, which: str) -> tuple | None:
        """The integral gains (6,) of the base gains ``which`` (None: the controller's defaults)."""
        return tuple(_given(self.integral_ibs, which, "integral_ibs")) if which == "ibs-robust" else None

    def position_gains(self, which: str) -> tuple:
        if which == "robust":
            return tuple(self.position_robust if self.position_robust is not None else DEFAULT_POSITION)
        return tuple(self.position) if which == "ga" else tuple(DEFAULT_POSITION)

    def tuners(self) -> tuple:
        """The Monte-Carlo tuners of this study: TUNERS without the robust-gain ones when k_robust is None and
        without the robust integral ones when k_ibs is None."""
        have = {"robust": self.k_robust is not None, "ibs-robust": self.k_ibs is not None}
        return tuple(t for t, (_, which) in TUNERS.items() if have.get(which, True))


def _given(gains: tuple | None, which: str, field: str) -> tuple:
    """gains, or an InputError naming them when the study was not given them (None)."""
    if gains is None:
        raise InputError(f"the study has no {which} gains (its config's {field} is None)")
    return gains


# ------------------------------------------------------------------------------------------------- plans
def vehicle_conditions(cfg: StudyConfig, plant: str) -> tuple:
    """(perturbation, disturbance) of cfg.vehicle on a MuJoCo plant preset ("ideal" or "default")."""
    from mjquad.factory import PLANT_PRESETS
    from mjquad.plant.mujoco import MujocoPlant
    cond = cfg.vehicle
    if cond.nominal:
        return None, None
    ideal = PLANT_PRESETS[plant].ideal
    if ideal:
        cond = dataclasses.replace(cond, motor_tau=None)
    probe = MujocoPlant(cfg.model)
    rate = 1.0 / probe.timestep if ideal else 500.0
    return cond.perturbation(probe.params, ideal=ideal), cond.disturbance(rate, cfg.seed)


def _sensing(cfg: StudyConfig) -> tuple | None:
    """A job's sensing: (sensor model, estimator, the study's seed), or None."""
    return None if cfg.sensing is None else (*cfg.sensing, cfg.seed)


def step_jobs(cfg: StudyConfig) -> list[FlightJob]:
    jobs = []
    for plant in STEP_PLANTS:
        pert, dist = vehicle_conditions(cfg, plant)
        for label, (method, which) in STEP_METHODS.items():
            veh = tuple(Vehicle(s, cfg.gains(which), pert, dist) for s in STEPS)
            jobs.append(FlightJob(f"steps/{plant}/{label}", method, plant, veh, cfg.position_gains(which),
                                  cfg.step_horizon, keep_logs=True, detail=True, chunk=len(STEPS), model=cfg.model,
                                  sensing=_sensing(cfg)))
    pert, dist = vehicle_conditions(cfg, "ideal")
    for label in INTEGRATOR_METHODS:
        method, which = STEP_METHODS[label]
        veh = tuple(Vehicle(s, cfg.gains(which), pert, dist) for s in STEPS)
        jobs.append(FlightJob(f"steps/ideal-rk4/{label}", method, "ideal-rk4", veh, cfg.position_gains(which),
                              cfg.step_horizon, chunk=len(STEPS), model=cfg.model, sensing=_sensing(cfg)))
    for label in ("ga", "iofl-mapped"):
        method, which = STEP_METHODS[label]
        veh = tuple(Vehicle(s, cfg.gains(which)) for s in STEPS)
        jobs.append(FlightJob(f"steps/analytic-ideal/{label}", method, "analytic-ideal", veh,
                              cfg.position_gains(which), cfg.step_horizon, keep_logs=True, chunk=len(STEPS),
                              model=cfg.model))
    return jobs


def sweep_gains(k_ga, channel: int, k: float) -> tuple:
    g = list(k_ga)
    g[2 * channel] = g[2 * channel + 1] = float(k)
    return tuple(g)


def sweep_jobs(cfg: StudyConfig) -> list[FlightJob]:
    jobs = []
    for plant in STEP_PLANTS:
        pert, dist = vehicle_conditions(cfg, plant)
        veh = tuple(Vehicle(STEPS[c], sweep_gains(cfg.k, c, k), pert, dist) for c in range(len(STEPS))
                    for k in cfg.sweep_k)
        jobs += [FlightJob(f"sweep/{plant}/{m}", m, plant, veh, tuple(cfg.position), cfg.step_horizon,
                           chunk=len(cfg.sweep_k), model=cfg.model, sensing=_sensing(cfg)) for m in SWEEP_METHODS]
    return jobs


def robust_jobs(cfg: StudyConfig) -> list[FlightJob]:
    jobs = []
    for sset in cfg.sets:
        scen = robust.SETS[sset]
        horizon = cfg.helix_horizon if sset == "helix" else cfg.step_horizon
        for cond in cfg.conditions:
            runs = robust.condition_runs(cond, cfg.runs, cfg.seed, flights=len(scen))
            for tuner in cfg.tuners():
                method, which = TUNERS[tuner]
                veh = tuple(Vehicle(s, cfg.gains(which), r.perturbation, d)
                            for r in runs for s, d in zip(scen, r.disturbances))
                chunk = max(cfg.chunk, NUMPY_CHUNK) if which == "none" else cfg.chunk
                sensing = robust.condition_sensing(cond, cfg.seed)
                if sensing is not None:        # one batch: the estimator's Python step is paid once per step
                    chunk = len(veh)
                jobs.append(FlightJob(f"robust/{sset}/{cond}/{tuner}", method, "default", veh,
                                      cfg.position_gains(which), horizon, chunk=chunk, model=cfg.model,
                                      mu_series=sset == "helix" and cond == "nominal",
                                      integral=cfg.integral_gains(which), sensing=sensing))
    return jobs


def all_jobs(cfg: StudyConfig) -> list[FlightJob]:
    return step_jobs(cfg) + sweep_jobs(cfg) + robust_jobs(cfg)


# -------------------------------------------------------------------------------------------- reductions
def _stepped(summary: dict) -> int:
    return STEPS.index(summary["scenario"])


def step_table(results: dict) -> dict:
    """steps[plant][label][channel] = metrics of the stepped channel in its own step run, with the
    flight's effort (rad/s), saturation fraction, status and the §6 cost of the run (ise4)."""
    out: dict = {}
    for plant in STEP_PLANTS:
        out[plant] = {}
        for label in STEP_METHODS:
            res = results[f"steps/{plant}/{label}"]
            row = {}
            for s in res.summaries:
                ch = INNER[_stepped(s)]
                m = s["metrics"]
                row[ch] = {**m["metrics"][ch], "effort": m["effort"], "saturation": m["saturation_fraction"],
                           "status": s["status"], "t_fail": s["t_fail"], "ise4": s["ise4"]}
                if s["status"] != "ok":       # a failed flight's partial integrals are not scores
                    for key in ("ise", "iae", "itae"):
                        row[ch][key] = None
            out[plant][label] = row
    return out


def integrator_table(results: dict) -> dict:
    """integrator[label][channel] = {"implicitfast": ISE on the ideal plant, "rk4": ISE with RK4,
    "rel": |1 - rk4 / implicitfast|}, and "max_rel" over all of them (None if a flight failed)."""
    out: dict = {}
    worst = 0.0
    for label in INTEGRATOR_METHODS:
        base = {_stepped(s): s for s in results[f"steps/ideal/{label}"].summaries}
        row = {}
        for s in results[f"steps/ideal-rk4/{label}"].summaries:
            c = _stepped(s)
            a, b = base[c]["ise"], s["ise"]
            a, b = (a[c] if a is not None else None), (b[c] if b is not None else None)
            rel = abs(1.0 - b / a) if a and b is not None else None
            worst = None if rel is None or worst is None else max(worst, rel)
            row[INNER[c]] = {"implicitfast": a, "rk4": b, "rel": rel}
        out[label] = row
    out["max_rel"] = worst
    return out


def _max_diff(a: list, b: list, attr: str) -> float:
    d = 0.0
    for la, lb in zip(a, b):
        x, y = getattr(la, attr), getattr(lb, attr)
        if x.shape != y.shape:
            return float("inf")
        d = max(d, float(np.nanmax(np.abs(x - y))))
    return d


def identity(results: dict) -> dict:
    """identity[plant]: max |X_bs - X_iofl-mapped| over every step flight and sample (state entries in rad,
    rad/s, m, m/s), the same for the applied body wrench (N, N m), and for the IOFL with the same numbers."""
    out = {}
    for plant in STEP_PLANTS + ("analytic-ideal",):
        a = results[f"steps/{plant}/ga"].logs
        b = results[f"steps/{plant}/iofl-mapped"].logs
        out[plant] = {"max_state_diff": _max_diff(a, b, "state"), "max_wrench_diff": _max_diff(a, b, "wrench_applied"),
                      "samples": int(sum(len(x.time) for x in a))}
        if plant in STEP_PLANTS:
            c = results[f"steps/{plant}/iofl-same"].logs
            out[plant]["max_state_diff_same_numbers"] = _max_diff(a, c, "state")
    return out


def poles(k) -> dict:
    """Nominal closed-loop error dynamics s^2 + c1 s + c0 of each channel: back-stepping (k_a, k_b) gives
    (k_a + k_b, 1 + k_a k_b); the paper's IOFL with the same numbers gives (k_a, k_b). wn rad/s, zeta."""
    out = {}
    for i, ch in enumerate(INNER):
        ka, kb = float(k[2 * i]), float(k[2 * i + 1])
        rows = {}
        for label, (c1, c0) in (("bs", (ka + kb, 1.0 + ka * kb)), ("iofl-same", (ka, kb))):
            wn = float(np.sqrt(c0))
            rows[label] = {"c1": c1, "c0": c0, "wn": wn, "zeta": c1 / (2.0 * wn)}
        out[ch] = {"ka": ka, "kb": kb, **rows}
    return out


def sweep_table(results: dict, cfg: StudyConfig) -> dict:
    """sweep[plant][method][channel] = stepped-channel ISE per k of cfg.sweep_k (None: the flight failed)."""
    out: dict = {"k": [float(k) for k in cfg.sweep_k]}
    nk = len(cfg.sweep_k)
    for plant in STEP_PLANTS:
        out[plant] = {}
        for m in SWEEP_METHODS:
            S = results[f"sweep/{plant}/{m}"].summaries
            out[plant][m] = {ch: [S[c * nk + j]["ise"][c] if S[c * nk + j]["ise"] is not None else None
                                  for j in range(nk)] for c, ch in enumerate(INNER)}
    return out


def robust_table(results: dict, cfg: StudyConfig) -> dict:
    """robust[set][condition] = {"runs", "tuners": {tuner: statistics, with "flight_scores" (per run, per
    flight: robust.flight_score, None when it failed)}, "paired": {...}, "draws": per run its draw
    (robust.describe_run: perturbation and per-flight disturbances; fly.py --from-results flies one)}."""
    out: dict = {}
    for sset in cfg.sets:
        per = len(robust.SETS[sset])
        out[sset] = {}
        for cond in cfg.conditions:
            scores, cells = {}, {}
            mu = {}
            for tuner in cfg.tuners():
                S = results[f"robust/{sset}/{cond}/{tuner}"].summaries
                runs = [robust.run_score(S[i:i + per], sset) for i in range(0, len(S), per)]
                sc = np.array([r[0] for r in runs], dtype=float)
                scores[tuner] = sc
                cells[tuner] = robust.statistics(sc, np.array([r[1] for r in runs]),
                                                 np.array([r[2] for r in runs]))
                cells[tuner]["flight_scores"] = [[robust.flight_score(s, sset) for s in S[i:i + per]]
                                                 for i in range(0, len(S), per)]
                if TUNERS[tuner][0] in FUZZY:
                    mu[tuner] = _mu_cell(S, per_flight=sset == "helix")
            pairs = {"fuzzy_vs_ga": ("fuzzy", "ga"), "ga_vs_iofl": ("ga", "iofl"), "ga_vs_fixed": ("ga", "fixed"),
                     "fuzzy-robust_vs_robust": ("fuzzy-robust", "robust"), "robust_vs_ga": ("robust", "ga"),
                     "ibs-robust_vs_robust": ("ibs-robust", "robust"),
                     "fuzzy-ibs-robust_vs_ibs-robust": ("fuzzy-ibs-robust", "ibs-robust")}
            out[sset][cond] = {
                "runs": cells["ga"]["runs"], "tuners": cells, "mu": mu,
                "paired": {name: robust.paired(scores[a], scores[b]) for name, (a, b) in pairs.items()
                           if a in scores and b in scores},
                "draws": [robust.describe_run(r) for r in robust.condition_runs(cond, cfg.runs, cfg.seed,
                                                                                 flights=per)]}
    return out


def _mu_cell(summaries: list, per_flight: bool) -> dict:
    """The fuzzy multiplier over a cell's flights: max |mu - 1| per channel over every flight, and per
    flight (run order) when per_flight; the nominal helix keeps each flight's time series (jobs.mu_summary)."""
    per = [s["mu"]["max_dev"] for s in summaries]
    out = {"max_dev": [float(v) for v in np.max(per, axis=0)]}
    if per_flight:
        out["max_dev_per_flight"] = per
    series = [s["mu"]["series"] for s in summaries if "series" in s["mu"]]
    if series:
        out["series"] = series
    return out


def _cpu_by_part(res: dict) -> dict:
    """Seconds of flight jobs per part (steps, sweep) and per robustness tuner ("robust/<tuner>")."""
    out: dict = {}
    for key, r in res.items():
        parts = key.split("/")
        name = f"robust/{parts[-1]}" if parts[0] == "robust" else parts[0]
        out[name] = out.get(name, 0.0) + float(r.wall_s)
    return out


def run_study(cfg: StudyConfig, executor=None, *, progress=None) -> tuple[dict, dict]:
    """Fly every job; return (numbers, raw job results). numbers has keys steps, identity, poles, integrator,
    margins (:mod:`mjquad.study.margins`, computed beside the flights), sweep, robust, jobs (seconds of flight
    jobs summed over workers)."""
    jobs = all_jobs(cfg)
    linear = (None if executor is None else   # the margins on both integrators, beside the flights
              executor.submit(margins.margins, tuple(cfg.k), cfg.k_robust, cfg.model))
    res = run_jobs(jobs, executor, progress=progress)
    linear = margins.margins(tuple(cfg.k), cfg.k_robust, cfg.model) if linear is None else linear.result()
    numbers = {"steps": step_table(res), "identity": identity(res), "poles": poles(cfg.k),
               "integrator": integrator_table(res), "margins": linear,
               "sweep": sweep_table(res, cfg), "robust": robust_table(res, cfg),
               "jobs": {"count": len(jobs), "flights": int(sum(len(j.vehicles) for j in jobs)),
                        "cpu_s": float(sum(r.wall_s for r in res.values())),
                        "cpu_s_by_part": _cpu_by_part(res)}}
    return numbers, res
