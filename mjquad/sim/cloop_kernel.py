"""The compiled body of the C-side loop's hook (:mod:`mjquad.sim.cloop`): the context layout and one
physics step of a flight, written with the same compiled functions as the per-step path (state read, failure
rules, control step, rotor-spin update), on arrays reached through the addresses in the context."""
from __future__ import annotations

import ctypes
from collections.abc import Callable
from typing import cast

import numba
import numpy as np
from numba import types as nbt
from numba.core import cgutils
from numba.extending import intrinsic
from numba.np.numpy_support import carray

from mjquad.controllers import kernel as K
from mjquad.plant import mujoco as _plant
from mjquad.sim import failure as _failure
from mjquad.vehicle import state as _state

# the per-step path's functions, inlined into the hook's body (mjquad.controllers.kernel.inlined)
_prepare, _from_mujoco = K.inlined(_plant._prepare), K.inlined(_state._from_mujoco)
_check, _check_command = K.inlined(_failure._check), K.inlined(_failure._check_command)

# --- the context: one int64 array; slots below, then (address, 3 dims) per array --------------------------
ACTIVE, DATA, STATUS, KSTEP, SUB, NSUB, ABORT_K, NV_, ROWS, EVERY, SCRATCH, C0 = range(12)
REFSEP, IDEAL, LAGGED, GYRO, ROTORS, QS, VS, S0, DELAY, FAILED, NOISE, WIND, PRIORITY, NQ, NA, NU = range(12, 28)
KSTOP, CALLS = 28, 30
_ARRAYS = ("qpos", "qvel", "act_raw", "ctrl", "warm", "xfrc", "X", "OUT", "OMA", "REF", "R", "noise", "wind",
           "ids", "codes", "values", "lim", "pend", "meas", "cmd", "snap", "signs", "hover", "fp", "spin",
           "tcodes", "tvals", "gains", "pv", "Ainv", "A", "wlim", "cfg", "Phi", "Gam", "table", "sched", "cs",
           "cvel", "cdof", "rbody", "csave")
(A_QPOS, A_QVEL, A_ACT, A_CTRL, A_WARM, A_XFRC, A_X, A_OUT, A_OMA, A_REF, A_R, A_NOISE, A_WIND, A_IDS, A_CODES,
 A_VALUES, A_LIM, A_PEND, A_MEAS, A_CMD, A_SNAP, A_SIGNS, A_HOVER, A_FP, A_SPIN, A_TCODES, A_TVALS, A_GAINS, A_PV,
 A_AINV, A_A, A_WLIM, A_CFG, A_PHI, A_GAM, A_TABLE, A_SCHED, A_CS, A_CVEL, A_CDOF, A_RBODY, A_CSAVE) = range(len(_ARRAYS))
A_BASE = 40                  # int slots 32..39 are free for other layouts (mjquad.envs.inner)
CI_SIZE = A_BASE + 4 * len(_ARRAYS)
@intrinsic
def _void_ptr(typingctx, addr):
    """int64 address -> void*."""
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], cgutils.voidptr_t)
    return nbt.voidptr(nbt.int64), codegen


@intrinsic
def _address(typingctx, ptr):
    """void* -> int64 address."""
    def codegen(context, builder, signature, args):
        return builder.ptrtoint(args[0], cgutils.intp_t)
    return nbt.int64(nbt.voidptr), codegen


# The address casts as compiled code calls them, without the typing context (numba's stubs type a call of an
# intrinsic as one of its typing function, (typingctx, x) -> Never, which would make every compiled caller
# never return to a type checker); the same objects:
_as_ptr = cast(Callable[[int], ctypes.c_void_p], _void_ptr)
_as_int = cast(Callable[[object], int], _address)


@numba.njit(cache=True, inline="always")
def _f1(ci, s):
    b = A_BASE + 4 * s
    return carray(_as_ptr(ci[b]), (ci[b + 1],), np.float64)


@numba.njit(cache=True, inline="always")
def _f2(ci, s):
    b = A_BASE + 4 * s
    return carray(_as_ptr(ci[b]), (ci[b + 1], ci[b + 2]), np.float64)


@numba.njit(cache=True, inline="always")
def _f3(ci, s):
    b = A_BASE + 4 * s
    return carray(_as_ptr(ci[b]), (ci[b + 1], ci[b + 2], ci[b + 3]), np.float64)


@numba.njit(cache=True, inline="always")
def _i1(ci, s):
    b = A_BASE + 4 * s
    return carray(_as_ptr(ci[b]), (ci[b + 1],), np.int64)


@numba.njit(cache=True, inline="always")
def _block(ci, s, rows, cols):
    """The float array of slot s seen as (rows, cols) (its C-contiguous memory; no reshape call)."""
    return carray(_as_ptr(ci[A_BASE + 4 * s]), (rows, cols), np.float64)


@numba.njit(cache=True)
def _rotor_velocities(ci):
    """The part of mj_comVel that depends on the rotor hinge speeds, redone after the hook set them: the
    spatial velocity of each rotor body (a leaf body whose only dof is its hinge, see cloop.unsupported) is
    its parent's plus cdof * qvel of the hinge, in MuJoCo's order of operations (bit for bit: tested). The
    hinge dof's cdof_dot uses the parent's velocity only, and no other body moves with a hinge."""
    b = A_BASE + 4 * A_RBODY
    rb = carray(_as_ptr(ci[b]), (ci[b + 1], ci[b + 2]), np.int64)     # rows: body, parent, dof
    cvel, cdof, qvel = _f2(ci, A_CVEL), _f2(ci, A_CDOF), _f1(ci, A_QVEL)
    for r in range(rb.shape[0]):
        body, parent, dof = rb[r, 0], rb[r, 1], rb[r, 2]
        w = qvel[dof]
        for i in range(6):
            cvel[body, i] = cvel[parent, i] + cdof[dof, i] * w


@numba.njit(cache=True)
def _control(ci, qpos2, qvel2, ctrl, act, spin):
    """The control step at ci[KSTEP] (see the module doc); False when it stops for simulate (a failure)."""
    N, k = ci[NV_], ci[KSTEP]
    ideal, lagged, gyro = ci[IDEAL] != 0, ci[LAGGED] != 0, ci[GYRO] != 0
    if ideal and lagged:          # the previous hold ends with act = ctrl (MujocoPlant._bound_hold)
        act[:, :] = ctrl
    every = ci[EVERY]
    j = k if every == 1 else (k // every if k % every == 0 else ci[SCRATCH])
    X, OUT, OMA = _f3(ci, A_X), _f3(ci, A_OUT), _f3(ci, A_OMA)
    xk = X[:, j]
    _from_mujoco(qpos2[:, :7], qvel2[:, :6], xk)
    codes, values = _i1(ci, A_CODES), _f1(ci, A_VALUES)
    if ci[FAILED] != 0:
        for n in range(N):
            if codes[n] != 0:
                xk[n, :] = np.nan
    R4 = carray(_as_ptr(ci[A_BASE + 4 * A_R]), (N, ci[A_BASE + 4 * A_R + 2], 6, 3), np.float64)
    rk = R4[:, k - ci[C0]]
    tcodes, tvals = _i1(ci, A_TCODES), _f1(ci, A_TVALS)
    tcodes[:] = codes
    tvals[:] = values
    if _check(xk, rk[:, 3, 0], _f1(ci, A_LIM), tcodes, tvals):
        for n in range(N):
            if tcodes[n] != 0 and codes[n] == 0:      # a new failure: simulate takes this step
                _stop(ci, k)
                return False
    xin = xk
    if ci[NOISE] != 0:
        meas = _f2(ci, A_MEAS)
        noise = _f3(ci, A_NOISE)
        for n in range(N):
            for i in range(12):
                meas[n, i] = xk[n, i] + noise[n, k, i]
        xin = meas
    if ci[REFSEP] != 0 and j != ci[SCRATCH]:
        REF = carray(_as_ptr(ci[A_BASE + 4 * A_REF]), (N, ci[ROWS], 6, 3), np.float64)
        REF[:, j] = rk
    out = OUT[:, j]
    cs, csave = _f2(ci, A_CS), _f2(ci, A_CSAVE)
    csave[:, :] = cs
    K.control_step(xin, rk, _f2(ci, A_GAINS), _f1(ci, A_PV), _f2(ci, A_AINV), _f2(ci, A_A), _f1(ci, A_WLIM),
                   ci[PRIORITY] != 0, _f1(ci, A_CFG), _f2(ci, A_PHI), _f1(ci, A_GAM), _f2(ci, A_TABLE),
                   _f1(ci, A_SCHED), cs, out)
    if _check_command(out, _f2(ci, A_AINV), _f2(ci, A_A), _f1(ci, A_WLIM), ci[PRIORITY] != 0, tcodes, tvals):
        cs[:, :] = csave          # a command that is not finite: simulate takes this step from the same state
        _stop(ci, k)
        return False
    oma = OMA[:, j]
    for n in range(N):
        for i in range(4):
            oma[n, i] = np.sqrt(act[n, i])
    if ci[FAILED] != 0:
        hover = _f1(ci, A_HOVER)
        for n in range(N):
            if codes[n] != 0:
                for i in range(4):
                    out[n, K.OUT_OMEGA + i] = hover[i]
    cmd = _f2(ci, A_CMD)
    for n in range(N):
        for i in range(4):
            cmd[n, i] = out[n, K.OUT_OMEGA + i]
    if ci[DELAY] != 0:
        pend = _f3(ci, A_PEND)
        slot = k % ci[DELAY]
        for n in range(N):
            for i in range(4):
                c = cmd[n, i]
                cmd[n, i] = pend[slot, n, i]
                pend[slot, n, i] = c
    if ci[WIND] != 0:
        wind, xfrc, ids = _f3(ci, A_WIND), _f2(ci, A_XFRC), _i1(ci, A_IDS)
        for n in range(N):
            for i in range(3):
                xfrc[ids[n], i] = wind[n, k, i]
    _prepare(cmd, ctrl, act, spin, _f1(ci, A_SIGNS), _f1(ci, A_FP)[0], ideal, gyro)
    return True


@numba.njit(cache=True)
def _stop(ci, k):
    """Stop the flight for simulate at control step k: save the integration state (restored by CLoop._restore)."""
    snap = _f1(ci, A_SNAP)
    i = 0
    xfrc = _f2(ci, A_XFRC)
    for a in (_f1(ci, A_QPOS), _f1(ci, A_QVEL), _f1(ci, A_ACT), _f1(ci, A_CTRL), _f1(ci, A_WARM),
              xfrc.reshape(xfrc.size)):
        snap[i:i + a.size] = a
        i += a.size
    ci[STATUS] = 1
    ci[ABORT_K] = k


def _hook_body(dptr, ctx):
    """One physics step of the flight in ci = the context at address ctx; True when the rotor hinge speeds were
    written (and the rotor bodies' velocities updated, :func:`_rotor_velocities`)."""
    return flight_step(carray(_as_ptr(ctx), (CI_SIZE,), np.int64), _as_int(dptr))


@numba.njit(cache=True, inline="always")
def flight_step(ci, data):
    """:func:`_hook_body` on the context ci for the mjData at address data (the batch's hook,
    :mod:`mjquad.sim.cloop_batch`, calls it with each simulation's context)."""
    if ci[ACTIVE] == 0 or data != ci[DATA]:
        return False
    if ci[STATUS] != 0:           # stopped: hold the rest of the chunk one step from the saved state
        snap, i = _f1(ci, A_SNAP), 0
        for a in (_f1(ci, A_QPOS), _f1(ci, A_QVEL), _f1(ci, A_ACT)):
            a[:] = snap[i:i + a.size]
            i += a.size
        return False
    ci[CALLS] += 1
    if ci[KSTEP] >= ci[KSTOP]:    # never past the chunk (MuJoCo's reset of a bad state runs mj_forward again)
        return False
    qpos2, qvel2, ctrl, act, spin = _views(ci)
    wrote = True
    if ci[SUB] == 0:
        if not _control(ci, qpos2, qvel2, ctrl, act, spin):
            return False
    else:
        wrote = _follow(ci, ctrl, act, spin)
    return _substep_done(ci, wrote, NSUB, KSTEP)


@numba.njit(cache=True)
def _views(ci):
    """(qpos (N, nq / N), qvel (N, nv / N), ctrl (N, 4), act (N, 4), rotor hinge speeds (N, 4)): the vehicles'
    blocks of MuJoCo's arrays (act is ctrl without motor lag; the hinge speeds a scratch without rotor bodies)."""
    N = ci[NV_]
    qpos2 = _block(ci, A_QPOS, N, ci[QS])
    qvel2 = _block(ci, A_QVEL, N, ci[VS])
    ctrl = _block(ci, A_CTRL, N, 4)
    act = _block(ci, A_ACT, N, 4) if ci[LAGGED] != 0 else ctrl
    s0 = ci[S0]
    spin = qvel2[:, s0:s0 + 4] if ci[ROTORS] != 0 else _f2(ci, A_SPIN)[:, 0:4]
    return qpos2, qvel2, ctrl, act, spin


@numba.njit(cache=True)
def _follow(ci, ctrl, act, spin):
    """A physics step inside a hold: the lagged speeds move, so the hinges follow (True: they were written)."""
    if ci[IDEAL] != 0:
        return False
    _prepare(None, ctrl, act, spin, _f1(ci, A_SIGNS), 0.0, False, ci[GYRO] != 0)
    return True


@numba.njit(cache=True)
def _substep_done(ci, wrote, nsub, count):
    """Count the physics step in ci[SUB] (a hold is ci[nsub] of them; ci[count] counts the holds) and update
    the rotor bodies' velocities when the hinge speeds were written; returns whether they were."""
    sub = ci[SUB] + 1
    if sub == ci[nsub]:
        sub = 0
        ci[count] += 1
    ci[SUB] = sub
    if wrote and ci[ROTORS] != 0:
        _rotor_velocities(ci)
        return True
    return False
