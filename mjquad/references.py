"""Reference signals with first and second derivatives, and the named scenarios.

**Contract.** A reference is a callable ``ref(t)`` with ``t`` in seconds, a float or an array of shape (T,).
It returns, for every commanded channel in the order of :data:`mjquad.state.CHANNEL_NAMES`
("phi", "theta", "psi", "z", "x", "y"), the triple [value, first derivative, second derivative] in
(rad, rad/s, rad/s^2) or (m, m/s, m/s^2): shape (6, 3) for a float, (T, 6, 3) for an array. Any callable
with that behaviour works; the classes here are building blocks for it.

- 1-D signals (:class:`Signal`: ``sig(t)`` -> (3,) or (T, 3)): :class:`Constant`, :class:`Step`,
  :class:`Ramp`, :class:`Sinusoid`.
- Six-channel references: :class:`ChannelReference` (one signal per channel), and the trajectories
  :class:`Helix`, :class:`Circle` and :class:`Figure8` built from it.

The yaw reference is continuous (not wrapped); the controller wraps the yaw *error*. For trajectories
(Helix, Circle, Figure8) the phi and theta channels are **0**: on those scenarios the roll and pitch
commands come from the controller's outer position loop (MODEL_AND_CONTROL.md §4.3), which only reads the
x, y (and z) channels of the reference. For the paper's unit steps the position loop is off and the x, y
channels are held at the start position, unused.

The array path writes every channel straight into one preallocated (T, 6, 3) array, so precomputing the
reference of a whole flight costs one allocation plus a few temporaries.

**Scenarios.** :class:`Scenario` bundles a reference, a default duration, the initial state and whether
the outer position loop is on; :data:`SCENARIOS` maps each name to a zero-argument factory (default
:data:`DEFAULT_SCENARIO` = "helix"); :func:`get_scenario` validates a user-supplied name. Override the
duration with :meth:`Scenario.with_duration` (or ``dataclasses.replace``). The initial state fixes the
12-state only; the rotor speeds are the plant's reset default (hover speed).
"""
from __future__ import annotations

import dataclasses
import math
import types
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from . import state as S
from .errors import InputError

#: Hover height of the MJCF "hover" keyframe and of the paper's step runs, m.
HOVER_HEIGHT = 1.0
N_CHANNELS = len(S.CHANNEL_NAMES)


def _finite(owner: str, **values: float) -> None:
    for name, v in values.items():
        if not (isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(v)):
            raise InputError(f"{owner}: {name} must be a finite number, got {v!r}")


def _flat_time(t) -> tuple[np.ndarray, tuple[int, ...]]:
    t = np.asarray(t, dtype=float)
    return t.reshape(-1), t.shape


# ---------------------------------------------------------------------------------------------- signals
class Signal:
    """A 1-D signal: ``sig(t)`` -> [value, d/dt, d^2/dt^2], shape (3,) for a float t, (T, 3) for (T,)."""

    def fill(self, t: np.ndarray, out: np.ndarray) -> None:
        """Write the signal at times t (T,) s into out (T, 3) (possibly a strided view)."""
        raise NotImplementedError

    def __call__(self, t) -> np.ndarray:
        flat, shape = _flat_time(t)
        out = np.empty((flat.size, 3))
        self.fill(flat, out)
        return out.reshape(shape + (3,))


@dataclass(frozen=True)
class Constant(Signal):
    """value (rad or m) for all t; derivatives 0."""

    value: float = 0.0

    def __post_init__(self):
        _finite("Constant", value=self.value)

    def fill(self, t, out):
        out[:, 0] = self.value
        out[:, 1:] = 0.0


@dataclass(frozen=True)
class Step(Signal):
    """Ideal step: ``base`` for t < t0 and ``base + amplitude`` for t >= t0 (s); derivatives 0.

    With t0 = 0 the reference is already at the new value at t = 0 (the paper's unit steps).
    """

    amplitude: float = 1.0
    t0: float = 0.0
    base: float = 0.0

    def __post_init__(self):
        _finite("Step", amplitude=self.amplitude, t0=self.t0, base=self.base)

    def fill(self, t, out):
        np.greater_equal(t, self.t0, out=out[:, 0])   # bool -> 0.0 / 1.0
        out[:, 0] *= self.amplitude
        out[:, 0] += self.base
        out[:, 1:] = 0.0


@dataclass(frozen=True)
class Ramp(Signal):
    """offset + rate * t (rate in unit/s): constant first derivative, second derivative 0."""

    rate: float = 0.0
    offset: float = 0.0

    def __post_init__(self):
        _finite("Ramp", rate=self.rate, offset=self.offset)

    def fill(self, t, out):
        np.multiply(t, self.rate, out=out[:, 0])
        out[:, 0] += self.offset
        out[:, 1] = self.rate
        out[:, 2] = 0.0


@dataclass(frozen=True)
class Sinusoid(Signal):
    """offset + amplitude * sin(omega * t + phase); omega in rad/s, phase in rad."""

    amplitude: float = 1.0
    omega: float = 1.0
    phase: float = 0.0
    offset: float = 0.0

    def __post_init__(self):
        _finite("Sinusoid", amplitude=self.amplitude, omega=self.omega, phase=self.phase, offset=self.offset)

    def fill(self, t, out):
        a, w = self.amplitude, self.omega
        arg = out[:, 0]
        np.multiply(t, w, out=arg)
        arg += self.phase
        np.cos(arg, out=out[:, 1])
        np.sin(arg, out=arg)                          # in place: out[:, 0] = sin
        np.multiply(out[:, 0], -a * w * w, out=out[:, 2])
        out[:, 1] *= a * w
        out[:, 0] *= a
        out[:, 0] += self.offset


def _as_signal(channel: str, s) -> Signal:
    if isinstance(s, Signal):
        return s
    if isinstance(s, (int, float, np.floating, np.integer)):
        return Constant(float(s))
    raise InputError(f"reference channel {channel!r}: expected a Signal or a number, got {s!r}")


# ----------------------------------------------------------------------------------- six-channel references
class Reference:
    """A six-channel reference: ``ref(t)`` -> (6, 3) for a float t, (T, 6, 3) for t of shape (T,)."""

    def fill(self, t: np.ndarray, out: np.ndarray) -> None:
        """Write the reference at times t (T,) s into out (T, 6, 3)."""
        raise NotImplementedError

    def __call__(self, t) -> np.ndarray:
        flat, shape = _flat_time(t)
        out = np.empty((flat.size, N_CHANNELS, 3))
        self.fill(flat, out)
        return out.reshape(shape + (N_CHANNELS, 3))


@dataclass(frozen=True)
class ChannelReference(Reference):
    """One 1-D :class:`Signal` per channel (a number means a :class:`Constant`); unset channels are 0."""

    phi: Signal = Constant(0.0)
    theta: Signal = Constant(0.0)
    psi: Signal = Constant(0.0)
    z: Signal = Constant(0.0)
    x: Signal = Constant(0.0)
    y: Signal = Constant(0.0)

    def __post_init__(self):
        for name in S.CHANNEL_NAMES:
            object.__setattr__(self, name, _as_signal(name, getattr(self, name)))

    @property
    def signals(self) -> tuple[Signal, ...]:
        """The six signals in channel order."""
        return tuple(getattr(self, name) for name in S.CHANNEL_NAMES)

    def fill(self, t, out):
        for c, sig in enumerate(self.signals):
            sig.fill(t, out[:, c, :])


class _Composite(Reference):
    """A reference defined by the ChannelReference its parameters build (stored in ``channels``)."""

    channels: ChannelReference

    def _build(self) -> ChannelReference:
        raise NotImplementedError

    def __post_init__(self):
        object.__setattr__(self, "channels", self._build())

    def fill(self, t, out):
        self.channels.fill(t, out)


@dataclass(frozen=True)
class Helix(_Composite):
    """Circle of ``radius`` (m) about ``center`` (x, y) m at angular rate ``omega`` (rad/s, > 0 is
    counter-clockwise seen from above), height z0 + climb_rate * t (m, m/s), heading a yaw Signal (rad).

    Position x = cx + r cos(omega t), y = cy + r sin(omega t): it starts at (cx + r, cy, z0) with velocity
    (0, r omega, climb_rate). phi, theta channels 0 (set by the outer position loop).
    """

    radius: float = 1.0
    omega: float = 0.5
    climb_rate: float = 0.05
    z0: float = HOVER_HEIGHT
    heading: Signal = Constant(0.0)
    center: tuple[float, float] = (0.0, 0.0)
    channels: ChannelReference = field(init=False, repr=False, compare=False)

    def _build(self):
        cx, cy = self.center
        _finite(type(self).__name__, radius=self.radius, omega=self.omega, climb_rate=self.climb_rate,
                z0=self.z0, cx=cx, cy=cy)
        r, w = self.radius, self.omega
        return ChannelReference(psi=_as_signal("psi", self.heading), z=Ramp(self.climb_rate, self.z0),
                                x=Sinusoid(r, w, math.pi / 2, cx), y=Sinusoid(r, w, 0.0, cy))

    @property
    def period(self) -> float:
        """Time of one lap, s."""
        return 2.0 * math.pi / abs(self.omega) if self.omega else math.inf


@dataclass(frozen=True)
class Circle(Helix):
    """A :class:`Helix` that does not climb (climb_rate defaults to 0): height z0 m."""

    climb_rate: float = 0.0


@dataclass(frozen=True)
class Figure8(_Composite):
    """Lemniscate x = cx + A sin(omega t), y = cy + (A/2) sin(2 omega t) at constant ``height`` (m).

    A = ``amplitude`` m, ``omega`` rad/s; starts at the centre with velocity (A omega, A omega, 0).
    Heading a yaw Signal (rad); phi, theta channels 0 (set by the outer position loop).
    """

    amplitude: float = 1.5
    omega: float = 0.4
    height: float = 1.5
    heading: Signal = Constant(0.0)
    center: tuple[float, float] = (0.0, 0.0)
    channels: ChannelReference = field(init=False, repr=False, compare=False)

    def _build(self):
        cx, cy = self.center
        _finite("Figure8", amplitude=self.amplitude, omega=self.omega, height=self.height, cx=cx, cy=cy)
        a, w = self.amplitude, self.omega
        return ChannelReference(psi=_as_signal("psi", self.heading), z=Constant(self.height),
                                x=Sinusoid(a, w, 0.0, cx), y=Sinusoid(a / 2, 2 * w, 0.0, cy))

    @property
    def period(self) -> float:
        """Time of one figure-eight, s."""
        return 2.0 * math.pi / abs(self.omega) if self.omega else math.inf


# -------------------------------------------------------------------------------------------- scenarios
@dataclass(frozen=True, eq=False)
class Scenario:
    """A named flight: reference, default duration (s), initial 12-state, outer position loop on or off.

    initial_state: (12,) paper state (mjquad.state layout), read-only; copy it before editing.
    Compared by identity (it holds an array).
    """

    name: str
    description: str
    reference: Callable[[object], np.ndarray]
    duration: float
    initial_state: np.ndarray
    position_loop: bool

    def __post_init__(self):
        if not (isinstance(self.duration, (int, float, np.floating, np.integer))
                and math.isfinite(self.duration) and self.duration > 0):
            raise InputError(f"scenario {self.name!r}: duration must be a positive number of seconds, "
                             f"got {self.duration!r}")
        X = np.array(self.initial_state, dtype=float)
        if X.shape != (S.SIZE,) or not np.all(np.isfinite(X)):
            raise InputError(f"scenario {self.name!r}: initial_state must be a finite ({S.SIZE},) state, "
                             f"got shape {X.shape}")
        X.setflags(write=False)
        object.__setattr__(self, "initial_state", X)
        object.__setattr__(self, "duration", float(self.duration))

    def with_duration(self, duration: float) -> Scenario:
        """The same scenario with another duration (s)."""
        return dataclasses.replace(self, duration=duration)


def state_at(reference, t: float = 0.0) -> np.ndarray:
    """The (12,) state that sits on the reference at time t (s): every channel's value and rate."""
    r = np.asarray(reference(float(t)))
    X = np.zeros(S.SIZE)
    X[S.CHANNEL_INDEX] = r[:, 0]
    X[S.CHANNEL_INDEX + 1] = r[:, 1]
    return X


def _hover_state(z: float = HOVER_HEIGHT) -> np.ndarray:
    """Level, at rest, at (0, 0, z) m: the state on a constant reference."""
    return state_at(ChannelReference(z=z))


_STEP_NAMES = {"phi": "roll", "theta": "pitch", "psi": "yaw", "z": "z"}


def _step(channel: str) -> Scenario:
    """The paper's unit step (§6): 1 rad or 1 m in one channel from level hover at rest at 1 m."""
    z0 = HOVER_HEIGHT
    base = z0 if channel == "z" else 0.0
    unit = "m" if channel == "z" else "rad"
    held = {"z": z0}                                  # x, y, and the other attitude channels: 0
    held[channel] = Step(1.0, 0.0, base)
    ref = ChannelReference(**held)
    return Scenario(
        name=f"step-{_STEP_NAMES[channel]}",
        description=f"unit step of 1 {unit} in {channel} at t = 0 from level hover at {z0:g} m, "
                    f"other channels held, position loop off (paper, T = 5 s)",
        reference=ref, duration=5.0, initial_state=_hover_state(z0), position_loop=False)


def hover() -> Scenario:
    """Hold position (0, 0, 1 m) with heading 0 for 5 s, from that hover."""
    return Scenario("hover", f"hold (0, 0, {HOVER_HEIGHT:g}) m, heading 0, position loop on",
                    ChannelReference(z=HOVER_HEIGHT), 5.0, _hover_state(), True)


def step_roll() -> Scenario:
    return _step("phi")


def step_pitch() -> Scenario:
    return _step("theta")


def step_yaw() -> Scenario:
    return _step("psi")


def step_z() -> Scenario:
    return _step("z")


def circle() -> Scenario:
    """Radius 1 m at 0.5 rad/s at constant 1.5 m, heading 0, one lap (4 pi s), starting on the circle."""
    ref = Circle(radius=1.0, omega=0.5, z0=1.5)
    return Scenario("circle", "circle, radius 1 m at 0.5 rad/s, height 1.5 m, heading 0, one lap",
                    ref, ref.period, state_at(ref), True)


def helix() -> Scenario:
    """The §4.3 check run: radius 1 m at 0.5 rad/s climbing 0.05 m/s from 1 m, psi_d = 0.5 sin(0.3 t).

    15 s; starts on the helix with its velocity and yaw rate."""
    ref = Helix(radius=1.0, omega=0.5, climb_rate=0.05, z0=HOVER_HEIGHT, heading=Sinusoid(0.5, 0.3))
    return Scenario("helix", "helix, radius 1 m at 0.5 rad/s, climbing 0.05 m/s from 1 m, "
                    "heading 0.5 sin(0.3 t) rad, 15 s", ref, 15.0, state_at(ref), True)


def figure8() -> Scenario:
    """Lemniscate A = 1.5 m, 0.4 rad/s, at 1.5 m, heading 0, one period (5 pi s), from its centre."""
    ref = Figure8(amplitude=1.5, omega=0.4, height=1.5)
    return Scenario("figure8", "figure-eight x = 1.5 sin(0.4 t), y = 0.75 sin(0.8 t) m at 1.5 m, "
                    "heading 0, one period", ref, ref.period, state_at(ref), True)


#: name -> zero-argument factory (read-only).
SCENARIOS: types.MappingProxyType[str, Callable[[], Scenario]] = types.MappingProxyType({
    "hover": hover,
    "step-roll": step_roll,
    "step-pitch": step_pitch,
    "step-yaw": step_yaw,
    "step-z": step_z,
    "circle": circle,
    "helix": helix,
    "figure8": figure8,
})
DEFAULT_SCENARIO = "helix"


def scenario_names() -> tuple[str, ...]:
    """The registered scenario names, in registry order."""
    return tuple(SCENARIOS)


def get_scenario(name: str) -> Scenario:
    """A fresh Scenario by name; InputError naming the bad value and the valid names if unknown."""
    try:
        factory = SCENARIOS[name]
    except (KeyError, TypeError):
        raise InputError(f"unknown scenario {name!r}; expected one of: {', '.join(SCENARIOS)}") from None
    return factory()
