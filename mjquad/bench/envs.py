"""Environment speed: agent steps per second of one Gymnasium environment and of the vector environment
(N vehicles, each a simulation of MuJoCo's batch engine), each against bare physics in the same run: a bare
mj_step loop on the same model, and for the vector environment bare ``Batch.step`` calls of its own batch.

``vector_floor_ratio`` (the issue's ``env.vector_floor_ratio``): at ``n_floor`` vehicles (1024 in the full
run), the vector environment's wall time per vehicle-agent step / a bare ``Batch.step(nstep=n_sub)`` per agent
step of the same batch from the same states (target <= 1.3): the median over paired rounds, the env's steps
and the bare ones timed one right after the other (``vector_floor_ratio_range``: the rounds' [min, max]; this
machine's speed drifts by tens of per cent over a minute). The vector environment flies its agent steps on
the batch's C-side inner loop (:mod:`mjquad.envs.inner_batch`: one ``Batch.step(nstep=n_sub)`` an agent step)
where the fleet has one (``fleet.inner_why`` None), else on the Python loop (one ``Batch.step`` a physics step
with motor lag); ``docs/tools/env_inner_pairs.py`` times the two alternately in one process.
``vector_batch_speedup``: the same 64-vehicle
hover on one composed model (``engine="composed"``, the "before") over the batch, in this run.

Both fly ``hover`` with the ``rotors`` action held at the hover command from the nominal start (no episode
ends, so no reset is timed), agent at 100 Hz over the model's physics (1 kHz for the default vehicle). The
``attitude`` action (the built-in inner loop at 500 Hz) is timed too, on the C-side inner loop
(:mod:`mjquad.envs.inner`, the default) and on the Python inner loop (``inner_loop = None``), both in this run.
"""
from __future__ import annotations

import time

import mujoco
import numpy as np

from mjquad.bench.timing import _best, paired, ratio_figures, reset_data
from mjquad.plant.batch_plant import BatchPlant


def _bare(model: mujoco.MjModel, n_steps: int, repeats: int) -> float:
    d = mujoco.MjData(model)

    def run():
        reset_data(model, d)
        for _ in range(n_steps):
            mujoco.mj_step(model, d)
    return _best(run, repeats)


def _hover_vector(n: int, model, engine: str, steps: int):
    """(a hovering n-vehicle VectorEnv on ``engine``, warmed up, its hover action): no episode ends within the
    ``steps`` agent steps a bench times (no reset timed; the episode's tables just that long)."""
    from mjquad.envs import VectorEnv

    venv = VectorEnv("hover", num_envs=n, model=model, start_scale=0.0, time_limit=(10 + steps) / 100.0, seed=0,
                     engine=engine)
    A = np.tile(venv.fleet.hover_action(), (n, 1))
    venv.reset(seed=0)
    for _ in range(5):
        venv.step(A)
    return venv, A


def _timed_steps(venv, A, steps: int) -> float:
    """Wall s of ``steps`` agent steps of venv with the action A."""
    t0 = time.perf_counter()
    for _ in range(steps):
        venv.step(A)
    return time.perf_counter() - t0


def _vector(n: int, steps: int, pairs: int, model) -> tuple[np.ndarray, np.ndarray, BatchPlant]:
    """(wall s of ``steps`` agent steps of a hovering n-vehicle VectorEnv on the batch engine, wall s of the
    same physics as bare ``Batch.step(nstep=n_sub)`` calls of its batch from the states it started from),
    each (pairs,), timed alternately (module doc), and its plant."""
    venv, A = _hover_vector(n, model, "batch", pairs * steps)
    plant = venv.fleet.plant
    if not isinstance(plant, BatchPlant):
        raise RuntimeError(f"the vector environment is not on the batch engine (engine {venv.fleet.engine!r})")
    batch, n_sub = plant.batch, venv.fleet.n_sub
    start = batch.state.copy()

    def bare() -> float:
        keep = batch.state.copy()                  # the env's own states go on after the bare steps
        batch.state[:] = start
        t0 = time.perf_counter()
        for _ in range(steps):
            batch.step(nstep=n_sub)
        wall = time.perf_counter() - t0
        batch.state[:] = keep
        return wall
    wall, floor = paired(lambda: _timed_steps(venv, A, steps), bare, pairs)
    return wall, floor, plant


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

    vwalls, vbares, vplant = _vector(n_vector, vector_steps, repeats, model)
    vwall, vbare = vwalls.min(), vbares.min()
    composed = _hover_vector(n_vector, model, "composed", repeats * vector_steps)                       # the batch's "before"
    cwall = _best(lambda: _timed_steps(*composed, vector_steps), repeats)
    fwall, fbare, fplant = _vector(n_floor, floor_steps, max(repeats, 5 if repeats > 1 else 1), model)
    return {**ratio_figures("vector_floor_ratio", fwall / fbare), "floor_n": n_floor,
            "floor_threads": fplant.batch.nthread, "floor_pairs": len(fwall),
            "floor_us_per_vehicle_step": 1e6 * fwall.min() / (floor_steps * n_floor),
            "floor_bare_us_per_vehicle_step": 1e6 * fbare.min() / (floor_steps * n_floor),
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
