"""The mixer U <-> Omega^2 against MODEL_AND_CONTROL.md §3 and §2.2.

Oracles: the symbolic M^-1 and its printed entries, the hover numbers, the physical rotor wrench computed
here from the hub positions of the compiled model (r_i x T_i e3 and the drag reaction -s_i kd Omega_i^2 e3),
and properties (hypothesis, derandomised): round trip, no NaN, applied U = M w of the clipped w, flags.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from mjquad.vehicle.mixer import Mixer
from mjquad.vehicle.params import QuadParams, load_model

SETTINGS = settings(derandomize=True, max_examples=300, deadline=None)


@pytest.fixture(scope="module")
def params() -> QuadParams:
    return QuadParams.from_mjcf()


@pytest.fixture(scope="module")
def mixer(params) -> Mixer:
    return Mixer(params)


@pytest.fixture(scope="module")
def priority_mixer(params) -> Mixer:
    return Mixer(params, priority=True)


P = QuadParams.from_mjcf()   # for strategies, which are built at import time
W_MAX = P.omega_max**2
speeds = st.lists(st.floats(0.0, P.omega_max, allow_nan=False), min_size=4, max_size=4).map(np.array)
# requests far outside the feasible set on purpose, both signs
wide_U = st.tuples(st.floats(-40.0, 60.0), st.floats(-20.0, 20.0), st.floats(-20.0, 20.0),
                   st.floats(-1.0, 1.0)).map(np.array)


def spec_inverse(p: QuadParams) -> np.ndarray:
    """M^-1 as printed in §3, with its exact zeros (the oracle for every property below)."""
    a, b, c = 1 / (4 * p.kp), 1 / (2 * p.kp), 1 / (4 * p.kd)
    return np.array([[a, 0, b, c], [a, -b, 0, -c], [a, 0, -b, c], [a, b, 0, -c]])


MINV = spec_inverse(P)


# --- the matrix ----------------------------------------------------------------------------------------
def test_matrix_times_inverse_is_identity(mixer):
    assert mixer.matrix @ mixer.inverse == pytest.approx(np.eye(4), abs=1e-12)
    assert mixer.inverse @ mixer.matrix == pytest.approx(np.eye(4), abs=1e-12)


def test_matrix_is_section_3(mixer, params):
    kp, kd = params.kp, params.kd
    M = np.array([[kp, kp, kp, kp], [0, -kp, 0, kp], [kp, 0, -kp, 0], [kd, -kd, kd, -kd]])
    assert np.array_equal(mixer.matrix, M)


def test_inverse_is_section_3(mixer, params):
    a, b, c = 1 / (4 * params.kp), 1 / (2 * params.kp), 1 / (4 * params.kd)
    assert mixer.inverse == pytest.approx(spec_inverse(params), rel=1e-12, abs=1e-9)
    # the printed numbers
    assert a == pytest.approx(7987.22, abs=5e-3)
    assert b == pytest.approx(15974.4, abs=5e-2)
    assert c == pytest.approx(333333, abs=0.5)


# --- hover and limits (§3) -----------------------------------------------------------------------------
def test_hover(mixer, params):
    res = mixer.speeds(np.array([params.mass * params.g, 0.0, 0.0, 0.0]))
    assert res.omegas == pytest.approx(np.full(4, 225.678), abs=5e-4)
    assert res.omegas == pytest.approx(np.full(4, params.hover_speed), rel=1e-14)
    assert not res.saturated
    U = mixer.inputs(np.full(4, params.hover_speed))
    assert U == pytest.approx([6.3765, 0, 0, 0], abs=5e-5)
    assert params.kp * params.hover_speed**2 == pytest.approx(1.5941, abs=5e-5)   # N per rotor
    assert params.kd * params.hover_speed**2 == pytest.approx(0.0382, abs=5e-5)   # drag torque per rotor, N m
    assert mixer.omega_r(np.full(4, params.hover_speed)) == 0.0


def test_maximum_thrust_and_thrust_to_weight(mixer, params):
    U = mixer.inputs(np.full(4, params.omega_max))
    assert U[0] == pytest.approx(25.51, abs=5e-3)
    assert U[0] / (params.mass * params.g) == pytest.approx(4.0, rel=1e-12)
    assert np.all(mixer.speeds(U * [1.0001, 0, 0, 0]).saturated)


def test_yaw_authority_at_hover(mixer, params):
    """|U4| <= 4 kd Omega_h^2 = 0.1528 N m at hover thrust (rotors 2, 4 or 1, 3 reach zero), psi'' <= 11.75."""
    u4max = 4 * params.kd * params.hover_speed**2
    assert u4max == pytest.approx(0.1528, abs=5e-5)
    assert u4max * params.b3 == pytest.approx(11.75, abs=5e-3)
    mg = params.mass * params.g
    for sign in (1.0, -1.0):
        inside = mixer.speeds(np.array([mg, 0, 0, sign * 0.999 * u4max]))
        outside = mixer.speeds(np.array([mg, 0, 0, sign * 1.001 * u4max]))
        assert not inside.saturated and outside.saturated
        assert inside.applied == pytest.approx([mg, 0, 0, sign * 0.999 * u4max], rel=1e-12, abs=1e-12)


# --- Omega_r and the physical wrench ------------------------------------------------------------------
def test_omega_r_sign_convention_e10(mixer, params):
    assert mixer.omega_r(np.eye(4)) == pytest.approx([-1.0, 1.0, -1.0, 1.0])
    w, d = params.hover_speed, 10.0
    assert mixer.omega_r(np.array([w + d, w - d, w + d, w - d])) == pytest.approx(-40.0, rel=1e-12)
    assert mixer.omega_r(np.array([w, w - d, w, w + d])) == pytest.approx(0.0, abs=1e-12)
    assert mixer.omega_r(np.zeros((2, 3, 4))).shape == (2, 3)


def test_omega_r_matches_the_spin_of_the_rotor_hinges(mixer, params):
    """Omega_r is the net spin of the MJCF rotors: sum of hinge velocities when each spins s_i Omega_i.

    The spin signs are read from the actuator drag gears (gear[5] = -s_i kd), not from the package.
    """
    model = load_model()
    s = np.array([-np.sign(model.actuator(f"rotor{i}").gear[5]) for i in (1, 2, 3, 4)])
    om = np.array([200.0, 230.0, 250.0, 210.0])
    assert mixer.omega_r(om) == pytest.approx(float(s @ om), rel=1e-14)


def physical_wrench(omegas: np.ndarray, params: QuadParams) -> np.ndarray:
    """[Fz, tau_x, tau_y, tau_z] in the body frame from the hubs of the compiled model (§2.2)."""
    model = load_model()
    F = np.zeros(3)
    tau = np.zeros(3)
    for i, om in enumerate(omegas, start=1):
        r = model.site(f"hub{i}").pos
        gear = model.actuator(f"rotor{i}").gear
        thrust = params.kp * om**2 * np.array([0.0, 0.0, 1.0])
        F += thrust
        tau += np.cross(r, thrust) + gear[5] * om**2 * np.array([0.0, 0.0, 1.0])   # gear[5] = -s_i kd
    return np.array([F[2], *tau])


@pytest.mark.parametrize("omegas", [[225.678, 215.678, 225.678, 235.678], [300.0, 100.0, 0.0, 451.0],
                                    [10.0, 20.0, 30.0, 40.0]])
def test_body_wrench_is_the_physical_rotor_wrench(mixer, params, omegas):
    om = np.array(omegas)
    wrench = mixer.body_wrench(om)
    assert wrench == pytest.approx(physical_wrench(om, params), rel=1e-12, abs=1e-15)
    U = mixer.inputs(om)
    assert wrench == pytest.approx([U[0], params.arm * U[1], params.arm * U[2], U[3]], rel=1e-14)


def test_body_wrench_matches_mujoco_actuator_forces(mixer, params):
    """At level attitude MuJoCo's generalised actuator force on the free joint is [F world, tau body]."""
    model = load_model()
    data = mujoco.MjData(model)
    om = np.array([240.0, 215.0, 205.0, 230.0])
    data.ctrl[:] = om**2
    data.act[:] = om**2
    mujoco.mj_forward(model, data)
    f = data.qfrc_actuator[:6]
    assert [f[2], f[3], f[4], f[5]] == pytest.approx(mixer.body_wrench(om), rel=1e-12, abs=1e-15)
    assert f[:2] == pytest.approx([0.0, 0.0], abs=1e-15)


# --- properties ----------------------------------------------------------------------------------------
@SETTINGS
@given(speeds)
def test_round_trip_speeds_of_inputs(omegas):
    mixer = Mixer(P)
    U = mixer.inputs(omegas)
    res = mixer.speeds(U)
    # compare squares (what the matrix acts on): M^-1 M w = w to rounding of the largest entry
    assert res.omegas**2 == pytest.approx(omegas**2, abs=1e-9 * W_MAX)
    assert res.applied == pytest.approx(U, rel=1e-9, abs=1e-12)
    # a rotor may only be flagged when it sits on a limit within rounding
    if res.saturated:
        w = omegas**2
        assert np.any((w < 1e-9 * W_MAX) | (w > W_MAX * (1 - 1e-9)))


def _expected_clip(mixer: Mixer, U: np.ndarray) -> tuple[np.ndarray, bool | None]:
    """Independent C3: clip w* = M^-1 U; the flag is None when w* is within rounding of a bound."""
    w_star = MINV @ U
    w = np.clip(w_star, 0.0, W_MAX)
    eps = 1e-9 * W_MAX
    if np.any(w_star < -eps) or np.any(w_star > W_MAX + eps):
        flag = True
    elif np.all((w_star > eps) & (w_star < W_MAX - eps)):
        flag = False
    else:
        flag = None
    return w, flag


@SETTINGS
@given(wide_U)
def test_clipping_is_finite_and_applied_is_M_of_clipped(U):
    mixer = Mixer(P)
    res = mixer.speeds(U)
    assert np.all(np.isfinite(res.omegas)) and np.all(np.isfinite(res.applied))
    assert np.all(res.omegas >= 0.0) and np.all(res.omegas <= P.omega_max * (1 + 1e-15))
    # the applied U is what the rotors produce ...
    assert res.applied == pytest.approx(mixer.matrix @ res.omegas**2, rel=1e-12, abs=1e-12)
    assert res.applied == pytest.approx(mixer.inputs(res.omegas), rel=1e-12, abs=1e-12)
    # ... and the rotors are the entrywise clip of M^-1 U
    w, flag = _expected_clip(mixer, U)
    assert res.omegas**2 == pytest.approx(w, abs=1e-9 * W_MAX)
    if flag is not None:
        assert bool(res.saturated) == flag
    if flag is False:
        assert res.applied == pytest.approx(U, rel=1e-9, abs=1e-12)


def _blocks(base: np.ndarray, extra: np.ndarray, s: float) -> bool:
    """True when some rotor that ``extra`` moves towards a bound would cross it (within rounding) at scale s.

    Rotors that extra does not move (an exact zero of M^-1) can never limit the scale, whatever their w.
    """
    eps = 1e-9 * W_MAX
    w = base + s * extra
    return bool(np.any((extra < 0) & (w < eps)) or np.any((extra > 0) & (w > W_MAX - eps)))


@SETTINGS
@given(wide_U)
# boundary cases worth pinning: yaw saturating so that one rotor pair sits exactly on zero
@example(np.array([1.0, -1.0, 0.0, -1.0]))
@example(np.array([P.mass * P.g, -0.5, 0.0, -0.3]))
@example(np.array([P.mass * P.g, 0.0, 0.5, 0.3]))
def test_priority_mode_keeps_U1_then_scales_yaw_then_attitude(U):
    mixer = Mixer(P, priority=True)
    res = mixer.speeds(U)
    assert np.all(np.isfinite(res.omegas)) and np.all(res.omegas >= 0.0)
    assert res.applied == pytest.approx(mixer.matrix @ res.omegas**2, rel=1e-12, abs=1e-12)
    u1_max = 4 * P.kp * W_MAX
    if not (1e-9 < U[0] < u1_max * (1 - 1e-9)):
        return   # U1 itself infeasible: only finiteness and consistency are promised
    assert res.applied[0] == pytest.approx(U[0], rel=1e-12)
    # yaw is scaled by alpha in [0, 1], (U2, U3) together by beta in [0, 1]: directions are kept. The applied
    # U carries rounding of ~1e-16 * kp * Omega_max^2 ~ 1e-15 N, so ratios are only taken of sizeable requests.
    if abs(U[3]) > 1e-6:
        alpha = res.applied[3] / U[3]
        assert -1e-9 <= alpha <= 1 + 1e-9
        if alpha < 1 - 1e-6:   # alpha is the largest feasible factor, with the attitude request still at zero
            base = MINV @ np.array([U[0], 0.0, 0.0, 0.0])
            assert _blocks(base, MINV[:, 3] * U[3], alpha + 1e-6)
            assert res.saturated
    j = 1 + int(np.argmax(np.abs(U[1:3])))
    if abs(U[j]) > 1e-6:
        beta = res.applied[j] / U[j]
        assert -1e-9 <= beta <= 1 + 1e-9
        assert res.applied[1:3] == pytest.approx(beta * U[1:3], abs=1e-12)
        if beta < 1 - 1e-6:   # beta is the largest feasible factor on top of the scaled yaw
            base = MINV @ np.array([U[0], 0.0, 0.0, res.applied[3]])
            assert _blocks(base, MINV[:, 1:3] @ U[1:3], beta + 1e-6)
            assert res.saturated
    if not res.saturated:   # nothing scaled and nothing clipped: the request is produced as asked
        assert res.applied == pytest.approx(U, rel=1e-9, abs=1e-12)


def test_priority_mode_yaw_beyond_authority(priority_mixer, params):
    """At hover thrust a yaw request of 2x the authority gives exactly the authority, U1 kept, flagged."""
    mg = params.mass * params.g
    u4max = 4 * params.kd * params.hover_speed**2
    res = priority_mixer.speeds(np.array([mg, 0.0, 0.0, 2 * u4max]))
    assert res.saturated
    assert res.applied == pytest.approx([mg, 0.0, 0.0, u4max], rel=1e-12, abs=1e-12)
    # the plain clipping mode instead loses thrust
    plain = Mixer(params).speeds(np.array([mg, 0.0, 0.0, 2 * u4max]))
    assert plain.saturated and plain.applied[0] > mg * (1 + 1e-3)


def test_priority_mode_attitude_scaled_after_yaw(priority_mixer, params):
    """U1 = mg, roll request 2x what rotors 2/4 can give with yaw 0: beta = 1/2, U1 and U4 kept."""
    mg = params.mass * params.g
    u2max = 2 * params.kp * params.hover_speed**2   # rotor 2 reaches zero: w2 = Omega_h^2 - U2/(2 kp)
    res = priority_mixer.speeds(np.array([mg, 2 * u2max, 0.0, 0.0]))
    assert res.saturated
    assert res.applied == pytest.approx([mg, u2max, 0.0, 0.0], rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("u2", [0.5, -0.5])
@pytest.mark.parametrize("u4_sign", [1.0, -1.0])
def test_priority_mode_keeps_feasible_roll_when_yaw_saturates(priority_mixer, params, u2, u4_sign):
    """Yaw 2x beyond authority at hover thrust puts one rotor pair on zero; the other pair carries roll or
    pitch freely, so a 0.5 N roll (needs +-7987 rad^2/s^2 on rotors 2/4, which sit at 101861 when rotors
    1/3 are at zero) must be applied in full, whatever its sign. When rotors 2/4 are the ones at zero, roll
    is infeasible and beta = 0."""
    mg = params.mass * params.g
    u4max = 4 * params.kd * params.hover_speed**2
    res = priority_mixer.speeds(np.array([mg, u2, 0.0, u4_sign * 2 * u4max]))
    roll_free = u4_sign < 0   # U4 < 0 lowers rotors 1 and 3 (M^-1 column 4: +, -, +, -)
    assert res.applied == pytest.approx([mg, u2 if roll_free else 0.0, 0.0, u4_sign * u4max], abs=1e-12)


def test_feasible_request_is_unchanged_in_both_modes(mixer, priority_mixer, params):
    U = np.array([params.mass * params.g, 0.3, -0.2, 0.05])
    for m in (mixer, priority_mixer):
        res = m.speeds(U)
        assert not res.saturated
        assert res.applied == pytest.approx(U, rel=1e-12, abs=1e-14)


def test_omega_min(params):
    """A lower speed limit clips from below and is flagged."""
    m = Mixer(params, omega_min=100.0)
    res = m.speeds(np.array([params.mass * params.g, 0.0, 0.0, 0.14]))   # rotors 2, 4 would go below 100
    assert res.saturated
    assert res.omegas[[1, 3]] == pytest.approx([100.0, 100.0], rel=1e-14)
    assert math.isclose(res.omegas.min(), 100.0, rel_tol=1e-14)


def test_batch_shapes(mixer, params):
    rng = np.random.default_rng(7)
    U = np.column_stack([rng.uniform(0, 20, 15), rng.normal(0, 2, 15), rng.normal(0, 2, 15),
                         rng.normal(0, 0.1, 15)]).reshape(5, 3, 4)
    res = mixer.speeds(U)
    assert res.omegas.shape == (5, 3, 4) and res.applied.shape == (5, 3, 4) and res.saturated.shape == (5, 3)
    for idx in np.ndindex(5, 3):
        one = mixer.speeds(U[idx])
        assert np.array_equal(one.omegas, res.omegas[idx])
        assert np.array_equal(one.applied, res.applied[idx])
        assert bool(one.saturated) == bool(res.saturated[idx])
    assert mixer.inputs(res.omegas).shape == (5, 3, 4)
    assert mixer.body_wrench(res.omegas).shape == (5, 3, 4)
