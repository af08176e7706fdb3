"""Sensing against real flights: the Allan deviation against a plain-numpy reference and closed forms, the
noise terms read back from mjquad's own simulated IMU, the Crazyflie preset traced to the stored
measurement, the estimators on a real flight (ATE and RMSE oracles, the command's outputs and exit codes),
and the study's sensing condition (seeds, jobs, the cost table)."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from mjquad.errors import InputError
from mjquad.sensors.allan import allan_deviation, decompose
from mjquad.sensors.model import CRAZYFLIE_IMU_NOISE, crazyflie_sensors
from mjquad.verify import estimation_real, imu_noise

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "nanobench"
STORED = ROOT / "docs" / "results" / "estimation"


# ---------------------------------------------------------------------------------------- Allan deviation
def _allan_reference(y, tau0, m):
    """Overlapping Allan variance by its definition: averages over every window of m samples, half the mean
    squared difference of averages m apart (plain numpy, no cumulative sums)."""
    avg = np.array([y[k:k + m].mean(axis=0) for k in range(len(y) - m + 1)])
    d = avg[m:] - avg[:-m]
    return np.sqrt(0.5 * np.mean(d ** 2, axis=0))


def test_allan_deviation_equals_its_definition():
    rng = np.random.default_rng(3)
    y = rng.standard_normal((500, 2)) + np.cumsum(rng.standard_normal((500, 2)), axis=0) * 0.01
    tau, sig = allan_deviation(y, 0.01, taus=[0.01, 0.03, 0.1, 0.5])
    for t, s in zip(tau, sig):
        np.testing.assert_allclose(s, _allan_reference(y, 0.01, int(round(t / 0.01))), rtol=1e-10)


def test_white_noise_and_random_walk_give_the_closed_form():
    """sigma^2(tau) = N^2 / tau + K^2 tau / 3 for white noise of density N plus a random walk K; the
    estimate's relative std at tau = m tau0 from M samples is about 1 / sqrt(M / m) (overlapping
    estimator, conservative), so each point is checked to 5 of those; decompose reads N and K back to 10 %."""
    tau0, M, N, K = 0.01, 400_000, 0.02, 0.002
    rng = np.random.default_rng(0)
    y = N / math.sqrt(tau0) * rng.standard_normal(M) + np.cumsum(K * math.sqrt(tau0) * rng.standard_normal(M))
    tau, sig = allan_deviation(y, tau0)
    exact = np.sqrt(N ** 2 / tau + K ** 2 * tau / 3)
    rel = 1.0 / np.sqrt(M / (tau / tau0))
    use = tau <= 40.0
    assert np.all(np.abs(sig[use, 0] / exact[use] - 1) <= 5 * rel[use])
    d = decompose(tau[use], sig[use, 0], tau_min=0.05)
    assert abs(d["white_density"] / N - 1) < 0.1 and abs(d["bias_walk"] / K - 1) < 0.1, d


def test_a_reference_noise_is_told_apart_from_the_sensor_white_noise():
    """White noise of std q on the integral of the signal (a capture's angle) adds 3 q^2 / tau^2."""
    tau0, M, N, q = 0.01, 200_000, 0.02, 0.003
    rng = np.random.default_rng(1)
    theta = np.cumsum(N / math.sqrt(tau0) * rng.standard_normal(M)) * tau0 + q * rng.standard_normal(M)
    y = np.diff(np.concatenate([[0.0], theta])) / tau0
    tau, sig = allan_deviation(y, tau0)
    d = decompose(tau[tau <= 20], sig[tau <= 20, 0], tau_min=0.01)
    assert abs(d["white_density"] / N - 1) < 0.1 and abs(d["reference_std"] / q - 1) < 0.15, d


def test_too_short_a_record_is_an_input_error():
    with pytest.raises(InputError, match="at least 9 samples"):
        allan_deviation(np.zeros(5), 0.01)


def test_the_pipeline_measures_the_configured_density_of_the_simulated_imu():
    """imu_noise.simulated (mjquad's noise of a still vehicle, 10 ms averages) read back by the same fit as
    the real data: the configured white-noise density to 10 %, on each axis, for both sensors."""
    cf = crazyflie_sensors()
    for field in imu_noise.SENSORS:
        spec = getattr(cf, field)
        tau, sig = imu_noise.simulated(spec, field, duration=600.0, seed=4)
        for c in range(3):
            d = decompose(tau[tau <= 20], sig[tau <= 20, c], tau_min=imu_noise.TAU_MIN)
            assert abs(d["white_density"] / spec.noise_density - 1) < 0.1, (field, c, d)


def test_pooling_weights_the_segments_by_their_terms():
    """Two segments pooled: at a tau both cover, the pooled variance is their (M - 2m)-weighted mean."""
    rng = np.random.default_rng(2)
    a, b = rng.standard_normal((3000, 3)), 3.0 * rng.standard_normal((1000, 3))
    tau, sig = imu_noise.pooled_allan([a, b])
    ta, sa = allan_deviation(a - a.mean(0), 0.01, taus=imu_noise.TAUS)
    tb, sb = allan_deviation(b - b.mean(0), 0.01, taus=imu_noise.TAUS)
    k = int(np.flatnonzero(np.isclose(tb, 0.1))[0])
    m = 10
    wa, wb = 3001 - 2 * m, 1001 - 2 * m
    expect = np.sqrt((wa * sa[k] ** 2 + wb * sb[k] ** 2) / (wa + wb))
    np.testing.assert_allclose(sig[np.isclose(tau, 0.1)][0], expect, rtol=1e-12)


def test_the_crazyflie_preset_is_the_stored_measurement():
    """The preset's white-noise densities are the ones fitted to NanoBench's flights, as stored by
    ``mjquad estimation --noise-from`` (rounded to 4 significant digits), and its simulated curve is
    the one stored beside the real one."""
    stored = json.loads((STORED / "imu_noise.json").read_text())
    for field in imu_noise.SENSORS:
        fitted = stored[field]["terms"]["noise_density"]
        assert CRAZYFLIE_IMU_NOISE[field] == float(f"{fitted:.4g}"), field
        assert getattr(crazyflie_sensors(), field).noise_density == CRAZYFLIE_IMU_NOISE[field]
    assert estimation_real.GYRO_BIAS_STD == float(f"{math.sqrt(np.mean(np.square(stored['gyro']['mean_rms']))):.2g}")
    assert estimation_real.ACCEL_BIAS_STD == float(f"{stored['accelerometer']['mean_rms'][2]:.2g}")
    xy = stored["accelerometer"]["mean_rms"][:2]
    assert estimation_real.LEVEL_BIAS_STD == float(f"{math.sqrt(np.mean(np.square(xy))):.2g}")


# ------------------------------------------------------------------------------- estimators on real data
def test_ate_is_zero_for_a_rigid_copy_and_the_rms_of_an_offset_left_after_alignment():
    rng = np.random.default_rng(5)
    p = rng.standard_normal((200, 3))
    c, s = math.cos(0.7), math.sin(0.7)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    assert estimation_real.ate(p @ R.T + [1.0, -2.0, 0.5], p) < 1e-12
    e = 0.01 * rng.standard_normal((200, 3))
    e -= e.mean(0)
    assert estimation_real.ate(p + e, p) <= math.sqrt(np.mean(np.sum(e ** 2, 1))) + 1e-15


def test_roll_pitch_rmse_wraps_angles():
    est = np.array([[math.pi - 0.01, 0.02, 9.0]])
    true = np.array([[-math.pi + 0.01, -0.02, 0.0]])
    assert estimation_real.roll_pitch_rmse(est, true) == pytest.approx(math.sqrt((0.02 ** 2 + 0.04 ** 2) / 2))


def test_the_real_data_sensor_model_is_the_crazyflie_imu_at_the_log_rate_with_a_position_capture():
    sm = estimation_real.sensor_model()
    cf = crazyflie_sensors()
    assert sm.mocap_attitude is None and sm.mocap_position.rate_hz == 50.0
    assert sm.mocap_position.delay_s == estimation_real.DELAY_S
    assert sm.gyro.rate_hz == sm.accelerometer.rate_hz == estimation_real.IMU_RATE
    assert sm.gyro.noise_density == cf.gyro.noise_density
    assert sm.accelerometer.noise_density == cf.accelerometer.noise_density


def _still_flight(f_imu, seconds=8.0, rate=100.0):
    """A vehicle at rest, level, at yaw 0, for seconds at rate Hz (a Flight's fields that run_estimator
    reads): its IMU reads f_imu (3,) m/s^2 and no rotation, Vicon the origin."""
    from types import SimpleNamespace
    n = int(seconds * rate)
    return SimpleNamespace(t=np.arange(n) / rate, fresh={"imu": np.ones(n, bool)}, pos=np.zeros((n, 3)),
                           X=np.zeros((n, 12)), imu_gyro=np.zeros((n, 3)), imu_acc=np.tile(f_imu, (n, 1)))


def test_a_level_start_learns_an_accelerometer_offset_as_its_bias_not_a_tilt():
    """Oracle: a level vehicle at rest whose accelerometer reads an x offset b = 0.2 m/s^2. The EKF of a real
    flight (started level, EKF_OPTIONS) keeps pitch 0 and learns b as the accelerometer's bias; started by
    the accelerometer (the default, bias std 0.025 m/s^2) it takes the offset for a tilt, pitch atan2(-b, g)
    (hand-computed: -0.02038 rad) and keeps it, having nothing that tells the two apart."""
    from mjquad.estimation import ErrorStateEKF
    from mjquad.vehicle import state as S
    b, g = 0.2, 9.81
    fl = _still_flight(np.array([b, 0.0, g]))
    sm = estimation_real.sensor_model()
    real = estimation_real.estimator("ekf", sm)
    assert isinstance(real, ErrorStateEKF) and real.level_std == estimation_real.EKF_OPTIONS["level_std"]
    assert real.level_bias_std == estimation_real.LEVEL_BIAS_STD
    out = estimation_real.run_estimator(real, fl, noise_m=0.0)      # Vicon exact: only the offset moves them
    assert abs(out[-1, S.THETA]) < 3e-3 and abs(out[-1, S.PHI]) < 3e-3
    assert real.x[0, 13] == pytest.approx(b, abs=0.03)             # b_a, x axis
    plain = estimation_real.run_estimator(ErrorStateEKF(sm), fl, noise_m=0.0)     # the previous real-flight setup
    assert plain[-1, S.THETA] == pytest.approx(math.atan2(-b, g), abs=1e-3)


def test_a_vehicle_not_at_rest_starts_by_its_accelerometer_and_a_bad_level_std_is_named():
    """A first accelerometer sample that is not g within REST_G (a flight logged from take-off: 1.15 g, tilted
    0.05 rad in pitch) is no level start: the EKF of a real flight starts where the accelerometer is vertical,
    as without level_std (hand-computed pitch atan2(-f_x, f_z) = -0.05), and that first sample is all it
    reads before its first estimate."""
    from mjquad.estimation import ErrorStateEKF
    from mjquad.estimation.ekf import REST_G
    from mjquad.vehicle import state as S
    f = 1.15 * 9.81 * np.array([math.sin(0.05), 0.0, math.cos(0.05)])
    assert abs(np.linalg.norm(f) / 9.81 - 1) > REST_G
    fl = _still_flight(f, seconds=0.05)
    sm = estimation_real.sensor_model()
    for est in (estimation_real.estimator("ekf", sm), ErrorStateEKF(sm)):
        out = estimation_real.run_estimator(est, fl, noise_m=0.0)
        first = out[np.isfinite(out[:, 0])][0]
        assert first[S.THETA] == pytest.approx(-0.05, abs=1e-9) and abs(first[S.PHI]) < 1e-12
        assert est.P[0, 7, 7] < 0.05 ** 2 + 1e-6          # the accelerometer start's tilt std, not the level one's
        assert est.P[0, 13, 13] < estimation_real.ACCEL_BIAS_STD ** 2 + 1e-6    # and the sensor model's bias std
    for bad in (0.0, -1.0, float("nan")):
        for option in ("level_std", "level_bias_std"):
            with pytest.raises(InputError, match=option):
                ErrorStateEKF(sm, **{option: bad})


def test_the_command_compares_the_estimators_with_the_onboard_one(tmp_path):
    """The 6 s of flight of the trimmed test flight: every estimator and the onboard one have finite
    metrics, the same rows; the estimation is deterministic in --seed; the onboard numbers are the file's."""
    from mjquad.apps.estimation import main
    from mjquad.flightdata import load_nanobench
    flight = DATA / "B3_figure8_slow_rep1.csv.gz"
    assert main(["--flights", str(flight), "--out", str(tmp_path / "a")]) == 0
    doc = json.loads((tmp_path / "a" / "validation.json").read_text())
    est = doc["flights"][0]["estimation"]
    for name in ("ekf", "complementary", "onboard"):
        assert math.isfinite(est[name]["roll_pitch_rmse_rad"]) and math.isfinite(est[name]["position_ate_m"])
    fl = load_nanobench(flight)
    from mjquad.vehicle import state as S
    m = fl.flying_mask
    X = np.asarray(fl.X)[m]
    assert est["onboard"]["roll_pitch_rmse_rad"] == estimation_real.roll_pitch_rmse(
        np.asarray(fl.est_euler)[m], X[:, [S.PHI, S.THETA]])
    assert est["rows"] == int(m.sum())
    assert doc["by_type"]["B3_figure8_slow"]["ekf"]["roll_pitch_rmse_rad"] == est["ekf"]["roll_pitch_rmse_rad"]
    assert not (tmp_path / "a" / "imu_noise.json").exists()
    again = estimation_real.flight_estimation(fl, ("ekf",), seed=0)
    assert again["ekf"] == est["ekf"]


def test_the_command_exit_codes(tmp_path, capsys):
    from mjquad.apps.estimation import main
    bad = tmp_path / "bad.csv"
    bad.write_text("t,px\n0,1\n")
    assert main(["--flights", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.csv" in err[0]
    assert main(["--flights", str(tmp_path / "missing.csv"), "--out", str(tmp_path / "o")]) == 2
    assert main(["--skip-bad-files", "--flights", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "every one was skipped" in capsys.readouterr().err
    assert not (tmp_path / "o" / "validation.json").exists()


# --------------------------------------------------------------------------- the study's sensing condition
def test_the_sensing_condition_keeps_the_other_conditions_seeds_and_flies_every_tuner_on_the_same_noise():
    from mjquad.study import robust
    from mjquad.study.study import StudyConfig, robust_jobs
    assert robust.CONDITION_NAMES[:9] == ("nominal", "heavy", "light", "mass-inertia", "weak-motor", "gusts",
                                          "noise", "delay", "combined")
    assert robust.DEFAULT_CONDITIONS == robust.CONDITION_NAMES[:9]     # a study flies it only when asked
    assert robust.condition_sensing("nominal", 0) is None
    s = robust.condition_sensing("sensing", 0)
    assert s[:2] == ("default", "ekf") and s == robust.condition_sensing("sensing", 0)
    assert s[2] != robust.condition_sensing("sensing", 1)[2]
    runs = robust.condition_runs("sensing", 3, 0)
    assert len(runs) == 3 and all(r.perturbation is None and r.disturbances == (None,) for r in runs)
    cfg = StudyConfig(k=(1.0,) * 8, runs=3, conditions=("nominal", "sensing"), sets=("helix",))
    jobs = {j.key: j for j in robust_jobs(cfg)}
    sensed = [j for k, j in jobs.items() if "/sensing/" in k]
    assert sensed and all(j.sensing == s for j in sensed)
    assert all(j.sensing is None for k, j in jobs.items() if "/nominal/" in k)


def test_the_environments_do_not_offer_the_sensing_condition_as_a_randomisation():
    from mjquad.envs.randomize import RANDOMIZATIONS, check_randomize
    assert "sensing" not in RANDOMIZATIONS
    with pytest.raises(InputError):
        check_randomize("sensing")


def test_sensing_cost_is_computed_from_the_two_cells():
    from mjquad.study.standings import sensing_cost

    def cell(median, success, runs=4):
        return {"median": median, "success": success, "runs": runs}
    rob = {"helix": {"nominal": {"tuners": {"ga": cell(2.0, 4), "lqr": cell(1.0, 4)}},
                     "sensing": {"tuners": {"ga": cell(3.0, 3), "lqr": cell(None, 0)}}},
           "steps": {"nominal": {"tuners": {"ga": cell(1.0, 4)}}}}
    out = sensing_cost(rob)
    assert set(out) == {"helix"}
    assert out["helix"]["ga"] == {"nominal_median": 2.0, "sensing_median": 3.0, "ratio": 1.5, "nominal_lost": 0,
                                  "nominal_runs": 4, "sensing_lost": 1, "runs": 4}
    assert out["helix"]["lqr"]["ratio"] is None and out["helix"]["lqr"]["sensing_lost"] == 4



# ------------------------------------------------------------------------- the guide quotes what is stored
GUIDE = (ROOT / "docs" / "guide" / "sensing.md").read_text()


def test_the_guide_quotes_the_stored_estimation_comparison():
    doc = json.loads((STORED / "validation.json").read_text())
    names = ("ekf", "complementary", "onboard")
    for typ, r in doc["by_type"].items():
        rp = " · ".join(f"{r[n]['roll_pitch_rmse_rad'] * 1e3:.1f}" for n in names)
        at = " · ".join(f"{r[n]['position_ate_m'] * 1e3:.1f}" for n in names)
        assert f"| {typ} | {r['flights']} | {rp} | {at} |" in GUIDE, typ
    bt = doc["by_type"]
    better = [t for t, r in bt.items() if r["ekf"]["roll_pitch_rmse_rad"] <= r["onboard"]["roll_pitch_rmse_rad"]]
    text = " ".join(GUIDE.split())
    assert f"better on {len(better)} of the {len(bt)} flight types ({', '.join(better)})" in text
    assert all(r["complementary"]["roll_pitch_rmse_rad"] > r["onboard"]["roll_pitch_rmse_rad"] for r in bt.values())
    assert all(r["ekf"]["position_ate_m"] < r["onboard"]["position_ate_m"] for r in bt.values())
    worst = max(bt, key=lambda t: bt[t]["ekf"]["roll_pitch_rmse_rad"] - bt[t]["onboard"]["roll_pitch_rmse_rad"])
    gap = (bt[worst]["ekf"]["roll_pitch_rmse_rad"] - bt[worst]["onboard"]["roll_pitch_rmse_rad"]) * 1e3
    assert f"by up to {gap:.1f} mrad ({worst})" in text
    assert f"On the {len(doc['flights'])} flights" in text and f"{len(doc['skipped'])} skipped" in text


def test_the_guide_quotes_the_stored_imu_noise():
    noise = json.loads((STORED / "imu_noise.json").read_text())
    text = " ".join(GUIDE.split())
    for field, label in (("gyro", "gyro, rad/s/√Hz"), ("accelerometer", "accelerometer, m/s²/√Hz")):
        t = noise[field]["terms"]
        axes = " | ".join(f"{a['white_density']:.3g}" if a["white_density"] >= 0.01 else f"{a['white_density']:.2g}"
                          for a in t["axes"])
        assert f"| {label} | {axes} | {CRAZYFLIE_IMU_NOISE[field]} |" in text, (field, axes)
    bounds = ", ".join(f"{a['bias_instability_bound']:.2g}" for a in noise["gyro"]["terms"]["axes"])
    assert f"at most {bounds} rad/s on x, y, z" in text
    seconds = sum(b - a for _, a, b in noise["segments"])
    assert f"{len(noise['segments'])} flying segments of at least 10 s, {seconds:.0f} s in all" in text


def test_the_sensing_rows_are_committed_and_quoted_from_their_numbers():
    """docs/results/sensing (compare --conditions nominal,sensing): the report and the standings are functions
    of its results.json, every tuner flew both conditions, and the study page's figures are its numbers."""
    from mjquad.study import report, standings
    out = ROOT / "docs" / "results" / "sensing"
    res = json.loads((out / "results.json").read_text())
    assert report.render(res) == (out / "report.md").read_text()
    assert json.loads(json.dumps(standings.standings(res))) == res["standings"]
    cost = res["standings"]["sensing"]
    assert set(cost) == {"helix", "steps"} and len(cost["helix"]) == 12
    page = " ".join((ROOT / "docs" / "guide" / "study.md").read_text().split())
    helix = {t: r["ratio"] for t, r in cost["helix"].items()}
    steps = [r["ratio"] for r in cost["steps"].values()]
    assert f"by {min(helix.values()):.3g} to {max(helix.values()):.2g}" in page
    assert (f"LQR ×{helix['lqr']:.3g} and the GA gains ×{helix['ga']:.2g} against SE(3) ×{helix['se3']:.2g}"
            in page)
    assert f"(×{min(steps):.3f} to ×{max(steps):.3f})" in page
    assert all(r["sensing_lost"] == 0 for r in cost["helix"].values())
    lost = {t: (r["nominal_lost"], r["sensing_lost"]) for t, r in cost["steps"].items() if r["sensing_lost"]}
    assert lost == {"iofl": (1, cost["steps"]["iofl"]["runs"])}
    assert f"3 runs, a {res['meta']['helix_horizon']:.0f} s helix, {res['meta']['step_horizon']:.0f} s steps" in page


@pytest.mark.parametrize("cell, run, scenario", [("helix/sensing/ga", 2, None), ("steps/sensing/lqr", 1, "step-z")])
def test_a_stored_sensing_run_is_reflown_on_its_sensors_bit_for_bit(tmp_path, capsys, cell, run, scenario,
                                                                   assert_reflown):
    """fly.py --from-results docs/results/sensing/results.json --cell .../sensing/... flies the run on the
    EKF's estimate with the study's noise seed for that vehicle: its score is the stored one bit for bit
    (in another environment within its rounding bound: conftest's assert_reflown)."""
    from mjquad.apps.fly import main
    out = tmp_path / "o"
    args = ["--from-results", str(ROOT / "docs" / "results" / "sensing" / "results.json"), "--cell", cell,
            "--run", str(run), "--no-video", "--out", str(out)] + ([] if scenario is None else ["--scenario", scenario])
    assert main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert_reflown(summary["from_results"], json.loads(Path(args[1]).read_text())["meta"])
    assert summary["estimation"]["rows"] > 0                 # it flew on an estimate
    assert main(args + ["--sensors", "default"]) == 2        # a stored run fixes its sensing
    assert "--sensors/--estimator" in capsys.readouterr().err


def test_validate_with_estimation_adds_each_flights_estimation(tmp_path):
    """validate.py --estimation: validation.json's flights[].estimation is flight_estimation's, for each
    built-in estimator and the onboard one; without the option there is none."""
    from mjquad.apps.validate import main
    from mjquad.flightdata import load_nanobench
    flight = DATA / "B3_figure8_slow_rep1.csv.gz"
    base = ["--flights", str(flight), "--no-figures", "--no-translational"]
    assert main(base + ["--estimation", "--out", str(tmp_path / "a")]) == 0
    assert main(base + ["--out", str(tmp_path / "b")]) == 0
    (entry,) = json.loads((tmp_path / "a" / "validation.json").read_text())["flights"]
    assert entry["estimation"] == json.loads(json.dumps(estimation_real.flight_estimation(load_nanobench(flight))))
    assert set(entry["estimation"]) >= {"ekf", "complementary", "onboard"}
    (plain,) = json.loads((tmp_path / "b" / "validation.json").read_text())["flights"]
    assert "estimation" not in plain
