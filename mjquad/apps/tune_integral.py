"""``tune.py --controller integral-backstepping``: the GA of :mod:`mjquad.tuning.integral` (k1..k8 and the
inner integral rates r = ki / ka of phi, theta, psi, z) on the four unit steps, finite horizon only, in this
process (all candidates of a generation in one batched flight; no checkpoint). With ``--robust`` tune.py
runs the robust plant set instead, through the GA driver (workers, checkpoints, --resume): see
mjquad/tuning/robust.py.

Writes FILE.json: {"controller": "integral-backstepping", "k": [k1..k8], "integral_gains": [ki_phi, ki_theta,
ki_psi, ki_z, ki_x, ki_y] (1/s; x, y the defaults), "integral_rates": [r_phi, r_theta, r_psi, r_z] (1/s,
r = ki / ka, the GA's genes), "cost", "history": best cost per generation, "meta"},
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
    """The tune.py options integral back-stepping does not support, as one InputError (exit 2). With --robust
    it runs through the GA driver (workers, checkpoints, --resume) on the robust plant set, without the
    margin term (no --sigma-min: the hold linearisation has no integrator states)."""
    if a.controller not in CONTROLLERS:
        raise InputError(f"--controller must be one of {', '.join(CONTROLLERS)}, got '{a.controller}'")
    if a.robust:
        bad = [name for name, on in (("--sigma-min", a.sigma_min is not None), ("perturbation options", perturbed))
               if on]
        why = "its robust GA has no margin term and flies its own plant set"
    else:
        bad = [name for name, on in (("--resume", a.resume), ("--overwrite", a.overwrite),
                                     ("--init-from", a.init_from is not None),
                                     ("--scheduler", a.scheduler is not None), ("--chunk", a.chunk is not None),
                                     ("--sigma-min", a.sigma_min is not None), ("perturbation options", perturbed))
               if on]
        why = "its nominal GA runs in one process on the nominal plant; --robust runs through the GA driver"
    if bad:
        raise InputError(f"--controller integral-backstepping does not support {', '.join(bad)} ({why})")
    if not a.no_tail:
        raise InputError("--controller integral-backstepping tunes on a finite horizon only: add --no-tail "
                         "(and a horizon of a few seconds, e.g. --horizon 5)")


def run(a, problem, config, command: str) -> dict:
    """Tune, write --out and its plot, return the result dict."""
    from mjquad.tuning.families import family
    from mjquad.tuning.integral import tune
    out = check_writable_file(a.out, "--out", suffix=".json")
    t0 = time.perf_counter()
    state = tune(problem, config)
    gains = family("integral-backstepping").gains(10.0 ** state.best_x)
    ki = gains["integral_gains"]
    result = {**gains, "cost": state.best_cost,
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
