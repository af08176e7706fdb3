"""The flight command (scripts/fly.py): parse -> validate -> build -> simulate -> write outputs.

Everything here is importable and tested; the script only calls :func:`main`. Bad input raises InputError
before anything is written (exit 2); a failed flight still writes its summary and log (exit 1).

**The outputs are one set.** summary.json, flight.npz, tracking.png and the video are staged beside their
targets and put in place together at the end (mjquad.io.OutputSet); summary.json goes in last and lists
the set under "outputs". Interrupted (SIGINT 130, SIGTERM 143) or failing before that, the run leaves
nothing behind and the earlier run's files are untouched. A video that cannot be rendered (no OpenGL, the
encoder failing) does not cost the flight: the set is written without it, summary.json says why under
"outputs", an earlier flight.mp4 in --out is removed, and the exit code is 3. A flight.mp4 in --out from
an earlier run is also removed when the video goes elsewhere (--video) or is skipped (--no-video).
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mjquad import __version__
from mjquad.apps import sensing_options
from mjquad.apps.cli import ArgumentParser, path_arg, raise_if_signalled, run_command
from mjquad.apps.sensing_options import SensingOptions
from mjquad.controllers import CONTROLLERS
from mjquad.controllers.base import CompiledController
from mjquad.controllers.contract import Controller
from mjquad.controllers.gains import (
    DEFAULT_POSITION,
    iofl_from_backstepping,
)
from mjquad.errors import InputError, check_seed
from mjquad.factory import (
    PlantSpec,
    controller_names,
    default_control_rate,
    is_builtin,
    known_controller,
    make_controller,
    make_plant,
)
from mjquad.io import OutputError, OutputSet, check_writable_folder, command_line, json_text, provenance
from mjquad.plant import MujocoPlant
from mjquad.plant import conditions as flight_conditions
from mjquad.plant.conditions import FlightConditions
from mjquad.plant.perturbations import Disturbance, Perturber
from mjquad.references import DEFAULT_SCENARIO, Scenario, get_scenario, scenario_names
from mjquad.sim import FlightLog, simulate
from mjquad.tuning.tuners import TUNERS, tuned_gains
from mjquad.vehicle import state as S
from mjquad.vehicle.snapshot import ModelRecord
from mjquad.viz.options import check_frame

if TYPE_CHECKING:
    from mjquad.sim.sensing import Sensing
    from mjquad.study.rerun import StoredFlight

MAX_DURATION = 3600.0


@dataclasses.dataclass(frozen=True)
class FlightConfig:
    controller: str = "backstepping"
    tuner: str = "fixed"
    gains: str | None = None
    scenario: str = DEFAULT_SCENARIO
    duration: float | None = None
    model: str | None = None
    ideal: bool = False
    control_rate: float | None = None
    seed: int = 0
    out: str = "runs/latest"
    video: str | None = None
    no_video: bool = False
    width: int = 640
    height: int = 480
    fps: int = 30
    conditions: FlightConditions = FlightConditions()   # perturbations and disturbances (--mass-scale, ...)
    sensing: SensingOptions = SensingOptions()          # --sensors, --estimator
    from_results: str | None = None     # a compare.py results.json: fly one stored Monte-Carlo flight of it
    cell: str | None = None             # ... of this cell (set/condition/tuner)
    run: int | None = None              # ... and run
    argv: tuple = ()          # the command line's arguments (recorded in the summary's provenance)


def parser() -> argparse.ArgumentParser:
    p = ArgumentParser(
        prog="fly.py", description="Fly the quadcopter in MuJoCo and write summary.json, flight.npz, "
        "tracking.png and flight.mp4 to --out.")
    p.add_argument("--controller", default="backstepping", help=f"one of {controller_names().replace(', or module:Class', '')}, or "
                   "module:Class of your own controller (built as Class(params), see docs/guide/controllers.md)")
    p.add_argument("--tuner", default="fixed", help="fixed (hand-tuned), ga (assets/gains/ga.json) or "
                   "fuzzy (Table 2 scheduler on the GA gains; what make fly uses)")
    p.add_argument("--gains", help="gains JSON {\"k\": [k1..k8]} (overrides the tuner's base gains); a file "
                   "with \"integral_gains\" (ki of phi, theta, psi, z, x, y; e.g. assets/gains/ibs_robust.json) "
                   "is for --controller integral-backstepping")
    p.add_argument("--scenario", help=f"one of {', '.join(scenario_names())} (default {DEFAULT_SCENARIO}; with "
                   "--from-results: the flight of the stored run)")
    p.add_argument("--duration", type=float, help="seconds of flight (default: the scenario's)")
    p.add_argument("--model", help="MJCF vehicle file (default assets/quadrotor.xml)")
    p.add_argument("--ideal", action="store_true", help="the paper's plant: no motor lag, control at every "
                   "physics step")
    p.add_argument("--control-rate", type=float, help="control rate, Hz (default 500; with --ideal only the "
                   "physics rate, its default); must divide the physics rate")
    p.add_seed(0, "seed of every random draw, recorded in the summary (the built-in scenarios draw nothing: "
               "same command, same flight)")
    p.add_argument("--out", type=path_arg, default="runs/latest", help="output folder (default runs/latest)")
    v = p.add_mutually_exclusive_group()
    v.add_argument("--video", type=path_arg, help="MP4 path (default OUT/flight.mp4)")
    v.add_argument("--no-video", action="store_true", help="skip the video")
    p.add_argument("--width", type=int, default=640, help="video width, px")
    p.add_argument("--height", type=int, default=480, help="video height, px")
    p.add_argument("--fps", type=int, default=30, help="video frames per second")
    flight_conditions.add_arguments(p)
    sensing_options.add_arguments(p)
    r = p.add_argument_group("a stored run of compare.py's robustness Monte-Carlo (mjquad/study/rerun.py)")
    r.add_argument("--from-results", type=path_arg, metavar="RESULTS.json", help="fly one stored flight of "
                   "this results.json as the study flew it (its plant, controller, gains, horizon and the run's "
                   "draw: perturbation, noise, gusts, delay, seed) and compare its score with the stored one; "
                   "with --cell and --run (and --scenario for a run of the step set)")
    r.add_argument("--cell", metavar="SET/CONDITION/TUNER", help="e.g. steps/combined/ga or helix/gusts/lqr")
    r.add_argument("--run", type=int, metavar="K", help="the run's index in the cell, from 0")
    return p


#: Options a stored run fixes (--from-results): (option, FlightConfig field).
STORED_FIXES = (("--controller", "controller"), ("--tuner", "tuner"), ("--gains", "gains"),
                ("--duration", "duration"), ("--model", "model"), ("--ideal", "ideal"),
                ("--control-rate", "control_rate"), ("--seed", "seed"))


def config_from_args(argv=None) -> FlightConfig:
    import sys as _sys
    args = list(_sys.argv[1:] if argv is None else argv)
    ns = parser().parse_args(args)
    if ns.scenario is None and ns.from_results is None:
        ns.scenario = DEFAULT_SCENARIO
    return FlightConfig(**{f.name: getattr(ns, f.name) for f in dataclasses.fields(FlightConfig)
                           if f.name not in ("argv", "conditions", "sensing")},
                        conditions=flight_conditions.from_args(ns), sensing=sensing_options.from_args(ns),
                        argv=tuple(args))


@dataclasses.dataclass
class Built:
    plant: MujocoPlant
    controller: Controller
    scenario: Scenario
    duration: float
    control_rate: float
    gains_source: str
    base_gains: list
    gains_file: str | None = None
    disturbance: Disturbance | None = None
    model_record: ModelRecord | None = None     # the MJCF as flight.npz records it (render.py draws it)
    stored: StoredFlight | None = None          # --from-results: the stored flight flown again
    sensing: Sensing | None = None              # the flight's sensing and estimator, or None


def build_stored(cfg: FlightConfig, results: str) -> Built:
    """--from-results (results: its path): the stored flight's plant, controller, scenario and draw
    (mjquad.study.rerun). Options the stored run fixes are refused (InputError)."""
    from mjquad.study import rerun
    fixed = [opt for opt, f in STORED_FIXES if getattr(cfg, f) != getattr(FlightConfig, f)]
    if not cfg.conditions.nominal:
        fixed.append("the perturbation options")
    if cfg.sensing.active:
        fixed.append("--sensors/--estimator")
    if fixed:
        raise InputError(f"--from-results flies the stored run as the study flew it: drop {', '.join(fixed)}")
    if cfg.cell is None or cfg.run is None:
        raise InputError("--from-results needs --cell SET/CONDITION/TUNER and --run K")
    check_writable_folder(cfg.out, "--out")
    check_frame(cfg.width, cfg.height, cfg.fps)
    if not cfg.no_video:
        _check_video(cfg)
    sf = rerun.stored_flight(rerun.load_results(results), cfg.cell, cfg.run, cfg.scenario)
    plant, rate = sf.plant()
    Perturber(plant).apply([sf.perturbation])
    controller = sf.controller(plant.params)
    gains = getattr(controller, "gains", None)
    return Built(plant, controller, get_scenario(sf.scenario), sf.duration, float(rate),
                 f"run {sf.run} of {sf.cell} in {results}", [] if gains is None else np.asarray(gains).tolist(),
                 None, sf.disturbance, ModelRecord.of(plant.model_path), sf, sensing=sf.sensing())


def _check_video(cfg: FlightConfig) -> None:
    from mjquad.viz.render import check_options, check_output
    check_options(cfg.width, cfg.height, cfg.fps, "fast", "follow")
    if cfg.video is not None:
        check_writable_folder(Path(cfg.video).parent, "--video", target=cfg.video)
    try:
        check_output(cfg.video or Path(cfg.out) / "flight.mp4", missing_dir_ok=True)
    except InputError as exc:
        raise InputError(f"--video: {exc}") from None


def build(cfg: FlightConfig) -> Built:
    """Validate the configuration and build plant, controller and scenario. Raises InputError."""
    if cfg.from_results is not None:
        return build_stored(cfg, cfg.from_results)
    if cfg.cell is not None or cfg.run is not None:
        raise InputError("--cell and --run name a stored run: they need --from-results RESULTS.json")
    if not known_controller(cfg.controller):
        raise InputError(f"unknown controller '{cfg.controller}'; expected one of {controller_names()}")
    TUNERS.get(cfg.tuner)          # InputError naming the registered tuners
    scenario = get_scenario(cfg.scenario)
    if cfg.duration is not None and (not math.isfinite(cfg.duration) or cfg.duration <= 0):
        raise InputError(f"--duration must be a positive number of seconds, got {cfg.duration}")
    if cfg.duration is not None and cfg.duration > MAX_DURATION:
        raise InputError(f"--duration must be at most {MAX_DURATION:g} s (the log is kept in memory), "
                         f"got {cfg.duration:g}")
    check_seed(cfg.seed, "--seed")
    check_writable_folder(cfg.out, "--out")
    check_frame(cfg.width, cfg.height, cfg.fps)      # with --no-video too: a bad value is bad input
    if not cfg.no_video:
        _check_video(cfg)
    builtin = is_builtin(cfg.controller)
    if cfg.controller == "iofl" and cfg.tuner == "fuzzy":
        raise InputError("the fuzzy tuner schedules back-stepping gain pairs (MODEL_AND_CONTROL.md §7); use "
                         "--controller backstepping (IOFL with the mapped gains is the same controller)")
    if not builtin and (cfg.tuner != "fixed" or cfg.gains is not None):
        raise InputError(f"--tuner and --gains apply to the compiled built-in controllers "
                         f"({', '.join(n for n in CONTROLLERS if is_builtin(n))}); "
                         f"'{cfg.controller}' brings its own gains")
    cfg.sensing.check(cfg.conditions)
    spec = PlantSpec("mujoco", model=cfg.model, ideal=cfg.ideal)
    plant = make_plant(spec, sensors=cfg.sensing.sensor_model())
    assert isinstance(plant, MujocoPlant)          # the spec's kind is "mujoco"
    params = plant.params
    record = ModelRecord.of(plant.model_path)     # now: the file may change or move while the vehicle flies
    rate = default_control_rate(plant, cfg.ideal, cfg.control_rate)
    if cfg.ideal and abs(rate * plant.timestep - 1.0) > 1e-9:
        raise InputError(f"--ideal is the paper's plant, controlled at every physics step "
                         f"({1.0 / plant.timestep:g} Hz for this model), got --control-rate {rate:g}; drop "
                         "--control-rate, or drop --ideal")
    # the vehicle as it really is; the controller keeps the nominal params (what it was designed with)
    duration = float(cfg.duration if cfg.duration is not None else scenario.duration)
    cfg.conditions.check_flight(rate, duration, "the flight (--duration)")
    Perturber(plant).apply([cfg.conditions.perturbation(params, ideal=cfg.ideal)])
    disturbance = cfg.conditions.disturbance(rate, cfg.seed)
    sensing = cfg.sensing.sensing(plant, cfg.seed)
    if not builtin:
        controller = make_controller(cfg.controller, params)
        return Built(plant, controller, scenario, duration, float(rate),
                     "the controller's own", [], None, disturbance, record, sensing=sensing)
    tuning = tuned_gains(cfg.tuner, cfg.gains)
    k, c, scheduler, gains_file = tuning.k, tuning.c, tuning.scheduler, tuning.gains_file
    pos = np.array(DEFAULT_POSITION) if tuning.position is None else tuning.position
    if cfg.controller == "iofl" and scheduler is not None:
        raise InputError(f"the {cfg.tuner} tuner schedules back-stepping gain pairs (MODEL_AND_CONTROL.md §7); "
                         "use --controller backstepping (IOFL with the mapped gains is the same controller)")
    if cfg.controller == "iofl" and c is not None:
        controller = make_controller("iofl", params, gains=c, position_gains=iofl_from_backstepping(pos))
    elif cfg.controller == "iofl":
        controller = (make_controller("iofl", params, position_gains=pos, mapped=True) if gains_file is None
                      else make_controller("iofl", params, gains=k, position_gains=pos, mapped=True))
    else:
        if tuning.integral is not None and cfg.controller != "integral-backstepping":
            raise InputError(f"gains file '{cfg.gains}' has \"integral_gains\" (integral back-stepping's): fly "
                             f"it with --controller integral-backstepping, or use a file without them to fly "
                             f"its k1..k8 with {cfg.controller}")
        # a gains file of integral back-stepping (tune.py --controller integral-backstepping) has its ki too
        extra: dict[str, Any] = ({"integral_gains": tuning.integral}
                                 if cfg.controller == "integral-backstepping" and tuning.integral is not None
                                 else {})
        controller = make_controller(cfg.controller, params, gains=k, position_gains=pos, scheduler=scheduler,
                                     **extra)
    assert isinstance(controller, CompiledController)     # is_builtin: a compiled built-in
    return Built(plant, controller, scenario, duration, float(rate), tuning.source,
                 np.asarray(controller.gains).tolist(), gains_file, disturbance, record, sensing=sensing)


def summarize(cfg: FlightConfig, b: Built, log: FlightLog) -> dict:
    from mjquad.sim.metrics import effort_unit, estimation_metrics, flight_metrics
    m = flight_metrics(log)
    conf = dataclasses.asdict(cfg)
    conf["conditions"] = cfg.conditions.describe()
    conf["sensing"] = {**cfg.sensing.describe(), "sensor_model": (None if b.plant.sensors is None
                                                                   else b.plant.sensors.describe())}
    conf["conditions"]["delay_steps"] = 0 if b.disturbance is None else b.disturbance.delay_steps
    position_gains = getattr(b.controller, "position_gains", None)     # a user's controller may have none
    conf.update(model=str(b.plant.model_path), control_rate_hz=b.control_rate, physics_dt_s=b.plant.timestep,
                base_gains=b.base_gains, gains_source=b.gains_source,
                position_gains=(None if position_gains is None else np.asarray(position_gains).tolist()),
                integral_gains=(np.asarray(b.controller.integral_gains, dtype=float).tolist()
                                if cfg.controller == "integral-backstepping"
                                and isinstance(b.controller, CompiledController) else None),
                params=dataclasses.asdict(b.plant.params), version=__version__)
    summary_prov = provenance(model=b.plant.model_path, gains=b.gains_file, seed=cfg.seed,
                              command=command_line("fly.py", list(cfg.argv)))
    if not b.scenario.position_loop:   # x and y are not controlled in the attitude/altitude steps
        for ch in ("x", "y"):
            m["metrics"][ch] = {k: None for k in m["metrics"][ch]}
        m["position_rms_m"] = None
        conf["uncontrolled"] = ["x", "y"]
    if not is_builtin(cfg.controller):
        conf["tuner"] = None
    if b.stored is not None:            # the study's controller and tuner of the stored cell
        conf.update(controller=b.stored.method, tuner=b.stored.tuner, scenario=b.stored.scenario,
                    duration=b.duration)
    every = int(log.meta.get("log_every", 1))
    conf.update(log_every=every, log_rate_hz=b.control_rate / every, log_rows=int(len(log.time)))
    missing = [c for i, c in enumerate(S.CHANNEL_NAMES) if not np.isfinite(log.reference[:, i, 0]).any()]
    if missing:   # e.g. a user controller that reports no attitude_ref while its position loop flies
        conf["reference_not_reported"] = missing
    return {"status": log.status, "reason": log.reason, "duration_s": log.duration,
            "wall_time_s": log.wall_time_s, "fluid_forces": _fluid(b.plant),
            "realtime_factor": log.duration / log.wall_time_s if log.wall_time_s > 0 else None,
            "config": conf, "provenance": summary_prov, "path": log.meta.get("path"),
            "path_reason": log.meta.get("path_reason"), **m, "estimation": estimation_metrics(log),
            "units": {"ise": "u^2 s", "iae": "u s", "itae": "u s^2", "rms": "u", "max_abs": "u",
                      "overshoot": "fraction of the step", "rise_time_s": "s", "settling_time_s": "s",
                      "u": "rad for phi, theta, psi; m for z, x, y", "effort": effort_unit(log),
                      "position_rms_m": "m", "saturation_fraction": "1"}}


def _fluid(plant) -> dict | None:
    """The fluid forces MuJoCo applies to the vehicle (mjquad.vehicle.fluid), with the note that the controllers
    neglect them; None when the model has none."""
    from mjquad.vehicle.fluid import fluid_forces
    from mjquad.vehicle.params import find_vehicle
    fluid = fluid_forces(plant.model, find_vehicle(plant.model).body)
    if fluid is None:
        return None
    p = plant.params
    info = fluid.as_dict(p.mass * p.g)
    info["note"] = f"the model applies {info['text']}; the controllers neglect them"
    return info


def realtime_text(factor: float | None) -> str:
    """The real-time factor (simulated s per wall s) as printed: "64x real time", "0.31x real time" below 10
    (two significant digits, never "0x"), "- x real time" when unknown."""
    if factor is None:
        return "- x real time"
    return f"{factor:.0f}x real time" if factor >= 10 else f"{factor:.2g}x real time"


def table(summary: dict) -> str:
    """A short human table of the summary."""
    lines = [f"status: {summary['status']}" + (f" ({summary['reason']})" if summary["reason"] else ""),
             f"{'channel':12s} {'ISE (u²s)':>10s} {'IAE (u s)':>10s} {'max|e| (u)':>10s} {'RMS (u)':>10s} "
             f"{'settle (s)':>10s}   u = the channel's unit"]
    units = {"phi": "rad", "theta": "rad", "psi": "rad", "z": "m", "x": "m", "y": "m"}
    def f(v, fmt="10.4g"):
        return f"{'-':>10s}" if v is None else format(v, fmt)
    for ch, m in summary["metrics"].items():
        lines.append(f"{ch + ' (' + units[ch] + ')':12s} {f(m['ise'])} {f(m['iae'])} {f(m['max_abs'])} "
                     f"{f(m['rms'])} {f(m.get('settling_time_s'), '10.3f')}")
    sat = summary["saturation_fraction"]
    rms = summary["position_rms_m"]
    lines.append(f"position RMS {'- (x, y not controlled)' if rms is None else f'{rms:.4f} m'} · saturated "
                 f"{f(None if sat is None else 100 * sat, '.1f').strip()} % of control steps · flight "
                 f"{summary['duration_s']:.2f} s in {summary['wall_time_s']:.3f} s wall "
                 f"({realtime_text(summary['realtime_factor'])})")
    est = summary.get("estimation")
    if est and est.get("rows"):
        sensing = summary["config"]["sensing"]
        nees = est["nees"]
        lines.append(f"estimation ({sensing['estimator']} on {sensing['sensors']} sensors): roll/pitch RMSE "
                     f"{est['roll_pitch_rmse_rad']:.3g} rad · yaw {est['yaw_rmse_rad']:.3g} rad · position "
                     f"{est['position_rmse_m']:.3g} m · velocity {est['velocity_rmse_m_s']:.3g} m/s"
                     + ("" if nees is None else f" · NEES mean {nees['mean']:.3g} (9 dof)"))
    return "\n".join(lines)


def stage_outputs(outputs: OutputSet, out: Path, summary: dict, log: FlightLog, *, omega_max: float,
                  title: str, model: ModelRecord | None = None) -> None:
    """Stage flight.npz (with the model record, when given) and tracking.png in out (summary.json comes
    last, see run)."""
    from mjquad.viz import plots
    # typed dict[str, Any]: savez_compressed takes the arrays as keywords beside its own allow_pickle
    record: dict[str, Any] = {} if model is None else model.to_arrays()

    def save_npz(p):
        with open(p, "wb") as f:
            arrays: dict[str, Any] = log.to_arrays()
            np.savez_compressed(f, **arrays, **record)
    outputs.stage(out / "flight.npz", save_npz)
    outputs.stage(out / "tracking.png",
                  lambda p: plots.save(plots.tracking_figure(log, title=title, omega_max=omega_max), p))


def _stage_video(outputs: OutputSet, video: Path, log: FlightLog, cfg: FlightConfig, title: str) -> dict:
    """Render the video into the set; {"video": path, "frames", ...} or {"video": None, "video_error"}."""
    from mjquad.viz.render import RenderError, render_flight
    info = {}

    def render(tmp):
        info.update(render_flight(log, tmp, model_path=cfg.model, width=cfg.width, height=cfg.height,
                                  fps=cfg.fps, label=title))
    try:
        outputs.folder(video.parent)
        outputs.stage(video, render)
    except (RenderError, OutputError) as exc:
        return {"video": None, "video_error": str(exc)}
    return {"video": str(video), "frames": info["frames"], "seconds": info["seconds"], "bytes": info["bytes"],
            "video_note": info.get("note") or None}


def _stored_report(cfg: FlightConfig, b: Built, log: FlightLog, stdout) -> dict:
    """summary.json's "from_results" (the stored flight and its comparison), and its line on stdout."""
    from mjquad.io import sha256
    sf = b.stored
    assert sf is not None       # run calls this for a stored flight only
    cmp = sf.compare(log, b.plant.params.hover_speed, b.plant.timestep)
    env = "; ".join(cmp["environment"])
    if cmp["same"]:
        verdict = "the same bit for bit"
    elif cmp["agrees"]:
        verdict = f"within the bound {cmp['bound']:.3g} of another environment ({env}), not bit for bit"
    else:
        verdict = "DIFFERENT" + (f" (bound {cmp['bound']:.3g}; environment {env})" if env else "")
    print(f"stored run {sf.run} of {sf.cell}, flight {sf.scenario}: stored flight score "
          f"{cmp['stored']['flight_score']!r}, re-flown {cmp['reflown']['flight_score']!r}: "
          f"{verdict} (run score {cmp['stored']['run_score']!r}, success {cmp['stored']['run_success']})",
          file=stdout)
    return {"file": str(cfg.from_results), "sha256": sha256(cfg.from_results), "cell": sf.cell, "run": sf.run,
            "scenario": sf.scenario, "flight": sf.flight, "draw": sf.draw, **cmp}


def run(cfg: FlightConfig, *, stdout=None) -> int:
    stdout = stdout or sys.stdout
    b = build(cfg)
    out = Path(cfg.out)
    video = None if cfg.no_video else Path(cfg.video) if cfg.video else out / "flight.mp4"
    t0 = time.perf_counter()
    log = simulate(b.plant, b.controller, b.scenario, duration=b.duration, control_rate=b.control_rate,
                   disturbance=b.disturbance, sensing=b.sensing)
    tuner = cfg.tuner if is_builtin(cfg.controller) else None      # a user's controller brings its own gains
    title = (f"{cfg.controller} · {tuner + ' gains · ' if tuner else ''}{cfg.scenario}"
             + (" · ideal plant" if cfg.ideal else "") + ("" if cfg.conditions.nominal else " · perturbed"))
    controller, scenario = cfg.controller, cfg.scenario
    if b.stored is not None:
        sf = b.stored
        controller, tuner, scenario = sf.method, sf.tuner, sf.scenario
        title = f"{sf.tuner} · {sf.cell} run {sf.run} · {sf.scenario}"
    log.meta.update(controller=controller, tuner=tuner or "", scenario=scenario, label=title,
                    base_gains=b.base_gains, position_loop=bool(b.scenario.position_loop))
    summary = summarize(cfg, b, log)
    if b.stored is not None:
        summary["from_results"] = _stored_report(cfg, b, log, stdout)
    print(table(summary), file=stdout)
    if summary["fluid_forces"] is not None:
        print(f"note: {summary['fluid_forces']['note']}", file=stdout)
    with OutputSet() as outputs:        # nothing of this run stays behind unless commit() is reached
        outputs.folder(out)
        stage_outputs(outputs, out, summary, log, omega_max=b.plant.params.omega_max, title=title,
                      model=b.model_record)
        shot = {"video": None, "video_skipped": "--no-video"} if video is None else _stage_video(
            outputs, video, log, cfg, title)
        summary["outputs"] = {"summary": "summary.json", "log": "flight.npz", "plot": "tracking.png", **shot}
        outputs.stage(out / "summary.json", lambda p: Path(p).write_text(json_text(summary)),
                      index=True)
        raise_if_signalled()     # a signal a library swallowed: no commit
        outputs.commit(remove=[out / "flight.mp4"])    # an earlier run's video, when this set has none there
    if shot.get("video"):
        print(f"video: {video} ({shot['frames']} frames, {shot['seconds']:.1f} s, "
              f"{shot['bytes'] / 1e6:.2f} MB)", file=stdout)
        if shot.get("video_note"):             # a failed flight's log ends early: say how much was rendered
            print(f"video: note: {shot['video_note']}", file=stdout)
    print(f"wrote {out}/summary.json, flight.npz, tracking.png in {time.perf_counter() - t0:.1f} s", file=stdout)
    if shot.get("video_error"):
        raise OutputError(f"the video was not written ({shot['video_error']}); summary.json, flight.npz and "
                          f"tracking.png in {out} are this flight's (status {log.status}); rerun with "
                          "--no-video or fix the OpenGL setup (MUJOCO_GL=egl)")
    if not log.ok:       # the summary says it on stdout; the contract's one line goes to stderr
        print(f"fly.py: the flight {log.status}: {log.reason}; outputs in {out}", file=sys.stderr)
        return 1
    return 0


def main(argv=None) -> int:
    """fly.py: exit 0 flown, 1 the flight failed, 2 bad input, 3 outputs not (all) written, 130/143 signals."""
    return run_command("fly.py", lambda: run(config_from_args(argv)))
