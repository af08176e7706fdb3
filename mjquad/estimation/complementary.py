"""A complementary filter: Mahony's attitude observer with a third-order position observer (estimator
"complementary"). Equations and gains: docs/MODEL_AND_CONTROL.md §11.4.

Attitude (per gyro sample of period dt, batch dimension first): q <- q Exp((w_m - b + k_acc e_acc) dt),
b <- b - k_acc_i e_acc dt, with e_acc = a_n x (R^T e_z) the misalignment of the measured specific force's
direction a_n with the estimated vertical, used only while |f_m| is within ``accel_gate`` of g (the
accelerometer measures gravity only when the vehicle does not accelerate; by default only when there is no
capture attitude: on the synthetic flight of tests/test_estimation.py it made the rates' error 5 times
larger, 0.040 against 0.008 rad/s, its tilt reference wrong by a/g while accelerating). Each motion-capture attitude
sample (period T) pulls q towards it: r = Log(q(t_s)^-1 q_m) against the estimate *when the sample was taken*
(the filter keeps its recent estimates), q <- q Exp(min(1, k_att T) r), b <- b - k_att_i T r.
Position: p, v predicted with the rotated specific force (R f_m + g - b_w), and corrected at each capture
sample by e = p_m - p(t_s): p += 3 w T e, v += 3 w^2 T e, b_w -= w^3 T e (three poles at -w). Without
motion capture the attitude's yaw and the position drift (dead reckoning): the filter still runs.
"""
from __future__ import annotations

import collections
import math

import numpy as np

from mjquad.estimation import complementary_kernel as K
from mjquad.estimation.common import ImuStream, given, level, mocap_samples, require, twelve_state
from mjquad.estimation.contract import Estimate
from mjquad.sensors.measurements import Measurements
from mjquad.sensors.model import SensorModel
from mjquad.vehicle import quaternion as Q
from mjquad.vehicle import state as S


class ComplementaryFilter:
    """The estimator "complementary" (module docstring). sensors: the flight's SensorModel (a gyro needed).
    params: the vehicle's QuadParams (gravity). Gains: k_acc (1/s; default 1 without a capture attitude, 0
    with one) and k_acc_i (1/s^2) on the accelerometer's tilt error, accel_gate (fraction of g), k_att (1/s)
    and k_att_i (1/s^2) on the capture's attitude error, position_bandwidth w (rad/s) of the position
    observer."""

    name = "complementary"

    def __init__(self, sensors: SensorModel, params=None, *, k_acc: float | None = None, k_acc_i: float = 0.02,
                 accel_gate: float = 0.1, k_att: float = 5.0, k_att_i: float = 10.0,
                 position_bandwidth: float = 6.0):
        (gyro,) = require(sensors, ("gyro",), self.name)
        self.sensors = sensors
        self.g = params.g if params is not None else 9.81
        self.gravity = np.array([0.0, 0.0, -self.g])
        if k_acc is None:       # the accelerometer's tilt only without the capture's attitude (module docstring)
            k_acc = 0.0 if sensors.mocap_attitude is not None else 1.0
        self.k_acc, self.k_acc_i, self.gate = k_acc, k_acc_i, accel_gate
        self.k_att, self.k_att_i, self.w = k_att, k_att_i, position_bandwidth
        self.imu_dt = 1.0 / gyro.rate_hz
        self.T_pos = 1.0 / sensors.mocap_position.rate_hz if sensors.mocap_position is not None else None
        self.T_att = 1.0 / sensors.mocap_attitude.rate_hz if sensors.mocap_attitude is not None else None
        lag = max([s.delay_s for s in (sensors.mocap_position, sensors.mocap_attitude) if s is not None] + [0.0])
        self.keep = int(math.ceil((lag + sensors.max_control_period_s) / self.imu_dt)) + 8

    def reset(self, n_vehicles: int, *, dt: float, initial_state: np.ndarray | None = None) -> None:
        self.n = int(n_vehicles)
        self.v0 = None if initial_state is None else np.asarray(initial_state, float)[:, [S.DX, S.DY, S.DZ]]
        self.yaw0 = None if initial_state is None else np.asarray(initial_state, float)[:, S.PSI]
        self.y: np.ndarray | None = None      # (N, 16) [q, b, p, v, b_w] (mjquad.estimation.complementary_kernel)
        self.t: float | None = None           # time of y, s
        self.imu = ImuStream(self.name)
        self.held: tuple[np.ndarray, np.ndarray] | None = None     # the last IMU sample (w, f)
        # (t, y) after each gyro step
        self.past: collections.deque[tuple[float, np.ndarray]] = collections.deque(maxlen=self.keep)

    def _start(self, meas: Measurements) -> None:
        n = self.n
        caps = mocap_samples(meas)
        pos = next((c[1] for c in reversed(caps) if c[1] is not None), None)      # the latest of each
        att = next((c[2] for c in reversed(caps) if c[2] is not None), None)
        y = np.zeros((n, 16))
        if att is not None:
            y[:, 0:4] = Q.normalize(att)
        elif meas.accelerometer is not None and len(meas.accelerometer):      # level from gravity
            y[:, 0:4] = level(meas.accelerometer.value[:, -1], 0.0 if self.yaw0 is None else self.yaw0)
        else:
            y[:, 0] = 1.0
        if pos is not None:
            y[:, 7:10] = pos
        if self.v0 is not None:
            y[:, 10:13] = self.v0
        self.y = y
        gyro = given(meas.gyro, "gyro", self.name)
        times = [c[0] for c in caps] + ([float(gyro.time[0])] if len(gyro) else [])
        self.t = min(times) if times else meas.t
        self.done = {c[0] for c in caps}          # the samples the filter started from

    def update(self, t: float, measurements: Measurements) -> Estimate:
        if self.y is None:
            self._start(measurements)
        assert self.y is not None and self.t is not None       # _start set them
        caps = [c for c in mocap_samples(measurements) if c[0] not in self.done]
        self.done = set()
        has_f = measurements.accelerometer is not None
        if has_f:
            imu = self.imu.samples(measurements)
        else:
            gyro = given(measurements.gyro, "gyro", self.name)
            imu = [(float(tj), gyro.value[:, j], _NO3) for j, tj in enumerate(gyro.time)]
        for tj, w, f in imu:
            end = tj + self.imu_dt
            if end <= self.t + 1e-12:
                continue
            y = np.empty_like(self.y)
            K.step(self.y, w, f, has_f, end - self.t, self.g, self.k_acc, self.k_acc_i, self.gate, y)
            self.y, self.t, self.held = y, end, (w, f)
            self.past.append((self.t, y))
            caps = self._apply_due(caps)
        self._apply_due(caps, force=True)
        y = self.y
        if self.held is not None and t > self.t + 1e-12:      # to the control time, on the last sample
            y = np.empty_like(self.y)
            K.step(self.y, *self.held, has_f, t - self.t, self.g, 0.0, 0.0, self.gate, y)
        omega = self.held[0] - y[:, 4:7] if self.held is not None else np.zeros((self.n, 3))
        return Estimate(twelve_state(y[:, 7:10], y[:, 10:13], y[:, 0:4], omega))

    def _apply_due(self, caps, force: bool = False):
        """Apply the capture samples taken at or before the state's time (all of them when force), each
        against the estimate kept from when it was taken; return the others."""
        assert self.y is not None and self.t is not None       # update started the filter
        rest = []
        for ts, pos, quat in caps:
            if ts > self.t + 1e-12 and not force:
                rest.append((ts, pos, quat))
                continue
            then = self.y
            for tk, yk in self.past:
                if tk <= ts + 1e-12:
                    then = yk
            y: np.ndarray = self.y.copy()       # typed: its loop makes self.y circular to the checker
            w = self.w
            K.correct(y, then, pos if pos is not None else _NO3, quat if quat is not None else _NO4,
                      pos is not None, quat is not None, min(1.0, self.k_att * (self.T_att or 0.0)),
                      self.k_att_i * (self.T_att or 0.0), 3.0 * w * (self.T_pos or 0.0),
                      3.0 * w * w * (self.T_pos or 0.0), w ** 3 * (self.T_pos or 0.0))
            self.y = y
        return rest


_NO3, _NO4 = np.zeros((1, 3)), np.zeros((1, 4))
