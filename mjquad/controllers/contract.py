"""The public controller contract: what a controller is to :func:`mjquad.simulate`, typed and checked.

A controller is any object with

    name: str
    reset(n_vehicles: int, *, dt: float) -> None      # before a flight: N vehicles, control period dt (s)
    compute(t: float, X, ref) -> Command              # every control period

and optionally

    observe(applied: Applied) -> None                 # right after simulate mixed that step's command
    reset(..., position_loop=...)                     # a keyword simulate passes when reset accepts it

``t`` is the control time in s (row k of the flight: t = k dt). ``X`` is (N, 12) in the layout of
:mod:`mjquad.vehicle.state` ([phi, dphi, theta, dtheta, psi, dpsi, z, dz, x, dx, y, dy], rad, rad/s, m,
m/s; what the controller measures, so sensor noise is in it). ``ref`` is (N, 6, 3): the channels
``state.CHANNEL_NAMES`` (phi, theta, psi, z, x, y) times (value, first, second derivative).
``position_loop`` (bool array (N,)) says per vehicle whether the scenario commands x, y (True: trajectories)
or phi, theta directly (False: the paper's attitude and altitude steps).

:class:`Command` carries exactly one of a body wrench, rotor speeds or actuator commands (each actuator's
ctrl in the model's own unit); :func:`mjquad.simulate` mixes and
saturates in one place (:class:`mjquad.Mixer`), records the applied wrench and the saturation flags, and
hands them back through ``observe`` before the next ``compute``. A user's controller gets complete results
or a clear :class:`~mjquad.errors.InputError` (a wrong type or shape is one; a non-finite command ends the
flight as failed, with the reason).
"""
from __future__ import annotations

import dataclasses
import inspect
import math
from typing import Protocol, runtime_checkable

import numpy as np

from mjquad.errors import InputError, failure_text  # noqa: F401  (failure_text re-exported)


def _array(name: str, value, width: int | None) -> np.ndarray:
    """value (not None) as a read-only float copy (N, width) (any width when None)."""
    a = np.array(value, dtype=float)
    if a.ndim != 2 or (width is not None and a.shape[1] != width):
        want = f"(N, {width})" if width is not None else "(N, G)"
        raise InputError(f"Command.{name} must have shape {want}, got {a.shape}")
    a.flags.writeable = False
    return a


#: The kinds of command a Command may hold (exactly one).
KINDS = ("wrench", "rotor_speeds", "actuators")


@dataclasses.dataclass(frozen=True)
class Command:
    """What a controller asks for at one control step, for N vehicles.

    Exactly one of:
        wrench: (N, 4) [collective thrust T (N), tau_x, tau_y, tau_z (N m)] in the body frame (z_b up,
            x_b forward), about the centre of mass.
        rotor_speeds: (N, 4) rad/s, rotors in the order of the model's actuators (vehicles whose actuators take
            ctrl = Omega^2 only; thrust motors and a body wrench take a wrench or actuator commands).
        actuators: (N, 4) each actuator's command in the model's own unit (its ctrl: Omega^2 in rad^2/s^2
            for rotor-speed motors, thrust in N for thrust motors, each actuator's own unit for a body
            wrench), in the order of the model's actuators; clipped to the actuators' ctrlrange and applied
            as given (no mixing, no priority mode). Any vehicle class takes it.
    Optional, recorded in the log when present (NaN when absent; no metric of a tracked channel needs them):
        attitude_ref: (N, 2) [phi_d, theta_d] rad, or (N, 2, 3) with their first and second derivatives:
            the attitude the controller aimed for (an outer position loop's command).
        gains: (N, G) the gains used at this step (any G, the same at every step).
        lyapunov: (N, 4) Lyapunov functions of phi, theta, psi, z (units of the squared channel).
    Arrays are copied and made read-only: a controller may reuse its own arrays from one step to the next.
    """

    wrench: np.ndarray | None = None
    rotor_speeds: np.ndarray | None = None
    actuators: np.ndarray | None = None
    attitude_ref: np.ndarray | None = None
    gains: np.ndarray | None = None
    lyapunov: np.ndarray | None = None

    def __post_init__(self):
        given = [k for k in KINDS if getattr(self, k) is not None]
        if len(given) != 1:
            raise InputError("a Command holds exactly one of wrench (N, 4), rotor_speeds (N, 4) or actuators "
                             f"(N, 4), got {' and '.join(given) if given else 'none'}")
        set_ = object.__setattr__
        main = _array(given[0], getattr(self, given[0]), 4)
        set_(self, given[0], main)
        n = main.shape[0]
        att = self.attitude_ref
        if att is not None:
            att = np.array(att, dtype=float)
            if att.ndim == 2 and att.shape[1:] == (2,):
                full = np.full(att.shape + (3,), np.nan)       # derivatives not given
                full[..., 0] = att
                att = full
            elif att.ndim != 3 or att.shape[1:] != (2, 3):
                raise InputError(f"Command.attitude_ref must have shape (N, 2) or (N, 2, 3), got {att.shape}")
            att.flags.writeable = False
            set_(self, "attitude_ref", att)
        if self.gains is not None:
            set_(self, "gains", _array("gains", self.gains, None))
        if self.lyapunov is not None:
            set_(self, "lyapunov", _array("lyapunov", self.lyapunov, 4))
        for what in ("attitude_ref", "gains", "lyapunov"):
            a = getattr(self, what)
            if a is not None and a.shape[0] != n:
                raise InputError(f"the arrays of a Command must share their first dimension N: {what} has "
                                 f"{a.shape[0]} rows, the {self.kind} {n}")

    @property
    def n_vehicles(self) -> int:
        return getattr(self, self.kind).shape[0]

    @property
    def kind(self) -> str:
        """'wrench', 'rotor_speeds' or 'actuators'."""
        return next(k for k in KINDS if getattr(self, k) is not None)


def own_command(wrench: np.ndarray, attitude_ref: np.ndarray) -> Command:
    """The Command(wrench=wrench, attitude_ref=attitude_ref) of a built-in controller, without the checks and
    copies the constructor makes for any other caller: wrench (N, 4) and attitude_ref (N, 2) float arrays the
    caller made for this Command alone and never touches again (they are made read-only here). The same
    Command, field for field, as the checked constructor builds (tests/test_fast_laws.py)."""
    full = np.full(attitude_ref.shape + (3,), np.nan)       # derivatives not given, as __post_init__
    full[..., 0] = attitude_ref
    wrench.flags.writeable = False
    full.flags.writeable = False
    cmd = object.__new__(Command)
    set_ = object.__setattr__
    for name, value in (("wrench", wrench), ("rotor_speeds", None), ("actuators", None), ("attitude_ref", full),
                        ("gains", None), ("lyapunov", None)):
        set_(cmd, name, value)
    return cmd


@dataclasses.dataclass(frozen=True)
class Applied:
    """What simulate applied after mixing a Command (given to ``observe``).

    t: control time, s.  rotor_speeds: (N, 4) rad/s sent to the motors (after saturation; before a control
    delay; the per-actuator channel: sqrt(N) for thrust motors, a body wrench's ctrl itself).  wrench: (N, 4) [T N, tau_x, tau_y, tau_z N m] those speeds produce.  saturated: (N,) bool, a
    rotor was clipped.
    """

    t: float
    rotor_speeds: np.ndarray
    wrench: np.ndarray
    saturated: np.ndarray


@runtime_checkable
class Controller(Protocol):
    """The controller contract (module docstring). ``observe`` and a ``position_loop`` keyword of ``reset``
    are optional and not part of the protocol check."""

    name: str

    def reset(self, n_vehicles: int, *, dt: float) -> None: ...

    def compute(self, t: float, X: np.ndarray, ref: np.ndarray) -> Command: ...


def check_controller(controller) -> None:
    """InputError unless ``controller`` has the contract's members (a name, callable reset and compute)."""
    missing = [m for m in ("reset", "compute") if not callable(getattr(controller, m, None))]
    name = getattr(controller, "name", None)
    kind = type(controller).__name__
    if missing or not isinstance(name, str) or not name:
        what = ", ".join(missing + ([] if isinstance(name, str) and name else ["name (a non-empty str)"]))
        raise InputError(f"{kind} is not a controller: it lacks {what} (see "
                         "mjquad.Controller: name, reset(n_vehicles, *, dt), compute(t, X, ref) -> Command)")
    if not _accepts(controller.reset, 1, dt=0.002):
        raise InputError(f"controller {name!r}: reset must accept reset(n_vehicles, *, dt), got "
                         f"reset{_signature(controller.reset)}")
    if not _accepts(controller.compute, 3):
        raise InputError(f"controller {name!r}: compute must accept compute(t, X, ref), got "
                         f"compute{_signature(controller.compute)}")


def _signature(fn) -> str:
    try:
        return str(inspect.signature(fn))
    except (TypeError, ValueError):
        return "(?)"


def _accepts(fn, n: int, **keywords) -> bool:
    """Whether fn (a bound method) can be called with n positional arguments and the keywords (an
    unreadable signature, e.g. of a compiled callable: yes)."""
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return True
    try:
        sig.bind(*range(n), **keywords)
    except TypeError:
        return False
    return True


def takes_keyword(fn, keyword: str) -> bool:
    """Whether fn accepts ``keyword`` as a keyword argument (explicitly or through **kwargs)."""
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return False
    return any(p.kind is p.VAR_KEYWORD or (p.name == keyword and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD))
               for p in params)


#: The default control rate where the physics allows it, Hz (mjquad's 1 ms step: 500 Hz).
DEFAULT_CONTROL_RATE = 500.0


def default_substeps(timestep: float) -> int:
    """Physics steps per control period by default: the fewest that bring the control rate to at most
    :data:`DEFAULT_CONTROL_RATE` (2 at 1 ms, 1 at 2 ms and longer steps), for a physics step of timestep s."""
    return max(1, math.ceil(1.0 / timestep / DEFAULT_CONTROL_RATE - 1e-9))


class ControllerError(InputError):
    """A user's controller raised an exception (its type, message and where are in the text; the original
    exception is the __cause__)."""


def raised(name: str, method: str, exc: BaseException, *, kind: str = "controller",
           error: type[InputError] = ControllerError) -> InputError:
    """The ControllerError for an exception raised inside controller ``name``'s ``method`` (kind and error
    name another user object: mjquad.estimation's estimators)."""
    return error(f"{kind} {name!r}: {method}() raised {failure_text(exc)}")


def as_command(obj, n_vehicles: int, name: str) -> Command:
    """``obj`` checked as the Command of N vehicles from the controller ``name``; InputError otherwise."""
    if not isinstance(obj, Command):
        raise InputError(f"controller {name!r}: compute() returned {type(obj).__name__}, expected "
                         "mjquad.Command(wrench=(N, 4)), Command(rotor_speeds=(N, 4)) or Command(actuators=(N, 4))")
    if obj.n_vehicles != n_vehicles:
        raise InputError(f"controller {name!r}: compute() returned a Command for {obj.n_vehicles} vehicles, "
                         f"the flight has {n_vehicles}")
    return obj
