"""The Crazyflie MJCF, its thrust map and the replay of logged PWM: the thrust map
stored in the MJCF, the replay reproducing a model's own flight (lag, delay, the translational variant, the
specific force), the validation metrics against closed forms, and the identification with mujoco.sysid
recovering the parameters of synthetic flights made by mjquad itself with noise."""
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjquad.errors import ModelError
from mjquad.identification.knobs import KNOBS, size_history
from mjquad.identification.replay import Replayer
from mjquad.identification.synthetic import fly_synthetic
from mjquad.validation import metrics
from mjquad.validation.run import summarise, validate_flight
from mjquad.vehicle.thrustmap import ThrustMap

ROOT = Path(__file__).resolve().parent.parent
LITERATURE = ROOT / "assets" / "crazyflie21_literature.xml"
#: the "true" vehicle of the synthetic flights
TRUE_MAP = ThrustMap(a=0.03, b=0.12, c=0.0, gamma=0.8, v_ref=4.2, gains=(1.03, 0.98, 1.01, 0.98))
TRUE = {"motor_tau": 0.03, "delay": 0.023, "Ixx": 2.0e-5, "Iyy": 1.9e-5, "Izz": 3.2e-5, "yaw_coefficient": 0.006}


def true_spec(**changes) -> mujoco.MjSpec:
    spec = mujoco.MjSpec.from_file(str(LITERATURE))
    ThrustMap(**{**TRUE_MAP.__dict__, **{k: v for k, v in changes.items() if k in TRUE_MAP.__dict__}}).write(spec)
    for k, v in {**TRUE, **{k: v for k, v in changes.items() if k in KNOBS}}.items():
        KNOBS[k].write(spec, v)
    size_history(spec)
    for a in spec.actuators:
        a.ctrlrange = [0.0, 0.2]
    return spec


@pytest.fixture(scope="module")
def true_model():
    return true_spec().compile()


# --------------------------------------------------------------------------------------------- thrust map
def test_thrust_map_is_read_from_the_mjcf_and_inverts():
    m = mujoco.MjModel.from_xml_path(str(LITERATURE))
    tm = ThrustMap.from_model(m)
    # Förster's quadratic in PWM (gamma = 0: no voltage), per motor, in N
    pwm = np.array([[20000.0, 40000.0, 52000.0, 65535.0]])
    np.testing.assert_allclose(tm(pwm, [3.7])[0], 2.130295e-11 * pwm[0] ** 2 + 1.032633e-6 * pwm[0] + 5.484560e-4,
                               rtol=1e-12)
    x = TRUE_MAP(pwm, [3.6])
    duty = pwm[0] / 65535 * (3.6 / 4.2) ** 0.8
    np.testing.assert_allclose(x[0], np.array(TRUE_MAP.gains) * (0.03 * duty ** 2 + 0.12 * duty), rtol=1e-12)
    np.testing.assert_allclose(TRUE_MAP.pwm_for(x, [3.6]), pwm, rtol=1e-10)
    spec = mujoco.MjSpec.from_file(str(LITERATURE))
    TRUE_MAP.write(spec)
    assert ThrustMap.from_model(spec.compile()) == TRUE_MAP
    bare = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    with pytest.raises(ModelError, match="mjquad_thrust_map"):
        ThrustMap.from_model(bare)
    with pytest.raises(ModelError, match="9 numbers"):
        ThrustMap.from_numeric([1, 2, 3])


# --------------------------------------------------------------------------------------------- replay
def test_the_replay_reproduces_a_models_own_flight(true_model):
    """Oracle: a noise-free flight made by the model itself (its native MuJoCo delay and lag, PWM from its
    own thrust map) is predicted by the replay to round-off, at every horizon, with and without the attitude
    held to the logged one; its specific force is the model's accelerometer exactly."""
    f = fly_synthetic(true_model, duration=3.0, seed=3)
    r = validate_flight(f, {"model": Replayer(true_model)}, every=0.4)
    s = summarise([r], baseline_model=None)["pooled"]
    for h, b in s["horizons"].items():
        assert b["position_rmse_m"] < 1e-4 and b["attitude_rmse_rad"] < 1e-4, (h, b)
        assert b["translational_only"]["position_rmse_m"] < 1e-4     # the attitude interpolated between rows
        # the excitation is real: constant velocity is far off
        assert b["baseline_constant_velocity"]["position_rmse_m"] > 100 * b["position_rmse_m"]
    assert s["specific_force_r2"]["imu"] > 0.9999
    assert s["horizons"]["0.5"]["windows"] == len(r.t0) > 3


def test_the_delay_matters_to_the_replay(true_model):
    """The same flight replayed by the model without its delay is off: the oracle above can fail."""
    f = fly_synthetic(true_model, duration=3.0, seed=3)
    wrong = true_spec(delay=0.0).compile()
    r = validate_flight(f, {"model": Replayer(wrong)}, every=0.4, translational=False)
    assert summarise([r], baseline_model=None)["pooled"]["horizons"]["0.25"]["attitude_rmse_rad"] > 1e-3


# --------------------------------------------------------------------------------------------- metrics
def _kinematic_flight(a=(0.4, -0.3, 0.2), alpha=1.5, duration=4.0):
    """A flight in closed form: constant world acceleration ``a`` (m/s^2) and a yaw rate growing at
    ``alpha`` rad/s^2 from 0.2 rad/s, level."""
    from mjquad.identification.synthetic import _flight
    t = np.arange(0.0, duration, 0.01)
    a = np.asarray(a)
    v0 = np.array([0.3, 0.1, 0.0])
    pos = np.array([0, 0, 1.0]) + v0 * t[:, None] + 0.5 * a * t[:, None] ** 2
    vel = v0 + a * t[:, None]
    wz = 0.2 + alpha * t
    psi = 0.2 * t + 0.5 * alpha * t ** 2
    quat = np.column_stack([np.cos(psi / 2), 0 * t, 0 * t, np.sin(psi / 2)])
    omega = np.column_stack([0 * t, 0 * t, wz])
    R = {"t": t, "pos": pos, "vel": vel, "quat": quat, "omega": omega, "acc": np.tile([0, 0, 9.81], (len(t), 1)),
         "pwm": np.full((len(t), 4), 40000.0), "vbat": np.full(len(t), 3.8)}
    return _flight(R, "kinematic")


def test_baseline_errors_match_the_closed_form():
    a, alpha = np.array([0.4, -0.3, 0.2]), 1.5
    f = _kinematic_flight(a, alpha)
    from mjquad.identification.problem import window_starts
    from mjquad.validation.run import _truth
    t0 = window_starts(f, length=1.0, stride=0.1)
    start = _truth(f, t0)
    for h in (0.1, 0.25, 0.5, 1.0):
        e = metrics.errors(metrics.constant_velocity(start, h), _truth(f, t0 + h))
        assert metrics.rmse(e["position"]) == pytest.approx(0.5 * np.linalg.norm(a) * h * h, rel=1e-9)
        assert metrics.rmse(e["velocity"]) == pytest.approx(np.linalg.norm(a) * h, rel=1e-9)
        # rotation about a fixed axis: the constant-rate attitude error is alpha h^2 / 2
        assert metrics.rmse(e["attitude"]) == pytest.approx(0.5 * alpha * h * h, rel=1e-6)
        assert metrics.rmse(e["body_rate"]) == pytest.approx(alpha * h, rel=1e-9)


def test_r2_rmse_and_the_specific_force_of_vicon():
    y = np.linspace(0, 1, 101)
    assert metrics.r2(y, y) == 1.0 and metrics.r2(np.full_like(y, y.mean()), y) == pytest.approx(0.0)
    assert metrics.r2(y + 0.1, y) == pytest.approx(1 - 0.01 / np.var(y))
    assert metrics.rmse(np.array([3.0, 4.0])) == pytest.approx(np.sqrt(12.5))
    # the least-squares scale: exact for a scaled copy; sum(x y) / sum(x^2) by hand for [1, 2] against [2, 3]
    assert metrics.scale(9.8 + y, 1.04 * (9.8 + y)) == pytest.approx(1.04, rel=1e-12)
    assert metrics.scale(np.array([1.0, 2.0]), np.array([2.0, 3.0])) == pytest.approx(8.0 / 5.0)
    assert metrics.spread([3.0, 1.0, 2.0]) == {"min": 1.0, "median": 2.0, "max": 3.0}
    # the causal running scale: a truth that is the prediction times a constant per block comes back exactly
    # once a block has the window behind it (NaN before), each block on its own, and a sample's value does not
    # see its own truth or any later one
    t = np.arange(0.0, 6.0, 0.01)
    blocks = (t >= 3.0).astype(int)
    pred = 9.8 + np.sin(3 * t)
    truth = np.where(blocks == 0, 1.04, 0.97) * pred
    out = metrics.running_scale(pred, truth, t, 1.0, blocks)
    for b, k in ((0, 1.04), (1, 0.97)):
        tb = t[blocks == b]
        have = tb - tb[0] >= 1.0
        assert np.all(np.isnan(out[blocks == b][~have]))
        np.testing.assert_allclose(out[blocks == b][have], k * pred[blocks == b][have], rtol=1e-12)
    later = truth.copy()
    later[250:] *= 1.5
    again = metrics.running_scale(pred, later, t, 1.0, blocks)
    np.testing.assert_array_equal(again[:251], out[:251])
    assert not np.allclose(again[252:300], out[252:300])
    f = _kinematic_flight()
    acc = metrics.vicon_acceleration(f.t, f.vel)
    np.testing.assert_allclose(acc[10:-10], np.tile([0.4, -0.3, 0.2], (len(acc) - 20, 1)), atol=1e-9)
    sf = metrics.specific_force_body(f.quat, acc)      # level: body z is world z
    np.testing.assert_allclose(sf[10:-10, 2], 9.81 + 0.2, atol=1e-9)


# --------------------------------------------------------------------------------------------- identification
def test_identification_recovers_a_synthetic_vehicle(true_model):
    """Oracle: a flight made by a known vehicle, with measurement noise, identified from the literature
    model (Förster's PWM-only map, no lag, no delay, Förster's inertia, gains 1): the thrust map, lag, delay,
    per-motor gains and roll and pitch inertia come back within 3 % (the delay within 3 ms) or three of
    their 95 % half-widths; of yaw, the data fix the yaw-moment coefficient over Izz (Izz stays Förster's)."""
    pytest.importorskip("mujoco.sysid")
    from mjquad.identification.identify import Config, identify
    flights = [fly_synthetic(true_model, duration=5.0, seed=11, noise=0.5, z_excitation=0.25, vbat=(4.1, 3.4))]
    config = Config(force_knobs=("thrust_a", "thrust_b", "thrust_gamma", "motor_tau", "delay"),
                    window_knobs=("gain_m2", "gain_m3", "gain_m4", "Ixx", "Iyy", "yaw_coefficient"),
                    window=0.4, stride=0.8, max_iters=30, force_every=3)
    ident = identify(mujoco.MjSpec.from_file(str(LITERATURE)), flights, config)
    got = {e.name: e for e in ident.estimates}
    want = {"thrust_a": TRUE_MAP.a, "thrust_b": TRUE_MAP.b, "thrust_gamma": TRUE_MAP.gamma,
            "gain_m2": TRUE_MAP.gains[1], "gain_m3": TRUE_MAP.gains[2], "gain_m4": TRUE_MAP.gains[3],
            **{k: TRUE[k] for k in ("motor_tau", "delay", "Ixx", "Iyy")}}
    for k, v in want.items():
        e = got[k]
        tol = max(3 * e.ci95, 0.003 if k == "delay" else 0.03 * abs(v))
        assert abs(e.value - v) < tol, (k, e.value, v, e.ci95)
        assert np.isfinite(e.ci95) and e.ci95 > 0, k
    izz = ident.spec.compile().body_inertia[1, 2]
    assert got["yaw_coefficient"].value / izz == pytest.approx(TRUE["yaw_coefficient"] / TRUE["Izz"], rel=0.05)
    tm = ThrustMap.from_model(ident.spec.compile())
    assert tm.gains[0] == pytest.approx(4 - sum(tm.gains[1:]))
    assert ident.spec.compile().actuator_delay[0] == pytest.approx(got["delay"].value)


def test_the_thrust_stage_alone_recovers_the_voltage_exponent_from_flights_across_the_battery(true_model):
    """Oracle: two noisy flights of the known vehicle, one on a full battery (4.15-3.85 V) and one on a flat
    one (3.45-3.15 V), refitted with ``stages=("thrust",)`` from a model whose thrust map is wrong (gamma
    0.4 against the true 0.8, a and b 20 % off): gamma, a and b come back within 3 % or three of their
    95 % half-widths. Nothing else moves: the starting model's lag and delay (no first guess resets
    them), its gains and inertia (kept: stage "kept", no interval), and no rotation stage runs."""
    pytest.importorskip("mujoco.sysid")
    from mjquad.identification.identify import Config, identify
    flights = [fly_synthetic(true_model, duration=4.0, seed=s, noise=0.5, z_excitation=0.25, vbat=v)
               for s, v in ((21, (4.15, 3.85)), (22, (3.45, 3.15)))]
    start = true_spec(gamma=0.4, a=0.8 * TRUE_MAP.a, b=1.2 * TRUE_MAP.b, Ixx=2.2e-5)
    config = Config(force_knobs=("thrust_a", "thrust_b", "thrust_gamma"), stages=("thrust",), max_iters=30,
                    force_every=3)
    ident = identify(start, flights, config)
    got = {e.name: e for e in ident.estimates}
    for k, v in {"thrust_a": TRUE_MAP.a, "thrust_b": TRUE_MAP.b, "thrust_gamma": TRUE_MAP.gamma}.items():
        e = got[k]
        assert abs(e.value - v) < max(3 * e.ci95, 0.03 * abs(v)), (k, e.value, v, e.ci95)
        assert e.stage.startswith("thrust") and np.isfinite(e.ci95) and e.ci95 > 0
    assert [s.name for s in ident.stages] == ["thrust (specific force)"]
    for k in (*config.window_knobs, "thrust_c", "motor_tau", "delay"):
        assert got[k].stage == "kept" and np.isnan(got[k].ci95) and got[k].value == KNOBS[k].read(start), k
    m = ident.spec.compile()
    assert m.body_inertia[1, 0] == pytest.approx(2.2e-5)
    assert m.actuator_delay[0] == pytest.approx(TRUE["delay"]) and m.actuator_dynprm[0, 0] == pytest.approx(TRUE["motor_tau"])
    assert ThrustMap.from_model(m).gains == pytest.approx(TRUE_MAP.gains)


def test_the_rotation_stage_alone_recovers_the_motor_gains(true_model):
    """Oracle: the known vehicle's noisy flight, the per-motor gains refitted alone (``stages=("rotation",)``)
    from equal gains: they come back within 1 % or three of their 95 % half-widths, and the thrust map, lag
    and delay are the starting model's (kept)."""
    pytest.importorskip("mujoco.sysid")
    from mjquad.identification.identify import Config, identify
    f = fly_synthetic(true_model, duration=4.0, seed=24, noise=0.5, vbat=(4.0, 3.4))
    start = true_spec(gains=(1.0, 1.0, 1.0, 1.0))
    config = Config(window_knobs=("gain_m2", "gain_m3", "gain_m4"), stages=("rotation",), window=0.4, stride=0.8,
                    max_iters=20)
    ident = identify(start, [f], config)
    got = {e.name: e for e in ident.estimates}
    for i, k in enumerate(config.window_knobs, start=1):
        assert abs(got[k].value - TRUE_MAP.gains[i]) < max(3 * got[k].ci95, 0.01), (k, got[k].value)
        assert got[k].stage.startswith("rotation")
    assert [s.name for s in ident.stages] == ["rotation (open-loop windows)"]
    for k in ("thrust_a", "thrust_b", "thrust_gamma", "motor_tau", "delay", "Ixx"):
        assert got[k].stage == "kept" and got[k].value == KNOBS[k].read(start), k
    tm = ThrustMap.from_model(ident.spec.compile())
    assert (tm.a, tm.b, tm.gamma) == (TRUE_MAP.a, TRUE_MAP.b, TRUE_MAP.gamma)


def test_the_stages_are_both_or_one_alone():
    from mjquad.errors import InputError
    from mjquad.identification.identify import Config
    assert Config().stages == ("thrust", "rotation")
    assert Config(stages=("rotation",)).stages == ("rotation",)
    for bad in ((), ("thrust", "thrust"), ("rotation", "thrust"), ("drag",)):
        with pytest.raises(InputError, match="stages must be"):
            Config(stages=bad)


def test_vicon_anchors_the_thrust_level_an_imu_bias_leaves_free(true_model):
    """Oracle: the known vehicle's flight with its IMU reading 0.3 m/s^2 high, the thrust map's constant c
    refitted from 0.01 N (true: 0). On the IMU alone c trades one for one with the IMU's fitted bias (no
    finite interval: the data do not fix it); with Vicon's specific force beside it (``vicon_weight=1``)
    c comes back within 1 mN and the bias within 0.05 m/s^2 of 0.3."""
    pytest.importorskip("mujoco.sysid")
    import dataclasses

    from mjquad.identification.identify import Config, identify
    f = fly_synthetic(true_model, duration=4.0, seed=23, noise=0.5, z_excitation=0.25, vbat=(4.0, 3.4))
    f = dataclasses.replace(f, imu_acc=f.imu_acc + np.array([0.0, 0.0, 0.3]))
    start = true_spec(c=0.01)
    got = {}
    for w in (0.0, 1.0):
        config = Config(force_knobs=("thrust_c",), stages=("thrust",), vicon_weight=w, max_iters=20, force_every=3)
        got[w] = {e.name: e for e in identify(start, [f], config).estimates}
    assert not np.isfinite(got[0.0]["thrust_c"].ci95) or got[0.0]["thrust_c"].ci95 > 0.01
    c, bias = got[1.0]["thrust_c"], got[1.0]["imu_bias_z"]
    assert np.isfinite(c.ci95) and abs(c.value) < 1e-3, (c.value, c.ci95)
    assert bias.value == pytest.approx(0.3, abs=0.05)

