"""The README as the front page, and the Python examples of the README and of the guide pages run as written.

The README: at most 250 lines; every link resolves to a file of the clone; every number in its prose and
its results table is the stored one (docs/results/compare/results.json, pyproject.toml) or a name (SE(3),
Figs. 2-4); no dates of runs and no words about how mjquad is developed. Its examples: the controller of
"Your own controller" climbs the 1 m step, the environment's expert episode succeeds. The guide pages'
examples: the built-in controller flying from Python (helix position RMS under 5 cm, every metric of the
tracked channels present), the linear-analysis example (the GA gains' delay margin at the roll hold, below
2 ms), the Environments example (the expert's hover episode succeeds; the Gymnasium and vector envs)."""
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
PAGES = ("README.md", "docs/guide/flying.md", "docs/guide/linear.md", "docs/guide/environments.md",
         "docs/guide/controllers.md")
BLOCKS = [(page, i, block) for page in PAGES
          for i, block in enumerate(re.findall(r"```python\n(.*?)```", (ROOT / page).read_text(), flags=re.DOTALL))
          if "--8<--" not in block]                  # snippets: the examples, run by tests/test_examples.py
RESULTS = json.loads((ROOT / "docs" / "results" / "compare" / "results.json").read_text())
ESTIMATION = json.loads((ROOT / "docs" / "results" / "estimation" / "validation.json").read_text())
SENSING = json.loads((ROOT / "docs" / "results" / "sensing" / "results.json").read_text())["standings"]["sensing"]
VALIDATION = json.loads((ROOT / "docs" / "results" / "validation" / "validation.json").read_text())["pooled"]
CLOSED = json.loads((ROOT / "docs" / "results" / "closed_loop" / "validation.json").read_text())["closed_loop"]


def prose(text: str) -> str:
    """The text without code blocks, inline code and link targets: what a reader reads as words."""
    text = re.sub(r"```.*?```", " ", text, flags=re.DOTALL)
    text = re.sub(r"`[^`]*`", " ", text)
    text = re.sub(r"\]\([^)]*\)", "]", text)
    return text


def test_the_readme_is_a_front_page():
    assert len(README.splitlines()) <= 250
    words = prose(README).lower()
    for banned in ("session", "trial", "this round", "issue", "review", "we measured", "earlier run"):
        assert banned not in words, banned
    assert not re.search(r"\b20\d\d-\d\d-\d\d\b", README)           # no dates of runs
    for heading in ("## The two commands", "### Fly and tune", "### Your own controller", "### Your own airframe",
                    "### An environment and a policy", "## Results", "## Documentation"):
        assert heading in README, heading


def test_every_link_of_the_readme_resolves():
    targets = re.findall(r"\]\(([^)#\s]+)", README)
    assert len(targets) > 15
    for target in targets:
        assert (ROOT / target).exists(), target


def _results_numbers() -> dict[str, str]:
    """Each number of the README's results, as the README prints it, from results.json."""
    c1 = RESULTS["verdicts"]["claim1"]["same"]["default"]["phi"]
    c2 = RESULTS["verdicts"]["claim2"]["rows"]["default"]
    target = RESULTS["standings"]["target"]
    combined = {k: target[k]["conditions"]["combined"] for k in ("ga", "robust", "ibs-robust")}
    stored = json.loads((ROOT / "docs/results/bench/batch.json").read_text())["batch"]
    anchors = json.loads((ROOT / "docs/results/bench/anchors.json").read_text())
    sps = anchors["gym-pybullet-drones"]["single_drone_steps_per_s"]
    spaced = lambda x: f"{round(x):,}".replace(",", " ")  # noqa: E731
    assert all(c["runs"] == 50 for c in combined.values())
    bt = ESTIMATION["by_type"]
    gap = {t: bt[t]["ekf"]["roll_pitch_rmse_rad"] - bt[t]["onboard"]["roll_pitch_rmse_rad"] for t in bt}
    helix = [r["ratio"] for r in SENSING["helix"].values()]
    steps = [r["ratio"] for r in SENSING["steps"].values()]
    assert all(r["sensing_lost"] == 0 for r in SENSING["helix"].values())
    hz, rot = VALIDATION["horizons"], VALIDATION["rotation"]
    types, flights, band = CLOSED["types"], CLOSED["flights"], CLOSED["ratio_band"]
    in_band = {side: sum(t[side]["all_in_band"] for t in types.values()) for side in ("model", "model_calibrated")}
    lit_failed = sum(e["baseline"]["calibrated"]["flown"] < 1 for e in flights.values())
    ramps = {k: e["calibrated"]["ratio"] for k, e in flights.items() if e["trajectory_type"] == "linear_ramp"}
    ramp_out = [(k, r) for k, r in ramps.items() if not band[0] <= r <= band[1]]
    return {
        "closed loop": (f"(each of {len(flights)} NanoBench flights' setpoints flown closed loop by the controller it "
                        f"used) | on {in_band['model']} of {len(types)} controller and trajectory rows every flight's "
                        f"simulated / real tracking-error ratio lies in [{band[0]}, {band[1]}]; on "
                        f"{in_band['model_calibrated']} of {len(types)} with each flight's take-off calibration | the "
                        f"linear ramps stay out by {len(ramp_out)} of their {len(ramps)} flights (`{ramp_out[0][0]}`, "
                        f"ratio {ramp_out[0][1]:.2f}); the literature model, "
                        f"calibrated alike, fails on {lit_failed} of the {len(flights)} flights"),
        "real flights": (f"on {VALIDATION['flights']} held-out NanoBench flights) | "
                         f"the translational model beats constant velocity, the rotation does not; none of the four goals is met | "
                         f"with the attitude held to Vicon's, position RMSE at 0.5 s "
                         f"{hz['0.5']['translational_only']['position_rmse_m']:.4f} m against "
                         f"{hz['0.5']['baseline_constant_velocity']['position_rmse_m']:.4f} m for constant velocity; "
                         f"open loop, attitude RMSE at 0.25 s {hz['0.25']['attitude_rmse_rad']:.4f} rad against "
                         f"{hz['0.25']['baseline_constant_velocity']['attitude_rmse_rad']:.4f} rad for a constant rate: "
                         f"the motors' slow roll and pitch moments show in the motion with a slope of "
                         f"{rot['slow_moment_slope'][0]:.3f} and {rot['slow_moment_slope'][1]:.3f}, where the model says 1"),
        "what sensing costs": (f"helix position ISE ×{min(helix):.3g} to ×{max(helix):.2g}, unit steps within "
                               f"{max(abs(1 - r) for r in steps) * 100:.1f} %"),
        "estimators on real flights": (f"on {sum(g <= 0 for g in gap.values())} of {len(bt)} flight types | worse by "
                                       f"up to {max(gap.values()) * 1e3:.1f} mrad"),
        "claim 1 verdict": RESULTS["verdicts"]["claim1"]["status"],
        "back-stepping roll ISE": f"roll step ISE {c1['a']:.4g} against {c1['b']:.4g} with the same numbers",
        "its margin": f"({c1['margin'] * 100:.1f} % lower)",
        "mapped identity": f"the flights differ by {RESULTS['identity']['default']['max_state_diff']:.2g}",
        "claim 2 verdict": "| " + RESULTS["verdicts"]["claim2"]["status"]["default"] + " |",
        "fuzzy on roll": f"ISE {c2['phi']['margin'] * 100:.1f} % lower on roll",
        "fuzzy on z": f"{-c2['z']['margin'] * 100:.1f} % higher on z",
        "runs": f"({combined['ga']['runs']} seeded runs",
        "lost": (f"runs lost: GA gains {combined['ga']['lost']}, robust GA gains {combined['robust']['lost']}, "
                 f"robust integral gains {combined['ibs-robust']['lost']}, at "
                 f"{target['ibs-robust']['nominal_vs_ga']:.3g}× the GA gains' nominal ISE"),
        "batch speed": f"at {spaced(stored['vehicle_steps_per_s_per_core'])} closed-loop vehicle-steps per second per core",
        "gym-pybullet-drones": f"gym-pybullet-drones {spaced(min(sps.values()))} to {spaced(max(sps.values()))} steps",
        "crazyflow": (f"Crazyflow close to {spaced(anchors['crazyflow']['gpu_steps_per_s'])} per second of its own JAX "
                      f"dynamics on a GPU with {spaced(1_000_000)} worlds"),
        "rotorpy": "RotorPy no rate" if anchors["rotorpy"]["published_steps_per_s"] is None else "RotorPy",
    }


def test_the_readme_results_are_the_stored_ones():
    assert RESULTS["verdicts"]["claim2"]["status"]["default"] == "holds partly"
    for what, text in _results_numbers().items():
        assert text in README, (what, text)
    assert RESULTS["standings"]["target"]["ibs-robust"]["meets"]
    # the ideal plant gives the same verdicts
    assert RESULTS["verdicts"]["claim2"]["status"]["ideal"] == RESULTS["verdicts"]["claim2"]["status"]["default"]


def test_every_number_in_the_readme_is_backed():
    """Every number a reader reads in the README is a stored result (checked above), the supported Pythons
    (pyproject.toml), or part of a name or a shape (SE(3), Figs. 2-4, (N, 12))."""
    pyproject = (ROOT / "pyproject.toml").read_text()
    low, high = re.search(r'requires-python = ">=(3\.\d+),<3\.(\d+)"', pyproject).groups()
    assert f"Any of Python {low} to 3.{int(high) - 1} works" in " ".join(README.split())
    backed = " ".join(_results_numbers().values())
    names = {"3": "SE(3)", "2": "Figs. 2–4", "4": "Figs. 2–4", "10": "Figs. 10–12", "12": "Figs. 10–12, (N, 12)",
             "6": "(N, 6, 3)", "1": "1 rad or 1 m", "20": "the 20 ms motor lag", "500": "500 Hz control",
             "0.002": "--delay 0.002 (code)", "3.10": "Python", "3.13": "Python", "5": "the five minutes"}
    text = prose(README)
    for number in re.findall(r"(?<![\w.])\d+(?:\.\d+)?(?:e-\d+)?", text):
        assert number in names or number in backed, number


@pytest.mark.parametrize("page, i, block", BLOCKS, ids=[f"{p}:{i}" for p, i, _ in BLOCKS])
def test_python_example_runs(capsys, monkeypatch, page, i, block):
    monkeypatch.chdir(ROOT)                          # the examples' commands run from the clone
    namespace = {}
    exec(compile(block, f"{page} block {i}", "exec"), namespace)  # noqa: S102 - the page's own code
    out = capsys.readouterr().out
    if "envs.load(" in block:                        # an environment's expert episode, to its end
        assert namespace["ts"].last() and namespace["env"].task.success
        if "gymnasium.make(" in block:
            assert namespace["g"].unwrapped.fleet.spec.name == "track-helix" and namespace["v"].num_envs == 64
        else:
            assert float(out.split()[0]) > 0.8 * 500   # the hover episode's return: 500 steps, at most 1 each
        return
    if "from mjquad.analysis import linear" in block:   # the margins example: the GA gains' roll hold
        margin_ms = float(out.split()[0])            # printed in ms; below the 2 ms that loses it
        assert margin_ms == pytest.approx(namespace["result"]["roll 1 rad"]["delay_margin_s"] * 1e3, abs=0.005)
        assert 0 < margin_ms < 2.0
        return
    from mjquad import flight_metrics
    log = namespace["log"]
    status, value = out.split()[:2]
    assert status == log.status == "ok"
    m = flight_metrics(log)
    if "class HoverPD" in block:                     # the README's own controller climbs the 1 m step
        assert float(value) == log.state[-1, 6] and abs(float(value) - log.reference[-1, 3, 0]) < 0.001
        assert log.reference[-1, 3, 0] - log.state[0, 6] == pytest.approx(1.0)       # from 1 m to 2 m
        return
    assert float(value) == m["position_rms_m"] < 0.05
    for ch in ("psi", "z", "x", "y"):
        assert all(v is not None for k, v in m["metrics"][ch].items() if k in ("ise", "iae", "rms", "max_abs")), ch


def test_the_pages_have_their_examples():
    pages = {page for page, _, _ in BLOCKS}
    assert pages == {"README.md", "docs/guide/flying.md", "docs/guide/linear.md", "docs/guide/environments.md"}
    assert any("class HoverPD" in b for _, _, b in BLOCKS)
