"""The JSON blocks of the firmware controllers' checks (``validation.json``'s ``controller_replay`` and
``closed_loop``): per flight and summarised per output or per trajectory type, with the goals.

    replay = controller_replay_block(flights)                   # cf-pid replay of the PID flights
    block, results = closed_loop_block(flights, model, baseline="assets/crazyflie21_literature.xml")
"""
from __future__ import annotations

import numpy as np

#: the replay goal: correlation at least this on these outputs
REPLAY_GOAL = (0.9, ("roll", "pitch", "thrust"))
#: the closed-loop goal: sim / real tracking-RMS ratio within this band per trajectory type
RATIO_BAND = (0.75, 1.33)
#: s between the re-seedings of the thrust integral in the replay reported beside the full-flight one
RESEED_EVERY = 5.0


def trajectory_type(flight) -> str:
    """The flight's trajectory type (:attr:`mjquad.flightdata.Flight.trajectory_type`), else its name."""
    return flight.trajectory_type or flight.name


def keys(flights) -> list[str]:
    """One JSON key per flight: its name, with its folder in brackets where two flights share a name (the
    data set's flights/ and flights_mellinger/ both hold a B9_trefoil_slow_rep2)."""
    from collections import Counter
    from pathlib import Path
    count = Counter(f.name for f in flights)
    return [f.name if count[f.name] == 1 else f"{f.name} ({Path(f.source).parent.name})" for f in flights]


def _num(x) -> float | None:
    return float(x) if x is not None and np.isfinite(x) else None


def _corr_summary(results, output: str, goal: float) -> dict:
    c = np.array([r.metrics[output]["corr"] for r in results], dtype=float)
    c = c[np.isfinite(c)]
    return {"flights": int(c.size), "corr_median": _num(np.median(c)) if c.size else None,
            "corr_min": _num(c.min()) if c.size else None, "flights_corr_at_least_goal": int(np.sum(c >= goal))}


def controller_replay_block(flights, *, power: str = "from-log", reseed_every: float | None = RESEED_EVERY) -> dict:
    """cf-pid replayed on each flight flown by the PID (others listed under ``not_pid``): per flight the
    metrics of every output, per output the median and minimum correlation and how many flights meet the
    goal; under ``power_path`` per flight the power path's check on its logs
    (:mod:`mjquad.sim2real.power_path`: compared rows, the THRUST_MAX the log implies, the median
    recovered-thrust and PWM ratios) beside the THRUST_MAX of the release's constants, and the constants
    the replay used (``power``: "from-log" or "release", :func:`~mjquad.sim2real.power_path.power_constants`).
    Under ``thrust_reseeded`` (unless reseed_every is None) the thrust command of a second replay whose
    thrust integral is re-seeded from the log every ``reseed_every`` s (``replay_pid(reseed_every=)``): a
    measurement beside the replay, not the replay."""
    from mjquad.controllers.crazyflie.params import PowerParams
    from mjquad.controllers.crazyflie.replay import OUTPUTS, replay_pid
    from mjquad.sim2real.power_path import power_constants, power_path
    pid = [f for f in flights if f.controller == "pid" and f.segments]
    block = {"not_pid": [f.name for f in flights if f.controller != "pid"],
             "no_flying_segment": [f.name for f in flights if f.controller == "pid" and not f.segments],
             "flights": {}, "outputs": {}, "power_constants": power,
             "power_path": {"thrust_max_n": PowerParams().thrust_max, "flights": {}}}
    if not pid:
        return block
    choices = power_constants(pid, choice=power)
    for key, r, c in zip(keys(pid), power_path(pid), choices):
        block["power_path"]["flights"][key] = {
            "rows": r.n, "implied_thrust_max_n": _num(r.implied_thrust_max),
            "thrust_ratio_median": _num(np.median(r.thrust_ratio)) if r.n else None,
            "pwm_ratio_median": _num(np.median(r.pwm_ratio)) if r.n else None,
            "replayed_with": c.summary()}
    results = replay_pid(pid, power=[c.params for c in choices])
    for key, r in zip(keys(pid), results):
        block["flights"][key] = {k: {m: _num(v) if m != "n" else v for m, v in r.metrics[k].items()}
                                    for k in OUTPUTS}
    goal, names = REPLAY_GOAL
    for k in OUTPUTS:
        block["outputs"][k] = _corr_summary(results, k, goal)
    if reseed_every is not None:
        reseeded = replay_pid(pid, power=[c.params for c in choices], reseed_every=reseed_every)
        block["thrust_reseeded"] = {"every_s": reseed_every, **_corr_summary(reseeded, "thrust", goal),
                                    "flights_corr": {key: _num(r.metrics["thrust"]["corr"])
                                                     for key, r in zip(keys(pid), reseeded)}}
    block["goal"] = {"corr_at_least": goal, "outputs": list(names),
                     "met": all(block["outputs"][k]["flights_corr_at_least_goal"] == block["outputs"][k]["flights"]
                                for k in names)}
    block["results"] = results          # not JSON: the caller draws figures from it, then drops it
    return block


def closed_loop_block(flights, model, *, baseline=None, pre_roll: float = 3.0,
                      power: str = "from-log", feedforward: bool | None = None,
                      calibration: bool = False, start: str = "replay") -> tuple[dict, list]:
    """Each flight (with a flying segment) flown closed loop on ``model`` and, when given, on the
    ``baseline`` model (the literature model) side by side, with the power constants ``power`` chooses
    ("from-log" or "release", :func:`~mjquad.sim2real.power_path.power_constants`; each flight's under
    ``power_constants``) and the setpoint stream's velocity and acceleration given to the firmware
    controllers with ``feedforward``, each flight joined at its t0 as ``start`` says
    (:func:`~mjquad.sim2real.closed_loop.closed_loop`); per flight the numbers of
    :meth:`~mjquad.sim2real.closed_loop.ClosedLoopResult.summary` (the baseline's under ``baseline``), per
    (controller, trajectory type) the ratios' median, minimum, maximum (a failed simulation compared up to
    its failure; ``failed``: how many failed, ``failed_in_compared``: how many of those before the compared
    stretch's end) and whether every flight's lies in :data:`RATIO_BAND` with its simulation flying the whole
    compared stretch (``all_in_band``). With ``calibration`` each model is flown a second time with each
    flight's rotor thrusts scaled by its take-off calibration on that model (thrust level and steady roll
    and pitch moment, :func:`mjquad.sim2real.calibration.takeoff_calibration`): per flight under
    ``calibrated`` (the baseline's under ``baseline.calibrated``), each with its ``calibration``; per type
    the sides ``model_calibrated`` and ``baseline_calibrated``. Returns (block, the model's uncalibrated
    results)."""
    from mjquad.errors import InputError
    from mjquad.sim2real.closed_loop import STARTS, closed_loop
    from mjquad.sim2real.power_path import power_constants
    if not isinstance(start, str) or start not in STARTS:
        raise InputError(f"closed loop: start must be one of {', '.join(STARTS)}, got {start!r}")
    flyable = [f for f in flights if f.segments]
    block = {"model": str(model), "baseline_model": None if baseline is None else str(baseline),
             "pre_roll_s": pre_roll, "ratio_band": list(RATIO_BAND), "power_constants": power,
             "setpoint_feedforward": bool(feedforward), "start": start,
             "calibration": "take-off" if calibration else "none",
             "no_flying_segment": [f.name for f in flights if not f.segments], "flights": {}, "types": {}}
    if not flyable:
        return block, []
    choices = power_constants(flyable, choice=power)
    pw = [c.params for c in choices]
    models = {"model": model} | ({"baseline": baseline} if baseline is not None else {})
    flown = {side: closed_loop(flyable, m, pre_roll=pre_roll, power=pw, feedforward=feedforward, start=start)
             for side, m in models.items()}
    cals = {}
    if calibration:
        from mjquad.sim2real.calibration import takeoff_calibration
        for side, m in models.items():
            cals[side] = [takeoff_calibration(f, m) for f in flyable]
            flown[f"{side}_calibrated"] = closed_loop(flyable, m, pre_roll=pre_roll, power=pw, feedforward=feedforward,
                                                      thrust_scale=[c.rotor_scales for c in cals[side]], start=start)
    groups: dict = {}
    for i, (key, f, c) in enumerate(zip(keys(flyable), flyable, choices)):
        entry = _entry(flown["model"][i])
        entry["trajectory_type"] = trajectory_type(f)
        entry["power_constants"] = c.summary()
        if baseline is not None:
            entry["baseline"] = _entry(flown["baseline"][i])
        for side in models if calibration else ():
            calibrated = _entry(flown[f"{side}_calibrated"][i]) | {"calibration": cals[side][i].summary()}
            (entry if side == "model" else entry["baseline"])["calibrated"] = calibrated
        block["flights"][key] = entry
        groups.setdefault(f"{entry['controller']}:{entry['trajectory_type']}", []).append(entry)
    for key, entries in sorted(groups.items()):
        block["types"][key] = {side: _type_row([_side(e, side) for e in entries]) for side in flown}
    return block, flown["model"]


def _entry(result) -> dict:
    return {k: (_num(v) if isinstance(v, float) else v) for k, v in result.summary().items()}


def _side(entry: dict, side: str) -> dict:
    """One flight's closed-loop numbers on a side of the type table ("model", "baseline", "model_calibrated",
    "baseline_calibrated")."""
    e = entry if side.startswith("model") else entry.get("baseline", {})
    return e.get("calibrated", {}) if side.endswith("_calibrated") else e


def _type_row(flown: list[dict]) -> dict:
    """The ratios of one trajectory type's flights on one side (closed_loop_block)."""
    lo, hi = RATIO_BAND
    vals = np.array([e["ratio"] for e in flown if e.get("ratio") is not None], dtype=float)
    short = sum(1 for e in flown if (e.get("flown") or 0.0) < 1.0)
    return {"flights": int(vals.size), "ratio_median": _num(np.median(vals)) if vals.size else None,
            "ratio_min": _num(vals.min()) if vals.size else None,
            "ratio_max": _num(vals.max()) if vals.size else None,
            "failed": sum(1 for e in flown if e.get("status") != "ok"), "failed_in_compared": short,
            "all_in_band": bool(vals.size and np.all((vals >= lo) & (vals <= hi)) and short == 0)}


def _other_builds(closed: dict) -> list[str]:
    from mjquad.controllers.crazyflie.params import PowerParams
    return sorted(k for k, e in closed["flights"].items()
                  if e.get("power_constants", {}).get("thrust_max_n", PowerParams().thrust_max) != PowerParams().thrust_max)


def _ratio_cell(v: dict) -> str:
    if v["ratio_median"] is None:
        return "-"
    return f"{_f(v['ratio_median'], '.2f')} ({_f(v['ratio_min'], '.2f')}-{_f(v['ratio_max'], '.2f')})"


def _calibration_ranges(made: list[dict]) -> str:
    k = np.array([c["scale"] for c in made])
    c = np.array([c["moment_radps2"] for c in made])
    d = np.array([c["rotor_scales"] for c in made]) / k[:, None] - 1.0
    return (f"; thrust scale {k.min():.3f}-{k.max():.3f} (median {np.median(k):.3f}); moment about x "
            f"{c[:, 0].min():.1f} to {c[:, 0].max():.1f}, about y {c[:, 1].min():.1f} to {c[:, 1].max():.1f} rad/s^2 "
            f"(medians {np.median(c[:, 0]):.1f}, {np.median(c[:, 1]):.1f}); rotor differentials up to "
            f"{np.abs(d).max() * 100:.1f} %")


def _f(x, fmt=".3f") -> str:
    return "-" if x is None else format(x, fmt)


def markdown(replay: dict | None, closed: dict | None) -> str:
    """The report's sections of the two blocks (empty string when neither)."""
    out = []
    if replay is not None:
        out += ["## Controller replay (cf-pid on the logged estimate and setpoints)", "",
                f"Flights replayed: {len(replay['flights'])}; not flown by the PID: {len(replay['not_pid'])}.", "",
                "| output | flights | corr median | corr min | flights corr >= 0.9 |", "|---|---|---|---|---|"]
        for k, v in replay["outputs"].items():
            out.append(f"| {k} | {v['flights']} | {_f(v['corr_median'])} | {_f(v['corr_min'])} | "
                       f"{v['flights_corr_at_least_goal']} |")
        rs = replay.get("thrust_reseeded")
        if rs:
            out += ["", f"Beside it, not in its place: the thrust command of a replay whose thrust integral is re-seeded "
                    f"from the logged thrust every {rs['every_s']:g} s: corr median {_f(rs['corr_median'])}, min "
                    f"{_f(rs['corr_min'])}, flights >= 0.9: {rs['flights_corr_at_least_goal']} of {rs['flights']}."]
        pp = replay.get("power_path", {"flights": {}})
        implied = [e["implied_thrust_max_n"] for e in pp["flights"].values() if e["implied_thrust_max_n"] is not None]
        if implied:
            off = sorted(k for k, e in pp["flights"].items() if e["implied_thrust_max_n"] is not None
                         and abs(e["implied_thrust_max_n"] / pp["thrust_max_n"] - 1) > 0.005)
            out += ["", f"Power path (logged PWM against the logged thrust command): the THRUST_MAX the logs imply "
                    f"is {min(implied):.4f}-{max(implied):.4f} N over {len(implied)} flights (mjquad's: "
                    f"{pp['thrust_max_n']:.4f} N); off by more than 0.5 %: {', '.join(off) if off else 'none'}."]
            other = sorted(k for k, e in pp["flights"].items()
                           if e.get("replayed_with", {}).get("thrust_max_n", pp["thrust_max_n"]) != pp["thrust_max_n"])
            out += ["", f"Power constants: {replay.get('power_constants', 'release')}; replayed with another "
                    f"THRUST_MAX than the release's: {', '.join(other) if other else 'none'}."]
        out.append("")
    if closed is not None:
        out += ["## Closed loop (the logged setpoints flown in simulation with the flight's controller)", "",
                f"Model: `{closed['model']}`; baseline: `{closed['baseline_model']}`. Ratio = simulated / real "
                f"tracking-error RMS; goal: within [{closed['ratio_band'][0]}, {closed['ratio_band'][1]}].", "",
                f"Power constants: {closed.get('power_constants', 'release')}; flown with another THRUST_MAX than "
                f"the release's: {', '.join(_other_builds(closed)) or 'none'}. "
                + ("The firmware controllers were given the setpoint stream's velocity and acceleration "
                   "(central differences)." if closed.get("setpoint_feedforward", True) else
                   "The firmware controllers were given the logged positions alone (no velocity or "
                   "acceleration: the log carries none)."), ""]
        calibrated = closed.get("calibration", "none") != "none"
        sides = ["model", "baseline"] + (["model_calibrated", "baseline_calibrated"] if calibrated else [])
        heads = {"model": "model", "baseline": "baseline", "model_calibrated": "model, take-off calibration",
                 "baseline_calibrated": "baseline, take-off calibration"}
        out += ["A row is in band when every flight's ratio is and its simulation flew the whole compared stretch "
                "(failed: simulations that crashed or diverged before its end)."
                + (" *Take-off calibration*: each flight flown again with the simulated rotors' thrusts scaled "
                   "by the factors calibrated on its own take-off, before the compared stretch: its thrust level "
                   "(the model's specific force against the IMU's) and the differential that makes its steady "
                   "roll and pitch moment (`mjquad.sim2real.calibration`)." if calibrated else ""), "",
                "| controller:trajectory | flights | " + " | ".join(f"{heads[k]}: ratio median (min-max) | in band "
                                                         f"(failed)" for k in sides) + " |",
                "|---|---|" + "---|---|" * len(sides)]
        for key, row in closed["types"].items():
            cells = []
            for k in sides:
                v = row.get(k)
                cells += (["-", "-"] if v is None else
                          [_ratio_cell(v),
                           ("yes" if v["all_in_band"] else "no") + f" ({v.get('failed_in_compared', 0)})"])
            out.append(f"| {key} | {row['model']['flights']} | " + " | ".join(cells) + " |")
        if calibrated:
            ks = [e["calibrated"]["calibration"] for e in closed["flights"].values() if "calibrated" in e]
            made = [c for c in ks if c["calibrated"]]
            out += ["", f"The model's take-off calibrations: {len(made)} of {len(ks)} flights calibrated"
                    + (_calibration_ranges(made) if made else "") + "."]
        out.append("")
    return "\n".join(out)
