"""The Crazyflie firmware's controllers (mjquad.controllers.crazyflie): the power distribution and battery
compensation against hand-computed values, the PID object and its filter against their closed forms, the
replay of a shipped real flight through cf-pid (its correlation with the logged outputs asserted), and
cf-pid / cf-mellinger flown through the public contract on a Crazyflie-class model."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from mjquad import InputError, MujocoPlant, get_scenario, simulate
from mjquad.controllers.crazyflie import CfMellingerController, CfPidController, PowerParams
from mjquad.controllers.crazyflie.params import PROPELLERS, PidGains
from mjquad.controllers.crazyflie.power import (
    PowerDistribution,
    cap,
    compensate,
    legacy_distribution,
    thrust_of_pwm,
)
from mjquad.controllers.crazyflie.primitives import Lpf2p, Pid, cap_angle, saturate_int16

ROOT = Path(__file__).resolve().parent
CF_MODEL = ROOT / "airframes" / "crazyflie.xml"
SHIPPED = ROOT / "data" / "nanobench"


# ------------------------------------------------------------------------------- power distribution
def test_legacy_distribution_by_hand():
    # r = int16(1000 / 2) = 500, p = int16(-2001 / 2) = -1000 (towards zero), yaw 300
    m = legacy_distribution(np.array([40000.0]), np.array([1000.0]), np.array([-2001.0]), np.array([300.0]))
    assert m.tolist() == [[38800.0, 40200.0, 41800.0, 39200.0]]


def test_cap_lowers_all_four_by_the_excess_and_floors_at_idle():
    pwm, capped = cap(np.array([[70000.0, 60000.0, 4000.0, -100.0], [1.0, 2.0, 3.0, 65535.0]]))
    assert pwm.tolist() == [[65535.0, 55535.0, 0.0, 0.0], [1.0, 2.0, 3.0, 65535.0]]
    assert capped.tolist() == [True, False]


def _motor_voltage_by_roots(thrust_n, coefficients):
    """The cubic fit's real root between 0 and 5 V (numpy's polynomial roots: an independent solver)."""
    c0, c1, c2, c3 = coefficients[:4]
    roots = np.roots([c3, c2, c1, c0 - thrust_n])
    real = [r.real for r in roots if abs(r.imag) < 1e-9 and 0.0 <= r.real <= 5.0]
    assert len(real) == 1
    return real[0]


@pytest.mark.parametrize("propellers", list(PROPELLERS))
def test_battery_compensation_by_hand(propellers):
    params = PowerParams(propellers=propellers)
    units = np.array([[32767.5, 50000.0, 20000.0, 65535.0]])
    supply = np.array([3.9])
    expected = []
    for u in units[0]:
        thrust = u / 65535.0 * params.thrust_max                        # N, motors.c
        v = _motor_voltage_by_roots(max(thrust, params.thrust_min), params.coefficients)
        expected.append(math.trunc(65535.0 * v / 3.9))
    got = compensate(units, supply, params)
    assert got.tolist() == [expected]
    # the firmware's own motor model inverts it: thrust_of_pwm at the same voltage gives the thrust back
    back = thrust_of_pwm(got, supply, params)
    want = units / 65535.0 * params.thrust_max
    assert np.allclose(back, want, rtol=2e-4, atol=1e-6)


def test_battery_compensation_zero_below_thrust_min_or_a_flat_battery_and_off_when_disabled():
    params = PowerParams()
    low = params.thrust_min / params.thrust_max * 65535.0 * 0.5
    assert compensate(np.array([[low, 30000.0, 30000.0, 30000.0]]), np.array([3.7]), params)[0, 0] == 0.0
    assert compensate(np.full((1, 4), 30000.0), np.array([1.9]), params).tolist() == [[0.0] * 4]
    off = PowerParams(battery_compensation=False)
    assert compensate(np.full((1, 4), 30000.0), np.array([3.7]), off).tolist() == [[30000.0] * 4]


def test_supply_filter_is_the_first_order_lag_by_hand():
    pd = PowerDistribution(1)
    pd.supply[:] = 4.0
    pd.filter_supply(np.array([3.0]), 3)
    v = 4.0
    for _ in range(3):
        v += 0.01 * (3.0 - v)
    assert pd.supply[0] == pytest.approx(v, abs=1e-15)


def test_unknown_propellers_is_an_input_error():
    with pytest.raises(InputError, match="propeller"):
        PowerParams(propellers="carbon")


# ------------------------------------------------------------------------------- PID and filter
def test_pid_by_hand():
    """kp 2, ki 3, kd 0.5, kff 0.1, dt 0.01, i_limit 0.02, output_limit 5: three updates by hand."""
    pid = Pid(PidGains(2.0, 3.0, 0.5, kff=0.1, i_limit=0.02, output_limit=5.0), 1, 0.01, 100.0)
    pid.reset(0.0)
    outs, integ, prev = [], 0.0, 0.0
    for desired, measured in ((1.0, 0.0), (1.0, 0.2), (2.0, 0.1)):
        e = desired - measured
        d = -(measured - prev) / 0.01
        integ = min(max(integ + e * 0.01, -0.02), 0.02)
        outs.append(min(max(2.0 * e + 0.5 * d + 3.0 * integ + 0.1 * desired, -5.0), 5.0))
        prev = measured
        assert pid.update(np.array([desired]), np.array([measured]))[0] == pytest.approx(outs[-1], abs=1e-12)
    assert outs[1] == -5.0 or abs(outs[1]) < 5.0        # the clamp was exercised: 2*0.8 - 10 + ... < -5
    assert outs[1] == -5.0


def test_lpf2p_is_the_butterworth_biquad():
    """Unit DC gain, -3 dB at the cutoff (the bilinear transform's prewarped K = tan(pi fc / fs))."""
    f = Lpf2p(1, 500.0, 30.0)
    b = np.array([f.b0, f.b1, f.b2])
    a = np.array([1.0, f.a1, f.a2])
    assert b.sum() / a.sum() == pytest.approx(1.0, abs=1e-12)
    z = np.exp(1j * 2 * np.pi * 30.0 / 500.0)
    h = (b[0] + b[1] / z + b[2] / z ** 2) / (1.0 + a[1] / z + a[2] / z ** 2)
    assert abs(h) == pytest.approx(1.0 / math.sqrt(2.0), abs=1e-9)
    # a step settles at 1
    y = [f.apply(np.array([1.0]))[0] for _ in range(500)]
    assert y[-1] == pytest.approx(1.0, abs=1e-9)


def test_integer_conversions_and_angle_cap():
    assert saturate_int16(np.array([40000.0, -40000.0, 12.7, -12.7])).tolist() == [32767.0, -32767.0, 12.0, -12.0]
    assert cap_angle(np.array([190.0, -190.0, 540.0, 45.0])).tolist() == [-170.0, 170.0, 180.0, 45.0]


# ------------------------------------------------------------------------------- the replay
@pytest.fixture(scope="module")
def replayed():
    from mjquad.controllers.crazyflie.replay import replay_pid
    from mjquad.flightdata import load_nanobench
    return replay_pid(load_nanobench(SHIPPED / "B3_figure8_slow_rep1.csv.gz"))[0]


def test_replay_of_a_shipped_flight_correlates_with_the_logged_pid_outputs(replayed):
    """The position and velocity loops fed the logged estimate and setpoints give the logged desired roll,
    pitch and thrust command (the goal: correlation >= 0.9 on each)."""
    for name in ("roll", "pitch", "thrust"):
        m = replayed.metrics[name]
        assert m["n"] > 400, m
        assert m["corr"] >= 0.9, (name, m)
        assert m["nrmse"] < 0.5, (name, m)


def test_replay_results_are_complete(replayed):
    from mjquad.controllers.crazyflie.replay import OUTPUTS
    assert set(replayed.metrics) == set(OUTPUTS)
    for name in OUTPUTS:
        assert replayed.t[name].shape == replayed.logged[name].shape == replayed.replayed[name].shape
        assert np.isfinite(replayed.replayed[name]).all()


def test_replay_refuses_a_flight_not_flown_by_the_pid():
    from mjquad.controllers.crazyflie.replay import replay_pid
    from mjquad.flightdata import load_nanobench
    f = load_nanobench(SHIPPED / "B9_trefoil_medium_rep1.csv.gz")
    assert f.controller == "other"
    with pytest.raises(InputError, match="not flown by the PID"):
        replay_pid(f)


# ------------------------------------------------------------------------------- through the contract
@pytest.fixture(scope="module")
def cf_plant():
    return MujocoPlant(CF_MODEL)


@pytest.mark.parametrize("cls", [CfPidController, CfMellingerController])
def test_firmware_controllers_hover_on_a_crazyflie_class_model(cls, cf_plant):
    log = simulate(cf_plant, cls(cf_plant.params), get_scenario("hover"), duration=3.0)
    assert log.status == "ok", log.reason
    X, ref = np.asarray(log.state), np.asarray(log.reference)
    X, ref = X.reshape(-1, *X.shape[-1:]), ref.reshape(-1, *ref.shape[-2:])
    # the hover set-point held within a few cm at the end (the firmware's gains on a 27-35 g vehicle)
    z_err = abs(X[-1, 6] - ref[-1, 3, 0])
    assert z_err < 0.15, z_err
    assert np.all(np.abs(X[:, [0, 2]]) < 0.3)
    assert np.isfinite(np.asarray(log.wrench_applied)).all()


def test_firmware_controller_refuses_a_vehicle_that_is_not_a_crazyflie():
    p = MujocoPlant()
    with pytest.raises(InputError, match="thrust"):
        CfPidController(p.params)


def test_firmware_controller_refuses_other_control_periods(cf_plant):
    c = CfPidController(cf_plant.params)
    with pytest.raises(InputError, match="1000 or 500 Hz"):
        c.reset(1, dt=0.01)


# ------------------------------------------------------------------------------- closed loop
@pytest.fixture(scope="module")
def closed():
    from mjquad.flightdata import load_nanobench
    from mjquad.sim2real import closed_loop
    flight = load_nanobench(SHIPPED / "B3_figure8_slow_rep1.csv.gz")
    return flight, closed_loop(flight, CF_MODEL, pre_roll=2.0)[0]


def test_closed_loop_on_a_shipped_flight(closed):
    flight, r = closed
    assert r.controller == "cf-pid" and r.status == "ok"
    seg = max(flight.segments, key=lambda s: s.duration)
    # flown from the end of the take-off: the first motion-capture sample of the segment at which the
    # vehicle is still (speed < 0.1 m/s, body rate < 0.3 rad/s)
    still = [i for i in range(seg.start, seg.stop) if flight.fresh["vicon"][i]
             and math.hypot(*flight.vel[i]) < 0.1 and math.hypot(*flight.omega[i]) < 0.3]
    assert seg.t0 < r.t0 == flight.t[still[0]] and r.t1 == seg.t1
    assert flight.t[still[0]] - seg.t0 > 0.5                   # the segment starts in the climb
    # the real tracking error by hand: Vicon samples in the segment against the setpoint held from its
    # last fresh sample
    rows = np.flatnonzero(np.asarray(flight.fresh["vicon"]) & (flight.t >= r.t0) & (flight.t <= seg.t1))
    sp_rows = np.flatnonzero(np.asarray(flight.fresh["setpoint"]))
    err = []
    for i in rows:
        j = sp_rows[sp_rows <= i][-1]
        err.append(np.sum((flight.pos[i] - flight.setpoint[j, :3]) ** 2))
    assert r.tracking_rms_real_m == pytest.approx(math.sqrt(np.mean(err)), rel=1e-12)
    # the simulated flight tracks the same setpoints about as well (a Crazyflie-class model, not identified)
    assert 0.5 < r.ratio < 2.0, r.summary()
    assert r.path_rmse_m < 0.5
    assert r.pwm_sim.shape[1] == 4 and len(r.pwm_sim) > 1000
    assert np.all((r.pwm_sim >= 0) & (r.pwm_sim <= 65535))
    s = r.summary()
    assert set(s) >= {"tracking_rms_sim_m", "tracking_rms_real_m", "ratio"}
    assert all(np.isfinite(v) for v in s.values() if isinstance(v, float))


def test_closed_loop_refuses_a_flight_without_a_flying_segment():
    from mjquad.flightdata import load_nanobench
    from mjquad.sim2real import closed_loop
    flight = load_nanobench(SHIPPED / "B3_figure8_slow_rep1.csv.gz")
    with pytest.raises(InputError, match="no flying segment"):
        closed_loop(dataclasses.replace(flight, segments=()), CF_MODEL)


def test_figures_are_written(closed, replayed, tmp_path):
    from mjquad.sim2real.figures import closed_loop_figure, replay_figure
    closed_loop_figure(closed[1], tmp_path / "closed.png")
    replay_figure(replayed, tmp_path / "replay.png")
    for name in ("closed.png", "replay.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_closed_loop_refuses_an_unknown_controller():
    from mjquad.flightdata import load_nanobench
    from mjquad.sim2real import closed_loop
    with pytest.raises(InputError, match="unknown controller"):
        closed_loop(load_nanobench(SHIPPED / "B3_figure8_slow_rep1.csv.gz"), CF_MODEL, controller="nope")


def test_validation_blocks_on_the_shipped_flights():
    """controller_replay and closed_loop blocks: JSON-ready, the goal bookkeeping by hand, and a baseline
    that is the same model flies the same flights bit for bit (the same ratio)."""
    import json

    from mjquad.flightdata import load_nanobench
    from mjquad.sim2real.blocks import RATIO_BAND, closed_loop_block, controller_replay_block
    pid = load_nanobench(SHIPPED / "B3_figure8_slow_rep1.csv.gz")
    mell = load_nanobench(SHIPPED / "B9_trefoil_medium_rep1.csv.gz")
    rb = controller_replay_block([pid, mell])
    rb.pop("results")
    json.dumps(rb)
    assert rb["not_pid"] == [mell.name] and list(rb["flights"]) == [pid.name]
    roll = rb["outputs"]["roll"]
    assert roll["flights"] == 1 and roll["corr_median"] == roll["corr_min"] == rb["flights"][pid.name]["roll"]["corr"]
    assert rb["goal"]["met"] == all(rb["flights"][pid.name][k]["corr"] >= 0.9 for k in ("roll", "pitch", "thrust"))
    # the power path's check: the log implies mjquad's THRUST_MAX (measured 0.12001 N on 487 rows)
    pp = rb["power_path"]
    assert list(pp["flights"]) == [pid.name] and pp["thrust_max_n"] == 0.12
    assert pp["flights"][pid.name]["rows"] > 400
    assert pp["flights"][pid.name]["implied_thrust_max_n"] == pytest.approx(0.12, rel=0.002)
    cb, results = closed_loop_block([pid], CF_MODEL, baseline=CF_MODEL, pre_roll=1.0)
    json.dumps(cb)
    e = cb["flights"][pid.name]
    assert e["trajectory_type"] == "figure_eight" and e["ratio"] == e["baseline"]["ratio"] == results[0].ratio
    row = cb["types"]["cf-pid:figure_eight"]["model"]
    assert row["flights"] == 1 and row["ratio_min"] == row["ratio_max"] == e["ratio"]
    assert row["all_in_band"] == (RATIO_BAND[0] <= e["ratio"] <= RATIO_BAND[1])
    from mjquad.sim2real.blocks import markdown
    text = markdown(rb, cb)
    assert "| roll | 1 |" in text and "| cf-pid:figure_eight | 1 |" in text
    assert "over 1 flights (mjquad's: 0.1200 N); off by more than 0.5 %: none." in text


IDENTIFIED = ROOT.parent / "assets" / "crazyflie21.xml"


def test_cf_mellinger_flies_a_shipped_mellinger_flight_on_the_identified_model():
    """The shipped Mellinger trefoil (its first 4 s: the take-off, a turn of 1.5 rad to its heading and the
    hover), flown by cf-mellinger on assets/crazyflie21.xml: it flies (a start in the climb made the
    controller ask for a thrust <= 0, the motors stop and the vehicle tumbles; a yaw setpoint read from the
    logged yaw *rate* asked for a turn of 1.6 rad more), and the simulated motors' mean PWM is the logged
    one's to 3 %."""
    from mjquad.flightdata import load_nanobench
    from mjquad.sim2real import closed_loop
    f = load_nanobench(SHIPPED / "B9_trefoil_medium_rep1.csv.gz")
    seg = max(f.segments, key=lambda s: s.duration)
    r = closed_loop(f, IDENTIFIED, pre_roll=2.0)[0]
    assert r.controller == "cf-mellinger" and r.status == "ok", r.summary()
    assert np.isfinite(r.sim_pos).all() and r.t0 > seg.t0
    assert r.pwm_sim.mean() == pytest.approx(r.pwm_real.mean(), rel=0.03), (r.pwm_sim.mean(), r.pwm_real.mean())
    assert r.path_rmse_m < 0.5


def test_on_the_identified_model_the_airborne_start_holds_hover_and_a_cold_start_falls():
    """assets/crazyflie21.xml hovers near the firmware's full command (its thrust map, read from the MJCF):
    a firmware started cold in mid-air (thrust integral 0: thrust base 36000) falls far below its setpoint;
    one that has taken off (the default) holds the hover."""
    p = MujocoPlant(IDENTIFIED)
    warm = CfPidController(p.params, vbat=3.7)
    assert "thrust map" in warm.motor_model_name
    c = warm.hover_command(np.array([3.7]))
    pwm, _ = cap(compensate(np.repeat(c[:, None], 4, axis=1), np.array([3.7])))
    weight = p.params.mass * p.params.g / 4
    assert np.asarray(warm.motor_model(pwm, np.array([3.7]))).mean() == pytest.approx(weight, rel=1e-3)
    log = simulate(p, warm, get_scenario("hover"), duration=2.0)
    z = np.asarray(log.state).reshape(-1, 12)[:, 6]
    assert log.status == "ok" and np.all(np.abs(z - 1.0) < 0.05), (log.status, z.min(), z.max())
    cold = simulate(p, CfPidController(p.params, vbat=3.7, airborne=False), get_scenario("hover"), duration=2.5)
    z_cold = np.asarray(cold.state).reshape(-1, 12)[:, 6]
    assert z_cold.min() < 0.7, z_cold.min()          # measured: down to 0.595 m from 1 m


def test_validate_command_with_the_controller_checks(tmp_path):
    """validate.py --controller-replay --closed-loop on a shipped flight: exit 0, both blocks in
    validation.json, their sections in report.md, the figures written."""
    import json

    from mjquad.apps.validate import main
    out = tmp_path / "v"
    # the controller checks are under test: open-loop windows every 1 s, no translational replay (both are
    # run by tests/test_identify_validate_commands.py)
    assert main(["--flights", str(SHIPPED / "B3_figure8_slow_rep1.csv.gz"), "--controller-replay", "--closed-loop",
                 "--every", "1.0", "--no-translational", "--out", str(out)]) == 0
    summary = json.loads((out / "validation.json").read_text())
    assert summary["controller_replay"]["outputs"]["roll"]["flights"] == 1
    entry = summary["closed_loop"]["flights"]["B3_figure8_slow_rep1"]
    assert {"tracking_rms_sim_m", "tracking_rms_real_m", "ratio", "baseline"} <= set(entry)
    assert "## Closed loop" in (out / "report.md").read_text()
    assert (out / "figures" / "controller_replay.png").stat().st_size > 10_000
    assert (out / "figures" / "closed_loop_1.png").stat().st_size > 10_000


def test_flights_sharing_a_name_get_distinct_keys():
    from mjquad.flightdata import load_nanobench
    from mjquad.sim2real.blocks import keys
    f = load_nanobench(SHIPPED / "B3_figure8_slow_rep1.csv.gz")
    g = dataclasses.replace(f, source="/data/flights_mellinger/B3_figure8_slow_rep1.csv.gz")
    assert g.name == f.name
    assert keys([f, g]) == [f"{f.name} (nanobench)", f"{f.name} (flights_mellinger)"]
    assert keys([f]) == [f.name]


def _trailing(t, pos, setpoint, lags):
    """The lag (s, one of ``lags``) by which ``pos`` (K, 3) best follows ``setpoint`` (K, 3) in x and y."""
    dt = float(np.median(np.diff(t)))
    def err(lag):
        k = int(round(lag / dt))
        return np.mean((pos[k:, :2] - setpoint[:len(pos) - k, :2]) ** 2)
    return min(lags, key=err)


def test_the_mellinger_flight_trails_its_setpoints_as_positions_alone_make_it():
    """The shipped Mellinger flight trails its logged setpoints by about kd_xy / kp_xy of the firmware's
    Mellinger gains (0.2 / 0.4 = 0.5 s: a position law given no velocity set-point lags a steady motion by
    kd / kp), so the firmware controllers are given the logged positions alone: flown so, the simulation
    trails them as the real vehicle does and its tracking error is the real one's within the goal's band;
    given the stream's velocity and acceleration (feedforward=True) it trails less and tracks better than
    the real vehicle (on this 2.3 s stretch of the shipped flight; on the whole flights about twice as
    well: the guide)."""
    from mjquad.controllers.crazyflie.params import MellingerParams
    from mjquad.flightdata import load_nanobench
    from mjquad.sim2real import closed_loop
    flight = load_nanobench(SHIPPED / "B9_trefoil_medium_rep1.csv.gz")
    plain, fed = (closed_loop(flight, CF_MODEL, pre_roll=2.0, feedforward=ff)[0] for ff in (None, True))
    assert plain.controller == fed.controller == "cf-mellinger" and plain.status == fed.status == "ok"
    p = MellingerParams()
    lags = [0.01 * k for k in range(0, 101)]
    real = _trailing(plain.t, plain.real_pos, plain.setpoint, lags)
    assert real == pytest.approx(p.kd_xy / p.kp_xy, abs=0.1), real
    assert _trailing(plain.t, plain.sim_pos, plain.setpoint, lags) == pytest.approx(real, abs=0.1)
    assert _trailing(fed.t, fed.sim_pos, fed.setpoint, lags) < 0.6 * real
    assert 0.75 <= plain.ratio <= 1.33 and fed.ratio < 0.85 * plain.ratio, (plain.ratio, fed.ratio)


def test_the_pid_takes_no_feedforward(closed):
    """cf-pid in absolute position mode takes no velocity or acceleration set-point: flown with the
    stream's feed-forward the shipped PID flight is the same, bit for bit."""
    from mjquad.sim2real import closed_loop
    flight, r = closed
    fed = closed_loop(flight, CF_MODEL, pre_roll=2.0, feedforward=True)[0]
    np.testing.assert_array_equal(fed.sim_pos, r.sim_pos)
    np.testing.assert_array_equal(fed.pwm_sim, r.pwm_sim)
