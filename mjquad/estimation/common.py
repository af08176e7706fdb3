"""What the built-in estimators share: the IMU stream (gyro samples with the accelerometer held to them), the
delayed motion-capture samples merged by time, and the 12-state of a pose, velocity and body rate."""
from __future__ import annotations

import numpy as np

from mjquad.errors import InputError
from mjquad.sensors.measurements import Measurements, Samples
from mjquad.sensors.model import SensorModel, SensorSpec
from mjquad.vehicle import state as S


def require(sensors: SensorModel, fields: tuple[str, ...], name: str) -> tuple[SensorSpec, ...]:
    """The specs of sensors' fields, in their order; InputError naming the estimator unless sensors has every
    one of them."""
    specs = tuple(getattr(sensors, f) for f in fields)
    missing = [f for f, spec in zip(fields, specs) if spec is None]
    if missing:
        raise InputError(f"estimator {name!r} needs the sensors {', '.join(fields)}; sensor model "
                         f"{sensors.name!r} lacks {', '.join(missing)}")
    return specs


def given(samples: Samples | None, field: str, name: str) -> Samples:
    """samples, the measurements' stream of the sensor field; InputError naming the estimator when it is None
    (a vehicle with the sensor is given a Samples at every step, empty when nothing arrived)."""
    if samples is None:
        raise InputError(f"estimator {name!r} needs the {field} samples in its measurements (a Samples, empty "
                         f"when none arrived), got None")
    return samples


class ImuStream:
    """Pairs each gyro sample with the accelerometer's latest sample at or before it (zero-order hold; the
    last one seen when none is newer). samples(meas) -> [(time s, gyro (N, 3) rad/s, accel (N, 3) m/s^2)];
    InputError naming the estimator (name) when meas lacks either stream."""

    def __init__(self, name: str):
        self.name = name
        self.accel: tuple[float, np.ndarray] | None = None          # (time, (N, 3)) the accelerometer's last sample

    def samples(self, meas: Measurements) -> list[tuple[float, np.ndarray, np.ndarray]]:
        g, a = given(meas.gyro, "gyro", self.name), given(meas.accelerometer, "accelerometer", self.name)
        out = []
        k = 0
        for j, tj in enumerate(g.time):
            while k < len(a) and a.time[k] <= tj + 1e-12:
                self.accel = (float(a.time[k]), a.value[:, k])
                k += 1
            if self.accel is None:            # the accelerometer has not spoken yet: its first sample
                if len(a) == 0:
                    continue
                self.accel = (float(a.time[0]), a.value[:, 0])
            out.append((float(tj), g.value[:, j], self.accel[1]))
        while k < len(a):                     # newer than the last gyro sample: held for the next ones
            self.accel = (float(a.time[k]), a.value[:, k])
            k += 1
        return out


def mocap_samples(meas: Measurements) -> list[tuple[float, np.ndarray | None, np.ndarray | None]]:
    """The motion-capture samples of meas merged by time: [(time s, position (N, 3) or None, quaternion (N, 4)
    or None)], increasing in time."""
    by_time: dict[float, list] = {}
    for i, s in enumerate((meas.mocap_position, meas.mocap_attitude)):
        if s is None:
            continue
        for j, tj in enumerate(s.time):
            by_time.setdefault(round(float(tj), 12), [float(tj), None, None])[1 + i] = s.value[:, j]
    return [tuple(v) for _, v in sorted(by_time.items())]


def twelve_state(p: np.ndarray, v: np.ndarray, q: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """The 12-state (N, 12) of positions p, velocities v (N, 3) world, m and m/s, attitudes q (N, 4) and body
    rates omega (N, 3) rad/s: the plant's own conversion (:func:`mjquad.vehicle.state.from_mujoco`)."""
    return S.from_mujoco(np.concatenate([p, q], axis=1), np.concatenate([v, omega], axis=1))


def level(f: np.ndarray, yaw) -> np.ndarray:
    """The attitudes (N, 4) that make the specific forces f (N, 3) (body frame, at rest: gravity's reaction)
    vertical, at yaw (N,) or a number, rad."""
    X = np.zeros((len(f), S.SIZE))
    X[:, S.PHI] = np.arctan2(f[:, 1], f[:, 2])
    X[:, S.THETA] = np.arctan2(-f[:, 0], np.hypot(f[:, 1], f[:, 2]))
    X[:, S.PSI] = yaw
    return S.to_mujoco(X)[0][:, 3:7]
