"""simulate_many for a controller of the contract (one that is not a built-in's compiled step): the batch's state
at each control step as one (n, 12) array through the controller's ``compute``, the one mixer, and the hold
between the batch's calls (``Batch.step``: the whole hold at once for ideal motors, else one physics step a
call with the rotor hinges set to the lagged speeds before each, as ``MujocoPlant`` holds).

The arithmetic is simulate's per-step contract path on the batch's rows: vehicle i's log equals the log of its
flight alone (N = 1) wherever the controller computes each vehicle's row on its own (a row-by-row law; numpy's
elementwise functions do). A vehicle that fails ends its log there and is stepped no more; the controller
keeps seeing its state, NaN, in its row. A vehicle MuJoCo resets a bad state of is flown again alone.
"""
from __future__ import annotations

import time as _time

import numpy as np

from mjquad.controllers import kernel as K
from mjquad.controllers.contract import raised, takes_keyword
from mjquad.errors import InputError
from mjquad.plant.mujoco import _prepare
from mjquad.sim import cloop as _cloop
from mjquad.sim.contract_step import _ContractStep
from mjquad.sim.failure import CODE_COMMAND, CODE_MUJOCO, _check
from mjquad.sim.log import FlightLog
from mjquad.sim.loop import MAX_GAINS
from mjquad.vehicle.state import _from_mujoco

#: meta["path"] of a vehicle flown in the batch through the contract.
PATH = "batch-contract"
#: meta["path_reason"] of a vehicle flown again alone (either path of simulate_many).
AGAIN = "MuJoCo reset a bad state of this vehicle in the batch: flown again alone with simulate"
#: MuJoCo's instability warnings (the batch counts them per simulation: ``Batch.warning[i, w, 1]``).
_WATCHED = [int(w) for w in CODE_MUJOCO]


def fly_contract(f, alone) -> list[FlightLog]:
    """The n flights of the batch flight ``f`` (mjquad.sim.many_flight.BatchFlight) through the contract; ``alone(i,
    why)`` flies vehicle i alone with simulate."""
    batch, plant, controller, n, T, every, scratch = f.batch, f.plant, f.controller, f.n, f.T, f.every, f.scratch
    reset_kw = {"position_loop": f.flags} if takes_keyword(controller.reset, "position_loop") else {}
    try:
        controller.reset(n, dt=f.dt_c, **reset_kw)
    except InputError:
        raise
    except Exception as exc:
        raise raised(controller.name, "reset", exc) from exc
    n_gains: list = []
    step = _ContractStep(controller, f.mixer, n, f.flags, n_gains)
    gains_log = np.full((n, f.rows, MAX_GAINS), np.nan)
    qpos, qvel, ctrl, xfrc = (batch.bind(x) for x in ("qpos", "qvel", "ctrl", "xfrc_applied"))
    act = batch.bind("act") if plant._lagged else ctrl
    s0 = plant._spin_offset
    spin = qvel[:, s0:s0 + 4] if plant.rotor_bodies else np.zeros((n, 4))
    signs, w_max, ideal, gyro = plant._signs, plant._w_max, plant.ideal, plant.gyro
    body = int(plant._xfrc_ids[0])
    R = f.R[:, 0] if f.R.shape[0] == n else np.repeat(f.R[:, 0], n, axis=0)       # (n, T, 6, 3)
    X, OUT, OMA = f.X[:, 0], f.OUT[:, 0], f.OMA[:, 0]          # (n, rows, ...)
    codes, values = f.codes[:, 0], f.values[:, 0]
    measured, bad = np.empty((n, 12)), np.zeros(n, dtype=bool)
    alive = np.ones(n, dtype=bool)
    again: list[int] = []
    warning = batch.warning
    t0 = _time.perf_counter()
    xk, out, gk, oma = np.empty((n, 12)), np.empty((n, K.OUT_SIZE)), np.empty((n, MAX_GAINS)), np.empty((n, 4))
    for k in range(T):
        j = k if every == 1 else (k // every if k % every == 0 else scratch)
        # the step on work rows, copied into the logs of the vehicles still flying (a failed vehicle's last row,
        # moved off the scratch row, must stay); each work row starts as the log's row, as simulate's does
        out[:], gk[:] = OUT[:, j], gains_log[:, j]
        _from_mujoco(qpos[:, :7], qvel[:, :6], xk)
        xk[~alive] = np.nan
        xin = xk
        if f.noise is not None:
            np.add(xk, f.noise[:, 0, k], out=measured)
            xin = measured
        rk = R[:, k]
        step(float(f.t[k]), xin.copy(), rk.copy(), out, gk, bad)
        if bad.any():
            fresh = bad & (codes == 0)
            codes[fresh], values[fresh] = CODE_COMMAND, np.nan
            bad[:] = False
        np.sqrt(act, out=oma)
        X[alive, j], OUT[alive, j], gains_log[alive, j], OMA[alive, j] = xk[alive], out[alive], gk[alive], oma[alive]
        if f.REF is not f.R and j != scratch:
            f.REF[alive, 0, j] = rk[alive]
        _check(xk, rk[:, 3, 0], f.lim, codes, values)
        for i in np.flatnonzero(alive & (codes != 0)):
            f.ended(int(i), k, j, rk[i:i + 1], (gains_log[i:i + 1],))
        alive &= codes == 0
        if k == T - 1 or not alive.any():
            break
        command = out[:, K.OUT_OMEGA:K.OUT_OMEGA + 4]
        if f.pend is not None:        # a delay: a ring of the last commands; apply the oldest, keep this one
            slot = k % f.delay
            command, f.pend[:, slot, 0] = f.pend[:, slot, 0].copy(), command
        if f.wind is not None:
            xfrc[:, body, :3] = f.wind[:, 0, k]
        ids = np.flatnonzero(alive).astype(np.int32)
        sel = None if alive.all() else ids
        before_w = warning[ids][:, _WATCHED, 1].copy()
        _prepare(np.ascontiguousarray(command), ctrl, act, spin, signs, w_max, ideal, gyro)
        if ideal:                     # the speeds are constant over the hold
            batch.step(ids=sel, nstep=f.n_sub)
            if plant._lagged:
                act[:] = ctrl
        else:
            batch.step(ids=sel, nstep=1)
            for _ in range(f.n_sub - 1):
                _prepare(None, ctrl, act, spin, signs, w_max, False, gyro)
                batch.step(ids=sel, nstep=1)
        reset = (warning[ids][:, _WATCHED, 1] != before_w).any(axis=1)
        for i in ids[reset]:
            again.append(int(i))
            alive[i] = False
    wall = _time.perf_counter() - t0
    logs = [f.log(i, wall, gains_log, n_gains, PATH) for i in range(n)]
    with _cloop.replay_quietly():
        for i in again:
            logs[i] = alone(i, AGAIN)
    return logs
