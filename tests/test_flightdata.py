"""The NanoBench import (mjquad.flightdata): hand-computed rows of a shipped flight (frames,
units, quaternion order), the stream flags, the flying segments, resampling, and every bad-file case as one
line naming the file, the row and the column."""
import gzip
import math
from pathlib import Path

import numpy as np
import pytest

from mjquad.flightdata import COLUMNS, FlightDataError, find_flights, load_nanobench
from mjquad.flightdata.streams import fresh_rows

DATA = Path(__file__).resolve().parent / "data" / "nanobench"
FIG8 = DATA / "B3_figure8_slow_rep1.csv.gz"          # PID controller, from the ground: rest, take-off, flight
MELLINGER = DATA / "B9_trefoil_medium_rep1.csv.gz"   # Mellinger controller, recorded from low altitude, no YAML

#: row 800 of FIG8 (line 802 of the file), copied from the file: the oracle's input
ROW800 = ("1772421682.099862337,0.918267000,0.429970000,1.124968000,0.034216130,-0.005608480,0.006216230,"
          "0.999379390,0.068378000,-0.011636000,0.012042000,0.238993060,-0.305510956,-0.031831907,-0.079970057,"
          "-0.005170644,-0.007279781,-0.005435564,0.007183013,0.992889087,-0.091116966,0.027267674,-0.003320549,"
          "54408.221216586,53591.747421595,55162.026731214,56130.515259945,0.907653195,0.442117459,1.126280133,"
          "0.246217070,-0.290049112,-0.025300589,-0.050819443,-0.076269568,-0.012606408,4.594156284,2.575439638,"
          "0.592781632,0.040186296,-0.022247438,0.006068259,0.998916125,0.977626045,0.205626701,1.000000000,"
          "0.000000000,4.411594857,2.672028687,0.000000000,57986.093379857,3.488329854")
T0 = 1772421674.099759102


@pytest.fixture(scope="module")
def fig8():
    return load_nanobench(FIG8)


def _row():
    return dict(zip(COLUMNS, map(float, ROW800.split(","))))


def test_a_row_by_hand_frames_units_and_quaternion_order(fig8):
    r = _row()
    i = 800
    assert fig8.t[i] == pytest.approx(r["t"] - T0, abs=1e-6) and fig8.t_start == pytest.approx(T0, abs=1e-6)
    x, y, z, w = r["qx"], r["qy"], r["qz"], r["qw"]          # the CSV is scalar-last
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    phi, theta, psi = math.atan2(R[2, 1], R[2, 2]), -math.asin(R[2, 0]), math.atan2(R[1, 0], R[0, 0])
    wb = R.T @ np.array([r["wx_vicon"], r["wy_vicon"], r["wz_vicon"]])    # world rates -> body
    # Euler rates from body rates: eta_dot = W^-1 omega (ZYX)
    p, q, rr = wb
    dphi = p + math.sin(phi) * math.tan(theta) * q + math.cos(phi) * math.tan(theta) * rr
    dtheta = math.cos(phi) * q - math.sin(phi) * rr
    dpsi = (math.sin(phi) * q + math.cos(phi) * rr) / math.cos(theta)
    expect = [phi, dphi, theta, dtheta, psi, dpsi, r["pz"], r["vz"], r["px"], r["vx"], r["py"], r["vy"]]
    np.testing.assert_allclose(fig8.X[i], expect, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fig8.quat[i], np.array([w, x, y, z]) / np.linalg.norm([w, x, y, z]), atol=1e-12)
    np.testing.assert_allclose(fig8.omega[i], wb, atol=1e-12)
    # the CSV's own Euler columns are radians (its README says degrees), ZYX, and agree with the quaternion
    assert (phi, theta, psi) == pytest.approx((r["roll"], r["pitch"], r["yaw"]), abs=2e-6)
    np.testing.assert_allclose(fig8.imu_acc[i], 9.81 * np.array([r["imu_acc_x"], r["imu_acc_y"], r["imu_acc_z"]]))
    np.testing.assert_allclose(fig8.imu_gyro[i], [r["imu_gyro_x"], r["imu_gyro_y"], r["imu_gyro_z"]])
    np.testing.assert_allclose(fig8.pwm[i], [r[f"motor_motor_m{k}"] for k in range(1, 5)])
    assert fig8.vbat[i] == r["pwr_pm_vbat"]
    np.testing.assert_allclose(fig8.est_euler[i], np.radians([r["att_stateEstimate_roll"],
                                                              -r["att_stateEstimate_pitch"],
                                                              r["att_stateEstimate_yaw"]]))
    np.testing.assert_allclose(fig8.est_acc[i], 9.81 * np.array([r["est_stateEstimate_ax"], r["est_stateEstimate_ay"],
                                                                 r["est_stateEstimate_az"]]))
    eq = np.array([r["att_stateEstimate_qw"], r["att_stateEstimate_qx"], r["att_stateEstimate_qy"],
                   r["att_stateEstimate_qz"]])
    np.testing.assert_allclose(fig8.est_quat[i], eq / np.linalg.norm(eq), atol=1e-12)
    np.testing.assert_allclose(fig8.setpoint[i], [r["sp_ctrltarget_x"], r["sp_ctrltarget_y"], r["sp_ctrltarget_z"],
                                                  math.radians(r["sp_ctrltarget_yaw"])])
    np.testing.assert_allclose(fig8.pid[i], [r["pid_controller_roll"], r["pid_controller_pitch"],
                                             r["pid_controller_yaw"], r["pid_controller_cmd_thrust"]])


def test_the_vicon_frame_is_the_crazyflies_body_frame(fig8):
    """The onboard estimate's attitude (with its pitch sign flipped) agrees with Vicon's to a few degrees in
    flight, and the gyro correlates with the converted body rates on each axis: no axis is swapped."""
    m = fig8.flying_mask
    err = np.degrees(np.abs(fig8.est_euler[m] - fig8.X[m][:, [0, 2, 4]]))
    assert np.median(err, axis=0).max() < 3.0
    for k in range(3):
        assert np.corrcoef(fig8.omega[m, k], fig8.imu_gyro[m, k])[0, 1] > 0.5


def test_metadata_controller_and_segments(fig8):
    assert fig8.meta["trajectory_type"] == "figure_eight" and fig8.name == "B3_figure8_slow_rep1"
    assert fig8.controller == "pid"
    # rest on the ground, motors off, then take-off: one segment starting 0.5 s after the motors are on
    # above 0.15 m, ending with the trimmed file (0.5 s before its last row)
    (s,) = fig8.segments
    on = np.all(fig8.pwm > 0, axis=1) & (fig8.pos[:, 2] > np.median(fig8.pos[:100, 2]) + 0.15)
    first = int(np.argmax(on))
    assert s.t0 == pytest.approx(fig8.t[first] + 0.5, abs=0.011)
    assert s.t1 == pytest.approx(fig8.t[-1] - 0.5, abs=0.011)
    assert np.all(fig8.pwm[s.start:s.stop] > 0)
    mel = load_nanobench(MELLINGER)
    assert mel.controller == "other" and dict(mel.meta) == {} and len(mel.segments) == 1


def test_stream_flags_recover_the_sample_times():
    """A 10 Hz stream at random times, linearly interpolated onto a 100 Hz grid with a forward-filled gap: each
    real sample has a fresh row within one grid period, and each fresh row is within one period of one."""
    rng = np.random.default_rng(4)
    t = np.arange(0, 10, 0.01) + rng.uniform(-1e-4, 1e-4, 1000)
    knots = np.sort(rng.uniform(0.05, 9.95, 95))
    vals = rng.normal(size=95)
    x = np.interp(t, knots, vals)
    gap = (t > 4.0) & (t < 4.6)
    x[gap] = x[np.argmax(gap) - 1]                # the stream went silent: repeats
    keep = (knots < 4.0) | (knots > 4.6)
    f = fresh_rows(t, x)
    ft = t[f]
    inner = knots[keep & (knots > t[1]) & (knots < t[-2])]
    assert np.all(np.min(np.abs(ft[:, None] - inner[None, :]), axis=0) <= 0.0101)
    assert not f[gap][1:].any()
    assert f[gap.argmax() + gap.sum()]          # the stream speaks again


def test_staleness_and_sample_times(fig8):
    age = fig8.staleness("power")
    assert age.min() == 0 and np.all(age[fig8.fresh["power"]] == 0)
    st = fig8.sample_times("power")
    assert 0.05 < np.median(np.diff(st)) < 0.2        # about 10 Hz
    with pytest.raises(Exception, match="unknown stream"):
        fig8.staleness("nonsense")


def test_resampling_onto_a_uniform_grid(fig8):
    r = fig8.resample(0.005, segment=0)
    s = fig8.segments[0]
    assert np.allclose(np.diff(r.t), 0.005) and r.t[0] == s.t0 and s.t1 - 0.005 < r.t[-1] <= s.t1
    for k in range(3):          # vectors: linear interpolation in time (numpy's, the reference)
        np.testing.assert_allclose(r.pos[:, k], np.interp(r.t, fig8.t, fig8.pos[:, k]), atol=1e-12)
        np.testing.assert_allclose(r.pwm[:, k], np.interp(r.t, fig8.t, fig8.pwm[:, k]), atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(r.quat, axis=1), 1.0, atol=1e-12)
    # the state is recomputed from the interpolated attitude: close to interpolating the angles themselves
    for k in (0, 2, 4):
        np.testing.assert_allclose(r.X[:, k], np.interp(r.t, fig8.t, fig8.X[:, k]), atol=2e-4)
    np.testing.assert_allclose(r.X[:, 6], r.pos[:, 2])
    assert len(r.segments) == 1 and r.segments[0].start == 0 and r.segments[0].stop == r.n
    with pytest.raises(Exception, match="positive"):
        fig8.resample(0.0)


# ------------------------------------------------------------------------------------------------ bad files
def _lines():
    return gzip.decompress(FIG8.read_bytes()).decode().splitlines(keepends=True)


def _write(tmp_path, lines, name="flight.csv"):
    p = tmp_path / name
    p.write_text("".join(lines))
    return p


def _set(lines, row, col, value):
    """lines with data row ``row`` (1-based) column ``col`` replaced by the text ``value``."""
    out = list(lines)
    cells = out[row].rstrip("\n").split(",")
    cells[COLUMNS.index(col)] = value
    out[row] = ",".join(cells) + "\n"
    return out


@pytest.mark.parametrize("case, words", [
    ("truncated", ["row 500 (line 501)", "fields", "truncated"]),
    ("missing", ["row 0 (the header)", "'imu_acc_z'"]),
    ("time", ["row 300 (line 301)", "column 't'", "does not increase"]),
    ("nan", ["rows 200-210 (line 201)", "column 'vx'", "NaN (11 rows)"]),
    ("inf", ["row 50 (line 51)", "column 'pwr_pm_vbat'", "infinite"]),
    ("malformed", ["row 77 (line 78)", "column 'pz'", "'1.2.3' is not a number"]),
    ("quaternion", ["row 12 (line 13)", "column 'qw'", "unit quaternion"]),
    ("empty", ["empty file"]),
    ("short", ["2 data rows"]),
])
def test_bad_files_are_one_line_naming_file_row_and_column(tmp_path, case, words):
    lines = _lines()
    if case == "truncated":
        lines = lines[:500] + [lines[500][:140]]
    elif case == "missing":
        k = COLUMNS.index("imu_acc_z")
        lines = [",".join(c for j, c in enumerate(ln.rstrip("\n").split(",")) if j != k) + "\n" for ln in lines]
    elif case == "time":
        t = float(lines[299].split(",")[0])
        lines = _set(lines, 300, "t", f"{t - 0.001:.9f}")
    elif case == "nan":
        for r in range(200, 211):
            lines = _set(lines, r, "vx", "nan")
    elif case == "inf":
        lines = _set(lines, 50, "pwr_pm_vbat", "inf")
    elif case == "malformed":
        lines = _set(lines, 77, "pz", "1.2.3")
    elif case == "quaternion":
        lines = _set(lines, 12, "qw", "0.5")
    elif case == "empty":
        lines = []
    elif case == "short":
        lines = lines[:3]
    p = _write(tmp_path, lines)
    with pytest.raises(FlightDataError) as e:
        load_nanobench(p)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(str(p))
    for w in words:
        assert w in msg, msg


def test_an_extrapolated_motor_stream_never_flies(tmp_path):
    """The data set carries a motor stream that stopped along its last slope (values far outside [0, 65535]):
    the rows keep the logged values, are not fresh and end the flying segment where the stream stopped."""
    lines = _lines()
    for m, slope in ((1, -40.0), (2, 25.0), (3, 900.0), (4, -10.0)):
        col = f"motor_motor_m{m}"
        last = float(lines[700].split(",")[COLUMNS.index(col)])
        t700 = float(lines[700].split(",")[0])
        for r in range(701, len(lines)):           # linear in time, as the data set extrapolates
            dt = float(lines[r].split(",")[0]) - t700
            lines = _set(lines, r, col, f"{last + 100.0 * slope * dt:.9f}")
    f = load_nanobench(_write(tmp_path, lines))
    assert f.pwm[-1, 2] > 65535 and not f.fresh["motor"][720:].any()
    (s,) = f.segments
    assert s.stop <= 712 and f.t[s.stop - 1] <= f.t[700] + 0.1 + 1e-9


def test_bad_containers_and_paths(tmp_path):
    good = FIG8.read_bytes()
    cut = tmp_path / "cut.csv.gz"
    cut.write_bytes(good[: len(good) // 2])                  # a gzip cut short
    with pytest.raises(FlightDataError, match="cannot be read"):
        load_nanobench(cut)
    with pytest.raises(Exception, match="does not exist"):
        load_nanobench(tmp_path / "none.csv")
    with pytest.raises(Exception, match="is a directory"):
        load_nanobench(tmp_path)
    bad_yaml = tmp_path / "x.csv"
    bad_yaml.write_text("".join(_lines()))
    (tmp_path / "x_metadata.yaml").write_text("a: [1, 2\n")
    with pytest.raises(FlightDataError, match="x_metadata.yaml: the flight's metadata YAML cannot be read"):
        load_nanobench(bad_yaml)


def test_find_flights_expands_folders(tmp_path):
    assert [p.name for p in find_flights([DATA])] == ["B3_figure8_medium_rep2.csv.gz", FIG8.name, MELLINGER.name]
    assert find_flights([FIG8, FIG8]) == [FIG8]
    with pytest.raises(Exception, match="has no .csv"):
        find_flights([tmp_path])
    with pytest.raises(Exception, match="does not exist"):
        find_flights([tmp_path / "missing.csv"])


def test_the_yaw_setpoint_is_the_logged_yaw_rate_integrated():
    """The log's ctrltarget.yaw is the firmware's yaw-*rate* setpoint (deg/s): on the shipped Mellinger flight,
    which takes off 89 degrees (1.56 rad) away from its goal heading, the vehicle turns to its goal while
    that column is a rate, and Flight.yaw_setpoint integrates it: its steps between fresh setpoint samples
    are the trapezoid of the logged rate, and it follows the motion capture's yaw through the turn, where
    the column read as an angle is more than a radian off."""
    from mjquad.vehicle import state
    f = load_nanobench(MELLINGER)
    ys = f.yaw_setpoint()
    fresh = np.flatnonzero(np.asarray(f.fresh["setpoint"]))
    rate, ts = f.setpoint[fresh, 3], f.t[fresh]
    np.testing.assert_allclose(np.diff(ys[fresh]), 0.5 * (rate[1:] + rate[:-1]) * np.diff(ts), rtol=1e-9, atol=1e-12)
    psi = np.unwrap(f.X[:, state.PSI])
    turn = f.t < 1.6                      # take-off: the yaw goes from 1.56 rad to about 0.05 rad
    assert psi[0] > 1.5 and abs(psi[turn][-1]) < 0.1
    assert np.degrees(rate.min()) < -80  # a rate, deg/s, converted to rad/s
    assert np.sqrt(np.mean((ys - psi)[turn] ** 2)) < 0.1
    assert np.sqrt(np.mean((f.setpoint[:, 3] - psi)[turn] ** 2)) > 1.0
    # the one constant: the median heading offset over the flying rows
    m = f.flying_mask
    assert np.median((ys - psi)[m]) == pytest.approx(0.0, abs=1e-12)
