"""GA speed: a population evaluation batched vs one candidate at a time, and the default run's wall time."""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from mjquad.tuning.ga import GAConfig, tune


def ga_bench(quick: bool = False) -> dict:
    """Figures for scripts/bench.py, measured in this run.

    batch_speedup: the default problem (MuJoCo) scored for a seeded population (within a factor 2 of the
    hand-tuned gains, so that every run flies its whole horizon) batched as in tuning (chunks of vehicles in
    one composed model) vs one candidate at a time (each run its own single-vehicle plant), same candidates,
    same numbers (checked), plants built beforehand, one process. batch_speedup_analytic: the same on the
    analytic plant (fewer candidates: one numpy vehicle at a time is slow). default_run_s: wall time of
    ``scripts/tune.py --method ga`` with its defaults, in process (quick: not run; default_generation_s is
    the mean over 5 generations instead).
    """
    import tempfile
    import time

    from mjquad.controllers.gains import DEFAULT_BACKSTEPPING
    from mjquad.tuning.cost import BatchEvaluator, TuningProblem
    from mjquad.tuning.executor import chunk_size, evaluate_population

    out: dict = {}
    rng = np.random.default_rng(0)
    for label, problem, n in (("", TuningProblem(), 10 if quick else 40),
                              ("_analytic", TuningProblem(plant="analytic"), 4 if quick else 8)):
        # candidates that fly the whole horizon (a single vehicle stops at its failure, a batch flies on):
        # within a factor 2 of the hand-tuned gains
        k = np.array(DEFAULT_BACKSTEPPING) * 10.0 ** rng.uniform(-0.3, 0.3, size=(n, 8))
        c = min(chunk_size(problem), n)
        evaluate_population(k[:c], problem, chunk=c)                    # build the batch plant once
        singles = {s: BatchEvaluator(dataclasses.replace(problem, scenarios=(s,)), 1) for s in problem.scenarios}
        t0 = time.perf_counter()
        batched = evaluate_population(k, problem, chunk=c).cost
        t_batch = time.perf_counter() - t0
        t0 = time.perf_counter()
        one = np.array([[singles[s](k[i:i + 1]).cost[0] for s in problem.scenarios] for i in range(n)]).sum(1)
        t_one = time.perf_counter() - t0
        # MuJoCo: bit for bit; numpy: a single vehicle takes another BLAS kernel than a batch (1 ulp)
        if not np.allclose(one, batched, rtol=0 if problem.plant == "mujoco" else 1e-12, atol=0):
            raise RuntimeError(f"batched and one-at-a-time costs differ: {batched} vs {one}")
        out[f"batch_speedup{label}"] = t_one / t_batch
        out[f"batch_candidates{label}"] = n
        out[f"batch_eval_s{label}"] = t_batch
    workers = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as tmp:
        cfg = GAConfig(generations=5) if quick else GAConfig()
        t0 = time.perf_counter()
        r = tune(TuningProblem(), cfg, out=Path(tmp) / "ga.json", workers=workers)
        wall = time.perf_counter() - t0
    out["workers"] = workers
    if quick:
        out["default_generation_s"] = wall / (cfg.generations + 1)
    else:
        out["default_run_s"] = wall
        out["default_run_cost"] = r["cost"]
    return out
