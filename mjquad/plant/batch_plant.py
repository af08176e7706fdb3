"""N simulations of one MujocoPlant's vehicle on MuJoCo's batch engine, behind the plant interface an
environment's fleet flies (:class:`mjquad.envs.fleet.Fleet`): ``read_state``, ``step``, ``apply_force``,
``reset_vehicles``, per-vehicle perturbations and MuJoCo's warnings per vehicle.

Simulation i is the one-vehicle plant's own model in a ``mujoco.batch.Batch`` (a copy of it, the same arrays
and options): each of its steps is the ``mj_step`` of that model on that vehicle's state alone, so a vehicle
flies bit for bit what the one-vehicle plant flies given the same commands (tests), at any number of threads,
and the cost of a step is linear in N (a composed model of N vehicles costs ~N^2). A hold sets each
simulation's controls and rotor hinge speeds as ``MujocoPlant.step`` sets its own, then one ``Batch.step``
per physics step (one for the whole hold without motor lag): the Python path. An environment's fleet flies a
whole agent step in one ``Batch.step`` instead, its inner loop compiled inside it (:mod:`mjquad.envs.inner_batch`):
for that the batch runs :func:`mjquad.plant.batch.batch_model` (the plant's model with ``nuserdata`` = 1,
equal to it field by field; each simulation's userdata[0] is the batch's tag + its index + 1, written back after every hold
since MuJoCo's reset of a bad state clears it), else the plant's own model (``no_userdata`` says why).
Per-vehicle physical parameters
(:class:`~mjquad.plant.perturbations.Perturbation`) are the batch's per-simulation model fields and
``Batch.set_const`` (:func:`mjquad.plant.batch.set_params`): nothing is recompiled.
"""
from __future__ import annotations

import os

import mujoco
import mujoco.batch
import numpy as np

from mjquad.plant.batch import batch_model, set_params, tag_rows
from mjquad.plant.mujoco import MujocoPlant, _prepare
from mjquad.plant.perturbations import Perturbation
from mjquad.vehicle import state as S

_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


def unsupported(plant: MujocoPlant) -> str | None:
    """Why ``plant``'s vehicle cannot fly as a BatchPlant (None: it can)."""
    if plant.n_vehicles != 1:
        return f"the plant is {plant.n_vehicles} composed vehicles, not one"
    if plant.sensors is not None:
        return "the plant has sensors (read from its one composed mjData by the environments' sensing)"
    if plant.params.wrench:
        return "the vehicle is a body wrench (the batch's hold spins four rotors)"
    if plant._shifted:
        return "the vehicle's centre of mass is off its body origin (the state's COM shift is not read per row)"
    return None


class BatchPlant:
    """n copies of the one-vehicle ``base`` plant's vehicle, each its own simulation of ``mujoco.batch``.

    base: a one-vehicle MujocoPlant without sensors (:func:`unsupported`); it stays the vehicles' scratch
    (episode resets go through its ``reset_vehicles``) and the model a frame is rendered with.
    n: vehicles, >= 1.  threads: the batch's threads (default: the cores this process may use); the results
    do not depend on it."""

    def __init__(self, base: MujocoPlant, n: int, threads: int | None = None):
        why = unsupported(base)
        if why is not None:
            raise ValueError(why)
        self.base, self.n_vehicles = base, int(n)
        self.params, self.timestep, self.model, self.model_path = base.params, base.timestep, base.model, base.model_path
        self.sensors, self.ideal, self.gyro, self.rotor_bodies = None, base.ideal, base.gyro, base.rotor_bodies
        self._lagged = base._lagged
        nthread = len(os.sched_getaffinity(0)) if threads is None else int(threads)
        model = batch_model(base)
        #: why the simulations carry no index in their userdata (None: they do, mjquad.envs.inner_batch's hook
        #: can recognise them); the batch then runs the plant's own model
        self.no_userdata: str | None = model if isinstance(model, str) else None
        self.batch = b = mujoco.batch.Batch(base.model if isinstance(model, str) else model, self.n_vehicles,
                                            nthread=nthread)
        self._row = np.empty(mujoco.mj_stateSize(base.model, _SPEC))
        # the columns of a batch row that are the plant's row (all but the userdata, 0 or 1 numbers)
        ud = int(mujoco.mjtState.mjSTATE_USERDATA)
        at = mujoco.mj_stateSize(b.model, _SPEC & (ud - 1))
        nud = mujoco.mj_stateSize(b.model, ud)
        self._cols = np.r_[0:at, at + nud:b.nstate]
        if self._cols.size != self._row.size:
            raise ValueError(f"the batch's state rows hold {b.nstate} numbers, mjSTATE_INTEGRATION {self._row.size}")
        mujoco.mj_getState(base.model, base.data, self._row, _SPEC)
        b.state[:, self._cols] = self._row  # every vehicle as the plant is after its construction
        #: (N,) each simulation's userdata[0]: the batch's tag + its index + 1 (a view; MuJoCo's reset of a bad
        #: state clears it); tag: this batch's (mjquad.plant.batch.tag_rows, 0 without userdata)
        self.userdata = b.bind("userdata")[:, 0] if nud else np.zeros(0)
        self.tag = tag_rows(b) if nud else 0
        self._index = self.userdata.copy()
        d = base.data
        q0 = (base._qpos.ctypes.data - d.qpos.ctypes.data) // 8
        v0 = (base._qvel.ctypes.data - d.qvel.ctypes.data) // 8
        qpos, qvel = b.bind("qpos"), b.bind("qvel")
        self._qpos, self._qvel = qpos[:, q0:q0 + 7], qvel[:, v0:v0 + 6]
        self._ctrl = b.bind("ctrl")
        self._act = b.bind("act") if self._lagged else self._ctrl
        s0 = base._spin_offset
        self._spin = qvel[:, s0:s0 + 4] if base.rotor_bodies else np.zeros((self.n_vehicles, 4))
        self._xfrc = b.bind("xfrc_applied")
        self._body = int(base._xfrc_ids[0])
        self._signs, self._w_max = base._signs, base._w_max
        self._scratch_data: mujoco.MjData | None = None

    # --- the plant interface a fleet flies ----------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """(N, 12) each vehicle's state."""
        X = np.empty((self.n_vehicles, S.SIZE))
        self.read_state(X)
        return X

    def read_state(self, out: np.ndarray) -> None:
        """out (N, 12): each vehicle's state."""
        S._from_mujoco(self._qpos, self._qvel, out)

    @property
    def rotor_speeds(self) -> np.ndarray:
        """(N, 4) actual rotor speeds (after the motor lag), rad/s."""
        return self.params.channel(self._act)

    def step(self, omegas: np.ndarray, n: int = 1) -> None:
        """Hold the commanded speeds omegas (N, 4) rad/s for n physics steps, as ``MujocoPlant.step``."""
        ctrl, act, spin, signs, w_max, b = self._ctrl, self._act, self._spin, self._signs, self._w_max, self.batch
        _prepare(np.ascontiguousarray(omegas, dtype=float), ctrl, act, spin, signs, w_max, self.ideal, self.gyro)
        if self.ideal:
            b.step(nstep=n)
            if self._lagged:
                act[:] = ctrl
        else:
            b.step()
            for _ in range(n - 1):
                _prepare(None, ctrl, act, spin, signs, w_max, False, self.gyro)
                b.step()
        self.userdata[...] = self._index      # MuJoCo's reset of a bad state clears that simulation's userdata

    def apply_force(self, force: np.ndarray) -> None:
        """External force on each vehicle's centre of mass, world frame, N: (3,) or (N, 3); held until changed."""
        self._xfrc[:, self._body, :3] = force

    def reset_vehicles(self, mask: np.ndarray, X: np.ndarray, omegas: np.ndarray | None = None) -> None:
        """As ``MujocoPlant.reset_vehicles``: the vehicles of mask (N,) bool get state X (M, 12), actual rotor
        speeds omegas (M, 4) rad/s (default hover) and no external force; each goes through the one-vehicle
        plant's own reset_vehicles, from its row (its time goes on)."""
        base, row, st = self.base, self._row, self.batch.state
        idx = np.flatnonzero(np.asarray(mask, dtype=bool).reshape(self.n_vehicles))
        X = np.asarray(X, dtype=float).reshape(len(idx), S.SIZE)
        one = np.ones(1, dtype=bool)
        cols = self._cols
        for j, i in enumerate(idx):
            mujoco.mj_setState(base.model, base.data, st[i, cols], _SPEC)
            base.reset_vehicles(one, X[j:j + 1], None if omegas is None else np.asarray(omegas)[j:j + 1])
            mujoco.mj_getState(base.model, base.data, row, _SPEC)
            st[i, cols] = row

    def warnings(self, which: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """(counts (N, W), lastinfo (N, W)) of MuJoCo's warnings ``which`` in each vehicle's simulation."""
        w = self.batch.warning[:, which]
        return w[..., 1], w[..., 0]

    def clear_warnings(self, which: list[int]) -> None:
        """Every vehicle's counts of the warnings ``which`` back to 0."""
        self.batch.warning[:, which, 1] = 0

    def perturber(self) -> BatchPerturber:
        """The per-vehicle perturbations of these vehicles (the fleet's ``Perturber``)."""
        return BatchPerturber(self)

    def scene(self, i: int) -> mujoco.MjData:
        """Vehicle i's state in an mjData of the one-vehicle model, its kinematics computed (to render it)."""
        if self._scratch_data is None:
            self._scratch_data = mujoco.MjData(self.model)
        d = self._scratch_data
        mujoco.mj_setState(self.model, d, self.batch.state[i, self._cols], _SPEC)
        mujoco.mj_forward(self.model, d)
        return d


class BatchPerturber:
    """The per-vehicle perturbations of a BatchPlant (``Perturber``'s ``apply``): a vehicle whose perturbation
    changed gets its perturbed fields (the nominal ones for None) and its mj_setConst, as a one-vehicle plant's
    Perturber gives its model; the other vehicles are untouched."""

    def __init__(self, plant: BatchPlant):
        self.plant = plant
        self.current: list[Perturbation | None] = [None] * plant.n_vehicles

    def apply(self, perturbations: list[Perturbation | None]) -> None:
        ids = [i for i, (p, q) in enumerate(zip(perturbations, self.current)) if p != q]
        if not ids:
            return
        set_params(self.plant.batch, self.plant.base, [perturbations[i] for i in ids], ids=ids)
        for i in ids:
            self.current[i] = perturbations[i]
