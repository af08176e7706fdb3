"""env.vector_floor_ratio with the batch's C-side inner loop (mjquad.envs.inner_batch) and with the Python loop
forced (``fleet.inner_loop = None``), measured alternately in one process: pairs of (C-side, Python), each the
ratio of mjquad.bench.envs (the vector env's best time of ``--steps`` hover agent steps / bare
``Batch.step(nstep=n_sub)`` of its own batch from the same states, both the best of ``--repeats``, on the wall
clock or the process's CPU time); prints every pair and the median ratios with their ranges.

    .venv/bin/python docs/tools/env_inner_pairs.py --n 1024 --steps 20 --pairs 8 --repeats 5 --clock cpu
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from mjquad.bench.timing import _best


def _venv(n: int, steps: int):
    """The bench's hovering n-vehicle VectorEnv on the batch (mjquad.bench.envs._hover_vector), with room for
    ``steps`` agent steps (no episode ends), warmed up by 5."""
    from mjquad.envs import VectorEnv

    venv = VectorEnv("hover", num_envs=n, start_scale=0.0, time_limit=steps / 100.0, seed=0, engine="batch")
    A = np.tile(venv.fleet.hover_action(), (n, 1))
    venv.reset(seed=0)
    for _ in range(5):
        venv.step(A)
    return venv


def _ratio(venv, steps: int, repeats: int, clock) -> tuple[float, float]:
    """(wall / bare, wall s) for ``steps`` agent steps of venv, as mjquad.bench.envs._vector measures them."""
    A = np.tile(venv.fleet.hover_action(), (venv.num_envs, 1))

    def vector():
        for _ in range(steps):
            venv.step(A)
    wall = _best(vector, repeats, clock)
    batch, n_sub = venv.fleet.plant.batch, venv.fleet.n_sub
    start = batch.state.copy()

    def bare():
        batch.state[:] = start
        for _ in range(steps):
            batch.step(nstep=n_sub)
    return wall / _best(bare, repeats, clock), wall


def main() -> None:
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--n", type=int, default=1024)
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--pairs", type=int, default=6)
    p.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                   help="wall: perf_counter (the bench's); cpu: this process's CPU time, all threads (less "
                        "sensitive to other processes on the machine)")
    a = p.parse_args()
    clock = time.perf_counter if a.clock == "wall" else time.process_time
    c, py = _venv(a.n, 10 + a.pairs * a.repeats * a.steps), _venv(a.n, 10 + a.pairs * a.repeats * a.steps)
    assert c.fleet.inner_loop is not None, c.fleet.inner_why
    py.fleet.inner_loop = None
    rows = []
    for k in range(a.pairs):
        rc, wc = _ratio(c, a.steps, a.repeats, clock)
        rp, wp = _ratio(py, a.steps, a.repeats, clock)
        rows.append((rc, rp, wp / wc))
        print(json.dumps({"pair": k, "c_side": round(rc, 4), "python": round(rp, 4), "python_over_c_wall": round(wp / wc, 4)}),
              flush=True)
    r = np.array(rows)
    for j, name in enumerate(("c_side_ratio", "python_ratio", "python_over_c_wall")):
        print(f"{name}: median {np.median(r[:, j]):.3f} range {r[:, j].min():.3f} .. {r[:, j].max():.3f}")


if __name__ == "__main__":
    main()
