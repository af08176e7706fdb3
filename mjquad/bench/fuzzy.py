"""Fuzzy evaluation speed and accuracy against skfuzzy's ControlSystemSimulation, in one run."""
from __future__ import annotations

import time

import numpy as np
from skfuzzy import control as ctrl

from mjquad.controllers.schedule import _lut_eval_many
from mjquad.tuning.fuzzy import (
    BREAKPOINTS,
    OUTPUT,
    RHO,
    SIGMA,
    FuzzyGainScheduler,
    _quiet_skfuzzy,
    skfuzzy_reference,
)


def _per_call(fn, repeats: int) -> float:
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats


def fuzzy_bench(grid: int = 201, calls: int = 200, seed: int = 0) -> dict:
    """Speed and accuracy of the fast evaluator against skfuzzy's ControlSystemSimulation, in one run.

    grid: points per axis of the dense deviation grid (the breakpoints 1/3, 2/3 are added); skfuzzy costs
    about 1 ms a point there (array mode), so grid = 201 takes ~40 s. calls: skfuzzy scalar calls timed.
    Returns: speedup_vs_skfuzzy (skfuzzy compute() time / FuzzyGainScheduler.evaluate scalar time, same
    inputs), speedup_kernel_vs_skfuzzy (vs lut_eval inside a compiled loop), max_abs_dev (largest
    |y*_fast - y*_skfuzzy| on the dense grid), max_abs_dev_timed_inputs, skfuzzy_us_per_call,
    fast_us_per_call, kernel_us_per_call, table_build_s, table_shape, dense_points.
    """
    sched = FuzzyGainScheduler()
    rng = np.random.default_rng(seed)
    pts = rng.random((calls, 2))
    sched.evaluate(0.5, 0.5)  # compile / load the kernels before timing
    sched.evaluate(pts[:2, 0], pts[:2, 1])

    sim = ctrl.ControlSystemSimulation(sched.system)
    ref = np.empty(calls)
    with _quiet_skfuzzy():
        start = time.perf_counter()
        for m, (s, r) in enumerate(pts):
            sim.input[SIGMA] = s
            sim.input[RHO] = r
            sim.compute()
            ref[m] = sim.output[OUTPUT]
        skfuzzy_s = (time.perf_counter() - start) / calls

    fast = np.array([sched.evaluate(s, r) for s, r in pts])
    plist = [(float(s), float(r)) for s, r in pts]
    repeats = max(1, 200_000 // calls)

    def fast_loop():
        for s, r in plist:
            sched.evaluate(s, r)

    fast_s = _per_call(fast_loop, repeats) / calls
    big_s = np.ascontiguousarray(np.tile(pts[:, 0], 5000))
    big_r = np.ascontiguousarray(np.tile(pts[:, 1], 5000))
    out = np.empty(big_s.size)
    kernel_s = _per_call(lambda: _lut_eval_many(sched.table, big_s, big_r, out), 5) / big_s.size

    axis = np.union1d(np.linspace(0.0, 1.0, grid), BREAKPOINTS)
    S, R = np.meshgrid(axis, axis)
    dense_dev = np.abs(sched.evaluate(S, R) - skfuzzy_reference(sched.system, S, R))
    return {
        "speedup_vs_skfuzzy": skfuzzy_s / fast_s,
        "speedup_kernel_vs_skfuzzy": skfuzzy_s / kernel_s,
        "max_abs_dev": float(dense_dev.max()),
        "max_abs_dev_timed_inputs": float(np.abs(fast - ref).max()),
        "skfuzzy_us_per_call": skfuzzy_s * 1e6,
        "fast_us_per_call": fast_s * 1e6,
        "kernel_us_per_call": kernel_s * 1e6,
        "table_build_s": sched.build_seconds,
        "table_shape": list(sched.table.shape),
        "dense_points": int(S.size),
    }
