"""Airframe-generic vehicles: each airframe in tests/airframes/ against hand-computed numbers.

Oracles, worked by hand from the XML text: the mass, the centre of mass, the inertia tensor about it, the
allocation matrix [T, tau_x, tau_y, tau_z] = A w (column i = [k_i, y_i k_i, -x_i k_i, c_i] for a thrust
k_i w_i along z_b at (x_i, y_i) from the COM and a yaw moment c_i w_i), and the hover commands A^-1 [m g 0 0 0].
(a) assets/quadrotor.xml; (b) an X frame with thrust motors, no rotor bodies, COM 5 cm above the body origin,
Ixz != 0, unequal arms; (c) a Crazyflie-class vehicle; (d) a rank-deficient layout, refused.
"""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjquad import DEFAULT_MODEL, simulate
from mjquad.errors import InputError, ModelError
from mjquad.factory import default_control_rate, make_controller
from mjquad.plant import AnalyticPlant, MujocoPlant
from mjquad.plant.base import hover_state
from mjquad.references.scenarios import SCENARIOS
from mjquad.sim.metrics import flight_metrics
from mjquad.vehicle import state as S
from mjquad.vehicle.mixer import Mixer
from mjquad.vehicle.params import QuadParams
from mjquad.verify.crosscheck import rk4_attitude_defect

HERE = Path(__file__).parent / "airframes"
XFRAME, CRAZYFLIE = HERE / "xframe.xml", HERE / "crazyflie.xml"
ROOT = DEFAULT_MODEL.parent.parent
G = 9.81


def ga_gains():
    import json
    return json.loads((ROOT / "assets" / "gains" / "ga.json").read_text())["k"]


# --- (a) the default vehicle ----------------------------------------------------------------------------
def test_a_default_vehicle_hand_numbers():
    p = QuadParams.from_mjcf()
    kp, kd, l = 3.13e-5, 7.5e-7, 0.23  # noqa: E741
    assert p.mass == pytest.approx(0.65, rel=1e-14) and p.actuator == "speed" and p.omega_unit == "rad/s"
    assert p.com_offset == (0.0, 0.0, 0.0) and p.products == (0.0, 0.0, 0.0)
    np.testing.assert_allclose(p.inertia, np.diag([7.5e-3, 7.5e-3, 1.3e-2]), rtol=1e-12)
    A = np.array([[kp, kp, kp, kp], [0, -l * kp, 0, l * kp], [l * kp, 0, -l * kp, 0], [kd, -kd, kd, -kd]])
    np.testing.assert_allclose(Mixer(p).allocation, A, rtol=1e-14, atol=0)
    np.testing.assert_allclose(p.hover_commands, np.full(4, 0.65 * G / (4 * kp)), rtol=1e-14)


# --- (b) X frame, thrust motors, COM offset, Ixz, unequal arms --------------------------------------------
T_REAR = G / (2 + 2 * 0.10 / 0.12)      # pitch balance 2 T_f 0.12 = 2 T_r 0.10 and 2 T_f + 2 T_r = m g
T_FRONT = T_REAR * 0.10 / 0.12


def test_b_xframe_hand_numbers():
    p = QuadParams.from_mjcf(XFRAME)
    assert p.actuator == "thrust" and p.omega_unit == "sqrt(N)" and p.Jr == 0.0 and p.motor_tau == 0.0
    assert p.mass == pytest.approx(1.0, rel=1e-14)
    np.testing.assert_allclose(p.com_offset, (0, 0, 0.05), atol=1e-15)
    np.testing.assert_allclose(p.inertia, [[0.010, 0, 0.001], [0, 0.012, 0], [0.001, 0, 0.020]], rtol=1e-12,
                               atol=1e-15)
    c = 0.0201
    A = np.array([[1, 1, 1, 1], [-0.15, -0.15, 0.15, 0.15], [-0.12, 0.10, 0.10, -0.12], [-c, c, -c, c]])
    np.testing.assert_allclose(Mixer(p).allocation, A, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(p.hover_commands, [T_FRONT, T_REAR, T_REAR, T_FRONT], rtol=1e-12)
    assert p.omega_max == pytest.approx(np.sqrt(6.0), rel=1e-14)
    assert p.arm == pytest.approx((np.hypot(0.12, 0.15) + np.hypot(0.10, 0.15)) / 2, rel=1e-14)


def test_b_plant_state_is_the_centre_of_mass_and_hovers():
    plant = MujocoPlant(XFRAME)
    assert not plant.rotor_bodies
    np.testing.assert_allclose(plant.state, hover_state(), atol=1e-12)
    assert plant.data.qpos[2] == pytest.approx(0.95, abs=1e-12)   # the body origin, 5 cm below the COM
    np.testing.assert_allclose(plant.data.ctrl, [T_FRONT, T_REAR, T_REAR, T_FRONT], rtol=1e-12)
    plant.step(plant.params.hover_speeds, 200)
    np.testing.assert_allclose(plant.state, hover_state(), atol=1e-9)


def test_b_mujoco_matches_the_exact_model_with_full_inertia_and_com_offset():
    """A tilted, rotating start under uneven thrusts: MuJoCo and the exact analytic model (full tensor, COM
    state) agree to rounding when both integrate with RK4 (MuJoCo's implicitfast differs by ~2e-3 here, its
    own integration error); the same model without the product of inertia does not (so the check can fail)."""
    mj = MujocoPlant(XFRAME, integrator="rk4")
    X0 = hover_state()
    X0[[S.PHI, S.DPHI, S.THETA, S.DTHETA, S.DPSI, S.DX]] = [0.2, 1.0, -0.1, -0.5, 0.8, 0.3]
    om = np.sqrt([2.0, 2.9, 2.4, 2.6])
    outs, path = [], []
    for params in (mj.params, mj.params.replace(products=(0.0, 0.0, 0.0))):
        an = AnalyticPlant(params, timestep=mj.timestep, ideal=True)
        an.reset(X0, om)
        states = [an.state]
        for _ in range(100):
            an.step(om, 1)
            states.append(an.state)
        outs.append(an.state)
        path.append(np.array(states))
    mj.reset(X0, om)
    mj.step(om, 100)
    err = np.abs(mj.state - outs[0]).max()
    # MuJoCo 3's RK4 is second order in the attitude (tests/test_mujoco_release.py): its bound, 0 on MuJoCo 4
    defect = rk4_attitude_defect(path[0], mj.timestep, mj.timestep)
    assert err < 1e-9 + defect, (err, defect)
    assert np.abs(mj.state - outs[1]).max() > 1e-3


def _helix_rms(path: Path) -> tuple[float, float]:
    plant = MujocoPlant(path)
    ctrl = make_controller("backstepping", plant.params, gains=ga_gains())
    rate = default_control_rate(plant, False)
    log = simulate(plant, ctrl, SCENARIOS["helix"](), control_rate=rate)
    assert log.status == "ok", log.reason
    assert log.meta["omega_unit"] == "sqrt(N)" and log.meta["actuator"] == "thrust"
    return flight_metrics(log, hover_speed=plant.params.hover_speed)["position_rms_m"], rate


@pytest.mark.parametrize("path,rate", [(XFRAME, 500.0), (CRAZYFLIE, 500.0)])
def test_b_c_fly_the_helix_with_the_shipped_gains(path, rate):
    rms, used = _helix_rms(path)
    assert used == rate
    assert rms < 0.05


# --- (c) Crazyflie class ----------------------------------------------------------------------------------
def test_c_crazyflie_hand_numbers():
    p = QuadParams.from_mjcf(CRAZYFLIE)
    assert p.actuator == "thrust" and p.Jr == 0.0 and p.motor_tau == pytest.approx(0.01)
    assert p.mass == pytest.approx(0.027, rel=1e-14) and p.com_offset == (0.0, 0.0, 0.0)
    np.testing.assert_allclose(p.inertia, np.diag([2.4e-5, 2.4e-5, 3.4e-5]), rtol=1e-12)
    a, c = 0.0325, 0.006
    A = np.array([[1, 1, 1, 1], [-a, -a, a, a], [-a, a, a, -a], [-c, c, -c, c]])
    np.testing.assert_allclose(Mixer(p).allocation, A, rtol=1e-12, atol=1e-15)
    assert p.arm == pytest.approx(np.hypot(a, a), rel=1e-14) and p.arm == pytest.approx(0.046, abs=1e-4)
    np.testing.assert_allclose(p.hover_commands, np.full(4, 0.027 * G / 4), rtol=1e-12)
    assert MujocoPlant(CRAZYFLIE).timestep == 0.0005


@pytest.mark.parametrize("path,words", [(CRAZYFLIE, "thrust in N"), (HERE / "cf2_menagerie_style.xml", "body wrench")])
def test_rotor_speed_commands_are_refused_for_thrust_motors(path, words):
    """Only Omega^2 actuators take rotor speeds: thrust motors and a body wrench (its class named, and the
    Command(wrench=...) it takes) are refused with the reason."""
    from mjquad import Command

    class Raw:
        name = "raw"

        def reset(self, n_vehicles, *, dt):
            pass

        def compute(self, t, X, ref):
            return Command(rotor_speeds=np.full((1, 4), 0.3))

    with pytest.raises(InputError, match=words) as info:
        simulate(MujocoPlant(path), Raw(), SCENARIOS["hover"](), duration=0.1)
    assert "command a body wrench" in str(info.value)


def test_control_rate_that_does_not_divide_the_model_rate_is_refused():
    plant = MujocoPlant(XFRAME)   # 500 Hz physics
    ctrl = make_controller("backstepping", plant.params)
    with pytest.raises(InputError, match="500 Hz"):
        simulate(plant, ctrl, SCENARIOS["hover"](), duration=0.1, control_rate=300.0)


@pytest.mark.parametrize("path", [XFRAME, CRAZYFLIE])
def test_b_c_small_ga_run(tmp_path, path):
    out = tmp_path / "g.json"
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "tune.py"), "--model", str(path), "--population",
                           "8", "--generations", "2", "--plant", "mujoco", "--workers", "1", "--no-progress",
                           "--out", str(out)], capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    import json
    k = json.loads(out.read_text())["k"]
    assert len(k) == 8 and all(np.isfinite(k))


def test_fly_script_flies_a_thrust_motor_model(tmp_path):
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "fly.py"), "--model", str(XFRAME), "--tuner", "ga",
                           "--no-video", "--out", str(tmp_path / "o")], capture_output=True, text=True,
                          timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    rms = float(re.search(r"position RMS ([0-9.]+) m", proc.stdout).group(1))
    assert rms < 0.05


# --- (d) rank-deficient layout ------------------------------------------------------------------------------
def _adjacent_alike(tmp_path: Path) -> Path:
    text = XFRAME.read_text()
    # rotors 1, 2 (the right side) spin alike, and 3, 4 (the left side): yaw moves with roll
    text = text.replace('gear="0 0 1 0 0 0.0201" site="thrust2"', 'gear="0 0 1 0 0 -0.0201" site="thrust2"')
    text = text.replace('gear="0 0 1 0 0 -0.0201" site="thrust3"', 'gear="0 0 1 0 0 0.0201" site="thrust3"')
    path = tmp_path / "adjacent.xml"
    path.write_text(text)
    return path


def test_d_rank_deficient_layout_is_refused_naming_the_axes(tmp_path):
    path = _adjacent_alike(tmp_path)
    with pytest.raises(ModelError) as info:
        QuadParams.from_mjcf(path)
    msg = str(info.value)
    assert "rank-deficient" in msg and "roll torque" in msg and "yaw torque" in msg and "independently" in msg
    assert "pitch torque" not in msg.split("cannot be commanded")[0]
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "fly.py"), "--model", str(path), "--no-video",
                           "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("edit,words", [
    (lambda t: t.replace("<freejoint/>", ""), ("free-floating body",)),
    (lambda t: re.sub(r'\s*<motor[^>]*site="thrust4"/>', "", t), ("3 thrust actuators",)),
    (lambda t: t.replace('<site name="thrust4" pos="0.12 0.15 0"/>',
                         '<site name="thrust4" pos="0.12 0.15 0"/><site name="thrust5" pos="0 0.2 0"/>')
     .replace("</actuator>", '<motor ctrlrange="0 6" gear="0 0 1 0 0 0.0201" site="thrust5"/></actuator>'),
     ("5 thrust actuators",)),
    (lambda t: t.replace('<site name="thrust1" pos="0.12 -0.15 0"/>',
                         '<site name="thrust1" pos="0.12 -0.15 0" euler="0 0.3 0"/>'), ("z axis",)),
])
def test_structural_errors_are_one_line_model_errors(tmp_path, edit, words):
    path = tmp_path / "bad.xml"
    text = edit(XFRAME.read_text())
    assert text != XFRAME.read_text()
    path.write_text(text)
    with pytest.raises(ModelError) as info:
        MujocoPlant(path)
    for w in words:
        assert w in str(info.value)


@pytest.mark.parametrize("tilt", [1e-4, np.radians(1e-4), 1e-8])
def test_a_thrust_axis_tilted_beyond_round_off_is_refused(tmp_path, tilt):
    """The allocation takes each thrust as pure body z: a site tilted by more than round-off (1e-4 rad, the
    1e-4 deg MuJoCo's compiler folds into the body frame, 1e-8 rad) is refused, by the model check and by
    the cross-check's command line (exit 2, one line), rather than cross-checked against a pure-z model."""
    quat = f"{np.cos(tilt / 2):.17g} {np.sin(tilt / 2):.17g} 0 0"
    text = XFRAME.read_text().replace('<site name="thrust1" pos="0.12 -0.15 0"/>',
                                      f'<site name="thrust1" pos="0.12 -0.15 0" quat="{quat}"/>')
    assert text != XFRAME.read_text()
    with pytest.raises(ModelError, match="z axis") as info:
        QuadParams.from_model(mujoco.MjModel.from_xml_string(text))
    assert "round-off" in str(info.value)
    path = tmp_path / "tilted.xml"
    path.write_text(text)
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "crosscheck.py"), "--model", str(path)],
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "z axis" in proc.stderr


def test_an_exactly_vertical_rotated_site_is_accepted():
    """A site turned about its own z axis only (quat [cos, 0, 0, sin]) still pushes along body z."""
    text = XFRAME.read_text().replace('<site name="thrust1" pos="0.12 -0.15 0"/>',
                                      '<site name="thrust1" pos="0.12 -0.15 0" euler="0 0 45"/>')
    assert text != XFRAME.read_text()
    p = QuadParams.from_model(mujoco.MjModel.from_xml_string(text))
    assert p.mass == pytest.approx(1.0)


@pytest.mark.parametrize("path", [XFRAME, CRAZYFLIE])
def test_b_c_a_short_video_renders_without_rotor_bodies_or_cameras(tmp_path, path):
    """fly.py with a video on airframes with no spinning rotor bodies, no mjquad names or cameras: the
    follow camera needs none, and nothing turns (the scene finds no rotor hinges)."""
    import imageio_ffmpeg
    import mediapy

    from mjquad.viz.render import Replay
    from mjquad.viz.render.scene import _Scene
    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "fly.py"), "--model", str(path), "--duration",
                           "1", "--width", "64", "--height", "48", "--fps", "10", "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    assert mediapy.read_video(tmp_path / "o" / "flight.mp4").shape == (11, 48, 64, 3)
    rep = Replay.from_arrays([0.0, 0.1], np.zeros((2, 12)), np.zeros((2, 6, 3)), np.zeros((2, 4)), label="x")
    scene = _Scene([rep], model_path=path, width=32, height=24, fps=10)
    assert not scene.has_rotors and scene.sadr == [[]]
    scene.close()


def test_b_effort_is_measured_from_each_rotors_hover_command():
    """The X frame hovers with unequal rotor commands (the COM is nearer the front pair): holding hover costs
    no effort, measured from each rotor's own hover speed; one shared hover speed would report the rotors'
    spread about it, sqrt(mean((w_i - w_h)^2)) = 0.0713 sqrt(N)."""
    plant = MujocoPlant(XFRAME)
    log = simulate(plant, make_controller("backstepping", plant.params), SCENARIOS["hover"](), duration=1.0)
    w = np.asarray(log.meta["hover_speeds"])
    assert np.ptp(w) > 0.1
    m = flight_metrics(log)
    assert m["effort"] < 1e-9, m["effort"]
    shared = flight_metrics(log, hover_speed=plant.params.hover_speed)["effort"]
    assert shared == pytest.approx(np.sqrt(np.mean((w - plant.params.hover_speed) ** 2)), rel=1e-6)
    assert shared > 0.05


# --- bench --model ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("path, physics, control", [(XFRAME, 500.0, 500.0), (CRAZYFLIE, 2000.0, 500.0)])
def test_b_c_bench_closed_loop_flies_the_given_model(path, physics, control):
    """The closed-loop section on another airframe: its own physics step (2 ms, 0.5 ms), the default control
    rate it allows, every figure finite and positive (a short flight: the figures themselves are for bench.py)."""
    from mjquad.bench.closed_loop import closed_loop
    out = closed_loop(duration=0.5, repeats=1, model=path)
    assert out["physics_rate_hz"] == pytest.approx(physics) and out["control_rate_hz"] == pytest.approx(control)
    for k in ("rtf", "rtf_fuzzy", "rtf_python_controller", "step_cost_ratio", "bare_mj_step_us",
              "lqr_over_backstepping_ratio", "se3_over_backstepping_ratio", "se3_us_per_control_step"):
        assert np.isfinite(out[k]) and out[k] > 0, (k, out[k])


def test_bench_script_takes_a_model_and_refuses_a_bad_one(tmp_path):
    from mjquad.apps.bench import main
    out = tmp_path / "b.json"
    assert main(["--only", "fuzzy", "--quick", "--model", str(XFRAME), "--json", str(out)]) == 0
    import json
    assert json.loads(out.read_text())["environment"]["model"] == str(XFRAME)
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody/></mujoco>")
    for model in (bad, tmp_path / "missing.xml"):
        proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "bench.py"), "--model", str(model), "--json",
                               str(tmp_path / "c.json")], capture_output=True, text=True, timeout=120, check=False)
        assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
        assert str(model.name) in proc.stderr and not (tmp_path / "c.json").exists()
