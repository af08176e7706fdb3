"""The Crazyflie firmware's default controller, the cascaded PID, for N vehicles: controller_pid.c with
position_controller_pid.c (position -> velocity -> roll, pitch and thrust, 100 Hz) and
attitude_pid_controller.c (attitude -> rate -> int16 roll, pitch, yaw outputs, 500 Hz), in the firmware's
units (:mod:`mjquad.controllers.crazyflie.frames`). One :meth:`CfPidLaw.step` is one call of controllerPid at
a tick of the 1 kHz main loop; the loops run on the ticks RATE_DO_EXECUTE selects (tick % 2 == 0: attitude
and rate; tick % 10 == 0: position, before the attitude loop).

Position loop (position_controller_pid.c): the position and velocity errors are taken in the body-yaw frame
(the world frame turned by the estimated yaw); with x, y absolute the position PIDs give the velocity
setpoint, else the setpoint's velocity (turned into that frame); the velocity PIDs give pitch = -PID(vx),
roll = -PID(vy), clamped to +-20 deg, and thrust = PID(vz) * 1000 + 36000, at least 20000 and at most
65535. No velocity or acceleration feed-forward reaches it when x, y, z are absolute.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from mjquad.controllers.crazyflie.frames import (
    MODE_ABS,
    MODE_DISABLE,
    MODE_VELOCITY,
    MPITCH,
    MROLL,
    MX,
    MY,
    MYAW,
    MZ,
    FwState,
    Setpoint,
)
from mjquad.controllers.crazyflie.params import (
    ATTITUDE_RATE,
    MAIN_RATE,
    POSITION_RATE,
    UINT16_MAX,
    CfPidParams,
)
from mjquad.controllers.crazyflie.primitives import Pid, cap_angle, saturate_int16
from mjquad.errors import InputError


def executes(rate: int, tick) -> bool | np.ndarray:
    """stabilizer_types.h RATE_DO_EXECUTE(rate, tick): tick % (RATE_MAIN_LOOP / rate) == 0."""
    return np.asarray(tick) % (MAIN_RATE // rate) == 0


@dataclass(frozen=True)
class Control:
    """control_t in legacy mode, for N vehicles: thrust (N,) thrust units; roll, pitch, yaw (N,) the int16
    outputs (as floats with integer values); and the controller's logged variables: attitude_desired (N, 3)
    deg [roll, legacy pitch, yaw] (log group controller: roll, pitch, yaw) and cmd_thrust (N,)
    (controller.cmd_thrust: the thrust of the previous call, as controller_pid.c logs it)."""
    thrust: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    yaw: np.ndarray
    attitude_desired: np.ndarray
    cmd_thrust: np.ndarray


def _vehicles(vehicles, n: int) -> np.ndarray:
    """The indices (k,) of ``vehicles`` (None: all n; integer indices in [0, n) or an (n,) bool mask)."""
    if vehicles is None:
        return np.arange(n)
    v = np.asarray(vehicles)
    if v.dtype == bool and v.shape == (n,):
        return np.flatnonzero(v)
    if v.ndim == 1 and v.dtype.kind in "iu" and np.all((v >= 0) & (v < n)):
        return v.astype(int)
    if v.ndim == 1 and v.size == 0:
        return np.zeros(0, int)
    raise InputError(f"set_integrals: vehicles must be indices in [0, {n}) or {n} bools, got {vehicles!r}")


#: the cascade's PIDs, as CfPidLaw names them (its attributes)
PID_NAMES = ("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "roll_rate", "pitch_rate", "yaw_rate")


class CfPidLaw:
    """The cascaded PID's state and update for N vehicles (module docstring).

    n: vehicles.  params: :class:`CfPidParams` (the cf2 defaults)."""

    def __init__(self, n: int, params: CfPidParams = CfPidParams()):
        self.n, self.params = int(n), params
        p, att_dt, pos_dt = params, 1.0 / ATTITUDE_RATE, 1.0 / POSITION_RATE
        mk_att = lambda g, f: Pid(g if f is None else _with_filter(g, f), n, att_dt, ATTITUDE_RATE)  # noqa: E731
        self.roll_rate, self.pitch_rate, self.yaw_rate = (mk_att(g, p.rate_filter) for g in
                                                          (p.roll_rate, p.pitch_rate, p.yaw_rate))
        self.roll, self.pitch, self.yaw = (mk_att(g, p.attitude_filter) for g in (p.roll, p.pitch, p.yaw))
        self.x, self.y, self.z, self.vx, self.vy, self.vz = (Pid(g, n, pos_dt, POSITION_RATE) for g in
                                                              (p.x, p.y, p.z, p.vx, p.vy, p.vz))
        self.reset()

    def reset(self) -> None:
        """Power-on state: every PID and filter at zero; the first step reinitialises (mode change)."""
        n = self.n
        for pid in self._pids():
            pid.reset(0.0)
            pid.reset_filter()
        self.attitude_desired = np.zeros((n, 3))
        self.rate_desired = np.zeros((n, 3))
        self.actuator_thrust = np.zeros(n)
        self.outputs = np.zeros((n, 3))            # the rate PIDs' int16 outputs (roll, pitch, yaw)
        self.thrust = np.zeros(n)                  # control->thrust of the last call
        self.roll_out = np.zeros(n)
        self.pitch_out = np.zeros(n)
        self.yaw_out = np.zeros(n)
        self.cmd_thrust = np.zeros(n)
        self.previous_mode = np.zeros((n, 7), dtype=int)
        self._started = False
        self.keep_once: dict[str, np.ndarray] = {}  # PID -> (n,) vehicles whose integral the first step keeps

    def set_integrals(self, values, vehicles=None) -> None:
        """Set PID integrals: values maps a PID's name (:data:`PID_NAMES`: "x", "y", "z", "vx", "vy", "vz",
        "roll", "pitch", "yaw", "roll_rate", "pitch_rate", "yaw_rate") to one value or one per selected vehicle
        (the firmware's units: the integrated error, e.g. m s for "z"; not clamped here, the PID's next update
        clamps it to its i_limit as pidUpdate does); vehicles: integer indices or an (n,) bool mask of the
        vehicles they are for (None: all). Set before the first step, they survive its reinitialisation (for
        those vehicles). All or nothing: InputError for another name, a wrong count, a value that is not a
        finite real number or a vehicle that is not one, and nothing is set."""
        sel = _vehicles(vehicles, self.n)
        if not isinstance(values, Mapping):
            raise InputError(f"set_integrals: values must map PID names ({', '.join(PID_NAMES)}) to values, "
                             f"got {values!r}")
        checked = {}
        for name, v in values.items():
            if name not in PID_NAMES:
                raise InputError(f"set_integrals: no PID {name!r}; the PIDs are {', '.join(PID_NAMES)}")
            a = np.asarray(v)
            if (a.dtype.kind not in "iuf" or a.size not in (1, sel.size) or a.ndim > 1
                    or not np.all(np.isfinite(a))):
                raise InputError(f"set_integrals: {name} takes one finite value or {sel.size} (one per vehicle), "
                                 f"got {v!r}")
            checked[name] = a.astype(float)
        for name, a in checked.items():
            getattr(self, name).integ[sel] = a
            if not self._started:
                mask = self.keep_once.setdefault(name, np.zeros(self.n, bool))
                mask[sel] = True

    def integrals(self) -> dict[str, np.ndarray]:
        """Every PID's integral, name (:data:`PID_NAMES`) -> (n,) (a copy)."""
        return {name: getattr(self, name).integ.copy() for name in PID_NAMES}

    def _pids(self):
        return (self.roll_rate, self.pitch_rate, self.yaw_rate, self.roll, self.pitch, self.yaw,
                self.x, self.y, self.z, self.vx, self.vy, self.vz)

    def reinitialize(self, state: FwState, mask: np.ndarray) -> None:
        """controllerPidReinitialize for the vehicles in mask: position PIDs reset to the position (velocity
        PIDs to 0) and their filters, attitude PIDs to the attitude (rate PIDs to 0), the desired roll and
        pitch to the attitude's."""
        if not mask.any():
            return
        pos, att = state.position, state.attitude
        for pid, actual in ((self.x, pos[:, 0]), (self.y, pos[:, 1]), (self.z, pos[:, 2]), (self.vx, 0.0),
                            (self.vy, 0.0), (self.vz, 0.0), (self.roll, att[:, 0]), (self.pitch, att[:, 1]),
                            (self.yaw, att[:, 2]), (self.roll_rate, 0.0), (self.pitch_rate, 0.0),
                            (self.yaw_rate, 0.0)):
            pid.reset(actual, mask)
        for pid in (self.x, self.y, self.z, self.vx, self.vy, self.vz):
            pid.reset_filter(mask)
        self.attitude_desired[mask, 0] = att[mask, 0]
        self.attitude_desired[mask, 1] = att[mask, 1]

    # --- position_controller_pid.c ------------------------------------------------------------------
    def position_controller(self, sp: Setpoint, state: FwState) -> None:
        """positionController + velocityController: sets actuator_thrust and the desired roll and pitch."""
        p = self.params
        yaw = np.radians(state.attitude[:, 2])
        c, s = np.cos(yaw), np.sin(yaw)
        sx = sp.position[:, 0] * c + sp.position[:, 1] * s
        sy = -sp.position[:, 0] * s + sp.position[:, 1] * c
        px = state.position[:, 0] * c + state.position[:, 1] * s
        py = -state.position[:, 0] * s + state.position[:, 1] * c
        gvx, gvy = sp.velocity[:, 0], sp.velocity[:, 1]
        vx_sp = np.where(sp.mode[:, MX] == MODE_ABS, np.nan, gvx * c + gvy * s)
        vy_sp = np.where(sp.mode[:, MY] == MODE_ABS, np.nan, gvy * c - gvx * s)
        vz_sp = sp.velocity[:, 2].copy()
        # the PIDs run for every vehicle (one array update); a vehicle whose axis is not absolute keeps the
        # setpoint's velocity, and its position PID's state is not advanced
        vx_sp = self._masked(self.x, sx, px, sp.mode[:, MX] == MODE_ABS, vx_sp)
        vy_sp = self._masked(self.y, sy, py, sp.mode[:, MY] == MODE_ABS, vy_sp)
        vz_sp = self._masked(self.z, sp.position[:, 2], state.position[:, 2], sp.mode[:, MZ] == MODE_ABS, vz_sp)
        bvx = state.velocity[:, 0] * c + state.velocity[:, 1] * s
        bvy = -state.velocity[:, 0] * s + state.velocity[:, 1] * c
        pitch = -self.vx.update(vx_sp, bvx)
        roll = -self.vy.update(vy_sp, bvy)
        self.attitude_desired[:, 0] = np.clip(roll, -p.roll_limit, p.roll_limit)
        self.attitude_desired[:, 1] = np.clip(pitch, -p.pitch_limit, p.pitch_limit)
        thrust = self.vz.update(vz_sp, state.velocity[:, 2]) * p.thrust_scale + p.thrust_base
        self.actuator_thrust = np.clip(np.maximum(thrust, p.thrust_min), 0.0, UINT16_MAX)

    @staticmethod
    def _masked(pid: Pid, desired, measured, on: np.ndarray, otherwise: np.ndarray) -> np.ndarray:
        """pid's output where on, else otherwise; pid's state advances only where on."""
        if on.all():
            return pid.update(desired, measured)
        if not on.any():
            return otherwise
        keep = (pid.error.copy(), pid.prev.copy(), pid.integ.copy(), pid.deriv.copy(),
                None if pid.filter is None else (pid.filter.d1.copy(), pid.filter.d2.copy()))
        out = pid.update(desired, measured)
        off = ~on
        pid.error[off], pid.prev[off], pid.integ[off], pid.deriv[off] = (k[off] for k in keep[:4])
        filt = keep[4]
        if pid.filter is not None and filt is not None:
            pid.filter.d1[off], pid.filter.d2[off] = filt[0][off], filt[1][off]
        return np.where(on, out, otherwise)

    # --- controller_pid.c ---------------------------------------------------------------------------
    def step(self, tick: int, sp: Setpoint, state: FwState, gyro: np.ndarray) -> Control:
        """controllerPid at main-loop tick ``tick`` with the setpoint, the state and the gyro (N, 3) deg/s."""
        p = self.params
        changed = np.any(sp.mode != self.previous_mode, axis=1) | (not self._started)
        self.previous_mode = sp.mode.copy()
        self._started = True
        # a warm start (CfPidController airborne, set_integrals before the first step): those integrals survive
        kept = {name: (mask, getattr(self, name).integ[mask]) for name, mask in self.keep_once.items()}
        self.reinitialize(state, changed)
        for name, (mask, integ) in kept.items():
            getattr(self, name).integ[mask] = integ
        self.keep_once = {}
        attitude_tick = bool(executes(ATTITUDE_RATE, tick))
        if attitude_tick:
            yaw_mode = sp.mode[:, MYAW]
            dt = 1.0 / ATTITUDE_RATE
            vel = cap_angle(self.attitude_desired[:, 2] + sp.attitude_rate[:, 2] * dt)
            if p.yaw_max_delta != 0.0:
                delta = cap_angle(vel - state.attitude[:, 2])
                vel = np.where(delta > p.yaw_max_delta, state.attitude[:, 2] + p.yaw_max_delta,
                               np.where(delta < -p.yaw_max_delta, state.attitude[:, 2] - p.yaw_max_delta, vel))
            yaw = np.where(yaw_mode == MODE_VELOCITY, vel,
                           np.where(yaw_mode == MODE_ABS, sp.attitude[:, 2], self.attitude_desired[:, 2]))
            self.attitude_desired[:, 2] = cap_angle(yaw)
        if executes(POSITION_RATE, tick):
            self.position_controller(sp, state)
        if attitude_tick:
            manual_z = sp.mode[:, MZ] == MODE_DISABLE
            self.actuator_thrust = np.where(manual_z, sp.thrust, self.actuator_thrust)
            manual_xy = (sp.mode[:, MX] == MODE_DISABLE) | (sp.mode[:, MY] == MODE_DISABLE)
            self.attitude_desired[manual_xy, 0] = sp.attitude[manual_xy, 0]
            self.attitude_desired[manual_xy, 1] = sp.attitude[manual_xy, 1]
            att, des = state.attitude, self.attitude_desired
            rate_d = np.column_stack([self.roll.update(des[:, 0], att[:, 0]),
                                      self.pitch.update(des[:, 1], att[:, 1]),
                                      self.yaw.update(des[:, 2], att[:, 2], yaw=True)])
            rate_d[:, 0] = np.where(sp.mode[:, MROLL] == MODE_VELOCITY, sp.attitude_rate[:, 0], rate_d[:, 0])
            rate_d[:, 1] = np.where(sp.mode[:, MPITCH] == MODE_VELOCITY, sp.attitude_rate[:, 1], rate_d[:, 1])
            self.rate_desired = rate_d
            # the rate loop takes the legacy pitch rate: minus the gyro's y
            self.outputs = np.column_stack([
                saturate_int16(self.roll_rate.update(rate_d[:, 0], gyro[:, 0])),
                saturate_int16(self.pitch_rate.update(rate_d[:, 1], -gyro[:, 1])),
                saturate_int16(self.yaw_rate.update(rate_d[:, 2], gyro[:, 2]))])
            self.roll_out, self.pitch_out, self.yaw_out = self.outputs[:, 0], self.outputs[:, 1], -self.outputs[:, 2]
            self.cmd_thrust = self.thrust.copy()
        self.thrust = self.actuator_thrust.copy()
        off = self.thrust == 0
        if off.any():
            self.roll_out = np.where(off, 0.0, self.roll_out)
            self.pitch_out = np.where(off, 0.0, self.pitch_out)
            self.yaw_out = np.where(off, 0.0, self.yaw_out)
            self.cmd_thrust = np.where(off, 0.0, self.cmd_thrust)
            self.reinitialize(state, off)
            self.attitude_desired[off, 2] = state.attitude[off, 2]
        return Control(thrust=self.thrust.copy(), roll=self.roll_out.copy(), pitch=self.pitch_out.copy(),
                       yaw=self.yaw_out.copy(), attitude_desired=self.attitude_desired.copy(),
                       cmd_thrust=self.cmd_thrust.copy())


def _with_filter(gains, cutoff):
    from dataclasses import replace
    return replace(gains, d_filter_cutoff=cutoff)
