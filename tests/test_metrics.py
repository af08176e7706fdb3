"""Metrics against closed forms: first-order decay, second-order step responses, MODEL_AND_CONTROL.md §8."""
import json

import numpy as np
import pytest
from scipy.optimize import brentq

from mjquad.errors import InputError
from mjquad.sim import FlightLog
from mjquad.sim import metrics as M
from mjquad.vehicle import state as S

HOVER = 225.678     # rad/s; any value: the synthetic logs are built around it


def second_order_error(t, a, b):
    """Analytic e(t) of e'' + a e' + b e = 0 with e(0) = 1, e'(0) = 0 (a unit step from rest)."""
    sigma, disc = a / 2.0, a * a / 4.0 - b
    if disc < 0:
        wd = np.sqrt(-disc)
        return np.exp(-sigma * t) * (np.cos(wd * t) + sigma / wd * np.sin(wd * t))
    if disc == 0:
        return np.exp(-sigma * t) * (1.0 + sigma * t)
    r1, r2 = -sigma + np.sqrt(disc), -sigma - np.sqrt(disc)
    return (r2 * np.exp(r1 * t) - r1 * np.exp(r2 * t)) / (r2 - r1)


def make_log(time, errors, references, *, omegas=None, saturated=None, wrap_yaw=True):
    """A FlightLog whose channel errors are exactly ``errors`` (T, 6) on ``references`` (T, 6)."""
    T = len(time)
    state = np.zeros((T, 12))
    actual = references - errors
    if wrap_yaw:
        actual[:, 2] = S.wrap_angle(actual[:, 2])
    state[:, S.CHANNEL_INDEX] = actual
    ref = np.zeros((T, 6, 3))
    ref[:, :, 0] = references
    return FlightLog(
        time=time, state=state, reference=ref, wrench_cmd=np.zeros((T, 4)), wrench_applied=np.zeros((T, 4)),
        omegas=np.full((T, 4), HOVER) if omegas is None else omegas,
        omegas_actual=np.full((T, 4), HOVER), saturated=np.zeros(T, bool) if saturated is None else saturated,
        gains=np.full((T, 8), 4.0), lyapunov=np.zeros((T, 4)), status="ok", reason="", t_fail=np.nan,
        dt_control=float(time[1] - time[0]), dt_physics=float(time[1] - time[0]))


# ---------------------------------------------------------------- first order: e = exp(-t)

def test_first_order_closed_forms():
    T, dt = 8.0, 1e-3
    t = np.arange(round(T / dt) + 1) * dt
    e = np.exp(-t)
    m = M.channel_metrics(t, e, np.ones_like(t))
    ise = 0.5 * (1 - np.exp(-2 * T))
    assert m["ise"] == pytest.approx(ise, abs=1e-6)
    assert m["iae"] == pytest.approx(1 - np.exp(-T), abs=1e-6)
    assert m["itae"] == pytest.approx(1 - (1 + T) * np.exp(-T), abs=1e-6)
    assert m["rms"] == pytest.approx(np.sqrt(ise / T), abs=1e-6)
    assert m["max_abs"] == 1.0
    assert m["overshoot"] == 0.0
    # progress 1 - e^-t reaches 10 % at ln(10/9) and 90 % at ln 10; |e| = 0.02 at ln 50
    assert m["rise_time_s"] == pytest.approx(np.log(9.0), abs=1e-6)
    assert m["settling_time_s"] == pytest.approx(np.log(50.0), abs=1e-6)


def test_vectorised_core_shapes_and_values():
    """(N, T, C) -> (N, C) equals the closed form of exp(-a t) for every (vehicle, channel)."""
    T, dt = 6.0, 1e-3
    t = np.arange(round(T / dt) + 1) * dt
    rates = np.array([[0.5, 1.0], [2.0, 3.0], [4.0, 0.25]])          # (N=3, C=2)
    E = np.exp(-rates[:, None, :] * t[None, :, None])               # (3, T, 2)
    got = M.ise(t, E)
    assert got.shape == (3, 2)
    np.testing.assert_allclose(got, (1 - np.exp(-2 * rates * T)) / (2 * rates), atol=1e-5)
    np.testing.assert_allclose(M.iae(t, -E), (1 - np.exp(-rates * T)) / rates, atol=1e-5)
    itae = (1 - (1 + rates * T) * np.exp(-rates * T)) / rates ** 2
    np.testing.assert_allclose(M.itae(t, E), itae, atol=1e-5)
    np.testing.assert_allclose(M.rms(t, E) ** 2 * T, got, rtol=1e-12)
    np.testing.assert_array_equal(M.max_abs(t, -E), np.ones((3, 2)))
    # one vehicle's row of the batch is the same computation as that vehicle alone
    np.testing.assert_array_equal(M.ise(t, E[1]), got[1])
    # a NaN row (a failed vehicle) propagates only to its own vehicle
    E[2, 100:] = np.nan
    out = M.ise(t, E)
    assert np.isnan(out[2]).all() and np.isfinite(out[:2]).all()


def test_bad_shapes_are_input_errors():
    t = np.linspace(0, 1, 11)
    with pytest.raises(InputError, match="shape"):
        M.ise(t, np.zeros(11))
    with pytest.raises(InputError, match="T = 11"):
        M.ise(t, np.zeros((10, 2)))
    with pytest.raises(InputError, match="increasing"):
        M.ise(t[::-1], np.zeros((11, 1)))


# ---------------------------------------------------------------- second order

def test_underdamped_overshoot_rise_settling():
    zeta, wn = 0.3, 2.0
    a, b = 2 * zeta * wn, wn ** 2
    t = np.linspace(0.0, 20.0, 200001)
    e = second_order_error(t, a, b)
    m = M.channel_metrics(t, e, np.ones_like(t))
    assert m["overshoot"] == pytest.approx(np.exp(-zeta * np.pi / np.sqrt(1 - zeta ** 2)), abs=1e-8)
    # independent oracles by root finding on the analytic e(t); extrema at n pi / wd
    wd, sigma = wn * np.sqrt(1 - zeta ** 2), zeta * wn
    def f(x, lvl):
        return second_order_error(x, a, b) - lvl
    rise = brentq(f, 0, np.pi / wd, args=(0.1,)) - brentq(f, 0, np.pi / wd, args=(0.9,))
    assert m["rise_time_s"] == pytest.approx(rise, abs=1e-7)
    n_last = int(np.floor(np.log(1 / M.SETTLING_BAND) * wd / (sigma * np.pi)))   # last |extremum| > 2 %
    edge = M.SETTLING_BAND * (-1) ** n_last
    settle = brentq(f, n_last * np.pi / wd, (n_last + 1) * np.pi / wd, args=(edge,))
    assert m["settling_time_s"] == pytest.approx(settle, abs=1e-7)
    # the envelope exp(-sigma t)/sqrt(1 - zeta^2) bounds it from above
    assert settle < np.log(1 / (M.SETTLING_BAND * np.sqrt(1 - zeta ** 2))) / sigma


@pytest.mark.parametrize("ka, kb, table", [(1, 1, 0.75), (2, 2, 0.525), (3, 3, 0.38333), (1, 3, 0.625),
                                           (2, 4, 0.41667)])
def test_backstepping_unit_step_ise(ka, kb, table):
    """§4.2/§8: e'' + (ka+kb) e' + (1 + ka kb) e = 0 from rest, sampled finely, integrated by metrics."""
    a, b = ka + kb, 1 + ka * kb
    t = np.linspace(0.0, 30.0, 300001)
    got = M.ise(t, second_order_error(t, a, b)[:, None])[0]
    assert got == pytest.approx((b + a * a) / (2 * a * b), abs=1e-8)
    assert got == pytest.approx(table, abs=5e-6)


def test_held_channel_and_never_settling():
    t = np.linspace(0.0, 2.0, 201)
    held = M.channel_metrics(t, np.zeros_like(t), np.zeros_like(t))
    assert held["ise"] == 0.0 and held["overshoot"] is None and held["rise_time_s"] is None
    assert held["settling_time_s"] is None
    slow = M.channel_metrics(t, np.exp(-0.1 * t), np.ones_like(t))      # still at 82 % at the end
    assert slow["rise_time_s"] is None and slow["settling_time_s"] is None
    assert slow["overshoot"] == 0.0 and slow["ise"] > 0
    # a step that arrives at t0 > 0: progress and band are measured from where the output started
    step = (t >= 0.5).astype(float)
    e = step * np.exp(-10.0 * np.clip(t - 0.5, 0, None))
    late = M.channel_metrics(t, e, step)
    assert late["settling_time_s"] == pytest.approx(0.5 + np.log(50.0) / 10.0, abs=2e-3)
    assert late["rise_time_s"] == pytest.approx(np.log(9.0) / 10.0, abs=2e-3)
    # a tracked trajectory (a ramp) and a staircase of two steps are not steps: no step metrics
    ramp = M.channel_metrics(t, np.full_like(t, 0.01), 0.5 * t)
    stairs = M.channel_metrics(t, e, step + (t >= 1.5))
    for m in (ramp, stairs):
        assert m["ise"] > 0 and m["overshoot"] is None and m["rise_time_s"] is None
        assert m["settling_time_s"] is None


# ---------------------------------------------------------------- FlightLog

def _synthetic(T=12.0, dt=1e-3):
    t = np.arange(round(T / dt) + 1) * dt
    err = np.zeros((len(t), 6))
    ref = np.zeros((len(t), 6))
    ref[:, 0], err[:, 0] = 1.0, np.exp(-t)                                # roll: first order
    ref[:, 1], err[:, 1] = -0.5, -0.5 * second_order_error(t, 1.2, 4.0)  # pitch: negative step
    ref[:, 2], err[:, 2] = 3.1, -0.0832 * np.exp(-t)    # yaw across the +-pi seam: actual starts at -3.1
    ref[:, 3], err[:, 3] = 2.0, second_order_error(t, 4.0, 4.0)          # z: critically damped, 1 m
    return t, err, ref


def test_flight_metrics_structure_and_values():
    t, err, ref = _synthetic()
    n = len(t)
    dev = np.array([1.0, -2.0, 3.0, 0.0])
    sat = np.zeros(n, bool)
    sat[: n // 4] = True
    log = make_log(t, err, ref, omegas=HOVER + np.tile(dev, (n, 1)), saturated=sat)
    assert abs(log.state[0, S.PSI] + 3.1) < 1e-3            # stored wrapped, error is small
    out = M.flight_metrics(log, hover_speed=HOVER)
    json.dumps(out, allow_nan=False)
    assert set(out) == {"metrics", "position_rms_m", "saturation_fraction", "effort", "effort_per_rotor"}
    assert tuple(out["metrics"]) == S.CHANNEL_NAMES
    for c in S.CHANNEL_NAMES:
        assert tuple(out["metrics"][c]) == M.CHANNEL_KEYS
    np.testing.assert_allclose(log.errors, err, atol=1e-14)
    for i, c in enumerate(S.CHANNEL_NAMES):   # each channel is exactly channel_metrics of its error
        assert out["metrics"][c] == M.channel_metrics(t, log.errors[:, i], ref[:, i])
    phi, theta, psi, z = (out["metrics"][c] for c in ("phi", "theta", "psi", "z"))
    assert phi["rise_time_s"] == pytest.approx(np.log(9.0), abs=1e-6)
    zeta = 1.2 / (2 * 2.0)
    assert theta["overshoot"] == pytest.approx(np.exp(-zeta * np.pi / np.sqrt(1 - zeta ** 2)), abs=1e-6)
    assert psi["max_abs"] == pytest.approx(0.0832, abs=1e-12)              # not 2 pi - 0.0832
    assert psi["settling_time_s"] == pytest.approx(np.log(50.0), abs=1e-6)
    assert z["overshoot"] == 0.0 and z["ise"] == pytest.approx((4 + 16) / (2 * 4 * 4), abs=1e-6)
    assert all(out["metrics"][c][k] is None for c in ("x", "y")
               for k in ("overshoot", "rise_time_s", "settling_time_s"))
    assert out["position_rms_m"] == pytest.approx(np.sqrt(z["ise"] / t[-1]), rel=1e-12)
    assert out["saturation_fraction"] == pytest.approx((n // 4) / n, abs=1e-15)
    assert out["effort_per_rotor"] == pytest.approx(np.abs(dev), abs=1e-9)
    assert out["effort"] == pytest.approx(np.sqrt(np.mean(dev ** 2)), abs=1e-9)


def test_effort_of_a_sinusoid_and_the_hover_default():
    t = np.linspace(0.0, 4.0, 4001)                          # 4 whole periods of 1 Hz
    om = HOVER + 5.0 * np.sin(2 * np.pi * t)[:, None] * np.ones(4)
    log = make_log(t, np.zeros((len(t), 6)), np.zeros((len(t), 6)), omegas=om)
    assert M.flight_metrics(log, hover_speed=HOVER)["effort"] == pytest.approx(5 / np.sqrt(2), rel=1e-5)
    log.meta["hover_speed"] = HOVER + 1.0                    # a constant offset adds in quadrature
    assert M.flight_metrics(log)["effort"] == pytest.approx(np.sqrt(12.5 + 1.0), rel=1e-5)


def test_failed_flight_is_measured_up_to_its_last_finite_row():
    t, err, ref = _synthetic(T=4.0)
    log = make_log(t, err, ref)
    log.state[2001:] = np.nan
    out = M.flight_metrics(log, hover_speed=HOVER)
    json.dumps(out, allow_nan=False)
    assert out["metrics"]["phi"] == M.channel_metrics(t[:2001], log.errors[:2001, 0], ref[:2001, 0])
    assert out["metrics"]["phi"]["ise"] == pytest.approx(0.5 * (1 - np.exp(-4.0)), abs=1e-6)
    log.state[1:] = np.nan
    short = M.flight_metrics(log, hover_speed=HOVER)
    assert short["effort"] is None and short["metrics"]["z"]["ise"] is None


def test_batch_log_is_refused():
    t, err, ref = _synthetic(T=0.5)
    log = make_log(t, err, ref)
    log.state = log.state[None]
    with pytest.raises(InputError, match="vehicle"):
        M.flight_metrics(log)


def test_real_roll_step_matches_section_8():
    """§8: ideal plant, RK4 dt = 1e-3 with zero-order hold, gains 4: roll ISE 0.29736."""
    from mjquad.controllers import BacksteppingController
    from mjquad.plant import AnalyticPlant
    from mjquad.references import get_scenario
    from mjquad.sim import simulate

    plant = AnalyticPlant(ideal=True)
    log = simulate(plant, BacksteppingController(plant.params, (4,) * 8), get_scenario("step-roll"),
                   control_rate=1000)
    assert log.ok
    out = M.flight_metrics(log, hover_speed=plant.params.hover_speed)
    phi = out["metrics"]["phi"]
    assert phi["ise"] == pytest.approx(0.29736, abs=1e-4)
    # the sampled loop is within a few control periods of the continuous closed loop (4, 4)
    def f(x, lvl):
        return second_order_error(x, 8.0, 17.0) - lvl
    rise = brentq(f, 0, 2, args=(0.1,)) - brentq(f, 0, 2, args=(0.9,))
    assert phi["rise_time_s"] == pytest.approx(rise, abs=5e-3)
    assert phi["settling_time_s"] == pytest.approx(brentq(f, 0.1, 3, args=(M.SETTLING_BAND,)), abs=5e-3)
    assert phi["overshoot"] < 1e-3
    assert all(out["metrics"][c]["rise_time_s"] is None for c in ("theta", "psi", "z", "x", "y"))
    assert out["saturation_fraction"] == 0.0
    assert 0 < out["effort"] < plant.params.hover_speed
