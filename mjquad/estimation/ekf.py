"""An error-state extended Kalman filter fusing the IMU with motion capture (estimator "ekf").

State, equations and tuning: docs/MODEL_AND_CONTROL.md §11.3. In short, per vehicle (batch dimension first):
nominal state p, v (world, m, m/s), q (body to world), b_g (rad/s), b_a (m/s^2) and the IMU's per-axis
scale errors s_g, s_a; error state dx = [dp, dv, dtheta, db_g, db_a, ds_g, ds_a] (21) with the true
attitude q Exp(dtheta) (body-frame error) and covariance P (21 x 21). The IMU drives the prediction (each gyro sample with the accelerometer held to it, over its
period); each motion-capture sample corrects the state *at the time it was taken*: the filter keeps the
steps of the last few tens of milliseconds (state, covariance, IMU sample), goes back to the sample's time,
corrects there and predicts forward again with the stored IMU samples, so the capture's latency costs no
accuracy. The estimate handed to the controller is predicted from the last IMU sample to the control time.
Tuning is the sensor model's: white-noise densities, bias walks, turn-on bias and scale-error stds and
per-sample variances (quantisation included) of the flight's SensorModel, so the filter's covariance is that
of the sensors mjquad simulates (the NEES tests check it).
"""
from __future__ import annotations

import numpy as np

from mjquad.errors import InputError
from mjquad.estimation import ekf_kernel as K
from mjquad.estimation.common import ImuStream, given, level, mocap_samples, require, twelve_state
from mjquad.estimation.contract import Estimate
from mjquad.sensors.measurements import Measurements
from mjquad.sensors.model import SensorModel
from mjquad.vehicle import quaternion as Q
from mjquad.vehicle import state as S

#: How far from g (a fraction) the first accelerometer sample may read for a level start (level_std): a
#: vehicle at rest reads g; NanoBench's flights logged from take-off read 14 to 19 % more.
REST_G = 0.05


class _Step:
    """One prediction step kept for going back: the state before it (t, x, P), its IMU sample and length."""

    __slots__ = ("t", "x", "P", "w", "f", "dt")

    def __init__(self, t: float, x: np.ndarray, P: np.ndarray, w: np.ndarray, f: np.ndarray, dt: float):
        self.t, self.x, self.P, self.w, self.f, self.dt = t, x, P, w, f, dt


class ErrorStateEKF:
    """The estimator "ekf" (module docstring). sensors: the flight's SensorModel (gyro, accelerometer and both
    motion-capture sensors needed).  params: the vehicle's QuadParams (gravity).  velocity_std: std of the
    initial velocity, m/s, when reset is given the initial state (its velocity is then the filter's start);
    velocity_std0 the same without (the filter starts at rest).  Without a capture attitude (a position-only
    motion capture) the filter starts level by the accelerometer (tilt std tilt_std0, rad) at the initial
    state's yaw (0 without one; yaw std yaw_std0, rad) and the attitude is observed through the IMU and the
    positions alone.  level_std: None, or a tilt std, rad: a vehicle whose first accelerometer sample reads g
    to within :data:`REST_G` (at rest) then starts level instead (roll and pitch 0, that std), the vehicle on
    a level floor as the Crazyflie's onboard filter assumes, so that an offset of the accelerometer is learnt
    as its bias (x and y std level_bias_std, m/s^2, or the sensor model's) rather than taken for a tilt; one
    that does not (already flying) starts by its accelerometer as without.

    The state is x (N, 22) [p, v, q (w, x, y, z), b_g, b_a, s_g, s_a] and P (N, 21, 21)
    (:mod:`mjquad.estimation.ekf_kernel`)."""

    name = "ekf"

    def __init__(self, sensors: SensorModel, params=None, *, velocity_std: float = 0.01,
                 velocity_std0: float = 0.5, tilt_std0: float = 0.05, yaw_std0: float = 0.1,
                 level_std: float | None = None, level_bias_std: float | None = None):
        g, a, pos = require(sensors, ("gyro", "accelerometer", "mocap_position"), self.name)
        self.sensors = sensors
        self.gravity = np.array([0.0, 0.0, -(params.g if params is not None else 9.81)])
        # continuous white-noise densities^2 (quantisation's variance spread over the sample period)
        self.q_gyro, self.q_accel = g.sample_variance / g.rate_hz, a.sample_variance / a.rate_hz
        self.q_bg, self.q_ba = g.bias_walk ** 2, a.bias_walk ** 2
        self.gyro_var = g.sample_variance
        self.imu_dt = 1.0 / g.rate_hz
        self.r_pos = pos.sample_variance
        att = sensors.mocap_attitude
        self.r_att = None if att is None else att.sample_variance
        self.velocity_std, self.velocity_std0 = velocity_std, velocity_std0
        self.tilt_std0, self.yaw_std0 = tilt_std0, yaw_std0
        if level_std is not None and not (np.isfinite(level_std) and level_std > 0):
            raise InputError(f"estimator {self.name!r}: level_std must be a positive number of rad or None, got "
                             f"{level_std!r}")
        if level_bias_std is not None and not (np.isfinite(level_bias_std) and level_bias_std > 0):
            raise InputError(f"estimator {self.name!r}: level_bias_std must be a positive number of m/s^2 or None, "
                             f"got {level_bias_std!r}")
        self.level_std, self.level_bias_std = level_std, level_bias_std
        self.bias_var = (g.bias_init_std ** 2 + 1e-12, a.bias_init_std ** 2 + 1e-12,
                         g.scale_std ** 2 + 1e-12, a.scale_std ** 2 + 1e-12)
        caps = [c for c in (pos, att) if c is not None]
        self.keep_s = (max(c.delay_s for c in caps) + sensors.max_control_period_s
                       + 4.0 / min(c.rate_hz for c in caps))

    # -------------------------------------------------------------------------------------- contract
    def reset(self, n_vehicles: int, *, dt: float, initial_state: np.ndarray | None = None) -> None:
        self.n = int(n_vehicles)
        self.x: np.ndarray | None = None
        self.P: np.ndarray | None = None
        self.t: float | None = None              # time of the state, s
        self.steps: list[_Step] = []
        self.pending: list = []
        self.imu = ImuStream(self.name)
        self.held: tuple[np.ndarray, np.ndarray] | None = None           # the last IMU sample (w, f)
        self.v0 = None if initial_state is None else np.asarray(initial_state, float)[:, [S.DX, S.DY, S.DZ]]
        self.yaw0 = None if initial_state is None else np.asarray(initial_state, float)[:, S.PSI]

    def update(self, t: float, measurements: Measurements) -> Estimate:
        caps = mocap_samples(measurements)
        if self.x is None:
            full = [c for c in caps if c[1] is not None and (c[2] is not None or self.r_att is None)]
            acc = given(measurements.accelerometer, "accelerometer", self.name)
            if not full or (self.r_att is None and not len(acc)):
                return Estimate(np.full((self.n, S.SIZE), np.nan))
            t0, p0, q0 = full[-1]
            # without a capture attitude, the accelerometer has a sample (checked above)
            yaw = 0.0 if self.yaw0 is None else self.yaw0
            f0 = acc.value[:, -1]
            rest = np.zeros(self.n, bool)
            if q0 is None and self.level_std is not None:    # at rest: the accelerometer reads g within REST_G
                rest = np.abs(np.linalg.norm(f0, axis=1) / -self.gravity[2] - 1.0) <= REST_G
                f0 = np.where(rest[:, None], [0.0, 0.0, 1.0], f0)
            self._start(t0, p0, q0 if q0 is not None else level(f0, yaw), rest)
            caps = [c for c in caps if c[0] > t0]
        assert self.t is not None                  # _start set it
        self.pending.extend(caps)
        for tj, w, f in self.imu.samples(measurements):
            end = tj + self.imu_dt
            if end <= self.t + 1e-12:
                continue
            if self.held is not None and tj > self.t + 1e-12:       # a gap: the last sample held across it
                self._advance(*self.held, tj - self.t)
            self._advance(w, f, end - self.t)
            self.held = (w, f)
            self._correct_due()
        self._correct_due()
        return self._output(t)

    # ------------------------------------------------------------------------------------- internals
    def _start(self, t0, p0, q0, rest):
        n = self.n
        self.x = np.zeros((n, K.NX))
        self.x[:, 0:3], self.x[:, 6:10] = p0, Q.normalize(q0)
        sv = self.velocity_std0
        if self.v0 is not None:
            self.x[:, 3:6], sv = self.v0, self.velocity_std
        att = [self.r_att] * 3 if self.r_att is not None else [self.tilt_std0 ** 2, self.tilt_std0 ** 2,
                                                               (self.yaw_std0 if self.yaw0 is None else 0.01) ** 2]
        diag = np.concatenate([[self.r_pos] * 3, [sv ** 2] * 3, att, np.repeat(self.bias_var, 3)])
        P = np.broadcast_to(np.diag(diag), (n, K.NE, K.NE)).copy()
        if self.level_std is not None:           # the vehicles that started level: their tilt std
            P[rest, 6, 6] = P[rest, 7, 7] = self.level_std ** 2
            if self.level_bias_std is not None:  # and their accelerometer's x and y bias std
                P[rest, 12, 12] = P[rest, 13, 13] = self.level_bias_std ** 2
        self.P = P
        self.t = t0

    def _advance(self, w: np.ndarray, f: np.ndarray, dt: float) -> None:
        assert self.t is not None and self.x is not None and self.P is not None      # _start set them
        self.steps.append(_Step(self.t, self.x, self.P, w, f, dt))
        self.x, self.P = self._predict(self.x, self.P, w, f, dt)
        self.t += dt
        cut = self.t - self.keep_s
        while len(self.steps) > 1 and self.steps[1].t < cut:
            self.steps.pop(0)

    def _predict(self, x: np.ndarray, P: np.ndarray, w: np.ndarray, f: np.ndarray,
                 dt: float) -> tuple[np.ndarray, np.ndarray]:
        xo, Po = np.empty_like(x), np.empty_like(P)
        K.predict(x, P, w, f, dt, self.gravity, self.q_accel, self.q_gyro, self.q_bg, self.q_ba, xo, Po)
        return xo, Po

    def _correct(self, x: np.ndarray, P: np.ndarray, pos: np.ndarray | None,
                 quat: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        xo, Po = np.empty_like(x), np.empty_like(P)
        K.correct(x, P, pos if pos is not None else _NO3, quat if quat is not None else _NO4, pos is not None,
                  quat is not None, self.r_pos, self.r_att or 0.0, xo, Po)
        return xo, Po

    def _correct_due(self) -> None:
        """Apply every pending capture sample taken at or before the state's time, each at its own time: go
        back to the kept step it falls in, predict to it, correct, and predict forward again."""
        assert self.t is not None and self.x is not None and self.P is not None      # _start set them
        due = [c for c in self.pending if c[0] <= self.t + 1e-12]
        if not due:
            return
        self.pending = [c for c in self.pending if c[0] > self.t + 1e-12]
        for ts, pos, quat in sorted(due, key=lambda c: c[0]):
            i = next((k for k in range(len(self.steps) - 1, -1, -1) if self.steps[k].t <= ts + 1e-12), None)
            if i is None or abs(ts - self.t) <= 1e-12:     # now (or older than what is kept: applied now)
                self.x, self.P = self._correct(self.x, self.P, pos, quat)
                continue
            later = self.steps[i:]
            first = later[0]
            head = ts - first.t
            self.steps = self.steps[:i]
            self.t, self.x, self.P = first.t, first.x, first.P
            if head > 1e-12:
                self._advance(first.w, first.f, head)
            self.x, self.P = self._correct(self.x, self.P, pos, quat)
            for w, f, dt in [(first.w, first.f, first.dt - head)] + [(s.w, s.f, s.dt) for s in later[1:]]:
                if dt > 1e-12:
                    self._advance(w, f, dt)

    def _output(self, t: float) -> Estimate:
        assert self.t is not None and self.x is not None and self.P is not None      # _start set them
        x, P = self.x, self.P
        if self.held is None:           # no IMU sample yet: at rest
            omega = np.zeros((self.n, 3))
        else:
            w, f = self.held
            if t > self.t + 1e-12:
                x, P = self._predict(x, P, w, f, t - self.t)
            omega = (w - x[:, 10:13]) / (1.0 + x[:, 16:19])
        X = twelve_state(x[:, 0:3], x[:, 3:6], x[:, 6:10], omega)
        return Estimate(X, covariance(P, x, X, self.gyro_var))


_NO3, _NO4 = np.zeros((1, 3)), np.zeros((1, 4))


def covariance(P: np.ndarray, x: np.ndarray, X: np.ndarray, gyro_var: float) -> np.ndarray:
    """The error covariance (N, 12, 12) in the 12-state layout from the error state's P (N, 21, 21) at the
    state x (N, 22) and its 12-state X (N, 12), to first order: Euler angles W^-1 dtheta, Euler rates
    -W^-1 (db_g + omega ds_g + the gyro noise of one sample, variance gyro_var) / (1 + s_g), positions and
    velocities as they are (the rates' dependence on the angles is neglected). W: omega = W eta_dot
    (:func:`mjquad.vehicle.state.euler_rate_matrix`)."""
    C = np.empty((len(P), 12, 12))
    K.covariance12(P, x, X, gyro_var, C)
    return C


__all__ = ["REST_G", "ErrorStateEKF", "covariance"]
