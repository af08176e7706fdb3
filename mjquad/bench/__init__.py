"""Every benchmark in one place: performance figures as ratios measured within one run (scripts/bench.py).

Tests never time things; these do. Each section is a function ``section(quick, model=None) -> dict`` of flat
numbers (model: the vehicle MJCF, None for assets/quadrotor.xml; the fuzzy section has no vehicle); timings
take the best of a few repeats (the least disturbed by other work on this shared machine).
"""
from __future__ import annotations

import os
import platform

import numpy as np

from mjquad import __version__
from mjquad.bench.timing import _best, reset_data  # noqa: F401  (re-exported)


def environment() -> dict:
    import mujoco
    return {"version": __version__, "python": platform.python_version(), "mujoco": mujoco.__version__,
            "numpy": np.__version__, "machine": platform.machine(), "cpus": os.cpu_count()}


def _closed_loop(quick: bool, model=None) -> dict:
    from mjquad.bench.closed_loop import closed_loop
    return closed_loop(duration=10.0, repeats=1 if quick else 9, model=model)


def _fuzzy(quick: bool, model=None) -> dict:
    from mjquad.bench.fuzzy import fuzzy_bench
    return fuzzy_bench(grid=41 if quick else 201, calls=50 if quick else 200)


def _ga(quick: bool, model=None) -> dict:
    from mjquad.bench.ga import ga_bench
    return ga_bench(quick=quick, model=model)


def _render(quick: bool, model=None) -> dict:
    from mjquad.bench.render import render_bench
    return render_bench(quick=quick, model=model)


def _env(quick: bool, model=None) -> dict:
    from mjquad.bench.envs import env_bench
    return env_bench(steps=200 if quick else 500, vector_steps=30 if quick else 100, repeats=1 if quick else 3,
                     n_floor=64 if quick else 1024, floor_steps=5 if quick else 20, model=model)


def _sensing(quick: bool, model=None) -> dict:
    from mjquad.bench.sensing import sensing_bench
    return sensing_bench(duration=2.0 if quick else 10.0, repeats=1 if quick else 3, model=model)


def _batch(quick: bool, model=None) -> dict:
    from mjquad.bench.batch import batch_bench
    if quick:
        return batch_bench(sizes=(4, 16), floor_n=16, duration=0.1, pairs=1, model=model)
    return batch_bench(sizes=(16, 256, 4096), floor_n=256, duration=2.0, pairs=5, model=model)


#: The sections of scripts/bench.py, in order.
SECTIONS = {"closed_loop": _closed_loop, "fuzzy": _fuzzy, "ga": _ga, "render": _render, "env": _env,
            "sensing": _sensing, "batch": _batch}
