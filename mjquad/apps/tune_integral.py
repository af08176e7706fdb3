"""``tune.py --controller integral-backstepping``: the GA of :mod:`mjquad.tuning.integral` (k1..k8 and the
inner integral gains ki_phi, ki_theta, ki_psi, ki_z) on the four unit steps, finite horizon only, in this
process (all candidates of a generation in one batched flight; no checkpoint).

Writes FILE.json: {"controller": "integral-backstepping", "k": [k1..k8], "integral_gains": [ki_phi, ki_theta,
ki_psi, ki_z, ki_x, ki_y] (1/s; x, y the defaults), "cost", "history": best cost per generation, "meta"},
and the convergence plot FILE.convergence.png, together at the end (mjquad.io.OutputSet).
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from mjquad.errors import InputError
from mjquad.io import OutputSet, check_writable_file

CONTROLLERS = ("backstepping", "integral-backstepping")


def check_options(a, perturbed: bool) -> None:
    """The tune.py options integral back-stepping does not support, as one InputError (exit 2)."""
    if a.controller not in CONTROLLERS:
        raise InputError(f"--controller must be one of {', '.join(CONTROLLERS)}, got '{a.controller}'")
    bad = [name for name, on in (("--robust", a.robust), ("--resume", a.resume), ("--overwrite", a.overwrite),
                                 ("--scheduler", a.scheduler is not None), ("--chunk", a.chunk is not None),
                                 ("--sigma-min", a.sigma_min is not None), ("perturbation options", perturbed))
           if on]
    if bad:
        raise InputError(f"--controller integral-backstepping does not support {', '.join(bad)} (its GA runs "
                         "in one process on the nominal plant)")
    if not a.no_tail:
        raise InputError("--controller integral-backstepping tunes on a finite horizon only: add --no-tail "
                         "(and a horizon of a few seconds, e.g. --horizon 5)")


def run(a, problem, config, command: str) -> dict:
    """Tune, write --out and its plot, return the result dict."""
    from mjquad.controllers.gains import integral_genes_to_gains
    from mjquad.tuning.integral import tune
    out = check_writable_file(a.out, "--out", suffix=".json")
    t0 = time.perf_counter()
    state = tune(problem, config)
    k, ki = integral_genes_to_gains(state.best_x)
    result = {"controller": "integral-backstepping", "k": [float(x) for x in k],
              "integral_gains": [float(x) for x in ki], "cost": state.best_cost,
              "history": [float(x) for x in state.history],
              "meta": {"command": command, "population": config.population, "generations": config.generations,
                       "seed": config.seed, "plant": problem.plant, "ideal": problem.ideal,
                       "horizon": problem.horizon, "wall_time_s": time.perf_counter() - t0}}
    from mjquad.tuning.ga import convergence_path
    from mjquad.viz.plots import save_convergence
    with OutputSet() as outputs:
        outputs.folder(out.parent)
        outputs.stage(out, lambda p: Path(p).write_text(json.dumps(result, indent=1) + "\n"), index=True)
        outputs.stage(convergence_path(out), lambda p: save_convergence(
            result["history"], p, title=f"GA for integral back-stepping, population {config.population}, "
            f"seed {config.seed}"))
        outputs.commit()
    print(f"best cost J = {result['cost']:.5f}, {len(result['history']) - 1} generations, "
          f"{result['meta']['wall_time_s']:.1f} s")
    print("gains: " + ", ".join(f"k{i + 1} = {v:.3f}" for i, v in enumerate(result["k"]))
          + "; integral: " + ", ".join(f"{v:.3f}" for v in np.asarray(ki)[:4]))
    print(f"wrote {out}, {convergence_path(out)}")
    return result
