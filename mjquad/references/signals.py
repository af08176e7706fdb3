"""Reference signals with first and second derivatives, and the named scenarios.

**Contract.** A reference is a callable ``ref(t)`` with ``t`` in seconds, a float or an array of shape (T,).
It returns, for every commanded channel in the order of :data:`mjquad.vehicle.state.CHANNEL_NAMES`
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
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mjquad.errors import InputError
from mjquad.vehicle import state as S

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
    """A six-channel reference: ``ref(t)`` -> (6, 3) for a float t, (T, 6, 3) for t of shape (T,).

    A reference whose class keeps this ``__call__`` (its :attr:`fill_call`) is only its ``fill``, so a caller
    with rows of its own writes them in place through ``fill`` (``simulate`` does); a subclass that overrides
    ``__call__`` is called.
    """

    def fill(self, t: np.ndarray, out: np.ndarray) -> None:
        """Write the reference at times t (T,) s into out (T, 6, 3)."""
        raise NotImplementedError

    def __call__(self, t) -> np.ndarray:
        flat, shape = _flat_time(t)
        out = np.empty((flat.size, N_CHANNELS, 3))
        self.fill(flat, out)
        return out.reshape(shape + (N_CHANNELS, 3))

    #: The ``__call__`` that only evaluates ``fill`` (``type(ref).__call__ is type(ref).fill_call``).
    fill_call = __call__


@dataclass(frozen=True)
class ChannelReference(Reference):
    """One 1-D :class:`Signal` per channel (a number means a :class:`Constant`); unset channels are 0.
    After construction every channel holds a Signal (a number given is stored as its Constant)."""

    phi: Signal | float = Constant(0.0)
    theta: Signal | float = Constant(0.0)
    psi: Signal | float = Constant(0.0)
    z: Signal | float = Constant(0.0)
    x: Signal | float = Constant(0.0)
    y: Signal | float = Constant(0.0)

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
