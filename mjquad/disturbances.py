"""Disturbances for robustness studies: sensor noise, wind gusts, a control delay (used by simulate()).

Everything random is drawn up front from ``np.random.default_rng(seed)`` on the control time grid, so the
same seed gives the same flight bit for bit. Plant perturbations (mass, inertia, a weak motor) are
``mjquad.plant.Perturbation``.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from mjquad.errors import InputError


@dataclasses.dataclass(frozen=True)
class Gusts:
    """Wind gusts: ``count`` one-minus-cosine force pulses on the centre of mass, each of peak ``peak`` N,
    lasting ``length`` s, in a random horizontal direction (and +-30 % vertical share), starting at random
    times within the flight."""

    count: int = 3
    peak: float = 1.0
    length: float = 1.0

    def forces(self, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Force (T, 3) world frame, N, on the time grid t (s)."""
        F = np.zeros((len(t), 3))
        T = t[-1] if len(t) else 0.0
        for _ in range(self.count):
            t0 = rng.uniform(0.0, max(T - self.length, 0.0))
            az = rng.uniform(-np.pi, np.pi)
            d = np.array([np.cos(az), np.sin(az), rng.uniform(-0.3, 0.3)])
            s = np.clip((t - t0) / self.length, 0.0, 1.0)
            F += self.peak * 0.5 * (1.0 - np.cos(2.0 * np.pi * s))[:, None] * d
        return F


@dataclasses.dataclass(frozen=True)
class Disturbance:
    """noise_std: std of Gaussian noise added to the state the controller sees, per state entry (12,) or one
    number (units of each entry).  gusts: wind gusts or None.  delay_steps: control periods between
    computing the rotor speeds and applying them.  seed: seed of every draw."""

    noise_std: float | tuple = 0.0
    gusts: Gusts | None = None
    delay_steps: int = 0
    seed: int = 0

    def __post_init__(self):
        if self.delay_steps < 0 or int(self.delay_steps) != self.delay_steps:
            raise InputError(f"delay_steps must be a whole number >= 0, got {self.delay_steps}")
        if np.any(np.asarray(self.noise_std) < 0):
            raise InputError(f"noise_std must be >= 0, got {self.noise_std}")

    def draw(self, t: np.ndarray, n_vehicles: int) -> tuple[np.ndarray | None, np.ndarray | None]:
        """(noise (N, T, 12) or None, forces (N, T, 3) or None) for the grid t and N vehicles."""
        rng = np.random.default_rng(self.seed)
        std = np.broadcast_to(np.asarray(self.noise_std, dtype=float), (12,))
        noise = rng.standard_normal((n_vehicles, len(t), 12)) * std if np.any(std > 0) else None
        forces = (np.stack([self.gusts.forces(t, rng) for _ in range(n_vehicles)])
                  if self.gusts is not None else None)
        return noise, forces
