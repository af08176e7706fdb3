"""Linearisation of a plant about an operating point: ``plant.linearize(X0, U0) -> Linearization``
(MODEL_AND_CONTROL.md §10.1).

State and input (the same for both plants):

    x = [X (12), w_act (4) when the plant has motor lag]   X in the layout of mjquad.vehicle.state
    u = w_cmd (4): the commanded actuator inputs, in the actuator's ctrl units (QuadParams.actuator):
        Omega^2 in rad^2/s^2 for "speed" motors (mjquad's file), thrust in N for "thrust" motors

so dx/dt = A dx + B du (continuous) and dx_{k+1} = Ad dx_k + Bd du_k over a hold of ``dt`` s (zero-order
hold, the plant's step). ``U0`` defaults to ``params.hover_commands``. With motor lag the actuator state
w_act (the lagged Omega^2 or thrust, MuJoCo's ``act``) is part of the state (augmented, 16 states: the lag
is what the stability margins are about); ideal motors (``ideal=True`` or a model without actuator dynamics)
give the 12 states with w_act = w_cmd. Rotor-speed inputs: B_Omega = B diag(2 Omega_0).

MujocoPlant: MuJoCo's own finite-difference transition matrices (``mujoco.mjd_transitionFD``, centred) of
one physics step in its tangent space [dq (nv), dv (nv), d act (na)], mapped to x by the Jacobians of the
state conversions (centred differences of :func:`mjquad.vehicle.state.from_mujoco` / ``to_mujoco`` with the
centre-of-mass shift, positions through ``mj_differentiatePos`` / ``mj_integratePos``). The rotor hinges
are not states: the plant prescribes their speed s_i sqrt(w_act,i) before every step, so their columns are
folded into the w_act (lag) or w_cmd (ideal) columns by that chain rule, and their rows are dropped. The
discrete pair over dt = n physics steps is the one-step pair composed n times (what the integrator does);
the continuous pair is its matrix logarithm (exact for a ZOH discretisation; for MuJoCo's first-order
implicitfast integrator it differs from the true Jacobian by O(dt |A|^2), see tests/test_linearize.py).

AnalyticPlant: centred differences of the analytic model (§2.3 exact or §2.4 paper) and the exact lag
dw/dt = (w_cmd - w_act) / tau; its discrete pair is the exact ZOH discretisation of that (expm).
No external force (``apply_force``) enters either. One vehicle (``n_vehicles == 1``).
"""
from __future__ import annotations

import dataclasses

import numpy as np
from scipy.linalg import expm, logm

from mjquad.errors import InputError
from mjquad.vehicle import state as S

ACT_NAMES = ("w1_act", "w2_act", "w3_act", "w4_act")


@dataclasses.dataclass(frozen=True)
class Linearization:
    """A linear model dx' = A dx + B du about (X0, U0), and its discretisation over dt.

    A: (n, n), B: (n, 4) continuous, 1/s.  Ad: (n, n), Bd: (n, 4) over a zero-order hold of dt s.
    X0: (12,) operating state.  U0: (4,) operating input (ctrl units: ``input_unit``).
    states: the n state names (X's, then w*_act when the lag is a state).  source: "mujoco" or "analytic".
    """

    A: np.ndarray
    B: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    dt: float
    X0: np.ndarray
    U0: np.ndarray
    states: tuple
    input_unit: str
    source: str

    @property
    def n_states(self) -> int:
        return len(self.states)

    @property
    def augmented(self) -> bool:
        """Whether the motor lag's actuator state is part of the state (16 states)."""
        return len(self.states) > S.SIZE

    def with_input(self, T: np.ndarray, unit: str) -> Linearization:
        """The same model for the input v with u = T v (T (4, 4)): e.g. the body wrench, T = A^-1 of the
        mixer (``Mixer(params).allocation_inverse``), unit "wrench"."""
        T = np.asarray(T, dtype=float)
        return dataclasses.replace(self, B=self.B @ T, Bd=self.Bd @ T, U0=np.linalg.solve(T, self.U0),
                                   input_unit=unit)


def _state_names(augmented: bool) -> tuple:
    return S.NAMES + (ACT_NAMES if augmented else ())


def _input_unit(params) -> str:
    return {"speed": "rad^2/s^2", "thrust": "N"}.get(params.actuator, "ctrl (each actuator's own unit)")


def _check_point(plant, X0, U0) -> tuple[np.ndarray, np.ndarray]:
    if plant.n_vehicles != 1:
        raise InputError(f"linearize works on a plant of one vehicle, this one has {plant.n_vehicles}")
    X0 = np.array(X0, dtype=float)
    U0 = np.array(plant.params.hover_commands if U0 is None else U0, dtype=float)
    if X0.shape != (S.SIZE,) or U0.shape != (4,) or not (np.all(np.isfinite(X0)) and np.all(np.isfinite(U0))):
        raise InputError(f"linearize needs X0 (12,) and U0 (4,) finite, got shapes {X0.shape} and {U0.shape}")
    if np.any(U0 <= 0) and not plant.params.wrench:     # a body wrench's moments hover at 0
        raise InputError(f"linearize needs U0 > 0 (actuator commands, {_input_unit(plant.params)}), got {U0}")
    return X0, U0


def _steps(plant, dt: float | None) -> int:
    if dt is None:
        return 1
    n = dt / plant.timestep
    if not (np.isfinite(n) and n >= 1 - 1e-9 and abs(n - round(n)) < 1e-6):
        raise InputError(f"linearize: dt must be a whole multiple of the physics step {plant.timestep:g} s, "
                         f"got {dt}")
    return int(round(n))


def discretize(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation (Ad, Bd) of (A, B) over dt s (matrix exponential)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * dt)
    return E[:n, :n], E[:n, n:]


def continuous(Ad: np.ndarray, Bd: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The (A, B) whose ZOH discretisation over dt is (Ad, Bd) (matrix logarithm; inverse of discretize)."""
    n, m = Bd.shape
    M = np.eye(n + m)
    M[:n, :n], M[:n, n:] = Ad, Bd
    L = np.real(logm(M)) / dt
    return L[:n, :n], L[:n, n:]


def hold(Ad: np.ndarray, Bd: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """One-step (Ad, Bd) composed over n steps with the input held: (Ad^n, sum_k Ad^k Bd)."""
    A, B = np.eye(Ad.shape[0]), np.zeros_like(Bd)
    for _ in range(n):
        A, B = Ad @ A, Ad @ B + Bd
    return A, B


def jacobian(f, x0: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Centred-difference Jacobian of f: (n,) -> (m,) at x0 with per-entry steps h (n,)."""
    cols = []
    for j in range(x0.size):
        e = np.zeros_like(x0)
        e[j] = h[j]
        cols.append((f(x0 + e) - f(x0 - e)) / (2.0 * h[j]))
    return np.stack(cols, axis=1)


# --- the analytic plant -------------------------------------------------------------------------------
def analytic(plant, X0=None, U0=None, *, dt: float | None = None) -> Linearization:
    """Linearization of an AnalyticPlant (module docstring)."""
    X0, U0 = _check_point(plant, S.hover_state() if X0 is None else X0, U0)
    n_hold = _steps(plant, dt)
    p, f, gyro = plant.params, plant._f, plant.gyro

    def fx(X):
        return f(X, p.channel(U0), p, gyro=gyro)

    def fu(w):
        return f(X0, p.channel(w), p, gyro=gyro)

    Ax = jacobian(fx, X0, np.full(S.SIZE, 1e-6))
    Bw = jacobian(fu, U0, 1e-6 * np.maximum(np.abs(U0), 1e-3))
    if plant.ideal:
        A, B = Ax, Bw
    else:
        tau = p.motor_tau
        A = np.zeros((S.SIZE + 4, S.SIZE + 4))
        A[:S.SIZE, :S.SIZE], A[:S.SIZE, S.SIZE:] = Ax, Bw
        A[S.SIZE:, S.SIZE:] = -np.eye(4) / tau
        B = np.zeros((S.SIZE + 4, 4))
        B[S.SIZE:] = np.eye(4) / tau
    step = n_hold * plant.timestep
    Ad, Bd = discretize(A, B, step)
    return Linearization(A, B, Ad, Bd, step, X0, U0, _state_names(not plant.ideal), _input_unit(p), "analytic")


# --- the MuJoCo plant ---------------------------------------------------------------------------------
def _mj_coords(plant, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vehicle's free-joint (qpos (7,), qvel (6,)) for the paper state X (12,) (centre-of-mass shift)."""
    qpos, qvel = S.to_mujoco(X[None])
    if plant._shifted:
        dp, dv = S.com_shift(qpos, qvel, plant._com)
        qpos[:, :3] -= dp
        qvel[:, :3] -= dv
    return qpos[0], qvel[0]


def _paper_state(plant, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """The paper state (12,) of the free-joint qpos (7,), qvel (6,) (as MujocoPlant.read_state)."""
    X = S.from_mujoco(qpos[None], qvel[None])
    if plant._shifted:
        dp, dv = S.com_shift(qpos[None], qvel[None], plant._com)
        X[:, [S.X, S.Y, S.Z]] += dp
        X[:, [S.DX, S.DY, S.DZ]] += dv
    return X[0]


def mujoco(plant, X0=None, U0=None, *, dt: float | None = None, eps: float = 1e-4) -> Linearization:
    """Linearization of a MujocoPlant from mujoco.mjd_transitionFD (module docstring). eps: MuJoCo's
    finite-difference step (in each coordinate's own unit: rad, m, m/s, ctrl units)."""
    import mujoco as mj
    X0, U0 = _check_point(plant, S.hover_state() if X0 is None else X0, U0)
    n_hold = _steps(plant, dt)
    m, p = plant.model, plant.params
    if m.opt.integrator == mj.mjtIntegrator.mjINT_RK4:
        raise InputError(f"{plant.model_path}: MuJoCo cannot linearise a model with the RK4 integrator "
                         "(mjd_transitionFD refuses it); linearise AnalyticPlant(params), the exact model RK4 "
                         "integrates, or build the plant with another integrator")
    if np.any(m.actuator_delay > 0):
        raise InputError(f"{plant.model_path}: MuJoCo cannot linearise a model whose actuators have a delay "
                         f"({', '.join(f'{x:g}' for x in np.unique(m.actuator_delay))} s; mjd_transitionFD "
                         "refuses it, and a dead time is no finite state): linearise the model without it, "
                         "mjquad.vehicle.hover_model.without_delays(path), and account for the delay apart")
    d = mj.MjData(m)
    nv, na = m.nv, m.na
    q0, v0 = _mj_coords(plant, X0)
    d.qpos[:7], d.qvel[:6] = q0, v0
    d.ctrl[:4] = U0
    if na:
        d.act[:4] = U0
    spin_dofs = plant._spin_dofs
    signs = np.array(p.spin_signs)
    # d(s_i sqrt(w_i)) / d w_i (nothing spins on a body wrench)
    dspin = signs / (2.0 * np.sqrt(U0)) if plant.gyro and not p.wrench else np.zeros(4)
    if spin_dofs:
        d.qvel[spin_dofs] = signs * np.sqrt(U0) if plant.gyro else 0.0
    mj.mj_forward(m, d)
    n_mj = 2 * nv + na
    Amj, Bmj = np.zeros((n_mj, n_mj)), np.zeros((n_mj, m.nu))
    mj.mjd_transitionFD(m, d, eps, True, Amj, Bmj, None, None)

    # P: paper state -> MuJoCo tangent (free joint only; the hinges follow w)
    h = 1e-6
    qfull = d.qpos.copy()
    P = np.zeros((n_mj, S.SIZE))
    for j in range(S.SIZE):
        cols = []
        for sgn in (1.0, -1.0):
            X = X0.copy()
            X[j] += sgn * h
            qf = qfull.copy()
            qf[:7], v = _mj_coords(plant, X)
            cols.append((qf, v))
        dq = np.zeros(nv)
        mj.mj_differentiatePos(m, dq, 2.0 * h, cols[1][0], cols[0][0])
        P[:6, j] = dq[:6]
        P[nv:nv + 6, j] = (cols[0][1] - cols[1][1]) / (2.0 * h)
    # Q: MuJoCo tangent -> paper state, at the state after the step (where the tangent of the output lies)
    d1 = mj.MjData(m)
    d1.qpos[:], d1.qvel[:], d1.ctrl[:] = d.qpos, d.qvel, d.ctrl
    if na:
        d1.act[:] = d.act
    mj.mj_step(m, d1)
    qfull, q1, v1 = d1.qpos.copy(), d1.qpos[:7].copy(), d1.qvel[:6].copy()
    Q = np.zeros((S.SIZE, n_mj))
    angles = [S.PHI, S.THETA, S.PSI]
    for i in range(6):
        Xs = []
        for sgn in (1.0, -1.0):
            dq = np.zeros(nv)
            dq[i] = sgn * h
            qf = qfull.copy()
            mj.mj_integratePos(m, qf, dq, 1.0)
            Xs.append(_paper_state(plant, qf[:7], v1))
        diff = Xs[0] - Xs[1]
        diff[angles] = S.wrap_angle(diff[angles])
        Q[:, i] = diff / (2.0 * h)
        vp, vm = v1.copy(), v1.copy()
        vp[i] += h
        vm[i] -= h
        Q[:, nv + i] = (_paper_state(plant, q1, vp) - _paper_state(plant, q1, vm)) / (2.0 * h)

    # columns for w: the actuator state (if any) and the rotor hinges' prescribed speeds
    Cw = np.zeros((n_mj, 4))
    if na:
        Cw += Amj[:, 2 * nv:2 * nv + 4]
    if spin_dofs:
        Cw += Amj[:, [nv + k for k in spin_dofs]] * dspin[None, :]
    lagged = na > 0 and not plant.ideal
    if lagged:
        n = S.SIZE + 4
        A1, B1 = np.zeros((n, n)), np.zeros((n, 4))
        A1[:S.SIZE, :S.SIZE] = Q @ Amj @ P
        A1[:S.SIZE, S.SIZE:] = Q @ Cw
        A1[S.SIZE:, :S.SIZE] = Amj[2 * nv:2 * nv + 4] @ P
        A1[S.SIZE:, S.SIZE:] = Amj[2 * nv:2 * nv + 4, 2 * nv:2 * nv + 4]
        B1[:S.SIZE] = Q @ Bmj
        B1[S.SIZE:] = Bmj[2 * nv:2 * nv + 4]
    else:   # ideal: the plant sets act = ctrl, so the input drives the actuator state and the hinges too
        A1 = Q @ Amj @ P
        B1 = Q @ (Bmj + Cw)
    Ad, Bd = hold(A1, B1, n_hold)
    A, B = continuous(A1, B1, plant.timestep)
    return Linearization(A, B, Ad, Bd, n_hold * plant.timestep, X0, U0, _state_names(lagged), _input_unit(p),
                         "mujoco")
