"""Many one-vehicle simulations of a MujocoPlant's model on MuJoCo's batch engine (``mujoco.batch.Batch``).

The batch's model is the plant's model compiled again with ``nuserdata`` = 1 (each simulation's index travels
in its state row, tagged with its batch's tag, :func:`tag_rows`, :mod:`mjquad.sim.cloop_batch`), checked field by field against the plant's: every array of
the two models and every option are equal, so a simulation steps exactly as the plant's own mjData would.
Per-simulation physical parameters (a :class:`~mjquad.plant.perturbations.Perturbation` each: mass, inertia,
rotor thrust and drag, motor lag) are MuJoCo's per-simulation model fields: the fields the perturbation scales,
then MuJoCo's ``mj_setConst`` per simulation (the batch's), so simulation i runs the model
``MujocoPlant(model, perturbation=params[i])`` runs, without recompiling. The initial state of each
simulation is the plant's state after ``plant.reset(X)``.
"""
from __future__ import annotations

import copy
import itertools

import mujoco
import mujoco.batch
import numpy as np

from mjquad.plant.mujoco import MujocoPlant
from mjquad.plant.perturbations import Perturbation
from mjquad.sensors.mjcf import strip
from mjquad.vehicle.params import find_vehicle

#: A simulation's userdata[0] is its batch's tag + its index + 1: tags are multiples of TAG_SPAN, each batch's
#: its own in this process (a counter), so the hook of one batch never takes a simulation of another batch, of
#: another tag, or an mjData whose userdata is anything else for one of its own (tested). At most TAG_SPAN - 1
#: simulations a batch.
TAG_SPAN = 1 << 21
_TAGS = itertools.count(1)        # < 2**32 tags: tag + index stays an exact integer in a float64


def tag_rows(batch: mujoco.batch.Batch) -> int:
    """A new tag for ``batch`` (a multiple of TAG_SPAN, unique in this process) with each simulation i's
    userdata[0] set to tag + i + 1; returns the tag (the hook's context holds it,
    :func:`mjquad.sim.cloop_batch.fill`)."""
    if batch.nsim >= TAG_SPAN:
        raise ValueError(f"a batch holds at most {TAG_SPAN - 1} simulations, got {batch.nsim}")
    tag = next(_TAGS) * TAG_SPAN
    batch.bind("userdata")[:, 0] = tag + np.arange(1, batch.nsim + 1)
    return tag


#: The state fields of a row the plant's reset writes (the batch's userdata is the simulation's index).
_STATE = ("time", "qpos", "qvel", "act", "qacc_warmstart", "ctrl", "qfrc_applied", "xfrc_applied", "mocap_pos",
          "mocap_quat", "eq_active")


def _arrays(m: mujoco.MjModel) -> dict:
    return {n: a for n in dir(m) if not n.startswith("_") and isinstance(a := getattr(m, n, None), np.ndarray)}


def _options(o) -> dict:
    return {n: np.asarray(getattr(o, n)) for n in dir(o) if not n.startswith("_") and not callable(getattr(o, n))}


def batch_model(plant: MujocoPlant) -> mujoco.MjModel | str:
    """The plant's model with ``nuserdata`` = 1 (its file compiled again, the plant's options and perturbation
    copied), or why it cannot be made equal to the plant's model (a string)."""
    m = plant.model
    try:
        spec = mujoco.MjSpec.from_file(str(plant.model_path))
        strip(spec)
        spec.nuserdata = 1
        b = spec.compile()
    except Exception as exc:   # noqa: BLE001 - any compiler failure means: no batch model, with why
        return f"the model could not be compiled again with userdata ({type(exc).__name__}: {exc})"
    for name, value in _options(m.opt).items():
        setattr(b.opt, name, value if value.ndim else value.item())
    mine, theirs = _arrays(m), _arrays(b)
    for name, value in mine.items():   # the plant's perturbation, if any: every array as the plant's
        if name in theirs and theirs[name].shape == value.shape and theirs[name].flags.writeable:
            theirs[name][...] = value
    bad = [n for n, v in mine.items() if n not in theirs or not np.array_equal(v, theirs[n], equal_nan=True)]
    bad += [f"opt.{n}" for n, v in _options(m.opt).items() if not np.array_equal(v, getattr(b.opt, n))]
    bad += [f"stat.{n}" for n, v in _options(m.stat).items() if not np.array_equal(v, getattr(b.stat, n))]
    if b.nuserdata != 1 or bad:
        return f"the batch's model differs from the plant's in {', '.join(bad[:5]) or 'nuserdata'}"
    return b


def set_params(batch: mujoco.batch.Batch, plant: MujocoPlant, params: list[Perturbation | None],
               ids: list[int] | None = None) -> None:
    """Simulation i runs the plant's model perturbed by params[i] (None: the plant's model, untouched): the
    fields a perturbation scales (:attr:`Perturbation.FIELDS`) set per simulation, then MuJoCo's mj_setConst
    per perturbed simulation derives the rest, as ``Perturbation.apply`` does on a model. With ``ids`` (one
    simulation per entry of params), simulation ids[j] gets params[j] and its mj_setConst, None the nominal
    fields (a simulation perturbed before goes back to the plant's model, as ``Perturber.apply`` does)."""
    nominal = plant.model
    v = find_vehicle(nominal)
    scratch = copy.copy(nominal)
    rows = {f: batch.expand(f) for f in Perturbation.FIELDS}
    done: dict = {}
    sims = list(range(len(params))) if ids is None else list(ids)
    for i, p in zip(sims, params):
        if p is None and ids is None:
            continue
        if p not in done:
            for f in Perturbation.FIELDS:
                getattr(scratch, f)[...] = getattr(nominal, f)
            if p is not None:
                p.scale(scratch, v)
            done[p] = [getattr(scratch, f).copy() for f in Perturbation.FIELDS]
        for f, value in zip(Perturbation.FIELDS, done[p]):
            rows[f][i] = value
    const = sims if ids is not None else [i for i, p in zip(sims, params) if p is not None]
    if const:
        batch.set_const(const)


def initial_rows(batch: mujoco.batch.Batch, plant: MujocoPlant, states: np.ndarray) -> int:
    """Each simulation i's state row: the plant's state after ``plant.reset(states[i])`` (states (n, 12));
    its userdata[0] = a new tag + i + 1 (:func:`tag_rows`; 0 marks an mjData MuJoCo reset:
    :mod:`mjquad.sim.cloop_batch`); returns the tag. The plant is left reset to the last state."""
    d = plant.data
    fields = [f for f in _STATE + ("history",) if hasattr(d, f)]
    bound = {f: batch.bind(f) for f in fields if f == "time" or getattr(d, f).size}
    done: dict = {}
    for i, x in enumerate(states):
        key = x.tobytes()
        if key not in done:
            plant.reset(x)
            done[key] = {f: np.array(getattr(d, f), dtype=float) for f in bound}
        for f, rows in bound.items():
            rows[i] = done[key][f]
    return tag_rows(batch)
