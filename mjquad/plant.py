"""Plants: the MuJoCo simulator and the analytic model behind one interface, batch dimension first.

A plant integrates the vehicle under commanded rotor speeds held constant over each call (zero-order hold):

    plant.reset(X)                 # X: (12,) or (N, 12) paper state; rotors start at hover speed
    plant.step(omegas, n=2)        # omegas: (4,) or (N, 4) commanded rotor speeds, rad/s; n physics steps
    plant.state                    # (12,) or (N, 12), same leading shape as given to reset
    plant.rotor_speeds             # actual rotor speeds (after motor lag), rad/s, (4,) or (N, 4)
    plant.time, plant.timestep     # s

Motor model (MODEL_AND_CONTROL.md §6, project decision): the commanded Omega^2 passes a first-order lag of
time constant params.motor_tau (exact discretisation, as MuJoCo's "filterexact"), thrust and drag follow the
lagged Omega^2. ``ideal=True`` removes the lag: rotors take the commanded speed at once (the paper's plant).
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Protocol

import mujoco
import numba
import numpy as np

from mjquad import DEFAULT_MODEL
from mjquad import state as S
from mjquad.dynamics import MODELS, rk4_step
from mjquad.errors import InputError, ModelError
from mjquad.params import ROTORS, SPIN_SIGNS, QuadParams, load_model


class Plant(Protocol):
    params: QuadParams
    timestep: float
    n_vehicles: int

    @property
    def time(self) -> float: ...

    @property
    def state(self) -> np.ndarray: ...

    @property
    def rotor_speeds(self) -> np.ndarray: ...

    def reset(self, X: np.ndarray | None = None, omegas: np.ndarray | None = None) -> None: ...

    def read_state(self, out: np.ndarray) -> None:
        """Write the state into out (N, 12) without allocating."""

    def read_rotor_speeds(self, out: np.ndarray) -> None:
        """Write the actual rotor speeds (rad/s) into out (N, 4)."""

    def park(self, mask: np.ndarray) -> None:
        """Hold the vehicles selected by mask (N,) level and at rest (used after a vehicle failed)."""

    def step(self, omegas: np.ndarray, n: int = 1) -> None: ...


def hover_state(z: float = 1.0) -> np.ndarray:
    """Level, at rest, at height z (m): the state of the model's 'hover' keyframe."""
    X = np.zeros(S.SIZE)
    X[S.Z] = z
    return X


@dataclasses.dataclass(frozen=True)
class Perturbation:
    """Changes to a compiled vehicle model for robustness studies.

    mass_scale, inertia_scale: factors on the mass and the inertia of the airframe and rotor bodies.
    thrust_scale: (4,) factors on each rotor's thrust and drag coefficients (e.g. (1, 1, 1, 0.8): rotor 4
    gives 80 % of its thrust at a given speed).
    """

    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    thrust_scale: tuple = (1.0, 1.0, 1.0, 1.0)

    def apply(self, model: mujoco.MjModel, prefixes: list[str]) -> None:
        if self.mass_scale <= 0 or self.inertia_scale <= 0 or min(self.thrust_scale) < 0:
            raise InputError(f"perturbation scales must be positive, got {self}")
        for p in prefixes:
            for name in ["quad"] + [f"rotor{i}" for i in ROTORS]:
                b = model.body(p + name).id
                model.body_mass[b] *= self.mass_scale
                model.body_inertia[b] *= self.inertia_scale
            for i, s in zip(ROTORS, self.thrust_scale):
                model.actuator_gear[model.actuator(f"{p}rotor{i}").id, [2, 5]] *= s
        mujoco.mj_setConst(model, mujoco.MjData(model))


@numba.njit(cache=True)
def _prepare(omegas, ctrl, act, spin, signs, w_max, ideal, gyro):
    """Before a hold: ctrl = clip(omegas^2) (if omegas is given), act = ctrl when ideal, and the rotor
    hinges at the actual speeds s_i sqrt(act_i) (0 without gyroscopics). Arrays (N, 4). Negative and NaN
    commands are a stopped rotor."""
    for n in range(ctrl.shape[0]):
        for i in range(4):
            if omegas is not None:
                w = omegas[n, i]
                w = w if w > 0.0 else 0.0   # also maps NaN to 0: MuJoCo must never see a NaN control
                ctrl[n, i] = min(w * w, w_max)
                if ideal:
                    act[n, i] = ctrl[n, i]
            spin[n, i] = signs[i] * np.sqrt(act[n, i]) if gyro else 0.0


def _parked(X: np.ndarray) -> np.ndarray:
    """Level and at rest where the vehicles X (M, 12) are (finite, within 1 km), for failed vehicles."""
    out = np.zeros_like(X)
    pos = [S.Z, S.X, S.Y]
    out[:, pos] = np.clip(np.nan_to_num(X[:, pos], nan=0.0, posinf=0.0, neginf=0.0), -1e3, 1e3)
    return out


class _PlantBase:
    """Shape handling shared by both plants: a single vehicle keeps (12,) shapes, a batch (N, 12)."""

    n_vehicles: int
    params: QuadParams

    def _batch(self, a: np.ndarray | None, width: int, default: np.ndarray, what: str) -> np.ndarray:
        if a is None:
            a = default
        a = np.asarray(a, dtype=float)
        if a.shape == (width,):
            a = np.broadcast_to(a, (self.n_vehicles, width))
        if a.shape != (self.n_vehicles, width):
            raise InputError(f"{what} must have shape ({width},) or ({self.n_vehicles}, {width}), got {a.shape}")
        return a

    def _shape_out(self, a: np.ndarray) -> np.ndarray:
        return a[0] if self._single else a

    def _w_cmd(self, omegas: np.ndarray) -> np.ndarray:
        om = self._batch(omegas, 4, None, "omegas") if omegas is not None else None
        return np.minimum(np.square(np.maximum(om, 0.0)), self.params.omega_max ** 2)


class MujocoPlant(_PlantBase):
    """The vehicle of an MJCF file simulated by MuJoCo.

    model_path: MJCF file (default assets/quadrotor.xml).  ideal: no motor lag.  gyro: rotors spin (their
    gyroscopic torque is produced by MuJoCo); False keeps them still.  n_vehicles: N > 1 composes N copies
    of the vehicle into one model (names prefixed "v{i}/"), stepped together by one mj_step.
    integrator: override the model's integrator ("euler", "implicitfast", "rk4", ...).
    perturbation: scale masses, inertias and rotor thrusts of the compiled model (robustness studies);
    ``params`` stay those of the nominal vehicle (what a controller is designed with).
    """

    def __init__(self, model_path: str | Path | None = None, *, ideal: bool = False, gyro: bool = True,
                 n_vehicles: int = 1, integrator: str | None = None, perturbation: "Perturbation | None" = None):
        self.model_path = Path(model_path) if model_path is not None else DEFAULT_MODEL
        if int(n_vehicles) < 1:
            raise InputError(f"n_vehicles must be >= 1, got {n_vehicles}")
        self.n_vehicles = int(n_vehicles)
        self._single = self.n_vehicles == 1
        if self._single:
            self.model = load_model(self.model_path)
            prefixes = [""]
        else:
            self.model = compose(self.model_path, self.n_vehicles)
            prefixes = [f"v{i}/" for i in range(self.n_vehicles)]
        if integrator is not None:
            names = {"euler": mujoco.mjtIntegrator.mjINT_EULER, "rk4": mujoco.mjtIntegrator.mjINT_RK4,
                     "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
                     "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}
            if integrator not in names:
                raise InputError(f"integrator must be one of {sorted(names)}, got '{integrator}'")
            self.model.opt.integrator = names[integrator]
        self.params = QuadParams.from_model(self.model, prefix=prefixes[0], source=str(self.model_path))
        self.perturbation = perturbation
        if perturbation is not None:
            perturbation.apply(self.model, prefixes)
        self.ideal = bool(ideal) or self.params.motor_tau == 0.0
        self.gyro = bool(gyro)
        self.timestep = float(self.model.opt.timestep)
        self.data = mujoco.MjData(self.model)
        self._layout(prefixes)
        self.reset()

    def _layout(self, prefixes: list[str]) -> None:
        """Find each vehicle's coordinates by name and check they form regular blocks, then keep views."""
        m = self.model
        qadr, vadr, sadr, cadr, aadr = [], [], [], [], []
        for p in prefixes:
            qadr.append(m.jnt_qposadr[m.joint(p + "root").id])
            vadr.append(m.jnt_dofadr[m.joint(p + "root").id])
            sadr.append([m.jnt_dofadr[m.joint(f"{p}spin{i}").id] for i in ROTORS])
            ids = [m.actuator(f"{p}rotor{i}").id for i in ROTORS]
            cadr.append(ids)
            aadr.append([m.actuator_actadr[a] for a in ids])
        N = self.n_vehicles
        qs, vs = m.nq // N, m.nv // N
        expect_q = [i * qs for i in range(N)]
        expect_v = [i * vs for i in range(N)]
        sp = np.array(sadr) - np.array(expect_v)[:, None]
        ok = (qadr == expect_q and vadr == expect_v and np.all(sp == sp[0]) and m.nu == 4 * N
              and np.all(np.array(cadr) == np.arange(4 * N).reshape(N, 4))
              and list(sp[0]) == list(range(sp[0][0], sp[0][0] + 4)))
        self._lagged = bool(m.na == 4 * N and np.all(np.array(aadr) == np.arange(4 * N).reshape(N, 4)))
        if not ok or (m.na not in (0, 4 * N)):
            raise ModelError(f"{self.model_path}: the vehicle must be the only free body, with its free joint "
                             "first, then the hinges spin1..4, and actuators rotor1..4 (the layout of "
                             "assets/quadrotor.xml)")
        d = self.data
        self._qpos = d.qpos.reshape(N, qs)[:, :7]
        self._qvel = d.qvel.reshape(N, vs)[:, :6]
        s0 = sp[0][0]
        self._spin = d.qvel.reshape(N, vs)[:, s0:s0 + 4]
        self._ctrl = d.ctrl.reshape(N, 4)
        self._act = d.act.reshape(N, 4) if self._lagged else self._ctrl
        self._signs = np.array(SPIN_SIGNS)
        self._xfrc_ids = np.array([m.body(p + "quad").id for p in prefixes])
        self._w_max = self.params.omega_max ** 2

    # --- interface ----------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def state(self) -> np.ndarray:
        X = np.empty((self.n_vehicles, S.SIZE))
        S._from_mujoco(self._qpos, self._qvel, X)
        return self._shape_out(X)

    def read_state(self, out: np.ndarray) -> None:
        S._from_mujoco(self._qpos, self._qvel, out)

    def read_rotor_speeds(self, out: np.ndarray) -> None:
        np.sqrt(self._act, out=out)

    @property
    def rotor_speeds(self) -> np.ndarray:
        """Actual rotor speeds (after the motor lag), rad/s."""
        return self._shape_out(np.sqrt(self._act))

    def park(self, mask: np.ndarray) -> None:
        qpos, qvel = S.to_mujoco(_parked(self.state.reshape(-1, S.SIZE)[mask]))
        self._qpos[mask] = qpos
        self._qvel[mask] = qvel
        self._act[mask] = self.params.hover_speed ** 2

    def reset(self, X: np.ndarray | None = None, omegas: np.ndarray | None = None) -> None:
        """Set the state (default: hover at 1 m) and the actual rotor speeds (default: hover speed), time 0."""
        X = self._batch(X, S.SIZE, hover_state(), "X")
        om = self._batch(omegas, 4, np.full(4, self.params.hover_speed), "omegas")
        mujoco.mj_resetData(self.model, self.data)
        qpos, qvel = S.to_mujoco(X)
        self._qpos[:] = qpos
        self._qvel[:] = qvel
        w = self._w_cmd(om)
        self._ctrl[:] = w
        self._act[:] = w
        self._spin_up()
        mujoco.mj_forward(self.model, self.data)

    def _spin_up(self) -> None:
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
        m, d = self.model, self.data
        _prepare(omegas, self._ctrl, self._act, self._spin, self._signs, self._w_max, self.ideal, self.gyro)
        if self.ideal:   # speeds are constant over the hold
            mujoco.mj_step(m, d, n)
            if self._lagged:
                self._act[:] = self._ctrl
            return
        mujoco.mj_step(m, d)
        for _ in range(n - 1):
            _prepare(None, self._ctrl, self._act, self._spin, self._signs, self._w_max, False, self.gyro)
            mujoco.mj_step(m, d)

    def apply_force(self, force: np.ndarray) -> None:
        """External force on each vehicle's centre of mass, world frame, N: (3,) or (N, 3); held until changed."""
        self.data.xfrc_applied[self._xfrc_ids, :3] = force

    def forward(self) -> None:
        """Recompute derived quantities (qacc, ...) for the current state, without stepping."""
        self._spin_up()
        mujoco.mj_forward(self.model, self.data)


class AnalyticPlant(_PlantBase):
    """The analytic model (§2.3 "exact" or §2.4 "paper") integrated with RK4 under a zero-order hold.

    params: vehicle (default: read from assets/quadrotor.xml).  model: "exact" or "paper".  ideal, gyro: as
    MujocoPlant.  timestep: physics step, s (default: the MJCF's).  n_vehicles: batch size N.
    """

    def __init__(self, params: QuadParams | None = None, *, model: str = "exact", ideal: bool = False,
                 gyro: bool = True, timestep: float | None = None, n_vehicles: int = 1):
        if model not in MODELS:
            raise InputError(f"analytic model must be one of {sorted(MODELS)}, got '{model}'")
        if params is None or timestep is None:
            mj = load_model(DEFAULT_MODEL)
            params = params or QuadParams.from_model(mj)
            timestep = timestep or float(mj.opt.timestep)
        self.params = params
        self.kind = model
        self._f = MODELS[model]
        self.ideal = bool(ideal) or params.motor_tau == 0.0
        self.gyro = bool(gyro)
        self.timestep = float(timestep)
        self.n_vehicles = int(n_vehicles)
        self._single = self.n_vehicles == 1
        self._decay = 0.0 if self.ideal else float(np.exp(-self.timestep / params.motor_tau))
        self.reset()

    @property
    def time(self) -> float:
        return self._steps * self.timestep

    @property
    def state(self) -> np.ndarray:
        return self._shape_out(self._X.copy())

    @property
    def rotor_speeds(self) -> np.ndarray:
        return self._shape_out(np.sqrt(self._w))

    def read_state(self, out: np.ndarray) -> None:
        out[:] = self._X

    def read_rotor_speeds(self, out: np.ndarray) -> None:
        np.sqrt(self._w, out=out)

    def park(self, mask: np.ndarray) -> None:
        self._X[mask] = _parked(self._X[mask])
        self._w[mask] = self.params.hover_speed ** 2

    def reset(self, X: np.ndarray | None = None, omegas: np.ndarray | None = None) -> None:
        self._X = self._batch(X, S.SIZE, hover_state(), "X").copy()
        self._w = self._w_cmd(self._batch(omegas, 4, np.full(4, self.params.hover_speed), "omegas")).copy()
        self._steps = 0

    def derivative(self) -> np.ndarray:
        """dX/dt at the current state and actual rotor speeds, (12,) or (N, 12)."""
        return self._shape_out(self._f(self._X, np.sqrt(self._w), self.params, gyro=self.gyro))

    def step(self, omegas: np.ndarray, n: int = 1) -> None:
        w_cmd = self._w_cmd(omegas)
        for _ in range(n):
            if self.ideal:
                self._w = w_cmd
            self._X = rk4_step(self._f, self._X, np.sqrt(self._w), self.timestep, self.params, gyro=self.gyro)
            if not self.ideal:  # exact discretisation of the lag, as MuJoCo's filterexact
                self._w = w_cmd + (self._w - w_cmd) * self._decay
            self._steps += 1


def compose(model_path: str | Path, n: int, *, spacing: float = 1.0) -> mujoco.MjModel:
    """One model holding n copies of the vehicle (prefixes "v0/".."v{n-1}/"), with the file's scene."""
    try:
        parent = mujoco.MjSpec.from_file(str(model_path))
        parent.delete(parent.body("quad"))
        for k in list(parent.keys):
            parent.delete(k)
        for i in range(n):
            child = mujoco.MjSpec.from_file(str(model_path))
            for k in list(child.keys):
                child.delete(k)
            for s in list(child.sensors):
                child.delete(s)
            frame = parent.worldbody.add_frame(pos=[spacing * i, 0.0, 0.0])
            frame.attach_body(child.body("quad"), f"v{i}/", "")
        return parent.compile()
    except Exception as exc:
        raise ModelError(f"{model_path}: cannot compose {n} vehicles: {exc}") from None
