"""Performance figures, as ratios measured in one run (scripts/bench.py). Tests do not time things; this does.

Each section is a function returning a flat dict of numbers; timings take the best of a few repeats (the
least disturbed by other work on the machine).
"""
from __future__ import annotations

import os
import platform
import time

import mujoco
import numpy as np

from mjquad import __version__


def _best(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def closed_loop(*, duration: float = 10.0, repeats: int = 3) -> dict:
    """Real-time factor of a 10 s helix on the default plant (500 Hz control, 1 kHz physics, no video), with
    the fixed and the fuzzy tuner, and the cost per physics step relative to a bare mj_step loop."""
    from mjquad.controllers import BacksteppingController
    from mjquad.plant import MujocoPlant
    from mjquad.references import get_scenario
    from mjquad.simulate import simulate
    from mjquad.tuning.fuzzy import FuzzyGainScheduler

    plant = MujocoPlant()
    scenario = get_scenario("helix")
    out = {}
    for label, sched in (("fixed", None), ("fuzzy", FuzzyGainScheduler())):
        ctrl = BacksteppingController(plant.params, scheduler=sched)
        simulate(plant, ctrl, scenario, duration=1.0)  # compile / warm up
        wall = _best(lambda: simulate(plant, ctrl, scenario, duration=duration), repeats)
        out[label] = wall
    n_steps = int(round(duration / plant.timestep))
    m = plant.model
    d = mujoco.MjData(m)

    def bare():
        mujoco.mj_resetDataKeyframe(m, d, 0)
        step = mujoco.mj_step
        for _ in range(n_steps):
            step(m, d)
    bare_wall = _best(bare, repeats)
    return {"rtf": duration / out["fixed"], "rtf_fuzzy": duration / out["fuzzy"],
            "step_cost_ratio": out["fixed"] / bare_wall, "step_cost_ratio_fuzzy": out["fuzzy"] / bare_wall,
            "bare_mj_step_us": 1e6 * bare_wall / n_steps, "loop_us_per_physics_step": 1e6 * out["fixed"] / n_steps,
            "duration_s": duration}


def environment() -> dict:
    return {"version": __version__, "python": platform.python_version(), "mujoco": mujoco.__version__,
            "numpy": np.__version__, "machine": platform.machine(), "cpus": os.cpu_count()}


def _closed_loop(quick: bool) -> dict:
    return closed_loop(duration=10.0, repeats=1 if quick else 3)


def _fuzzy(quick: bool) -> dict:
    from mjquad.tuning.fuzzy import bench as fuzzy_bench
    return fuzzy_bench(grid=41 if quick else 201, calls=50 if quick else 200)


def _ga(quick: bool) -> dict:
    from mjquad.tuning.ga import ga_bench
    return ga_bench(quick=quick)


def _render(quick: bool) -> dict:
    from mjquad.render import render_bench
    return render_bench(quick=quick)


#: The sections of scripts/bench.py, in order.
SECTIONS = {"closed_loop": _closed_loop, "fuzzy": _fuzzy, "ga": _ga, "render": _render}
