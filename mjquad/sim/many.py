"""simulate_many: n one-vehicle flights at once on MuJoCo's batch engine, the built-in controllers' control step
inside the batch's step on every thread (a user's sweep or Monte-Carlo).

    logs = simulate_many(None, BacksteppingController(params), get_scenario("hover"), n=4096,
                         params=[Perturbation(mass_scale=s) for s in scales])

Each vehicle is a simulation of the plant's single-vehicle model (:mod:`mjquad.plant.batch`) in one
``mujoco.batch.Batch``; the C-side loop's hook runs each simulation's control step inside ``Batch.step``
(:mod:`mjquad.sim.cloop_batch`), so vehicle i's log is, bit for bit, the log ``simulate`` returns for that
vehicle flown alone on a one-vehicle MujocoPlant (tests), at any number of threads.

A vehicle that fails stops acting in the hook (the state it had before that control step saved, as a single
flight's C-side loop does); its failing control step is then flown here on the per-step path's compiled
functions, from that state, exactly as ``simulate`` flies it, and its log ends there. A vehicle in whose
chunk MuJoCo reset a bad state (its per-simulation warning counts rose) is flown again alone with
``simulate``, which replays that chunk per step and ends it "diverged". When the batch path is not possible
(the plant or the model needs what the hook does not do, :func:`mjquad.sim.cloop.unsupported`; another C-side
loop of the process holds the hook; the mjData struct's layout was not found) every vehicle is flown with
``simulate`` one at a time, and ``meta["path_reason"]`` says why.
"""
from __future__ import annotations

import contextlib
import dataclasses
import os
import time as _time
from pathlib import Path

import mujoco
import mujoco.batch
import numpy as np

from mjquad.controllers import kernel as K
from mjquad.controllers.contract import check_controller
from mjquad.errors import InputError
from mjquad.plant import hover_state
from mjquad.plant.batch import batch_model, initial_rows, set_params
from mjquad.plant.mujoco import MujocoPlant, command_history
from mjquad.plant.perturbations import Disturbance, Perturbation, VehicleDisturbances
from mjquad.sim import cloop as _cloop
from mjquad.sim import cloop_batch as _cb
from mjquad.sim import cloop_kernel as _ck
from mjquad.sim.assemble import flight_log
from mjquad.sim.failure import Limits, _check, _check_command
from mjquad.sim.log import FlightLog
from mjquad.sim.loop import MAX_LOG_ROWS, _fast_path, reference_rows, references, simulate
from mjquad.sim.many_contract import _WATCHED, AGAIN, fly_contract
from mjquad.sim.rates import control_substeps
from mjquad.vehicle.mixer import Mixer
from mjquad.vehicle.state import _from_mujoco

#: meta["path"] of a vehicle flown inside the batch's step.
PATH = "batch"



class _Rows(VehicleDisturbances):
    """One vehicle's rows of a batch's drawn disturbance (a vehicle flown again alone gets the same noise,
    gusts and delay)."""

    def __init__(self, noise: np.ndarray | None, wind: np.ndarray | None, delay: int):
        super().__init__([])
        self.noise, self.wind, self.delay_steps = noise, wind, delay

    def draw(self, t: np.ndarray, n_vehicles: int):
        return self.noise, self.wind


def simulate_many(plant: MujocoPlant | str | Path | None, controller, reference, *, n: int,
                  params: list[Perturbation | None] | None = None, threads: int | None = None,
                  duration: float | None = None, control_rate: float = 500.0,
                  initial_state: np.ndarray | None = None, position_loop=None, limits: Limits = Limits(),
                  disturbance: Disturbance | VehicleDisturbances | None = None, mixer: Mixer | None = None,
                  log_every: int | None = None, path: str = "auto", _reuse: BatchReuse | None = None
                  ) -> list[FlightLog]:
    """Fly n one-vehicle flights at once; returns their n logs (each as ``simulate`` returns one vehicle's).

    plant: a one-vehicle MujocoPlant (its model file, motor lag, gyro and integrator are the vehicles'), an
    MJCF file, or None (the default vehicle).  controller: any controller of the contract, one for the batch,
    reset for n vehicles: the built-ins' compiled step (back-stepping, IOFL, integral back-stepping, with or
    without the fuzzy scheduler) runs inside the batch's step, where gains (8,) serve every vehicle and
    gains (n, 8) give each its row; any other controller's ``compute`` gets the batch's (n, 12) state at each
    control step (:mod:`mjquad.sim.many_contract`).  reference: a Scenario or reference callable, or a sequence
    of n (one per vehicle).  n: vehicles, >= 1.  params: (n,) a Perturbation or None per vehicle (mass,
    inertia, thrust and drag of each rotor, motor lag), set per simulation without recompiling; vehicle i flies
    ``MujocoPlant(model, perturbation=params[i])``.  threads: the batch's threads (default: the cores this
    process may use, ``len(os.sched_getaffinity(0))``); the results do not depend on it.

    duration (s), control_rate (Hz), initial_state ((12,) or (n, 12)), position_loop (bool or (n,)), limits,
    mixer, log_every: as :func:`simulate`. disturbance: ``VehicleDisturbances`` (one per vehicle, each
    from its own seed: vehicle i's noise and gusts are those of its flight alone) or one Disturbance drawn
    for the n vehicles together (as ``simulate`` draws it for n vehicles); one control delay for the batch.

    path: "auto" flies in the batch's step when it can, else each vehicle with ``simulate`` one at a time;
    "batch" insists (InputError naming the reason); "one-at-a-time" never takes the batch.
    ``log.meta["path"]`` is "batch" for a vehicle flown in the batch's step, "batch-contract" through the
    contract (else simulate's path), ``log.meta["path_reason"]`` says why the batch was not taken, and
    ``log.meta["threads"]`` is the batch's threads; ``log.wall_time_s`` is the whole batch's flight. On a model
    whose actuators have a ``delay``, the log of a flight that did not fail holds the delay buffers at its end
    in ``log.meta["command_history"]`` ((4, samples), oldest first, as ``MujocoPlant.read_command_history``). The
    flight must fit one reference chunk (MAX_LOG_ROWS control steps).

    _reuse: internal (mjquad.tuning's costs): a :class:`BatchReuse` the caller owns, keeping the compiled batch
    model and the batch between calls on the same plant (same results bit for bit, tests/test_batch.py).
    """
    logs = fly_batch(**locals())
    assert isinstance(logs, list)
    return logs


def fly_batch(plant, controller, reference, *, n, params=None, threads: int | None = None, duration=None,
              control_rate=500.0, initial_state=None, position_loop=None, limits=Limits(), disturbance=None,
              mixer=None, log_every=None, path="auto", _reuse: BatchReuse | None = None,
              arrays: bool = False) -> list[FlightLog] | ManyArrays:
    """:func:`simulate_many` (its arguments); ``arrays`` (internal, mjquad.tuning.flights): a built-in
    controller's flights in the batch's step return their :class:`ManyArrays` instead of n logs (any other
    flight: the logs)."""
    if path not in ("auto", "batch", "one-at-a-time"):
        raise InputError(f"path must be 'auto', 'batch' or 'one-at-a-time', got {path!r}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError(f"n must be a whole number of vehicles >= 1, got {n!r}")
    n = int(n)
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, (int, np.integer))
                                or threads < 1):
        raise InputError(f"threads must be a whole number >= 1, got {threads!r}")
    if not isinstance(plant, MujocoPlant):
        plant = MujocoPlant(plant)
    if plant.n_vehicles != 1 or plant.sensors is not None:
        raise InputError("simulate_many takes a one-vehicle MujocoPlant without sensors (each vehicle is its own "
                         f"simulation of it), got {plant.n_vehicles} vehicles"
                         + (" with sensors" if plant.sensors is not None else ""))
    if params is not None:
        params = list(params)
        if len(params) != n:
            raise InputError(f"{len(params)} params for {n} vehicles")
        if plant.perturbation is not None:
            raise InputError("params perturb the plant's nominal model: give a plant without its own perturbation")
        for p in params:
            if p is not None and not isinstance(p, Perturbation):
                raise InputError(f"params must be Perturbation or None per vehicle, got {type(p).__name__}")
    check_controller(controller)
    fast = _fast_path(controller) is not None
    fns, durs, x0s, loops = references(reference, n)
    duration = durs[0] if duration is None else duration
    if duration is None or not np.isfinite(duration) or duration <= 0:
        raise InputError(f"duration must be a positive number of seconds, got {duration}")
    n_sub = control_substeps(plant.timestep, control_rate)
    dt_c = n_sub * plant.timestep
    T = int(round(duration / dt_c)) + 1
    if T < 2:
        raise InputError(f"duration {duration:g} s is shorter than one control period ({dt_c * 1e3:g} ms)")
    if T > MAX_LOG_ROWS:
        raise InputError(f"simulate_many flies at most {MAX_LOG_ROWS - 1} control steps ({T - 1} asked)")
    if log_every is None:
        log_every = 1
    if isinstance(log_every, bool) or not isinstance(log_every, (int, np.integer)) or log_every < 1:
        raise InputError(f"log_every must be a whole number >= 1, got {log_every!r}")
    every = int(log_every)
    t = np.arange(T) * dt_c
    states = _initial_states(initial_state, x0s, n)
    flags = np.broadcast_to(np.asarray(loops if position_loop is None else position_loop, dtype=bool), (n,)).copy()
    mixer = mixer if mixer is not None else Mixer(plant.params)
    noise, wind = disturbance.draw(t, n) if disturbance is not None else (None, None)
    delay = disturbance.delay_steps if disturbance is not None else 0

    def alone(i: int, why: str | None) -> FlightLog:
        """Vehicle i flown alone with simulate (the same flight; its noise, gusts, delay as in the batch)."""
        one = _vehicle_plant(plant, None if params is None else params[i])
        rows = None if disturbance is None else _Rows(None if noise is None else noise[i:i + 1],
                                                      None if wind is None else wind[i:i + 1], delay)
        log = simulate(one, _controller_row(controller, i), fns[i if len(fns) == n else 0], duration=duration,
                       control_rate=control_rate, initial_state=states[i], position_loop=bool(flags[i]),
                       limits=limits, disturbance=rows, mixer=mixer, log_every=every)
        if why is not None:
            log.meta["path_reason"] = why
        if one.command_history and log.ok:
            log.meta["command_history"] = one.read_command_history()[0]
        return log

    why = None if path != "one-at-a-time" else "path='one-at-a-time'"
    batch = None
    if why is None:
        batch, why = _batch_for(plant, n, threads, fast, params, _reuse)
    if batch is None:
        if path == "batch":
            raise InputError(f"path='batch' is not possible for this flight: {why}")
        return [alone(i, why) for i in range(n)]
    rows = reference_rows if _reuse is None else _reuse.reference_rows
    flight = _BatchFlight(batch, plant, controller, mixer, rows(fns, t, 1 if len(fns) == 1 else n), t, dt_c, n_sub,
                          every, states, flags, limits, noise, wind, delay, params, fast)
    if not fast:
        return fly_contract(flight, alone)
    return flight.run(alone, arrays=arrays)


def _initial_states(initial_state, x0s: list, n: int) -> np.ndarray:
    """(n, 12) each vehicle's initial state (simulate's rule: given, else the scenarios', else hover at 1 m)."""
    if initial_state is None:
        x0s = [x if x is not None else hover_state() for x in x0s]
        initial_state = np.array(x0s) if len(x0s) > 1 else x0s[0]
    X = np.asarray(initial_state, dtype=float)
    if X.shape not in ((12,), (n, 12)):
        raise InputError(f"initial_state must be (12,) or ({n}, 12), got {X.shape}")
    return np.ascontiguousarray(np.broadcast_to(X, (n, 12)))


def _vehicle_plant(plant: MujocoPlant, p: Perturbation | None) -> MujocoPlant:
    """A one-vehicle plant of the batch's vehicle (perturbed by p): its file, motor lag, gyro and integrator."""
    if p is None:                 # the plant itself (simulate resets it)
        return plant
    one = MujocoPlant(plant.model_path, ideal=plant.ideal, gyro=plant.gyro, perturbation=p)
    one.model.opt.integrator = plant.model.opt.integrator
    return one


def _controller_row(controller, i: int):
    """The batch's controller for vehicle i alone: a copy whose per-vehicle gain rows are row i."""
    import copy
    c = copy.copy(controller)
    for name in ("gains", "position_gains", "integral_gains"):
        a = np.asarray(getattr(c, name, None))
        if a.ndim == 2:
            setattr(c, name, a[i].copy())
    return c


class BatchReuse:
    """What simulate_many's batch path keeps between calls on one plant whose model is not changed between them
    (the tuning costs' evaluator owns one): the plant's compiled batch model and a batch per (vehicles, threads,
    params), its per-simulation model fields set once; each call writes every simulation's state row again
    (``initial_rows``), so a reused batch flies what a new one flies, bit for bit. Another plant starts afresh."""

    def __init__(self) -> None:
        self.plant: MujocoPlant | None = None
        self.model: mujoco.MjModel | str | None = None
        self.batches: dict = {}
        self._rows: tuple[list, np.ndarray, np.ndarray] | None = None   # (references, times, their rows)

    def reference_rows(self, fns: list, tc: np.ndarray, N: int) -> np.ndarray:
        """:func:`mjquad.sim.loop.reference_rows` (N, len(tc), 6, 3) of ``fns`` at the times tc (s): the rows of the
        last call when it had the same reference objects (``is``: mjquad's references are frozen) on the same
        times, else computed and kept. The batch only reads them (the hook and the per-step path write the log's
        REF, a separate array, when it is one). A tuning cost flies the same runs every generation."""
        kept = self._rows
        if (kept is not None and len(kept[0]) == len(fns) and all(a is b for a, b in zip(kept[0], fns))
                and np.array_equal(kept[1], tc) and len(kept[2]) == N):
            return kept[2]
        rows = reference_rows(fns, tc, N)
        rows.flags.writeable = False
        self._rows = (list(fns), tc.copy(), rows)
        return rows

    def model_for(self, plant: MujocoPlant) -> mujoco.MjModel | str:
        """The plant's batch model (compiled on the first call for this plant)."""
        if self.plant is not plant or self.model is None:
            self.plant, self.model, self.batches = plant, batch_model(plant), {}
        return self.model


def _batch_for(plant: MujocoPlant, n: int, threads: int | None, hooked: bool, params=None,
               reuse: BatchReuse | None = None):
    """(the batch, None) or (None, why the batch cannot fly the plant); ``hooked``: the control step in the
    batch's step (the built-ins), else the contract's Python step between the batch's calls. With ``reuse``, the
    batch of an earlier call with the same vehicles, threads and params (its ``fresh`` attribute False), else a
    new one kept there."""
    why = _cloop.unsupported(plant)
    if why is not None:
        return None, why
    if hooked:
        hook = _cb.batch_hook()
        if isinstance(hook, str):
            return None, hook
        if hook.lock.locked():
            return None, _cloop.BUSY
        if mujoco.get_mjcb_passive() is not None:
            return None, "a MuJoCo passive-force callback is already installed (mujoco.get_mjcb_passive())"
    model = batch_model(plant) if reuse is None else reuse.model_for(plant)
    if isinstance(model, str):
        return None, model
    offsets = _cb.struct_offsets(model)
    if hooked and isinstance(offsets, str):
        return None, offsets
    nthread = len(os.sched_getaffinity(0)) if threads is None else threads
    key = (n, nthread, None if params is None else tuple(params))
    if reuse is not None and key in reuse.batches:
        return reuse.batches[key], None
    batch = mujoco.batch.Batch(model, n, nthread=nthread)
    if params is not None:
        set_params(batch, plant, params)
    if reuse is not None:
        reuse.batches[key] = batch
    return batch, None


@dataclasses.dataclass
class ManyArrays:
    """The arrays the batch path builds its n logs of (every vehicle's layout of the C-side loop, stacked), for a
    caller that reads arrays, not logs (mjquad.tuning.flights).

    time (rows,) s (NaN in the last, scratch, row);  X (n, 1, rows, 12), OUT (n, 1, rows, OUT_SIZE),
    OMA (n, 1, rows, 4), REF (n or 1, 1, rows, 6, 3): the log's rows (a vehicle's valid rows: the first
    ``j_end[i]``);  codes (n,) failure codes (0: flew to the end);  t_fail (n,) s, NaN where 0;  command_history:
    {vehicle: (4, samples)} of the vehicles that flew to the end on a model with delay buffers;  alone:
    {vehicle: FlightLog} of the vehicles flown again alone (their rows above carry nothing);  own_time:
    {vehicle: (rows,)} the time column of a vehicle whose failure row moved (log_every > 1);  path: meta["path"].
    """

    time: np.ndarray
    X: np.ndarray
    OUT: np.ndarray
    OMA: np.ndarray
    REF: np.ndarray
    j_end: np.ndarray
    codes: np.ndarray
    t_fail: np.ndarray
    command_history: dict
    alone: dict
    own_time: dict
    path: str = PATH


class _BatchFlight:
    """The n flights' arrays (one vehicle's layout of the C-side loop each, stacked) and their contexts."""

    def __init__(self, batch, plant: MujocoPlant, controller, mixer: Mixer, ref_rows: np.ndarray, t: np.ndarray,
                 dt_c: float, n_sub: int, every: int, states: np.ndarray, flags: np.ndarray, limits: Limits,
                 noise, wind, delay: int, params, fast: bool):
        n, T = batch.nsim, len(t)
        self.batch, self.plant, self.controller, self.mixer, self.limits = batch, plant, controller, mixer, limits
        self.t, self.dt_c, self.n_sub, self.every, self.n, self.T = t, dt_c, n_sub, every, n, T
        self.tag = initial_rows(batch, plant, states)        # params: set by _batch_for
        T_log = -(-T // every)
        self.rows, self.scratch = T_log + 1, T_log
        rows = self.rows
        self.X = np.full((n, 1, rows, 12), np.nan)
        self.OUT = np.full((n, 1, rows, K.OUT_SIZE), np.nan)
        self.OMA = np.full((n, 1, rows, 4), np.nan)
        self.R = ref_rows.reshape(len(ref_rows), 1, T, 6, 3)     # (1 or n, T, 6, 3): the references at t
        self.REF = self.R if every == 1 else np.full((n, 1, rows, 6, 3), np.nan)
        self.time_log = np.append(t[::every], np.nan)
        self.own_time: dict = {}      # a vehicle whose failure row moved: its own time column
        self.noise = None if noise is None else np.ascontiguousarray(noise).reshape(n, 1, T, 12)
        self.wind = None if wind is None else np.ascontiguousarray(wind).reshape(n, 1, T, 3)
        self.codes = np.zeros((n, 1), dtype=np.int64)
        self.values = np.zeros((n, 1))
        self.k_fail = np.full((n, 1), -1)
        self.n_valid = np.full((n, 1), T_log)
        self.j_end = np.full(n, T_log)
        self.flags = flags
        self.lim = np.ascontiguousarray(limits.vector(), dtype=float)
        self.pend = np.tile(plant.params.hover_speeds, (n, delay, 1, 1)) if delay else None
        self.delay = delay
        if not fast:                  # the contract's step (mjquad.sim.many_contract) resets the controller
            return
        controller.reset(n, dt=dt_c, position_loop=flags)
        (gains, self.pv, self.Ainv, self.A, self.wlim, self.priority, self.cfg, self.Phi, self.Gam, self.table,
         self.sched, cs) = controller._kernel_args(mixer)
        self.gains = gains.reshape(n, 1, -1)
        self.cs = cs.reshape(n, 1, -1)
        self.snap = np.empty((n, plant.model.nq + 2 * plant.model.nv + plant.model.na + plant.model.nu
                              + plant.model.nbody * 6))
        self._table(plant)

    def _table(self, plant: MujocoPlant) -> None:
        """The (n, CI_SIZE) contexts: per-vehicle arrays at their row, shared ones at one address."""
        n, d, m = self.n, plant.data, plant.model
        c = np.ascontiguousarray
        per = dict(X=self.X, OUT=self.OUT, OMA=self.OMA, codes=self.codes, values=self.values, snap=self.snap,
                   meas=np.empty((n, 1, 12)), cmd=np.empty((n, 1, 4)), tcodes=np.zeros((n, 1), dtype=np.int64),
                   tvals=np.zeros((n, 1)), gains=self.gains, cs=self.cs, csave=np.empty_like(self.cs))
        shared = dict(qpos=d.qpos, qvel=d.qvel, act_raw=d.act, ctrl=d.ctrl, warm=d.qacc_warmstart,
                      xfrc=d.xfrc_applied, cvel=d.cvel, cdof=d.cdof,       # the hook sets these addresses
                      ids=c(plant._xfrc_ids, dtype=np.int64), lim=self.lim, signs=c(plant._signs, dtype=float),
                      hover=c(plant.params.hover_speeds, dtype=float), fp=np.array([plant._w_max]),
                      rbody=_cloop._rotor_rows(plant), pv=self.pv, Ainv=self.Ainv, A=self.A, wlim=self.wlim,
                      cfg=self.cfg, Phi=self.Phi, Gam=self.Gam, table=self.table, sched=self.sched)
        given: dict[str, np.ndarray | None] = dict(REF=self.REF, R=self.R, noise=self.noise, wind=self.wind,
                                                   pend=self.pend)
        dummies = dict(noise=(1, 1, 12), wind=(1, 1, 3), pend=(1, 1, 4))
        for name, a in given.items():
            if a is None:
                shared[name] = np.zeros(dummies[name])
            elif a.shape[0] == n:
                per[name] = a
            else:                 # one reference for every vehicle
                shared[name] = a[0]
        if plant.rotor_bodies:
            shared["spin"] = np.zeros((1, 4))
        else:
            per["spin"] = np.zeros((n, 1, 4))
        self.keep = (per, shared)
        table = _cb.contexts(n, _ck.CI_SIZE, _ck._ARRAYS, per, shared)
        ints = {_ck.NSUB: self.n_sub, _ck.NV_: 1, _ck.ROWS: self.rows, _ck.EVERY: self.every,
                _ck.SCRATCH: self.scratch, _ck.REFSEP: int(self.REF is not self.R), _ck.IDEAL: int(plant.ideal),
                _ck.LAGGED: int(plant._lagged), _ck.GYRO: int(plant.gyro), _ck.ROTORS: int(plant.rotor_bodies),
                _ck.QS: m.nq, _ck.VS: m.nv, _ck.S0: plant._spin_offset, _ck.DELAY: self.delay,
                _ck.NOISE: int(self.noise is not None), _ck.WIND: int(self.wind is not None),
                _ck.PRIORITY: int(self.priority), _ck.ACTIVE: 1}
        for slot, value in ints.items():
            table[:, slot] = value
        self.ci = table

    def run(self, alone, arrays: bool = False) -> list[FlightLog] | ManyArrays:
        batch, ci, n_sub, T = self.batch, self.ci, self.n_sub, self.T
        hook = _cb.batch_hook()
        assert not isinstance(hook, str)         # _batch_for built it
        offsets = _cb.struct_offsets(batch.model)
        assert not isinstance(offsets, str)
        alive = np.ones(self.n, dtype=bool)
        again: list[int] = []                    # vehicles MuJoCo reset a state of: flown alone
        m = self.plant.model
        nq, nv, na = m.nq, m.nv, m.na
        warning = batch.warning
        t0 = _time.perf_counter()
        k, chunk = 0, _cloop.CHUNK_FIRST_SINGLE
        with contextlib.ExitStack() as stack:
            if not stack.enter_context(_cloop.holding(hook, lambda: _cb.fill(hook, ci, offsets, self.tag))):
                return [alone(i, _cloop.BUSY) for i in range(self.n)]   # taken since _batch_for looked
            while k < T - 1 and alive.any():
                k1 = min(T - 1, k + chunk)
                ids = np.flatnonzero(alive).astype(np.int32)
                ci[ids, _ck.KSTEP], ci[ids, _ck.KSTOP] = k, k1
                ci[ids, _ck.SUB] = ci[ids, _ck.STATUS] = ci[ids, _ck.CALLS] = 0
                before = warning[ids][:, _WATCHED, 1].copy()
                nstep = (k1 - k) * n_sub
                hook.ci[_ck.ACTIVE] = 1
                try:
                    batch.step(ids=None if alive.all() else ids, nstep=nstep)
                finally:
                    hook.ci[_ck.ACTIVE] = 0
                reset = (warning[ids][:, _WATCHED, 1] != before).any(axis=1)
                for i in ids[reset]:
                    again.append(int(i))
                    alive[i] = False
                ok = ids[~reset]
                stopped = ok[ci[ok, _ck.STATUS] == 1]
                for i in stopped:
                    snap = self.snap[i]
                    act = snap[nq + nv:nq + nv + na] if self.plant._lagged else snap[nq + nv + na:nq + nv + na + 4]
                    self._step(int(i), int(ci[i, _ck.ABORT_K]), snap[:nq], snap[nq:nq + nv], act)
                    alive[i] = False
                flown = ok[ci[ok, _ck.STATUS] == 0]
                if np.any(ci[flown, _ck.KSTEP] != k1) or np.any(ci[flown, _ck.CALLS] != nstep):
                    raise RuntimeError("the batch's hook did not run every physics step of the chunk")
                if self.plant.ideal and self.plant._lagged:
                    act_rows = batch.bind("act")
                    act_rows[flown] = batch.bind("ctrl")[flown]
                k = k1
                chunk = _cloop.CHUNK_MIN if len(stopped) else min(_cloop.CHUNK_MAX, 2 * chunk)
        qpos, qvel, ctrl, act = (batch.bind(f) for f in ("qpos", "qvel", "ctrl", "act"))
        for i in np.flatnonzero(alive):          # the last control step: recorded, no hold (simulate's)
            self._step(int(i), T - 1, qpos[i], qvel[i], act[i] if self.plant._lagged else ctrl[i])
        wall = _time.perf_counter() - t0
        n_hist = self.plant.command_history
        ends = {}                                # the delay buffers at the end of each whole flight
        if n_hist:
            hist = batch.bind("history")
            ends = {int(i): command_history(m, hist[i], n_hist)[0] for i in np.flatnonzero(alive)}
        with _cloop.replay_quietly():            # MuJoCo printed its warning once, in the batch
            alones = {i: alone(i, AGAIN) for i in again}
        if arrays:
            codes = self.codes[:, 0].copy()
            t_fail = np.where(codes != 0, self.t[np.maximum(self.k_fail[:, 0], 0)], np.nan)
            return ManyArrays(time=self.time_log, X=self.X, OUT=self.OUT, OMA=self.OMA, REF=self.REF,
                              j_end=self.j_end, codes=codes, t_fail=t_fail, command_history=ends, alone=alones,
                              own_time=self.own_time)
        logs = [alones[i] if i in alones else self.log(i, wall) for i in range(self.n)]
        for i, h in ends.items():
            logs[i].meta["command_history"] = h
        return logs

    def _step(self, i: int, k: int, qpos: np.ndarray, qvel: np.ndarray, act: np.ndarray) -> None:
        """Control step k of vehicle i on the per-step path (simulate's per_step for one vehicle, the hold left
        out: the flight ends at k, by its failure or at its last step), from its state qpos, qvel and the actual
        motor commands act (4,)."""
        every, scratch, R = self.every, self.scratch, self.R
        j = k if every == 1 else (k // every if k % every == 0 else scratch)
        X, OUT, OMA, REF = self.X[i], self.OUT[i], self.OMA[i], self.REF
        xk = X[:, j]
        _from_mujoco(qpos[None, :7], qvel[None, :6], xk)
        xin = xk
        if self.noise is not None:
            xin = np.add(xk, self.noise[i][:, k])
        rk = R[i if R.shape[0] > 1 else 0][:, k]
        if REF is not R and j != scratch:
            REF[i][:, j] = rk
        out = OUT[:, j]
        codes, values = self.codes[i], self.values[i]
        K.control_step(xin, rk, self.gains[i], self.pv, self.Ainv, self.A, self.wlim, self.priority, self.cfg,
                       self.Phi, self.Gam, self.table, self.sched, self.cs[i], out)
        _check_command(out, self.Ainv, self.A, self.wlim, self.priority, codes, values)
        np.sqrt(act[None, :4], out=OMA[:, j])
        if _check(xk, rk[:, 3, 0], self.lim, codes, values):
            self.ended(i, k, j, rk)

    def ended(self, i: int, k: int, j: int, rk: np.ndarray, extra: tuple = ()) -> None:
        """Vehicle i's flight ended at control step k (its row j; rk (1, 6, 3) its reference there): the failure is
        always the last row of a single flight's log (moved there from the scratch row; ``extra``: more (1, rows,
        ...) arrays of vehicle i to move)."""
        every, scratch = self.every, self.scratch
        self.k_fail[i, 0] = k
        if j == scratch:
            j = k // every + 1
            for a in (self.X[i], self.OUT[i], self.OMA[i]) + extra:
                a[:, j] = a[:, scratch]
            self.REF[i][:, j] = rk
            self.own_time[i] = tl = self.time_log.copy()
            tl[j] = self.t[k]
        self.n_valid[i, 0] = j + 1
        self.j_end[i] = j + 1

    def log(self, i: int, wall: float, gains_log: np.ndarray | None = None, n_gains: list | None = None,
            path: str = PATH) -> FlightLog:
        """Vehicle i's FlightLog (gains_log (n, rows, MAX_GAINS) and n_gains: the contract's gains)."""
        codes, k_fail = self.codes[i], self.k_fail[i]
        steps = int(k_fail[0] + 1) if codes[0] else self.T
        R = self.REF[i if self.REF.shape[0] > 1 else 0]
        log = flight_log(self.plant, self.controller, self.limits, X=self.X[i], OUT=self.OUT[i], OMA=self.OMA[i],
                         REF=R, gains_log=None if gains_log is None else gains_log[i:i + 1],
                         n_gains=n_gains or [],
                         time_log=self.own_time.get(i, self.time_log), j_end=int(self.j_end[i]),
                         codes=codes, values=self.values[i], k_fail=k_fail, n_valid=self.n_valid[i],
                         failed_any=False, t=self.t, dt_c=self.dt_c, n_sub=self.n_sub,
                         wall=wall, sense=None, path=path, why=None, every=self.every, control_steps=steps)
        log.meta["threads"] = self.batch.nthread
        return log
