"""The analytic models (MODEL_AND_CONTROL.md §2.3 exact, §2.4 paper) against §8 and independent references.

Oracles: the §8 table (printed numbers and their closed forms), J w' = tau - w x J w - w x (Jr Omega_r e3)
written here with np.cross, scipy's ZYX rotation for the translational rows, scipy's DOP853 for the order of
RK4, and the §2.5 statements (single-axis exactness, equal linearisations at hover).

SECTION8_ROWS is also used by tests/test_plant.py (MuJoCo must reproduce the same rows).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from mjquad.vehicle import state as S
from mjquad.vehicle.dynamics import MODELS, exact_derivative, paper_derivative, rk4_step
from mjquad.vehicle.params import QuadParams

P = QuadParams.from_mjcf()
ACC = {"ddphi": S.DPHI, "ddtheta": S.DTHETA, "ddpsi": S.DPSI, "ddz": S.DZ, "ddx": S.DX, "ddy": S.DY}


@dataclasses.dataclass(frozen=True)
class Row:
    """One §8 row: a state (12,), rotor speeds (4,) rad/s, and expected accelerations.

    expected: name -> (printed value as a string or None, closed form from the parameters). Accelerations not
    listed are 0. omega_r: expected Omega_r, rad/s (None: not stated).
    """

    name: str
    X: np.ndarray
    omegas: np.ndarray
    expected: dict
    omega_r: float | None = None


def _state(**values: float) -> np.ndarray:
    """Level, at rest, 1 m up, with the named entries of mjquad.vehicle.state set (e.g. theta=0.1), (12,)."""
    out = np.zeros(S.SIZE)
    out[S.Z] = 1.0
    for k, v in values.items():
        out[getattr(S, k.upper())] = v
    return out


def section8_rows(p: QuadParams) -> list[Row]:
    w, d, delta = p.hover_speed, 10.0, 2000.0
    l, kp, kd, m, g = p.arm, p.kp, p.kd, p.mass, p.g  # noqa: E741 (l: the paper's arm length)
    hover = np.full(4, w)
    yaw_speeds = np.array([w + d, w - d, w + d, w - d])
    return [
        Row("hover", _state(), hover, {}, 0.0),
        # U2 = kp((w+d)^2 - (w-d)^2) = 4 kp w d -> phi'' = l U2 / Ixx; U4 = kd(2w^2 - (w-d)^2 - (w+d)^2) = -2 kd d^2;
        # U1 = kp(4 w^2 + 2 d^2) = m g + 2 kp d^2 -> z'' = 2 kp d^2 / m
        Row("roll_d", _state(), np.array([w, w - d, w, w + d]),
            {"ddphi": ("8.66483", 4 * l * kp * w * d / p.Ixx), "ddpsi": ("-0.011538", -2 * kd * d**2 / p.Izz),
             "ddz": ("0.009631", 2 * kp * d**2 / m)}, 0.0),
        # U2 = kp((w^2 + delta) - (w^2 - delta)) = 2 kp delta; U1 = m g and U4 = 0 exactly
        Row("roll_delta", _state(), np.sqrt([w**2, w**2 - delta, w**2, w**2 + delta]),
            {"ddphi": ("3.83947", 2 * l * kp * delta / p.Ixx)}),
        # mirror of roll_d on the x axis: U3 = kp((w+d)^2 - (w-d)^2), U4 = +2 kd d^2
        Row("pitch_d", _state(), np.array([w + d, w, w - d, w]),
            {"ddtheta": ("8.66483", 4 * l * kp * w * d / p.Iyy), "ddpsi": ("0.011538", 2 * kd * d**2 / p.Izz),
             "ddz": ("0.009631", 2 * kp * d**2 / m)}, 0.0),
        # U4 = kd(2(w+d)^2 - 2(w-d)^2) = 8 kd w d; U1 = kp(4 w^2 + 4 d^2); Omega_r = -(w+d) + (w-d) - ... = -4d
        Row("yaw_d", _state(), yaw_speeds,
            {"ddpsi": ("1.04159", 8 * kd * w * d / p.Izz), "ddz": ("0.019262", 4 * kp * d**2 / m)}, -40.0),
        # level, q = theta' = 1: p' = -a2 q Omega_r = -(Jr/Ixx)(1)(-4d) = +0.32 (the gyroscopic term, §2.3)
        Row("gyro", _state(dtheta=1.0), yaw_speeds,
            {"ddphi": ("0.32", -p.a2 * 1.0 * (-4 * d)), "ddpsi": ("1.04159", 8 * kd * w * d / p.Izz),
             "ddz": ("0.019262", 4 * kp * d**2 / m)}, -40.0),
        # thrust m g tilted: world acceleration g R e3 - g e3
        Row("tilt_theta", _state(theta=0.1), hover,
            {"ddx": ("0.979366", g * math.sin(0.1)), "ddz": ("-0.049009", g * (math.cos(0.1) - 1))}),
        Row("tilt_phi", _state(phi=0.1), hover,
            {"ddy": ("-0.979366", -g * math.sin(0.1)), "ddz": ("-0.049009", g * (math.cos(0.1) - 1))}),
        Row("tilt_phi_yaw90", _state(phi=0.1, psi=math.pi / 2), hover,
            {"ddx": ("0.979366", g * math.sin(0.1)), "ddz": (None, g * (math.cos(0.1) - 1))}),
    ]


SECTION8_ROWS = section8_rows(P)


def printed_tolerance(text: str) -> float:
    """Half a unit in the last printed digit."""
    decimals = len(text.split(".")[1]) if "." in text else 0
    return 0.5 * 10.0 ** (-decimals)


def check_row(row: Row, acc: dict[str, float], *, tol: float) -> None:
    """acc: name -> computed acceleration. Closed forms within tol (absolute), printed numbers as printed."""
    for name in ACC:
        printed, closed = row.expected.get(name, ("0", 0.0))
        assert acc[name] == pytest.approx(closed, abs=tol), name
        if printed is not None:
            assert acc[name] == pytest.approx(float(printed), abs=printed_tolerance(printed) + tol), name


def body_rate_derivative(omega: np.ndarray, omegas: np.ndarray, p: QuadParams, *, gyro: bool = True) -> np.ndarray:
    """Reference for §2.3: w' = J^-1 (tau - w x J w - w x (Jr Omega_r e3)), tau = [l U2, l U3, U4], (3,)."""
    w2 = omegas**2
    U2 = p.kp * (w2[3] - w2[1])
    U3 = p.kp * (w2[0] - w2[2])
    U4 = p.kd * (w2[0] - w2[1] + w2[2] - w2[3])
    omega_r = (-omegas[0] + omegas[1] - omegas[2] + omegas[3]) if gyro else 0.0
    J = np.diag([p.Ixx, p.Iyy, p.Izz])
    tau = np.array([p.arm * U2, p.arm * U3, U4])
    rhs = tau - np.cross(omega, J @ omega) - np.cross(omega, [0.0, 0.0, p.Jr * omega_r])
    return np.linalg.solve(J, rhs)


# --- §8 rows -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("model", sorted(MODELS))
@pytest.mark.parametrize("row", SECTION8_ROWS, ids=lambda r: r.name)
def test_section8_row(row, model):
    dX = MODELS[model](row.X, row.omegas, P)
    check_row(row, {k: dX[i] for k, i in ACC.items()}, tol=1e-11)
    # the kinematic rows copy the rates
    assert dX[[S.PHI, S.THETA, S.PSI, S.Z, S.X, S.Y]] == pytest.approx(row.X[[1, 3, 5, 7, 9, 11]], abs=0)
    if row.omega_r is not None:
        assert float(row.omegas @ np.array([-1.0, 1.0, -1.0, 1.0])) == pytest.approx(row.omega_r, abs=1e-9)


@pytest.mark.parametrize("row", SECTION8_ROWS, ids=lambda r: r.name)
def test_section8_exact_equals_paper_from_level_at_rest(row):
    """§2.5.1/2: from level (and at rest, or with one rate) W = I and W' eta' = 0, so both models agree."""
    assert exact_derivative(row.X, row.omegas, P) == pytest.approx(paper_derivative(row.X, row.omegas, P),
                                                                   abs=1e-12)


def test_hover_accelerations_are_zero_at_any_yaw_and_height():
    for psi in (-3.0, -1.0, 0.4, 2.9):
        X = _state(psi=psi, z=17.0)
        for f in MODELS.values():
            assert f(X, np.full(4, P.hover_speed), P) == pytest.approx(np.zeros(12), abs=1e-12)


# --- gyroscopic term (§2.3) ------------------------------------------------------------------------------
@pytest.mark.parametrize("model", sorted(MODELS))
def test_gyroscopic_sign(model):
    """q > 0 and Omega_r > 0: h = Jr Omega_r e3 turns as h' = w x h = q Jr Omega_r e1, the body reacts with
    p' = -Jr q Omega_r / Ixx = -a2 x4 Omega_r. Likewise p > 0 gives q' = +a4 p Omega_r."""
    w, d = P.hover_speed, 10.0
    om = np.array([w - d, w + d, w - d, w + d])   # Omega_r = +40, U2 = U3 = 0
    omega_r = 4 * d
    f = MODELS[model]
    dX = f(_state(dtheta=1.0), om, P)
    h = np.array([0.0, 0.0, P.Jr * omega_r])
    reaction = -np.cross([0.0, 1.0, 0.0], h) / P.Ixx
    assert reaction[0] < 0
    assert dX[S.DPHI] == pytest.approx(reaction[0], rel=1e-12)
    assert dX[S.DPHI] == pytest.approx(-P.a2 * 1.0 * omega_r, rel=1e-12)
    dX = f(_state(dphi=1.0), om, P)
    assert dX[S.DTHETA] == pytest.approx(+P.a4 * 1.0 * omega_r, rel=1e-12)
    assert dX[S.DTHETA] > 0
    # switched off, the term disappears and nothing else changes
    off = f(_state(dtheta=1.0), om, P, gyro=False)
    on = f(_state(dtheta=1.0), om, P)
    assert off[S.DPHI] == pytest.approx(0.0, abs=1e-12)
    assert np.delete(off, S.DPHI) == pytest.approx(np.delete(on, S.DPHI), abs=1e-12)


# --- the exact model at general states ---------------------------------------------------------------------
def _random_states(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = np.zeros((n, 12))
    X[:, [S.PHI, S.THETA]] = rng.uniform(-1.0, 1.0, (n, 2))
    X[:, S.PSI] = rng.uniform(-3.0, 3.0, n)
    X[:, [S.DPHI, S.DTHETA, S.DPSI]] = rng.normal(0.0, 2.0, (n, 3))
    X[:, [S.Z, S.X, S.Y]] = rng.normal(0.0, 3.0, (n, 3))
    X[:, [S.DZ, S.DX, S.DY]] = rng.normal(0.0, 1.0, (n, 3))
    omegas = rng.uniform(100.0, 400.0, (n, 4))
    return X, omegas


def test_exact_model_is_the_rigid_body_in_body_rates():
    """w = W eta', so w' = W eta'' + W' eta'; compare with J^-1(tau - w x J w - w x h) at random states.

    W' is a central difference of W along eta' (step 1e-6 s), good to ~1e-9.
    """
    X, omegas = _random_states(40, seed=3)
    dX = exact_derivative(X, omegas, P)
    for k in range(len(X)):
        phi, theta = X[k, S.PHI], X[k, S.THETA]
        deta = X[k, [S.DPHI, S.DTHETA, S.DPSI]]
        W = S.euler_rate_matrix(phi, theta)
        h = 1e-6
        Wdot = (S.euler_rate_matrix(phi + h * deta[0], theta + h * deta[1])
                - S.euler_rate_matrix(phi - h * deta[0], theta - h * deta[1])) / (2 * h)
        domega = W @ dX[k, [S.DPHI, S.DTHETA, S.DPSI]] + Wdot @ deta
        ref = body_rate_derivative(W @ deta, omegas[k], P)
        assert domega == pytest.approx(ref, abs=1e-7 * (1 + np.abs(ref).max()))


def test_translation_is_thrust_along_body_z():
    """m r'' = -m g e3 + R [0, 0, U1] with R from scipy (intrinsic ZYX = Rz(psi) Ry(theta) Rx(phi))."""
    X, omegas = _random_states(40, seed=4)
    for f in MODELS.values():
        dX = f(X, omegas, P)
        for k in range(len(X)):
            R = Rotation.from_euler("ZYX", X[k, [S.PSI, S.THETA, S.PHI]]).as_matrix()
            U1 = P.kp * np.sum(omegas[k] ** 2)
            ref = R @ [0.0, 0.0, U1 / P.mass] - [0.0, 0.0, P.g]
            assert dX[k, [S.DX, S.DY, S.DZ]] == pytest.approx(ref, rel=1e-12, abs=1e-12)


def test_paper_model_is_body_rate_equations_with_euler_rates():
    """§2.4: the rotational rows are the exact body-rate equations with w replaced by eta' (W = I, W' = 0)."""
    X, omegas = _random_states(40, seed=5)
    dX = paper_derivative(X, omegas, P)
    for k in range(len(X)):
        ref = body_rate_derivative(X[k, [S.DPHI, S.DTHETA, S.DPSI]], omegas[k], P)
        assert dX[k, [S.DPHI, S.DTHETA, S.DPSI]] == pytest.approx(ref, rel=1e-12, abs=1e-12)


def test_models_differ_away_from_hover():
    """The cross-checks above are not one formula twice: at a combined attitude with rates they differ."""
    X, omegas = _random_states(10, seed=6)
    diff = np.abs(exact_derivative(X, omegas, P) - paper_derivative(X, omegas, P))
    assert diff[:, [S.DPHI, S.DTHETA, S.DPSI]].max() > 0.1
    assert diff[:, [S.DX, S.DY, S.DZ]].max() == 0.0   # the translational rows are the same exact equations


# --- §2.5: first-order agreement and single-axis exactness -------------------------------------------------
def _jacobian(f, X, omegas, h=1e-6):
    """Central-difference Jacobian of f(X, omegas) with respect to [X, omegas], (12, 16)."""
    z0 = np.concatenate([X, omegas])
    cols = []
    for j in range(16):
        e = np.zeros(16)
        e[j] = h * max(1.0, abs(z0[j]))
        zp, zm = z0 + e, z0 - e
        cols.append((f(zp[:12], zp[12:], P) - f(zm[:12], zm[12:], P)) / (2 * e[j]))
    return np.array(cols).T


@pytest.mark.parametrize("psi", [0.0, 0.7, -2.5])
def test_linearisations_coincide_at_hover(psi):
    X0 = _state(psi=psi)
    om = np.full(4, P.hover_speed)
    Je = _jacobian(exact_derivative, X0, om)
    Jp = _jacobian(paper_derivative, X0, om)
    assert Je == pytest.approx(Jp, abs=1e-7)
    g, w = P.g, P.hover_speed
    # closed-form entries of the hover linearisation (x'' = g(theta cos psi + phi sin psi), ...)
    assert Je[S.DX, S.THETA] == pytest.approx(g * math.cos(psi), abs=1e-6)
    assert Je[S.DX, S.PHI] == pytest.approx(g * math.sin(psi), abs=1e-6)
    assert Je[S.DY, S.THETA] == pytest.approx(g * math.sin(psi), abs=1e-6)
    assert Je[S.DY, S.PHI] == pytest.approx(-g * math.cos(psi), abs=1e-6)
    assert Je[S.DPHI, 12 + 3] == pytest.approx(2 * P.b1 * P.kp * w, rel=1e-6)    # d phi''/d Omega_4
    assert Je[S.DTHETA, 12 + 0] == pytest.approx(2 * P.b2 * P.kp * w, rel=1e-6)  # d theta''/d Omega_1
    assert Je[S.DPSI, 12 + 1] == pytest.approx(-2 * P.b3 * P.kd * w, rel=1e-6)   # d psi''/d Omega_2
    assert Je[S.DZ, 12 + 2] == pytest.approx(2 * P.kp * w / P.mass, rel=1e-6)    # d z''/d Omega_3


def _integrate(f, X0, omegas, dt, n, **kw):
    X = X0.copy()
    out = [X]
    for _ in range(n):
        X = rk4_step(f, X, omegas, dt, P, **kw)
        out.append(X)
    return np.array(out)


@pytest.mark.parametrize("axis, omegas_sq, gyro", [
    # pure roll: rotors 2/4 differ by +-delta, U1 = m g and U4 = 0; Omega_r ~ -delta^2/(4 w^3) != 0, so gyro off
    ("roll", (0, -1, 0, 1), False),
    ("pitch", (1, 0, -1, 0), False),
    # pure yaw from level: p = q = 0, so the gyroscopic term vanishes by itself
    ("yaw", (1, -1, 1, -1), True),
])
def test_single_axis_manoeuvre_is_exact_in_both_models(axis, omegas_sq, gyro):
    """§2.5.2: single-axis manoeuvres from level agree to < 1e-12 rad (a ~1 rad swing in 0.7 s)."""
    delta = 2000.0 if axis != "yaw" else 3000.0
    om = np.sqrt(P.hover_speed**2 + delta * np.array(omegas_sq, dtype=float))
    X0 = _state()
    Xe = _integrate(exact_derivative, X0, om, 1e-3, 700, gyro=gyro)
    Xp = _integrate(paper_derivative, X0, om, 1e-3, 700, gyro=gyro)
    idx = {"roll": S.PHI, "pitch": S.THETA, "yaw": S.PSI}[axis]
    assert abs(Xe[-1, idx]) > 0.1   # the manoeuvre happened
    assert np.abs(Xe - Xp).max() < 1e-12


def test_combined_manoeuvre_differs():
    """Counter-check for the test above: with two axes at once the models part (second-order terms)."""
    om = np.sqrt(P.hover_speed**2 + 2000.0 * np.array([1.0, -1.0, -1.0, 1.0]))
    Xe = _integrate(exact_derivative, _state(), om, 1e-3, 700)
    Xp = _integrate(paper_derivative, _state(), om, 1e-3, 700)
    assert np.abs(Xe - Xp)[:, [S.PHI, S.THETA, S.PSI]].max() > 1e-3


# --- batches -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("model", sorted(MODELS))
@pytest.mark.parametrize("x_shape, om_shape, out_shape", [
    ((5,), (), (5,)), ((), (3,), (3,)), ((2, 1), (3,), (2, 3)), ((4,), (4,), (4,)),
])
def test_batch_shapes_broadcast(model, x_shape, om_shape, out_shape):
    f = MODELS[model]
    n_x, n_o = int(np.prod(x_shape)), int(np.prod(om_shape))
    Xs, Os = _random_states(max(n_x, n_o), seed=8)
    X = Xs[:n_x].reshape(x_shape + (12,))
    om = Os[:n_o].reshape(om_shape + (4,))
    out = f(X, om, P)
    assert out.shape == out_shape + (12,)
    Xb, ob = np.broadcast_to(X, out_shape + (12,)), np.broadcast_to(om, out_shape + (4,))
    for idx in np.ndindex(*out_shape):
        assert out[idx] == pytest.approx(f(Xb[idx], ob[idx], P), rel=1e-13, abs=1e-13)


# --- RK4 -----------------------------------------------------------------------------------------------
def test_rk4_is_exact_for_free_fall():
    """With the rotors off the solution is a quadratic in t, which RK4 integrates exactly."""
    X0 = _state(z=10.0, dz=1.5, dx=0.3, x=2.0)
    X = _integrate(exact_derivative, X0, np.zeros(4), 0.01, 50)[-1]
    t = 0.5
    assert X[S.Z] == pytest.approx(10.0 + 1.5 * t - 0.5 * P.g * t**2, abs=1e-12)
    assert X[S.DZ] == pytest.approx(1.5 - P.g * t, abs=1e-12)
    assert X[S.X] == pytest.approx(2.0 + 0.3 * t, abs=1e-12)


def test_rk4_fourth_order():
    """Halving dt divides the global error by ~2^4 = 16 on a smooth tumbling case (reference: DOP853)."""
    X0 = _state(phi=0.3, theta=-0.2, psi=0.5, dphi=2.0, dtheta=-1.5, dpsi=1.0, dz=0.5)
    om = np.array([260.0, 200.0, 240.0, 215.0])
    T = 0.8
    ref = solve_ivp(lambda t, x: exact_derivative(x, om, P), (0.0, T), X0, method="DOP853",
                    rtol=1e-13, atol=1e-13).y[:, -1]
    errors = []
    for n in (20, 40, 80):   # dt = 0.04, 0.02, 0.01 s: in the asymptotic range
        X = _integrate(exact_derivative, X0, om, T / n, n)[-1]
        errors.append(np.abs(X - ref).max())
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert errors[-1] > 1e-10   # well above the reference's own error
    for r in ratios:
        assert 12.0 < r < 20.0, (errors, ratios)
