"""The plants against MODEL_AND_CONTROL.md §8, closed-form motion and each other.

Oracles: the §8 rows (shared with tests/test_dynamics.py) on MuJoCo's own accelerations, free fall
z0 - g t^2 / 2 (and its exact semi-implicit-Euler discretisation), the 'hover' keyframe, the first-order lag
1 - exp(-t / tau), bit-for-bit determinism, and the analytic plant with error bounds derived below.
"""
from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from test_dynamics import ACC, SECTION8_ROWS, _random_states, body_rate_derivative, check_row

from mjquad import DEFAULT_MODEL
from mjquad.errors import InputError
from mjquad.plant import AnalyticPlant, MujocoPlant, hover_state
from mjquad.vehicle import state as S
from mjquad.vehicle.mixer import Mixer
from mjquad.vehicle.params import QuadParams
from mjquad.verify.crosscheck import rk4_attitude_defect

P = QuadParams.from_mjcf()
W_H = P.hover_speed


@pytest.fixture(scope="module")
def ideal_plant() -> MujocoPlant:
    return MujocoPlant(ideal=True)


def armature_fraction(plant: MujocoPlant) -> float:
    """Relative error of MuJoCo's yaw acceleration caused by the rotor-hinge armature A.

    The hinge equation (Jr + A) q_h'' + Jr psi'' = 0 makes each rotor lag by Jr psi'' / (Jr + A), so the
    airframe sees Izz - 4 Jr^2 / (Jr + A) instead of Izz: psi'' is high by 4 Jr^2 / ((Jr + A) Izz) ~ 1.1e-9.
    """
    A = float(plant.model.dof_armature[plant.model.joint("spin1").dofadr[0]])
    return 4 * P.Jr**2 / ((P.Jr + A) * P.Izz)


def mujoco_accelerations(plant: MujocoPlant) -> dict[str, float]:
    """Free joint qacc = [world linear (3), body angular (3)]; level and with at most one rate, body angular
    acceleration equals the Euler-angle acceleration (W = I, W' eta' = 0)."""
    qa = plant.data.qacc
    return {"ddx": qa[0], "ddy": qa[1], "ddz": qa[2], "ddphi": qa[3], "ddtheta": qa[4], "ddpsi": qa[5]}


# --- §8 on MuJoCo ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("row", SECTION8_ROWS, ids=lambda r: r.name)
def test_section8_row_on_mujoco(ideal_plant, row):
    ideal_plant.reset(row.X, row.omegas)
    ideal_plant.forward()
    acc = mujoco_accelerations(ideal_plant)
    assert set(acc) == set(ACC)
    # the only departure from the rigid-body equations is the armature effect on yaw (~1.1e-9 relative)
    tol = 1e-11 + 2 * armature_fraction(ideal_plant) * max(abs(v) for v in acc.values())
    check_row(row, acc, tol=tol)
    if row.omega_r is not None:   # the hinges spin at s_i Omega_i: their sum is Omega_r
        assert hinge_velocities(ideal_plant).sum() == pytest.approx(row.omega_r, abs=1e-9)


def hinge_velocities(plant: MujocoPlant) -> np.ndarray:
    m = plant.model
    return np.array([plant.data.qvel[m.joint(f"spin{i}").dofadr[0]] for i in (1, 2, 3, 4)])


def test_armature_effect_is_the_only_yaw_departure(ideal_plant):
    """Pin the explanation used as tolerance above: MuJoCo's psi'' / closed form - 1 = 4 Jr^2/((Jr+A) Izz)."""
    row = next(r for r in SECTION8_ROWS if r.name == "yaw_d")
    ideal_plant.reset(row.X, row.omegas)
    ideal_plant.forward()
    closed = row.expected["ddpsi"][1]
    assert ideal_plant.data.qacc[5] / closed - 1 == pytest.approx(armature_fraction(ideal_plant), rel=1e-3)


def test_gyroscopic_torque_comes_from_the_spinning_rotors():
    """§2.5.4: with gyro=False the rotors stand still and the +0.32 rad/s^2 of the 'gyro' row disappears."""
    row = next(r for r in SECTION8_ROWS if r.name == "gyro")
    plant = MujocoPlant(ideal=True, gyro=False)
    plant.reset(row.X, row.omegas)
    plant.forward()
    assert np.all(hinge_velocities(plant) == 0.0)
    assert plant.data.qacc[3] == pytest.approx(0.0, abs=1e-12)
    assert plant.data.qacc[5] == pytest.approx(row.expected["ddpsi"][1], rel=1e-8)


def test_mujoco_is_the_rigid_body_at_general_states(ideal_plant):
    """Body angular acceleration at random tilted, rotating states equals J^-1(tau - w x J w - w x h)."""
    X, omegas = _random_states(30, seed=11)
    for k in range(len(X)):
        ideal_plant.reset(X[k], omegas[k])
        ideal_plant.forward()
        W = S.euler_rate_matrix(X[k, S.PHI], X[k, S.THETA])
        ref = body_rate_derivative(W @ X[k, [S.DPHI, S.DTHETA, S.DPSI]], omegas[k], P)
        assert ideal_plant.data.qacc[3:6] == pytest.approx(ref, abs=1e-8 * (1 + np.abs(ref).max()))


def test_reset_sets_the_state(ideal_plant):
    X, omegas = _random_states(20, seed=12)
    for k in range(len(X)):
        ideal_plant.reset(X[k], omegas[k])
        assert ideal_plant.state == pytest.approx(X[k], abs=1e-12)
        assert ideal_plant.rotor_speeds == pytest.approx(omegas[k], rel=1e-14)
        assert hinge_velocities(ideal_plant) == pytest.approx(np.array([-1, 1, -1, 1]) * omegas[k], rel=1e-14)
        assert ideal_plant.time == 0.0


# --- free fall and hover -----------------------------------------------------------------------------------
def test_free_fall_default_integrator():
    """Rotors off for 0.5 s. MuJoCo's implicitfast is semi-implicit Euler for this motion: v_k = -g k h,
    z_k = z0 - g h^2 k (k + 1) / 2 = z0 - g t^2 / 2 - g h t / 2. So z is within g h t / 2 = 2.45 mm of
    ½ g t², and equals the discrete formula to rounding."""
    plant = MujocoPlant(ideal=True)
    z0, n = 1.0, 500
    plant.reset(hover_state(z0), np.zeros(4))
    plant.step(np.zeros(4), n=n)
    h = plant.timestep
    t = n * h
    assert plant.time == pytest.approx(0.5, abs=1e-12)
    X = plant.state
    assert X[S.Z] == pytest.approx(z0 - P.g * h**2 * n * (n + 1) / 2, abs=1e-12)
    assert abs(X[S.Z] - (z0 - 0.5 * P.g * t**2)) <= P.g * h * t / 2 + 1e-12
    assert X[S.DZ] == pytest.approx(-P.g * t, abs=1e-12)
    assert np.delete(X, [S.Z, S.DZ]) == pytest.approx(np.zeros(10), abs=1e-12)


def test_free_fall_rk4_is_exact():
    """RK4 integrates a quadratic exactly: z(0.5 s) = z0 - g t^2 / 2 to rounding."""
    plant = MujocoPlant(ideal=True, integrator="rk4")
    plant.reset(hover_state(1.0), np.zeros(4))
    plant.step(np.zeros(4), n=500)
    assert plant.state[S.Z] == pytest.approx(1.0 - 0.5 * P.g * 0.5**2, abs=1e-12)
    assert plant.state[S.DZ] == pytest.approx(-P.g * 0.5, abs=1e-12)


def test_reset_default_is_the_hover_keyframe():
    plant = MujocoPlant()
    plant.reset()
    m, d = plant.model, plant.data
    got = [d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.ctrl.copy()]
    mujoco.mj_resetDataKeyframe(m, d, m.key("hover").id)
    want = [d.qpos, d.qvel, d.act, d.ctrl]
    for g_, w_ in zip(got, want):
        assert g_ == pytest.approx(w_, rel=1e-15, abs=0)
    assert hover_state() == pytest.approx(np.r_[0, 0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 0])


def test_hover_keyframe_holds_altitude_for_5_s():
    plant = MujocoPlant()
    m, d = plant.model, plant.data
    mujoco.mj_resetDataKeyframe(m, d, m.key("hover").id)
    mujoco.mj_forward(m, d)
    worst = np.zeros(12)
    for _ in range(50):
        plant.step(np.full(4, W_H), n=100)
        worst = np.maximum(worst, np.abs(plant.state - hover_state(1.0)))
    assert plant.time == pytest.approx(5.0, abs=1e-9)
    assert worst.max() < 1e-9, worst   # m, rad, m/s, rad/s
    assert plant.rotor_speeds == pytest.approx(np.full(4, W_H), rel=1e-14)


# --- determinism and batches ---------------------------------------------------------------------------------
def _commands(seed: int, n: int, shape: tuple[int, ...] = (4,), scale: float = 0.05) -> np.ndarray:
    """n commands (n, *shape) of rotor speeds, rad/s: hover speed with relative Gaussian perturbations."""
    rng = np.random.default_rng(seed)
    return W_H * (1 + scale * rng.normal(size=(n,) + shape))


@pytest.mark.parametrize("make", [lambda: MujocoPlant(), lambda: MujocoPlant(ideal=True),
                                  lambda: AnalyticPlant()], ids=["mujoco", "mujoco_ideal", "analytic"])
def test_same_inputs_give_bit_identical_states(make):
    runs = []
    for _ in range(2):
        plant = make()
        X0 = hover_state()
        X0[[S.PHI, S.DTHETA]] = 0.1, -0.3
        plant.reset(X0)
        states = []
        for c in _commands(21, 100):
            plant.step(c, n=3)
            states.append(np.concatenate([plant.state, plant.rotor_speeds]))
        runs.append(np.array(states))
    assert np.array_equal(runs[0], runs[1])
    assert np.abs(runs[0][-1, :12] - runs[0][0, :12]).max() > 1e-3   # something happened


@pytest.mark.parametrize("kind", ["mujoco", "analytic"])
@pytest.mark.parametrize("ideal", [False, True])
def test_batch_equals_single_plants(kind, ideal):
    """Three vehicles in one model (or one batched analytic plant) evolve as three separate plants.

    Measured: identical bit for bit (the vehicles share no dynamics, and MuJoCo's per-vehicle arithmetic is
    the same); asserted to 1e-12 so that a harmless reordering of floating-point sums would not fail.
    """
    make = (lambda n: MujocoPlant(ideal=ideal, n_vehicles=n)) if kind == "mujoco" else \
        (lambda n: AnalyticPlant(ideal=ideal, n_vehicles=n))
    rng = np.random.default_rng(5)
    X0 = np.tile(hover_state(), (3, 1))
    X0[:, [S.PHI, S.THETA, S.PSI]] = rng.normal(0, 0.2, (3, 3))
    X0[:, [S.DPHI, S.DTHETA, S.DPSI]] = rng.normal(0, 0.5, (3, 3))
    batch = make(3)
    singles = [make(1) for _ in range(3)]
    batch.reset(X0)
    for i, s in enumerate(singles):
        s.reset(X0[i])
    for c in _commands(6, 100, (3, 4)):
        batch.step(c, n=2)
        for i, s in enumerate(singles):
            s.step(c[i], n=2)
    assert batch.state.shape == (3, 12) and batch.rotor_speeds.shape == (3, 4)
    assert batch.state == pytest.approx(np.array([s.state for s in singles]), abs=1e-12)
    assert batch.rotor_speeds == pytest.approx(np.array([s.rotor_speeds for s in singles]), abs=1e-12)
    assert batch.time == pytest.approx(singles[0].time, abs=0)


# --- motor lag ---------------------------------------------------------------------------------------------
LAG_PLANTS = {
    "mujoco": lambda: MujocoPlant(),
    "analytic": lambda: AnalyticPlant(),
}


def _worst_lag_error(plant) -> float:
    """Largest relative error of Omega^2 against c + (Omega_0^2 - c) exp(-t / tau) over 100 single steps."""
    plant.reset(hover_state(), np.full(4, W_H))
    cmd = np.array([1.2, 0.9, 1.1, 1.0]) * W_H
    c = cmd**2
    worst = 0.0
    for k in range(1, 101):
        plant.step(cmd)
        expected = c + (W_H**2 - c) * math.exp(-k * plant.timestep / P.motor_tau)
        worst = max(worst, float(np.abs(plant.rotor_speeds**2 - expected).max() / c.max()))
    return worst


@pytest.mark.parametrize("kind", sorted(LAG_PLANTS))
def test_motor_lag_is_first_order_exact(kind):
    """After a step in the command, Omega^2(t) = c + (Omega_0^2 - c) exp(-t / tau) at every physics step."""
    worst = _worst_lag_error(LAG_PLANTS[kind]())
    assert worst < 1e-12, f"largest relative error of Omega^2 over 100 steps: {worst:.3g}"


def test_motor_lag_under_mujoco_rk4_is_close_to_first_order():
    """MuJoCo 3.17.0's and 4.0.1's RK4 advances a filterexact activation with the RK4-weighted rate passed through the
    exact filter factor again, an effective tau of ~20.5 ms instead of 20 ms at 1 ms steps (a first-order
    error in the step; see the plant docstring). The default integrator is exact (test above); under RK4 the
    lag stays within 0.5 % of Omega^2 of the exact law over 100 steps (measured 2.9e-3)."""
    worst = _worst_lag_error(MujocoPlant(integrator="rk4"))
    assert worst < 5e-3, f"largest relative error of Omega^2 over 100 steps: {worst:.3g}"


def test_thrust_follows_the_lagged_speed():
    """z'' after k steps is 4 kp Omega_k^2 / m - g with the lagged Omega_k^2, not the commanded one."""
    plant = MujocoPlant()
    plant.reset(hover_state(), np.full(4, W_H))
    cmd = 1.2 * W_H
    plant.step(np.full(4, cmd), n=10)
    plant.forward()
    w2 = cmd**2 + (W_H**2 - cmd**2) * math.exp(-10 * plant.timestep / P.motor_tau)
    assert plant.data.qacc[2] == pytest.approx(4 * P.kp * w2 / P.mass - P.g, rel=1e-9)


@pytest.mark.parametrize("kind", ["mujoco", "analytic"])
def test_ideal_rotors_take_the_command_at_once(kind):
    plant = MujocoPlant(ideal=True) if kind == "mujoco" else AnalyticPlant(ideal=True)
    cmd = np.array([1.2, 0.9, 1.1, 1.0]) * W_H
    plant.step(cmd)
    assert plant.rotor_speeds == pytest.approx(cmd, rel=1e-14)
    # and the first step already uses it: dz = h (kp sum Omega^2 / m - g), exact for a level vehicle
    assert plant.state[S.DZ] == pytest.approx(plant.timestep * (P.kp * np.sum(cmd**2) / P.mass - P.g), rel=1e-9)


@pytest.mark.parametrize("kind", ["mujoco", "analytic"])
def test_commands_are_clipped_to_the_speed_limit(kind):
    plant = MujocoPlant(ideal=True) if kind == "mujoco" else AnalyticPlant(ideal=True)
    plant.step(np.array([2.0, 0.5, 1.0, 3.0]) * P.omega_max)
    assert plant.rotor_speeds == pytest.approx(np.array([1.0, 0.5, 1.0, 1.0]) * P.omega_max, rel=1e-14)


@pytest.mark.parametrize("kind", ["mujoco", "analytic"])
def test_bad_shapes_raise_input_error(kind):
    plant = MujocoPlant() if kind == "mujoco" else AnalyticPlant()
    with pytest.raises(InputError, match=r"\(4,\)"):
        plant.step(np.zeros(3))
    with pytest.raises(InputError, match=r"\(12,\)"):
        plant.reset(np.zeros(11))


STEPPERS = {"analytic": lambda: AnalyticPlant(), "mujoco_ideal": lambda: MujocoPlant(ideal=True),
            "mujoco": lambda: MujocoPlant()}


@pytest.mark.parametrize("n", [2, 10])
@pytest.mark.parametrize("kind", sorted(STEPPERS))
def test_step_n_equals_n_single_steps(kind, n):
    """step(omegas, n) holds the command for n physics steps: the same as n calls of step(omegas, 1).

    Case: level, q = theta' = 1 rad/s, rotors at hover speed, command (w+10, w-10, w+10, w-10), so Omega_r
    moves from 0 towards -40 rad/s through the motor lag and the gyroscopic term -a2 q Omega_r builds up.
    The MJCF says the rotor hinges carry the actual (lagged) speed before every physics step.
    """
    X0 = hover_state()
    X0[S.DTHETA] = 1.0
    cmd = W_H + 10.0 * np.array([1.0, -1.0, 1.0, -1.0])
    plant = STEPPERS[kind]()
    plant.reset(X0)
    plant.step(cmd, n=n)
    held = plant.state
    plant.reset(X0)
    for _ in range(n):
        plant.step(cmd)
    # each call re-sets the hinges, which drift by ~1e-11 rad/s per step (armature): rounding, nothing more
    assert held == pytest.approx(plant.state, abs=1e-12), \
        f"phi' after step(cmd, n={n}): {held[S.DPHI]:.6g} rad/s, after {n} x step(cmd): {plant.state[S.DPHI]:.6g}"


# --- analytic plant vs MuJoCo ---------------------------------------------------------------------------------
def _fly(plant, cmds: np.ndarray, hold: int, *, accelerations: list | None = None) -> np.ndarray:
    """Hover start, each command held for `hold` physics steps; states after each hold, (len(cmds), 12).

    accelerations: if given (AnalyticPlant only), receives rows 1, 3, ..., 11 of dX/dt after each hold.
    """
    plant.reset()
    out = []
    for c in cmds:
        plant.step(c, n=hold)
        out.append(plant.state)
        if accelerations is not None:
            accelerations.append(plant.derivative()[1::2])
    return np.array(out)


#: 1 s of 2 % random rotor-speed perturbations, one per 2 ms (the default 500 Hz control rate)
SMALL_MANOEUVRE = _commands(0, 500, scale=0.02)
PERIOD = 0.002


def _half_step_model(tmp_path: Path) -> Path:
    p = tmp_path / "half_step.xml"
    text = DEFAULT_MODEL.read_text()
    assert text.count('timestep="0.001"') == 1
    p.write_text(text.replace('timestep="0.001"', 'timestep="0.0005"'))
    return p


@pytest.mark.parametrize("ideal", [True, False])
def test_analytic_vs_mujoco_default_integrator(tmp_path, ideal):
    """SMALL_MANOEUVRE on both plants (rates reach ~0.3 rad/s, tilt ~0.1 rad, 1 s).

    implicitfast is first order: for a motion with accelerations bounded by a_max it is off the exact
    solution by at most about h t a_max / 2 (as in free fall), a_max taken from the analytic run; and
    halving h must halve the discrepancy (measured: 1.9e-4 -> 9.5e-5, ratio 2.00).
    """
    dev = {}
    for h in (1e-3, 5e-4):
        hold = round(PERIOD / h)
        mj = MujocoPlant(None if h == 1e-3 else _half_step_model(tmp_path), ideal=ideal)
        an = AnalyticPlant(ideal=ideal, timestep=h)
        assert mj.timestep == pytest.approx(h)
        acc: list = []
        Xa = _fly(an, SMALL_MANOEUVRE, hold, accelerations=acc)
        dev[h] = np.abs(Xa - _fly(mj, SMALL_MANOEUVRE, hold)).max()
        if h == 1e-3:
            assert np.abs(Xa).max(axis=0)[[S.DPHI, S.DTHETA]].min() > 0.1   # a real manoeuvre
            a_max = np.abs(np.array(acc)).max()
            assert dev[h] <= h * 1.0 * a_max / 2, (dev[h], a_max)
    assert 1.7 < dev[1e-3] / dev[5e-4] < 2.3, dev


def test_analytic_vs_mujoco_rk4_ideal():
    """Same RK4, same zero-order hold, same equations: they agree to the armature effect (~1e-9 relative of
    accelerations below 10 rad/s^2 over 1 s, i.e. ~1e-8) and rounding; measured ~5e-11 on MuJoCo 4.0.1. On
    MuJoCo 3 its RK4 also drops a Magnus term of the attitude (crosscheck.rk4_attitude_defect)."""
    Xa = _fly(AnalyticPlant(ideal=True), SMALL_MANOEUVRE, 2)
    Xm = _fly(MujocoPlant(ideal=True, integrator="rk4"), SMALL_MANOEUVRE, 2)
    defect = rk4_attitude_defect(Xa, PERIOD, 1e-3)
    assert np.abs(Xa - Xm).max() < 1e-8 + defect, defect


def test_omega_r_in_mujoco_matches_mixer(ideal_plant):
    om = np.array([240.0, 215.0, 205.0, 230.0])
    ideal_plant.reset(hover_state(), om)
    assert hinge_velocities(ideal_plant).sum() == pytest.approx(float(Mixer(P).omega_r(om)), rel=1e-14)


@pytest.mark.parametrize("make", [lambda: MujocoPlant(ideal=True), lambda: AnalyticPlant(ideal=True)])
def test_negative_speed_commands_give_no_thrust(make):
    """Rotors cannot reverse: a negative command is a stopped rotor, not a positive thrust."""
    plant = make()
    plant.reset(hover_state())
    plant.step(np.full(4, -100.0), n=10)
    np.testing.assert_array_equal(plant.rotor_speeds, 0.0)
    assert plant.state[7] == pytest.approx(-P.g * 10 * plant.timestep, rel=1e-6)


# --- the plant contract kept whole (open-lab issue) -----------------------------------------------------
def test_both_plants_implement_the_whole_protocol():
    from mjquad.plant import Plant
    for plant in (MujocoPlant(), AnalyticPlant()):
        assert isinstance(plant, Plant)
        for member in ("reset", "step", "read_state", "read_rotor_speeds", "park", "apply_force"):
            assert callable(getattr(plant, member)), (type(plant).__name__, member)


@pytest.mark.parametrize("force", [(0.0, 0.0, 3.0), (1.5, -0.5, 0.0), (0.3, 0.2, -0.4)])
def test_an_external_force_accelerates_both_plants_alike(force):
    """F / m added to the translational acceleration, on MuJoCo (xfrc_applied at the COM) and on the
    analytic plant; n = 100 steps of h at hover (the rotors hold hover): RK4 integrates the constant
    acceleration exactly, a (n h)^2 / 2; MuJoCo's semi-implicit Euler (velocity first) gives a h^2 n (n+1) / 2."""
    mj, an = MujocoPlant(ideal=True), AnalyticPlant(ideal=True)
    w = np.full(4, mj.params.hover_speed)
    out = []
    for plant in (mj, an):
        plant.reset(hover_state())
        plant.apply_force(np.array(force))
        plant.step(w, 100)
        out.append(plant.state[[S.X, S.Y, S.Z]] - hover_state()[[S.X, S.Y, S.Z]])
    a, h, n = np.array(force) / mj.params.mass, mj.timestep, 100
    np.testing.assert_allclose(out[0], a * h * h * n * (n + 1) / 2, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(out[1], a * (n * h) ** 2 / 2, rtol=1e-9, atol=1e-12)
    an.reset(hover_state())                       # reset clears the force
    an.step(w, 100)
    np.testing.assert_allclose(an.state, hover_state(), atol=1e-12)


def test_a_free_joint_with_another_name_is_found_by_type(tmp_path):
    text = DEFAULT_MODEL.read_text()
    assert 'name="root"' in text
    path = tmp_path / "renamed.xml"
    path.write_text(text.replace('name="root"', 'name="base_free"'))
    plant = MujocoPlant(path)
    np.testing.assert_allclose(plant.state, hover_state(), atol=1e-12)


def test_a_foreign_mjcf_is_an_input_error_with_exit_2(tmp_path):
    """A model without a free-floating vehicle: one line, exit 2 (not a KeyError traceback)."""
    import re
    import subprocess
    import sys
    text = DEFAULT_MODEL.read_text()
    path = tmp_path / "foreign.xml"
    path.write_text(re.sub(r"<keyframe>.*</keyframe>", "", text.replace('<freejoint name="root"/>', ""),
                           flags=re.DOTALL))
    with pytest.raises(InputError):
        MujocoPlant(path)
    proc = subprocess.run([sys.executable, str(DEFAULT_MODEL.parent.parent / "scripts" / "fly.py"), "--model",
                           str(path), "--no-video", "--out", str(tmp_path / "o")], capture_output=True, text=True,
                          timeout=120, check=False)
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert not (tmp_path / "o").exists()


def test_the_empty_collision_and_constraint_stages_are_skipped_with_the_same_flights(tmp_path):
    """Nothing of the default vehicle collides and nothing constrains it: the plant switches both stages off,
    and a flight (gusts included, a batch of 3) is the same bit for bit with them switched back on. A model in
    which two geoms can touch keeps its contacts; one with a limited joint keeps its constraints."""
    from mjquad.controllers import BacksteppingController
    from mjquad.plant.perturbations import Disturbance, Gusts
    from mjquad.references import get_scenario
    from mjquad.sim import simulate
    off = int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    logs = []
    for skip in (True, False):
        p = MujocoPlant(n_vehicles=3)
        assert p.model.opt.disableflags & off == off
        if not skip:
            p.model.opt.disableflags &= ~off
        logs.append((simulate(p, BacksteppingController(p.params), get_scenario("helix"), duration=1.0,
                              disturbance=Disturbance(gusts=Gusts(), seed=1)), p.data.qpos.copy()))
    (a, qa), (b, qb) = logs
    assert np.array_equal(qa, qb) and np.array_equal(a.state, b.state) and np.array_equal(a.omegas, b.omegas)
    spec = mujoco.MjSpec.from_file(str(DEFAULT_MODEL))
    spec.geom("floor").contype = 1
    spec.geom("hull").conaffinity = 1
    (tmp_path / "touch.xml").write_text(spec.to_xml())
    assert MujocoPlant(tmp_path / "touch.xml").model.opt.disableflags & off == 0
    spec = mujoco.MjSpec.from_file(str(DEFAULT_MODEL))
    spec.joint("spin1").range = [-1e9, 1e9]
    spec.joint("spin1").limited = mujoco.mjtLimited.mjLIMITED_TRUE
    (tmp_path / "limited.xml").write_text(spec.to_xml())
    flags = MujocoPlant(tmp_path / "limited.xml").model.opt.disableflags
    assert flags & off == int(mujoco.mjtDisableBit.mjDSBL_CONTACT)


def test_the_contact_test_is_the_pairwise_one_without_its_table():
    """_bits_meet (O(32 n)) says what the n x n table of contype[i] & conaffinity[j], i != j, says, over random
    bit patterns, including a geom meeting only itself (which collides with nothing)."""
    from mjquad.plant.mujoco import _bits_meet
    rng = np.random.default_rng(0)
    for _ in range(2000):
        n = int(rng.integers(1, 8))
        ct = rng.integers(0, 1 << 31, n) * (rng.random(n) < 0.3) >> rng.integers(0, 31, n)
        ca = rng.integers(0, 1 << 31, n) * (rng.random(n) < 0.3) >> rng.integers(0, 31, n)
        meet = (ct[:, None] & ca[None, :]) != 0
        np.fill_diagonal(meet, False)
        assert _bits_meet(ct, ca) == bool(meet.any()), (ct, ca)
    assert not _bits_meet(np.array([1, 0]), np.array([1, 0]))     # geom 0 meets only itself
    assert _bits_meet(np.array([1, 0]), np.array([0, 1]))
