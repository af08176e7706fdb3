"""The candidates' flights of a tuning cost, and what the cost reads of them.

On the MuJoCo plant without sensors every vehicle (a candidate in a run, on one plant of the robust set) is a
simulation of the one-vehicle model in one ``mujoco.batch.Batch`` (:func:`mjquad.sim.many.simulate_many`): the
built-in controller's compiled control step inside the batch's step on every thread, per-vehicle physical
parameters (a :class:`~mjquad.plant.perturbations.Perturbation` each) set per simulation, so a whole population
is one batch whose cost is linear in its size. Each vehicle's flight is, bit for bit, its flight alone on a
one-vehicle MujocoPlant (tests/test_batch.py), which is also what a composed model of many vehicles flew
(the vehicles do not interact; tests/test_cost.py holds the batched costs to one-at-a-time ones bit for bit).

The analytic plant (a numpy model, batched by its own arrays) and flights with sensors (the per-step sensing
path, which the batch does not fly) fly as one :func:`mjquad.sim.simulate` of a plant of n vehicles.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from mjquad.sim import simulate


@dataclasses.dataclass
class Flights:
    """What a cost reads of n flights on a common control grid.

    time (T,) s;  errors (n, T, 4) reference - actual of (phi, theta, psi, z) (0 after a vehicle's failure);
    saturated (n, T) bool;  t_fail (n,) s, NaN where the flight did not fail;  state_end (n, 12) the state at T;
    omegas_end (n, 4) rad/s the actual rotor speeds at T;  command_prev (n, 4) the rotor command of the control
    step before the last (the one a one-period delay holds pending at T);  history_end (n, 4, n_hist) the
    actuators' delay buffers at T (n_hist = 0 without them);  path: the loop that flew them ("batch",
    "c-loop", ...).  Rows of a failed vehicle past its failure carry no information.
    """

    time: np.ndarray
    errors: np.ndarray
    saturated: np.ndarray
    t_fail: np.ndarray
    state_end: np.ndarray
    omegas_end: np.ndarray
    command_prev: np.ndarray
    history_end: np.ndarray
    path: str

    @property
    def sat_end(self) -> np.ndarray:
        """(n,) bool: a rotor clipped at the last control step that was held (still saturating at T)."""
        return self.saturated[:, -2] if self.saturated.shape[1] > 1 else np.zeros(len(self.saturated), bool)


def batched(problem) -> bool:
    """Whether the problem's flights take MuJoCo's batch engine (the MuJoCo plant, no sensors)."""
    return problem.plant == "mujoco" and problem.sensors is None


def fly(problem, plant, controller, refs: list, *, params=None, disturbance=None, sensing=None,
        threads: int | None = None, reuse=None) -> Flights:
    """The flights of ``controller`` (one gain row per vehicle) along refs (n scenarios) for problem.horizon s.

    plant: a one-vehicle MujocoPlant when :func:`batched` (the batch's model; params: (n,) Perturbation or None
    per vehicle; threads: the batch's, None: every core this process may use), else the problem's plant of n
    vehicles (already perturbed; params must be None).  disturbance: Disturbance or VehicleDisturbances.
    sensing: the problem's Sensing (composed path only).  reuse: the caller's
    :class:`~mjquad.sim.many.BatchReuse` for this plant (the batch path; None: a new batch each call).
    """
    rate = problem.rate(plant.timestep)
    limits = problem.limits()
    n = len(refs)
    if batched(problem):
        from mjquad.sim.many import fly_batch
        logs = fly_batch(plant, controller, refs, n=n, params=params, threads=threads, duration=problem.horizon,
                         control_rate=rate, limits=limits, disturbance=disturbance, _reuse=reuse, arrays=True)
        if isinstance(logs, list):    # not flown in the batch's step: each vehicle's log
            return _from_logs(logs, plant.command_history)
        return _from_arrays(logs, plant.command_history)
    if params is not None:
        raise ValueError("per-vehicle params fly on the batch only")
    log = simulate(plant, controller, refs, duration=problem.horizon, control_rate=rate, limits=limits,
                   disturbance=disturbance, sensing=sensing)
    lead = (lambda a: a[None]) if n == 1 else (lambda a: a)   # a single vehicle's log has no batch axis
    state, oma, cmd = lead(log.state), lead(log.omegas_actual), lead(log.omegas)
    hist = plant.read_command_history() if hasattr(plant, "read_command_history") else np.empty((n, 4, 0))
    return Flights(time=log.time, errors=lead(log.errors)[..., :4], saturated=lead(log.saturated),
                   t_fail=np.atleast_1d(log.t_fail).copy(), state_end=state[:, -1], omegas_end=oma[:, -1],
                   command_prev=cmd[:, -2] if len(log.time) > 1 else cmd[:, -1], history_end=hist,
                   path=log.meta["path"])


def _empty(n: int, T: int, n_hist: int) -> dict:
    """Flights' per-vehicle arrays of n vehicles over T rows, before any vehicle's are filled in."""
    return dict(errors=np.zeros((n, T, 4)), saturated=np.zeros((n, T), dtype=bool),
                state_end=np.full((n, 12), np.nan), omegas_end=np.full((n, 4), np.nan),
                command_prev=np.full((n, 4), np.nan), history_end=np.full((n, 4, n_hist), np.nan))


def _fill(a: dict, i: int, g, T: int, n_hist: int) -> None:
    """Vehicle i's rows of a (from _empty) from its log g, which flew to the end."""
    a["errors"][i] = g.errors[:, :4]
    a["saturated"][i] = g.saturated
    a["state_end"][i], a["omegas_end"][i] = g.state[-1], g.omegas_actual[-1]
    a["command_prev"][i] = g.omegas[-2] if T > 1 else g.omegas[-1]
    if n_hist:
        a["history_end"][i] = g.meta["command_history"]


def _from_logs(logs: list, n_hist: int) -> Flights:
    """The Flights of simulate_many's n one-vehicle logs (a failed vehicle's log ends at its failure)."""
    n = len(logs)
    full = next((g for g in logs if g.ok), None)
    T = max(len(g.time) for g in logs)
    time = full.time if full is not None else max(logs, key=lambda g: len(g.time)).time
    a = _empty(n, T, n_hist)
    t_fail = np.empty(n)
    for i, g in enumerate(logs):
        t_fail[i] = g.t_fail
        if g.ok:                  # a failed run's cost is its failure time's (its rows are not read)
            _fill(a, i, g, T, n_hist)
    return Flights(time=time, t_fail=t_fail, path=logs[0].meta["path"], **a)


def _from_arrays(b, n_hist: int) -> Flights:
    """The Flights of simulate_many's arrays (:class:`mjquad.sim.many_flight.ManyArrays`): what :func:`_from_logs`
    reads of the logs the batch would build of them, element for element (the same operations on the same
    numbers), without the logs."""
    from mjquad.controllers import kernel as K
    from mjquad.vehicle.state import CHANNEL_INDEX, wrap_angle
    n = len(b.codes)
    lens = b.j_end.copy()
    ok = b.codes == 0
    t_fail = b.t_fail.copy()
    for i, g in b.alone.items():
        lens[i], ok[i], t_fail[i] = len(g.time), g.ok, g.t_fail
    T = int(lens.max())
    first = int(np.argmax(ok)) if ok.any() else int(np.argmax(lens))   # _from_logs' log of the time column
    time = (b.alone[first].time if first in b.alone else b.own_time.get(first, b.time)[:lens[first]])
    a = _empty(n, T, n_hist)
    v = np.array([i for i in np.flatnonzero(ok) if i not in b.alone], dtype=int)   # flown to the end in the batch
    if len(v):
        every = len(v) == n              # then views of the batch's rows, not copies (OUT is 31 columns wide)
        rows = slice(None) if every else v
        X, OUT, OMA = b.X[:, 0], b.OUT[:, 0], b.OMA[:, 0]
        R = b.REF[:, 0]
        r_rows = rows if len(R) > 1 else slice(None)     # one reference for every vehicle: broadcast
        e = a["errors"] if every else np.empty((len(v), T, 4))
        # reference - actual per channel; phi and theta against the log's reference used (OUT_REF)
        refs = (OUT[rows, :T, K.OUT_REF], OUT[rows, :T, K.OUT_REF + 3], R[r_rows, :T, 2, 0], R[r_rows, :T, 3, 0])
        for c, ref in enumerate(refs):
            np.subtract(ref, X[rows, :T, CHANNEL_INDEX[c]], out=e[..., c])
        e[..., 2] = wrap_angle(e[..., 2])
        if not every:
            a["errors"][v] = e
        a["saturated"][v] = OUT[rows, :T, K.OUT_SAT] > 0.5
        a["state_end"][v], a["omegas_end"][v] = X[rows, T - 1], OMA[rows, T - 1]
        a["command_prev"][v] = OUT[rows, T - 2 if T > 1 else T - 1, K.OUT_OMEGA:K.OUT_OMEGA + 4]
        for i in v if n_hist else ():
            a["history_end"][i] = b.command_history[int(i)]
    for i, g in b.alone.items():
        if g.ok:
            _fill(a, i, g, T, n_hist)
    return Flights(time=time, t_fail=t_fail, path=b.alone[0].meta["path"] if 0 in b.alone else b.path, **a)
