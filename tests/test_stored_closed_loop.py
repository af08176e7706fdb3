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
    fl = cl["flights"]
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
    band = cl["ratio_band"]
    ramps = {k: e for k, e in fl.items() if e["trajectory_type"] == "linear_ramp"}
    out = [k for k, e in ramps.items() if not band[0] <= e["calibrated"]["ratio"] <= band[1]]
    assert out == ["B6_linear_ramp_rep2"] and "only the linear ramps stay out, by one of their three flights" in text
    r2, r3, r4 = (ramps[f"B6_linear_ramp_rep{i}"] for i in (2, 3, 4))
    assert (f"(`B6_linear_ramp_rep3` {r3['calibrated']['ratio']:.2f}, `B6_linear_ramp_rep4` "
            f"{r4['calibrated']['ratio']:.2f} calibrated)") in text
    assert f"`B6_linear_ramp_rep2` ({r2['calibrated']['ratio']:.2f} calibrated, {r2['ratio']:.2f} not)" in text
    z = {k: e["seeded_integrals"]["z"] for k, e in ramps.items()}
    assert all(e["calibrated"]["seeded_integrals"] == e["seeded_integrals"] for e in ramps.values())
    assert f"wound up ({r3['seeded_integrals']['z']:.2f} and {r4['seeded_integrals']['z']:.2f} m s at t0)" in text
    assert f"carrying the same integral ({r2['seeded_integrals']['z']:.2f} m s)" in text
    from mjquad.controllers.crazyflie.params import CfPidParams
    ki = CfPidParams().z.ki
    assert (f"{min(z.values()):.2f}-{max(z.values()):.2f} m s on the shared linear ramps, with ki {ki:g} a climb "
            f"demand of {ki * min(z.values()):.2f}-{ki * max(z.values()):.2f} m/s") in text
    assert cl["start"] == "replay" and all(e["start"] == "replay" for e in fl.values())
    assert all(bool(e["seeded_integrals"]) == (e["controller"] == "cf-pid") for e in fl.values())
    a, b = fl["B2_circle_fast_rep2"], fl["B3_figure8_medium_rep2"]
    assert (f"`B2_circle_fast_rep2` after {a['flown'] * 100:.0f} % of its samples and `B3_figure8_medium_rep2` "
            f"after {b['flown'] * 100:.0f} %") in text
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


RAMP = json.loads((ROOT / "docs" / "results" / "closed_loop" / "ramp_takeoff.json").read_text())


def test_the_guides_account_of_the_ramp_out_of_band_is_the_stored_one():
    """docs/tools/ramp_takeoff.py flew the one flight out of the band as the committed report did (the same
    ratio) and stored what the guide quotes of it."""
    text = " ".join(GUIDE.split())
    stored = STORED["closed_loop"]["flights"][RAMP["flight"]]["calibrated"]
    assert RAMP["ratio"] == pytest.approx(stored["ratio"], rel=1e-12)
    assert RAMP["seeded_integrals"] == stored["seeded_integrals"]
    assert RAMP["t_s"][2] == pytest.approx(2.0, abs=0.01) and RAMP["real_z_max_t_s"] == pytest.approx(5.0, abs=0.05)
    pwm = ", ".join(_spaced(x) for x in RAMP["pwm_mean"][:3]) + f" and {_spaced(RAMP['pwm_mean'][3])}"
    quotes = [f"climbs to {RAMP['real_z_m'][2]:.2f} m in 2 s", f"overshoots to {RAMP['real_z_max_m']:.2f} m at 5 s",
              f"climbs to {RAMP['sim_z_m'][2]:.2f} m in 2 s", f"At {RAMP['vbat_mean_v']:.2f} V the real motors ran at {pwm} PWM",
              f"M2 and M4 together {(RAMP['pwm_m2_m4_over_m1_m3'] - 1) * 100:.0f} % above M1 and M3",
              f"({RAMP['model_thrust_over_mass_mps2']:.2f} against {RAMP['imu_body_z_mps2']:.2f} m/s^2)",
              f"is {(1 - RAMP['model_thrust_over_mass_mps2'] / RAMP['imu_body_z_mps2']) * 100:.0f} % under the IMU's"]
    for q in quotes:
        assert q in text, q
    assert RAMP["pwm_mean"][3] == 65535.0


OWN = json.loads((ROOT / "docs" / "results" / "own_controllers" / "validation.json").read_text())
OWN_DEFAULTS = json.loads((ROOT / "docs" / "results" / "own_controllers" / "defaults" / "validation.json").read_text())


def test_the_guides_earlier_build_table_is_the_two_stored_runs():
    """The release's constants (own_controllers' run, --power-constants release) against each flight's own (the
    committed closed loop) on the four flights of an earlier build."""
    from mjquad.controllers.crazyflie.params import PowerParams
    assert OWN["closed_loop"]["power_constants"] == "release" and STORED["closed_loop"]["power_constants"] == "from-log"
    own, rel = STORED["closed_loop"]["flights"], OWN["closed_loop"]["flights"]

    def cell(e):
        if e["status"] == "ok":
            return f"ok, {e['ratio']:.3f}"
        if e["flown"] >= 1:
            return f"crashed at the end, {e['ratio']:.3f}"
        return f"{e['status']}, {e['flown'] * 100:.2f} %, {e['ratio']:.3f}"
    other = [k for k, e in own.items() if e["power_constants"]["thrust_max_n"] != PowerParams().thrust_max]
    assert len(other) == 4
    for k in other:
        e, r = own[k], rel[k]
        row = (f"| {k.split(' ')[0]} | {cell(r)} | {cell(e)} | {_spaced(e['pwm_mean_sim'])} / {_spaced(e['pwm_mean_real'])} | "
               f"{r['baseline']['ratio']:.3f} -> {e['baseline']['ratio']:.3f} |")
        assert row in GUIDE, row
    moved = max(abs(rel[k]["pwm_mean_sim"] / own[k]["pwm_mean_sim"] - 1) for k in other) * 100
    assert moved <= 0.02 and "the simulated PWM's mean moves by at most 0.02 %" in " ".join(GUIDE.split())


def test_the_guides_own_controllers_table_and_account_are_the_stored_runs():
    """mjquad's controllers on the flights' setpoints: every row of the guide's table is the two stored runs'
    (GA gains with LQR and SE(3); back-stepping's defaults), and the counts and ranges of the account below
    it are theirs."""
    import numpy as np

    from mjquad.sim2real.comparison import _cell as _own_cell  # the report's cell: the guide quotes it
    for run, controllers in ((OWN, "backstepping,lqr,se3"), (OWN_DEFAULTS, "backstepping")):
        prov = run["provenance"]
        assert f"--controllers {controllers}" in prov["command"] and "--power-constants release" in prov["command"]
        assert not prov["git_commit"].endswith("-dirty")
    assert "--gains backstepping=assets/gains/crazyflie21_ga.json" in OWN["provenance"]["command"]
    assert "--gains" not in OWN_DEFAULTS["provenance"]["command"]
    g_types, d_types = OWN["own_controllers"]["types"], OWN_DEFAULTS["own_controllers"]["types"]
    assert g_types.keys() == d_types.keys()
    for key, g in g_types.items():
        controller, trajectory = key.split(":")
        d = d_types[key]
        assert d["real_rms_median_m"] == g["real_rms_median_m"] and d["firmware_sim"] == g["firmware_sim"]
        row = (f"| {controller}: {trajectory.replace('_', ' ')} | {g['flights']} | {g['real_rms_median_m']:.3f} | "
               f"{_own_cell(g['firmware_sim'])} | {_own_cell(g['own']['backstepping'])} | {_own_cell(g['own']['lqr'])} | "
               f"{_own_cell(g['own']['se3'])} | {_own_cell(d['own']['backstepping'])} |")
        assert row in GUIDE, row
    text = " ".join(GUIDE.split())
    fl = OWN["own_controllers"]["flights"]
    n = len(fl)
    failed = {c: [k for k, e in fl.items() if e["own"][c]["status"] != "ok"] for c in ("backstepping", "lqr", "se3")}
    assert not failed["se3"] and "**SE(3)** (its defaults) flies all 49 flights to the end" in text and n == 49
    assert all(e["own"]["backstepping"]["status"] == "ok" for e in OWN_DEFAULTS["own_controllers"]["flights"].values())
    assert f"fails {len(failed['backstepping'])} of the {n} (all diverged" in text
    assert {fl[k]["own"]["backstepping"]["status"] for k in failed["backstepping"]} == {"diverged"}
    lqr = failed["lqr"]
    fast, medium = sum("_fast_" in k for k in lqr), sum("_medium_" in k for k in lqr)
    late = sum(fl[k]["own"]["lqr"]["flown"] > 0.92 for k in lqr)
    assert all(fl[k]["firmware"] == "cf-pid" for k in lqr)
    assert (f"fails {len(lqr)} of the {n}, all cf-pid flights ({fast} fast, {medium} medium), {late} of them after "
            f"92 % of their samples") in text
    curved = [k for k in g_types if not k.endswith("linear_ramp")]

    def span(values):
        return f"{min(values):.2f}-{max(values):.2f}"
    lqr_m = [g_types[k]["own"]["lqr"]["rms_median_m"] for k in curved]
    se3_m = [g_types[k]["own"]["se3"]["rms_median_m"] for k in curved]
    fw_m = [g_types[k]["firmware_sim"]["rms_median_m"] for k in curved]
    real_m = [g_types[k]["real_rms_median_m"] for k in curved]
    assert (f"LQR to {span(lqr_m)} m and SE(3) to {span(se3_m)} m on the curved trajectories, against the "
            f"firmware's {span(fw_m)} m and the real {span(real_m)} m") in text
    pid_curved = [STORED["closed_loop"]["types"][k]["model"]["ratio_median"] for k in curved if k.startswith("cf-pid")]
    assert (f"within {round((1 - max(pid_curved)) * 100)}-{round((1 - min(pid_curved)) * 100)} % of the real flights on "
            f"those (ratio medians {span(pid_curved)} above") in text
    ramp = g_types["cf-pid:linear_ramp"]
    assert f"linear ramps ({ramp['own']['se3']['rms_median_m']:.3f} m against {ramp['real_rms_median_m']:.3f} m)" in text
    assert np.isfinite(ramp["own"]["se3"]["rms_median_m"])


AIRFRAME = json.loads((ROOT / "docs" / "results" / "closed_loop" / "test_airframe.json").read_text())


def test_the_guides_test_airframe_table_is_the_stored_one():
    """The closed loop on the Crazyflie-class test airframe (docs/tools/test_airframe_closed_loop.py)."""
    cl = AIRFRAME["closed_loop"]
    assert cl["model"].endswith("tests/airframes/crazyflie.xml") and cl["power_constants"] == "release"
    assert cl["start"] == "replay" and not AIRFRAME["provenance"]["git_commit"].endswith("-dirty")
    names = {"circle": "circle", "figure_eight": "figure8", "helix": "helix", "linear_ramp": "linear ramp",
             "oval": "oval", "trefoil": "trefoil"}
    for key, name in names.items():
        m = cl["types"][f"cf-pid:{key}"]["model"]
        assert m["failed"] == 0
        row = f"| {name} | {m['flights']} | {m['ratio_median']:.2f} | {m['ratio_min']:.2f} | {m['ratio_max']:.2f} |"
        assert row in GUIDE, row
    pid = [e for e in cl["flights"].values() if e["controller"] == "cf-pid"]
    gap = [e["pwm_mean_real"] - e["pwm_mean_sim"] for e in pid]
    text = " ".join(GUIDE.split())
    assert f"the {len(pid)} cf-pid flights of the 49 shared flights that have a flying segment, all flown to the end" in text
    assert (f"The simulated PWM is {_spaced(round(min(gap), -3))}-{_spaced(round(max(gap), -3))} below the real (a "
            f"median of {_spaced(cl['cf_pid_pwm_median_sim'])} against {_spaced(cl['cf_pid_pwm_median_real'])})") in text
