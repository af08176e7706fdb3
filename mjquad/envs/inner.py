"""The environments' inner loop on the C-side: one agent step's physics steps inside MuJoCo's own step.

An agent step (:meth:`mjquad.envs.fleet.Fleet.advance`) holds the agent's action over ``inner`` periods of the
plant's control rate, ``n_inner`` physics steps each. Here a compiled hook (the C-side loop's machinery,
:mod:`mjquad.sim.cloop`) runs that inner loop inside ``mujoco.mj_step(m, d, inner * n_inner)``: at the first
physics step of every inner period it reads the state, adds the episode's sensor noise, maps the action to
rotor speeds (``rotors``: the actuator command; ``wrench``: the mixer with saturation; ``attitude``: the
back-stepping attitude channels, the agent's thrust, the mixer, Omega_r and the heading set-point), passes
them through the episode's control delay, sets the gust force and the actuator commands; at every physics
step it sets the rotor hinges to the actual speeds. The same compiled functions as the Python inner loop, in
the same order, on the same arrays: the observations, rewards and the physics are the same bit for bit
(tests). The hook is installed for the agent step only (:func:`mjquad.sim.cloop.holding`: restored also on
exceptions; an agent step in which another C-side loop of the process holds it, or a passive callback is
installed, is flown by the Python loop), and it acts on the fleet's mjData only. On the batch engine the same
inner step (:func:`inner_step`) runs per simulation inside one ``Batch.step`` (:mod:`mjquad.envs.inner_batch`).

An agent step in which MuJoCo reported a bad state (it resets the data inside mj_step and runs the forward
dynamics again, which the hook cannot follow) is flown again by the Python loop from a checkpoint taken
before it, so it ends as it always did.
"""
from __future__ import annotations

import mujoco
import numba
import numpy as np
from numba.np.numpy_support import carray

from mjquad.controllers import kernel as K
from mjquad.envs.actions import TILT_MAX, YAW_RATE_MAX, AttitudeAction, RotorAction, WrenchAction
from mjquad.plant.mujoco import _prepare
from mjquad.sim import cloop
from mjquad.sim.cloop_kernel import (
    _ARRAYS,
    A_A,
    A_AINV,
    A_BASE,
    A_CFG,
    A_CMD,
    A_CS,
    A_FP,
    A_GAINS,
    A_GAM,
    A_IDS,
    A_MEAS,
    A_NOISE,
    A_PHI,
    A_PV,
    A_SCHED,
    A_SIGNS,
    A_TABLE,
    A_WIND,
    A_WLIM,
    A_XFRC,
    ACTIVE,
    CALLS,
    DATA,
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
    _f1,
    _f2,
    _f3,
    _follow,
    _i1,
    _substep_done,
    _views,
)
from mjquad.vehicle import state as S
from mjquad.vehicle.state import _from_mujoco

# --- the context: the C-side loop's layout (shared slots) plus the inner loop's own ---------------------------
# (numba's cache of this file's compiled code does not see a change of cloop_kernel's layout: after one, change
# this file too, or clear its __pycache__; a fresh install compiles afresh)
KIND, INNER, NIN, J, CAP, MAXD, TOTAL = range(32, 39)
ROTORS_KIND, WRENCH_KIND, ATTITUDE_KIND = 0, 1, 2
_OWN = ("action", "xtrue", "kbase", "hist", "delays", "par", "out", "psi", "last", "eref", "appl", "wbuf")
(E_ACTION, E_X, E_KBASE, E_HIST, E_DELAYS, E_PAR, E_OUT, E_PSI, E_LAST, E_EREF, E_APPL, E_WBUF) = range(
    len(_ARRAYS), len(_ARRAYS) + len(_OWN))
_SLOTS = {name: s for s, name in enumerate(_ARRAYS)} | {name: len(_ARRAYS) + s for s, name in enumerate(_OWN)}
assert len(_SLOTS) == len(_ARRAYS) + len(_OWN), "an own array's name is one of the C-side loop's"
SIZE = A_BASE + 4 * len(_SLOTS)
# par: t_max, tau_max (3), w_max, TILT_MAX, YAW_RATE_MAX, inner dt
P_TMAX, P_TAU, P_WMAX, P_TILT, P_YAW, P_DT = 0, 1, 4, 5, 6, 7


@numba.njit(cache=True)
def _clip1(a):
    return min(max(a, -1.0), 1.0)


@numba.njit(cache=True)
def _attitude(ci, xin, a, om, N):
    """AttitudeAction.speeds for every vehicle: the reference, the laws, the agent's thrust, the mixer, then
    Omega_r from the speeds sent (no saturation observed) and the heading set-point advanced."""
    par, ref4, out, psi = _f1(ci, E_PAR), _f3(ci, E_EREF), _f2(ci, E_OUT), _f1(ci, E_PSI)
    last, appl, cs, wbuf = _f2(ci, E_LAST), _f2(ci, E_APPL), _f2(ci, A_CS), _f2(ci, E_WBUF)
    for n in range(N):
        for c in range(6):
            for i in range(3):
                ref4[n, c, i] = 0.0
        ref4[n, 0, 0] = _clip1(a[n, 1]) * par[P_TILT]
        ref4[n, 1, 0] = _clip1(a[n, 2]) * par[P_TILT]
        ref4[n, 2, 0] = psi[n]
        ref4[n, 2, 1] = _clip1(a[n, 3]) * par[P_YAW]
        ref4[n, 3, 0] = xin[n, S.Z]
        ref4[n, 4, 0] = xin[n, S.X]
        ref4[n, 5, 0] = xin[n, S.Y]
    K.control_law(xin, ref4, _f2(ci, A_GAINS), _f1(ci, A_PV), _f1(ci, A_CFG), _f2(ci, A_PHI), _f1(ci, A_GAM),
                  _f2(ci, A_TABLE), _f1(ci, A_SCHED), cs, out)
    Ainv, A, wlim = _f2(ci, A_AINV), _f2(ci, A_A), _f1(ci, A_WLIM)
    for n in range(N):
        W = wbuf[n]
        for i in range(4):
            W[i] = out[n, K.OUT_U + i]
        W[0] = (_clip1(a[n, 0]) + 1.0) * (0.5 * par[P_TMAX])
        K.mix_row(W, Ainv, A, wlim[0], wlim[1], ci[PRIORITY] != 0, om[n], appl[n])
        for i in range(4):
            last[n, i] = om[n, i]
    K.observe_speeds(cs, last, _f1(ci, A_PV))
    for n in range(N):
        cs[n, K.CS_SAT] = 0.0
        psi[n] += (_clip1(a[n, 3]) * par[P_YAW]) * par[P_DT]


@numba.njit(cache=True)
def _period(ci, qpos2, qvel2, ctrl, act, spin):
    """The start of inner period ci[J] (Fleet.advance's loop body)."""
    N, j = ci[NV_], ci[J]
    ideal = ci[IDEAL] != 0
    if ideal and ci[LAGGED] != 0:     # the previous hold ends with act = ctrl (MujocoPlant._bound_hold)
        act[:, :] = ctrl
    kind = ci[KIND]
    X = _f2(ci, E_X)
    kbase = _i1(ci, E_KBASE)
    xin = X
    if kind == ATTITUDE_KIND:         # the other maps do not look at the state
        _from_mujoco(qpos2[:, :7], qvel2[:, :6], X)
    if kind == ATTITUDE_KIND and ci[NOISE] != 0:
        meas, noise = _f2(ci, A_MEAS), _f3(ci, A_NOISE)
        for n in range(N):
            kin = min(kbase[n] + j, ci[CAP])
            for i in range(12):
                meas[n, i] = X[n, i] + noise[n, kin, i]
        xin = meas
    a, om, par = _f2(ci, E_ACTION), _f2(ci, A_CMD), _f1(ci, E_PAR)
    if kind == ROTORS_KIND:
        for n in range(N):
            for i in range(4):
                om[n, i] = np.sqrt((_clip1(a[n, i]) + 1.0) * (0.5 * par[P_WMAX]))
    elif kind == WRENCH_KIND:
        Ainv, A, wlim, appl, wbuf = _f2(ci, A_AINV), _f2(ci, A_A), _f1(ci, A_WLIM), _f2(ci, E_APPL), _f2(ci, E_WBUF)
        for n in range(N):
            W = wbuf[n]
            W[0] = (_clip1(a[n, 0]) + 1.0) * (0.5 * par[P_TMAX])
            for i in range(1, 4):
                W[i] = _clip1(a[n, i]) * par[P_TAU + i - 1]
            K.mix_row(W, Ainv, A, wlim[0], wlim[1], ci[PRIORITY] != 0, om[n], appl[n])
    else:
        _attitude(ci, xin, a, om, N)
    if ci[DELAY] != 0:                # the ring of the last MAX_DELAY + 1 speeds, per vehicle its own delay
        D = ci[MAXD]
        hist = carray(_as_ptr(ci[A_BASE + 4 * E_HIST]), (N, D + 1, 4), np.float64)
        delays = _i1(ci, E_DELAYS)
        for n in range(N):
            for s in range(D):
                for i in range(4):
                    hist[n, s, i] = hist[n, s + 1, i]
            for i in range(4):
                hist[n, D, i] = om[n, i]
            for i in range(4):
                om[n, i] = hist[n, D - delays[n], i]
    if ci[WIND] != 0:
        wind, xfrc, ids = _f3(ci, A_WIND), _f2(ci, A_XFRC), _i1(ci, A_IDS)
        for n in range(N):
            kin = min(kbase[n] + j, ci[CAP])
            for i in range(3):
                xfrc[ids[n], i] = wind[n, kin, i]
    _prepare(om, ctrl, act, spin, _f1(ci, A_SIGNS), _f1(ci, A_FP)[0], ideal, ci[GYRO] != 0)


def _inner_body(dptr, ctx):
    """One physics step of the agent step in ci = the context at address ctx (True: hinge speeds written)."""
    return inner_step(carray(_as_ptr(ctx), (SIZE,), np.int64), _as_int(dptr))


@numba.njit(cache=True, inline="always")
def inner_step(ci, data):
    """:func:`_inner_body` on the context ci for the mjData at address data (the batch engine's hook,
    :mod:`mjquad.envs.inner_batch`, calls it with each simulation's context)."""
    if ci[ACTIVE] == 0 or data != ci[DATA]:
        return False
    ci[CALLS] += 1
    if ci[CALLS] > ci[TOTAL]:         # MuJoCo's reset of a bad state runs the forward dynamics again: replayed
        return False
    qpos2, qvel2, ctrl, act, spin = _views(ci)
    wrote = True
    if ci[SUB] == 0:
        _period(ci, qpos2, qvel2, ctrl, act, spin)
    else:
        wrote = _follow(ci, ctrl, act, spin)
    return _substep_done(ci, wrote, NIN, J)


_KINDS = {RotorAction: ROTORS_KIND, WrenchAction: WRENCH_KIND, AttitudeAction: ATTITUDE_KIND}


def unsupported(fleet) -> str | None:
    """Why the fleet's agent steps cannot take the C-side inner loop (None: they can)."""
    if type(fleet.action_map) not in _KINDS:
        return f"the action map is a {type(fleet.action_map).__name__}, not one of mjquad's"
    why = cloop.unsupported(fleet.plant)
    if why is not None:
        return why
    hook = cloop.hook_for(_inner_body, SIZE)
    return hook if isinstance(hook, str) else None


class InnerLoop:
    """The C-side inner loop of one fleet (:func:`prepare`); ``run()`` flies one agent step or returns False."""

    def __init__(self, fleet):
        self.fleet = fleet
        self.hook: cloop._Hook | None = None
        self._build()

    def __getstate__(self) -> dict:
        """A copy (copy.deepcopy, pickle) keeps only its fleet and builds the rest on its first agent step: the
        process's hook is not data."""
        return {"fleet": self.fleet}

    def __setstate__(self, state: dict) -> None:
        self.fleet, self.hook = state["fleet"], None

    def _build(self) -> None:
        """The hook and the arrays of an agent step; no hook (self.hook None) where this process cannot build
        one (a copy made in a process that could): then every agent step is the Python loop's."""
        fleet = self.fleet
        hook = self._hook()
        if isinstance(hook, str):
            return
        self.hook = hook
        self.ci = hook.ci
        self.kind = _KINDS[type(fleet.action_map)]
        N = fleet.n
        self.kbase = np.zeros(N, dtype=np.int64)
        self.X, self.meas = np.zeros((N, 12)), np.zeros((N, 12))
        self.om, self.appl, self.wbuf = np.zeros((N, 4)), np.zeros((N, 4)), np.zeros((N, 4))
        self.delays = np.zeros(N, dtype=np.int64)
        self.rows = cloop._rotor_rows(self._layout())
        self._checkpoint()

    def _hook(self) -> cloop._Hook | str:
        return cloop.hook_for(_inner_body, SIZE)

    def _layout(self):
        """The MujocoPlant whose mjData the hook's mjData arrays are laid out as (the fleet's composed plant)."""
        return self.fleet.plant

    def _checkpoint(self) -> None:
        plant = self.fleet.plant
        self._spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self._state = np.empty(mujoco.mj_stateSize(plant.model, self._spec))
        self._bad = [int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                                      mujoco.mjtWarning.mjWARN_BADQACC)]
        self._warnings = plant.data.warning.number        # a view of MuJoCo's counts
        self._keep: list = []

    def _arrays(self) -> dict:
        """Every array of the context by name (the mjData ones of the layout's plant, :meth:`_layout`)."""
        f, plant, amap = self.fleet, self._layout(), self.fleet.action_map
        d, N = plant.data, f.n
        mixer = f.mixer
        a = dict(qpos=d.qpos, qvel=d.qvel, act_raw=d.act, ctrl=d.ctrl, xfrc=d.xfrc_applied, cvel=d.cvel, cdof=d.cdof,
                 rbody=self.rows, signs=np.ascontiguousarray(plant._signs, dtype=float), fp=np.array([plant._w_max]),
                 spin=np.zeros((N, 4)) if not plant.rotor_bodies else np.zeros((1, 4)),
                 noise=f.noise if f.noise is not None else np.zeros((1, 1, 12)),
                 wind=f.wind if f.wind is not None else np.zeros((1, 1, 3)),
                 ids=np.ascontiguousarray(plant._xfrc_ids, dtype=np.int64), meas=self.meas, cmd=self.om,
                 Ainv=mixer.allocation_inverse, A=mixer.allocation, wlim=mixer.wlim,
                 action=f.action, xtrue=self.X, kbase=self.kbase, hist=f.history, delays=self.delays, appl=self.appl,
                 wbuf=self.wbuf)
        tmax = getattr(amap, "t_max", 0.0)
        tau = getattr(amap, "tau_max", np.zeros(3))
        a["par"] = np.array([tmax, *tau, mixer.w_hi, TILT_MAX, YAW_RATE_MAX, f.inner_dt])
        if self.kind == ATTITUDE_KIND:
            c = amap.controller
            g, pv, _, _, _, _, cfg, Phi, Gam, table, sched, cs = c._kernel_args(mixer)
            a.update(gains=g, pv=pv, cfg=cfg, Phi=Phi, Gam=Gam, table=table, sched=sched, cs=cs, out=c._buf,
                     psi=amap.psi_d, last=amap.last, eref=amap.ref)
        return a

    def _fill(self) -> None:
        """The context for this fleet: every address and size when the hook last served another fleet or the
        episode's noise or gust arrays were made since (Fleet.reset makes them on first use), then the slots
        of this agent step."""
        ci, f, plant, hook = self.ci, self.fleet, self.fleet.plant, self.hook
        assert hook is not None         # run() fills only with a hook
        owner = hook.owner
        if owner is None or owner[0] is not self or owner[1] is not f.noise or owner[2] is not f.wind:
            arrays = self._arrays()
            ci[:] = 0
            for name, arr in arrays.items():
                cloop.set_array(ci, _SLOTS[name], arr, name)
            self._keep = list(arrays.values())
            m, N = plant.model, f.n
            for slot, value in ((DATA, plant.data._address), (NV_, N), (QS, m.nq // N), (VS, m.nv // N),
                                (S0, plant._spin_offset), (IDEAL, plant.ideal), (LAGGED, plant._lagged),
                                (GYRO, plant.gyro), (ROTORS, plant.rotor_bodies), (NOISE, f.noise is not None),
                                (WIND, f.wind is not None), (PRIORITY, f.mixer.priority), (KIND, self.kind),
                                (CAP, f.steps * f.inner), (MAXD, f.history.shape[1] - 1), (TOTAL, f.n_sub)):
                ci[slot] = int(value)
            hook.owner = (self, f.noise, f.wind)
        delayed = bool(f.delay.any())
        # Fleet.advance holds a constant map's speeds over the whole agent step in one hold: one period here
        one = f.action_map.constant and f.wind is None and not delayed
        ci[DELAY], ci[INNER], ci[NIN] = delayed, 1 if one else f.inner, f.n_sub if one else f.n_inner
        ci[SUB] = ci[J] = ci[CALLS] = 0

    def _saved(self) -> list:
        """The arrays an agent step changes besides MuJoCo's integration state (for the replay)."""
        f, amap = self.fleet, self.fleet.action_map
        out = [f.history]
        if self.kind == ATTITUDE_KIND:
            out += [amap.psi_d, amap.last, amap.controller._cs, amap.controller._buf]
        return out

    def run(self) -> bool:
        """Fly the fleet's agent step (False: it was not flown, the caller flies it with the Python loop)."""
        if self.hook is None:
            self._build()
        hook = self.hook
        if hook is None:          # this process cannot build the hook (a copy made in one that could)
            return False
        f, plant = self.fleet, self.fleet.plant
        m, d = plant.model, plant.data
        if f.noise is not None or f.wind is not None:
            np.multiply(f.k, f.inner, out=self.kbase)
        self.delays[:] = f.delay
        mujoco.mj_getState(m, d, self._state, self._spec)
        saved = [a.copy() for a in self._saved()]
        with cloop.holding(hook, self._fill) as held:
            if not held:
                return False
            self.ci[ACTIVE] = 1
            mujoco.mj_step(m, d, f.inner * f.n_inner)
            self.ci[ACTIVE] = 0
            calls = int(self.ci[CALLS])
        if plant.ideal and plant._lagged:
            plant._act[:] = plant._ctrl
        w, (b0, b1, b2) = self._warnings, self._bad
        if calls != f.n_sub or w[b0] or w[b1] or w[b2]:
            # MuJoCo reset a bad state inside the agent step: back to its start, the Python loop flies it
            mujoco.mj_setState(m, d, self._state, self._spec)
            for a, s in zip(self._saved(), saved):
                a[...] = s
            w[self._bad] = 0
            return False
        return True


def prepare(fleet) -> InnerLoop | None:
    """The fleet's C-side inner loop, or None when it cannot have one (:func:`unsupported`)."""
    return None if unsupported(fleet) is not None else InnerLoop(fleet)
