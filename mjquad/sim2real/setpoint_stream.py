"""A real flight's logged setpoint stream as the closed loop's reference
(:func:`mjquad.sim2real.closed_loop.closed_loop`): held from each fresh sample (the commander's setpoints
are steps), with the first setpoint or the vehicle's own position held through the pre-roll before t0,
and with the stream's central-difference velocity and acceleration when asked for."""
from __future__ import annotations

import numpy as np

from mjquad.errors import InputError


def held(flight, stream: str, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """values (rows, ...) of ``stream`` at times t (K,), each the last fresh sample at or before it."""
    fresh = np.asarray(flight.fresh[stream], dtype=bool)
    ts, v = flight.t[fresh], np.asarray(values, dtype=float)[fresh]
    return v[np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 1)]


def _slope(y: np.ndarray, t: np.ndarray, k: int = 5) -> np.ndarray:
    """dy/dt (n, m) by central differences over k samples each side (one-sided at the ends): the logged
    setpoints' times jitter by milliseconds, which neighbouring differences would turn into spikes."""
    i = np.arange(len(t))
    lo, hi = np.maximum(i - k, 0), np.minimum(i + k, len(t) - 1)
    return (y[hi] - y[lo]) / (t[hi] - t[lo])[:, None]


class SetpointStream:
    """ref(t) (T, 6, 3) of one flight: its setpoint stream from t0, held for pre_roll s first; with
    ``feedforward`` the stream's velocity and acceleration (central differences), else none (the yaw's
    rate either way)."""

    def __init__(self, flight, t0: float, t1: float, pre_roll: float, feedforward: bool = True,
                 hold: np.ndarray | None = None):
        fresh = np.asarray(flight.fresh["setpoint"], dtype=bool)
        ts = flight.t[fresh]
        keep = (ts >= t0 - 1.0) & (ts <= t1 + 1.0)
        held = np.flatnonzero(ts < t0 - 1.0)
        if len(held):
            keep[held[-1]] = True               # the sample held into the window (a hover sends no new one)
        if not keep.any():
            raise InputError(f"closed_loop: {flight.name} logs no setpoint before {t1:g} s")
        sp = np.column_stack([np.asarray(flight.setpoint, dtype=float)[:, :3], flight.yaw_setpoint()])[fresh][keep]
        # held to the end: a setpoint the commander repeats unchanged is not a new sample of the log
        self.ts = np.append(ts[keep], max(t1, ts[keep][-1]) + 1.0)
        sp = np.vstack([sp, sp[-1:]])
        self.sp = sp
        self.vel = _slope(sp, self.ts)
        self.acc = _slope(self.vel, self.ts)
        if not feedforward:             # positions alone; the yaw keeps its rate (the log's own yaw-rate set-point)
            self.vel[:, :3] = 0.0
            self.acc[:, :3] = 0.0
        self.t0, self.t1, self.pre = t0, t1, pre_roll
        self.hold = None if hold is None else np.asarray(hold, dtype=float)      # the pre-roll's x, y, z

    def __call__(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        tl = np.clip(self.t0 + t - self.pre, self.t0, self.t1)          # the flight's clock
        moving = ((t >= self.pre) & (self.t0 + t - self.pre <= self.t1))[:, None]
        i = np.clip(np.searchsorted(self.ts, tl, side="right") - 1, 0, len(self.ts) - 1)
        out = np.zeros((len(t), 6, 3))
        for col, channel in ((0, 4), (1, 5), (2, 3), (3, 2)):             # x, y, z, yaw
            out[:, channel, 0] = self.sp[i, col]
            out[:, channel, 1] = np.where(moving[:, 0], self.vel[i, col], 0.0)
            out[:, channel, 2] = np.where(moving[:, 0], self.acc[i, col], 0.0)
        if self.hold is not None:
            for col, channel in ((0, 4), (1, 5), (2, 3)):
                out[t < self.pre, channel, 0] = self.hold[col]
        return out
