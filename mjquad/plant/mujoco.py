"""MujocoPlant: the vehicle of an MJCF file simulated by MuJoCo (N vehicles in one model)."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import mujoco
import numba
import numpy as np

from mjquad import DEFAULT_MODEL
from mjquad.errors import InputError, ModelError
from mjquad.plant.base import _parked, _PlantBase, hover_state
from mjquad.plant.perturbations import Perturbation
from mjquad.sensors.mjcf import load as sensed_model
from mjquad.sensors.model import get_sensor_model
from mjquad.vehicle import state as S
from mjquad.vehicle.params import QuadParams, find_vehicle
from mjquad.vehicle.state import com_shift as _com_shift


@numba.njit(cache=True)
def _prepare(omegas, ctrl, act, spin, signs, w_max, ideal, gyro):
    """Before a hold: ctrl = clip(omegas^2) (if omegas is given), act = ctrl when ideal, and the rotor
    hinges at the actual speeds s_i sqrt(act_i) (0 without gyroscopics). Arrays (N, 4). Negative and NaN
    commands are a stopped rotor."""
    for n in range(ctrl.shape[0]):
        for i in range(4):
            if omegas is not None:
                w = omegas[n, i]
                w = max(0.0, w)   # also maps NaN to 0: MuJoCo must never see a NaN control
                ctrl[n, i] = min(w * w, w_max)
                if ideal:
                    act[n, i] = ctrl[n, i]
            spin[n, i] = signs[i] * np.sqrt(act[n, i]) if gyro else 0.0


@numba.njit(cache=True)
def _prepare_box(omegas, ctrl, act, lo, hi, ideal):
    """_prepare for a body-wrench vehicle (no rotors, nothing spins): ctrl = the commands clipped to each
    actuator's [lo_i, hi_i] (NaN: 0, then clipped), act = ctrl when ideal. Arrays (N, 4); lo, hi (4,)."""
    for n in range(ctrl.shape[0]):
        for i in range(4):
            w = omegas[n, i]
            if not np.isfinite(w):
                w = 0.0 if np.isnan(w) else w
            ctrl[n, i] = min(max(w, lo[i]), hi[i])
            if ideal:
                act[n, i] = ctrl[n, i]


def _bits_meet(contype: np.ndarray, conaffinity: np.ndarray) -> bool:
    """Whether two different geoms i != j have contype[i] & conaffinity[j] != 0, in O(32 n) (a composed model
    of many vehicles has thousands of geoms: no n x n table): per bit, the ordered pairs (i, j) with the bit in
    contype[i] and in conaffinity[j], less the i == j ones."""
    bits = 1 << np.arange(32, dtype=np.int64)
    t = (contype.astype(np.int64)[:, None] & bits) != 0        # (n, 32)
    a = (conaffinity.astype(np.int64)[:, None] & bits) != 0
    pairs = t.sum(axis=0) * a.sum(axis=0) - (t & a).sum(axis=0)
    return bool(np.any(pairs > 0))


def skip_empty_stages(m: mujoco.MjModel) -> None:
    """Disable MuJoCo's collision stage where no contact can occur, and its constraint stage where there is
    no constraint either; they run even then (the collision's bounding volumes of every body cost about 10 %
    of the default vehicle's physics step, more in a tilted, turning flight than in a level hover: measured),
    and find nothing. No contact: no explicit contact pair, no flex, and no two geoms whose contype and
    conaffinity bits meet. No constraint besides: no equality, no limited joint or tendon, no friction loss.
    Flights are the same bit for bit (tests)."""
    if m.npair or m.nflex or _bits_meet(m.geom_contype, m.geom_conaffinity):
        return
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    limited = bool(np.any(m.jnt_limited)) or (m.ntendon > 0 and bool(np.any(m.tendon_limited)))
    friction = bool(np.any(m.dof_frictionloss > 0)) or (m.ntendon > 0 and bool(np.any(m.tendon_frictionloss > 0)))
    if not (m.neq or limited or friction):
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)


def command_history(m: mujoco.MjModel, h: np.ndarray, n: int) -> np.ndarray:
    """The actuator commands in the delay buffers of the history array h (mjData.history, or one simulation's row
    of a batch's) of model m: (m.nu // 4, 4, n), oldest first; n: samples per actuator (0: none)."""
    out = np.empty((m.nu // 4, 4, n))
    if not n:
        return out
    for a in range(m.nu):
        adr = int(m.actuator_historyadr[a])
        cursor = int(h[adr + 1])
        values = h[adr + 2 + n:adr + 2 + 2 * n]
        out[a // 4, a % 4] = values[(cursor + 1 + np.arange(n)) % n]    # logical (0 = oldest) -> ring slot
    return out


class MujocoPlant(_PlantBase):
    """The vehicle of an MJCF file simulated by MuJoCo.

    model_path: MJCF file (default assets/quadrotor.xml).  ideal: no motor lag.  gyro: rotors spin (their
    gyroscopic torque is produced by MuJoCo); False keeps them still.  n_vehicles: N > 1 composes N copies
    of the vehicle into one model (names prefixed "v{i}/"), stepped together by one mj_step.
    integrator: override the model's integrator ("euler", "implicitfast", "rk4", ...).
    perturbation: scale masses, inertias and rotor thrusts of the compiled model (robustness studies): one
    :class:`~mjquad.plant.perturbations.Perturbation` for every vehicle, or a sequence of N (one each, None
    for none); ``params`` stay those of the nominal vehicle (what a controller is designed with).
    sensors: a :class:`mjquad.sensors.SensorModel` (or a registered name: "default", "crazyflie") gives the
    model mjquad's sensing sensors with their rates and latency (:mod:`mjquad.sensors.mjcf`, added where the
    model lacks them) for ``simulate(..., sensing=...)``; None (default) compiles the model without them.
    The collision and constraint stages are switched off where they cannot find anything
    (:func:`skip_empty_stages`: the default vehicle collides with nothing).
    """

    def __init__(self, model_path: str | Path | None = None, *, ideal: bool = False, gyro: bool = True,
                 n_vehicles: int = 1, integrator: str | None = None,
                 perturbation: Perturbation | Sequence[Perturbation | None] | None = None,
                 sensors=None):
        self.model_path = Path(model_path) if model_path is not None else DEFAULT_MODEL
        if int(n_vehicles) < 1:
            raise InputError(f"n_vehicles must be >= 1, got {n_vehicles}")
        self.n_vehicles = int(n_vehicles)
        self._single = self.n_vehicles == 1
        self.sensors = None if sensors is None else get_sensor_model(sensors)
        self.model = sensed_model(self.model_path, self.n_vehicles, self.sensors)
        prefixes = [""] if self._single else [f"v{i}/" for i in range(self.n_vehicles)]
        if integrator is not None:
            names = {"euler": mujoco.mjtIntegrator.mjINT_EULER, "rk4": mujoco.mjtIntegrator.mjINT_RK4,
                     "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
                     "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}
            if integrator not in names:
                raise InputError(f"integrator must be one of {sorted(names)}, got '{integrator}'")
            self.model.opt.integrator = names[integrator]
        skip_empty_stages(self.model)
        self.params = QuadParams.from_model(self.model, prefix=prefixes[0], source=str(self.model_path))
        self.perturbation = perturbation
        if isinstance(perturbation, Perturbation):
            perturbation.apply(self.model, prefixes)
        elif perturbation is not None:
            each = list(perturbation) if isinstance(perturbation, (list, tuple)) else []
            if len(each) != self.n_vehicles or not all(p is None or isinstance(p, Perturbation) for p in each):
                raise InputError(f"perturbation must be one Perturbation or {self.n_vehicles} (one per vehicle, "
                                 f"None for none), got {perturbation!r}")
            for p, prefix in zip(each, prefixes):
                if p is not None:
                    p.scale(self.model, find_vehicle(self.model, prefix=prefix))
            mujoco.mj_setConst(self.model, mujoco.MjData(self.model))
        self.ideal = bool(ideal) or self.params.motor_tau == 0.0
        self.gyro = bool(gyro)
        self.timestep = float(self.model.opt.timestep)
        self.data = mujoco.MjData(self.model)
        self._layout(prefixes)
        self.reset()

    def _layout(self, prefixes: list[str]) -> None:
        """Find each vehicle by structure (:func:`find_vehicle`) and check the vehicles form regular blocks of
        qpos, qvel, ctrl and act, then keep views."""
        m = self.model
        qadr, vadr, sadr, cadr, aadr = [], [], [], [], []
        for p in prefixes:
            v = find_vehicle(m, prefix=p, source=str(self.model_path))
            qadr.append(m.jnt_qposadr[v.joint])
            vadr.append(m.jnt_dofadr[v.joint])
            sadr.append([m.jnt_dofadr[j] for j in v.rotor_joints])
            cadr.append(list(v.actuators))
            aadr.append([m.actuator_actadr[a] for a in v.actuators])
        N = self.n_vehicles
        qs, vs = m.nq // N, m.nv // N
        expect_q = [i * qs for i in range(N)]
        expect_v = [i * vs for i in range(N)]
        rotors = bool(sadr[0])
        sp = np.array(sadr) - np.array(expect_v)[:, None] if rotors else np.zeros((N, 0), dtype=int)
        ok = (qadr == expect_q and vadr == expect_v and m.nu == 4 * N
              and np.all(np.array(cadr) == np.arange(4 * N).reshape(N, 4))
              and (not rotors or (np.all(sp == sp[0]) and list(sp[0]) == list(range(sp[0][0], sp[0][0] + 4)))))
        self._lagged = bool(m.na == 4 * N and np.all(np.array(aadr) == np.arange(4 * N).reshape(N, 4)))
        if not ok or (m.na not in (0, 4 * N)):
            raise ModelError(f"{self.model_path}: the vehicle must be the only free body, with its free joint "
                             "first, then its rotor hinges (if any) in the order of its four thrust actuators, "
                             "and no other actuators or joints")
        d = self.data
        self._qpos = d.qpos.reshape(N, qs)[:, :7]
        self._qvel = d.qvel.reshape(N, vs)[:, :6]
        if rotors:
            s0 = sp[0][0]
            self._spin = d.qvel.reshape(N, vs)[:, s0:s0 + 4]
        else:   # no rotor bodies: nothing spins (Jr = 0), the hinge speeds are kept in a scratch array
            s0 = 0
            self._spin = np.zeros((N, 4))
        self._spin_offset = int(s0)     # the first rotor hinge's dof within a vehicle's block of qvel
        self.rotor_bodies = rotors
        self._spin_dofs = list(sadr[0])   # vehicle 0's rotor hinge dofs (linearize)
        self._ctrl = d.ctrl.reshape(N, 4)
        self._act = d.act.reshape(N, 4) if self._lagged else self._ctrl
        self._signs = np.array(self.params.spin_signs)
        self._xfrc_ids = np.array([find_vehicle(m, prefix=p).body for p in prefixes])
        self._w_max = self.params.omega_max ** 2
        self._lo, self._hi = self.params.ctrl_low, self.params.ctrl_high
        self._box = self.params.wrench
        self._com = np.array(self.params.com_offset)
        self._shifted = bool(np.any(self._com != 0.0))
        self._n_hist = self._history_layout()

    # --- interface ----------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def state(self) -> np.ndarray:
        """The paper state (12,) or (N, 12): the position and velocity are those of the centre of mass."""
        X = np.empty((self.n_vehicles, S.SIZE))
        self.read_state(X)
        return self._shape_out(X)

    def read_state(self, out: np.ndarray) -> None:
        S._from_mujoco(self._qpos, self._qvel, out)
        if self._shifted:   # the free joint holds the body origin; the state holds the centre of mass
            dp, dv = _com_shift(self._qpos, self._qvel, self._com)
            out[:, [S.X, S.Y, S.Z]] += dp
            out[:, [S.DX, S.DY, S.DZ]] += dv

    def read_rotor_speeds(self, out: np.ndarray) -> None:
        if self._box:
            out[:] = self._act
        else:
            np.sqrt(self._act, out=out)

    @property
    def rotor_speeds(self) -> np.ndarray:
        """Actual rotor speeds (after the motor lag), rad/s (a body wrench: its actuators' ctrl)."""
        return self._shape_out(self.params.channel(self._act))

    def park(self, mask: np.ndarray) -> None:
        qpos, qvel = S.to_mujoco(_parked(self.state.reshape(-1, S.SIZE)[mask]))
        if self._shifted:
            qpos[:, :3] -= _com_shift(qpos, qvel, self._com)[0]
        self._qpos[mask] = qpos
        self._qvel[mask] = qvel
        self._act[mask] = self.params.hover_commands

    def reset(self, X: np.ndarray | None = None, omegas: np.ndarray | None = None) -> None:
        """Set the state (default: hover at 1 m) and the actual rotor speeds (default: hover speed), time 0."""
        X = self._batch(X, S.SIZE, hover_state(), "X")
        om = self._batch(omegas, 4, self.params.hover_speeds, "omegas")
        mujoco.mj_resetData(self.model, self.data)
        qpos, qvel = S.to_mujoco(X)
        if self._shifted:
            dp, dv = _com_shift(qpos, qvel, self._com)
            qpos[:, :3] -= dp
            qvel[:, :3] -= dv
        self._qpos[:] = qpos
        self._qvel[:] = qvel
        w = self._w_cmd(om)
        self._ctrl[:] = w
        self._act[:] = w
        if self.command_history:
            self.set_command_history(w)
        self._spin_up()
        mujoco.mj_forward(self.model, self.data)

    def reset_vehicles(self, mask: np.ndarray, X: np.ndarray, omegas: np.ndarray | None = None) -> None:
        """Set the state X (M, 12) and actual rotor speeds omegas (M, 4) rad/s (default: hover speed) of the M
        vehicles selected by mask (N,) bool, and clear their external force; the other vehicles and the time
        go on untouched (an environment's per-vehicle episode reset)."""
        mask = np.asarray(mask, dtype=bool).reshape(self.n_vehicles)
        M = int(mask.sum())
        X = np.asarray(X, dtype=float).reshape(M, S.SIZE)
        om = np.broadcast_to(self.params.hover_speeds if omegas is None else np.asarray(omegas, float), (M, 4))
        qpos, qvel = S.to_mujoco(X)
        if self._shifted:
            dp, dv = _com_shift(qpos, qvel, self._com)
            qpos[:, :3] -= dp
            qvel[:, :3] -= dv
        m, d, N = self.model, self.data, self.n_vehicles
        # the whole of each vehicle's blocks as mj_resetData leaves them (rotor hinge angles included: the
        # next episode must not depend on how far the rotors turned in the last one)
        d.qpos.reshape(N, -1)[mask] = m.qpos0.reshape(N, -1)[mask]
        for a in (d.qvel, d.qacc_warmstart):
            a.reshape(N, -1)[mask] = 0.0
        self._qpos[mask] = qpos
        self._qvel[mask] = qvel
        w = self.params.commands(om)
        self._ctrl[mask] = w
        self._act[mask] = w
        if self.command_history:
            self.set_command_history(w, mask)
        d.xfrc_applied[self._xfrc_ids[mask]] = 0.0
        self._spin_up()
        mujoco.mj_forward(self.model, self.data)

    # --- the actuators' delay buffers -------------------------------------------------------------------
    @property
    def command_history(self) -> int:
        """Samples per actuator of MuJoCo's control history (an actuator ``delay``: the commands of the last
        that many physics steps, the applied one among them), 0 without a delay."""
        return self._n_hist

    def read_command_history(self) -> np.ndarray:
        """The actuator commands in the delay buffers (N, 4, command_history), oldest first: ctrl of the
        physics steps t - n dt .. t - dt (at a reset: the reset's command)."""
        return command_history(self.model, self.data.history, self._n_hist)

    def set_command_history(self, values: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Fill the delay buffers of the vehicles of mask (N,) bool (None: all) with values: (M, 4) one command
        per actuator for every sample (a vehicle that has been commanding it), or (M, 4, command_history),
        oldest first; the samples keep their times (t - n dt .. t - dt)."""
        m, d, n = self.model, self.data, self._n_hist
        if not n:
            return
        idx = np.arange(self.n_vehicles) if mask is None else np.flatnonzero(np.asarray(mask, bool))
        v = np.asarray(values, dtype=float)
        v = np.broadcast_to(v[..., None] if v.ndim == 2 else v, (len(idx), 4, n))
        ring = (np.arange(n) + 1) % n               # logical (0 = oldest) -> ring slot, after the cursor
        for j, vehicle in enumerate(idx):
            for i in range(4):
                a = int(4 * vehicle + i)
                adr = int(m.actuator_historyadr[a])
                # the samples' own times, oldest first, passed on: MuJoCo 3.17's mj_initCtrlHistory without
                # times reads them in ring order and refuses them once the cursor has moved
                times = d.history[adr + 2 + (int(d.history[adr + 1]) + ring) % n]
                mujoco.mj_initCtrlHistory(m, d, a, np.ascontiguousarray(times), np.ascontiguousarray(v[j, i, :, None]))

    def _history_layout(self) -> int:
        """command_history of the model: one sample count for every actuator (scalar controls), 0 without."""
        h = np.asarray(self.model.actuator_history).reshape(-1, 2)
        if not np.any(h[:, 0]):
            return 0
        if not (np.all(h[:, 0] == h[0, 0]) and np.all(h[:, 1] <= 1)):
            raise ModelError(f"{self.model_path}: the actuators' delays must be the same for the four rotors "
                             f"(one nsample each), got nsample {h[:4, 0].tolist()}")
        return int(h[0, 0])

    def _spin_up(self) -> None:
        if not self._box:     # a body wrench has no rotors to spin
            _prepare(None, self._ctrl, self._act, self._spin, self._signs, self._w_max, False, self.gyro)

    def step(self, omegas: np.ndarray, n: int = 1) -> None:
        """Hold the commanded speeds omegas (rad/s) for n physics steps.

        Negative commands count as 0 (rotors cannot reverse). Before every physics step the rotor hinges are
        set to the actual (lagged) speeds, so the gyroscopic torque follows the motor lag. Note: MuJoCo's
        RK4 integrator advances the filterexact activation inexactly (tau_eff ~ 20.5 ms for 20 ms at 1 ms steps,
        MuJoCo 4.0.1); the default implicitfast integrator and AnalyticPlant apply the exact lag.
        """
        if not (isinstance(omegas, np.ndarray) and omegas.shape == self._ctrl.shape):
            omegas = self._batch(omegas, 4, None, "omegas")
        self._hold(omegas, n)

    def _hold(self, omegas: np.ndarray, n: int) -> None:
        """step() for omegas already of shape (N, 4) (the loop's fast path)."""
        self._bound_hold()(omegas, n)

    def _bound_hold(self):
        """_hold with this plant's arrays bound (fewer lookups per control step): hold(omegas (N, 4), n)."""
        m, d, ctrl, act, spin, signs, w_max = (self.model, self.data, self._ctrl, self._act, self._spin,
                                               self._signs, self._w_max)
        ideal, gyro, lagged, step, prepare = self.ideal, self.gyro, self._lagged, mujoco.mj_step, _prepare
        if self._box:
            return self._bound_hold_box()

        def hold(omegas, n):
            prepare(omegas, ctrl, act, spin, signs, w_max, ideal, gyro)
            if ideal:   # speeds are constant over the hold
                step(m, d, n)
                if lagged:
                    act[:] = ctrl
                return
            step(m, d)
            for _ in range(n - 1):
                prepare(None, ctrl, act, spin, signs, w_max, False, gyro)
                step(m, d)
        return hold

    def _bound_hold_box(self):
        """_bound_hold of a body-wrench vehicle: ctrl clipped to each ctrlrange, nothing spins."""
        m, d, ctrl, act, lo, hi = self.model, self.data, self._ctrl, self._act, self._lo, self._hi
        ideal, lagged, step, prepare = self.ideal, self._lagged, mujoco.mj_step, _prepare_box

        def hold(omegas, n):
            prepare(omegas, ctrl, act, lo, hi, ideal)
            step(m, d, n)
            if ideal and lagged:
                act[:] = ctrl
        return hold

    def apply_force(self, force: np.ndarray) -> None:
        """External force on each vehicle's centre of mass, world frame, N: (3,) or (N, 3); held until changed."""
        self.data.xfrc_applied[self._xfrc_ids, :3] = force

    def linearize(self, X0: np.ndarray | None = None, U0: np.ndarray | None = None, *, dt: float | None = None,
                  eps: float = 1e-4):
        """The linear model about (X0 (12,), U0 (4,) actuator commands, default hover at 1 m) from MuJoCo's
        own finite differences: :class:`mjquad.vehicle.linearize.Linearization` (continuous and discrete over
        dt s, default one physics step; states and units in :mod:`mjquad.vehicle.linearize`)."""
        from mjquad.vehicle import linearize
        return linearize.mujoco(self, X0, U0, dt=dt, eps=eps)

    def forward(self) -> None:
        """Recompute derived quantities (qacc, ...) for the current state, without stepping."""
        self._spin_up()
        mujoco.mj_forward(self.model, self.data)
