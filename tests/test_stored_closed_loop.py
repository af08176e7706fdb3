"""The committed closed-loop report (docs/results/closed_loop, made by the command its provenance names) and the
Crazyflie firmware guide's tables that quote it: every number of the guide's closed-loop table and cf-pid
replay table is the stored one, so the guide cannot drift from the report."""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
STORED = json.loads((ROOT / "docs" / "results" / "closed_loop" / "validation.json").read_text())
GUIDE = (ROOT / "docs" / "guide" / "crazyflie_firmware.md").read_text()


def _ratios(s: dict) -> str:
    """'median (min-max)' as the guide writes it, the one value of a single flight, or '-' for none."""
    if s["ratio_median"] is None:
        return "-"
    if s["flights"] == 1:
        return f"{s['ratio_median']:.2f}"
    return f"{s['ratio_median']:.2f} ({s['ratio_min']:.2f}-{s['ratio_max']:.2f})"


@pytest.mark.parametrize("key", sorted(STORED["closed_loop"]["types"]))
def test_the_guides_closed_loop_row_is_the_stored_one(key):
    s = STORED["closed_loop"]["types"][key]
    controller, trajectory = key.split(":")
    m, mc, b, bc = s["model"], s["model_calibrated"], s["baseline"], s["baseline_calibrated"]
    yes = {True: "yes", False: "no"}
    row = (f"| {controller}: {trajectory.replace('_', ' ')} | {m['flights']} | {_ratios(m)} | {m['failed_in_compared']} | "
           f"{yes[m['all_in_band']]} | {_ratios(mc)} | {mc['failed_in_compared']} | {yes[mc['all_in_band']]} | "
           f"{_ratios(b)} | {b['failed_in_compared']} | {_ratios(bc)} | {bc['failed_in_compared']} |")
    assert row in GUIDE, row


def test_the_guides_closed_loop_counts_are_the_stored_ones():
    """The sentences under the guide's closed-loop table count the stored rows and failures."""
    types, flights = STORED["closed_loop"]["types"], STORED["closed_loop"]["flights"]
    band = {side: sum(t[side]["all_in_band"] for t in types.values()) for side in
            ("model", "model_calibrated", "baseline", "baseline_calibrated")}
    n = len(types)
    text = " ".join(GUIDE.split())
    assert (f"The identified model is in the band on {band['model']} of the {n} rows as it is and on "
            f"{band['model_calibrated']} of the {n} with each flight's take-off calibration") in text
    assert sum(t["model_calibrated"]["failed_in_compared"] for t in types.values()) == 0
    failed = sum(e["baseline"]["calibrated"]["flown"] < 1 for e in flights.values())
    assert (f"the literature model is in the band on {band['baseline']} of the {n} rows") in text
    assert (f"it fails within the compared stretch on {failed} of the {len(flights)} flights and is in the band "
            f"on {band['baseline_calibrated']} of the {n} rows; the identified model fails on none and is in the "
            f"band on {band['model_calibrated']}") in text
    cal = [e["calibrated"]["calibration"] for e in flights.values()]
    made = [c["scale"] for c in cal if c["calibrated"]]
    assert f"no take-off and is flown uncalibrated (`calibrated: false`): {len(cal) - len(made)} of the {len(cal)}" in text
    import numpy as np
    assert (f"On the other {len(made)} the model's take-off thrust scales are {min(made):.3f}-{max(made):.3f} "
            f"(median {np.median(made):.3f})") in text
    for name in ("B2_circle_fast_rep2", "B3_figure8_medium_rep2"):
        e = flights[name]
        assert e["flown"] < 1 and e["calibrated"]["flown"] == 1.0
        assert f"{round(e['pwm_mean_sim']):,}".replace(",", " ") in text


def test_the_guides_replay_rows_are_the_stored_ones():
    out = STORED["controller_replay"]["outputs"]
    names = {"roll": "desired roll", "pitch": "desired pitch", "thrust": "thrust command",
             **{f"m{i}": f"motor PWM M{i}" for i in range(1, 5)}}
    for key, label in names.items():
        o = out[key]
        pattern = (rf"\| {label} \| {o['corr_median']:.3f} \| {o['corr_min']:.3f} \| "
                   rf"{o['flights_corr_at_least_goal']} / {o['flights']} \| [0-9.]+ \|")
        assert re.search(pattern, GUIDE), pattern


def test_the_stored_report_names_its_command_and_is_the_shipped_model():
    prov = STORED["provenance"]
    assert "--closed-loop" in prov["command"] and "--controller-replay" in prov["command"]
    assert "--take-off-calibration" in prov["command"]
    assert not prov["git_commit"].endswith("-dirty")
    import hashlib
    sha = hashlib.sha256((ROOT / "assets" / "crazyflie21.xml").read_bytes()).hexdigest()
    assert prov["model_sha256"] == sha


MELLINGER = json.loads((ROOT / "docs" / "results" / "closed_loop" / "mellinger_setpoints.json").read_text())


def test_the_guides_mellinger_numbers_are_the_stored_ones():
    """The guide's account of the Mellinger flights' setpoints (positions alone, against the stream's
    feed-forward) quotes mellinger_setpoints.json, and that file agrees with the closed-loop report: the
    identified model's positions-alone ratios are the report's cf-mellinger ratios."""
    m = {k: MELLINGER[f"identified:{k}"] for k in ("positions", "feedforward")}
    t = {k: MELLINGER[f"test_airframe:{k}"] for k in ("positions", "feedforward")}
    def rng(s, a, b, fmt):
        return f"{s[a]:{fmt}}-{s[b]:{fmt}}"
    quotes = [
        f"by a median of {m['positions']['lag_real_median_s']:.2f} s",
        f"the simulation trails by {m['positions']['lag_sim_median_s']:.2f} s and tracks to "
        f"{rng(m['positions'], 'sim_min_m', 'sim_max_m', '.3f')} m against the real\n"
        f"{rng(m['positions'], 'real_min_m', 'real_max_m', '.3f')} m (ratios "
        f"{rng(m['positions'], 'ratio_min', 'ratio_max', '.2f')}: all {m['positions']['ok']} flights in the band",
        f"it trails by {m['feedforward']['lag_sim_median_s']:.2f} s and tracks to "
        f"{rng(m['feedforward'], 'sim_min_m', 'sim_max_m', '.3f')} m (ratios "
        f"{rng(m['feedforward'], 'ratio_min', 'ratio_max', '.2f')})",
        f"tracking error is {rng(t['positions'], 'sim_min_m', 'sim_max_m', '.3f')} m against the real "
        f"{rng(t['positions'], 'real_min_m', 'real_max_m', '.3f')} m (ratio "
        f"{rng(t['positions'], 'ratio_min', 'ratio_max', '.2f')})",
        f"({rng(t['feedforward'], 'sim_min_m', 'sim_max_m', '.3f')} m; ratio "
        f"{rng(t['feedforward'], 'ratio_min', 'ratio_max', '.2f')})",
        f"| cf-mellinger: figure eight | 1 | {m['positions']['types']['figure_eight']['real_median_m']:.3f} | "
        f"{m['positions']['types']['figure_eight']['sim_median_m']:.3f} |",
        f"| cf-mellinger: trefoil | 10 | {m['positions']['types']['trefoil']['real_median_m']:.3f} | "
        f"{m['positions']['types']['trefoil']['sim_median_m']:.3f} |",
    ]
    for q in quotes:
        assert q in GUIDE, q
    report = [f["ratio"] for f in m["positions"]["flights"]]     # names repeat across the two folders
    stored = [v for v in STORED["closed_loop"]["flights"].values() if v["controller"] == "cf-mellinger"]
    assert len(stored) == len(report) == 11
    assert sorted(round(v["ratio"], 12) for v in stored) == sorted(round(r, 12) for r in report)
    assert not STORED["closed_loop"]["setpoint_feedforward"]
    lo, hi = STORED["closed_loop"]["ratio_band"]
    assert lo <= m["positions"]["ratio_min"] and m["positions"]["ratio_max"] <= hi      # "all 11 in the band"
    assert m["positions"]["ok"] == 11


SCENARIOS = json.loads((ROOT / "docs" / "results" / "closed_loop" / "cf_pid_scenarios.json").read_text())


def test_the_guides_scenario_table_is_the_stored_one_and_the_tilt_bound_by_hand():
    """Every row of the guide's cf-pid scenario table is the stored run's; the identified vehicle's most thrust
    at 3.7 V, by hand from its MJCF's thrust map (T_i = g_i (a x^2 + b x + c), x = (V / v_ref)^gamma at full
    PWM), is the stored one and below the 1 / cos(1 rad) a 1 rad tilt needs: its roll and pitch steps must
    crash, and do."""
    import math
    import xml.etree.ElementTree as ET

    from mjquad.references.scenarios import SCENARIOS as NAMES
    ident, test = SCENARIOS["models"]["identified"], SCENARIOS["models"]["test_airframe"]
    assert set(ident["scenarios"]) == set(test["scenarios"]) == set(NAMES)

    def cell(v):
        if v["status"] != "ok":
            return f"{v['status']} at {v['duration_s']:.2f} s | -"
        return "ok | " + ("-" if v["position_rms_m"] is None else f"{v['position_rms_m']:.4f}")
    for name in NAMES:
        row = f"| {name} | {cell(ident['scenarios'][name])} | {cell(test['scenarios'][name])} |"
        assert row in GUIDE, row
        for v in (ident["scenarios"][name], test["scenarios"][name]):
            assert v["exit_code"] == (0 if v["status"] == "ok" else 1)
    root = ET.parse(ROOT / "assets" / "crazyflie21.xml").getroot()
    v_ref, gamma, a, b, c, *g = (float(x) for x in root.find(".//numeric[@name='mjquad_thrust_map']").get("data").split())
    mass = sum(float(e.get("mass")) for e in root.iter("inertial"))
    x = (SCENARIOS["vbat_v"] / v_ref) ** gamma
    ratio = sum(gi * (a * x * x + b * x + c) for gi in g) / (mass * 9.81)
    assert ratio == pytest.approx(ident["max_thrust_to_weight"], rel=1e-3)
    assert SCENARIOS["tilt_1rad_needs_thrust_to_weight"] == pytest.approx(1 / math.cos(1.0))
    assert ratio < 1 / math.cos(1.0)
    assert {ident["scenarios"][s]["status"] for s in ("step-roll", "step-pitch")} == {"crashed"}
    text = " ".join(GUIDE.split())
    assert (f"at 3.7 V the identified vehicle's four motors make at most {ident['max_thrust_to_weight']:.2f} times "
            f"its weight") in text and f"The test airframe could ({test['max_thrust_to_weight']:.2f})" in text


def _spaced(x: float) -> str:
    return f"{round(x):,}".replace(",", " ")


def test_the_guides_closed_loop_account_quotes_the_stored_numbers():
    """The paragraphs under the guide's closed-loop table (PWM agreement, the linear ramps, the crashes, the
    literature model, the take-off calibrations' ranges) quote the stored report."""
    import numpy as np
    cl = STORED["closed_loop"]
    fl, types = cl["flights"], cl["types"]
    text = " ".join(GUIDE.split())
    pid = [e for e in fl.values() if e["controller"] == "cf-pid"]

    def pwm_gap(entries):
        g = np.abs([e["pwm_mean_sim"] / e["pwm_mean_real"] - 1 for e in entries]) * 100
        return f"{np.median(g):.1f} %", f"{g.max():.1f} %", len(g)
    med, top, n = pwm_gap([e for e in pid if e["flown"] == 1.0])
    cmed, ctop, cn = pwm_gap([e["calibrated"] for e in pid if e["calibrated"]["flown"] == 1.0])
    assert (f"agrees with the logged one to {med} in the median over the {n} cf-pid flights that flew the whole "
            f"stretch (at most {top};") in text
    assert f"to {cmed} over all {cn} with the take-off calibration (at most {ctop})" in text
    ramp = types["cf-pid:linear_ramp"]
    lo, hi = sorted([ramp["model"]["ratio_median"], ramp["model_calibrated"]["ratio_median"]])
    assert f"calibrated or not ({lo:.2f}-{hi:.2f} in the median)" in text
    r2 = fl["B6_linear_ramp_rep2"]
    assert (f"(ratio {r2['ratio']:.2f}; real {r2['tracking_rms_real_m']:.3f} m, simulated "
            f"{r2['tracking_rms_sim_m']:.3f} m)") in text
    a, b = fl["B2_circle_fast_rep2"], fl["B3_figure8_medium_rep2"]
    ka, kb = (e["calibrated"]["calibration"]["scale"] for e in (a, b))
    assert f"made {(ka - 1) * 100:.1f} % and {(kb - 1) * 100:.1f} % more thrust than the model there" in text
    assert f"(ratios {a['calibrated']['ratio']:.2f} and {b['calibrated']['ratio']:.2f})" in text
    late = sorted(k for k, e in fl.items() if e["status"] != "ok" and e["flown"] == 1.0)
    late_cal = sorted(k for k, e in fl.items() if e["calibrated"]["status"] != "ok" and e["calibrated"]["flown"] == 1.0)
    assert len(late) == 2 and "Two more fail after the stretch" in text
    assert all(f"`{k.split(' ')[0]}`" in text for k in late + late_cal)
    assert ("calibrated, " + ", ".join(f"`{k.split(' ')[0]}`" for k in late_cal[:-1])
            + f" and `{late_cal[-1].split(' ')[0]}`") in text
    lit = [e["baseline"]["calibrated"]["calibration"]["scale"] for e in fl.values()
           if e["baseline"]["calibrated"]["calibration"]["calibrated"]]
    assert f"(its take-off thrust scales are {min(lit):.2f}-{max(lit):.2f})" in text
    assert (f"a median of {_spaced(np.median([e['baseline']['pwm_mean_sim'] for e in fl.values()]))} PWM against the "
            f"real {_spaced(np.median([e['pwm_mean_real'] for e in fl.values()]))}") in text
    made = [e["calibrated"]["calibration"] for e in fl.values() if e["calibrated"]["calibration"]["calibrated"]]
    c = np.array([m["moment_radps2"] for m in made])
    d = np.array([np.array(m["rotor_scales"]) / m["scale"] - 1 for m in made])
    assert (f"the moments {c[:, 0].min():.1f} to {c[:, 0].max():.1f} rad/s^2 about x and {c[:, 1].min():.1f} to "
            f"{c[:, 1].max():.1f} about y (medians {np.median(c[:, 0]):.1f} and {np.median(c[:, 1]):.1f}), and the "
            f"rotor differentials at most {np.abs(d).max() * 100:.1f} %") in text
