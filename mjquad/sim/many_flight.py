"""One batch flight of :func:`mjquad.sim.many.simulate_many`: the n one-vehicle flights' arrays (one vehicle's
layout of the C-side loop each, stacked), run through ``Batch.step`` with the built-ins' control step inside
it, each vehicle's failing step flown on the per-step path's compiled functions, and the n logs (or the
arrays, :class:`ManyArrays`) built from them."""
from __future__ import annotations

import contextlib
import dataclasses
import time as _time

import numpy as np

from mjquad.controllers import kernel as K
from mjquad.plant.batch import initial_rows
from mjquad.plant.mujoco import MujocoPlant, command_history
from mjquad.sim import cloop as _cloop
from mjquad.sim import cloop_batch as _cb
from mjquad.sim import cloop_kernel as _ck
from mjquad.sim.assemble import flight_log
from mjquad.sim.failure import Limits, _check, _check_command
from mjquad.sim.log import FlightLog
from mjquad.sim.many_contract import _WATCHED, AGAIN
from mjquad.vehicle.mixer import Mixer
from mjquad.vehicle.state import _from_mujoco

#: meta["path"] of a vehicle flown inside the batch's step.
PATH = "batch"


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


class BatchFlight:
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
