"""The built-in estimators on real flights, against the motion capture and beside the vehicle's own estimate.

A real flight (:class:`mjquad.flightdata.Flight`, NanoBench's Crazyflie 2.1) gives an estimator what a
flight of mjquad would: at each row of the motion-capture clock (100 Hz), the IMU samples logged since the
previous row (``fresh["imu"]``, at their row's time; the gyro and accelerometer as logged) and the motion
capture's *position* as a position-only capture input: every ``every``-th row's Vicon position (50 Hz by
default), plus white noise of std ``noise_m`` (seeded), delivered ``delay_s`` after it was taken. The
attitude is not given: it is estimated from the IMU and the positions, and compared with Vicon's. The
estimators are built on :func:`sensor_model` (the Crazyflie preset's IMU noise at the log's rate, the
logged IMU's biases, and that capture) and reset with the Vicon state of the first row (the vehicle at rest
before take-off: its yaw); the EKF starts level when at rest (:data:`EKF_OPTIONS`), its roll and pitch not taken from Vicon.

Metrics, over the flight's flying segments (the same rows for every estimator and for the onboard one,
``est_euler`` and ``est_pos`` of the file, forward-filled by the log as they are):

- ``roll_pitch_rmse_rad``: RMS over the rows and both angles of estimate - Vicon (wrapped to +-pi);
- ``position_ate_m``: absolute trajectory error, the RMS of |p_est - p_vicon| after the rigid alignment
  (rotation and translation, Umeyama 1991 without scale) that minimises it, as NanoBench's task 3 does.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from mjquad.errors import InputError
from mjquad.sensors.measurements import Measurements, Samples, empty
from mjquad.sensors.model import SensorModel, SensorSpec, crazyflie_sensors
from mjquad.vehicle import state as S

#: The capture input's defaults: every 2nd Vicon row (50 Hz), 20 ms late, 1 mm noise per sample.
EVERY, DELAY_S, NOISE_M = 2, 0.020, 1.0e-3
#: The IMU log's rate, Hz (NanoBench logs it at 100 Hz).
IMU_RATE = 100.0
#: The logged gyro's bias std, rad/s: the firmware removes the turn-on bias at start; what is left is the
#: RMS over the slow flights' segments and the axes of the residual's mean against Vicon (0.0045, 0.0050,
#: 0.0041 rad/s: ``mean_rms`` of docs/results/estimation/imu_noise.json), not the datasheet's 1 deg/s.
GYRO_BIAS_STD = 0.0046
#: The logged accelerometer's bias std, m/s^2: the z axis's residual mean (0.025 m/s^2, ``mean_rms``); the x
#: and y means (0.23, 0.19 m/s^2) are the IMU's tilt against Vicon's body frame (1.4 deg times g) to an EKF
#: that starts by its accelerometer, which takes them for attitude.
ACCEL_BIAS_STD = 0.025
#: The x and y bias std, m/s^2, of an EKF that starts level (:data:`EKF_OPTIONS`): the RMS of those x and y
#: means. Started level, the offset is the accelerometer's bias in the frame the floor defines; started by the
#: accelerometer it is taken for a tilt, which put the EKF's pitch 7.9 mrad further from Vicon's than the
#: onboard estimate's (the median over the flights).
LEVEL_BIAS_STD = 0.21
#: The EKF's options on a real flight: a vehicle at rest at the first row starts level, on the floor (roll and
#: pitch 0, ``level_std`` rad), not by its accelerometer, as the Crazyflie's onboard filter does; one logged
#: from take-off starts by its accelerometer. The std was chosen on the training flights (the first of each
#: flight type, docs/guide/sensing.md) among 0.01 (the firmware's stdDevInitialAttitude_rollpitch), 0.005,
#: 0.0025 and 0.001 rad: flight types at or below the onboard estimate 10, 11, 11, 11 of 17, mean roll/pitch
#: RMSE 25.07, 24.31, 24.09, 24.03 mrad (onboard 24.25); the most types, then the lowest mean.
EKF_OPTIONS = {"level_std": 0.001, "level_bias_std": LEVEL_BIAS_STD}


def sensor_model(*, every: int = EVERY, delay_s: float = DELAY_S, noise_m: float = NOISE_M,
                 capture_rate: float = 100.0) -> SensorModel:
    """The sensors a real flight gives (module docstring): the Crazyflie preset's gyro and accelerometer at
    the log's rate (bias stds :data:`GYRO_BIAS_STD`, :data:`ACCEL_BIAS_STD`), a position-only capture at
    capture_rate / every Hz, delay_s late, noise_m per sample."""
    cf = crazyflie_sensors()
    assert cf.gyro is not None and cf.accelerometer is not None     # the Crazyflie preset has both
    rate = capture_rate / every
    return SensorModel(name="nanobench", gyro=dataclasses.replace(cf.gyro, rate_hz=IMU_RATE, bias_init_std=GYRO_BIAS_STD),
                       accelerometer=dataclasses.replace(cf.accelerometer, rate_hz=IMU_RATE,
                                                         bias_init_std=ACCEL_BIAS_STD),
                       mocap_position=SensorSpec.from_sample_std(rate, noise_m, delay_s=delay_s),
                       max_control_period_s=0.02)


def estimator(name: str, sensors: SensorModel):
    """The estimator ``name`` (registered) built on sensors for a real flight: the EKF with
    :data:`EKF_OPTIONS`, the others as the registry builds them."""
    from mjquad.estimation import ErrorStateEKF, make_estimator
    return ErrorStateEKF(sensors, **EKF_OPTIONS) if name == "ekf" else make_estimator(name, sensors)


def _samples(t: np.ndarray, v: np.ndarray) -> Samples:
    return Samples(np.array(t, float), np.array(v, float)[None])


def run_estimator(estimator, flight, *, every: int = EVERY, delay_s: float = DELAY_S, noise_m: float = NOISE_M,
                  seed: int = 0) -> np.ndarray:
    """(N, 12): the estimator's state at every row of ``flight`` (module docstring); NaN rows before its
    first estimate."""
    t = np.asarray(flight.t)
    imu = np.asarray(flight.fresh["imu"])
    rng = np.random.default_rng(seed)
    cap = np.zeros(len(t), bool)
    cap[::every] = True
    cap_pos = np.asarray(flight.pos) + noise_m * rng.standard_normal((len(t), 3))
    cap_idx = np.flatnonzero(cap)
    arrive = t[cap_idx] + delay_s
    estimator.reset(1, dt=float(np.median(np.diff(t))), initial_state=np.asarray(flight.X)[:1])
    out = np.full((len(t), S.SIZE), np.nan)
    c = 0
    for i in range(len(t)):
        c1 = c
        while c1 < len(cap_idx) and arrive[c1] <= t[i] + 1e-9:
            c1 += 1
        rows = cap_idx[c:c1]
        c = c1
        g = _samples(t[i:i + 1], flight.imu_gyro[i:i + 1]) if imu[i] else empty(1, 3)
        a = _samples(t[i:i + 1], flight.imu_acc[i:i + 1]) if imu[i] else empty(1, 3)
        m = Measurements(float(t[i]), gyro=g, accelerometer=a,
                         mocap_position=_samples(t[rows], cap_pos[rows]) if len(rows) else empty(1, 3))
        out[i] = estimator.update(float(t[i]), m).state[0]
    return out


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def roll_pitch_rmse(euler_est: np.ndarray, euler_true: np.ndarray) -> float:
    """RMS (rad) over the rows and both angles of the roll and pitch errors; euler (M, >= 2) [roll, pitch]."""
    e = _wrap(np.asarray(euler_est)[:, :2] - np.asarray(euler_true)[:, :2])
    return float(np.sqrt(np.mean(e ** 2)))


def ate(p_est: np.ndarray, p_true: np.ndarray) -> float:
    """Absolute trajectory error (m): RMS of |R p_est + t - p_true| over the rows, (R, t) the rigid motion
    minimising it (Umeyama 1991, no scale; det R = +1)."""
    a, b = np.asarray(p_est, float), np.asarray(p_true, float)
    ma, mb = a.mean(axis=0), b.mean(axis=0)
    U, _, Vt = np.linalg.svd((b - mb).T @ (a - ma))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    r = (a - ma) @ R.T + mb - b
    return float(np.sqrt(np.mean(np.sum(r ** 2, axis=1))))


def flight_estimation(flight, estimators=("ekf", "complementary"), *, every: int = EVERY,
                      delay_s: float = DELAY_S, noise_m: float = NOISE_M, seed: int = 0) -> dict:
    """``flights[].estimation`` of validation.json for one flight: {name: {"roll_pitch_rmse_rad",
    "position_ate_m"}} for each built-in estimator (registered names) and for "onboard", over the flying
    segments, plus "rows" (how many) and "capture" (the input's parameters)."""
    mask = flight.flying_mask
    if not mask.any():
        raise InputError(f"{flight.source}: no flying segment to compare the estimators on")
    X = np.asarray(flight.X)[mask]
    truth_e = X[:, [S.PHI, S.THETA, S.PSI]]
    truth_p = X[:, [S.X, S.Y, S.Z]]
    sm = sensor_model(every=every, delay_s=delay_s, noise_m=noise_m)
    assert sm.mocap_position is not None        # sensor_model has a capture
    out = {"rows": int(mask.sum()),
           "capture": {"rate_hz": sm.mocap_position.rate_hz, "delay_s": delay_s, "noise_m": noise_m, "seed": seed}}
    for name in estimators:
        est = run_estimator(estimator(name, sm), flight, every=every, delay_s=delay_s, noise_m=noise_m,
                            seed=seed)[mask]
        if not np.all(np.isfinite(est)):
            out[name] = {"roll_pitch_rmse_rad": None, "position_ate_m": None, "failed": "estimate not finite"}
            continue
        out[name] = {"roll_pitch_rmse_rad": roll_pitch_rmse(est[:, [S.PHI, S.THETA]], truth_e),
                     "position_ate_m": ate(est[:, [S.X, S.Y, S.Z]], truth_p)}
    out["onboard"] = {"roll_pitch_rmse_rad": roll_pitch_rmse(np.asarray(flight.est_euler)[mask], truth_e),
                      "position_ate_m": ate(np.asarray(flight.est_pos)[mask], truth_p)}
    return out


def flight_estimations(entries: list[dict], flights, **kw) -> None:
    """Add ``estimation`` (:func:`flight_estimation`) to each of validation.json's flight entries (each with
    the ``name`` of one of ``flights``); a flight without a flying segment gets {"skipped": the reason}."""
    by_name = {f.name: f for f in flights}
    for entry in entries:
        try:
            entry["estimation"] = flight_estimation(by_name[entry["name"]], **kw)
        except InputError as exc:
            entry["estimation"] = {"skipped": str(exc)}
