"""The paper comparison: report/results consistency, the back-stepping = mapped-IOFL identity,
robustness conditions that really change the plant, seeded reproducibility, and computed verdicts."""
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjquad.apps.compare import FIGURES, main
from mjquad.plant.perturbations import Perturber
from mjquad.study import report, robust, study, verdict
from mjquad.study.jobs import FlightJob, Vehicle, make_plant, run_job, run_jobs
from mjquad.study.robust import CONDITION_NAMES, NOISE_STD, condition_runs
from mjquad.tuning.executor import make_executor
from mjquad.vehicle import state as S

ROOT = Path(__file__).resolve().parent.parent
#: Unequal pairs, so that the map (ka + kb, 1 + ka kb) differs from the same numbers in every channel.
K = (3.0, 12.0, 7.0, 2.0, 5.0, 9.0, 4.0, 6.0)
G = 9.81


def _gains_file(tmp_path) -> Path:
    p = tmp_path / "gains.json"
    p.write_text(json.dumps({"k": [20, 20, 20, 20, 4, 4, 10, 10], "meta": {"source": "test"}}))
    return p


# ------------------------------------------------------------------------------ the quick run, end to end
@pytest.mark.slow
def test_quick_run_writes_everything_and_the_report_numbers_are_the_json(tmp_path):
    # the timeout only catches a hang: the run takes 190 s beside the rest of the suite on 2 cores and timed out at
    # 300 s on a machine with twice as many jobs as cores
    out = tmp_path / "cmp"
    # 2 Monte-Carlo runs a condition, not --quick's 3: every part of the study is still made (SE(3) and LQR, in
    # Python at each control step, are 63 % of the quick study's flight time, most of it in those runs)
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "compare.py"), "--quick", "--runs", "2",
                           "--out", str(out), "--workers", "2", "--gains", str(_gains_file(tmp_path))],
                          check=False, capture_output=True, text=True, timeout=900,
                          env={**os.environ, "MUJOCO_GL": "egl"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "claim 1" in proc.stdout and "claim 2" in proc.stdout
    for name in FIGURES + ("report.md", "results.json"):
        assert (out / name).is_file() and (out / name).stat().st_size > 1000, name
    for name in FIGURES:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (out / "report.md").read_text()
    res = json.loads((out / "results.json").read_text())
    # the report is a function of results.json alone
    assert report.render(res) == md
    # every embedded figure exists in the folder, by relative path
    linked = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert sorted(set(linked)) == sorted(FIGURES)
    # headline rows: ISE cells are results.json's numbers
    rows = [r for r in md.splitlines() if re.match(r"\| (ideal|default) \| [φθψz] \(", r)]
    assert len(rows) == 8
    sym = {v: k for k, v in verdict.SYMBOL.items()}
    for r in rows:
        cells = [c.strip() for c in r.strip("|").split("|")]
        plant, ch = cells[0], sym[cells[1].split()[0]]
        for cell, m in zip(cells[2:7], ("ga", "iofl-same", "iofl-mapped", "fuzzy", "fixed")):
            assert cell == verdict.fmt(res["steps"][plant][m][ch]["ise"])
    for plant, d in res["identity"].items():
        assert d["max_state_diff"] <= 1e-9, plant
    assert res["meta"]["quick"] and res["meta"]["runs"] == 2 and res["meta"]["gains"]["meta"] == {"source": "test"}
    # the new rows (robust gains by default), who wins where and the integrator check are in the quick run too
    from mjquad.study import standings
    cell = res["robust"]["steps"]["combined"]
    assert set(cell["tuners"]) == set(study.TUNERS) and len(res["standings"]["who_wins"]) == 18
    assert json.loads(json.dumps(standings.standings(res))) == res["standings"]
    assert res["integrator"]["max_rel"] is not None and "## Integrators" in md
    assert res["verdicts"]["claim1"]["status"] in md and res["verdicts"]["claim2"]["summary"] in md
    video = res["meta"]["video"]
    assert ("path" in video and (out / video["file"]).stat().st_size > 0) or video["reason"]
    # each Monte-Carlo run of this study flies again bit for bit from its results.json: a combined cell (mass,
    # inertia, a weak rotor, gusts, noise and delay drawn) on the step set and on the helix
    from mjquad.apps.fly import main as fly_main
    last = str(res["meta"]["runs"] - 1)
    for name, scen in (("steps/combined/ga", "step-pitch"), ("helix/combined/lqr", None)):
        dst = tmp_path / name.replace("/", "-")
        args = ["--from-results", str(out / "results.json"), "--cell", name, "--run", last, "--no-video",
                "--out", str(dst)]
        code = fly_main(args + ([] if scen is None else ["--scenario", scen]))
        fr = json.loads((dst / "summary.json").read_text())["from_results"]
        assert fr["environment"] == [] and fr["agrees"], name     # made here: bit for bit
        assert fr["same"] and fr["reflown"]["flight_score"] == fr["stored"]["flight_score"], name
        assert code == (0 if fr["reflown"]["status"] == "ok" else 1)


def test_bad_input_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "none"
    assert main(["--quick", "--out", str(out), "--gains", str(tmp_path / "missing.json")]) == 2
    assert "missing.json" in capsys.readouterr().err
    assert main(["--quick", "--out", str(out), "--workers", "0", "--gains", str(_gains_file(tmp_path))]) == 2
    assert not out.exists()


# ------------------------------------------------------------------------------ back-stepping == mapped IOFL
@pytest.mark.parametrize("plant", ["ideal", "default"])
def test_mapped_iofl_curves_equal_backstepping(plant):
    veh = tuple(Vehicle(s, K) for s in robust.STEP_SET)
    runs = {m: run_job(FlightJob(m, m, plant, veh, duration=1.0, keep_logs=True, chunk=4))
            for m in ("bs", "iofl-mapped", "iofl-same")}
    for a, b, c in zip(*(runs[m].logs for m in ("bs", "iofl-mapped", "iofl-same"))):
        assert a.ok and b.ok
        assert np.max(np.abs(a.state - b.state)) <= 1e-9
        assert np.max(np.abs(a.wrench_applied - b.wrench_applied)) <= 1e-9
        # the same numbers are a different controller: the test would notice a map that did nothing
        assert np.max(np.abs(a.state - c.state)) > 1e-2


# ------------------------------------------------------------------------------ robustness conditions
def _open_loop(perturbations, command, steps: int):
    """States (N, 12) after holding rotor speeds command (4,) rad/s for `steps` physics steps from hover."""
    plant, _ = make_plant("default", len(perturbations))
    Perturber(plant).apply(perturbations)
    plant.reset(omegas=np.broadcast_to(command, (len(perturbations), 4)))
    plant.step(np.broadcast_to(command, (len(perturbations), 4)), n=steps)
    return plant.state, plant


@pytest.mark.parametrize("name,scale", [("heavy", 1.3), ("light", 0.7)])
def test_mass_corners_change_weight_and_inertia(params, name, scale):
    (run,) = condition_runs(name, 5, 0)
    assert run.perturbation.mass_scale == run.perturbation.inertia_scale == scale
    w = params.hover_speed
    X, _ = _open_loop([None, run.perturbation], np.full(4, w), 100)          # 0.1 s at nominal hover speed
    assert abs(X[0, S.DZ]) < 1e-6
    assert X[1, S.DZ] / 0.1 == pytest.approx(G * (1.0 / scale - 1.0), rel=0.02)   # heavier: needs more speed
    d = 10.0
    X, _ = _open_loop([None, run.perturbation], np.array([w, w - d, w, w + d]), 1)
    assert X[1, S.DPHI] / X[0, S.DPHI] == pytest.approx(1.0 / scale, rel=0.01)


def test_random_mass_inertia_runs_are_seeded_draws_in_the_box(params):
    runs = condition_runs("mass-inertia", 6, 0)
    m = np.array([r.perturbation.mass_scale for r in runs])
    i = np.array([r.perturbation.inertia_scale for r in runs])
    assert np.all((m >= 0.7) & (m <= 1.3)) and np.all((i >= 0.7) & (i <= 1.3))
    assert len(set(m)) == 6 and not np.allclose(m, i)
    X, _ = _open_loop([r.perturbation for r in runs], np.full(4, params.hover_speed), 100)
    np.testing.assert_allclose(X[:, S.DZ] / 0.1, G * (1.0 / m - 1.0), rtol=0.02)


def test_weak_motor_runs_weaken_each_rotor_in_turn(params):
    runs = condition_runs("weak-motor", 5, 0)
    assert [r.perturbation.thrust_scale.index(0.8) for r in runs] == [0, 1, 2, 3]
    X, _ = _open_loop([None] + [r.perturbation for r in runs], np.full(4, params.hover_speed), 50)
    assert np.all(np.abs(X[0, [S.DPHI, S.DTHETA, S.DZ]]) < 1e-6)
    # one rotor at 80 % loses 5 % of the thrust, and tilts the vehicle its own way
    np.testing.assert_allclose(X[1:, S.DZ] / 0.05, -0.05 * G, rtol=0.05)
    rates = X[1:, [S.DPHI, S.DTHETA]]
    axis = np.argmax(np.abs(rates), axis=1)                  # roll for rotors 2, 4; pitch for 1, 3
    assert len({(a, np.sign(r[a])) for a, r in zip(axis, rates)}) == 4
    assert np.all(np.abs(rates[np.arange(4), axis]) > 0.3)


def test_composed_perturbations_match_the_plants_own(params):
    from mjquad.plant import MujocoPlant
    pert = condition_runs("combined", 1, 3)[0].perturbation
    cmd = np.array([230.0, 220.0, 226.0, 224.0])
    X, _ = _open_loop([None, pert], cmd, 200)
    single = MujocoPlant(perturbation=pert)
    single.reset(omegas=cmd)
    single.step(cmd, n=200)
    np.testing.assert_array_equal(X[1], single.state)


def _flight(vehicles, duration=0.5, sensing=None):
    return run_job(FlightJob("t", "bs", "default", tuple(vehicles), duration=duration, keep_logs=True,
                             chunk=len(vehicles), sensing=sensing))


@pytest.mark.parametrize("name", [c for c in CONDITION_NAMES if c != "nominal"])
def test_every_condition_changes_the_flight(name):
    runs = condition_runs(name, 2, 0)
    nominal = _flight([Vehicle("step-roll", K)]).logs[0]
    res = _flight([Vehicle("step-roll", K, r.perturbation, r.disturbances[0]) for r in runs],
                  sensing=robust.condition_sensing(name, 0))      # the sensing condition flies on an estimate
    for log in res.logs:
        assert log.ok
        assert np.max(np.abs(log.state - nominal.state)) > 1e-4, name
    if len(runs) > 1 and robust.CONDITIONS[CONDITION_NAMES.index(name)].random:
        assert np.max(np.abs(res.logs[0].state - res.logs[1].state)) > 1e-6     # runs differ from each other


def test_disturbance_draws_are_what_the_conditions_say():
    (nominal,) = condition_runs("nominal", 3, 0)
    assert nominal.perturbation is None and nominal.disturbances == (None,)
    (delay,) = condition_runs("delay", 3, 0)
    assert delay.disturbances[0].delay_steps == 1 and delay.perturbation is None
    t = np.arange(5001) * 0.002
    noise, wind = condition_runs("noise", 1, 0)[0].disturbances[0].draw(t, 1)
    assert wind is None
    np.testing.assert_allclose(noise[0].std(axis=0), NOISE_STD, rtol=0.05)
    noise, wind = condition_runs("gusts", 1, 0)[0].disturbances[0].draw(t, 1)
    assert noise is None and np.max(np.linalg.norm(wind[0], axis=1)) > 0.9
    comb = condition_runs("combined", 2, 0)
    for r in comb:
        d = r.disturbances[0]
        assert d.delay_steps == 1 and d.gusts is not None and np.any(np.asarray(d.noise_std) > 0)
        assert 0.7 <= r.perturbation.mass_scale <= 1.3 and 0.8 in r.perturbation.thrust_scale
    # the step set gives each of its four flights its own seed
    seeds = [d.seed for d in condition_runs("gusts", 1, 0, flights=4)[0].disturbances]
    assert len(set(seeds)) == 4


# ------------------------------------------------------------------------------ seeds reproduce the study
def _mini(seed=0, runs=2):
    return study.StudyConfig(k=K, runs=runs, helix_horizon=0.6, step_horizon=0.4, seed=seed,
                             conditions=("mass-inertia", "gusts", "noise", "combined"), sets=("helix",))


def _summaries(results):
    return {k: r.summaries for k, r in results.items()}


def _ga_fuzzy(cfg):
    return [j for j in study.robust_jobs(cfg) if j.key.endswith(("/ga", "/fuzzy"))]


def test_seeds_reproduce_the_robustness_study_on_any_executor():
    jobs = _ga_fuzzy(_mini())
    first = _summaries(run_jobs(jobs))
    assert _summaries(run_jobs(jobs)) == first
    with make_executor(2) as ex:
        assert _summaries(run_jobs(jobs, ex)) == first
    other = _summaries(run_jobs(_ga_fuzzy(_mini(seed=1))))
    assert all(other[k] != first[k] for k in first)
    # a run does not depend on how many runs there are, nor on the batch it flies in
    more = _summaries(run_jobs(_ga_fuzzy(_mini(runs=3))))
    for k in first:
        assert more[k][:2] == first[k]


# ------------------------------------------------------------------------------ verdicts and statistics
def test_statistics_and_paired_comparison():
    sc = np.array([1.0, 3.0, np.inf, 2.0])
    s = robust.statistics(sc, np.array([True, True, False, True]), np.array([True, False, False, True]))
    assert s["median"] == 2.5 and s["worst"] is None and s["worst_completed"] == 3.0
    assert s["success_rate"] == 0.5 and s["completed"] == 3 and s["scores"][2] is None
    p = robust.paired(np.array([1.0, 4.0, np.inf, np.inf]), np.array([2.0, 2.0, 1.0, np.inf]))
    assert p["win_rate"] == pytest.approx((1 + 0 + 0 + 0.5) / 4)
    assert p["median_ratio"] == pytest.approx(np.median([0.5, 2.0])) and p["n_both"] == 2


def _synthetic(ga=0.1, fuzzy=(0.09, 0.09, 0.09, 0.09), iofl_same=0.5, diff=1e-14, fuzzy_success=1.0):
    steps = {}
    for plant in ("ideal", "default"):
        steps[plant] = {"ga": {}, "iofl-same": {}, "iofl-mapped": {}, "fuzzy": {}}
        for j, ch in enumerate(("phi", "theta", "psi", "z")):
            steps[plant]["ga"][ch] = {"ise": ga}
            steps[plant]["iofl-mapped"][ch] = {"ise": ga}
            steps[plant]["iofl-same"][ch] = {"ise": iofl_same}
            steps[plant]["fuzzy"][ch] = {"ise": fuzzy[j]}
    sweep = {"k": [1.0, 2.0]}
    for plant in ("ideal", "default"):
        sweep[plant] = {m: {ch: [ga, ga] for ch in ("phi", "theta", "psi", "z")} for m in study.SWEEP_METHODS}
    tuners = {t: {"median": 1.0, "success_rate": 1.0, "completed": 4} for t in study.TUNERS}
    cell = {"runs": 4, "tuners": tuners,
            "paired": {p: {"median_ratio": 1.0, "win_rate": 0.5}
                       for p in ("fuzzy_vs_ga", "ga_vs_iofl", "ga_vs_fixed")}}
    cell["tuners"]["fuzzy"]["success_rate"] = fuzzy_success
    identity = {p: {"max_state_diff": diff} for p in ("ideal", "default", "analytic-ideal")}
    return {"steps": steps, "identity": identity,
            "poles": study.poles(K), "sweep": sweep, "robust": {"helix": {"gusts": cell}}}


def test_verdicts_follow_the_numbers():
    v = verdict.verdicts(_synthetic())
    assert v["claim2"]["status"] == {"ideal": "holds", "default": "holds"}
    assert v["claim2"]["rows"]["ideal"]["phi"]["margin"] == pytest.approx(0.1)
    assert v["claim1"]["status_same_numbers"] == "holds" and "one controller" in v["claim1"]["status"]
    v = verdict.verdicts(_synthetic(fuzzy=(0.12, 0.12, 0.09, 0.12)))
    assert v["claim2"]["status"]["ideal"] == "does not hold"
    v = verdict.verdicts(_synthetic(fuzzy=(0.09, 0.1005, 0.2, 0.12)))
    assert v["claim2"]["status"]["ideal"] == "holds partly"
    assert v["claim2"]["rows"]["ideal"]["theta"]["outcome"] == "tie"
    v = verdict.verdicts(_synthetic(iofl_same=0.05, diff=1e-6, fuzzy_success=0.5))
    assert v["claim1"]["status_same_numbers"] == "does not hold" and "NOT" in v["claim1"]["status"]
    assert v["claim2"]["robust"][0]["outcome"] == "worse"
    assert v["claim2"]["robust_counts"]["worse"] == 1
    # equal success, but fewer runs lost: better
    res = _synthetic()
    res["robust"]["helix"]["gusts"]["tuners"]["ga"].update(completed=3)
    res["robust"]["helix"]["gusts"]["paired"]["fuzzy_vs_ga"]["median_ratio"] = 1.5
    assert verdict.verdicts(res)["claim2"]["robust"][0]["outcome"] == "better"
    # with equal sweep values nothing is "better": every sweep point is reported as a flip
    assert len(v["claim2"]["sweep_flips"]) == 2 * 4 * 2
