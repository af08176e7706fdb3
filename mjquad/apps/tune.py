"""Tune the back-stepping gains k1..k8 with the genetic algorithm of MODEL_AND_CONTROL.md §6.

    python scripts/tune.py --method ga [--population N] [--generations G] [--seed S] [--workers N]
                           [--scheduler ADDRESS] [--plant mujoco|analytic] [--out FILE.json] [--resume]

Writes FILE.json ({"k", "cost", "history", "per_channel_ise", "interior", "meta", ...}), a checkpoint
FILE.ckpt.json after every generation and the convergence plot FILE.convergence.png. FILE.json and its
plot are written together at the end (mjquad.io.OutputSet); the checkpoint is replaced atomically after
every generation, so it is valid whenever the run stops. An earlier run's checkpoint is never replaced
silently: --resume continues it, --overwrite starts over. Exit 0 on success, 2 on bad input (checked
before the GA starts: arguments, --out writable, the checkpoint), 3 when the result cannot be written,
130 on SIGINT and 143 on SIGTERM (the workers stop with the run; rerun with --resume).
"""
import argparse
import os
import shlex
import sys
from pathlib import Path

from mjquad.apps import cli
from mjquad.apps.cli import ArgumentParser, Interrupted, path_arg, run_command
from mjquad.errors import InputError
from mjquad.factory import check_model_path
from mjquad.io import OutputSet, check_writable_file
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
    p.add_seed(DEFAULTS.seed, "seed of the GA's one random stream")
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
    p.add_argument("--out", type=path_arg, default="runs/tune/ga.json",
                   help="result JSON (default runs/tune/ga.json)")
    again = p.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true", help="continue from the checkpoint next to --out up "
                       "to --generations")
    again.add_argument("--overwrite", action="store_true", help="start a new run over an earlier run's "
                       "checkpoint next to --out (without it, an existing checkpoint is refused)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv=None) -> int:
    """tune.py: exit 0 tuned, 2 bad input, 3 the result not written, 130 SIGINT, 143 SIGTERM."""
    argv = sys.argv[1:] if argv is None else list(argv)
    return run_command("tune.py", lambda: _run(argv))


def _interrupted(ckpt: Path, command: str, resume: bool, generations: int) -> Interrupted:
    """The one line of an interrupted run: the checkpoint's generation and how to resume."""
    from mjquad.tuning.ga import load_checkpoint
    try:
        generation = load_checkpoint(ckpt)[0].generation
    except InputError:
        return Interrupted("before the first generation was scored; nothing to resume")
    again = command if resume else command + " --resume"
    return Interrupted(f"after generation {generation}/{generations}; checkpoint saved to {ckpt} "
                       f"(valid); resume with: {again}")


def _run(argv: list) -> int:
    a = parser().parse_args(argv)
    command = "python scripts/tune.py " + " ".join(shlex.quote(x) for x in argv)
    config = GAConfig(population=a.population, generations=a.generations, seed=a.seed)
    model = None if a.model is None else str(check_model_path(a.model))
    problem = TuningProblem(plant=a.plant, ideal=a.ideal, horizon=a.horizon, tail=not a.no_tail,
                            sat_scale=None if a.no_tail else DEFAULT_PROBLEM.sat_scale, model=model)
    if a.workers < 1:
        raise InputError(f"--workers must be >= 1, got {a.workers}")
    out = check_writable_file(a.out, "--out", suffix=".json")
    ckpt = checkpoint_path(out)
    if ckpt.exists() or a.resume:     # its folder, for the checkpoint and the plot beside the result
        check_writable_file(ckpt, "the checkpoint")
    bar = None
    try:
        with OutputSet() as outputs:
            outputs.folder(out.parent)
            progress = None
            if not a.no_progress:
                from tqdm import tqdm
                bar = tqdm(total=config.generations, desc="GA", unit="gen", dynamic_ncols=True)

                def progress(state):
                    bar.n = state.generation
                    bar.set_postfix_str(f"best cost {state.best_cost:.5g}")
            result = tune(problem, config, out=out, workers=a.workers, scheduler=a.scheduler, chunk=a.chunk,
                          resume=a.resume, overwrite=a.overwrite, progress=progress, command=command,
                          outputs=outputs)
            if bar is not None:
                bar.close()
                bar = None
            from mjquad.viz.plots import save_convergence
            title = f"GA on the {problem.plant} plant, population {config.population}, seed {config.seed}"
            outputs.stage(convergence_path(out), lambda p: save_convergence(
                result["history"], p, reference=result["reference"]["cost"], title=title))
            outputs.commit()
    except (TuningInterrupted, KeyboardInterrupt):
        raise _interrupted(ckpt, command, a.resume, a.generations) from None
    except BaseException:
        if cli.signal_received():    # e.g. the workers died of the same SIGTERM first
            raise _interrupted(ckpt, command, a.resume, a.generations) from None
        raise
    finally:
        if bar is not None:
            bar.close()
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
