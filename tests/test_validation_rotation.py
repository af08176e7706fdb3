"""The rotation diagnosis of the validation (mjquad.validation.rotation) against oracles: a model's own
noise-free flight (its motors explain the motion: no extra moment, a slope of 1), for the shipped model, one
with its centre of mass off the body origin and a rotated, unequal inertia, and one without motor lag; a
flight flown with the centre of mass moved by a known offset (the moment that adds is thrust x offset /
inertia, found as the flight's constant); a flight flown with a known moment linear in the body velocity
(D found, and the velocity column removing the error); several segments (each its own); causality (the
preceding second's constant does not see the future); the constant-rate column against the validation's
own baseline; the velocity-moment fit and slope against samples made with known coefficients; the
report's section from a hand-made block."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjquad.flightdata import Segment
from mjquad.identification.problem import window_starts
from mjquad.identification.replay import Replayer
from mjquad.identification.synthetic import fly_synthetic
from mjquad.validation import report, rotation
from mjquad.validation.metrics import quat_mul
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


def _distorted():
    """The shipped model with its centre of mass at (1, -0.5, 0) mm and a full, unequal inertia (principal
    axes rotated off the body's)."""
    spec = mujoco.MjSpec.from_file(str(MODEL))
    b = spec.body("cf")
    b.inertia = [0.0, 0.0, 0.0]
    b.fullinertia = [1.6e-5, 2.8e-5, 4.0e-5, 2e-6, -1e-6, 1.5e-6]
    b.explicitinertial = True
    b.ipos = [0.001, -0.0005, 0.0]
    return spec.compile()


def _no_lag():
    spec = mujoco.MjSpec.from_file(str(MODEL))
    for a in spec.actuators:
        a.dyntype = mujoco.mjtDyn.mjDYN_NONE
        a.dynprm[0] = 0.0
    m = spec.compile()
    assert m.na == 0
    return m


@pytest.mark.parametrize("which", ["shipped", "distorted", "no lag"])
def test_the_model_explains_its_own_flight(model, which):
    """On the model's own noise-free flight, the linearised open-loop attitude error is a small part of
    the constant rate's at every horizon, no constant moment is left and the slow moment's slope is 1
    about every axis."""
    m = {"shipped": model, "distorted": _distorted(), "no lag": _no_lag()}[which]
    assert which != "distorted" or (np.abs(m.body_iquat[1] - [1, 0, 0, 0]).max() > 0.1
                                    and np.linalg.norm(m.body_ipos[1]) > 1e-3)
    f = fly_synthetic(m, duration=6.0, seed=3, excitation=0.2)
    rot, _ = _diagnose(f, m)
    for h in H:
        assert _rms(rot.errors["model"][h]) < 0.03 * _rms(rot.errors["constant_rate"][h]), h
    assert np.all(np.abs(rot.flight_moment) < 0.05), rot.flight_moment
    np.testing.assert_allclose(rotation.slow_slope([rot]), 1.0, atol=0.02)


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
    iyy = float(model.body_inertia[body][1])               # the shipped model's principal axes are the body's
    assert np.allclose(model.body_iquat[body], [1, 0, 0, 0])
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
        rots.append(rotation.FlightRotation(errors={}, vterm={}, flight_moment=fm, past_moment=np.zeros((0, 3)),
                                            samples=samples))
        consts.append(c)
        rots.append(rotation.FlightRotation(errors={}, vterm={}, flight_moment=np.zeros(3), past_moment=np.zeros((0, 3)),
                                            samples={"measured": measured, "motors": motors, "vel": v}))
    got, cs = rotation.fit_velocity_moment(rots[::2])
    np.testing.assert_allclose(got, D, atol=0.01)
    for c, want in zip(cs, consts):
        np.testing.assert_allclose(c, want, atol=0.01)
    np.testing.assert_allclose(rotation.slow_slope(rots[1::2]), [0.3, 0.3, 0.3], atol=1e-9)


def test_a_moment_linear_in_the_body_velocity_is_found(model):
    """Flown with an extra body moment J D v_b (MuJoCo's passive callback: D known, v_b the body-frame
    velocity), diagnosed with the shipped model: D's two lateral terms come back within 6 % (the diagnosis's
    own floor on a noise-free flight is about 0.25 rad/s^2), the same when the whole flight is turned 90
    degrees about the vertical (a body-frame moment), and the velocity column removes most of the error the
    model leaves."""
    D = np.array([[0.0, 12.0, 0.0], [-14.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    body = int(model.site_bodyid[0])
    J = np.diag(model.body_inertia[body])

    def passive(m, d):
        R = d.xmat[body].reshape(3, 3)
        d.qfrc_passive[3:6] += J @ (D @ (R.T @ d.qvel[0:3]))     # a free joint's rotational dofs: body frame

    mujoco.set_mjcb_passive(passive)
    try:
        f = fly_synthetic(model, duration=10.0, seed=7, excitation=0.4, z_excitation=0.3)
    finally:
        mujoco.set_mjcb_passive(None)
    rot, _ = _diagnose(f, model)
    got, _ = rotation.fit_velocity_moment([rot])
    assert got[0, 1] == pytest.approx(12.0, rel=0.06) and got[1, 0] == pytest.approx(-14.0, rel=0.06), got
    Rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    qz = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    turned = dataclasses.replace(f, pos=np.asarray(f.pos) @ Rz.T, vel=np.asarray(f.vel) @ Rz.T,
                                 quat=quat_mul(np.broadcast_to(qz, np.shape(f.quat)), np.asarray(f.quat)))
    again, _ = rotation.fit_velocity_moment([_diagnose(turned, model)[0]])
    np.testing.assert_allclose(again, got, atol=1e-6)
    pooled, _ = rotation.summarise([rot], H)
    att = pooled["attitude_rmse_rad"]
    for h in ("0.25", "0.5"):
        assert att[h]["velocity_moment"] < 0.1 * att[h]["model"], (h, att[h])


def test_each_segment_is_its_own_and_the_past_moment_is_causal(model):
    """A flight split into two segments: the second's windows score as that segment alone does (and its
    first windows have no past moment yet); the preceding second's constant of a window does not change when
    the flight after the window's start does."""
    moved, _ = _moved(0.001)
    f = fly_synthetic(moved, duration=7.0, seed=8, excitation=0.15)
    s0 = f.segments[0]
    cut = s0.start + 300
    a = Segment(s0.start, cut, float(f.t[s0.start]), float(f.t[cut - 1]))
    b = Segment(cut + 20, s0.stop, float(f.t[cut + 20]), float(f.t[s0.stop - 1]))
    two = dataclasses.replace(f, segments=(a, b))
    rot, t0 = _diagnose(two, model)
    alone, t1 = _diagnose(dataclasses.replace(f, segments=(b,)), model)
    second = t0 >= b.t0
    assert second.sum() == len(t1) > 10 and (~second).sum() > 10
    np.testing.assert_array_equal(t0[second], t1)
    for h in H:
        np.testing.assert_allclose(rot.errors["model"][h][second], alone.errors["model"][h], atol=1e-12)
        np.testing.assert_allclose(rot.errors["past_moment"][h][second], alone.errors["past_moment"][h],
                                   atol=1e-12)
    assert np.all(rot.past_moment[second][t0[second] < b.t0 + rotation.MIN_PAST_S] == 0.0)
    # the future changed from T on: every window starting before T keeps its causal constant
    T = float(f.t[s0.start + 450])
    omega = np.array(f.omega)
    omega[f.t >= T] += 1.0
    later = dataclasses.replace(f, omega=omega)
    r1, _ = _diagnose(f, model)
    r2, tt = _diagnose(later, model)
    before = tt <= T - 0.02
    assert before.sum() > 10
    np.testing.assert_array_equal(r1.past_moment[before], r2.past_moment[before])
    assert not np.allclose(r1.past_moment[~before], r2.past_moment[~before])


def test_the_report_section_says_what_the_numbers_say():
    """rotation_lines prints the block's numbers; the sentence that the motors' slow moment is balanced by
    one the model lacks only when the roll and pitch slopes are small, and the drag's side only from D's
    signs."""
    kinds = {k: 0.1 for k in rotation.KINDS}
    block = {"attitude_rmse_rad": {h: kinds for h in ("0.1", "0.25", "0.5")}, "past_s": 1.0, "smooth_s": 0.2,
             "slow_moment_slope": [0.03, 0.02, 0.3], "flight_moment_mean_radps2": [1.5, -9.7, 0.2],
             "flight_moment_std_radps2": [5.0, 9.5, 1.0],
             "velocity_moment_radps2_per_mps": [[0, 13.3, 0], [-15.2, 0, 0], [0, 0, 0]]}
    pooled = {"rotation": block, "horizons": {h: {"attitude_rmse_rad": 0.2} for h in ("0.1", "0.25", "0.5")}}
    text = "\n".join(report.rotation_lines(pooled))
    for piece in ("0.030 about body x", "-9.70", "9.50", "13.30", "-15.20", "above the centre of mass",
                  "mostly balanced"):
        assert piece in text, piece
    block["slow_moment_slope"] = [0.97, 1.01, 1.0]
    block["velocity_moment_radps2_per_mps"] = [[0, 13.3, 0], [15.2, 0, 0], [0, 0, 0]]
    text = "\n".join(report.rotation_lines(pooled))
    assert "mostly balanced" not in text and "centre of mass" not in text
    assert report.rotation_lines({"horizons": {}}) == []
