"""Controller replay: a real flight's logged onboard estimate and setpoints, at their logged sample times,
fed through cf-pid (and its power distribution), and what it computes compared with what the firmware
logged -- the PID's outputs (log group controller: roll, pitch, yaw, cmd_thrust; NanoBench's
``pid_controller_*``) and the motor PWM.

    results = replay_pid([load_nanobench(p) for p in paths])       # one ReplayResult per flight
    results[0].metrics["roll"]                                      # {"nrmse": ..., "corr": ..., ...}

What the replay takes from a flight (:class:`mjquad.flightdata.Flight`), each stream linearly interpolated
between its fresh samples (``Flight.sample_times``) onto the firmware's ticks: the estimate's position and
velocity (``estimator``) and attitude (``attitude``: roll, the legacy pitch = minus mjquad's, yaw; deg), the
gyro (``imu``, deg/s), the battery voltage (``power``), the position setpoint (``setpoint``), and the yaw
setpoint. The logged column NanoBench calls the yaw setpoint, ``ctrltarget.yaw``, is the firmware's yaw
*rate* setpoint (stabilizer.c logs setpoint.attitudeRate.yaw there, deg/s), so the yaw angle setpoint is
taken from the PID's logged desired yaw (controller_pid.c sets it to the setpoint's yaw in absolute yaw mode;
the replay's yaw output is therefore not an independent check). The setpoint's modes are absolute where the
logged setpoint is not the null setpoint (all zero), else disabled with thrust 0 (the commander's idle
setpoint: the PID then reinitialises every tick, as before take-off).

What the logged columns are (controller_pid.c LOG_GROUP controller): ``roll``, ``pitch``, ``yaw`` are the
attitude the position loop asks for (attitudeDesired, deg, legacy pitch), ``cmd_thrust`` the thrust command
(thrust units; of the previous tick). They depend only on the position and velocity loops, so their replay
is an oracle of those loops; the PWM adds the attitude and rate loops (fed by the logged gyro at its
~100 Hz logging rate, not the 1 kHz the firmware used), the power distribution and the battery
compensation.

Metrics per output over the flight's flying segments, at the logged output's fresh samples: the RMSE, the
normalised RMSE (RMSE / standard deviation of the logged signal) and Pearson's correlation.

The thrust command carries the vertical-velocity PID's integral over the whole flight, and the logged
streams' sample times are off by tens of ms around the log's drop-outs (docs/guide/crazyflie_firmware.md,
"Replaying a real flight through cf-pid"), so the replayed thrust drifts from the logged one on most
flights; ``reseed_every`` measures how much of the disagreement that drift is (beside the replay, never in
its place).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mjquad.controllers.crazyflie.frames import MODE_ABS, MX, MY, MYAW, MZ, FwState, Setpoint, quaternion_xyzw
from mjquad.controllers.crazyflie.params import (
    ATTITUDE_RATE,
    MAIN_RATE,
    POSITION_RATE,
    CfPidParams,
    PowerParams,
)
from mjquad.controllers.crazyflie.pid import CfPidLaw
from mjquad.controllers.crazyflie.power import PowerDistribution
from mjquad.controllers.crazyflie.primitives import cap_angle
from mjquad.errors import InputError

#: The compared outputs: name -> (unit, what)
OUTPUTS = {
    "roll": ("deg", "desired roll (controller.roll)"),
    "pitch": ("deg", "desired pitch, legacy sign (controller.pitch)"),
    "yaw": ("deg", "desired yaw (controller.yaw; the replay's yaw setpoint, not a check)"),
    "thrust": ("thrust units", "thrust command (controller.cmd_thrust)"),
    "m1": ("PWM", "motor M1 (motor.m1)"), "m2": ("PWM", "motor M2"), "m3": ("PWM", "motor M3"),
    "m4": ("PWM", "motor M4"),
}


@dataclass(frozen=True)
class ReplayResult:
    """One flight's replay: ``name``; per output (:data:`OUTPUTS`) the compared sample times ``t`` (s), the
    ``logged`` and ``replayed`` values (the flying segments' fresh samples), and ``metrics`` (rmse, nrmse,
    corr, n)."""
    name: str
    t: dict
    logged: dict
    replayed: dict
    metrics: dict = field(default_factory=dict)


def metrics(logged: np.ndarray, replayed: np.ndarray) -> dict:
    """RMSE, RMSE / std(logged) and Pearson's correlation of two equal-length series (NaN when undefined)."""
    a, b = np.asarray(logged, dtype=float), np.asarray(replayed, dtype=float)
    n = int(a.size)
    if n < 3:
        return {"rmse": float("nan"), "nrmse": float("nan"), "corr": float("nan"), "n": n}
    rmse = float(np.sqrt(np.mean((a - b) ** 2)))
    sd = float(np.std(a))
    corr = float(np.corrcoef(a, b)[0, 1]) if sd > 0 and np.std(b) > 0 else float("nan")
    return {"rmse": rmse, "nrmse": rmse / sd if sd > 0 else float("nan"), "corr": corr, "n": n}


def _stream(flight, stream: str, values: np.ndarray, t: np.ndarray, hold: bool = False) -> np.ndarray:
    """values (rows, k) of ``stream`` at its fresh samples, at times t (K,): linearly interpolated, or with
    hold the last fresh sample at or before each time (a zero-order hold)."""
    fresh = np.asarray(flight.fresh[stream], dtype=bool)
    ts = flight.t[fresh]
    v = np.asarray(values, dtype=float)[fresh]
    if hold:
        return v[np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 1)]
    if v.ndim == 1:
        return np.interp(t, ts, v)
    return np.column_stack([np.interp(t, ts, v[:, j]) for j in range(v.shape[1])])


def _inputs(flight, t: np.ndarray) -> dict:
    """The replay's inputs of one flight on the tick times t (K,) (module docstring)."""
    euler = _stream(flight, "attitude", np.unwrap(flight.est_euler, axis=0), t)
    # the setpoint held from its last fresh sample (the commander's setpoints are steps: a trajectory's start
    # is a jump, and the stream's gaps are stretches where it did not change); active where that sample is
    # not the null setpoint
    sp = _stream(flight, "setpoint", flight.setpoint, t, hold=True)
    active = np.any(sp != 0.0, axis=1)
    yaw_sp = _stream(flight, "pid_output", np.unwrap(np.radians(flight.pid[:, 2])), t)
    return {
        "position": _stream(flight, "estimator", flight.est_pos, t),
        "velocity": _stream(flight, "estimator", flight.est_vel, t),
        "euler": euler,
        "gyro": np.degrees(_stream(flight, "imu", flight.imu_gyro, t)),
        "vbat": _stream(flight, "power", flight.vbat, t),
        "sp_position": sp[:, :3],
        "sp_yaw": cap_angle(np.degrees(yaw_sp)),
        "active": active,
    }


def _logged(flight) -> dict:
    """name -> (times, values) of the logged outputs at their fresh samples within the flying segments."""
    fly = flight.flying_mask
    out = {}
    pid_rows = np.asarray(flight.fresh["pid_output"], bool) & fly
    for j, name in enumerate(("roll", "pitch", "yaw", "thrust")):
        out[name] = (flight.t[pid_rows], flight.pid[pid_rows, j])
    motor_rows = np.asarray(flight.fresh["motor"], bool) & fly
    for j in range(4):
        out[f"m{j + 1}"] = (flight.t[motor_rows], flight.pwm[motor_rows, j])
    return out


def _reseed_plan(flights, t: np.ndarray, every: float, ticks_per_step: int) -> tuple[np.ndarray, np.ndarray]:
    """((N, K) bool, (N, K) thrust units): the position-loop ticks at which the replay's thrust integral is
    re-seeded (the first at or after each of the flight's first flying sample + j every, while flying) and
    the logged thrust command there (held from its last fresh sample)."""
    N, K = len(flights), len(t)
    on, target = np.zeros((N, K), bool), np.zeros((N, K))
    position = (np.arange(K) * ticks_per_step) % (MAIN_RATE // POSITION_RATE) == 0
    for i, f in enumerate(flights):
        fly = f.t[f.flying_mask]
        if fly.size == 0:
            continue
        flying = np.interp(t, f.t, f.flying_mask.astype(float)) > 0.5
        for start in np.arange(fly[0], fly[-1], every):
            k = np.flatnonzero(position & (t >= start))
            if k.size and flying[k[0]]:
                on[i, k[0]] = True
        target[i] = _stream(f, "pid_output", f.pid[:, 3], t, hold=True)
    return on, target


def _tick_inputs(flights, t: np.ndarray, delay: float) -> dict:
    """The replay's inputs (N, K, ...) of the flights on the tick times t (K,)."""
    cols = {k: [] for k in ("position", "velocity", "euler", "gyro", "vbat", "sp_position", "sp_yaw", "active")}
    for f in flights:
        inp = _inputs(f, np.minimum(t, f.t[-1]) - delay)
        inp["active"] = inp["active"] & (t <= f.t[-1])
        for k in cols:
            cols[k].append(inp[k])
    return {k: np.stack(v, axis=0) for k, v in cols.items()}


def _ticks(law: CfPidLaw, arr: dict, K: int):
    """Step law through the first K attitude-loop ticks of the inputs arr (_tick_inputs); yields each
    tick's Control (the caller may change the law's state between ticks)."""
    N = law.n
    ticks_per_step = MAIN_RATE // ATTITUDE_RATE
    zeros3 = np.zeros((N, 3))
    for k in range(K):
        act = arr["active"][:, k]
        mode = np.zeros((N, 7), dtype=int)
        mode[np.ix_(act, np.array([MX, MY, MZ, MYAW]))] = MODE_ABS
        att = zeros3.copy()
        att[:, 2] = arr["sp_yaw"][:, k]
        sp = Setpoint(position=arr["sp_position"][:, k], velocity=zeros3, acceleration=zeros3, attitude=att,
                      attitude_rate=zeros3, thrust=np.zeros(N), mode=mode)
        e = arr["euler"][:, k]                                          # rad, mjquad signs
        state = FwState(position=arr["position"][:, k], velocity=arr["velocity"][:, k],
                        attitude=np.column_stack([np.degrees(e[:, 0]), -np.degrees(e[:, 1]),
                                                  cap_angle(np.degrees(e[:, 2]))]),
                        quaternion=quaternion_xyzw(e[:, 0], e[:, 1], e[:, 2]))
        yield law.step(k * ticks_per_step, sp, state, arr["gyro"][:, k])


def pid_integrals(flights, at: Sequence[float], *, params: CfPidParams = CfPidParams()) -> list[dict]:
    """The firmware PID's integrals of each flight (flown by the PID; flights replayed together as in
    :func:`replay_pid`, from the log's start) at ``at[i]`` s of flight i's clock: per flight a dict
    name (:data:`mjquad.controllers.crazyflie.pid.PID_NAMES`) -> float, the integral after the first
    attitude-loop tick at or after that time (the replay runs only up to the latest; the position loop's
    integrals, updated at 100 Hz, use the log up to that time, the faster loops' the streams interpolated
    at that tick, which may lean on the next sample). What the real
    firmware's integrators held then, as far as the log can tell -- e.g. the z-position integral a take-off
    winds up, for :meth:`mjquad.controllers.crazyflie.controller.CfPidController.set_integrals`. InputError
    for a flight not flown by the PID, or a time outside its log."""
    flights = [flights] if hasattr(flights, "fresh") else list(flights)
    try:
        times = np.asarray(at, dtype=float)
    except (TypeError, ValueError):
        times = np.full(0, np.nan)
    if times.ndim != 1 or not flights or len(times) != len(flights):
        raise InputError(f"pid_integrals: one time (s) per flight ({len(flights)}), got {at!r}")
    step = 1.0 / ATTITUDE_RATE
    tick_at = np.ceil(np.nan_to_num(times) / step - 1e-9).astype(int)       # first tick at or after each time
    for f, x, k in zip(flights, times, tick_at):
        if not hasattr(f, "fresh"):
            raise InputError(f"pid_integrals: {f!r} is not a Flight (mjquad.flightdata.load_nanobench)")
        if f.controller != "pid":
            raise InputError(f"pid_integrals: {f.name} was not flown by the PID controller")
        if not (np.isfinite(x) and f.t[0] <= x and k * step <= f.t[-1]):
            raise InputError(f"pid_integrals: {float(x):g} s is outside {f.name}'s log [{f.t[0]:g}, {f.t[-1]:g}] s (its "
                             "last tick included)")
    K = int(tick_at.max()) + 1
    law = CfPidLaw(len(flights), params)
    out: list[dict] = [{} for _ in flights]
    for k, _ in enumerate(_ticks(law, _tick_inputs(flights, np.arange(K) * step, 0.0), K)):
        for i in np.flatnonzero(tick_at == k):
            out[i] = {name: float(v[i]) for name, v in law.integrals().items()}
    return out


def replay_pid(flights, *, params: CfPidParams = CfPidParams(),
               power: PowerParams | Sequence[PowerParams] = PowerParams(), delay: float = 0.0,
               reseed_every: float | None = None) -> list[ReplayResult]:
    """Replay each flight (a Flight or a sequence of them, flown together as a batch) through cf-pid and its
    power distribution at the attitude loop's 500 Hz (the supply filter at 1 kHz); compare with the logs
    (module docstring). power: one PowerParams for every flight, or one per flight (flights with other
    constants are replayed as separate batches). delay: s added to every input's time (inputs at t -
    delay), to measure a logging offset between streams; 0 by default. reseed_every: None (the full-flight
    replay), or W s: at the first position-loop tick at or after each of the flight's first flying sample
    + j W, the vertical-velocity PID's integral is moved so that the replayed thrust equals the logged
    thrust command there (the firmware's integral recovered from the log; a measurement of how much of
    the thrust's disagreement is that integral's drift, not a replay of the flight)."""
    flights = [flights] if hasattr(flights, "fresh") else list(flights)
    if not flights:
        raise InputError("replay_pid: no flights given")
    if reseed_every is not None and not (np.isfinite(reseed_every) and reseed_every > 0):
        raise InputError(f"replay_pid: reseed_every must be a positive number of seconds or None, got "
                         f"{reseed_every!r}")
    if not isinstance(power, PowerParams):
        powers = list(power)
        if len(powers) != len(flights) or not all(isinstance(p, PowerParams) for p in powers):
            raise InputError(f"replay_pid: power must be a PowerParams or one per flight ({len(flights)})")
        out: list[ReplayResult | None] = [None] * len(flights)
        for pp in dict.fromkeys(powers):
            idx = [i for i, p in enumerate(powers) if p == pp]
            for i, r in zip(idx, replay_pid([flights[i] for i in idx], params=params, power=pp, delay=delay,
                                            reseed_every=reseed_every)):
                out[i] = r
        return [r for r in out if r is not None]
    for f in flights:
        if f.controller != "pid":
            raise InputError(f"replay_pid: {f.name} was not flown by the PID controller (its PID outputs are "
                             "not logged); cf-pid's replay needs them")
    step = 1.0 / ATTITUDE_RATE
    ticks_per_step = MAIN_RATE // ATTITUDE_RATE
    K = max(int(np.floor(f.duration / step)) + 1 for f in flights)
    N = len(flights)
    t = np.arange(K) * step
    arr = _tick_inputs(flights, t, delay)
    pd = PowerDistribution(N, power)
    pd.supply[:] = arr["vbat"][:, 0]
    reseed = None if reseed_every is None else _reseed_plan(flights, t, reseed_every, ticks_per_step)
    rec = {k: np.empty((N, K)) for k in ("roll", "pitch", "yaw", "thrust")}
    pwm = np.empty((N, K, 4))
    law = CfPidLaw(N, params)
    for k, c in enumerate(_ticks(law, arr, K)):
        if reseed is not None and reseed[0][:, k].any():
            # the integral that makes this tick's thrust the logged one (the clamps left aside: the move is
            # exact where the thrust is inside [thrust_min, 65535])
            on = reseed[0][:, k]
            law.vz.integ[on] += (reseed[1][on, k] - c.thrust[on]) / (params.vz.ki * params.thrust_scale)
        pd.filter_supply(arr["vbat"][:, k], 1)
        pwm[:, k], _ = pd(c.thrust, c.roll, c.pitch, c.yaw)
        pd.filter_supply(arr["vbat"][:, k], ticks_per_step - 1)
        rec["roll"][:, k], rec["pitch"][:, k] = c.attitude_desired[:, 0], c.attitude_desired[:, 1]
        rec["yaw"][:, k], rec["thrust"][:, k] = c.attitude_desired[:, 2], c.cmd_thrust
    results = []
    for i, f in enumerate(flights):
        series = {**{k: rec[k][i] for k in rec}, **{f"m{j + 1}": pwm[i, :, j] for j in range(4)}}
        ts, lg, rp, ms = {}, {}, {}, {}
        for name, (tl, vl) in _logged(f).items():
            # the replay's value at the last tick at or before each logged sample
            idx = np.clip(np.searchsorted(t, tl + 1e-9, side="right") - 1, 0, K - 1)
            ts[name], lg[name], rp[name] = tl, vl, series[name][idx]
            ms[name] = metrics(vl, rp[name])
        results.append(ReplayResult(name=f.name, t=ts, logged=lg, replayed=rp, metrics=ms))
    return results
