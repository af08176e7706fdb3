"""Tune the back-stepping gains k1..k8 with the genetic algorithm of MODEL_AND_CONTROL.md §6.

    python scripts/tune.py --method ga [--population N] [--generations G] [--seed S] [--workers N]
                           [--scheduler ADDRESS] [--plant mujoco|analytic] [--out FILE.json] [--resume]

Writes FILE.json ({"k", "cost", "history", "per_channel_ise", "interior", "meta", ...}), a checkpoint
FILE.ckpt.json after every generation and the convergence plot FILE.convergence.png. Exit 0 on success,
2 on bad input, 130 when interrupted (the checkpoint is kept; rerun with --resume).
"""
import argparse
import os
import shlex
import sys
from pathlib import Path

from mjquad.apps.cli import ArgumentParser
from mjquad.errors import InputError
from mjquad.factory import check_model_path
from mjquad.tuning.cost import PLANTS, TuningProblem
from mjquad.tuning.ga import GAConfig, TuningInterrupted, checkpoint_path, convergence_path, tune

DEFAULTS = GAConfig()
DEFAULT_PROBLEM = TuningProblem()


def parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="tune.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--method", default="ga", choices=["ga"], help="tuning method (only ga)")
    p.add_argument("--population", type=int, default=DEFAULTS.population,
                   help=f"candidates per generation (default {DEFAULTS.population})")
    p.add_argument("--generations", type=int, default=DEFAULTS.generations,
                   help=f"generations after the initial population (default {DEFAULTS.generations})")
    p.add_argument("--seed", type=int, default=DEFAULTS.seed, help="seed of the GA's one random stream "
                   f"(default {DEFAULTS.seed})")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="local worker processes (default: the number of CPUs; 1: evaluate in this process)")
    p.add_argument("--scheduler", help="address of a Dask distributed scheduler to evaluate on "
                   "(needs the 'distributed' extra); overrides --workers")
    p.add_argument("--plant", default=DEFAULT_PROBLEM.plant, choices=PLANTS,
                   help="plant the candidates fly on (default mujoco; analytic: the exact numpy model)")
    p.add_argument("--ideal", action="store_true", help="the paper's plant: no motor lag, control at every "
                   "physics step")
    p.add_argument("--model", help="vehicle MJCF the candidates fly (default assets/quadrotor.xml)")
    p.add_argument("--horizon", type=float, default=DEFAULT_PROBLEM.horizon,
                   help=f"simulated length of each step run, s (default {DEFAULT_PROBLEM.horizon:g}; the ISE "
                   "after it comes from the linearised hold)")
    p.add_argument("--no-tail", action="store_true", help="the paper's finite-horizon cost: ISE up to "
                   "--horizon only, saturation time divided by it, no hold-stability check (use a longer "
                   "--horizon, e.g. 5)")
    p.add_argument("--chunk", type=int, help="candidates per batch of vehicles (default 5 for mujoco, "
                   "20 for analytic); does not change the result")
    p.add_argument("--out", default="runs/tune/ga.json", help="result JSON (default runs/tune/ga.json)")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint next to --out up to "
                   "--generations")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    a = parser().parse_args(argv)
    command = "python scripts/tune.py " + " ".join(shlex.quote(x) for x in argv)
    bar = None
    try:
        config = GAConfig(population=a.population, generations=a.generations, seed=a.seed)
        model = None if a.model is None else str(check_model_path(a.model))
        problem = TuningProblem(plant=a.plant, ideal=a.ideal, horizon=a.horizon, tail=not a.no_tail,
                                sat_scale=None if a.no_tail else DEFAULT_PROBLEM.sat_scale, model=model)
        if a.workers < 1:
            raise InputError(f"--workers must be >= 1, got {a.workers}")
        out = Path(a.out)
        if out.suffix != ".json":
            raise InputError(f"--out must be a .json file, got '{out}'")
        out.parent.mkdir(parents=True, exist_ok=True)
        progress = None
        if not a.no_progress:
            from tqdm import tqdm
            bar = tqdm(total=config.generations, desc="GA", unit="gen", dynamic_ncols=True)

            def progress(state):
                bar.n = state.generation
                bar.set_postfix_str(f"best cost {state.best_cost:.5g}")
        result = tune(problem, config, out=out, workers=a.workers, scheduler=a.scheduler, chunk=a.chunk,
                      resume=a.resume, progress=progress, command=command)
    except InputError as exc:
        print(f"tune.py: error: {exc}", file=sys.stderr)
        return 2
    except TuningInterrupted as exc:
        again = command if a.resume else command + " --resume"
        print(f"\ntune.py: interrupted after generation {exc.generation}/{a.generations}; checkpoint saved to "
              f"{exc.checkpoint}.\nResume with: {again}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("\ntune.py: interrupted before the first generation was scored; nothing to resume",
              file=sys.stderr)
        return 130
    finally:
        if bar is not None:
            bar.close()
    from mjquad.viz.plots import save_convergence
    save_convergence(result["history"], convergence_path(out), reference=result["reference"]["cost"],
                     title=f"GA on the {problem.plant} plant, population {config.population}, seed {config.seed}")
    from mjquad.controllers.gains import GAIN_NAMES as names
    ref = result["reference"]
    print(f"best cost J = {result['cost']:.5f} (hand-tuned defaults: {ref['cost']:.5f}), "
          f"{len(result['history']) - 1} generations, {result['meta']['wall_time_s']:.1f} s")
    print("gains: " + ", ".join(f"{n} = {v:.3f}" for n, v in zip(names, result["k"])))
    print(f"inside the bounds [0.1, 100]: {', '.join(result['interior']) or 'none'}")
    print("step ISE (unit^2 s)  " + "  ".join(f"{c}: {v:.4f} (defaults {ref['per_channel_ise'][c]:.4f})"
                                             for c, v in result["per_channel_ise"].items()))
    print(f"wrote {out}, {convergence_path(out)}; checkpoint {checkpoint_path(out)}")
    return 0


