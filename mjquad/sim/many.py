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

import os
from pathlib import Path

import mujoco
import mujoco.batch
import numpy as np

from mjquad.controllers.contract import check_controller
from mjquad.errors import InputError
from mjquad.plant import hover_state
from mjquad.plant.batch import batch_model, set_params
from mjquad.plant.mujoco import MujocoPlant
from mjquad.plant.perturbations import Disturbance, Perturbation, VehicleDisturbances
from mjquad.sim import cloop as _cloop
from mjquad.sim import cloop_batch as _cb
from mjquad.sim.failure import Limits
from mjquad.sim.log import FlightLog
from mjquad.sim.loop import MAX_LOG_ROWS, _fast_path, reference_rows, references, simulate
from mjquad.sim.many_contract import fly_contract
from mjquad.sim.many_flight import BatchFlight, ManyArrays
from mjquad.sim.rates import control_substeps
from mjquad.vehicle.mixer import Mixer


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
    flight = BatchFlight(batch, plant, controller, mixer, rows(fns, t, 1 if len(fns) == 1 else n), t, dt_c, n_sub,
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
