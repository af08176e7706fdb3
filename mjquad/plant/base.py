"""The plant contract and what both plants share: shapes (one vehicle keeps (12,), a batch (N, 12)), the
hover state, parking a failed vehicle.

A plant integrates the vehicle under commanded rotor speeds held constant over each call (zero-order hold):

    plant.reset(X)                 # X: (12,) or (N, 12) paper state; rotors start at hover speed
    plant.step(omegas, n=2)        # omegas: (4,) or (N, 4) commanded rotor speeds, rad/s; n physics steps
    plant.state                    # (12,) or (N, 12), same leading shape as given to reset
    plant.rotor_speeds             # actual rotor speeds (after motor lag), rad/s, (4,) or (N, 4)
                                   # (a body wrench: its actuators' ctrl, QuadParams.channel_meaning)
    plant.time, plant.timestep     # s
    plant.apply_force(F)           # external world-frame force on each centre of mass, N, held until changed

Motor model (MODEL_AND_CONTROL.md §6, project decision): the commanded Omega^2 passes a first-order lag of
time constant params.motor_tau (exact discretisation, as MuJoCo's "filterexact"), thrust and drag follow the
lagged Omega^2. ``ideal=True`` removes the lag: rotors take the commanded speed at once (the paper's plant).
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from mjquad.errors import InputError
from mjquad.vehicle import state as S
from mjquad.vehicle.params import QuadParams
from mjquad.vehicle.state import hover_state  # noqa: F401  (re-exported: mjquad.plant.hover_state)


@runtime_checkable
class Plant(Protocol):
    params: QuadParams
    timestep: float
    n_vehicles: int

    @property
    def time(self) -> float: ...

    @property
    def state(self) -> np.ndarray: ...

    @property
    def rotor_speeds(self) -> np.ndarray: ...

    def reset(self, X: np.ndarray | None = None, omegas: np.ndarray | None = None) -> None: ...

    def read_state(self, out: np.ndarray) -> None:
        """Write the state into out (N, 12) without allocating."""

    def read_rotor_speeds(self, out: np.ndarray) -> None:
        """Write the actual rotor speeds (rad/s) into out (N, 4)."""

    def park(self, mask: np.ndarray) -> None:
        """Hold the vehicles selected by mask (N,) level and at rest (used after a vehicle failed)."""

    def step(self, omegas: np.ndarray, n: int = 1) -> None: ...


def _parked(X: np.ndarray) -> np.ndarray:
    """Level and at rest where the vehicles X (M, 12) are (finite, within 1 km), for failed vehicles."""
    out = np.zeros_like(X)
    pos = [S.Z, S.X, S.Y]
    out[:, pos] = np.clip(np.nan_to_num(X[:, pos], nan=0.0, posinf=0.0, neginf=0.0), -1e3, 1e3)
    return out


class _PlantBase:
    """Shape handling shared by both plants: a single vehicle keeps (12,) shapes, a batch (N, 12)."""

    n_vehicles: int
    params: QuadParams
    _single: bool

    def _batch(self, a: np.ndarray | None, width: int, default: np.ndarray | None, what: str) -> np.ndarray:
        if a is None:
            a = default
        a = np.asarray(a, dtype=float)
        if a.shape == (width,):
            a = np.broadcast_to(a, (self.n_vehicles, width))
        if a.shape != (self.n_vehicles, width):
            raise InputError(f"{what} must have shape ({width},) or ({self.n_vehicles}, {width}), got {a.shape}")
        return a

    def _shape_out(self, a: np.ndarray) -> np.ndarray:
        return a[0] if self._single else a

    # the actuators' delay buffers (MuJoCo's control history; MujocoPlant of a model with an actuator delay)
    @property
    def command_history(self) -> int:
        """Samples per actuator of the actuators' delay buffers (0: none, as here)."""
        return 0

    def read_command_history(self) -> np.ndarray:
        """The commands in the delay buffers (N, 4, command_history), oldest first (here: none)."""
        return np.empty((self.n_vehicles, 4, 0))

    def set_command_history(self, values: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Fill the delay buffers (here: there are none to fill)."""

    def _w_cmd(self, omegas: np.ndarray) -> np.ndarray:
        """The actuator commands (N, 4) of the per-actuator channel, saturated (QuadParams.commands)."""
        return self.params.commands(self._batch(omegas, 4, None, "omegas"))
