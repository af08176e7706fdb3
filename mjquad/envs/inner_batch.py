"""The environments' C-side inner loop on MuJoCo's batch engine: one agent step of every vehicle in one
``Batch.step(nstep=inner * n_inner)``.

A fleet on the batch engine (:class:`mjquad.plant.batch_plant.BatchPlant`) flies vehicle i in simulation i
of a ``mujoco.batch.Batch``. Here the composed model's compiled inner loop (:func:`mjquad.envs.inner.inner_step`:
sensor noise, the action map, control delay, gusts, the rotor hinges at the actual speeds) runs inside that
one call, per simulation, on a one-vehicle context: the hook recognises the simulation by its
``d->userdata[0]`` and reads the mjData's array pointers from the struct (:func:`mjquad.sim.cloop_batch.locate`,
the flights' batch path's), then calls the composed model's inner step on row i of a table of contexts whose
per-vehicle arrays are row i of the fleet's (the action, noise and gust tables, the delay ring, the attitude
map's controller state). The same compiled functions on the same numbers, one vehicle at a time: every
vehicle flies what the Python loop over ``BatchPlant.step`` flies, bit for bit (tests/test_envs_batch_inner.py),
at any number of threads (each simulation writes only its own rows).

An agent step in which MuJoCo reported a bad state in any simulation (MuJoCo resets that simulation's data,
and its userdata with it, so the hook no longer recognises it) is flown again by the Python loop from a
checkpoint of every state row taken before it, as the composed model's inner loop does.
"""
from __future__ import annotations

import mujoco
import numpy as np
from numba.np.numpy_support import carray

from mjquad.envs import inner as _inner
from mjquad.sim import cloop
from mjquad.sim import cloop_batch as _cb
from mjquad.sim.cloop_kernel import (
    ACTIVE,
    CALLS,
    DELAY,
    GYRO,
    IDEAL,
    LAGGED,
    NOISE,
    NV_,
    PRIORITY,
    QS,
    ROTORS,
    S0,
    SUB,
    VS,
    WIND,
    _as_int,
    _as_ptr,
)

#: the context's arrays that hold one row a vehicle (leading dimension N): row i serves simulation i
PER_VEHICLE = frozenset({"spin", "noise", "wind", "meas", "cmd", "action", "xtrue", "kbase", "hist", "delays",
                         "appl", "wbuf", "gains", "cs", "out", "psi", "last", "eref"})
_NAMES = tuple(_inner._SLOTS)          # slot order (inner's _SLOTS enumerates the layout)


# (numba's cache of this file's compiled hook inlines inner.inner_step and cloop_batch.locate and does not see a
# change of those files: after one, change this file too, or clear its __pycache__; a fresh install compiles afresh)
def _batch_inner_body(dptr, ctx):
    """One physics step of the simulation whose index is d->userdata[0] on its row of the table."""
    base = _as_int(dptr)
    row = _cb.locate(ctx, base, _inner.SIZE)
    if row == 0:
        return False
    return _inner.inner_step(carray(_as_ptr(row), (_inner.SIZE,), np.int64), base)


def _hook() -> cloop._Hook | str:
    return cloop.hook_for(_batch_inner_body, _cb.B_SIZE)


def unsupported(fleet) -> str | None:
    """Why the batch fleet's agent steps cannot take the C-side inner loop (None: they can)."""
    if type(fleet.action_map) not in _inner._KINDS:
        return f"the action map is a {type(fleet.action_map).__name__}, not one of mjquad's"
    plant = fleet.plant
    if plant.no_userdata is not None:
        return plant.no_userdata
    why = cloop.unsupported(plant.base)
    if why is not None:
        return why
    offsets = _cb.struct_offsets(plant.batch.model)
    if isinstance(offsets, str):
        return offsets
    hook = _hook()
    return hook if isinstance(hook, str) else None


class BatchInnerLoop(_inner.InnerLoop):
    """The C-side inner loop of one batch fleet; ``run()`` flies one agent step or returns False."""

    def _hook(self) -> cloop._Hook | str:
        return _hook()

    def _layout(self):
        return self.fleet.plant.base          # each simulation's mjData is laid out as the one-vehicle plant's

    def _checkpoint(self) -> None:
        b = self.fleet.plant.batch
        self._state = np.empty_like(b.state)
        self._bad = [int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                                      mujoco.mjtWarning.mjWARN_BADQACC)]
        self._table: np.ndarray | None = None
        self._for: tuple = ()
        self._keep: list = []
        offsets = _cb.struct_offsets(b.model)
        assert not isinstance(offsets, str)   # unsupported() said the offsets were found
        self._offsets = offsets

    def _contexts(self) -> np.ndarray:
        """(N, SIZE) int64: simulation i's context, row i of every per-vehicle array (PER_VEHICLE)."""
        f, one = self.fleet, self.fleet.plant.base
        N, m = f.n, one.model
        per, shared = {}, {}
        for name, a in self._arrays().items():
            if name in PER_VEHICLE and a.shape[0] == N:
                per[name] = a.reshape(N, 1, *a.shape[1:])
            else:
                shared[name] = a
        table = _cb.contexts(N, _inner.SIZE, _NAMES, per, shared)
        self._keep = [per, shared]
        for slot, value in ((NV_, 1), (QS, m.nq), (VS, m.nv), (S0, one._spin_offset), (IDEAL, one.ideal),
                            (LAGGED, one._lagged), (GYRO, one.gyro), (ROTORS, one.rotor_bodies),
                            (NOISE, f.noise is not None), (WIND, f.wind is not None), (PRIORITY, f.mixer.priority),
                            (_inner.KIND, self.kind), (_inner.CAP, f.steps * f.inner),
                            (_inner.MAXD, f.history.shape[1] - 1), (_inner.TOTAL, f.n_sub), (ACTIVE, 1)):
            table[:, slot] = int(value)
        return table

    def _fill(self) -> None:
        """The table (made again when the episode's noise or gust arrays were made since, Fleet.reset makes
        them on first use), this agent step's slots of every row, and the hook's header."""
        f, hook = self.fleet, self.hook
        assert hook is not None               # run() fills only with a hook
        if self._table is None or self._for[0] is not f.noise or self._for[1] is not f.wind:
            self._table, self._for = self._contexts(), (f.noise, f.wind)
        t = self._table
        delayed = bool(f.delay.any())
        one = f.action_map.constant and f.wind is None and not delayed    # as InnerLoop._fill: one hold
        t[:, DELAY], t[:, _inner.INNER], t[:, _inner.NIN] = delayed, 1 if one else f.inner, f.n_sub if one else f.n_inner
        t[:, SUB] = 0
        t[:, _inner.J] = 0
        t[:, CALLS] = 0
        _cb.fill(hook, t, self._offsets, self.fleet.plant.tag)

    def run(self) -> bool:
        """Fly the fleet's agent step (False: it was not flown, the caller flies it with the Python loop)."""
        if self.hook is None:
            self._build()
        hook = self.hook
        if hook is None:
            return False
        f, plant = self.fleet, self.fleet.plant
        b = plant.batch
        if f.noise is not None or f.wind is not None:
            np.multiply(f.k, f.inner, out=self.kbase)
        self.delays[:] = f.delay
        self._state[...] = b.state
        saved = [a.copy() for a in self._saved()]
        with cloop.holding(hook, self._fill) as held:
            if not held:
                return False
            hook.ci[ACTIVE] = 1
            b.step(nstep=f.inner * f.n_inner)
            hook.ci[ACTIVE] = 0
        if plant.ideal and plant._lagged:
            plant._act[:] = plant._ctrl
        assert self._table is not None
        counts = plant.warnings(self._bad)[0]
        if np.any(self._table[:, CALLS] != f.n_sub) or counts.any():
            # MuJoCo reset a bad state inside the agent step: back to its start, the Python loop flies it
            b.state[...] = self._state
            for a, s in zip(self._saved(), saved):
                a[...] = s
            plant.clear_warnings(self._bad)
            return False
        return True


