"""mjquad's own controllers on the real flights' setpoint streams, beside the firmware's (validation.json's
``own_controllers`` block): each flight's logged setpoints flown closed loop (:func:`closed_loop`) by the
firmware controller the flight used and by each named controller (back-stepping with its gains, LQR,
SE(3), a user's ``module:Class``), on one model; per (firmware, trajectory type) the median tracking-error
RMS (position against the setpoint, m) of each, beside the firmware's simulated and the real flight's.

    block = own_controllers_block(flights, "assets/crazyflie21.xml", ["backstepping", "lqr", "se3"],
                                  gains={"backstepping": "assets/gains/crazyflie21_ga.json"})

A simulated flight that failed (crashed, diverged) is counted under ``failed`` and named under
``failed_flights``; its RMS (up to the failure) is kept per flight, left out of ``rms_median_m`` (over
the flights flown to the end) and counted in ``rms_median_all_m`` (over every flight, a failed one up to
its failure: the closed_loop block's rule). The real RMS is over every compared sample of the flight.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from mjquad.errors import InputError
from mjquad.sim2real.blocks import keys, trajectory_type
from mjquad.sim2real.closed_loop import FIRMWARE, ClosedLoopResult, GainsSource, closed_loop


def _num(x) -> float | None:
    return float(x) if x is not None and np.isfinite(x) else None


def _flown(r: ClosedLoopResult) -> dict:
    return {"status": r.status, "tracking_rms_sim_m": _num(r.tracking_rms_sim_m), "flown": r.flown_fraction}


def _column(entries: list[dict]) -> dict:
    """Median RMS over the flights flown to the end, the median over every flight (a failed one up to its
    failure), and the failed ones counted and named."""
    ok = [e["tracking_rms_sim_m"] for e in entries if e["status"] == "ok" and e["tracking_rms_sim_m"] is not None]
    every = [e["tracking_rms_sim_m"] for e in entries if e["tracking_rms_sim_m"] is not None]
    failed = [e["flight"] for e in entries if e["status"] != "ok"]
    return {"flights": len(entries), "flown_to_end": len(ok),
            "rms_median_m": _num(np.median(ok)) if ok else None,
            "rms_median_all_m": _num(np.median(every)) if every else None,
            "failed": len(failed), "failed_flights": failed}


def check_controllers(controllers: Sequence[str], gains: Mapping[str, GainsSource] | None) -> list[str]:
    """The controller names, checked: non-empty, no firmware controller (those fly as the flights did),
    no repeats, and gains only for named controllers. Raises InputError."""
    names = [str(c).strip() for c in controllers]
    if not names or any(not n for n in names):
        raise InputError(f"own controllers: give at least one controller name, got {list(controllers)!r}")
    firmware = [n for n in names if n in FIRMWARE]
    if firmware:
        raise InputError(f"own controllers: {', '.join(firmware)} already fly as the flights did (the firmware "
                         "column); name mjquad's controllers, e.g. backstepping,lqr,se3")
    if len(set(names)) != len(names):
        raise InputError(f"own controllers: a controller is named twice in {names}")
    stray = sorted(set(gains or {}) - set(names))
    if stray:
        raise InputError(f"own controllers: gains for {', '.join(stray)}, which is not among the controllers "
                         f"{', '.join(names)}")
    return names


def own_controllers_block(flights, model, controllers: Sequence[str], *,
                          gains: Mapping[str, GainsSource] | None = None,
                          firmware: list[ClosedLoopResult] | None = None, pre_roll: float = 3.0,
                          feedforward: bool | None = None, start: str = "replay") -> dict:
    """The block (module docstring). flights: Flights (those without a flying segment are listed, not
    flown); model: MJCF path; controllers: names for :func:`closed_loop`; gains: controller -> gains file
    or gains mapping; firmware: the flights' closed-loop results with their own firmware controller on
    ``model`` already flown (validate's closed_loop block), else they are flown here, given the setpoint
    stream's velocity and acceleration with ``feedforward`` (:func:`closed_loop`; mjquad's controllers get
    them always); every flight joined at t0 as ``start`` says (:func:`closed_loop`; give the firmware
    results' own). JSON-ready."""
    names = check_controllers(controllers, gains)
    gains = dict(gains or {})
    flyable = [f for f in flights if f.segments]
    block: dict = {"model": str(model), "pre_roll_s": pre_roll, "start": start, "controllers": names,
                   "firmware_setpoint_feedforward": bool(feedforward),
                   "gains": {n: (str(g) if not isinstance(g, Mapping) else "given") for n, g in gains.items()},
                   "no_flying_segment": [f.name for f in flights if not f.segments], "flights": {}, "types": {}}
    if not flyable:
        return block
    if firmware is None:
        firmware = closed_loop(flyable, model, pre_roll=pre_roll, feedforward=feedforward, start=start)
    if len(firmware) != len(flyable) or any(r.name != f.name for r, f in zip(firmware, flyable)):
        raise InputError("own controllers: the firmware results are not those of the flights given")
    own = {n: closed_loop(flyable, model, pre_roll=pre_roll, controller=n, gains=gains.get(n), start=start)
           for n in names}
    groups: dict[str, list[str]] = {}
    for i, (key, f, fw) in enumerate(zip(keys(flyable), flyable, firmware)):
        entry = {"trajectory_type": trajectory_type(f), "firmware": fw.controller,
                 "tracking_rms_real_m": _num(fw.tracking_rms_real_all_m), "firmware_sim": _flown(fw),
                 "own": {n: _flown(own[n][i]) for n in names}}
        block["flights"][key] = entry
        groups.setdefault(f"{fw.controller}:{entry['trajectory_type']}", []).append(key)
    for group, members in sorted(groups.items()):
        entries = [block["flights"][k] for k in members]
        real = [e["tracking_rms_real_m"] for e in entries if e["tracking_rms_real_m"] is not None]
        block["types"][group] = {
            "flights": len(entries), "real_rms_median_m": _num(np.median(real)) if real else None,
            "firmware_sim": _column([dict(e["firmware_sim"], flight=k) for k, e in zip(members, entries)]),
            "own": {n: _column([dict(e["own"][n], flight=k) for k, e in zip(members, entries)]) for n in names}}
    return block


def _cell(col: dict) -> str:
    """The median over the flights flown to the end; with failures, their count and the median over all."""
    m = "-" if col["rms_median_m"] is None else f"{col['rms_median_m']:.3f}"
    if not col["failed"]:
        return m
    a = "-" if col["rms_median_all_m"] is None else f"{col['rms_median_all_m']:.3f}"
    return f"{m} ({col['failed']} failed; all {a})"


def markdown(block: dict | None) -> str:
    """The report's section of the block (empty string without one)."""
    if block is None:
        return ""
    names = block["controllers"]
    out = ["## mjquad's controllers on the flights' setpoints (tracking-error RMS, m, median per type)", "",
           f"Model: `{block['model']}`. Each flight's logged setpoints flown in simulation by the firmware "
           "controller it used and by each controller below; median over the flights flown to the end, "
           "failed simulations counted, with the median over all flights (a failed one up to its failure).", "",
           "| firmware:trajectory | flights | real | firmware (sim) | " + " | ".join(names) + " |",
           "|---|---|---|---|" + "---|" * len(names)]
    for group, row in block["types"].items():
        real = "-" if row["real_rms_median_m"] is None else f"{row['real_rms_median_m']:.3f}"
        out.append(f"| {group} | {row['flights']} | {real} | {_cell(row['firmware_sim'])} | "
                   + " | ".join(_cell(row["own"][n]) for n in names) + " |")
    out.append("")
    return "\n".join(out)
