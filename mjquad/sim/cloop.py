"""The C-side closed loop: the built-in controllers' whole control step inside MuJoCo's own step.

``simulate`` flies a built-in controller on a MujocoPlant by installing one compiled hook for the run and
advancing long chunks with ``mujoco.mj_step(m, d, nstep)``: no Python between physics steps. At the first
physics step of every control period the hook reads the state, applies the failure rules, runs the compiled
control step (law with the outer loop and its command filter, fuzzy schedule, mixer with saturation,
Omega_r), writes the control sample into the log's preallocated rows, adds the flight's sensor noise, control
delay and gust force, and sets ctrl (and act, ideal motors); at every physics step it sets the rotor hinges to
the actual speeds. The numbers are those of the per-step path bit for bit (tests): the same compiled
functions, in the same order, on the same arrays.

Which MuJoCo hook, and why. ``mjcb_control`` runs after the velocity stage, but the rotor hinge speeds
(the gyroscopic torque) must be set before the bias forces are computed; re-running the velocity stage from
the control callback cost about 30 % of a physics step (measured). ``mjcb_passive`` (same signature,
``void(const mjModel*, mjData*)``) runs inside the velocity stage after ``mj_comVel`` and before the RNE, so
the hook sets the hinge speeds there, redoes the one part of ``mj_comVel`` they change (the rotor bodies'
spatial velocities, leaf bodies on their hinge: parent's + cdof * hinge speed, MuJoCo's arithmetic; the
whole ``mj_comVel`` again cost about 3 % of a step) and writes ctrl, act and the applied force, which are
read only later in the step. Nothing computed before the hook depends on
the hinge speeds for the models this path accepts (:func:`unsupported` lists what it refuses).

Events the hook does not handle: a vehicle that fails (a single flight ends, a batch parks the vehicle, which
changes qpos after the position stage) makes the hook stop acting and save the integration state; simulate
restores it and flies that control step on the per-step path, then resumes. A chunk in which MuJoCo reported
a bad state (its automatic reset) is flown again on the per-step path from the chunk's start, where the
reset recurs and ends the flight "diverged" (:func:`mjquad.sim.failure.mujoco_instability`).

Safety of a process-global hook: installed only inside :meth:`CLoop.installed` (restored in a ``finally``,
also on exceptions and KeyboardInterrupt), only if no passive callback is installed, one flight at a time in
a process (a second flight in another thread gets the per-step path with that reason). The hook acts only on
the mjData of its flight and only while simulate steps it; every other mjData (a second plant, the renderer,
dm_control physics) passes through untouched.
"""
from __future__ import annotations

import contextlib
import ctypes
import threading

import mujoco
import numba
import numpy as np
from numba import types as nbt

from mjquad.plant.mujoco import MujocoPlant
from mjquad.sim.cloop_kernel import (
    _ARRAYS,
    A_BASE,
    A_R,
    ABORT_K,
    ACTIVE,
    C0,
    CALLS,
    CI_SIZE,
    DATA,
    DELAY,
    EVERY,
    FAILED,
    GYRO,
    IDEAL,
    KSTEP,
    KSTOP,
    LAGGED,
    NOISE,
    NSUB,
    NV_,
    PRIORITY,
    QS,
    REFSEP,
    ROTORS,
    ROWS,
    S0,
    SCRATCH,
    STATUS,
    SUB,
    VS,
    WIND,
    _hook_body,
)

#: Control steps per chunk of mj_step(nstep=...): from CHUNK_MIN, doubling after each chunk flown to its end up
#: to CHUNK_MAX, back to CHUNK_MIN after a failure stopped one (the physics after a stop is wasted; failures in
#: a batch come at any time, so a chunk is short again right after one). A single flight ends at its failure
#: and starts at CHUNK_FIRST_SINGLE: fewer chunks, each of which costs Python work on caches MuJoCo's stepping
#: has left cold (measured: ~0.1 ms a chunk), against at most that many control steps of physics wasted by
#: a failure in the first chunk.
CHUNK_MIN, CHUNK_MAX, CHUNK_FIRST_SINGLE = 16, 2048, 256


#: One passive callback at a time in a process: every C-side hook (a flight's, an environment's) takes this lock
#: for the time it is installed.
_LOCK = threading.Lock()


class _Hook:
    """A compiled hook: a numba cfunc for ``mjcb_passive`` bound to one context array of ``size`` int64 (its
    address is a constant of the compiled code, so a hook is built once per process and body).

    body: a plain function ``body(d: voidptr, ctx: int64) -> bool`` compiled as a cached C function; slot 0 of
    every context layout is its ACTIVE flag (0: the hook passes every mjData through untouched)."""

    def __init__(self, body, size: int):
        self.ci = np.zeros(size, dtype=np.int64)
        ctx = int(self.ci.ctypes.data)
        # the body is a cached C function of its own; the hook calls it through its address, so building the
        # hook compiles a few lines, not the body again (3 s)
        self.body = numba.cfunc(nbt.boolean(nbt.voidptr, nbt.int64), cache=True)(body)
        address = self.body.address
        assert address is not None          # a cfunc given its signature is compiled when it is made
        fn = ctypes.CFUNCTYPE(ctypes.c_bool, ctypes.c_void_p, ctypes.c_int64)(address)

        @numba.cfunc(nbt.void(nbt.voidptr, nbt.voidptr))
        def hook(m, d):
            fn(d, ctx)
        self.cfunc = hook
        self.lock = _LOCK
        #: who filled ci last, for a layout that keeps its addresses between uses (mjquad.envs.inner); None: nobody
        self.owner: tuple | None = None


#: Why a flight did not get the hook that another flight of the process holds.
BUSY = "another flight of this process is on the C-side loop (threads): this one flies per step"
_HOOKS: dict = {}         # the process's hooks by body (built on first use), or the reason one cannot be built


def hook_for(body, size: int) -> _Hook | str:
    """The process's hook of ``body`` (see :class:`_Hook`), or why it cannot be built (a string)."""
    key = f"{body.__module__}.{body.__qualname__}"
    if key not in _HOOKS:
        try:
            _HOOKS[key] = _Hook(body, size)
        except Exception as exc:      # no cfunc support: the per-step path, with why
            _HOOKS[key] = f"the C-side hook could not be built ({type(exc).__name__}: {exc})"
    return _HOOKS[key]


def _hook() -> _Hook | str:
    return hook_for(_hook_body, CI_SIZE)


@contextlib.contextmanager
def holding(hook: _Hook, fill):
    """Install ``hook`` as MuJoCo's passive callback for the block after ``fill()`` (yields True), or yield False
    when another C-side loop of this process holds the hook lock or a passive callback is installed; always
    restore the previous callback and clear the ACTIVE slot, also on exceptions and KeyboardInterrupt."""
    lock = hook.lock
    if not lock.acquire(blocking=False):
        yield False
        return
    previous = mujoco.get_mjcb_passive()
    if previous is not None:
        lock.release()
        yield False
        return
    try:
        fill()
        mujoco.set_mjcb_passive(hook.cfunc.ctypes)
        yield True
    finally:
        hook.ci[ACTIVE] = 0
        mujoco.set_mjcb_passive(previous)
        lock.release()


@contextlib.contextmanager
def replay_quietly():
    """For the per-step replay of a chunk in which MuJoCo reset a bad state: MuJoCo printed that warning (and
    wrote it to MUJOCO_LOG.TXT) in the chunk, and the replay from the chunk's start meets the same state again
    with the counts it had before the chunk, so MuJoCo would print it a second time. Its warning messages are
    dropped for the block (the flight's log records the failure and its reason), and the previous handler is
    restored after it, also on exceptions."""
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(_drop)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


def _drop(message: str) -> None:
    pass


def unsupported(plant) -> str | None:
    """Why a flight on ``plant`` cannot take the C-side loop (None: it can)."""
    if not isinstance(plant, MujocoPlant):
        return f"the plant is a {type(plant).__name__}, not a MujocoPlant"
    cls = type(plant)
    for name in ("read_state", "read_rotor_speeds", "park", "_bound_hold", "apply_force", "step", "_hold"):
        if getattr(cls, name) is not getattr(MujocoPlant, name):
            return f"{cls.__name__} overrides MujocoPlant.{name}"
    m = plant.model
    if plant.params.wrench:
        return ("the vehicle is a body wrench (one thrust and three moment actuators): the C-side loop's control "
                "step mixes four rotors; the compiled per-step path has the body wrench's mixer")
    if plant._shifted:
        return "the vehicle's centre of mass is off its body origin (the state's COM shift is not in the hook)"
    if m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        return "the RK4 integrator runs the velocity stage four times a step"
    if m.nplugin or m.ntendon or m.nflex:
        return "the model has plugins, tendons or flexes"
    if m.opt.density > 0 or m.opt.viscosity > 0:
        return "the model has fluid forces (density or viscosity > 0), computed before the hook"
    if plant.rotor_bodies:
        dofs = _rotor_dofs(plant)
        if np.any(m.dof_damping[dofs] != 0):
            return "the rotor hinges have damping, computed before the hook"
        bodies = m.dof_bodyid[dofs]
        if np.any(m.body_dofnum[bodies] != 1) or np.isin(m.body_parentid, bodies).any():
            return ("a rotor body has joints besides its hinge or carries other bodies (the hook updates the "
                    "velocity of leaf rotor bodies only)")
    off = [getattr(mujoco.mjtDisableBit, f, None) for f in ("mjDSBL_PASSIVE", "mjDSBL_SPRING", "mjDSBL_DAMPER")]
    if any(f is not None and m.opt.disableflags & int(f) for f in off):
        return "passive forces are disabled in the model (MuJoCo might not call the hook)"
    if hasattr(mujoco.mjtEnableBit, "mjENBL_SLEEP") and m.opt.enableflags & int(mujoco.mjtEnableBit.mjENBL_SLEEP):
        return "the model enables sleeping"
    return None


class CLoop:
    """The C-side loop of one flight: the context filled from the flight's arrays (kept alive here).

    Build with :func:`prepare`; then ``with loop.installed():`` and ``loop.run(k0, k1, R, c0, failed_any)``
    flies the control steps k0..k1-1 (their holds included) and returns the first step it did not fly (k1, or
    the step a new failure stopped it at, restored to the state before that step)."""

    def __init__(self, hook: _Hook, plant, arrays: dict, ints: dict):
        self.hook, self.plant, self.arrays = hook, plant, arrays
        self.ci = hook.ci
        self.ints = ints
        self.n_sub = ints["n_sub"]
        self.chunk = CHUNK_FIRST_SINGLE if ints["N"] == 1 else CHUNK_MIN
        self._warn = [int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                                       mujoco.mjtWarning.mjWARN_BADQACC)]
        self._counts = plant.data.warning.number      # a view of MuJoCo's warning counts (cheap to read)
        self._spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self._state = np.empty(mujoco.mj_stateSize(plant.model, self._spec))    # the checkpoint's, reused
        self._R = None                                 # the reference chunk whose address the context holds

    def _fill(self) -> None:
        ci, a, i = self.ci, self.arrays, self.ints
        ci[:] = 0
        for s, name in enumerate(_ARRAYS):
            self._set(s, a[name])
        for slot, key in ((DATA, "data"), (NSUB, "n_sub"), (NV_, "N"), (ROWS, "rows"), (EVERY, "every"),
                          (SCRATCH, "scratch"), (REFSEP, "refsep"), (IDEAL, "ideal"), (LAGGED, "lagged"),
                          (GYRO, "gyro"), (ROTORS, "rotors"), (QS, "qs"), (VS, "vs"), (S0, "s0"), (DELAY, "delay"),
                          (NOISE, "noise"), (WIND, "wind"), (PRIORITY, "priority")):
            ci[slot] = int(i[key])

    def _set(self, s: int, arr: np.ndarray) -> None:
        set_array(self.ci, s, arr, _ARRAYS[s])

    def installed(self):
        """Install the hook for the flight (yields True), or yield False when another flight of this process
        holds it; always restore the previous passive callback, also on exceptions and KeyboardInterrupt."""
        return holding(self.hook, self._fill)

    def checkpoint(self, failed_any: bool, k_fail: np.ndarray, n_valid: np.ndarray) -> tuple:
        """What a chunk changes besides the log rows it rewrites: MuJoCo's integration state, the controller
        state, the failure arrays and the delay ring (for :meth:`rollback`)."""
        m, d, a = self.plant.model, self.plant.data, self.arrays
        mujoco.mj_getState(m, d, self._state, self._spec)      # one checkpoint at a time: its buffer is reused
        return (self._state, a["cs"].copy(), a["codes"].copy(), a["values"].copy(), a["pend"].copy(),
                k_fail.copy(), n_valid.copy(), failed_any)

    def rollback(self, saved: tuple, k_fail: np.ndarray, n_valid: np.ndarray) -> bool:
        """Back to a checkpoint (in place); returns its failed_any."""
        state, cs, codes, values, pend, kf, nv, failed_any = saved
        a = self.arrays
        mujoco.mj_setState(self.plant.model, self.plant.data, state, self._spec)
        a["cs"][:], a["codes"][:], a["values"][:], a["pend"][:] = cs, codes, values, pend
        k_fail[:], n_valid[:] = kf, nv
        return failed_any

    def warnings(self) -> tuple:
        c, (a, b, q) = self._counts, self._warn
        return int(c[a]), int(c[b]), int(c[q])

    def _set_warnings(self, counts) -> None:
        c, (a, b, q) = self._counts, self._warn
        c[a], c[b], c[q] = counts

    def run(self, k0: int, k1: int, R: np.ndarray, c0: int, failed_any: bool) -> int:
        """Fly control steps k0..k1-1 in C; the first step not flown (see the class doc), or -1 when MuJoCo
        reported a bad state inside the chunk (simulate rolls back to its checkpoint and flies it per step)."""
        ci, plant = self.ci, self.plant
        m, d = plant.model, plant.data
        if R is not self._R:          # a new reference chunk (the same array for the chunks of its steps)
            self.arrays["R"], self._R = R, R
            self._set(A_R, R)
        ci[C0], ci[FAILED] = c0, int(failed_any)
        ci[KSTEP], ci[KSTOP], ci[SUB], ci[STATUS], ci[CALLS] = k0, k1, 0, 0, 0
        t_start = d.time
        # MuJoCo counts a bad state it resets (and its reset clears the counts): counted from 0 over the chunk
        warned = self.warnings()
        self._set_warnings((0, 0, 0))
        n = (k1 - k0) * self.n_sub
        ci[ACTIVE] = 1
        try:
            mujoco.mj_step(m, d, n)
        finally:
            ci[ACTIVE] = 0
            reset = any(self.warnings())
            self._set_warnings(warned)
        if reset:
            return -1
        if ci[STATUS] == 1:
            k = int(ci[ABORT_K])
            self._restore(t_start, (k - k0) * self.n_sub)
            self.chunk = CHUNK_MIN
        else:
            k = k1
            if ci[KSTEP] != k1 or ci[CALLS] != n:
                raise RuntimeError(f"the C-side hook ran {ci[CALLS]} of {n} physics steps")
            self.chunk = min(CHUNK_MAX, 2 * self.chunk)
        if self.ints["ideal"] and self.ints["lagged"]:
            plant._act[:] = plant._ctrl
        return k

    def _restore(self, t_start: float, steps: int) -> None:
        d, snap = self.plant.data, self.arrays["snap"]
        i = 0
        for a in (d.qpos, d.qvel, d.act, d.ctrl, d.qacc_warmstart, d.xfrc_applied.reshape(-1)):
            a[:] = snap[i:i + a.size].reshape(a.shape)
            i += a.size
        t, h = t_start, self.plant.model.opt.timestep
        for _ in range(steps):     # MuJoCo adds the timestep once per step: the same sum, bit for bit
            t += h
        d.time = t


def set_array(ci: np.ndarray, s: int, arr: np.ndarray, name: str) -> None:
    """Put array slot s of a context: the address of ``arr`` (C-contiguous, else RuntimeError naming it) and its
    first three dimensions (1 for the missing ones; a 4-d array keeps its first two and -1)."""
    if not arr.flags.c_contiguous:
        raise RuntimeError(f"C-side loop array {name} is not contiguous")
    b = A_BASE + 4 * s
    ci[b] = arr.ctypes.data
    dims = arr.shape[:3] if arr.ndim <= 3 else (arr.shape[0], arr.shape[1], -1)
    ci[b + 1:b + 4] = 1
    for q, n in enumerate(dims):
        ci[b + 1 + q] = n


def _rotor_dofs(plant) -> np.ndarray:
    """(4 N,) the rotor hinge dofs of every vehicle, vehicle by vehicle."""
    N, vs = plant.n_vehicles, plant.model.nv // plant.n_vehicles
    return (np.arange(N)[:, None] * vs + plant._spin_offset + np.arange(4)).ravel()


def _rotor_rows(plant) -> np.ndarray:
    """(4 N, 3) int64: each rotor's body, its parent body and its hinge dof (a (1, 3) dummy without rotor bodies)."""
    if not plant.rotor_bodies:
        return np.zeros((1, 3), dtype=np.int64)
    m, dofs = plant.model, _rotor_dofs(plant)
    bodies = m.dof_bodyid[dofs]
    return np.ascontiguousarray(np.stack([bodies, m.body_parentid[bodies], dofs], axis=1), dtype=np.int64)


def prepare(plant, controller, mixer, *, N: int, rows: int, every: int, scratch: int, X, OUT, OMA, REF, R,
            noise, wind, codes, values, lim, pend, n_sub: int) -> CLoop | str:
    """The flight's C-side loop, or the reason it cannot fly on it (a string)."""
    why = unsupported(plant)
    if why is not None:
        return why
    hook = _hook()
    if isinstance(hook, str):
        return hook
    if hook.lock.locked():
        return BUSY
    if mujoco.get_mjcb_passive() is not None:
        return "a MuJoCo passive-force callback is already installed (mujoco.get_mjcb_passive())"
    d, m = plant.data, plant.model
    gains, pv, Ainv, A, wlim, priority, cfg, Phi, Gam, table, sched, cs = controller._kernel_args(mixer)
    c = np.ascontiguousarray
    size = m.nq + 2 * m.nv + m.na + m.nu + m.nbody * 6
    arrays = dict(
        qpos=d.qpos, qvel=d.qvel, act_raw=d.act, ctrl=d.ctrl, warm=d.qacc_warmstart, xfrc=d.xfrc_applied,
        X=X, OUT=OUT, OMA=OMA, REF=REF, R=R,
        noise=noise if noise is not None else np.zeros((1, 1, 12)),
        wind=wind if wind is not None else np.zeros((1, 1, 3)),
        ids=c(plant._xfrc_ids, dtype=np.int64), codes=codes, values=values, lim=c(lim, dtype=float),
        pend=pend if pend is not None else np.zeros((1, N, 4)), meas=np.empty((N, 12)), cmd=np.empty((N, 4)),
        snap=np.empty(size), signs=c(plant._signs, dtype=float), hover=c(plant.params.hover_speeds, dtype=float),
        fp=np.array([plant._w_max]), spin=np.zeros((N, 4)) if not plant.rotor_bodies else np.zeros((1, 4)),
        tcodes=np.zeros(N, dtype=np.int64), tvals=np.zeros(N), cvel=d.cvel, cdof=d.cdof, rbody=_rotor_rows(plant),
        gains=gains, pv=pv, Ainv=Ainv, A=A, wlim=wlim, cfg=cfg, Phi=Phi, Gam=Gam, table=table, sched=sched, cs=cs,
        csave=np.empty_like(cs))
    for name, a in arrays.items():
        if not (isinstance(a, np.ndarray) and a.flags.c_contiguous):
            return f"internal: the array {name} is not contiguous"
    ints = dict(data=d._address, n_sub=n_sub, N=N, rows=rows, every=every, scratch=scratch,
                refsep=REF is not R, ideal=plant.ideal, lagged=plant._lagged, gyro=plant.gyro,
                rotors=plant.rotor_bodies, qs=m.nq // N, vs=m.nv // N, s0=plant._spin_offset,
                delay=0 if pend is None else len(pend), noise=noise is not None, wind=wind is not None,
                priority=priority)
    return CLoop(hook, plant, arrays, ints)
