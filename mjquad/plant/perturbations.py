"""Perturbations of the vehicle (mass, inertia, weak rotors) and disturbances of the flight (sensor noise,
wind gusts, a control delay): the robustness conditions, in one place.

Everything random is drawn up front from ``np.random.default_rng(seed)`` on the control time grid, so the
same seed gives the same flight bit for bit. Plant perturbations (mass, inertia, a weak motor) are
``mjquad.plant.Perturbation``.
"""
from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from mjquad.errors import InputError
from mjquad.vehicle.params import Actuation, _in_subtree, find_vehicle

#: Why a weak rotor (thrust_scale != 1) cannot perturb a body-wrench vehicle.
WEAK_ROTOR_REFUSAL = ("a weak rotor needs four rotors; this vehicle is a body wrench (one thrust and three moment "
                      "actuators, no rotors), so it has no rotor to weaken (--weak-rotor, Perturbation.thrust_scale)")


@dataclasses.dataclass(frozen=True)
class Perturbation:
    """Changes to a compiled vehicle model for robustness studies.

    mass_scale, inertia_scale: factors on the mass and the inertia of the airframe and rotor bodies.
    thrust_scale: (4,) factors on each rotor's thrust and drag coefficients (e.g. (1, 1, 1, 0.8): rotor 4
    gives 80 % of its thrust at a given speed); a body-wrench vehicle has no rotors (InputError unless 1).
    motor_tau_scale: factor on the motors' time constant (the actuators' filter parameter; no effect on a
    vehicle without motor lag). A plant built with a perturbation reads its lag mode from the nominal
    vehicle, so scale the lag of a lagged vehicle only.
    """

    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    thrust_scale: tuple = (1.0, 1.0, 1.0, 1.0)
    motor_tau_scale: float = 1.0

    #: The model fields :meth:`scale` changes (mj_setConst derives the rest from them).
    FIELDS = ("body_mass", "body_inertia", "actuator_gear", "actuator_dynprm")

    def apply(self, model: mujoco.MjModel, prefixes: list[str]) -> None:
        for p in prefixes:
            self.scale(model, find_vehicle(model, prefix=p))
        mujoco.mj_setConst(model, mujoco.MjData(model))

    def scale(self, model: mujoco.MjModel, v) -> None:
        """The scaling of :meth:`apply` on vehicle ``v`` (:func:`find_vehicle`'s) of the model's FIELDS, without
        mj_setConst (a batch derives the rest per simulation)."""
        try:
            thrust = np.asarray(self.thrust_scale, dtype=float)
        except (TypeError, ValueError):
            thrust = np.zeros(0)
        if thrust.shape != (4,) or not np.all(np.isfinite(thrust)):
            raise InputError(f"a perturbation's thrust_scale must be four finite factors (one per rotor), got "
                             f"{self.thrust_scale!r}")
        if (self.mass_scale <= 0 or self.inertia_scale <= 0 or thrust.min() < 0
                or not self.motor_tau_scale > 0):
            raise InputError(f"perturbation scales must be positive, got {self}")
        if v.actuation is Actuation.BODY_WRENCH and tuple(self.thrust_scale) != (1.0, 1.0, 1.0, 1.0):
            raise InputError(WEAK_ROTOR_REFUSAL)
        for b in range(model.nbody):      # the vehicle body and its subtree (rotor bodies)
            if _in_subtree(model, b, v.body):
                model.body_mass[b] *= self.mass_scale
                model.body_inertia[b] *= self.inertia_scale
        for a, s in zip(v.actuators, self.thrust_scale):
            model.actuator_gear[a, [2, 5]] *= s
            if model.actuator_dyntype[a] != mujoco.mjtDyn.mjDYN_NONE:
                model.actuator_dynprm[a, 0] *= self.motor_tau_scale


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


class VehicleDisturbances:
    """Per-vehicle disturbances of a batch, each drawn from its own seed (duck-types Disturbance for
    simulate()): so a vehicle's noise and gusts do not depend on the batch it flies in."""

    def __init__(self, items: list[Disturbance | None]):
        self.items = items
        delays = {d.delay_steps for d in items if d is not None}
        self.delay_steps = delays.pop() if delays else 0

    def draw(self, t: np.ndarray, n_vehicles: int):
        noise, wind = [], []
        for d in self.items[:n_vehicles]:
            nz, w = d.draw(t, 1) if d is not None else (None, None)
            noise.append(np.zeros((len(t), 12)) if nz is None else nz[0])
            wind.append(np.zeros((len(t), 3)) if w is None else w[0])
        has_noise = any(d is not None and np.any(np.asarray(d.noise_std) > 0) for d in self.items)
        has_wind = any(d is not None and d.gusts is not None for d in self.items)
        return (np.stack(noise) if has_noise else None), (np.stack(wind) if has_wind else None)


class Perturber:
    """Applies one Perturbation per vehicle to a composed MuJoCo model, restoring the nominal values first."""

    def __init__(self, plant):
        self.plant = plant
        m = getattr(plant, "model", None)
        self.nominal = (None if m is None else
                        (m.body_mass.copy(), m.body_inertia.copy(), m.actuator_gear.copy(),
                         m.actuator_dynprm.copy()))
        self.perturbed = False

    def apply(self, perturbations: list[Perturbation | None]) -> None:
        if all(p is None for p in perturbations) and not self.perturbed:
            return
        if self.nominal is None:
            raise InputError("plant perturbations need a MuJoCo plant")
        self.perturbed = any(p is not None for p in perturbations)
        m = self.plant.model
        m.body_mass[:], m.body_inertia[:], m.actuator_gear[:], m.actuator_dynprm[:] = self.nominal
        n = self.plant.n_vehicles
        for i, p in enumerate(perturbations):
            if p is not None:
                p.apply(m, [""] if n == 1 else [f"v{i}/"])
        # a scratch MjData: mj_setConst overwrites the qpos of the data it is given (an environment
        # re-perturbs one vehicle of a batch while the others fly on)
        mujoco.mj_setConst(m, mujoco.MjData(m))
