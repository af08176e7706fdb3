"""The study's "who wins where", robustness target and claims (mjquad.study.standings) on hand-made cells,
and the committed report (docs/results/compare) against its results.json and the study's guide page
(docs/guide/study.md): every robustness claim the page makes is recomputed here from the per-run scores and the fuzzy multiplier in results.json."""
import copy
import json
import re
from pathlib import Path

import numpy as np
import pytest

from mjquad.study import report, robust, standings, verdict

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "docs" / "results" / "compare"
RES = json.loads((OUT / "results.json").read_text())
#: A committed study whose results store every run's draw and flight scores (the sensing study, quick size);
#: the full study's do once it is made again with this code (tests/test_compare.py checks a fresh quick run).
SENSED_FILE = ROOT / "docs" / "results" / "sensing" / "results.json"
SENSED = json.loads(SENSED_FILE.read_text())
#: The study's guide page: its numbers and sentences are the report's
STUDY = " ".join((ROOT / "docs" / "guide" / "study.md").read_text().split())


def _cell(scores: dict, success: dict | None = None) -> dict:
    tuners = {}
    for t, sc in scores.items():
        sc = np.array([np.inf if v is None else v for v in sc], dtype=float)
        ok = np.isfinite(sc) if success is None or t not in success else np.array(success[t])
        tuners[t] = robust.statistics(sc, np.isfinite(sc), ok)
    return {"runs": len(next(iter(scores.values()))), "tuners": tuners}


# ------------------------------------------------------------------------------ hand-made cells
def test_who_wins_ranks_success_then_completed_then_median_with_the_tie_rule():
    rob = {"steps": {
        "a": _cell({"x": [1.0, 2.0, 3.0], "y": [1.0, 2.015, 9.0], "z": [0.5, 0.5, None]}),
        "b": _cell({"x": [1.0, 2.0], "y": [1.0, 2.0]}, success={"x": [True, False]}),
        "c": _cell({"x": [4.0], "y": [4.05], "z": [3.0]})}}
    rows = {r["condition"]: r for r in standings.who_wins(rob)}
    # z has the lowest median (0.5) but lost a run; y's median 2.015 is within 1 % of x's 2.0: a tie
    assert rows["a"]["best"] == ["x", "y"] and rows["a"]["success"] == {"x": 3, "y": 3, "z": 2}
    assert rows["b"]["best"] == ["y"]                      # more successes beat an equal median
    assert rows["c"]["best"] == ["z"]                      # 4.05 / 3.0: no tie


def test_target_counts_lost_and_diverged_runs_and_judges_the_allowance():
    conds = standings.TARGET_CONDITIONS
    good = {c: [1.0] for c in conds}
    good["combined"] = [1.0] * 48 + [None, None]
    rob = {"steps": {c: _cell({"ga": [2.0] * len(good[c]), "robust": good[c]},
                              success={"ga": [c != "light"] * len(good[c])}) for c in conds}}
    t = standings.target(rob)
    assert t["robust"]["meets"] and not t["ga"]["meets"]
    assert t["robust"]["conditions"]["combined"] == {"runs": 50, "lost": 2, "diverged": 2}
    assert t["ga"]["conditions"]["light"] == {"runs": 1, "lost": 1, "diverged": 0}
    assert t["robust"]["nominal_vs_ga"] == pytest.approx(0.5)
    rob["steps"]["combined"] = _cell({"ga": [2.0] * 50, "robust": [1.0] * 47 + [None] * 3})
    assert not standings.target(rob)["robust"]["meets"]


def test_the_robust_integral_row_enters_the_target_table_and_its_sentences():
    conds = standings.TARGET_CONDITIONS
    rob = {"steps": {c: _cell({"ga": [2.0] * (50 if c == "combined" else 1),
                               "ibs-robust": [1.5] * (50 if c == "combined" else 1)},
                              success={"ibs-robust": [c != "weak-motor"] * (50 if c == "combined" else 1)})
                     for c in conds}}
    t = standings.target(rob)
    assert list(t) == ["ga", "ibs-robust"] and not t["ibs-robust"]["meets"]
    claims = standings.target_claims(t)
    assert claims["target"] == "rows meeting the robustness target: ga of 2 (ga, ibs-robust)"
    assert claims["target_ibs-robust"] == ("ibs-robust loses 1 of the 5 single-condition step runs (1 of 1 "
                                           "weak-motor) and 0 of 50 combined (0 diverged), at 0.75× the GA "
                                           "gains' nominal score")
    assert "integral BS, robust integral GA gains" in "\n".join(report._target({"target": t}))


# ------------------------------------------------------------------------------ the committed results
def test_committed_report_and_standings_are_functions_of_results_json():
    assert report.render(RES) == (OUT / "report.md").read_text()
    assert json.loads(json.dumps(standings.standings(RES))) == RES["standings"]
    assert "mjquad/compare/" not in (OUT / "report.md").read_text()
    for t in ("robust", "fuzzy-robust", "ibs", "ibs-fixed", "lqr", "se3"):
        for sset in ("helix", "steps"):
            # the default conditions: all but sensing (it flies in Python at every control step; its rows are
            # a study of their own, committed in docs/results/sensing: tests/test_sensing_real.py)
            assert set(RES["robust"][sset]) == set(robust.DEFAULT_CONDITIONS)
            assert all(t in cell["tuners"] for cell in RES["robust"][sset].values())


def _scores(cell, tuner):
    return np.array([np.inf if v is None else v for v in cell["tuners"][tuner]["scores"]])


def test_the_scheduler_keeps_and_loses_the_runs_the_claim_says():
    cell = RES["robust"]["steps"]["combined"]
    f, g = _scores(cell, "fuzzy"), _scores(cell, "ga")
    keeps, loses, lost = int(np.sum(np.isfinite(f) & ~np.isfinite(g))), int(np.sum(~np.isfinite(f) & np.isfinite(g))), \
        int(np.sum(~np.isfinite(g)))
    claim = RES["standings"]["claims"]["scheduler_combined"]
    assert f"keeps {keeps} of the {lost} runs" in claim and f"loses {loses} the GA" in claim


def test_fuzzy_on_the_helix_ties_yet_scores_higher_in_every_run_of_the_named_cells():
    claim = RES["standings"]["claims"]["fuzzy_helix"]
    named = re.search(r"of those \(([^)]*)\)", claim)
    named = named.group(1).split(", ") if named else []
    higher_everywhere = []
    for cond, cell in RES["robust"]["helix"].items():
        f, g = _scores(cell, "fuzzy"), _scores(cell, "ga")
        ratio = np.median(f / g)
        tie = abs(ratio - 1.0) <= verdict.TIE and cell["tuners"]["fuzzy"]["success"] == cell["tuners"]["ga"]["success"]
        if tie and np.all(f > g):
            higher_everywhere.append(cond)
    assert named == higher_everywhere
    # the multiplier: the stored time series of the nominal helix and every flight's max |mu - 1|
    mu = RES["robust"]["helix"]["nominal"]["mu"]["fuzzy"]
    series = np.array(mu["series"][0])
    assert series.shape[1] == 5 and series[-1, 0] >= RES["meta"]["helix_horizon"] - 0.2
    assert np.max(np.abs(series[:, 1:] - 1.0)) <= max(mu["max_dev"]) + 1e-12
    bound = float(re.search(r"within ([0-9.e-]+) of 1", claim).group(1))
    worst = max(max(c["mu"]["fuzzy"]["max_dev"]) for c in RES["robust"]["helix"].values())
    assert worst == pytest.approx(bound, rel=5e-3)


def test_the_integrator_difference_is_below_the_tie_threshold():
    it = RES["integrator"]
    rel = [abs(1 - r["rk4"] / r["implicitfast"]) for label, row in it.items() if label != "max_rel"
           for r in row.values()]
    assert len(rel) == 12 and max(rel) == pytest.approx(it["max_rel"]) and max(rel) <= verdict.TIE
    assert RES["meta"]["integrator"] == "implicitfast"


def test_the_study_page_quotes_the_computed_claims_and_tables():
    for key, sentence in RES["standings"]["claims"].items():
        assert sentence[1:] in STUDY, key           # the first letter may be capitalised
    md = (OUT / "report.md").read_text().splitlines()
    start = md.index("### Robustness target")
    table = [ln for ln in md[start:] if ln.startswith("| ")]
    n = 1 + len(RES["standings"]["target"])
    for line in table[:n]:
        assert " ".join(line.split()) in STUDY, line
    wins = md.index("### Who wins where")
    for line in [ln for ln in md[wins:start] if ln.startswith("| ")]:
        assert " ".join(line.split()) in STUDY, line
    assert f"largest relative ISE difference is {RES['integrator']['max_rel']:.2g}, below the 1 % tie" in STUDY
    wall = RES["meta"]["wall_time_s"]
    assert f"took **{wall:.0f} s on 2 cores**" in STUDY


def test_the_study_page_counts_of_the_helix_cells_iofl_loses_are_the_results():
    rows = [r for r in RES["verdicts"]["claim1"]["robust"] if r["set"] == "helix"]
    assert sum(r["outcome"] == "better" for r in rows) == 6 and "In the other six helix cells" in STUDY
    cells = {c: RES["robust"]["helix"][c]["tuners"]["iofl"] for c in ("weak-motor", "combined")}
    fails = {c: t["runs"] - t["success"] for c, t in cells.items()}
    diverged = sum(t["runs"] - t["completed"] for t in cells.values())
    assert (f"IOFL fails the 1 m tolerance in {fails['weak-motor']} of the 4 weak-motor and {fails['combined']} "
            f"of the 50 combined helix runs, {diverged} of those diverging") in STUDY


# ------------------------------------------------------------------------------------ every run can be flown again
def test_every_cell_stores_its_runs_draws_and_flight_scores():
    """results.json keeps each run's draw (the study's own condition_runs, bit for bit) and each flight's part
    of each tuner's run score (the run score is their sum, in flight order, bit for bit)."""
    seed, runs = SENSED["meta"]["seed"], SENSED["meta"]["runs"]
    for sset, conds in SENSED["robust"].items():
        for cond, cell in conds.items():
            drawn = robust.condition_runs(cond, runs, seed, flights=len(robust.SETS[sset]))
            assert [robust.run_of(d) for d in cell["draws"]] == drawn, (sset, cond)
            for tuner, t in cell["tuners"].items():
                assert len(t["flight_scores"]) == len(t["scores"]) == len(drawn)
                for parts, score in zip(t["flight_scores"], t["scores"]):
                    total = None if None in parts else 0.0
                    for p in [] if total is None else parts:     # in order (not sum(): 3.12's compensates)
                        total += p
                    assert total == score, (sset, cond, tuner)


@pytest.mark.parametrize("cell, run, scenarios", [
    ("steps/sensing/ga", 2, robust.STEP_SET),             # a whole step-set run, sensed
    ("helix/sensing/lqr", 1, ("helix",)),                 # a plain-numpy baseline on the helix
    ("steps/nominal/fuzzy-ibs-robust", 0, ("step-pitch",)),
    ("helix/nominal/iofl", 0, ("helix",)),
])
def test_fly_from_results_reflies_a_stored_run_bit_for_bit(tmp_path, capsys, cell, run, scenarios, assert_reflown):
    """fly.py --from-results docs/results/compare/results.json --cell SET/CONDITION/TUNER --run K [--scenario S]
    flies the stored draw with the study's controller: each flight's score equals the stored one bit for bit,
    and the flights of a run add up to its stored score (in another environment: within the flights' rounding
    bounds, conftest's assert_reflown)."""
    from mjquad.apps.fly import main
    scores, tol = [], 0.0
    for scen in scenarios:
        out = tmp_path / scen
        args = ["--from-results", str(SENSED_FILE), "--cell", cell, "--run", str(run), "--no-video",
                "--out", str(out)]
        code = main(args + ([] if scen == "helix" else ["--scenario", scen]))
        fr = json.loads((out / "summary.json").read_text())["from_results"]
        assert code == (0 if fr["reflown"]["status"] == "ok" else 1)
        tol += assert_reflown(fr, SENSED["meta"])
        assert fr["cell"] == cell and fr["run"] == run and fr["scenario"] == scen
        scores.append(fr["reflown"]["flight_score"])
        said = "the same bit for bit" if fr["same"] else "within the bound"
        assert said in capsys.readouterr().out
    sset, cond, tuner = cell.split("/")
    if len(scenarios) == len(robust.SETS[sset]):
        total = 0.0
        for s in scores:
            total += s
        assert abs(total - SENSED["robust"][sset][cond]["tuners"][tuner]["scores"][run]) <= tol


def test_a_reflown_flight_is_judged_by_the_environment_its_results_name(tmp_path, capsys):
    """In the results' own environment a re-flown score must match bit for bit (one ulp off is DIFFERENT); in
    another (here a provenance naming another numpy) it agrees within u N |J| (u = 64 eps, N physics steps)
    and the line names the difference; beyond the bound it is DIFFERENT with the bound and the environment."""
    from mjquad.apps.fly import main
    from mjquad.io import numeric_environment
    cell, run = "helix/nominal/iofl", 0

    def fly(score_shift: float | None, numpy: str | None) -> tuple[dict, str]:
        res = copy.deepcopy(SENSED)
        res["meta"]["provenance"] = {**res["meta"]["provenance"], **numeric_environment(),
                                     **({} if numpy is None else {"numpy": numpy})}
        scores = res["robust"]["helix"]["nominal"]["tuners"]["iofl"]["flight_scores"]
        if score_shift is not None:
            scores[run][0] = here + score_shift
        path = tmp_path / f"r{len(list(tmp_path.iterdir()))}.json"
        path.write_text(json.dumps(res))
        out = tmp_path / (path.stem + "-out")
        assert main(["--from-results", str(path), "--cell", cell, "--run", str(run), "--no-video",
                     "--out", str(out)]) == 0
        return json.loads((out / "summary.json").read_text())["from_results"], capsys.readouterr().out

    here = None
    fr, _ = fly(None, None)
    here = fr["reflown"]["flight_score"]
    eps = float(np.finfo(float).eps)
    fr, said = fly(0.0, None)
    assert fr["same"] and fr["agrees"] and fr["environment"] == [] and "the same bit for bit" in said
    fr, said = fly(float(np.spacing(here)), None)                    # one ulp, same environment
    assert not fr["same"] and not fr["agrees"] and "DIFFERENT" in said and "bound" not in said
    bound = fr["bound"]
    n = round(SENSED["meta"]["helix_horizon"] / SENSED["meta"]["physics_dt"])
    assert bound == pytest.approx(64 * eps * n * abs(here), rel=1e-12)
    fr, said = fly(0.5 * bound, "0.0.0")                              # another numpy, within the bound
    assert not fr["same"] and fr["agrees"] and fr["environment"][0].startswith("numpy 0.0.0 -> ")
    assert "within the bound" in said and "numpy 0.0.0 -> " in said
    fr, said = fly(2.0 * bound, "0.0.0")                              # another numpy, beyond it
    assert not fr["agrees"] and "DIFFERENT (bound" in said and "numpy 0.0.0 -> " in said


@pytest.mark.parametrize("args, words", [
    (["--cell", "steps/sensing/ga", "--run", "0"], "need --from-results"),
    (["--from-results", "RES", "--cell", "steps/sensing", "--run", "0"], "--cell must be SET/CONDITION/TUNER"),
    (["--from-results", "RES", "--cell", "steps/storm/ga", "--run", "0"], "no condition 'storm' in steps"),
    (["--from-results", "RES", "--cell", "steps/sensing/pid", "--run", "0"], "no tuner 'pid'"),
    (["--from-results", "RES", "--cell", "steps/sensing/ga", "--run", "3"], "--run must be a run index in [0, 2]"),
    (["--from-results", "RES", "--cell", "steps/sensing/ga", "--run", "0"], "--scenario must name the flight"),
    (["--from-results", "RES", "--cell", "helix/sensing/ga", "--run", "0", "--tuner", "fuzzy"], "drop --tuner"),
    (["--from-results", "RES", "--cell", "helix/sensing/ga", "--run", "0", "--mass-scale", "2"],
     "drop the perturbation options"),
    (["--from-results", "RES", "--cell", "helix/sensing/ga"], "needs --cell SET/CONDITION/TUNER and --run K"),
])
def test_fly_from_results_refuses_bad_input_in_one_line(tmp_path, capsys, args, words):
    from mjquad.apps.fly import main
    args = [str(SENSED_FILE) if a == "RES" else a for a in args]
    assert main([*args, "--no-video", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("fields, cell", [(("k_robust",), "helix/nominal/robust"),
                                          (("k_ibs", "integral_ibs"), "helix/nominal/fuzzy-ibs-robust")])
def test_fly_from_results_refuses_a_tuner_whose_gains_the_results_lack(tmp_path, capsys, fields, cell):
    """A results.json whose cell keeps a robust tuner while its meta.config has no such gains (None) is bad
    input: exit 2 and one line naming the missing gains, not a traceback."""
    from mjquad.apps.fly import main
    res = copy.deepcopy(SENSED)
    for field in fields:
        res["meta"]["config"][field] = None
    path = tmp_path / "results.json"
    path.write_text(json.dumps(res))
    code = main(["--from-results", str(path), "--cell", cell, "--run", "0", "--no-video",
                 "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "the study has no" in err and "gains" in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("which", ["robust", "ibs-robust"])
def test_a_study_without_robust_gains_says_so_when_asked_for_them(which):
    from mjquad.errors import InputError
    from mjquad.study.study import StudyConfig
    cfg = StudyConfig(k=(1.0,) * 8)
    with pytest.raises(InputError, match=f"the study has no {which} gains"):
        cfg.gains(which)
    if which == "ibs-robust":
        with pytest.raises(InputError, match="the study has no ibs-robust gains"):
            cfg.integral_gains(which)
