"""Identify a Crazyflie MJCF from real flights: python scripts/identify.py --flights PATH... --out FILE.xml.

Reads NanoBench flights (CSV or .csv.gz files, or folders of them), fits the thrust map (PWM and battery
voltage to thrust), motor lag, transport delay, per-motor gains, inertia and yaw-moment coefficient with
mujoco.sysid (mjquad.identification), starting from --model, and writes, as one output set, the identified
MJCF (FILE.xml) and FILE.json (every parameter with its 95 % confidence interval, the flights used, the
stages, provenance). Exit 0 identified, 2 bad input (a flight file, an option, no mujoco.sysid), 3 outputs
not written, 130/143 signals.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from mjquad.apps.cli import ArgumentParser, doc_part, path_arg, raise_if_signalled, run_command
from mjquad.identification import STAGES
from mjquad.io import OutputSet, check_input_file, check_writable_file, command_line, json_text, provenance

ROOT = Path(__file__).resolve().parents[2]
LITERATURE = ROOT / "assets" / "crazyflie21_literature.xml"


def shown(path) -> str:
    """A path as reports print it: relative to the clone for its own files (the shipped models), else as given."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(ROOT)) if p.is_absolute() else str(p)
    except ValueError:
        return str(p)


def parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="identify.py", description=doc_part(__doc__))
    p.add_argument("--flights", nargs="+", required=True, metavar="PATH",
                   help="NanoBench flights: .csv / .csv.gz files or folders of them (the training flights)")
    p.add_argument("--out", required=True, type=path_arg, metavar="FILE.xml", help="the identified MJCF")
    p.add_argument("--json", type=path_arg, metavar="FILE.json", help="parameters and intervals (default: "
                   "--out with .json)")
    p.add_argument("--model", type=path_arg, metavar="START.xml",
                   help="the starting MJCF (its thrust map, geometry and mass; default: the shipped "
                        "assets/crazyflie21_literature.xml)")
    p.add_argument("--max-iters", type=int, default=60, help="iterations per stage")
    p.add_argument("--window", type=float, default=0.5, help="open-loop window length of stage 2, s")
    p.add_argument("--stride", type=float, default=1.0, help="window spacing of stage 2, s")
    p.add_argument("--stages", nargs="+", default=list(STAGES), choices=STAGES, metavar="STAGE",
                   help="the stages run: thrust rotation (default: both, from a first guess of the thrust map), or "
                        "one of them alone from --model's values (an identified model: what the other stage "
                        "fitted is kept), e.g. thrust: the thrust map, motor lag and delay alone")
    p.add_argument("--thrust-knobs", nargs="+", metavar="KNOB",
                   help="the thrust stage's parameters (default: thrust_a thrust_b thrust_c thrust_gamma motor_tau "
                        "delay); the others keep --model's values")
    p.add_argument("--rotation-knobs", nargs="+", metavar="KNOB",
                   help="the rotation stage's parameters (default: gain_m2 gain_m3 gain_m4 Ixx Iyy yaw_coefficient)")
    p.add_argument("--vicon-weight", type=float, default=0.0,
                   help="weight of Vicon's specific force beside the IMU's in the thrust stage (default 0: the "
                        "IMU alone; its bias is fitted, so Vicon is what anchors the thrust's mean level)")
    p.add_argument("--skip-bad-files", action="store_true",
                   help="leave out flight files that cannot be read (listed in the JSON) instead of stopping")
    return p


def require_sysid():
    """mujoco.sysid, or InputError saying how to install it (the mujoco[sysid] extra)."""
    import mujoco

    from mjquad.errors import InputError
    try:
        from mujoco import sysid
    except ImportError:
        sysid = None
    if sysid is None or not hasattr(sysid, "optimize"):
        raise InputError(f"mujoco.sysid is not usable here (MuJoCo {mujoco.__version__}): install the extra, "
                         f"pip install 'mujoco[sysid]=={mujoco.__version__}' (make venv does)")
    return sysid


def load_flights(paths, *, skip_bad: bool, what: str = "--flights"):
    """(flights, rejected [{file, reason}]) from files and folders; FlightDataError stops unless skip_bad."""
    from mjquad.flightdata import FlightDataError, find_flights, load_nanobench
    flights, rejected = [], []
    for f in find_flights(paths, what=what):
        try:
            flights.append(load_nanobench(f))
        except FlightDataError as exc:
            if not skip_bad:
                raise
            rejected.append({"file": str(f), "reason": str(exc)})
    return flights, rejected


def run(argv=None, *, stdout=None) -> int:
    stdout = stdout or sys.stdout
    a = parser().parse_args(argv)
    from mjquad.errors import InputError
    if a.max_iters < 1:
        raise InputError(f"--max-iters must be >= 1, got {a.max_iters}")
    out = check_writable_file(a.out, "--out", suffix=".xml")
    js = check_writable_file(a.json or out.with_suffix(".json"), "--json", suffix=".json")
    a.model = a.model or str(LITERATURE)
    start = check_input_file(a.model, "--model", "an MJCF .xml file")
    require_sysid()
    import mujoco

    from mjquad import __version__
    from mjquad.identification.identify import FORCE_KNOBS, WINDOW_KNOBS, Config, identify
    from mjquad.identification.mjcf import json_record, mjcf_text, training_flights
    from mjquad.vehicle.params import load_model
    load_model(start)                         # a clear ModelError for an invalid file
    # refitting the thrust alone keeps what the starting model was identified from: its flights stay training ones
    inherited = (training_flights(Path(start).read_text()) or ()) if len(set(a.stages)) < len(STAGES) else ()
    config = Config(max_iters=a.max_iters, window=a.window, stride=a.stride, vicon_weight=a.vicon_weight,
                    stages=tuple(s for s in STAGES if s in a.stages),
                    force_knobs=tuple(a.thrust_knobs or FORCE_KNOBS), window_knobs=tuple(a.rotation_knobs or WINDOW_KNOBS))
    flights, rejected = load_flights(a.flights, skip_bad=a.skip_bad_files)
    if not any(f.segments for f in flights):
        raise InputError("none of the --flights has a flying segment (motors on, clear of the ground)")
    print(f"identifying from {len(flights)} flights ({sum(1 for f in flights if f.segments)} with flying "
          f"segments) starting from {start}", file=stdout)
    t0 = time.perf_counter()
    ident = identify(mujoco.MjSpec.from_file(str(start)), flights, config)
    wall = time.perf_counter() - t0
    command = command_line("identify.py", argv)
    text = mjcf_text(ident, name=out.stem.replace("_", "-"), version=__version__, command=command,
                     start=shown(a.model), inherited=inherited)
    prov = provenance(model=start, command=command)
    record = json_record(ident, model_path=str(out), start=shown(a.model), provenance=prov, inherited=inherited)
    record["rejected_files"] = rejected
    record["wall_s"] = wall
    mujoco.MjModel.from_xml_string(text)      # the file written compiles
    with OutputSet() as outputs:
        for folder in {out.parent, js.parent}:        # made by the set (removed again if it is not committed)
            outputs.folder(folder)
        outputs.stage(out, lambda p: Path(p).write_text(text))
        outputs.stage(js, lambda p: Path(p).write_text(json_text(record, allow_nan=False)), index=True)
        raise_if_signalled()
        outputs.commit()
    for st in ident.stages:
        print(f"  {st.name}: cost {st.cost_start:.4g} -> {st.cost_end:.4g} in {st.iterations} iterations", file=stdout)
    for e in ident.estimates:
        spread = "(kept)" if e.stage == "kept" else f"+- {e.ci95:.3g}"
        print(f"  {e.name:16s} {e.value:.5g} {spread} {e.unit}", file=stdout)
    print(f"wrote {out} and {js} in {wall:.0f} s", file=stdout)
    return 0


def main(argv=None) -> int:
    """identify.py: exit 0 identified, 2 bad input, 3 outputs not written, 130/143 signals."""
    return run_command("identify.py", lambda: run(argv))
