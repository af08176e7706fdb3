"""The GA's tuning problem and its cost (MODEL_AND_CONTROL.md §6), evaluated on batches of vehicles.

**Problem.** A candidate is k = [k1..k8] (back-stepping gains, §4.2). It flies the paper's four single-axis
unit steps ("step-roll", "step-pitch", "step-yaw", "step-z": from level hover at rest at 1 m, position loop
off) for ``horizon`` seconds on the default plant (MuJoCo, motor lag 0.02 s, control at 500 Hz, zero-order
hold; ``ideal=True``: no lag, control every physics step, the paper's plant). Its cost is

    J = sum_r J_r,   J_r = sum_c w_c / rbar_c^2 int_0^inf e_c^(r)(t)^2 dt + rho_sat t_sat^(r) / tau

over the runs r and the error channels c in (phi, theta, psi, z) (e = reference - actual, yaw wrapped; the
channels that are not stepped count too), trapezoidal rule on the control grid; rbar_c = 1 (unit steps);
t_sat is the time (s) during which any rotor was clipped. A run that fails (NaN, |phi| or |theta| > 1.4 rad,
cos(phi) cos(theta) < 0.2, |z - z_d| > 20 m, or the centre of mass below the floor) at t_f costs
1e6 (1 + (T - t_f) / T): graded, so that the GA can still rank failures, and never NaN.

**Infinite-horizon ISE (project decision, ``tail=True``).** The paper integrates over a finite T, and a GA
exploits that: on the exact kinematics (MuJoCo, and §2.3) holding phi = 1 rad rotates the pitch and yaw
axes into each other by 57 degrees, and gains with little phase margin make that hold unstable. Measured:
the GA's best gains for T = 2 s and T = 3 s (k ~ (10, 27, 9-23, 12-28, 9, 5-7, 5-7, 5-7)) hold the roll
step for a few seconds, then grow at 0.6-1.3 1/s into a saturated limit cycle with pitch and yaw swinging
+-0.4-0.7 rad; the hand-tuned defaults decay at 1.3 1/s. Truncating at T hides this. So each run's ISE is
taken to infinity: the closed loop is linearised about the run's final hold (the reference at T, at rest,
rotors at trim) over one control period, by central differences on the same plant and controller
(:class:`HoldLinearisation`: the attitude and altitude states and the four rotor lag states; x and y do not
feed back with the position loop off), and the tail after T is dx_T' P_c dx_T with P_c from the discrete
Lyapunov equation of channel c. A run whose hold linearisation has a spectral radius >= 1, or that is
still saturating at its last control step (not in the linear regime), counts as failed at t_f = T (cost
1e6). The saturation time is divided by the paper's tau = 5 s, not by the simulated T, so the cost no
longer depends on T and T can be short. Measured on 82 random and near-optimal candidates, T = 1 s against
T = 8 s: the costs of the 36 that survive both agree to 1.5e-3 (median 1e-6); 3 that are still saturating
at 1 s are lost (true costs 3.1, 9.6, 31) and 5 slow ones that fail only after 1 s are kept with costs
3.2-4.6: all far from the optimum (about 0.7) and the hand-tuned defaults (1.32). On the ideal plant the
cost of a step is the closed-form (infinite-horizon) ISE of §4.2. ``tail=False`` (with ``sat_scale=None``)
gives the paper's finite-horizon cost.

**The floor is part of the problem (decision).** The steps start 1 m above the floor, so an altitude loop
that lets the vehicle sag by more than 1 m during an attitude step has crashed: that is a failure on a real
vehicle, and it keeps the two plants equal (nothing in the MJCF collides, so without the rule a MuJoCo vehicle
would fly on below z = 0 like the analytic one). In these four steps it hardly ever decides a candidate's
fate: the altitude law divides by cos(phi) cos(theta), and none of a grid of weak, strong and lopsided
altitude gains sagged 1 m. ``floor=False`` removes it.

**Analytic plant.** ``--plant analytic`` uses the exact rigid-body model (§2.3) by default, not the paper's
small-angle form (§2.4): only the exact one has the pitch-yaw coupling above (k = (30, 30, 30, 30, 14, 14,
10, 10): roll step diverges at 1.148 s in MuJoCo, 1.146 s on the exact model, never on the paper model).

**Batching.** :class:`BatchEvaluator` flies a chunk of candidates as one batch (:mod:`mjquad.tuning.flights`):
on MuJoCo every run of every candidate is a simulation of the one-vehicle model in one ``mujoco.batch.Batch``
on all threads (the built-in law's compiled step inside the batch's step), so a whole population is one batch
whose cost is linear in its size; on the analytic plant (and MuJoCo with sensors) one plant of
``chunk * len(scenarios)`` vehicles built once, a short chunk padded with copies of its last candidate. Vehicle
``i * R + r`` is candidate i in run r, flown through the same controller code that flies one vehicle (gains
(N, 8)). Batching is exact: the vehicles do not interact, so a candidate's cost does not depend on its chunk,
its place in it, the chunk size or the threads, and equals its runs flown one at a time, bit for bit (tests).
The MuJoCo batch reproduces the composed models (2 candidates, 8 vehicles, in one model) that flew before it,
bit for bit: ``assets/gains/ga.json`` is the same file.
"""
from __future__ import annotations

import dataclasses
from typing import TypeVar

import numpy as np

from mjquad.controllers import BacksteppingController
from mjquad.controllers.gains import check_gains
from mjquad.errors import InputError
from mjquad.factory import PLANT_KINDS
from mjquad.references import get_scenario, state_at
from mjquad.references.scenarios import sized_step
from mjquad.sim import Limits, control_substeps, metrics
from mjquad.tuning import flights
from mjquad.vehicle import state as S
from mjquad.vehicle.mixer import Mixer

#: The paper's four single-axis unit-step runs (§6), in gain-pair order (phi, theta, psi, z).
STEP_SCENARIOS = ("step-roll", "step-pitch", "step-yaw", "step-z")
#: The error channels of the cost, in the order of the reference rows and of the gain pairs.
COST_CHANNELS = S.INNER_CHANNELS
#: Cost of a failed run at t_f = T; a run failing at t = 0 costs twice this.
FAILURE_COST = 1.0e6
PLANTS = PLANT_KINDS
#: Candidates per task on a plant of many vehicles: the analytic plant, and MuJoCo with sensors (the per-step
#: sensing path flies one composed model; without sensors MuJoCo's batch takes the whole population, chunk None).
#: MuJoCo: 2 x 4 runs = 8 vehicles in one composed model. Measured on the C-side
#: loop (2026-12-19, bare mj_step per vehicle-step against a single vehicle's, median of 7): 2 vehicles 0.67,
#: 5 0.69, 10 0.75, 20 0.97, 40 1.39 (each site actuator's transmission is O(nv): the step grows with N^2);
#: a population of 40 scored in one process with 1, 2, 3, 4, 5 candidates a batch: 831, 800, 957, 993, 997 ms
#: (best of 5; the same costs bit for bit). The analytic plant's numpy model gains from wider batches.
DEFAULT_CHUNK = {"mujoco": 2, "analytic": 20}


@dataclasses.dataclass(frozen=True)
class TuningProblem:
    """What a candidate is scored on (hashable, picklable: it is sent to the workers).

    plant: "mujoco" or "analytic" (numpy model with RK4 at the MJCF's time step).  analytic_model: "exact"
    (§2.3, the default: it matches MuJoCo) or "paper" (§2.4).  ideal: no motor lag, control every physics
    step.  horizon: simulated T, s.  control_rate: Hz (None: the largest rate <= 500 Hz dividing the
    physics rate, or the physics rate when ideal).
    rho_sat: weight of the saturation time.  sat_scale: s, t_sat is divided by it (§6's T = tau = 5 s, so
    that the cost does not change with the simulated horizon; None: by the horizon).  weights: w_c of
    (phi, theta, psi, z).  scenarios: the runs.  floor: a centre of mass below z = 0 m is a failure.
    tail: add the linearised ISE after T and fail unstable holds (module doc).  step_size: the size of the
    single-axis steps, rad or m (1: the paper's unit steps; smaller for a small vehicle, which never flies
    at 1 rad of tilt), with rbar_c = step_size, so that J keeps the unit steps' scale.  model: MJCF file (None:
    assets/quadrotor.xml).  sensors: a registered sensor model (mjquad.sensors) to fly every candidate on an
    estimate, or None (the true state).  estimator: the estimator's registered name or "module:Class".
    sensing_seed: the noise's seed; run r of every candidate draws the same noise (common random numbers:
    candidates differ by their gains, not by their luck). The tail's linearised hold is the true-state loop's.
    """

    plant: str = "mujoco"
    analytic_model: str = "exact"
    ideal: bool = False
    horizon: float = 1.0
    control_rate: float | None = None
    rho_sat: float = 1.0
    sat_scale: float | None = 5.0
    weights: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    scenarios: tuple[str, ...] = STEP_SCENARIOS
    floor: bool = True
    tail: bool = True
    model: str | None = None
    sensors: str | None = None
    estimator: str = "ekf"
    sensing_seed: int = 0
    step_size: float = 1.0

    def __post_init__(self):
        self.plant_spec()   # validates plant, analytic_model and model (InputError)
        if self.sensors is not None:
            from mjquad.sim.sensing import check_choice
            check_choice(self.sensors, self.estimator)
            if self.plant != "mujoco":
                raise InputError(f"sensing needs the MuJoCo plant, got plant {self.plant!r}")
        if not (np.isfinite(self.horizon) and self.horizon > 0):
            raise InputError(f"horizon must be a positive number of seconds, got {self.horizon}")
        if self.sat_scale is not None and not (np.isfinite(self.sat_scale) and self.sat_scale > 0):
            raise InputError(f"sat_scale must be a positive number of seconds or None, got {self.sat_scale}")
        if len(self.weights) != len(COST_CHANNELS) or not all(np.isfinite(w) and w >= 0 for w in self.weights):
            raise InputError(f"weights must be {len(COST_CHANNELS)} numbers >= 0 for {COST_CHANNELS}, "
                             f"got {self.weights}")
        if not self.scenarios:
            raise InputError("at least one scenario is needed")
        for s in self.scenarios:
            get_scenario(s)   # InputError naming the valid ones
        if self.step_size != 1.0:
            self.runs()       # InputError: a size for the single-axis steps only, and positive
        object.__setattr__(self, "weights", tuple(float(w) for w in self.weights))
        object.__setattr__(self, "scenarios", tuple(self.scenarios))

    def runs(self) -> list:
        """The scenarios flown, each for ``horizon`` s (the steps of ``step_size``)."""
        if self.step_size == 1.0:
            return [get_scenario(s).with_duration(self.horizon) for s in self.scenarios]
        return [sized_step(s, self.step_size).with_duration(self.horizon) for s in self.scenarios]

    @property
    def cost_weights(self) -> tuple[float, ...]:
        """w_c / rbar_c^2 of (phi, theta, psi, z): the weights over the squared step size."""
        return tuple(w / self.step_size ** 2 for w in self.weights)

    def make_evaluator(self, chunk: int, *, threads: int | None = None) -> BatchEvaluator:
        """The evaluator of this problem for batches of ``chunk`` candidates (the executor's entry)."""
        return BatchEvaluator(self, chunk, threads=threads)

    @property
    def default_chunk(self) -> int | None:
        """Candidates per task by default (None: MuJoCo's batch, the population shared by the executor's slots)."""
        return None if flights.batched(self) else DEFAULT_CHUNK[self.plant]

    def plant_spec(self):
        from mjquad.factory import PlantSpec
        return PlantSpec(self.plant, model=self.model, ideal=self.ideal, analytic_model=self.analytic_model)

    def make_plant(self, n_vehicles: int, *, sensors: bool = True):
        """The problem's plant of n_vehicles (with its sensors unless sensors=False)."""
        from mjquad.factory import make_plant
        return make_plant(self.plant_spec(), n_vehicles=n_vehicles, sensors=self.sensors if sensors else None)

    def sensing(self, n_vehicles: int):
        """The Sensing of a batch whose vehicle v flies run v % R, or None without sensors."""
        if self.sensors is None:
            return None
        from mjquad.sim.sensing import Sensing
        R = len(self.scenarios)
        seeds = [int(np.random.SeedSequence([int(self.sensing_seed), r]).generate_state(1)[0]) for r in range(R)]
        return Sensing(self.estimator, seed=tuple(seeds[v % R] for v in range(n_vehicles)))

    def rate(self, physics_dt: float) -> float:
        """Control rate, Hz: control_rate, else the physics rate (ideal), else the largest rate <= 500 Hz that
        divides the physics rate (:func:`mjquad.factory.default_control_rate`: what fly.py flies)."""
        from mjquad.factory import default_control_rate
        return default_control_rate(float(physics_dt), self.ideal, self.control_rate)

    def limits(self) -> Limits:
        return Limits(floor=0.0 if self.floor else None)

    def describe(self) -> dict:
        """JSON-friendly description for result files."""
        d = dataclasses.asdict(self)
        d["scenarios"], d["weights"] = list(self.scenarios), list(self.weights)
        if self.sensors is None:      # flown on the true state: described as before sensing existed
            for key in ("sensors", "estimator", "sensing_seed"):
                d.pop(key, None)
        if self.step_size == 1.0:     # the unit steps: described as before the size could change
            d.pop("step_size")
        return d


_Breakdown = TypeVar("_Breakdown", bound="CostBreakdown")      # a CostBreakdown or a subclass's (its own type)


@dataclasses.dataclass
class CostBreakdown:
    """Costs of P candidates over R runs.

    cost (P,) total J;  run_cost (P, R) J_r;  ise (P, R, 4) int e^2 dt of (phi, theta, psi, z) in rad^2 s /
    m^2 s, the tail included (NaN for a failed run);  tail (P, R, 4) its part after T (0 without tail);
    sat_time (P, R) s;  t_fail (P, R) s, NaN where the run did not fail (T for an unstable hold);
    growth (P, R) 1/s, the hold's slowest linear rate ln(spectral radius) / control period (NaN: not
    computed), > 0 unstable.
    """

    cost: np.ndarray
    run_cost: np.ndarray
    ise: np.ndarray
    tail: np.ndarray
    sat_time: np.ndarray
    t_fail: np.ndarray
    growth: np.ndarray

    def __getitem__(self: _Breakdown, index) -> _Breakdown:
        return type(self)(**{f.name: getattr(self, f.name)[index] for f in dataclasses.fields(self)})

    @classmethod
    def concat(cls: type[_Breakdown], parts: list[_Breakdown]) -> _Breakdown:
        return cls(**{f.name: np.concatenate([getattr(p, f.name) for p in parts])
                      for f in dataclasses.fields(cls)})

    def channel_ise(self, scenarios: tuple[str, ...] = STEP_SCENARIOS) -> np.ndarray:
        """ISE of each stepped channel in its own step run, (P, R): run r = step of channel r."""
        idx = [COST_CHANNELS.index(_stepped_channel(s)) for s in scenarios]
        return self.ise[:, np.arange(len(scenarios)), idx]


def _stepped_channel(scenario: str) -> str:
    names = dict(zip(STEP_SCENARIOS, COST_CHANNELS))
    if scenario not in names:
        raise InputError(f"'{scenario}' is not one of the single-axis steps {', '.join(STEP_SCENARIOS)}")
    return names[scenario]


def run_costs(time: np.ndarray, errors: np.ndarray, saturated: np.ndarray, t_fail: np.ndarray, *,
              horizon: float, weights=(1.0, 1.0, 1.0, 1.0), rho_sat: float = 1.0, sat_scale: float | None = None,
              tail: np.ndarray | None = None):
    """Cost of M runs from their logs (pure function).

    time (T,) s control grid;  errors (M, T, 4) reference - actual of (phi, theta, psi, z);  saturated (M, T)
    bool (the control computed at sample k is held until k + 1);  t_fail (M,) s or NaN;  horizon T, s;
    sat_scale: s dividing t_sat (None: T);  tail (M, 4) ISE after the last sample (None: 0).
    Returns (J_r (M,), ise (M, 4) with the tail, NaN for failed runs, t_sat (M,) s).
    """
    failed = np.isfinite(t_fail)
    ise = metrics.ise(time, np.where(failed[:, None, None], 0.0, errors))
    if tail is not None:
        ise = ise + np.where(failed[:, None], 0.0, tail)
    dt = np.diff(time)
    t_sat = np.where(failed, np.nan, (saturated[:, :-1] * dt).sum(axis=-1))
    good = (ise * np.asarray(weights)).sum(axis=-1) + rho_sat * t_sat / (sat_scale or horizon)
    bad = FAILURE_COST * (1.0 + (horizon - np.where(failed, t_fail, 0.0)) / horizon)
    ise[failed] = np.nan
    return np.where(failed, bad, good), ise, t_sat


class BatchEvaluator:
    """Scores chunks of up to ``chunk`` candidates, each a batch of chunk * R flights
    (:mod:`mjquad.tuning.flights`: on MuJoCo, simulations of the one-vehicle model in one ``mujoco.batch.Batch``).

    problem: the TuningProblem.  chunk: candidates per batch.  threads: the batch's threads (None: every core
    this process may use; the costs do not depend on it).
    """

    def __init__(self, problem: TuningProblem, chunk: int, *, threads: int | None = None):
        if int(chunk) < 1:
            raise InputError(f"chunk must be >= 1 candidate, got {chunk}")
        self.problem, self.chunk, self.threads = problem, int(chunk), threads
        R = len(problem.scenarios)
        self.n_vehicles = self.chunk * R
        self._batched = flights.batched(problem)
        # the batch flies simulations of one vehicle; the other paths one plant of every vehicle
        self.plant = problem.make_plant(1 if self._batched else self.n_vehicles)
        self._runs = problem.runs()
        self._rate = problem.rate(self.plant.timestep)
        self._lin = HoldLinearisation(problem, self._rate) if problem.tail else None
        self._holds = [state_at(sc.reference, problem.horizon) for sc in self._runs]
        self._reuse = None                # the batch model and batch kept between calls (mjquad.sim.many)
        if self._batched:
            from mjquad.sim.many import BatchReuse
            self._reuse = BatchReuse()
        self._batch_holds = None          # every run's hold in one batch (mjquad.tuning.holds), where it can
        self._tails = None                # every run's tail in one stacked call (mjquad.tuning.tails)
        if self._lin is not None:
            from mjquad.tuning.tails import StackedTails
            self._tails = StackedTails(self._lin, self._holds, hold=_HOLD, channels=_HOLD_CHANNELS)
            if self._batched:
                from mjquad.tuning import holds
                if holds.batchable(self._lin) is None:
                    self._batch_holds = holds.BatchHolds(self._lin, hold=_HOLD, eps=_EPS, controller=_controller,
                                                         threads=threads)

    def __call__(self, k: np.ndarray) -> CostBreakdown:
        """k: (n, 8) gains with 1 <= n <= chunk -> CostBreakdown of the n candidates."""
        k = np.asarray(k, dtype=float)
        n, R = len(k), len(self.problem.scenarios)
        if k.ndim != 2 or k.shape[1] != 8 or not 1 <= n <= self.chunk:
            raise InputError(f"expected (n, 8) gains with 1 <= n <= {self.chunk}, got shape {k.shape}")
        m = n if self._batched else self.chunk     # a composed plant's short chunk: padded with its last candidate
        gains = np.repeat(np.concatenate([k, np.repeat(k[-1:], m - n, axis=0)]), R, axis=0)
        f = flights.fly(self.problem, self.plant, _controller(self.plant.params, gains), self._runs * m,
                        sensing=self.problem.sensing(m * R), threads=self.threads, reuse=self._reuse)
        self.last_path = f.path                    # which loop flew the batch ("batch" on MuJoCo)
        N = m * R
        t_fail = f.t_fail
        tail, growth = np.zeros((N, 4)), np.full(N, np.nan)
        if self._lin is not None and self._tails is not None:
            sat_end = f.sat_end
            ok = np.isnan(t_fail) & (np.arange(N) < n * R)     # flown to the end; padding skipped
            tail[ok & sat_end], growth[ok & sat_end] = np.nan, np.inf   # still clipping at T: not linear there
            todo = np.flatnonzero(ok & ~sat_end)
            if len(todo):
                hold = todo % R
                A = (self._batch_holds.matrices(gains[todo], [self._holds[r] for r in hold])
                     if self._batch_holds is not None
                     else np.array([self._lin.matrix(gains[v], self._holds[v % R]) for v in todo]))
                # HoldLinearisation.tail of each run, bit for bit (mjquad.tuning.tails)
                tail[todo], growth[todo] = self._tails(hold, f.state_end[todo], f.omegas_end[todo], A,
                                                       f.history_end[todo])
            t_fail[growth >= 0.0] = f.time[-1]     # unstable or unsettled hold: a failure at the end
        J, ise, t_sat = run_costs(f.time, f.errors, f.saturated, t_fail, horizon=self.problem.horizon,
                                  weights=self.problem.cost_weights, rho_sat=self.problem.rho_sat,
                                  sat_scale=self.problem.sat_scale, tail=tail)
        shape = (m, R)
        out = CostBreakdown(cost=J.reshape(shape).sum(axis=1), run_cost=J.reshape(shape),
                            ise=ise.reshape(shape + (4,)), tail=tail.reshape(shape + (4,)),
                            sat_time=t_sat.reshape(shape), t_fail=t_fail.reshape(shape),
                            growth=growth.reshape(shape))
        return out[:n]


#: Sub-state of a linearised hold: attitude and altitude with their rates (x, y do not feed back with the
#: position loop off), followed by the four rotor lag states Omega_i^2 (rad^2/s^2).
_HOLD = np.array([S.PHI, S.DPHI, S.THETA, S.DTHETA, S.PSI, S.DPSI, S.Z, S.DZ])
_HOLD_CHANNELS = (0, 2, 4, 6)     # phi, theta, psi, z within _HOLD
_EPS = 1e-6                       # relative central-difference step


class HoldLinearisation:
    """The closed loop over one control period, linearised about a hold, by central differences.

    A hold is a state X* (12,) at rest on a constant reference, with the rotors at the trim speeds that
    give U = (m g / (cos phi cos theta), 0, 0, 0). The map s_k -> s_{k+1} of s = (X*[_HOLD], Omega^2) (12,)
    is differentiated with 24 vehicles of a plant like the problem's, flying one control step of the same
    controller from s* +- eps. (Omega_r of the previous step, the controller's only memory without the
    position loop, enters the laws only through a2 x4 Omega_r and a4 x2 Omega_r, which vanish to first order
    at rest, where Omega_r = 0.)
    """

    def __init__(self, problem: TuningProblem, rate: float, *, delay: int = 0):
        if delay not in (0, 1):
            raise InputError(f"a hold is linearised with a delay of 0 or 1 control period, got {delay}")
        self.delay = delay
        probe = problem.make_plant(1, sensors=False)
        #: samples of the model's actuator delay buffer (MuJoCo's ``delay``; 0 without): states of the map too
        self.n_hist = probe.command_history
        self.n = len(_HOLD) + 4 + 4 * delay + 4 * self.n_hist
        self.plant = problem.make_plant(2 * self.n, sensors=False)
        self.params = self.plant.params
        self.mixer = Mixer(self.params)
        self.n_sub = control_substeps(self.plant.timestep, rate)
        self.dt = self.n_sub * self.plant.timestep
        self._ctrl = None            # the 2 n vehicles' controller, built once (its gains set per call)

    def trim(self, X_hold: np.ndarray) -> np.ndarray:
        """Rotor speeds (4,) rad/s holding X_hold."""
        p = self.params
        U1 = p.mass * p.g / (np.cos(X_hold[S.PHI]) * np.cos(X_hold[S.THETA]))
        return self.mixer.speeds(np.array([U1, 0.0, 0.0, 0.0])).omegas

    def map_about(self, k: np.ndarray, X_ref: np.ndarray, s0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(A (n, n), drift b (n,) = F(s0) - s0 to second order) of the one-period map s -> F(s) about any
        point s0 = (X[_HOLD], Omega^2[, the pending command Omega^2 with a delay][, the model's actuator
        delay buffers (4, n_hist) oldest first, as actuator commands]) (n,), on the constant reference X_ref
        (12,) (also the state's x, y entries), for gains k (8,)."""
        n, h0 = self.n, len(_HOLD)
        hist = h0 + 4 + 4 * self.delay           # where the delay buffers start in s
        h = _EPS * np.maximum(1.0, np.abs(s0))
        D = np.concatenate([np.diag(h), -np.diag(h)])
        X = np.tile(X_ref, (2 * n, 1))
        X[:, _HOLD] = s0[:h0] + D[:, :h0]
        self.plant.reset(X, self.params.channel(s0[h0:h0 + 4] + D[:, h0:h0 + 4]))
        if self.n_hist:
            self.plant.set_command_history((s0[hist:] + D[:, hist:]).reshape(2 * n, 4, self.n_hist))
        ref = np.zeros((2 * n, 6, 3))
        ref[:, :, 0] = X_ref[S.CHANNEL_INDEX]
        gains = np.tile(np.asarray(k, dtype=float), (2 * n, 1))
        if self._ctrl is None:
            self._ctrl = _controller(self.params, gains)
        else:                         # the same controller a new one would be after the reset below
            self._ctrl.gains = check_gains(gains, 8, f"{self._ctrl.name} gains")
        ctrl = self._ctrl
        ctrl.reset(2 * n, dt=self.dt, position_loop=False)
        Xn, W = np.empty((2 * n, 12)), np.empty((2 * n, 4))
        self.plant.read_state(Xn)
        wrench = ctrl.compute(0.0, Xn, ref).wrench
        assert wrench is not None           # back-stepping commands a wrench
        u = self.mixer.rotor_speeds(wrench)
        self.plant.step(self.params.channel(s0[h0 + 4:hist] + D[:, h0 + 4:hist]) if self.delay else u, self.n_sub)
        self.plant.read_state(Xn)
        self.plant.read_rotor_speeds(W)
        w = self.params.to_commands
        s1 = np.concatenate([Xn[:, _HOLD], w(W)] + ([w(u)] if self.delay else [])
                            + ([self.plant.read_command_history().reshape(2 * n, -1)] if self.n_hist else []), axis=1)
        return ((s1[:n] - s1[n:]) / (2.0 * h[:, None])).T, 0.5 * (s1[:n] + s1[n:]).mean(axis=0) - s0

    def matrix(self, k: np.ndarray, X_hold: np.ndarray) -> np.ndarray:
        """A (n, n): ds_{k+1} = A ds_k about the hold X_hold (12,), for gains k (8,) (no control delay; n = 12
        plus the 4 n_hist samples of the model's actuator delay buffers, all at the trim command)."""
        trim = self.params.to_commands(self.trim(X_hold))
        return self.map_about(k, X_hold, np.concatenate([X_hold[_HOLD], trim, np.repeat(trim, self.n_hist)]))[0]

    def tail(self, k, X_hold, X_end, w_end, history_end=None, A=None) -> tuple[np.ndarray, float]:
        """(ISE after the sample X_end (12,), w_end (4,) rad/s per channel (4,), growth rate 1/s);
        history_end (4, n_hist): the actuator delay buffers at X_end (``MujocoPlant.read_command_history``),
        needed when the model has them.  A: the hold's matrix when already computed (:meth:`matrix`).

        The tail is sum_{j >= 0} e_j' Q_c e_j dt minus half the first sample (the trapezoid up to T already
        holds it); NaN and growth >= 0 when the hold is unstable.
        """
        if self.n_hist and history_end is None:
            raise InputError("the model's actuators have a delay: the tail needs their delay buffers at the end")
        A = self.matrix(k, X_hold) if A is None else A
        rho = float(np.max(np.abs(np.linalg.eigvals(A))))
        growth = float(np.log(rho) / self.dt) if rho > 0 else -np.inf
        if not rho < 1.0:
            return np.full(4, np.nan), max(growth, 0.0)
        w = self.params.to_commands
        trim = w(self.trim(X_hold))
        ds = np.concatenate([X_end[_HOLD] - X_hold[_HOLD], w(w_end) - trim]
                            + ([(np.asarray(history_end, float) - trim[:, None]).ravel()] if self.n_hist else []))
        ds[4] = S.wrap_angle(ds[4])
        # channel c's tail is G[c, c] dt (minus half the first sample), G = sum_j A^j ds ds' A'^j
        G = _gramian(A, np.outer(ds, ds))
        idx = list(_HOLD_CHANNELS)
        return (np.diag(G)[idx] - 0.5 * ds[idx] ** 2) * self.dt, growth


def _gramian(A: np.ndarray, S0: np.ndarray, max_doublings: int = 64) -> np.ndarray:
    """G = sum_{j >= 0} A^j S0 A'^j for a spectral radius < 1, by doubling (Smith's method):
    G_{i+1} = G_i + A_i G_i A_i', A_{i+1} = A_i^2, so after i steps 2^i terms are summed."""
    G, Ak = S0.copy(), A.copy()
    for _ in range(max_doublings):
        G = G + Ak @ G @ Ak.T
        Ak = Ak @ Ak
        if not np.abs(Ak).max() > 1e-18:
            break
    return G


def _controller(params, gains: np.ndarray) -> BacksteppingController:
    """Back-stepping controller with one gain row per vehicle, gains (N, 8).

    The steps fly without the outer position loop, so its command filter is never used: filter_omega=None
    gives the same flights (tests check it) and spares a matrix exponential at every reset.
    """
    return BacksteppingController(params, gains, filter_omega=None)


def evaluate(k, problem: TuningProblem = TuningProblem(), *, chunk: int | None = None) -> CostBreakdown:
    """Score gains k (8,) or (P, 8) in this process (no executor), in chunks of ``chunk`` candidates."""
    k = np.atleast_2d(np.asarray(k, dtype=float))
    chunk = min(chunk or problem.default_chunk or len(k), len(k))
    ev = BatchEvaluator(problem, chunk)
    return CostBreakdown.concat([ev(k[i:i + chunk]) for i in range(0, len(k), chunk)])
