"""The firmware's controllers through mjquad's public contract: ``cf-pid`` (:class:`CfPidController`, the
default cascaded PID) and ``cf-mellinger`` (:class:`CfMellingerController`), each followed by the firmware's
power distribution and battery compensation (:mod:`mjquad.controllers.crazyflie.power`), and the motor PWM
turned into the model's actuator commands.

    ctrl = CfPidController(plant.params)                  # a Crazyflie-class model (below)
    log = simulate(plant, ctrl, get_scenario("helix"))    # Command(actuators=thrust (N, 4) N)

What the controller sees is mjquad's state as a perfect estimator would give it and the reference as the
high-level commander would send it (:func:`~mjquad.controllers.crazyflie.frames.setpoint_from_reference`).
Each ``compute`` is one tick of the firmware's 1 kHz main loop at a 1 ms control period, or the attitude
loop's tick of two main-loop ticks at 2 ms (500 Hz); other periods are refused, since the firmware's loops
and PIDs run at fixed rates. The motors' PWM becomes thrust in N with ``motor_model(pwm (N, 4),
vbat (N,)) -> (N, 4) N``: by default the model's own PWM-to-thrust map when its MJCF holds one
(``<numeric name="mjquad_thrust_map">``: the identified assets/crazyflie21.xml), else the firmware's own
model of its motors (:func:`~mjquad.controllers.crazyflie.power.thrust_of_pwm`: the cubic fit its
battery compensation inverts, at the battery voltage, so on such a model the compensated chain gives each
motor the thrust the firmware meant).

Vehicle: four thrust motors (ctrl = thrust in N) in the firmware's order and X layout, M1 front right
(+x, -y), M2 back right, M3 back left, M4 front left, M1 and M3 counter-clockwise seen from above
(``tests/airframes/crazyflie.xml``); anything else is an InputError naming what differs.

vbat: the battery voltage, V: a number, or a function of the control time t (s) returning a number or
(N,) (a logged voltage); the supply filter starts at the first call's voltage (a firmware long powered).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from mjquad.controllers.contract import Command
from mjquad.controllers.crazyflie.frames import gyro_from_mjquad, setpoint_from_reference, state_from_mjquad
from mjquad.controllers.crazyflie.mellinger import MellingerLaw
from mjquad.controllers.crazyflie.params import (
    MAIN_RATE,
    UINT16_MAX,
    CfPidParams,
    MellingerParams,
    PowerParams,
)
from mjquad.controllers.crazyflie.pid import CfPidLaw
from mjquad.controllers.crazyflie.power import PowerDistribution, cap, compensate, thrust_of_pwm
from mjquad.errors import InputError
from mjquad.vehicle.params import QuadParams

#: signs of (x, y) of M1..M4 and their spin (+1 counter-clockwise about +z_b) in the firmware's layout
LAYOUT = ((1, -1), (-1, -1), (-1, 1), (1, 1))
SPINS = (1.0, -1.0, 1.0, -1.0)


def check_crazyflie(params, name: str) -> None:
    """InputError unless params is a Crazyflie-class vehicle (module docstring)."""
    if not isinstance(params, QuadParams):
        raise InputError(f"{name}: params must be QuadParams, got {type(params).__name__}")
    where = f" ({params.source})" if params.source else ""
    if params.actuator != "thrust":
        raise InputError(f"{name} is the Crazyflie firmware's controller: it needs a model whose four motors take "
                         f"thrust in N (ctrl = thrust), like assets/crazyflie21.xml or tests/airframes/crazyflie.xml; "
                         f"this vehicle{where} has {params.actuator!r} actuators")
    pos = params.positions
    signs = tuple((int(np.sign(x)), int(np.sign(y))) for x, y in pos[:, :2])
    if signs != LAYOUT or tuple(params.spin_signs) != SPINS:
        raise InputError(f"{name}: the model's actuators{where} must be the firmware's M1..M4 in order: front right "
                         f"(+x, -y), back right, back left, front left, M1 and M3 counter-clockwise; got sites with "
                         f"(x, y) signs {signs} and spins {tuple(params.spin_signs)}")


def _battery(vbat, owner: str):
    if callable(vbat):
        return vbat
    if not (isinstance(vbat, (int, float)) and np.isfinite(vbat) and vbat > 0):
        raise InputError(f"{owner}: vbat must be a positive voltage (V) or a function of t, got {vbat!r}")
    v = float(vbat)
    return lambda t: v


class FirmwareController:
    """What cf-pid and cf-mellinger share (module docstring): subclasses set ``name`` and ``_law(n)``."""

    name = "crazyflie-firmware"

    def __init__(self, params: QuadParams, *, vbat=3.7, power: PowerParams = PowerParams(), motor_model=None,
                 airborne: bool = True):
        check_crazyflie(params, self.name)
        self.airborne = bool(airborne)
        self.params, self.power_params = params, power
        self.vbat = _battery(vbat, self.name)
        if motor_model is not None and not callable(motor_model):
            raise InputError(f"{self.name}: motor_model must be a function (pwm (N, 4), vbat (N,) V) -> thrust "
                             f"(N, 4) N, got {motor_model!r}")
        self.motor_model = motor_model if motor_model is not None else self._default_motor_model()
        self.reset(1)

    def _default_motor_model(self):
        """The model's own PWM-to-thrust map when its MJCF holds one (:class:`mjquad.vehicle.thrustmap.
        ThrustMap`, e.g. the identified assets/crazyflie21.xml), else the firmware's own model of its motors
        (the cubic fit its battery compensation inverts)."""
        source = self.params.source
        if source and Path(source).is_file():
            import mujoco

            from mjquad.vehicle.thrustmap import NUMERIC, ThrustMap
            model = mujoco.MjModel.from_xml_path(str(source))
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, NUMERIC) >= 0:
                self.motor_model_name = f"the model's thrust map ({NUMERIC})"
                return ThrustMap.from_model(model, source=str(source))
        power = self.power_params
        self.motor_model_name = "the firmware's motor model"
        return lambda pwm, vbat: thrust_of_pwm(pwm, vbat, power)

    def reset(self, n_vehicles: int = 1, *, dt: float = 0.002, position_loop=True) -> None:
        """Power-on state for N vehicles at control period dt (0.001 or 0.002 s); position_loop: bool or
        (N,) (True: the setpoint's x, y are absolute; False: its roll and pitch, the paper's steps)."""
        ticks = dt * MAIN_RATE if isinstance(dt, (int, float, np.floating)) and np.isfinite(dt) else 0.0
        if round(ticks) not in (1, 2) or abs(ticks - round(ticks)) > 1e-9:
            raise InputError(f"{self.name} runs the firmware's 1 kHz main loop (attitude 500 Hz, position 100 Hz): "
                             f"fly it at a control rate of 1000 or 500 Hz; the control period {dt!r} s is neither "
                             "1 ms nor 2 ms")
        N = int(n_vehicles)
        if N < 1:
            raise InputError(f"{self.name}: n_vehicles must be >= 1, got {n_vehicles}")
        loop = np.asarray(position_loop, dtype=bool)
        if loop.shape not in ((), (N,)):
            raise InputError(f"{self.name}: position_loop must be one bool or {N} bools, got shape {loop.shape}")
        self.n_vehicles, self.dt, self.ticks = N, float(dt), int(round(ticks))
        self.position_loop = np.broadcast_to(loop, (N,)).copy()
        self.law = self._law(N)
        self.power = PowerDistribution(N, self.power_params)
        self._calls = 0
        self.pwm = np.zeros((N, 4))

    def _law(self, n: int):
        raise NotImplementedError

    def _voltage(self, t: float) -> np.ndarray:
        return np.broadcast_to(np.asarray(self.vbat(t), dtype=float), (self.n_vehicles,)).copy()

    def compute(self, t: float, X: np.ndarray, ref: np.ndarray) -> Command:
        """One firmware tick (module docstring): Command(actuators=motor thrusts (N, 4) N, attitude_ref)."""
        N = self.n_vehicles
        X, ref = np.asarray(X, dtype=float), np.asarray(ref, dtype=float)
        if X.shape not in ((12,), (N, 12)) or ref.shape not in ((6, 3), (N, 6, 3)) or X.reshape(-1, 12).shape[0] != N:
            raise InputError(f"{self.name}: X must have shape (N, 12) and ref (N, 6, 3) with N = {N} (the "
                             f"reset's), got {X.shape} and {ref.shape}")
        X, ref = X.reshape(N, 12), np.broadcast_to(ref, (N, 6, 3))
        v = self._voltage(t)
        if self._calls == 0:
            self.power.supply[:] = v
            if self.airborne:
                self._warm_start(v)
        tick = self._calls * self.ticks
        control = self.law.step(tick, setpoint_from_reference(ref, self.position_loop), state_from_mjquad(X),
                                gyro_from_mjquad(X))
        self.power.filter_supply(v, 1)
        self.pwm, _ = self.power(control.thrust, control.roll, control.pitch, control.yaw)
        self.power.filter_supply(v, self.ticks - 1)
        self._calls += 1
        thrust = np.asarray(self.motor_model(self.pwm, v), dtype=float)
        return Command(actuators=thrust, attitude_ref=self._attitude_ref(control))

    def _attitude_ref(self, control) -> np.ndarray:
        raise NotImplementedError

    def _warm_start(self, vbat: np.ndarray) -> None:
        """Nothing by default (cf-pid sets its thrust integral)."""

    def hover_command(self, vbat: np.ndarray) -> np.ndarray:
        """(N,) the thrust command (thrust units) whose compensated PWM makes the motors hold the vehicle's
        weight at vbat (N,) V, by bisection through the power distribution and the motor model (65535 when
        even the full command cannot)."""
        weight = self.params.mass * self.params.g / 4.0
        lo, hi = np.zeros(len(vbat)), np.full(len(vbat), UINT16_MAX)
        supply = np.asarray(vbat, dtype=float)
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            pwm, _ = cap(compensate(np.repeat(mid[:, None], 4, axis=1), supply, self.power_params), self.power_params)
            thrust = np.asarray(self.motor_model(pwm, supply), dtype=float).mean(axis=1)
            lo, hi = np.where(thrust < weight, mid, lo), np.where(thrust < weight, hi, mid)
        return hi


class CfPidController(FirmwareController):
    """cf-pid: the firmware's cascaded PID (:mod:`mjquad.controllers.crazyflie.pid`), its power distribution
    and battery compensation. pid: :class:`~mjquad.controllers.crazyflie.params.CfPidParams`; vbat, power, motor_model:
    the module docstring."""

    name = "cf-pid"

    def __init__(self, params: QuadParams, *, pid: CfPidParams = CfPidParams(), vbat=3.7,
                 power: PowerParams = PowerParams(), motor_model=None, airborne: bool = True):
        self.pid_params = pid
        super().__init__(params, vbat=vbat, power=power, motor_model=motor_model, airborne=airborne)

    def _law(self, n: int):
        return CfPidLaw(n, self.pid_params)

    def _warm_start(self, vbat: np.ndarray) -> None:
        """The state of a firmware that has taken off: the vertical-velocity PID's integral at the value whose
        thrust command holds the weight (thrust = vz.ki * integral * thrust_scale + thrust_base), clamped
        to its limit."""
        p = self.pid_params
        cold = ~self.law.keep_once.get("vz", np.zeros(self.n_vehicles, bool))   # not set by set_integrals
        integ = (self.hover_command(vbat) - p.thrust_base) / (p.vz.ki * p.thrust_scale)
        integ = np.clip(integ, -p.vz.i_limit, p.vz.i_limit) if p.vz.i_limit else integ
        if cold.any():
            self.law.set_integrals({"vz": integ[cold]}, vehicles=cold)

    def set_integrals(self, values, vehicles=None) -> None:
        """Set the firmware PIDs' integrals of the vehicles of the last reset: values maps a PID's name ("x", "y", "z", "vx", "vy",
        "vz", the attitude and rate PIDs: :data:`mjquad.controllers.crazyflie.pid.PID_NAMES`) to one value or
        one per selected vehicle, in the firmware's units; vehicles: indices or an (N,) mask (None: all). Set
        before the first compute, they survive the firmware's reinitialisation (a "vz" set so replaces the
        airborne warm start for those vehicles); e.g. a real flight's integrals at its start from its log
        (:func:`mjquad.controllers.crazyflie.replay.pid_integrals`). InputError for an unknown name, a wrong
        count or a non-finite value."""
        self.law.set_integrals(values, vehicles)

    def _attitude_ref(self, control) -> np.ndarray:
        att = control.attitude_desired
        return np.column_stack([np.radians(att[:, 0]), -np.radians(att[:, 1])])


class CfMellingerController(FirmwareController):
    """cf-mellinger: the firmware's Mellinger controller (:mod:`mjquad.controllers.crazyflie.mellinger`), its
    power distribution and battery compensation. mellinger: :class:`~mjquad.controllers.crazyflie.params.
    MellingerParams`; vbat, power, motor_model: the module docstring."""

    name = "cf-mellinger"

    def __init__(self, params: QuadParams, *, mellinger: MellingerParams = MellingerParams(), vbat=3.7,
                 power: PowerParams = PowerParams(), motor_model=None, airborne: bool = True):
        self.mellinger_params = mellinger
        super().__init__(params, vbat=vbat, power=power, motor_model=motor_model, airborne=airborne)

    def _law(self, n: int):
        return MellingerLaw(n, self.mellinger_params)

    def _attitude_ref(self, control) -> np.ndarray:
        R = self.law.R_desired
        return np.column_stack([np.arctan2(R[:, 2, 1], R[:, 2, 2]), -np.arcsin(np.clip(R[:, 2, 0], -1.0, 1.0))])
