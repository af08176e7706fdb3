"""The take-off calibration (mjquad.sim2real.calibration: thrust level and steady roll and pitch moment),
the per-flight rotor thrust scales of the closed loop (closed_loop(thrust_scale=)) and the per-vehicle
perturbations of the plant that carry them."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjquad.errors import InputError
from mjquad.flightdata import load_nanobench
from mjquad.flightdata.record import Segment
from mjquad.plant import MujocoPlant
from mjquad.plant.perturbations import Perturbation

ROOT = Path(__file__).resolve().parent
SHIPPED = ROOT / "data" / "nanobench"
IDENTIFIED = ROOT.parent / "assets" / "crazyflie21.xml"
CF_MODEL = ROOT / "airframes" / "crazyflie.xml"
LITERATURE = ROOT.parent / "assets" / "crazyflie21_literature.xml"


@pytest.fixture(scope="module")
def slow():
    return load_nanobench(SHIPPED / "B3_figure8_slow_rep1.csv.gz")


def _gears(plant):
    return np.array(plant.model.actuator_gear[:, 2]).reshape(plant.n_vehicles, 4)


def test_a_perturbation_per_vehicle_scales_only_its_vehicle():
    nominal = _gears(MujocoPlant(CF_MODEL, n_vehicles=3))
    each = _gears(MujocoPlant(CF_MODEL, n_vehicles=3,
                              perturbation=[Perturbation(thrust_scale=(1.05, 1.0, 0.9, 1.0)), None, None]))
    np.testing.assert_array_equal(each[1:], nominal[1:])
    np.testing.assert_allclose(each[0], np.array([1.05, 1.0, 0.9, 1.0]) * nominal[0], rtol=1e-15)
    one = _gears(MujocoPlant(CF_MODEL, n_vehicles=3, perturbation=Perturbation(thrust_scale=(0.9,) * 4)))
    np.testing.assert_allclose(one, 0.9 * nominal, rtol=1e-15)
    for bad in ([None, None], [None, 1.0, None], "x"):
        with pytest.raises(InputError, match="one per vehicle"):
            MujocoPlant(CF_MODEL, n_vehicles=3, perturbation=bad)
    for thrust in ((1.0, 1.0), 1.0, (1.0, 1.0, 1.0, float("nan")), ("a",) * 4):
        with pytest.raises(InputError, match="four finite factors"):
            MujocoPlant(CF_MODEL, n_vehicles=3, perturbation=[None, Perturbation(thrust_scale=thrust), None])


def _model_force(flight, rows):
    from mjquad.identification.replay import Replayer
    return Replayer(mujoco.MjModel.from_xml_path(str(IDENTIFIED))).specific_force(flight, rows)[:, 2]


def test_the_take_off_scale_is_the_imus_factor_over_the_take_off_alone(slow):
    """An IMU that reads 1.07 times the model's body-z specific force before the compared stretch and
    anything at all from its start gives the scale 1.07 from exactly the take-off's flying rows."""
    from mjquad.sim2real.calibration import takeoff_calibration
    from mjquad.sim2real.closed_loop import flown_segment
    compared = flown_segment(slow)
    seg = max(slow.segments, key=lambda s: s.duration)
    rows = np.flatnonzero(slow.flying_mask)
    take_off = rows[(rows >= seg.start) & (rows < compared.start)]
    assert len(take_off) > 50                                     # measured: 128 rows, about 1.3 s
    imu = np.array(slow.imu_acc, dtype=float)
    imu[:, 2] = 25.0 * np.sin(np.arange(slow.n))                   # anything, outside the take-off
    imu[take_off, 2] = 1.07 * _model_force(slow, take_off)
    cal = takeoff_calibration(dataclasses.replace(slow, imu_acc=imu), IDENTIFIED)
    assert cal.calibrated and cal.rows == len(take_off)
    assert cal.scale == pytest.approx(1.07, rel=1e-12)
    assert (cal.t_from, cal.t_to) == (slow.t[take_off[0]], slow.t[take_off[-1]])
    assert cal.t_to < compared.t0
    json.dumps(cal.summary())
    # the moment is the residual of motors flown at that scale: against the flight's own calibration it
    # moves by the scales' difference times the motors' mean angular acceleration over the take-off
    from mjquad.identification.replay import Replayer
    from mjquad.validation.rotation import series
    own = takeoff_calibration(slow, IDENTIFIED)
    s = min(series(slow, Replayer(mujoco.MjModel.from_xml_path(str(IDENTIFIED)))), key=lambda s: abs(s.t[0] - seg.t0))
    end = s.t[np.searchsorted(s.t, cal.t_to, side="right") - 1]
    motors = (s.at("A1", [end])[0] - s.at("A1", [s.t[0]])[0]) / (end - s.t[0])
    np.testing.assert_allclose(np.subtract(cal.moment, own.moment), -(1.07 - own.scale) * motors, rtol=1e-9, atol=1e-9)


def test_a_log_that_starts_airborne_is_not_calibrated(slow):
    from mjquad.sim2real.calibration import takeoff_calibration
    from mjquad.sim2real.closed_loop import flown_segment
    compared = flown_segment(slow)
    seg = max(slow.segments, key=lambda s: s.duration)
    airborne = dataclasses.replace(slow, segments=(Segment(compared.start, seg.stop, compared.t0, seg.t1),))
    cal = takeoff_calibration(airborne, IDENTIFIED)
    assert (cal.scale, cal.calibrated, cal.rows) == (1.0, False, 0)
    assert cal.moment == (0.0, 0.0, 0.0) and cal.rotor_scales == (1.0,) * 4
    assert "not calibrated" in cal.reason and cal.summary()["t_from_s"] is None
    flat = np.array(slow.imu_acc, dtype=float)
    flat[:, 2] = 0.0                                               # an IMU that reads nothing
    silent = takeoff_calibration(dataclasses.replace(slow, pwm=np.zeros_like(slow.pwm), imu_acc=flat), IDENTIFIED)
    assert silent.scale == 1.0 and not silent.calibrated


def test_thrust_scale_one_is_the_uncalibrated_flight_and_bad_scales_are_refused(slow):
    from mjquad.sim2real import closed_loop
    plain = closed_loop(slow, CF_MODEL, pre_roll=1.0)[0]
    ones = closed_loop(slow, CF_MODEL, pre_roll=1.0, thrust_scale=[1.0])[0]
    np.testing.assert_array_equal(plain.sim_pos, ones.sim_pos)
    assert plain.thrust_scale == ones.thrust_scale == (1.0,) * 4
    four = closed_loop(slow, CF_MODEL, pre_roll=1.0, thrust_scale=[(1.0, 1.0, 1.0, 1.0)])[0]
    np.testing.assert_array_equal(plain.sim_pos, four.sim_pos)
    for bad in ([1.0, 1.0], [0.0], [-1.0], [float("nan")], "x", 3.0, [(1.0, 1.0)], [(1.0, 1.0, 1.0, -1.0)],
                [[[1.0, 1.0, 1.0, 1.0]]], [np.ones((2, 2))], ["1.0"]):
        with pytest.raises(InputError, match="thrust_scale"):
            closed_loop(slow, CF_MODEL, thrust_scale=bad)


@pytest.fixture(scope="module")
def crashed():
    """The shipped B3_figure8_medium_rep2 (its first 10 s), flown on the identified model without and with
    its take-off calibration."""
    from mjquad.sim2real.blocks import closed_loop_block
    flight = load_nanobench(SHIPPED / "B3_figure8_medium_rep2.csv.gz")
    block, results = closed_loop_block([flight], IDENTIFIED, baseline=LITERATURE, calibration=True)
    return flight, block, results


def test_a_flight_the_model_crashes_flies_with_its_take_off_thrust(crashed):
    """On B3_figure8_medium_rep2 the real vehicle made more thrust per PWM than the model (hindsight scale
    1.064 over the whole flight; it flew at a mean PWM of 59 300 of 65 535): uncalibrated, the simulated
    motors saturate and it crashes inside the compared stretch; with the scale of its own take-off (measured
    1.046) it flies the whole stretch, in the band (measured 1.07)."""
    from mjquad.sim2real.blocks import RATIO_BAND
    flight, block, results = crashed
    e = block["flights"][flight.name]
    assert e["status"] == "crashed" and e["flown"] < 1.0 and e["thrust_scale"] == [1.0] * 4
    c = e["calibrated"]
    assert c["calibration"]["calibrated"] and 1.03 < c["calibration"]["scale"] < 1.06
    assert c["thrust_scale"] == c["calibration"]["rotor_scales"]
    assert c["status"] == "ok" and c["flown"] == 1.0
    assert RATIO_BAND[0] <= c["ratio"] <= RATIO_BAND[1]
    assert results[0].status == "crashed"                        # the block returns the uncalibrated results
    # each model is calibrated on its own: the literature model's map makes about twice the thrust
    from mjquad.sim2real.calibration import takeoff_calibration
    b = e["baseline"]["calibrated"]["calibration"]
    assert b["scale"] == takeoff_calibration(flight, LITERATURE).scale < 0.7 < c["calibration"]["scale"]


def test_the_type_rows_count_a_failure_inside_the_compared_stretch_out_of_band(crashed):
    from mjquad.sim2real.blocks import _type_row, markdown
    flight, block, _ = crashed
    row = block["types"]["cf-pid:figure_eight"]
    assert set(row) == {"model", "model_calibrated", "baseline", "baseline_calibrated"}
    assert block["calibration"] == "take-off"
    assert row["model"]["failed_in_compared"] == 1 and row["model"]["all_in_band"] is False
    assert row["model_calibrated"]["failed_in_compared"] == 0 and row["model_calibrated"]["all_in_band"] is True
    # in the band by its ratio, yet cut short: not in band; a failure after the stretch (flown 1) is
    half = _type_row([{"ratio": 1.0, "flown": 0.5, "status": "crashed"}])
    late = _type_row([{"ratio": 1.0, "flown": 1.0, "status": "crashed"}])
    assert (half["all_in_band"], half["failed"], half["failed_in_compared"]) == (False, 1, 1)
    assert (late["all_in_band"], late["failed"], late["failed_in_compared"]) == (True, 1, 0)
    text = markdown(None, block)
    assert "model, take-off calibration: ratio median" in text and "| cf-pid:figure_eight | 1 |" in text
    assert "| no (1) |" in text and "| yes (0) |" in text
    assert "1 of 1 flights calibrated; thrust scale 1.046-1.046" in text
    json.dumps(block)


def test_validate_refuses_the_calibration_without_the_closed_loop(tmp_path, capsys):
    from mjquad.apps.validate import main
    assert main(["--flights", str(SHIPPED / "B3_figure8_slow_rep1.csv.gz"), "--take-off-calibration",
                 "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "--take-off-calibration" in err and "--closed-loop" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_the_rotor_differential_of_a_moment_by_hand():
    """On the symmetric test airframe (27 g, rotors at +-32.5 mm, J = diag(2.4, 2.4, 3.4) 1e-5 kg m^2): the
    least-norm differential of a moment lies in the span of the rotors' y and x sign patterns (both sum to
    zero), a = Jxx c_x / (4 |y| T), b = -Jyy c_y / (4 |x| T), T = m g / 4 per rotor."""
    from mjquad.sim2real.calibration import rotor_differential
    model = mujoco.MjModel.from_xml_path(str(CF_MODEL))
    c = np.array([10.0, -20.0, 3.0])                     # the yaw part is left out
    T = 0.027 * 9.81 / 4
    a, b = 2.4e-5 * c[0] / (4 * 0.0325 * T), -2.4e-5 * c[1] / (4 * 0.0325 * T)
    sgn_y, sgn_x = np.array([-1, -1, 1, 1]), np.array([1, -1, -1, 1])     # M1 front right .. M4 front left
    np.testing.assert_allclose(rotor_differential(model, c), a * sgn_y + b * sgn_x, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(rotor_differential(model, np.zeros(3)), 0.0, atol=1e-15)


def test_the_take_off_moment_is_the_rate_change_the_motors_do_not_make(slow):
    """Vicon's body rate given an extra rate growing at c rad/s^2 from the take-off's start (small enough
    to leave the end of the take-off where it was: under 0.15 rad/s added by then): the calibrated moment
    grows by c (up to the gyroscopic term the changed rate adds to the motors' part), and the rotor scales
    make it about x and y at hover."""
    from mjquad.sim2real.calibration import rotor_differential, takeoff_calibration
    seg = max(slow.segments, key=lambda s: s.duration)
    c = np.array([0.08, -0.06, 0.0])
    spun = dataclasses.replace(slow, omega=np.asarray(slow.omega, float) + np.outer(slow.t - seg.t0, c))
    base, moved = takeoff_calibration(slow, IDENTIFIED), takeoff_calibration(spun, IDENTIFIED)
    assert base.calibrated and moved.calibrated and (base.rows, base.t_to) == (moved.rows, moved.t_to)
    np.testing.assert_allclose(np.subtract(moved.moment, base.moment), c, atol=2e-3)
    model = mujoco.MjModel.from_xml_path(str(IDENTIFIED))
    d = rotor_differential(model, moved.moment)
    np.testing.assert_allclose(moved.rotor_scales, moved.scale * (1 + d), rtol=1e-12)
    assert abs(np.sum(d)) < 1e-12 and np.abs(d).max() < 0.2
    summary = moved.summary()
    assert summary["moment_radps2"] == list(moved.moment) and len(summary["rotor_scales"]) == 4


def test_nothing_at_or_after_the_compared_stretchs_start_informs_the_calibration(slow):
    """Every logged stream after the compared stretch's first row (the still sample that ends the take-off)
    replaced by nonsense: the calibration, its moment included, is the same to the last bit; a short
    earlier segment does not move it either (the moment is the longest segment's)."""
    from mjquad.sim2real.calibration import takeoff_calibration
    from mjquad.sim2real.closed_loop import flown_segment
    compared = flown_segment(slow)
    after = np.arange(slow.n) > compared.start
    rng = np.random.default_rng(0)
    junk = {}
    for name in ("pos", "vel", "quat", "omega", "imu_acc", "pwm", "vbat"):
        a = np.array(getattr(slow, name), dtype=float)
        a[after] = rng.uniform(0.5, 2.0, a[after].shape) * (60000.0 if name == "pwm" else 1.0)
        junk[name] = a
    base, moved = takeoff_calibration(slow, IDENTIFIED), takeoff_calibration(dataclasses.replace(slow, **junk), IDENTIFIED)
    assert base.calibrated and moved == base
    seg = max(slow.segments, key=lambda s: s.duration)
    assert seg.start >= 40                                          # measured: row 395, 3.95 s
    early = Segment(seg.start - 40, seg.start - 10, float(slow.t[seg.start - 40]), float(slow.t[seg.start - 11]))
    two = dataclasses.replace(slow, segments=(early,) + tuple(slow.segments))
    assert takeoff_calibration(two, IDENTIFIED).moment == base.moment


def test_each_flight_flies_its_own_scale_whatever_the_batches():
    """A Mellinger flight and a PID flight are flown in separate batches; each gets its own factors, as it
    would alone (bit for bit)."""
    from mjquad.sim2real import closed_loop
    mell = load_nanobench(SHIPPED / "B9_trefoil_medium_rep1.csv.gz")
    pid = load_nanobench(SHIPPED / "B3_figure8_slow_rep1.csv.gz")
    both = closed_loop([mell, pid], CF_MODEL, pre_roll=1.0, thrust_scale=[1.0, (1.03, 0.98, 1.0, 1.01)])
    alone = closed_loop(pid, CF_MODEL, pre_roll=1.0, thrust_scale=[(1.03, 0.98, 1.0, 1.01)])[0]
    plain = closed_loop(mell, CF_MODEL, pre_roll=1.0)[0]
    assert both[1].thrust_scale == (1.03, 0.98, 1.0, 1.01) and both[0].thrust_scale == (1.0,) * 4
    np.testing.assert_array_equal(both[1].sim_pos, alone.sim_pos)
    np.testing.assert_array_equal(both[0].sim_pos, plain.sim_pos)


def test_validate_flies_the_calibration_it_is_asked_for(tmp_path):
    from mjquad.apps.validate import main
    out = tmp_path / "v"
    assert main(["--flights", str(SHIPPED / "B3_figure8_slow_rep1.csv.gz"), "--closed-loop", "--take-off-calibration",
                 "--baseline-model", "none", "--no-translational", "--no-figures", "--every", "5",
                 "--out", str(out)]) == 0
    block = json.loads((out / "validation.json").read_text())["closed_loop"]
    e = block["flights"]["B3_figure8_slow_rep1"]
    assert block["calibration"] == "take-off" and e["calibrated"]["calibration"]["calibrated"]
    assert e["calibrated"]["thrust_scale"] == e["calibrated"]["calibration"]["rotor_scales"] != e["thrust_scale"]
    assert "model, take-off calibration" in (out / "report.md").read_text()
