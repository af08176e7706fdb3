"""The named scenarios and their registry.

**Scenarios.** :class:`Scenario` bundles a reference, a default duration, the initial state and whether
the outer position loop is on; :data:`SCENARIOS` maps each name to a zero-argument factory (default
:data:`DEFAULT_SCENARIO` = "helix"); :func:`get_scenario` validates a user-supplied name. Override the
duration with :meth:`Scenario.with_duration` (or ``dataclasses.replace``). The initial state fixes the
12-state only; the rotor speeds are the plant's reset default (hover speed).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mjquad.errors import InputError
from mjquad.references.signals import (
    HOVER_HEIGHT,
    ChannelReference,
    Circle,
    Figure8,
    Helix,
    Signal,
    Sinusoid,
    Step,
)
from mjquad.registry import Registry
from mjquad.vehicle import state as S


@dataclass(frozen=True, eq=False)
class Scenario:
    """A named flight: reference, default duration (s), initial 12-state, outer position loop on or off.

    initial_state: (12,) paper state (mjquad.vehicle.state layout), read-only; copy it before editing.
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


def _step(channel: str, size: float = 1.0) -> Scenario:
    """The paper's unit step (§6): 1 rad or 1 m in one channel from level hover at rest at 1 m (or ``size``
    rad or m)."""
    z0 = HOVER_HEIGHT
    base = z0 if channel == "z" else 0.0
    unit = "m" if channel == "z" else "rad"
    held: dict[str, Signal | float] = {"z": z0}       # x, y, and the other attitude channels: 0
    held[channel] = Step(float(size), 0.0, base)
    ref = ChannelReference(**held)
    what = "unit step of 1" if size == 1.0 else f"step of {size:g}"
    return Scenario(
        name=f"step-{_STEP_NAMES[channel]}",
        description=f"{what} {unit} in {channel} at t = 0 from level hover at {z0:g} m, "
                    f"other channels held, position loop off (paper, T = 5 s)",
        reference=ref, duration=5.0, initial_state=_hover_state(z0), position_loop=False)


def sized_step(name: str, size: float) -> Scenario:
    """The single-axis step ``name`` ("step-roll", "step-pitch", "step-yaw", "step-z") of ``size`` rad or m
    instead of 1 (a smaller vehicle's steps: the GA's ``TuningProblem.step_size``). Raises InputError."""
    channels = {f"step-{v}": k for k, v in _STEP_NAMES.items()}
    if name not in channels:
        raise InputError(f"'{name}' is not one of the single-axis steps {', '.join(channels)}")
    if not (isinstance(size, (int, float)) and math.isfinite(size) and size > 0):
        raise InputError(f"a step's size must be a positive number (rad or m), got {size!r}")
    return _step(channels[name], float(size))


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


#: name -> zero-argument factory returning a Scenario; add your own with :func:`register`.
SCENARIOS: Registry[Callable[[], Scenario]] = Registry("scenario", {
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
register = SCENARIOS.register


def scenario_names() -> tuple[str, ...]:
    """The registered scenario names, in registry order."""
    return tuple(SCENARIOS)


def get_scenario(name: str) -> Scenario:
    """A fresh Scenario by name; InputError naming the bad value and the valid names if unknown."""
    if not isinstance(name, str) or name not in SCENARIOS:
        raise InputError(f"unknown scenario {name!r}; expected one of: {', '.join(SCENARIOS)}")
    scenario = SCENARIOS[name]()
    if not isinstance(scenario, Scenario):
        raise InputError(f"scenario {name!r}: its factory returned {type(scenario).__name__}, not a Scenario")
    return scenario
