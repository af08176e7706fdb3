"""The batched core of every environment: N vehicles, each in its own episode of one task, either N
simulations of the one-vehicle model on MuJoCo's batch engine (engine "batch": :mod:`mjquad.plant.batch_plant`,
the vector environment's default) or one composed MuJoCo model (engine "composed": ``MujocoPlant(n_vehicles=N)``,
the dm_control suite's fleet of one, and the sensing observations'). Both fly the same arithmetic, vehicle by
vehicle (tests/test_envs_batch.py).

One agent step (``advance``) holds the agent's action for ``control period / physics step`` physics steps
(default 100 Hz agent, the model's 1 kHz physics), split into inner control periods at the plant's control
rate (:func:`mjquad.factory.default_control_rate`: 500 Hz at 1 ms steps). Every inner period: the measured
state (true state + the episode's sensor noise) goes to the action map, whose rotor speeds pass the
episode's control delay, the episode's gust force is applied, and the plant holds the speeds
(``MujocoPlant.step``). After the step the failure rules of the flight loop (:mod:`mjquad.sim.failure`)
and the reward (:mod:`mjquad.envs.tasks`) are evaluated on the true state. On a MujocoPlant that inner loop
runs inside MuJoCo's step (:mod:`mjquad.envs.inner`, the C-side loop's machinery), bit for bit the same;
on the batch engine the same compiled inner loop runs per simulation inside one ``Batch.step`` an agent step
(:mod:`mjquad.envs.inner_batch`). ``Fleet.inner_loop`` is None where neither can (the Python loop below flies
every agent step, the batch's hold then calls ``Batch.step`` once per physics step with motor lag), and
``Fleet.inner_why`` says why.
"""
from __future__ import annotations

import mujoco
import numpy as np
from dm_control.utils import rewards

from mjquad.envs import inner as _inner
from mjquad.envs import inner_batch as _inner_batch
from mjquad.envs import sensing as _sensing
from mjquad.envs.actions import RotorAction, make_action
from mjquad.envs.randomize import check_randomize, draw
from mjquad.envs.tasks import (
    CRASH_PENALTY,
    LEVEL_TOLERANCE,
    POSITION_TOLERANCE,
    RATE_TOLERANCE,
    TRACKING_TOLERANCE,
    TaskSpec,
    get_task,
)
from mjquad.errors import InputError
from mjquad.factory import default_control_rate, make_plant
from mjquad.plant.batch_plant import BatchPlant
from mjquad.plant.batch_plant import unsupported as unsupported_batch
from mjquad.plant.mujoco import MujocoPlant
from mjquad.plant.perturbations import Perturbation, Perturber
from mjquad.plant.robustness import CONDITIONS
from mjquad.sim.failure import _CODES, CODE_MUJOCO, Limits, _check, _reason
from mjquad.sim.loop import control_substeps
from mjquad.vehicle import state as S
from mjquad.vehicle.mixer import Mixer

ORIENTATIONS = ("matrix", "quaternion")
#: How a fleet's N vehicles are simulated: "batch" N one-vehicle simulations on mujoco.batch (a step's cost
#: linear in N, on every core), "composed" one model of N vehicles (one mj_step, cost ~N^2; the dm_control
#: suite's physics and the sensing observations need its one mjData), "auto" the batch where it can.
ENGINES = ("auto", "batch", "composed")
#: Largest start_scale: hover then starts up to 3 m and 3 m/s off, recover tilted up to 600 deg at 20 rad/s
#: Euler rates; beyond, starts leave the failure rules' 20 m envelope or MuJoCo's valid states (a 1e6 scale
#: starts ~3e5 m off and makes qacc invalid on the first step).
MAX_START_SCALE = 10.0
#: bytes the episode's tables may take (every vehicle's reference at every control step, 144 B each, and
#: with randomize its noise and wind at every inner step): 1 GiB, e.g. 64 vehicles for 19 minutes at 100 Hz
MAX_TABLE_BYTES = 2**30
#: MuJoCo's warnings of an invalid physics state (dm_control's check_invalid_state raises on them), the flight
#: loop's failure codes (mjquad.sim.failure.CODE_MUJOCO): after one, MuJoCo has reset the data, so every
#: vehicle of the model fails with that code (the reason names the warning and the DOF).
_BAD_STATE = [int(w) for w in CODE_MUJOCO]
_BAD_CODE = np.array(list(CODE_MUJOCO.values()), dtype=np.int64)
#: Longest control delay of any randomisation, inner control periods.
MAX_DELAY = max(c.delay for c in CONDITIONS)
_POS, _VEL = [S.X, S.Y, S.Z], [S.DX, S.DY, S.DZ]
_REF_POS = [4, 5, 3]                       # x, y, z channels of a reference (6, 3)


def episode_seed(seed: int, episode: int) -> int:
    """The uint32 seed of episode ``episode`` of an environment seeded ``seed``."""
    return int(np.random.SeedSequence([int(seed), int(episode)]).generate_state(1)[0])


class Fleet:
    """N vehicles, each in its own episode of ``task``. Options as :func:`mjquad.envs.load`."""

    def __init__(self, task: str | TaskSpec, *, n: int = 1, model=None, action: str = "rotors",
                 randomize: str | None = None, time_limit: float | None = None, control_rate: float = 100.0,
                 orientation: str = "matrix", start_scale: float = 1.0, observation: str = "state",
                 sensors: str = "default", estimator: str = "ekf", engine: str = "composed",
                 threads: int | None = None):
        self.spec = get_task(task) if isinstance(task, str) else task
        self.randomize = check_randomize(randomize)
        _sensing.check(observation, self.randomize)
        if orientation not in ORIENTATIONS:
            raise InputError(f"orientation must be one of {', '.join(ORIENTATIONS)}, got {orientation!r}")
        if (isinstance(start_scale, bool) or not isinstance(start_scale, (int, float, np.integer, np.floating))
                or not 0.0 <= start_scale <= MAX_START_SCALE):
            raise InputError(f"start_scale must be a number in [0, {MAX_START_SCALE:g}], got {start_scale!r}")
        self.orientation, self.start_scale = orientation, float(start_scale)
        plant = self._plant(model, n, observation, sensors, engine, threads)
        self.plant = plant
        self.n, self.params = plant.n_vehicles, plant.params
        self.mixer = Mixer(plant.params)
        self.n_sub = control_substeps(plant.timestep, control_rate)
        self.dt = self.n_sub * plant.timestep
        self.n_inner = control_substeps(plant.timestep, default_control_rate(plant, False))
        if self.n_sub % self.n_inner:
            raise InputError(f"the agent's control period {self.dt * 1e3:g} ms must be a whole number of the "
                             f"plant's control periods ({self.n_inner * plant.timestep * 1e3:g} ms)")
        self.inner = self.n_sub // self.n_inner
        self.inner_dt = self.n_inner * plant.timestep
        limit = self.spec.time_limit if time_limit is None else time_limit
        if not (isinstance(limit, (int, float)) and np.isfinite(limit) and limit >= self.dt):
            raise InputError(f"time_limit must be a finite number of seconds >= one control period "
                             f"({self.dt:g} s), got {limit!r}")
        self.steps = int(round(limit / self.dt))
        self.time_limit = self.steps * self.dt
        lead: list[int] = []
        for s in self.spec.lookahead:
            k = int(round(s / self.dt))
            if k < 1 or abs(k * self.dt - s) > 1e-9:
                raise InputError(f"task {self.spec.name!r}: lookahead {s:g} s is not a whole number of control "
                                 f"periods ({self.dt:g} s)")
            lead.append(k)
        self.lead = np.array(lead, dtype=int)
        self.action_map = make_action(action, self.mixer, self.n, self.inner_dt)
        self.action_name = action
        self.perturber = plant.perturber() if isinstance(plant, BatchPlant) else Perturber(plant)
        self.perturbations: list[Perturbation | None] = [None] * self.n
        self.limits = Limits().vector()
        N, T = self.n, self.steps
        rows = T + 1 + (int(self.lead.max()) if len(self.lead) else 0)
        # per vehicle and control step: the reference (6, 3), and with randomize the noise (12) and wind (3)
        # of each inner step
        per_step = 6 * 3 * 8 + (self.inner * (S.SIZE + 3) * 8 if self.randomize is not None else 0)
        if N * rows * per_step > MAX_TABLE_BYTES:
            raise InputError(f"time_limit {self.time_limit:g} s at {1.0 / self.dt:g} Hz for {N} vehicles: the "
                             f"episode's tables would take {N * rows * per_step / 2**30:.1f} GiB (at most "
                             f"{MAX_TABLE_BYTES / 2**30:g} GiB: {MAX_TABLE_BYTES // (per_step * N)} control steps "
                             "per vehicle); ask for a shorter time_limit or fewer vehicles")
        self.k = np.zeros(N, dtype=int)
        self.refs = np.zeros((N, T + 1 + (int(self.lead.max()) if len(self.lead) else 0), 6, 3))
        self.noise: np.ndarray | None = None
        self.wind: np.ndarray | None = None
        self.delay = np.zeros(N, dtype=int)
        self.history = np.tile(self.params.hover_speeds, (N, MAX_DELAY + 1, 1))
        self.codes = np.zeros(N, dtype=np.int64)
        self.values = np.zeros(N)
        self.action = np.tile(self.hover_action(), (N, 1))
        self.previous = self.action.copy()
        self.reward = np.zeros(N)
        self.err_sum = np.zeros(N)
        self.err = np.zeros(N)
        self.X = np.zeros((N, S.SIZE))
        self.omegas = np.zeros((N, 4))
        self._rows = np.arange(N)
        self.weights = np.asarray(self.spec.weights, dtype=float)
        self.seeds = np.zeros(N, dtype=np.int64)
        self._true: tuple | None = None
        #: observation "estimate" or "sensors": the sensors and estimators (mjquad.envs.sensing), else None
        self.sensing = None if observation == "state" else _sensing.FleetSensing(self, observation, estimator)
        #: the C-side inner loop of the agent steps (mjquad.envs.inner on the composed model,
        #: mjquad.envs.inner_batch on the batch engine), None where it cannot fly them, and then why not
        self.inner_loop: _inner.InnerLoop | None = None
        self.inner_why: str | None = "the observation's sensing runs in Python between the inner periods"
        if self.sensing is None:
            self.inner_why = (_inner.unsupported(self) if self.engine == "composed"
                              else _inner_batch.unsupported(self))
            if self.inner_why is None:
                self.inner_loop = (_inner.InnerLoop(self) if self.engine == "composed"
                                   else _inner_batch.BatchInnerLoop(self))

    def _plant(self, model, n: int, observation: str, sensors: str, engine: str,
               threads: int | None) -> MujocoPlant | BatchPlant:
        """The fleet's vehicles: N simulations of one vehicle on MuJoCo's batch engine (engine "batch", or
        "auto" where the batch can fly them) or one composed model of N vehicles ("composed"); ``self.engine``
        says which."""
        if engine not in ENGINES:
            raise InputError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
        if threads is not None and (isinstance(threads, bool) or not isinstance(threads, (int, np.integer))
                                    or threads < 1):
            raise InputError(f"threads must be a whole number >= 1, got {threads!r}")
        if engine != "composed":
            why = (f"observation {observation!r} reads the sensors of one composed model" if observation != "state"
                   else None)
            base = None
            if why is None:
                base = make_plant("mujoco", model=model, n_vehicles=1)
                assert isinstance(base, MujocoPlant)   # the "mujoco" preset with its model: always a MuJoCo plant
                why = unsupported_batch(base)
            if why is None and base is not None:
                self.engine = "batch"
                return BatchPlant(base, n, threads)
            if engine == "batch":
                raise InputError(f"engine='batch' is not possible here: {why}")
        self.engine = "composed"
        plant = make_plant("mujoco", model=model, n_vehicles=n, sensors=None if observation == "state" else sensors)
        assert isinstance(plant, MujocoPlant)          # the "mujoco" preset with its model: always a MuJoCo plant
        return plant

    def _warnings(self) -> tuple[np.ndarray, np.ndarray]:
        """(counts (N, W), lastinfo (N, W)) of MuJoCo's bad-state warnings of each vehicle (a composed model's
        one count serves all its vehicles: MuJoCo reset them together)."""
        plant = self.plant
        if isinstance(plant, BatchPlant):
            return plant.warnings(_BAD_STATE)
        w = plant.data.warning
        shape = (self.n, len(_BAD_STATE))
        return np.broadcast_to(w.number[_BAD_STATE], shape), np.broadcast_to(w.lastinfo[_BAD_STATE], shape)

    # --- episodes -------------------------------------------------------------------------------------
    def hover_action(self) -> np.ndarray:
        """(4,) the action that holds the nominal vehicle level (rotors: its hover commands; wrench and
        attitude: its weight as thrust, no torque or rates)."""
        if isinstance(self.action_map, RotorAction):
            return self.action_map.hover_action()
        a = np.zeros(4)
        a[0] = self.action_map.thrust_action(self.params.hover_thrust)
        return a

    def reset(self, mask: np.ndarray, seeds) -> None:
        """Start a new episode for the vehicles of mask (N,) bool, each from its episode seed (uint32)."""
        mask = np.asarray(mask, dtype=bool)
        idx = np.flatnonzero(mask)
        seeds = np.broadcast_to(np.asarray(seeds, dtype=np.int64), (len(idx),))
        X0 = np.empty((len(idx), S.SIZE))
        n_inner = self.steps * self.inner + 1
        t_inner = np.arange(n_inner) * self.inner_dt
        t_agent = np.arange(self.refs.shape[1]) * self.dt
        changed = False
        for j, (i, s) in enumerate(zip(idx, seeds)):
            rng = np.random.default_rng(np.random.SeedSequence([int(s), 0]))
            X0[j], ref = self.spec.start(rng, self.start_scale)
            self.refs[i] = ref(t_agent)
            pert, dist = draw(self.randomize, int(s))
            changed |= pert != self.perturbations[i]
            self.perturbations[i] = pert
            noise, wind = dist.draw(t_inner, 1) if dist is not None else (None, None)
            if noise is not None and self.noise is None:
                self.noise = np.zeros((self.n, n_inner, S.SIZE))
            if self.noise is not None:
                self.noise[i] = 0.0 if noise is None else noise[0]
            if wind is not None and self.wind is None:
                self.wind = np.zeros((self.n, n_inner, 3))
            if self.wind is not None:
                self.wind[i] = 0.0 if wind is None else wind[0]
            self.delay[i] = 0 if dist is None else dist.delay_steps
            self.seeds[i] = s
        if changed:
            self.perturber.apply(self.perturbations)
        self.plant.reset_vehicles(mask, X0)
        self.k[mask] = 0
        self.codes[mask] = 0
        self.values[mask] = 0.0
        self.history[mask] = self.params.hover_speeds
        self.action[mask] = self.hover_action()
        self.previous[mask] = self.action[mask]
        self.reward[mask] = 0.0
        self.err_sum[mask] = 0.0
        self.plant.read_state(self.X)
        self._true = None
        if self.sensing is not None:
            self.sensing.reset(mask, seeds, X0)
        self.err[mask] = self._position_error()[mask]
        self.action_map.reset(mask, self.measured_state())

    # --- stepping -------------------------------------------------------------------------------------
    def set_action(self, action) -> None:
        """The agent's action (N, 4) (or (4,) for N = 1), each entry in [-1, 1] (clipped)."""
        a = np.asarray(action, dtype=float)
        if a.shape == (4,) and self.n == 1:
            a = a[None]
        if a.shape != (self.n, 4):
            raise InputError(f"an action has shape ({self.n}, 4){' or (4,)' if self.n == 1 else ''}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise InputError("the action is not finite (NaN or infinite)")
        self.previous[:] = self.action
        self.action[:] = np.clip(a, -1.0, 1.0)

    def advance(self) -> None:
        """One agent step of every vehicle (module docstring); then the failure rules and the reward."""
        # counted afresh each agent step (an episode does not reset the data, so earlier counts would persist)
        if isinstance(self.plant, BatchPlant):
            self.plant.clear_warnings(_BAD_STATE)
        else:
            self.plant.data.warning.number[_BAD_STATE] = 0
        if self.inner_loop is not None and self.inner_loop.run():
            self._after_step()
            return
        plant, rows = self.plant, self._rows
        if self.action_map.constant and self.wind is None and not self.delay.any() and self.sensing is None:
            # the speeds do not change over the agent's period: one hold, the same arithmetic as inner ones
            plant.read_state(self.X)
            plant.step(self.action_map.speeds(self.action, self.X), self.n_sub)
            self._after_step()
            return
        for j in range(self.inner):
            kin = np.minimum(self.k * self.inner + j, self.steps * self.inner)
            plant.read_state(self.X)
            Xm = self.X if self.noise is None else self.X + self.noise[rows, kin]
            if self.sensing is not None:
                Xm = self.sensing.step()
            om = self.action_map.speeds(self.action, Xm)
            if self.delay.any():
                self.history[:, :-1] = self.history[:, 1:]
                self.history[:, -1] = om
                om = self.history[rows, MAX_DELAY - self.delay]
            if self.wind is not None:
                plant.apply_force(self.wind[rows, kin])
            plant.step(om, self.n_inner)
        self._after_step()

    def _after_step(self) -> None:
        plant, rows = self.plant, self._rows
        self.k += 1
        plant.read_state(self.X)
        counts, info = self._warnings()
        bad = counts > 0
        hit = bad.any(axis=1) & (self.codes == 0)
        if hit.any():
            w = np.argmax(bad[hit], axis=1)            # the first of the warnings a vehicle has
            self.codes[hit] = _BAD_CODE[w]
            self.values[hit] = info[hit, w]
        k = np.minimum(self.k, self.steps)
        _check(self.X, self.refs[rows, k, 3, 0], self.limits, self.codes, self.values)
        self.err = self._position_error()
        self.err_sum += self.err
        R, omega, q = self._true = self._attitude(self.X)      # what observation() reuses while the measured state is the true one
        rates = np.linalg.norm(omega, axis=1)
        smooth = np.mean(np.abs(self.action - self.previous), axis=1)
        w = self.weights
        r = (w[0] * rewards.tolerance(self.err, (0.0, 0.05), margin=1.0)
             + w[1] * rewards.tolerance(np.arccos(np.clip(R[:, 2, 2], -1.0, 1.0)), (0.0, 0.05), margin=1.0)
             + w[2] * rewards.tolerance(rates, (0.0, 0.1), margin=3.0)
             + w[3] * rewards.tolerance(smooth, (0.0, 0.05), margin=1.0))
        self.reward = np.where(self.codes != 0, -CRASH_PENALTY, r)   # a NaN state is a failure

    # --- what the agent sees ------------------------------------------------------------------------
    def _position_error(self) -> np.ndarray:
        ref = self.refs[self._rows, np.minimum(self.k, self.steps)]
        return np.linalg.norm(self.X[:, _POS] - ref[:, _REF_POS, 0], axis=1)

    @staticmethod
    def _attitude(X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(R (N, 3, 3) body-to-world, omega (N, 3) body rates rad/s, q (N, 4) quaternion) of states X (N, 12),
        through the state module's conversion and MuJoCo's quaternion-to-matrix."""
        qpos, qvel = S.to_mujoco(X)
        R = np.empty((len(X), 9))
        for i in range(len(X)):
            mujoco.mju_quat2Mat(R[i], qpos[i, 3:7])
        return R.reshape(-1, 3, 3), qvel[:, 3:6], qpos[:, 3:7]


    def measured_state(self) -> np.ndarray:
        """(N, 12) the state as measured now: the true state plus the episode's sensor noise (the estimate
        with observation "estimate" or "sensors")."""
        if self.sensing is not None:
            return self.sensing.step().copy()
        X = self.plant.state.reshape(self.n, S.SIZE)
        if self.noise is None:
            return X
        return X + self.noise[self._rows, np.minimum(self.k * self.inner, self.steps * self.inner)]

    def reference_now(self) -> np.ndarray:
        """(N, 6, 3) each vehicle's reference at its episode time."""
        return self.refs[self._rows, np.minimum(self.k, self.steps)].copy()

    @property
    def time(self) -> np.ndarray:
        """(N,) episode time of each vehicle, s."""
        return self.k * self.dt

    def observation_shapes(self) -> dict[str, tuple[int, ...]]:
        if self.sensing is not None and self.sensing.observation == "sensors":
            return self.sensing.shapes(9 if self.orientation == "matrix" else 4, len(self.lead))
        shapes: dict[str, tuple[int, ...]] = {
            "position_error": (3,), "velocity": (3,), "orientation": (9,) if self.orientation == "matrix" else (4,),
            "body_rates": (3,), "previous_action": (4,)}
        if len(self.lead):
            shapes["lookahead"] = (len(self.lead), 6)
        return shapes

    def observation(self) -> dict[str, np.ndarray]:
        """Each observation (N, ...) from the measured state (see mjquad.envs for the names and units)."""
        X = self.measured_state()
        k = np.minimum(self.k, self.steps)
        ref = self.refs[self._rows, k]
        if self.sensing is not None and self.sensing.observation == "sensors":
            ahead = self.refs[self._rows[:, None], k[:, None] + self.lead[None, :]] if len(self.lead) else None
            return self.sensing.observation_of_sensors(ref, ahead, self.orientation == "quaternion")
        pos = X[:, _POS]
        obs = {"position_error": pos - ref[:, _REF_POS, 0], "velocity": X[:, _VEL]}
        R, omega, q = (self._true if (self.noise is None and self.sensing is None and self._true is not None)
                       else self._attitude(X))
        obs["orientation"] = R.reshape(self.n, 9).copy() if self.orientation == "matrix" else q.copy()
        obs["body_rates"] = omega.copy()
        obs["previous_action"] = self.action.copy()
        if len(self.lead):
            ahead = self.refs[self._rows[:, None], k[:, None] + self.lead[None, :]]      # (N, L, 6, 3)
            la = np.empty((self.n, len(self.lead), 6))
            la[:, :, :3] = ahead[:, :, _REF_POS, 0] - pos[:, None, :]
            la[:, :, 3:] = ahead[:, :, _REF_POS, 1]
            obs["lookahead"] = la
        return obs

    # --- outcomes -------------------------------------------------------------------------------------
    @property
    def failed(self) -> np.ndarray:
        return self.codes != 0

    @property
    def truncated(self) -> np.ndarray:
        return (self.k >= self.steps) & ~self.failed

    def status(self, i: int) -> tuple[str, str]:
        """(status "ok" | "diverged" | "crashed", one-line reason) of vehicle i's episode so far."""
        c = int(self.codes[i])
        return _CODES[c], _reason(c, float(self.values[i]), float(self.k[i] * self.dt), Limits())

    def success(self) -> np.ndarray:
        """(N,) bool: each episode so far meets its task's success rule (mjquad.envs.tasks)."""
        ok = ~self.failed
        kind = self.spec.success
        if kind == "position":
            return ok & (self.err <= POSITION_TOLERANCE)
        if kind == "tracking":
            return ok & (self.err_sum / np.maximum(self.k, 1) <= TRACKING_TOLERANCE)
        tilt = np.arccos(np.clip(np.cos(self.X[:, S.PHI]) * np.cos(self.X[:, S.THETA]), -1.0, 1.0))
        rates = np.linalg.norm(self._attitude(self.X)[1], axis=1)
        return ok & (tilt <= LEVEL_TOLERANCE) & (rates <= RATE_TOLERANCE)
