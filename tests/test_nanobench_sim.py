"""mjquad.sim2real.nanobench_sim: sim-made NanoBench flights of the trajectory types the shared folders do not
hold, the oracle of the real-flight commands. Logged at the control rate (every stream on every row), a
flight is exactly what flew, so the model that made it predicts it open loop to the integrator's rounding at
every horizon, and cf-pid's replay reproduces the outputs it logged exactly; at the data set's logging
rates the streams are forward-filled samples at their own rates, the flight takes off from and lands on the
ground, and the writer's files read back as the same flight."""
import dataclasses
from types import MappingProxyType

import numpy as np
import pytest

from mjquad.controllers.crazyflie.replay import replay_pid
from mjquad.errors import InputError
from mjquad.flightdata import STREAMS, load_nanobench, write_nanobench
from mjquad.identification.replay import Replayer
from mjquad.sim2real import nanobench_sim as ns
from mjquad.validation.run import validate_flight
from mjquad.vehicle.params import load_model

MODEL = "assets/crazyflie21.xml"
#: a short staircase: one step up and one sideways (the shortest flight with a take-off, a move and a landing)
STEP = ns.Plan("B12_staircase_test_sim1", ns._hold(np.array([[0.0, 0.0, 0.8, 0.0], [0.3, 0.0, 1.1, 0.0]]), 1.5),
               3.0, {"trajectory_type": "staircase"})
EVERY_ROW = {s: ns.CONTROL_RATE for s in ns.RATES}


@pytest.fixture(scope="module")
def exact():
    """STEP logged at the control rate, every stream fresh on every row."""
    return ns.sim_flight(STEP, MODEL, log_rate=ns.CONTROL_RATE, rates=EVERY_ROW)


@pytest.fixture(scope="module")
def logged():
    """STEP logged at the data set's rates."""
    return ns.sim_flight(STEP, MODEL)


def test_open_loop_replay_of_its_own_pwm_predicts_it_exactly(exact):
    """The logged PWM replayed through the model that flew it from the logged state: exact but for the motor
    lag's state at a window's start, which the replay rebuilds from 16 time constants of logged input
    (a residue of e^-16 ~ 1e-7 of the thrust's change; 1e-7 m at 1 s measured). The constant-velocity
    baseline on the same windows errs by millimetres to decimetres."""
    res = validate_flight(exact, {"model": Replayer(load_model(MODEL))}, every=0.1, translational=False)
    assert res.skipped is None and len(res.t0) >= 60
    rms = lambda a: float(np.sqrt(np.mean(a ** 2)))  # noqa: E731
    for h, err in res.errors["model"].items():
        assert rms(err["position"]) < 1e-6 and rms(err["velocity"]) < 1e-5, h
        assert rms(err["attitude"]) < 1e-6 and rms(err["body_rate"]) < 1e-5, h
        assert rms(res.errors["baseline_constant_velocity"][h]["position"]) > 1e-3, h


def test_open_loop_replay_at_the_logging_rates(logged):
    """At the data set's rates the replay interpolates PWM sampled at 86 Hz of the firmware's 500 Hz steps:
    that alone (the exact test above) costs 5 mm at 0.5 s and 6 cm at 1 s, still far inside constant
    velocity's error."""
    res = validate_flight(logged, {"model": Replayer(load_model(MODEL))}, every=0.1, translational=False)
    rms = lambda a: float(np.sqrt(np.mean(a ** 2)))  # noqa: E731
    for h, err in res.errors["model"].items():
        cv = rms(res.errors["baseline_constant_velocity"][h]["position"])
        assert rms(err["position"]) < (0.1 if h <= 0.5 else 0.5) * cv, h


def test_cf_pid_replay_reproduces_its_logged_outputs(exact):
    r = replay_pid([exact])[0]
    for k in ("roll", "pitch", "thrust", "m1", "m2", "m3", "m4"):
        m = r.metrics[k]
        assert m["n"] > 1000 and m["corr"] == pytest.approx(1.0, abs=1e-12), k
        np.testing.assert_allclose(r.replayed[k], r.logged[k], rtol=0, atol=1e-9, err_msg=k)


def test_take_off_and_landing_touch_the_ground(logged):
    f = logged
    ground = ns.FOOT[2]
    assert np.all(f.pwm[f.t < ns.REST] == 0) and np.all(f.pwm[-10:] == 0)       # motors off at rest
    assert abs(f.pos[0, 2] - ground) < 1e-6 and abs(f.pos[-1, 2] - ground) < 3e-3
    assert f.pos[:, 2].max() > 1.0 and len(f.segments) == 1
    # the IMU on the ground reads the floor's 1 g, in flight thrust over mass
    assert f.imu_acc[0, 2] == pytest.approx(9.81, abs=1e-6)
    assert f.controller == "pid" and f.trajectory_type == "staircase"


def test_streams_at_their_own_rates(logged, tmp_path):
    f = logged
    for s, rate in ns.RATES.items():
        assert np.count_nonzero(f.fresh[s]) == pytest.approx(rate * f.duration, abs=2), s
    assert np.all(f.fresh["vicon"])
    g = load_nanobench(write_nanobench(f, tmp_path / f"{STEP.name}.csv.gz", meta=dict(f.meta)))
    for s in STREAMS:       # a stream's sample that repeats its last value is a repeat (motors off, setpoints)
        assert np.all(g.fresh[s] <= f.fresh[s]), s
    fly = f.flying_mask                                     # in flight every sample is new
    for s in ("imu", "estimator", "attitude", "pid_output"):
        assert np.array_equal(g.fresh[s][fly], f.fresh[s][fly]), s
    # but an integer PWM sample can fall on the line through its neighbours: the reader takes it for an
    # interpolated row, which loses nothing (the line through the others gives it back)
    m, gm = np.asarray(f.fresh["motor"]), np.asarray(g.fresh["motor"])
    ts = g.t[gm]
    back = np.column_stack([np.interp(f.t[m & fly], ts, g.pwm[gm, k]) for k in range(4)])
    np.testing.assert_allclose(back, f.pwm[m & fly], atol=1e-6)
    assert np.count_nonzero((m & ~gm)[fly]) < 0.05 * np.count_nonzero(m[fly])
    np.testing.assert_allclose(g.pos, f.pos, atol=1e-8)
    assert [(s.start, s.stop) for s in g.segments] == [(s.start, s.stop) for s in f.segments]
    assert g.meta["row_counts"]["power"] == np.count_nonzero(f.fresh["power"])


def test_sampling_is_seeded():
    t = np.arange(0, 5, 0.01)
    a, b, c = (ns._sampled(t, ns.RATES, 100.0, np.random.default_rng(s)) for s in (1, 1, 2))
    assert all(np.array_equal(a[s], b[s]) for s in a) and not all(np.array_equal(a[s], c[s]) for s in a)


def test_bad_requests():
    with pytest.raises(InputError, match="cf-pid"):
        ns.sim_flight(dataclasses.replace(STEP, controller="lqr"), MODEL)
    with pytest.raises(InputError, match="must divide"):
        ns.sim_flight(STEP, MODEL, log_rate=300.0)
    with pytest.raises(InputError, match="unknown sim flight 'B99'"):
        ns.write_sim_flights("/nonexistent", MODEL, names=["B99"])
    assert {p.meta["trajectory_type"] for p in ns.PLANS.values()} == {
        "star", "lissajous", "random_waypoints", "staircase", "multisine", "battery_drain"}


def test_closed_loop_flies_a_hover_whose_setpoint_never_changes():
    """A hover (the battery-drain flights) logs one setpoint sample and repeats it: the closed loop holds it
    (it stopped the command with 'fewer than 3 setpoints')."""
    from mjquad.sim2real.closed_loop import closed_loop
    hover = ns.Plan("C4_battery_drain_test_sim1", lambda t: np.tile([0.0, 0.0, 1.0, 0.0], (len(np.atleast_1d(t)), 1)),
                    4.0, {"trajectory_type": "battery_drain"}, vbat=(3.6, 3.4))
    f = ns.sim_flight(hover, MODEL)
    # the log as a drained battery leaves it: the vehicle sinks out of its flying segment before any new
    # setpoint (the landing's) is logged; the last one the end of the take-off ramp
    fresh = dict(f.fresh)
    fresh["setpoint"] = np.asarray(f.fresh["setpoint"]) & (f.t <= ns.REST + ns.TAKEOFF + 0.05)
    g = dataclasses.replace(f, fresh=MappingProxyType(fresh),
                            segments=(dataclasses.replace(f.segments[0], stop=f.segments[0].stop - 150,
                                                          t1=float(f.t[f.segments[0].stop - 151])),))
    r = closed_loop([g], MODEL, start="setpoint")[0]          # the other starts: test_closed_loop_start.py
    assert r.status == "ok" and r.flown_fraction == 1.0 and r.t0 > ns.REST + ns.TAKEOFF + 1.0
    assert np.all(r.setpoint[:, 2] == 1.0) and 0 < r.tracking_rms_sim_m < 0.05
