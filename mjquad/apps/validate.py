"""Validate a model against real flights: python scripts/validate.py --flights PATH... [--model FILE] [--out DIR].

From the logged state of windows started every --every s through each flight's flying segments, replays the
logged motor PWM and battery voltage open loop through the model (mjquad.validation) and compares with Vicon
at horizons 0.1, 0.25, 0.5 and 1.0 s: position, velocity, attitude and body-rate RMSE per flight and pooled,
the same with the attitude held to Vicon's (the translational model alone), the body-z specific force from
PWM and voltage against the IMU's and Vicon's (R^2), beside the constant-velocity / constant-body-rate
baseline and the literature model (--baseline-model) on the same windows. Writes, as one output set,
validation.json, report.md and figures/ (error_growth.png, overlay.png, specific_force.png). Exit 0
validated, 2 bad input (a flight file, an option), 3 outputs not written, 130/143 signals.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from mjquad.apps.cli import ArgumentParser, doc_part, path_arg, raise_if_signalled, run_command
from mjquad.apps.identify import ROOT, load_flights, shown
from mjquad.io import (
    OutputSet,
    check_input_file,
    check_writable_folder,
    command_line,
    json_text,
    provenance,
    sha256,
)

DEFAULT_MODEL = ROOT / "assets" / "crazyflie21.xml"
LITERATURE = ROOT / "assets" / "crazyflie21_literature.xml"
FIGURES = ("error_growth.png", "overlay.png", "specific_force.png", "controller_replay.png", "closed_loop_1.png",
           "closed_loop_2.png", "closed_loop_3.png")


def parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="validate.py", description=doc_part(__doc__))
    p.add_argument("--flights", nargs="+", required=True, metavar="PATH",
                   help="NanoBench flights: .csv / .csv.gz files or folders of them (flights not fitted on)")
    p.add_argument("--model", type=path_arg, metavar="FILE.xml",
                   help="the model validated (default: the shipped assets/crazyflie21.xml)")
    p.add_argument("--baseline-model", type=path_arg, metavar="FILE.xml",
                   help="the un-identified model scored beside it ('none': no such baseline; default: the shipped "
                        "assets/crazyflie21_literature.xml)")
    p.add_argument("--out", type=path_arg, default="runs/validate", help="output folder")
    p.add_argument("--every", type=float, default=0.1, help="window spacing, s")
    p.add_argument("--no-translational", action="store_true",
                   help="skip the translational-only replay (the slowest part: a Python loop per step)")
    p.add_argument("--workers", type=int, default=1,
                   help="flights validated at once in that many processes (the results are the same)")
    p.add_argument("--no-figures", action="store_true", help="write validation.json and report.md only")
    p.add_argument("--controller-replay", action="store_true",
                   help="also replay cf-pid on the PID flights' logged estimate and setpoints (controller_replay)")
    p.add_argument("--closed-loop", action="store_true",
                   help="also fly each flight's setpoints closed loop with its firmware controller on --model and "
                        "the baseline model (closed_loop)")
    p.add_argument("--setpoint-feedforward", action="store_true",
                   help="with --closed-loop: give the firmware controllers the setpoint stream's velocity and "
                        "acceleration (central differences); default none, as the log carries positions only")
    p.add_argument("--take-off-calibration", action="store_true",
                   help="with --closed-loop: fly each flight a second time with the simulated rotors' thrusts scaled "
                        "by the factors calibrated on its own take-off, before the compared stretch (thrust level and "
                        "steady roll and pitch moment), on --model and the baseline model (closed_loop ...calibrated)")
    p.add_argument("--closed-loop-start", choices=("replay", "position", "setpoint"),
                   help="with --closed-loop: how the simulation joins each flight at its start t0, after a pre-roll "
                        "from the logged state: replay (default): the pre-roll holds the vehicle's own t0 position, "
                        "then cf-pid's position-PID integrals (x, y, z; z's is the one the release's gains use) are "
                        "set to the firmware's at t0 from the flight's controller replay (what the take-off wound "
                        "up); position: the pre-roll holds the t0 position; setpoint: it holds the first setpoint")
    p.add_argument("--power-constants", choices=("from-log", "release"), default="from-log",
                   help="the firmware controllers' THRUST_MAX / THRUST_MIN in --controller-replay and --closed-loop: "
                        "from-log (default): per flight, the known build its logged PWM and thrust command imply "
                        "(the release's where the log cannot say); release: firmware 2025.12.1's for every flight")
    p.add_argument("--controllers", metavar="NAME,...",
                   help="with --closed-loop: also fly each flight's setpoints with these controllers of mjquad's "
                        "(e.g. backstepping,lqr,se3, or a module:Class of yours) on --model, beside the firmware's "
                        "(own_controllers: median tracking RMS per trajectory type, failures counted)")
    p.add_argument("--gains", action="append", default=[], metavar="NAME=FILE",
                   help="gains file of one of the --controllers (a built-in's: backstepping, iofl, "
                        "integral-backstepping), e.g. backstepping=assets/gains/crazyflie21_ga.json; repeatable")
    p.add_argument("--held-out-only", action="store_true",
                   help="leave out the flights the model was identified from (its header names them); without "
                        "it they are scored and marked training_flight in validation.json")
    p.add_argument("--skip-bad-files", action="store_true",
                   help="leave out flight files that cannot be read (listed in validation.json) instead of stopping")
    p.add_argument("--estimation", action="store_true",
                   help="also fly the built-in estimators on each flight's logged IMU and Vicon position beside "
                        "its onboard estimate: flights[].estimation (mjquad/verify/estimation_real.py)")
    return p


def run(argv=None, *, stdout=None) -> int:
    stdout = stdout or sys.stdout
    a = parser().parse_args(argv)
    from mjquad.errors import InputError
    if not (a.every > 0):
        raise InputError(f"--every must be a positive number of seconds, got {a.every}")
    if a.workers < 1:
        raise InputError(f"--workers must be >= 1, got {a.workers}")
    if a.setpoint_feedforward and not a.closed_loop:
        raise InputError("--setpoint-feedforward is for the firmware controllers' closed loop: add --closed-loop")
    if a.take_off_calibration and not a.closed_loop:
        raise InputError("--take-off-calibration is for the closed loop: add --closed-loop")
    if a.closed_loop_start is not None and not a.closed_loop:
        raise InputError("--closed-loop-start is for the closed loop: add --closed-loop")
    a.closed_loop_start = a.closed_loop_start or "replay"
    own = _own_controllers(a)
    out = check_writable_folder(a.out, "--out")
    a.model = a.model or str(DEFAULT_MODEL)
    a.baseline_model = a.baseline_model or str(LITERATURE)
    model_path = check_input_file(a.model, "--model", "an MJCF .xml file")
    base_path = None if a.baseline_model.lower() == "none" else check_input_file(
        a.baseline_model, "--baseline-model", "an MJCF .xml file")
    from mjquad.validation import report
    from mjquad.validation.run import summarise, validate_flight
    models = _models(model_path, base_path)
    from mjquad.identification.mjcf import training_flights
    training = set(training_flights(Path(model_path).read_text(errors="replace")) or ())
    flights, rejected = load_flights(a.flights, skip_bad=a.skip_bad_files)
    left_out = [f.name for f in flights if f.name in training] if a.held_out_only else []
    flights = [f for f in flights if f.name not in left_out]
    if not flights:
        raise InputError(f"every one of the --flights is a flight {shown(a.model)} was identified from (--held-out-only)")
    if left_out:
        print(f"  left out {len(left_out)} flights the model was identified from: {', '.join(left_out)}",
              file=stdout)
    t0 = time.perf_counter()
    results = []
    from mjquad.tuning.executor import make_executor, worker_failures
    with make_executor(a.workers) as ex:
        if ex is None:
            done = (validate_flight(f, models, every=a.every, translational=not a.no_translational) for f in flights)
        else:
            n = len(flights)
            done = ex.map(_validate_file, [f.source for f in flights], [model_path] * n, [base_path] * n,
                          [a.every] * n, [not a.no_translational] * n)
        with worker_failures():
            for r in done:
                results.append(r)
                print(f"  {r.name}: {len(r.t0)} windows" + (f" (skipped: {r.skipped})" if r.skipped else ""),
                      file=stdout)
    summary = summarise(results, baseline_model="literature" if base_path else None)
    for entry in summary["flights"]:
        entry["training_flight"] = entry["name"] in training
    if a.estimation:
        from mjquad.verify.estimation_real import flight_estimations
        flight_estimations(summary["flights"], flights)
    summary["training_flights"] = sorted(training)
    summary["left_out_training_flights"] = left_out
    command = command_line("validate.py", argv)
    meta = {"model": shown(a.model), "model_sha256": sha256(model_path) or "", "baseline_model": shown(a.baseline_model),
            "every": a.every, "command": command, "power_constants": a.power_constants,
            "provenance": provenance(model=model_path, command=command)}
    summary["goals"] = report.goals(summary)
    summary["rejected_files"] = rejected
    summary["meta"] = {k: v for k, v in meta.items() if k != "provenance"} | {
        "baseline_model_sha256": sha256(base_path), "horizons_s": [0.1, 0.25, 0.5, 1.0],
        "flight_sha256": {f.source: sha256(f.source) for f in flights}, "wall_s": time.perf_counter() - t0}
    summary["provenance"] = meta["provenance"]
    replay_results, closed_results = _controller_checks(a, flights, model_path, base_path, summary, stdout)
    if own is not None:
        summary["own_controllers"] = _own_block(own, flights, model_path, closed_results, stdout,
                                                feedforward=a.setpoint_feedforward, start=a.closed_loop_start)
    text = report.markdown(summary, meta, figures=not a.no_figures)
    if a.controller_replay or a.closed_loop:
        from mjquad.sim2real.blocks import markdown
        text += "\n" + markdown(summary.get("controller_replay"), summary.get("closed_loop"))
    if own is not None:
        from mjquad.sim2real.comparison import markdown as own_markdown
        text += "\n" + own_markdown(summary["own_controllers"])
    with OutputSet() as outputs:
        outputs.folder(out)
        figs = out / "figures"
        if not a.no_figures:
            outputs.folder(figs)
            from mjquad.validation import figures
            if "horizons" in summary["pooled"]:
                chosen = figures.pick(results, 4)
                outputs.stage(figs / "error_growth.png",
                              lambda p: figures.error_growth(summary["pooled"]["horizons"], p))
                outputs.stage(figs / "overlay.png", lambda p: figures.overlay(chosen, p))
                outputs.stage(figs / "specific_force.png", lambda p: figures.specific_force(chosen[:3], p))
            _stage_controller_figures(outputs, figs, replay_results, closed_results)
        outputs.stage(out / "report.md", lambda p: Path(p).write_text(text))
        outputs.stage(out / "validation.json", lambda p: Path(p).write_text(json_text(summary)), index=True)
        raise_if_signalled()
        outputs.commit(remove=[figs / f for f in FIGURES])
    p = summary["pooled"]
    if "horizons" in p:
        h5, h25 = p["horizons"]["0.5"], p["horizons"]["0.25"]
        print(f"pooled over {p['flights']} flights, {p['windows']} windows: position RMSE at 0.5 s "
              f"{h5['position_rmse_m']:.4f} m (constant velocity {h5['baseline_constant_velocity']['position_rmse_m']:.4f}"
              f" m), attitude RMSE at 0.25 s {h25['attitude_rmse_rad']:.4f} rad (constant rate "
              f"{h25['baseline_constant_velocity']['attitude_rmse_rad']:.4f} rad), specific-force R^2 "
              f"{p['specific_force_r2']['imu']:.3f} (IMU) {p['specific_force_r2']['vicon']:.3f} (Vicon)", file=stdout)
    print(f"wrote {out}/validation.json, report.md{'' if a.no_figures else ', figures/'}", file=stdout)
    return 0


def _controller_checks(a, flights, model_path, base_path, summary, stdout):
    """--controller-replay and --closed-loop: their blocks in summary; (replay results, closed-loop results)."""
    replay, closed = [], []
    if a.controller_replay:
        from mjquad.sim2real.blocks import controller_replay_block
        block = controller_replay_block(flights, power=a.power_constants)
        replay = block.pop("results", [])
        summary["controller_replay"] = block
        o = block["outputs"]
        if o:
            print("  controller replay: corr median roll {:.3f} pitch {:.3f} thrust {:.3f} on {} flights".format(
                o["roll"]["corr_median"], o["pitch"]["corr_median"], o["thrust"]["corr_median"], o["roll"]["flights"]),
                file=stdout)
    if a.closed_loop:
        from mjquad.sim2real.blocks import closed_loop_block
        block, closed = closed_loop_block(flights, model_path, baseline=base_path, power=a.power_constants,
                                          feedforward=a.setpoint_feedforward, calibration=a.take_off_calibration,
                                          start=a.closed_loop_start)
        summary["closed_loop"] = block
        for key, row in block["types"].items():
            cal = row.get("model_calibrated")
            print(f"  closed loop {key}: ratio median {row['model']['ratio_median']}"
                  + (f" (take-off calibration: {cal['ratio_median']})" if cal else ""), file=stdout)
    return replay, closed


def _own_controllers(a) -> tuple[list[str], dict] | None:
    """--controllers and --gains, checked before any work: (names, {name: gains file}) or None."""
    from mjquad.errors import InputError
    if a.controllers is None:
        if a.gains:
            raise InputError("--gains is for the --controllers (with --closed-loop)")
        return None
    if not a.closed_loop:
        raise InputError("--controllers flies beside the firmware's closed loop: add --closed-loop")
    names = [n.strip() for n in a.controllers.split(",")]
    gains = {}
    for item in a.gains:
        name, eq, path = item.partition("=")
        if not eq or not name.strip() or not path:
            raise InputError(f"--gains must be NAME=FILE (e.g. backstepping=assets/gains/crazyflie21_ga.json), got {item!r}")
        if name.strip() in gains:
            raise InputError(f"--gains names {name.strip()!r} twice")
        gains[name.strip()] = str(check_input_file(path, f"--gains {name.strip()}", "a gains JSON file"))
    from mjquad.factory import known_controller
    from mjquad.sim2real.comparison import check_controllers
    names = check_controllers(names, gains)
    unknown = [n for n in names if not known_controller(n)]
    if unknown:
        from mjquad.factory import controller_names
        raise InputError(f"--controllers: unknown {', '.join(unknown)}; expected names of {controller_names()}")
    from mjquad.registry import load_object
    for name in names:
        if ":" in name:
            load_object(name)        # a module or attribute that is not there is bad input now, not never
    from mjquad.controllers.gains import load_gains_file
    from mjquad.factory import is_builtin
    for name, path in gains.items():
        if not is_builtin(name):
            raise InputError(f"--gains {name}: gains apply to the compiled built-in controllers; {name!r} brings its own")
        load_gains_file(path)        # a bad file is bad input now, not after the flights
    return names, gains


def _own_block(own, flights, model_path, closed_results, stdout, feedforward: bool = False,
               start: str = "replay") -> dict:
    """The own_controllers block, flown beside the closed loop's firmware results on --model."""
    from mjquad.sim2real.comparison import own_controllers_block
    names, gains = own
    block = own_controllers_block(flights, model_path, names, gains=gains, firmware=closed_results or None,
                                  feedforward=feedforward, start=start)
    block["gains_sha256"] = {n: sha256(p) for n, p in gains.items()}
    for key, row in block["types"].items():
        cells = ", ".join(f"{n} {_m(row['own'][n])}" for n in names)
        print(f"  own controllers {key}: real {_m({'rms_median_m': row['real_rms_median_m'], 'failed': 0})}, "
              f"firmware {_m(row['firmware_sim'])}, {cells}", file=stdout)
    return block


def _m(col) -> str:
    v = col["rms_median_m"]
    return ("-" if v is None else f"{v:.3f} m") + (f" ({col['failed']} failed)" if col.get("failed") else "")


def _stage_controller_figures(outputs, figs, replay, closed) -> None:
    from mjquad.sim2real.figures import closed_loop_figure, replay_figure
    if replay:
        outputs.stage(figs / "controller_replay.png", lambda p: replay_figure(replay[0], p))
    for i, r in enumerate([r for r in closed if r.status == "ok"][:3]):
        outputs.stage(figs / f"closed_loop_{i + 1}.png", lambda p, r=r: closed_loop_figure(r, p))


def _models(model_path, base_path) -> dict:
    """name -> Replayer: the model validated ("model") and the literature baseline ("literature") if any."""
    from mjquad.identification.replay import Replayer
    from mjquad.vehicle.params import load_model
    models = {"model": Replayer(load_model(model_path), source=str(model_path))}
    if base_path is not None:
        models["literature"] = Replayer(load_model(base_path), source=str(base_path))
    return models


def _validate_file(source: str, model_path, base_path, every: float, translational: bool):
    """One flight validated in a worker process (its file read there: a Flight does not pickle)."""
    from mjquad.flightdata import load_nanobench
    from mjquad.validation.run import validate_flight
    return validate_flight(load_nanobench(source), _models(model_path, base_path), every=every,
                           translational=translational)


def main(argv=None) -> int:
    """validate.py: exit 0 validated, 2 bad input, 3 outputs not written, 130/143 signals."""
    return run_command("validate.py", lambda: run(argv))
