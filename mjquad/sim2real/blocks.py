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
                      power: str = "from-log", feedforward: bool | None = None) -> tuple[dict, list]:
    """Each flight (with a flying segment) flown closed loop on ``model`` and, when given, on the
    ``baseline`` model (the literature model) side by side, with the power constants ``power`` chooses
    ("from-log" or "release", :func:`~mjquad.sim2real.power_path.power_constants`; each flight's under
    ``power_constants``) and the setpoint stream's velocity and acceleration given to the firmware
    controllers with ``feedforward`` (:func:`~mjquad.sim2real.closed_loop.closed_loop`); per flight the numbers of
    :meth:`~mjquad.sim2real.closed_loop.ClosedLoopResult.summary` (the baseline's under ``baseline``), per
    (controller, trajectory type) the ratios' median, minimum, maximum (a failed simulation compared up to
    its failure; ``failed``: how many failed) and whether all lie in :data:`RATIO_BAND`.
    Returns (block, the model's results)."""
    from mjquad.sim2real.closed_loop import closed_loop
    from mjquad.sim2real.power_path import power_constants
    flyable = [f for f in flights if f.segments]
    block = {"model": str(model), "baseline_model": None if baseline is None else str(baseline),
             "pre_roll_s": pre_roll, "ratio_band": list(RATIO_BAND), "power_constants": power,
             "setpoint_feedforward": bool(feedforward),
             "no_flying_segment": [f.name for f in flights if not f.segments], "flights": {}, "types": {}}
    if not flyable:
        return block, []
    choices = power_constants(flyable, choice=power)
    pw = [c.params for c in choices]
    results = closed_loop(flyable, model, pre_roll=pre_roll, power=pw, feedforward=feedforward)
    base = (closed_loop(flyable, baseline, pre_roll=pre_roll, power=pw, feedforward=feedforward)
            if baseline is not None
            else [None] * len(results))
    groups: dict = {}
    for key, f, r, b, c in zip(keys(flyable), flyable, results, base, choices):
        entry = {k: (_num(v) if isinstance(v, float) else v) for k, v in r.summary().items()}
        entry["trajectory_type"] = trajectory_type(f)
        entry["power_constants"] = c.summary()
        if b is not None:
            entry["baseline"] = {k: (_num(v) if isinstance(v, float) else v) for k, v in b.summary().items()}
        block["flights"][key] = entry
        groups.setdefault(f"{r.controller}:{entry['trajectory_type']}", []).append(entry)
    lo, hi = RATIO_BAND
    for key, entries in sorted(groups.items()):
        row = {}
        for side in ("model", "baseline"):
            flown = [e if side == "model" else e.get("baseline", {}) for e in entries]
            vals = [e.get("ratio") for e in flown if e.get("ratio") is not None]
            vals = np.array([v for v in vals if v is not None], dtype=float)
            if side == "baseline" and baseline is None:
                continue
            row[side] = {"flights": int(vals.size), "ratio_median": _num(np.median(vals)) if vals.size else None,
                         "ratio_min": _num(vals.min()) if vals.size else None,
                         "ratio_max": _num(vals.max()) if vals.size else None,
                         "failed": sum(1 for e in flown if e.get("status") != "ok")}
            row[side]["all_in_band"] = bool(vals.size and np.all((vals >= lo) & (vals <= hi)))
        block["types"][key] = row
    return block, results


def _other_builds(closed: dict) -> list[str]:
    from mjquad.controllers.crazyflie.params import PowerParams
    return sorted(k for k, e in closed["flights"].items()
                  if e.get("power_constants", {}).get("thrust_max_n", PowerParams().thrust_max) != PowerParams().thrust_max)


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
                   "acceleration: the log carries none)."), "",
                "| controller:trajectory | flights | ratio median (min-max) | in band | baseline median (min-max) |"
                " baseline in band |", "|---|---|---|---|---|---|"]
        for key, row in closed["types"].items():
            m, b = row["model"], row.get("baseline")
            cells = [f"{_f(m['ratio_median'], '.2f')} ({_f(m['ratio_min'], '.2f')}-{_f(m['ratio_max'], '.2f')})",
                     "yes" if m["all_in_band"] else "no"]
            cells += (["-", "-"] if b is None else
                      [f"{_f(b['ratio_median'], '.2f')} ({_f(b['ratio_min'], '.2f')}-{_f(b['ratio_max'], '.2f')})",
                       "yes" if b["all_in_band"] else "no"])
            out.append(f"| {key} | {m['flights']} | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)
