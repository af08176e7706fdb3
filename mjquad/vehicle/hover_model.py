"""The vehicle of an MJCF file as its hover linearisation reads it, without a plant: what a controller that
designs on a linear model (``LQRController``) linearises when it is given no plant.

:func:`design_model` returns, for the vehicle parameters ``params`` (their file, ``params.source``), an object
with ``timestep`` (s) and ``linearize(X0=None, U0=None, *, dt=None)`` that gives the same
:class:`~mjquad.vehicle.linearize.Linearization`, bit for bit, as ``MujocoPlant(params.source,
ideal=ideal).linearize`` (tests) -- or, on a model with MuJoCo's RK4 integrator (which mjd_transitionFD
refuses), as ``AnalyticPlant(params, ideal=ideal, timestep=<the file's step>).linearize``, the exact §2.3
model that RK4 integrates. On a model whose actuators have a delay (MuJoCo's ``delay``, e.g. the identified
assets/crazyflie21.xml) it linearises the same model without the delay (:func:`without_delays`: the dead
time is left out of the design). Without a file it returns None (the caller linearises the analytic model of
params over its own period: :func:`analytic_model`).
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np

from mjquad.vehicle import linearize as _lin
from mjquad.vehicle.dynamics import MODELS
from mjquad.vehicle.params import QuadParams, find_vehicle, load_model

RK4 = mujoco.mjtIntegrator.mjINT_RK4


@dataclasses.dataclass(frozen=True, eq=False)
class MujocoModel:
    """One vehicle of a compiled MJCF model, at rest (the attributes :func:`mjquad.vehicle.linearize.mujoco`
    reads, as MujocoPlant has them)."""

    model: mujoco.MjModel
    model_path: Path
    params: QuadParams
    ideal: bool
    gyro: bool = True
    n_vehicles: int = 1

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def _com(self) -> np.ndarray:
        return np.array(self.params.com_offset)

    @property
    def _shifted(self) -> bool:
        return bool(np.any(self._com != 0.0))

    @property
    def _spin_dofs(self) -> list:
        v = find_vehicle(self.model, prefix="", source=str(self.model_path))
        return [self.model.jnt_dofadr[j] for j in v.rotor_joints]

    def linearize(self, X0=None, U0=None, *, dt: float | None = None, eps: float = 1e-4) -> _lin.Linearization:
        return _lin.mujoco(self, X0, U0, dt=dt, eps=eps)


@dataclasses.dataclass(frozen=True, eq=False)
class AnalyticModel:
    """The analytic model (§2.3 "exact") of params under a hold of ``timestep`` s (as AnalyticPlant has it)."""

    params: QuadParams
    ideal: bool
    timestep: float
    gyro: bool = True
    n_vehicles: int = 1

    @property
    def _f(self):
        return MODELS["exact"]

    def linearize(self, X0=None, U0=None, *, dt: float | None = None) -> _lin.Linearization:
        return _lin.analytic(self, X0, U0, dt=dt)


def analytic_model(params: QuadParams, *, ideal: bool, timestep: float) -> AnalyticModel:
    """The exact analytic model of params (ideal: no motor lag), stepped at timestep s."""
    return AnalyticModel(params, bool(ideal) or params.motor_tau == 0.0, float(timestep))


def design_model(params: QuadParams, *, ideal: bool) -> MujocoModel | AnalyticModel | None:
    """The linearisable model of params' MJCF file (module docstring); None when params have no file."""
    src = params.source
    if src is None or not Path(src).is_file():
        return None
    model = load_model(src)
    path = Path(src)
    file_params = QuadParams.from_model(model, source=str(path))
    ideal = bool(ideal) or file_params.motor_tau == 0.0
    if model.opt.integrator == RK4:
        return analytic_model(params, ideal=ideal, timestep=float(model.opt.timestep))
    if np.any(model.actuator_delay > 0):
        model = without_delays(path)
    return MujocoModel(model, path, file_params, ideal)


def without_delays(path) -> mujoco.MjModel:
    """The MJCF file's model with its actuators' delays removed (delay 0, no history buffer): what a design
    linearises, since a delay is a dead time that no finite state of the hover linearisation holds and
    mjd_transitionFD refuses a model with one. Everything else is the file's."""
    spec = mujoco.MjSpec.from_file(str(path))
    for actuator in spec.actuators:
        actuator.delay = 0.0
        actuator.nsample = 0
    return spec.compile()
