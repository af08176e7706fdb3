"""The C-side loop inside MuJoCo's batch engine: each simulation's whole control step inside ``Batch.step``.

``mujoco.batch.Batch`` steps many simulations of one model on a thread pool; by default one mjData per thread
serves many simulations (each simulation is its state row, loaded into that mjData for a call and saved back),
so the hook can recognise a simulation neither by its mjData's address nor by its arrays'. It recognises it by
``d->userdata[0]``, part of the state row (the batch's model is compiled with ``nuserdata`` = 1): the batch's
tag (:func:`mjquad.plant.batch.tag_rows`, unique in the process, in the context's header) plus one more than
the simulation's index into a table of one-vehicle contexts of :mod:`mjquad.sim.cloop` (one row of CI_SIZE int64 per
simulation). At each physics step the hook writes the addresses of the arrays of the mjData it was given (qpos,
qvel, act, ctrl, qacc_warmstart, xfrc_applied, cvel, cdof) into that simulation's context and runs the one
flight step of the single C-side loop (:func:`mjquad.sim.cloop_kernel.flight_step`) on it: the same compiled
code on the same numbers, so a simulation flies the flight ``simulate`` flies on a one-vehicle MujocoPlant.
That step is one compiled function: the control step and the per-step path's functions it calls are inlined
into it (:func:`mjquad.controllers.kernel.inlined`). numba's cache of this body is invalidated only by a change
of this file, not of the functions inlined into it: after changing those, clear the caches (``make clean``).

The array pointers are read from the mjData struct at byte offsets found once per process and model layout
(:func:`struct_offsets`): the struct memory of two probe mjData of the model is scanned for the known array
addresses, read through ``/proc/self/mem`` (an unmapped page is an error there, never a crash), and an offset
serves only when it holds its array's address in both probes. Otherwise the batch falls back with the reason.
"""
from __future__ import annotations

import mujoco
import numba
import numpy as np
from numba.np.numpy_support import carray

from mjquad.sim import cloop
from mjquad.sim.cloop_kernel import (
    A_ACT,
    A_BASE,
    A_CDOF,
    A_CTRL,
    A_CVEL,
    A_QPOS,
    A_QVEL,
    A_WARM,
    A_XFRC,
    ACTIVE,
    CI_SIZE,
    DATA,
    _as_int,
    _as_ptr,
    flight_step,
)

#: The mjData arrays whose pointers the hook reads from the struct, and the context slots they fill (userdata
#: last: the simulation's index, no slot).
FIELDS = ("qpos", "qvel", "act", "ctrl", "qacc_warmstart", "xfrc_applied", "cvel", "cdof", "userdata")
_SLOTS = (A_QPOS, A_QVEL, A_ACT, A_CTRL, A_WARM, A_XFRC, A_CVEL, A_CDOF)

# --- the batch hook's own context: a header, then the byte offsets of FIELDS in the mjData struct -------
B_TABLE, B_NSIM, B_TAG = 1, 2, 3  # slot 0 is ACTIVE (cloop's rule for every layout); B_TAG: the batch's tag
B_OFF = 4
B_SIZE = B_OFF + len(FIELDS)

#: How far into an mjData struct the offsets are looked for, bytes (MuJoCo 4.0.1: the pointers lie at
#: ~160 kB, after the solver statistics).
SCAN_BYTES = 1 << 21
_OFFSETS: dict = {}               # by model layout: the offsets (array) or why they were not found (a string)


@numba.njit(cache=True, inline="always")
def _word(address):
    return carray(_as_ptr(address), (1,), np.int64)[0]


@numba.njit(cache=True, inline="always")
def locate(ctx, base, size):
    """The address of the context (``size`` int64, a row of the table) of the simulation that the mjData at
    address ``base`` is stepping, its mjData array slots and DATA set from that mjData; 0 when the hook is not
    active or the mjData is none of the table's simulations. Any layout whose first slots are the C-side
    loop's (:mod:`mjquad.sim.cloop_kernel`: the flights' and the environments', :mod:`mjquad.envs.inner`)."""
    bt = carray(_as_ptr(ctx), (B_SIZE,), np.int64)
    if bt[ACTIVE] == 0:
        return 0
    ud = carray(_as_ptr(_word(base + bt[B_OFF + 8])), (1,), np.float64)
    # userdata[0] = the batch's tag + index + 1 (mjquad.plant.batch.tag_rows): another batch's simulation, an
    # mjData of anyone else's, or one MuJoCo reset (userdata cleared) falls outside [0, nsim)
    s = int(ud[0]) - bt[B_TAG] - 1
    if s < 0 or s >= bt[B_NSIM]:
        return 0
    row = bt[B_TABLE] + s * (size * 8)
    ci = carray(_as_ptr(row), (size,), np.int64)
    for q in range(8):
        off = bt[B_OFF + q]
        ci[A_BASE + 4 * _SLOTS[q]] = _word(base + off) if off >= 0 else 0
    ci[DATA] = base
    return row


def _batch_body(dptr, ctx):
    """One physics step of the simulation whose index is d->userdata[0] (see the module doc)."""
    base = _as_int(dptr)
    row = locate(ctx, base, CI_SIZE)
    if row == 0:
        return False
    return flight_step(carray(_as_ptr(row), (CI_SIZE,), np.int64), base)


def batch_hook() -> cloop._Hook | str:
    """The process's batch hook (built on first use), or why it cannot be built."""
    return cloop.hook_for(_batch_body, B_SIZE)


def _struct_words(d: mujoco.MjData) -> np.ndarray:
    """The first SCAN_BYTES of d's struct as int64 words (fewer where the memory ends)."""
    out = bytearray()
    with open("/proc/self/mem", "rb", buffering=0) as mem:
        mem.seek(d._address)
        while len(out) < SCAN_BYTES:
            try:
                page = mem.read(4096)
            except OSError:
                break
            if not page:
                break
            out += page
    n = len(out) // 8
    return np.frombuffer(bytes(out[:8 * n]), dtype=np.int64)


def struct_offsets(model: mujoco.MjModel) -> np.ndarray | str:
    """(len(FIELDS),) int64 byte offsets of FIELDS' pointers in an mjData of ``model``'s layout, or why they
    were not found (a string); -1 for an empty array. An offset serves when it holds its array's address in two probe mjData; where
    several do (an empty array before it has the same address), the first of them."""
    if model.nuserdata < 1:
        return "the model has no userdata (the batch's model is compiled with nuserdata = 1)"
    key = (model.nq, model.nv, model.na, model.nu, model.nbody, model.nuserdata, model.nsensordata,
           model.nplugin, model.nmocap, model.neq)
    if key not in _OFFSETS:
        try:
            found = []
            for _ in range(2):
                d = mujoco.MjData(model)
                words = _struct_words(d)
                found.append([set((np.flatnonzero(words == getattr(d, f).ctypes.data) * 8).tolist())
                              for f in FIELDS])
            offs = []
            for f, a, b in zip(FIELDS, *found):
                if getattr(d, f).size == 0:       # an empty array (act without motor lag): never read
                    offs.append(-1)
                    continue
                both = sorted(a & b)
                if not both:
                    raise LookupError(f"the pointer of mjData.{f} was not found in the struct")
                offs.append(both[0])
            _OFFSETS[key] = np.array(offs, dtype=np.int64)
        except (OSError, LookupError) as exc:
            _OFFSETS[key] = f"the mjData struct could not be read ({exc})"
    return _OFFSETS[key]


def contexts(n: int, size: int, names, per: dict, shared: dict) -> np.ndarray:
    """(n, size) int64: one context a simulation, array slot ``names.index(name)`` of each array: those of
    ``per`` ((n, 1, ...) each) at their row (row s: the address of ``a[s]``, the dims of ``a[0]``), those of
    ``shared`` at one address in every row (:func:`mjquad.sim.cloop.set_array`). The caller keeps the arrays
    alive."""
    table = np.zeros((n, size), dtype=np.int64)
    slot = {name: s for s, name in enumerate(names)}
    for name, a in (per | shared).items():
        s = slot[name]
        b = A_BASE + 4 * s
        if name in per:
            cloop.set_array(table[0], s, a[0], name)
            table[:, b] = a.ctypes.data + np.arange(n, dtype=np.int64) * a.strides[0]
        else:
            cloop.set_array(table[0], s, a, name)
            table[:, b] = table[0, b]
        table[:, b + 1:b + 4] = table[0, b + 1:b + 4]
    return table


def fill(hook: cloop._Hook, table: np.ndarray, offsets: np.ndarray, tag: int) -> None:
    """The batch hook's context for ``table`` ((nsim, size) int64, C-contiguous, kept alive by the caller) of the
    batch whose simulations carry ``tag`` (:func:`mjquad.plant.batch.tag_rows`); ACTIVE stays 0 (the caller sets
    it around each call of the batch)."""
    bt = hook.ci
    bt[:] = 0
    bt[B_TABLE] = table.ctypes.data
    bt[B_NSIM] = table.shape[0]
    bt[B_TAG] = tag
    bt[B_OFF:B_OFF + len(FIELDS)] = offsets
