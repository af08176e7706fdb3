"""Environment speed: agent steps per second of one Gymnasium environment and of the vector environment
(N vehicles, each a simulation of MuJoCo's batch engine), each against bare physics in the same run: a bare
mj_step loop on the same model, and for the vector environment bare ``Batch.step`` calls of its own batch.

``vector_floor_ratio`` (the issue's ``env.vector_floor_ratio``): at ``n_floor`` vehicles (1024 in the full
run), the vector environment's wall time per vehicle-agent step / a bare ``Batch.step(nstep=n_sub)`` per agent
step of the same batch from the same states (target <= 1.3). The vector environment flies its agent steps on
the batch's C-side inner loop (:mod:`mjquad.envs.inner_batch`: one ``Batch.step(nstep=n_sub)`` an agent step)
where the fleet has one (``fleet.inner_why`` None), else on the Python loop (one ``Batch.step`` a physics step
with motor lag); ``scripts/env_inner_pairs.py`` times the two alternately in one process. ``vector_batch_speedup``: the same 64-vehicle
hover on one composed model (``engine="composed"``, the "before") over the batch, in this run.

Both fly ``hover`` with the ``rotors`` action held at the hover command from the nominal start (no episode
ends, so no reset is timed), agent at 100 Hz over the model's physics (1 kHz for the default vehicle). The
``attitude`` action (the built-in inner loop at 500 Hz) is timed too, on the C-side inner loop
(:mod:`mjquad.envs.inner`, the default) and on the Python inner loop (``inner_loop = None``), both in this run.
"""
from __future__ import annotations

import mujoco
import numpy as np

from mjquad.bench.timing import _best, reset_data
from mjquad.plant.batch_plant import BatchPlant


def _bare(model: mujoco.MjModel, n_steps: int, repeats: int) -> float:
    d = mujoco.MjData(model)

    def run():
        reset_data(model, d)
        for _ in range(n_steps):
            mujoco.mj_step(model, d)
    return _best(run, repeats)


def _hover_vector(n: int, steps: int, repeats: int, model, engine: str):
    """(wall s of ``steps`` agent steps of a hovering n-vehicle VectorEnv on ``engine``, the best of
    ``repeats``, the env); no episode ends (no reset timed), tables for just those steps."""
    from mjquad.envs import VectorEnv

    venv = VectorEnv("hover", num_envs=n, model=model, start_scale=0.0, time_limit=(10 + repeats * steps) / 100.0,
                     seed=0, engine=engine)
    A = np.tile(venv.fleet.hover_action(), (n, 1))
    venv.reset(seed=0)
    for _ in range(5):
        venv.step(A)

    def vector():
        for _ in range(steps):
            venv.step(A)
    return _best(vector, repeats), venv


def _vector(n: int, steps: int, repeats: int, model) -> tuple[float, float, BatchPlant]:
    """(wall s of ``steps`` agent steps of a hovering n-vehicle VectorEnv on the batch engine, wall s of the
    same physics as bare ``Batch.step(nstep=n_sub)`` calls of its batch from the same states, its plant),
    each the best of ``repeats``."""
    wall, venv = _hover_vector(n, steps, repeats, model, "batch")
    plant = venv.fleet.plant
    if not isinstance(plant, BatchPlant):
        raise RuntimeError(f"the vector environment is not on the batch engine (engine {venv.fleet.engine!r})")
    batch, n_sub = plant.batch, venv.fleet.n_sub
    start = batch.state.copy()

    def bare():
        batch.state[:] = start
        for _ in range(steps):
            batch.step(nstep=n_sub)
    return wall, _best(bare, repeats), plant


def env_bench(*, steps: int = 500, vector_steps: int = 100, n_vector: int = 64, repeats: int = 3,
              n_floor: int = 1024, floor_steps: int = 20, model=None) -> dict:
    """steps: agent steps of the single environment per repeat; vector_steps: of the vector environment of
    n_vector vehicles; floor_steps: of the n_floor-vehicle one (vector_floor_ratio); model: the vehicle MJCF
    (None: assets/quadrotor.xml)."""
    from mjquad.envs import QuadEnv

    env = QuadEnv("hover", model=model, start_scale=0.0, time_limit=3600.0, seed=0)
    a = env.fleet.hover_action()
    env.reset(seed=0)
    for _ in range(10):
        env.step(a)                      # warm up (compiled kernels)

    def single():
        for _ in range(steps):
            env.step(a)
    wall = _best(single, repeats)
    n_sub = env.fleet.n_sub
    bare = _bare(env.fleet.plant.model, steps * n_sub, repeats)
    dt = env.fleet.dt

    att = {}
    for label, c_side in (("attitude", True), ("attitude_python", False)):
        e = QuadEnv("hover", model=model, action="attitude", start_scale=0.0, time_limit=3600.0, seed=0)
        if not c_side:
            e.fleet.inner_loop = None
        b = e.fleet.hover_action()
        e.reset(seed=0)
        for _ in range(10):
            e.step(b)

        def attitude(e=e, b=b):
            for _ in range(steps):
                e.step(b)
        att[label] = _best(attitude, repeats)
        att[f"{label}_loop"] = "c-side" if e.fleet.inner_loop is not None else "python"

    vwall, vbare, vplant = _vector(n_vector, vector_steps, repeats, model)
    cwall = _hover_vector(n_vector, vector_steps, repeats, model, "composed")[0]   # the batch's "before"
    fwall, fbare, fplant = _vector(n_floor, floor_steps, repeats, model)
    return {"vector_floor_ratio": fwall / fbare, "floor_n": n_floor, "floor_threads": fplant.batch.nthread,
            "floor_us_per_vehicle_step": 1e6 * fwall / (floor_steps * n_floor),
            "floor_bare_us_per_vehicle_step": 1e6 * fbare / (floor_steps * n_floor),
            "vector_threads": vplant.batch.nthread, "vector_composed_rtf": n_vector * vector_steps * dt / cwall,
            "vector_batch_speedup": cwall / vwall,
            "steps_per_s": steps / wall, "rtf": steps * dt / wall, "overhead_ratio": wall / bare,
            "bare_mj_step_us": 1e6 * bare / (steps * n_sub), "us_per_step": 1e6 * wall / steps,
            "vector_n": n_vector, "vector_steps_per_s": n_vector * vector_steps / vwall,
            "vector_rtf": n_vector * vector_steps * dt / vwall, "vector_overhead_ratio": vwall / vbare,
            "vector_bare_step_us": 1e6 * vbare / (vector_steps * n_sub),
            "vector_us_per_step": 1e6 * vwall / vector_steps,
            "attitude_us_per_step": 1e6 * att["attitude"] / steps, "attitude_rtf": steps * dt / att["attitude"],
            "attitude_python_us_per_step": 1e6 * att["attitude_python"] / steps,
            "attitude_speedup": att["attitude_python"] / att["attitude"], "attitude_loop": att["attitude_loop"],
            "inner_loop": "c-side" if env.fleet.inner_loop is not None else "python", "agent_hz": 1.0 / dt,
            "physics_hz": 1.0 / env.fleet.plant.timestep}
