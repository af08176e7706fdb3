"""The rotation diagnosis of the validation (mjquad.validation.rotation) against oracles: a model's own
noise-free flight (its motors explain the motion: no extra moment, a slope of 1), a flight flown with the
centre of mass moved by a known offset (the moment that adds is thrust x offset / inertia, found as the
flight's constant), the constant-rate column against the validation's own baseline, and the velocity-moment
fit and slope against samples made with known coefficients."""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjquad.identification.problem import window_starts
from mjquad.identification.replay import Replayer
from mjquad.identification.synthetic import fly_synthetic
from mjquad.validation import rotation
from mjquad.validation.run import summarise, validate_flight

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "assets" / "crazyflie21.xml"
H = (0.1, 0.25, 0.5)


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(MODEL))


def _diagnose(flight, model):
    t0 = window_starts(flight, length=max(H), stride=0.1)
    return rotation.flight_rotation(flight, Replayer(model), t0, H), t0


def _rms(e):
    return float(np.sqrt(np.mean(np.sum(e * e, axis=1))))


def _moved(dx: float):
    """The shipped model with its centre of mass moved dx m along body x, and the vehicle body's id."""
    moved = mujoco.MjModel.from_xml_path(str(MODEL))
    body = int(moved.site_bodyid[0])
    moved.body_ipos[body] = moved.body_ipos[body] + np.array([dx, 0.0, 0.0])
    moved.body_sameframe[body] = 0            # else MuJoCo keeps the inertial frame at the body's own
    return moved, body


def test_the_model_explains_its_own_flight(model):
    """On the model's own noise-free flight, the linearised open-loop attitude error is a small part of
    the constant rate's at every horizon, no constant moment is left and the slow moment's slope is 1."""
    f = fly_synthetic(model, duration=6.0, seed=3, excitation=0.2)
    rot, _ = _diagnose(f, model)
    for h in H:
        assert _rms(rot.errors["model"][h]) < 0.05 * _rms(rot.errors["constant_rate"][h]), h
    assert np.all(np.abs(rot.flight_moment) < 0.05), rot.flight_moment
    slope = rotation.slow_slope([rot])
    assert slope[0] == pytest.approx(1.0, abs=0.03) and slope[1] == pytest.approx(1.0, abs=0.03), slope


def test_a_moved_centre_of_mass_is_found_as_the_flights_constant_moment(model):
    """Flown with the centre of mass 1.5 mm along body x (the thrust then makes a pitch moment T dx about
    it), diagnosed with the shipped model: the flight's constant moment about y is mean(T) dx / Iyy
    (hand-computed from the flight's own thrust), and taking it, or the preceding second's, removes most of
    the error that growing moment makes."""
    dx = 0.0015
    moved, body = _moved(dx)
    f = fly_synthetic(moved, duration=6.0, seed=4, excitation=0.1)
    rot, t0 = _diagnose(f, model)
    rep = Replayer(model)
    thrust = rep.motors.thrust(f, f.t).sum(axis=1)         # N: every motor's commanded thrust, summed
    iyy = rotation.inertia(model, body)[1, 1]
    want = float(np.mean(thrust)) * dx / iyy              # rad/s^2 about +y: (-dx, 0, 0) x (0, 0, T) = (0, T dx, 0)
    assert want > 5.0
    assert rot.flight_moment[1] == pytest.approx(want, rel=0.05)
    assert abs(rot.flight_moment[0]) < 0.05 * want and abs(rot.flight_moment[2]) < 0.05 * want
    for h in (0.25, 0.5):
        base = _rms(rot.errors["model"][h])
        assert _rms(rot.errors["flight_moment"][h]) < 0.1 * base, h
        late = t0 >= f.segments[0].t0 + rotation.PAST_S
        assert _rms(rot.errors["past_moment"][h][late]) < 0.1 * _rms(rot.errors["model"][h][late]), h


def test_the_constant_rate_column_is_the_validations_baseline_and_the_blocks_are_written(model):
    """Linearised, constant body rate is the validation's constant-rate baseline to first order (within
    5 % at 0.25 s on an excited flight), and so is the replay where its error is small (a flight flown with
    the centre of mass 0.5 mm off, noise-free: the linearised error has no attitude noise in it);
    validate_flight carries the diagnosis and summarise writes the rotation blocks, per flight and pooled,
    over every kind and horizon."""
    f = fly_synthetic(_moved(0.0005)[0], duration=5.0, seed=5, excitation=0.2)
    res = validate_flight(f, {"model": Replayer(model)}, horizons=H, translational=False)
    s = summarise([res], baseline_model=None, horizons=H)
    att = s["pooled"]["rotation"]["attitude_rmse_rad"]
    assert set(att) == {"0.1", "0.25", "0.5"} and all(set(v) == set(rotation.KINDS) for v in att.values())
    assert att["0.25"]["constant_rate"] == pytest.approx(
        s["pooled"]["horizons"]["0.25"]["baseline_constant_velocity"]["attitude_rmse_rad"], rel=0.05)
    # the replay (MuJoCo) and its linearisation agree where the error is small
    assert att["0.1"]["model"] == pytest.approx(s["pooled"]["horizons"]["0.1"]["attitude_rmse_rad"], rel=0.1)
    assert att["0.1"]["model"] > 0.003
    assert s["flights"][0]["rotation"]["attitude_rmse_rad"] == att
    assert len(s["pooled"]["rotation"]["velocity_moment_radps2_per_mps"]) == 3


def test_the_velocity_moment_and_the_slope_are_recovered_from_known_samples():
    """Samples made with a known D (3 x 3), per-flight constants and noise: the fit returns D and each
    flight's constant; the slow slope is the factor the measured acceleration was made with."""
    rng = np.random.default_rng(0)
    D = np.array([[0.5, 13.0, 0.0], [-15.0, 0.2, 0.0], [0.0, 0.0, -0.3]])
    rots, consts = [], []
    for k in range(4):
        v = rng.normal(size=(600, 3)) + rng.normal(size=3)
        motors = rng.normal(size=(600, 3)) * 5
        c = rng.normal(size=3) * 8
        measured = 0.3 * motors
        res = v @ D.T + c + 0.01 * rng.normal(size=(600, 3))
        samples = {"measured": motors + res, "motors": motors, "vel": v}
        fm = (res.mean(0))
        rots.append(rotation.FlightRotation(errors={}, vterm={}, flight_moment=fm, samples=samples))
        consts.append(c)
        rots.append(rotation.FlightRotation(errors={}, vterm={}, flight_moment=np.zeros(3),
                                            samples={"measured": measured, "motors": motors, "vel": v}))
    got, cs = rotation.fit_velocity_moment(rots[::2])
    np.testing.assert_allclose(got, D, atol=0.01)
    for c, want in zip(cs, consts):
        np.testing.assert_allclose(c, want, atol=0.01)
    np.testing.assert_allclose(rotation.slow_slope(rots[1::2]), [0.3, 0.3, 0.3], atol=1e-9)
