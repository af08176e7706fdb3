"""The analytic-vs-MuJoCo cross-check (mjquad.verify.crosscheck) and its script.

Oracles: the printed numbers of MODEL_AND_CONTROL.md §8 for the closed forms the cases use; perturbed MJCF
files that the cases must reject; the first-order error law that the implicitfast tolerances rely on; the
script's exit codes and JSON document.
"""
from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

from mjquad import DEFAULT_MODEL
from mjquad.errors import ModelError
from mjquad.vehicle.params import QuadParams
from mjquad.verify import crosscheck

ROOT = Path(__file__).resolve().parent.parent


def _script():
    spec = importlib.util.spec_from_file_location("crosscheck_script", ROOT / "scripts" / "crosscheck.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def results():
    return crosscheck.run_all()


@pytest.fixture(scope="module")
def by_name(results):
    return {r.name: r for r in results}


@pytest.fixture(scope="module")
def rk4_defect():
    """MuJoCo 3's RK4 attitude error bound along each manoeuvre, rad (0.0 on MuJoCo 4)."""
    ctx = crosscheck._Context(None)
    return {man.name: crosscheck.rk4_attitude_defect(crosscheck._fly(ctx, "exact", man, True, None, 1)[0],
                                                     ctx.h, ctx.h)
            for man in (crosscheck.SMALL, crosscheck.LARGE)}


def _variant(tmp_path: Path, old: str, new: str, count: int = 1) -> Path:
    text = DEFAULT_MODEL.read_text()
    assert text.count(old) >= count, old
    path = tmp_path / "variant.xml"
    path.write_text(text.replace(old, new, count))
    return path


# --- the run on the default vehicle ----------------------------------------------------------------------
def test_every_case_passes_with_a_finite_error_below_a_positive_tolerance(results):
    assert len(results) >= 10
    for r in results:
        assert math.isfinite(r.max_error) and r.max_error >= 0, r
        assert math.isfinite(r.tolerance) and r.tolerance > 0, r
        assert r.max_error <= r.tolerance, r
        assert r.passed, r


def test_case_names_cover_the_brief(results):
    names = [r.name for r in results]
    assert len(set(names)) == len(names)
    for row in ("hover_level", "roll_diff", "roll_delta", "pitch_diff", "yaw_diff", "tilt_theta", "tilt_phi",
                "tilt_phi_yaw"):
        assert f"{row}_linear" in names and f"{row}_angular" in names
    assert {"mixer_inverse", "wrench_force", "wrench_torque"} <= set(names)
    gyro = [n for n in names if "gyro" in n]
    assert any("pitch_rate" in n for n in gyro) and any("roll_rate" in n for n in gyro)
    assert any("gyro_off" in n for n in gyro)
    traj = [n for n in names if n.startswith("traj_")]
    for needle in ("rk4_ideal", "implicitfast_ideal", "implicitfast_lagged", "rk4_lagged", "paper", "large"):
        assert any(needle in n for n in traj), needle
    units = {r.unit for r in results}
    assert units <= {"m/s^2", "rad/s^2", "ratio", "N", "N m", "rad/s", "rad", "m"}


def test_the_default_vehicle_runs_every_case(results):
    """Skipping is for airframes a case does not apply to; the default vehicle has rotor bodies,
    lagged motors and a diagonal inertia, so all 39 cases run, in the order of crosscheck.CASES."""
    assert [r.name for r in results] == [c.name for c in crosscheck.CASES] and len(results) == 39
    assert not any(r.skipped for r in results)
    assert crosscheck.counts(results) == {"passed": 39, "failed": 0, "skipped": 0}


def test_tolerances_are_tight_where_the_models_coincide(by_name, rk4_defect):
    """Same equations: accelerations at round-off, RK4 trajectories at the armature level, plus, on MuJoCo 3,
    the Magnus term its RK4 drops (crosscheck.MUJOCO_RK4_ORDER): up to (h^2/12) int |w x dw/dt| dt, 3.3e-8 rad
    on the small manoeuvre (measured 2.6e-8 on 3.17.0, against 2.8e-11 on 4.0.1)."""
    for name, r in by_name.items():
        if name.endswith(("_linear", "_angular")) or name.startswith("wrench"):
            assert r.tolerance < 1e-11, r
    for man in ("small", "large"):
        r = by_name[f"traj_{man}_rk4_ideal_attitude"]
        assert r.max_error <= 1e-8 + rk4_defect[man], (r, rk4_defect[man])
        assert r.tolerance < 1e-8 + 2 * rk4_defect[man], (r, rk4_defect[man])
    assert by_name["traj_small_implicitfast_lagged_rotors"].tolerance < 1e-9  # same discretisation of the lag


def test_first_order_tolerance_matches_the_observed_error(by_name):
    """implicitfast vs exact RK4: the error is what the Richardson estimate says, not far below it."""
    for q in ("attitude", "position"):
        r = by_name[f"traj_small_implicitfast_ideal_{q}"]
        assert 0.8 / crosscheck.MARGIN < r.max_error / r.tolerance <= 1.0, r


def test_the_paper_model_really_differs_and_the_difference_is_predicted(by_name, rk4_defect):
    raw = by_name["traj_small_rk4_ideal_paper_attitude"]
    assert raw.max_error > 1e-3  # O(A^2) at A ~ 0.09 rad, open loop
    exact = by_name["traj_small_rk4_ideal_attitude"]
    assert rk4_defect["small"] < 1e-5 * raw.max_error  # MuJoCo 3's RK4 defect does not blur the difference
    assert exact.max_error < 1e-6 * raw.max_error + rk4_defect["small"]
    ident = by_name["traj_small_rk4_ideal_paper_kinematics"]
    assert ident.max_error < 1e-4 * raw.max_error


def test_lagged_rk4_rotors_differ_from_the_analytic_lag_at_first_order(by_name):
    """MuJoCo RK4's activation is not the exact filter (module doc): visible, and within its h-estimate."""
    r = by_name["traj_small_rk4_lagged_rotors"]
    assert r.max_error > 1e-2  # rad/s
    x = 1e-3 / 0.02
    g_exact, g_rk4 = crosscheck.activation_gain(x, "implicitfast"), crosscheck.activation_gain(x, "rk4")
    assert g_exact == pytest.approx(1 - math.exp(-x), rel=1e-15)
    assert abs(g_rk4 / g_exact - 1) > 0.02  # ~x/2
    # the motor_lag_rk4 case tells the two gains apart by many orders of magnitude
    p = QuadParams.from_mjcf()
    a0, c, k = (0.5 * p.hover_speed) ** 2, (1.5 * p.hover_speed) ** 2, np.arange(1, 61)
    gap = np.max(np.abs(np.sqrt(c + (a0 - c) * (1 - g_rk4) ** k) - np.sqrt(c + (a0 - c) * (1 - g_exact) ** k)))
    assert gap > 1e6 * by_name["motor_lag_rk4"].tolerance


def test_json_document(results):
    doc = json.loads(json.dumps(crosscheck.to_json(results), allow_nan=False))
    assert list(doc) == ["cases", "summary"] and len(doc["cases"]) == len(results)
    assert doc["summary"] == {"passed": len(results), "failed": 0, "skipped": 0}
    for entry, r in zip(doc["cases"], results):
        assert {"name", "max_error", "tolerance", "passed", "skipped", "status"} <= set(entry)
        assert entry["name"] == r.name and entry["passed"] is True and entry["status"] == "passed"
        assert entry["max_error"] == r.max_error and entry["tolerance"] == r.tolerance


def test_table_has_a_row_per_case_with_units(results):
    lines = crosscheck.format_table(results).splitlines()
    assert len(lines) == len(results) + 1
    for line, r in zip(lines[1:], results):
        assert line.startswith(r.name) and line.count(r.unit) >= 2 and line.rstrip().endswith("yes")


# --- closed forms against the printed §8 numbers ---------------------------------------------------------
@pytest.mark.parametrize("name, lin, ang, digits", [
    ("hover_level", (0, 0, 0), (0, 0, 0), 12),
    ("roll_diff", (0, 0, 0.009631), (8.66483, 0, -0.011538), 5),
    ("roll_delta", (0, 0, 0), (3.83947, 0, 0), 5),
    ("pitch_diff", (0, 0, 0.009631), (0, 8.66483, 0.011538), 5),
    ("yaw_diff", (0, 0, 0.019262), (0, 0, 1.04159), 5),
    ("gyro_yaw_diff_pitch_rate", (0, 0, 0.019262), (0.32, 0, 1.04159), 5),
    ("gyro_yaw_diff_roll_rate", (0, 0, 0.019262), (0, -0.32, 1.04159), 5),
    ("gyro_off_pitch_rate", (0, 0, 0.019262), (0, 0, 1.04159), 5),
    ("tilt_theta", (0.979366, 0, -0.049009), (0, 0, 0), 6),
    ("tilt_phi", (0, -0.979366, -0.049009), (0, 0, 0), 6),
    ("tilt_phi_yaw", (0.979366, 0, -0.049009), (0, 0, 0), 6),
])
def test_closed_forms_reproduce_section_8(name, lin, ang, digits):
    p = QuadParams.from_mjcf()
    got_lin, got_ang = crosscheck.expected_accelerations(name, p)
    np.testing.assert_allclose(got_lin, lin, rtol=0, atol=0.6 * 10.0 ** -digits)
    np.testing.assert_allclose(got_ang, ang, rtol=0, atol=0.6 * 10.0 ** -digits)


# --- the cases catch a wrong vehicle ---------------------------------------------------------------------
def test_a_tilted_rotor_thrust_is_refused_before_any_case_runs(tmp_path):
    # a site rotated by 0.01 rad gives its thrust an x part: the vehicle reader refuses it
    path = _variant(tmp_path, '<site name="hub1" pos="-0.23 0 0"', '<site name="hub1" pos="-0.23 0 0" euler="0.01 0 0"')
    with pytest.raises(ModelError, match="rotor1.*z axis"):
        crosscheck.run_all(path, names=["hover_level_linear", "wrench_force"])


def test_a_small_rotor_armature_fails_the_armature_budget(tmp_path):
    path = _variant(tmp_path, 'armature="1000"', 'armature="1"', count=4)
    res = {r.name: r for r in crosscheck.run_all(path, names=["rotor_armature", "yaw_diff_angular"])}
    arm, yaw = res["rotor_armature"], res["yaw_diff_angular"]
    assert not arm.passed and arm.max_error == pytest.approx(4 * 6e-5 ** 2 / (1 + 6e-5) / 1.3e-2, rel=1e-6)
    assert yaw.passed  # the acceleration case predicts the armature factor exactly, whatever A is


# --- the script ------------------------------------------------------------------------------------------
def test_script_runs_writes_json_and_exits_0(results, tmp_path, capsys, monkeypatch):
    """The script on the default vehicle (its cases: the module's run of the same vehicle, checked above)."""
    monkeypatch.setattr(crosscheck, "run_all", lambda model=None: results)
    out = tmp_path / "cc.json"
    code = _script().main(["--json", str(out)])
    stdout = capsys.readouterr().out
    assert code == 0
    doc = json.loads(out.read_text())
    n = len(doc["cases"])
    assert n >= 10 and all(c["passed"] for c in doc["cases"])
    assert doc["summary"] == {"passed": n, "failed": 0, "skipped": 0}
    assert doc["neglected"]["products"] == [0.0, 0.0, 0.0] and doc["neglected"]["attitude_rad"] == 0.0
    last = stdout.strip().splitlines()[-1]
    assert last.startswith(f"{n}/{n} cases passed, 0 failed, 0 skipped") and "worst error/tolerance" in last
    assert "nothing neglected" in stdout
    assert list(tmp_path.iterdir()) == [out]  # no temporary file left behind


def test_script_exits_1_when_a_case_fails(monkeypatch, capsys):
    bad = crosscheck.CaseResult("fake", 2.0, 1.0, "rad", False, "")
    ok = crosscheck.CaseResult("fine", 0.5, 1.0, "m", True, "")
    skip = crosscheck.CaseResult("other", float("nan"), float("nan"), "m", False, "does not apply", skipped=True)
    monkeypatch.setattr(crosscheck, "run_all", lambda model=None: [ok, bad, skip])
    assert _script().main([]) == 1
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith("1/2 cases passed, 1 failed, 1 skipped") and "fake" in last and "2" in last


@pytest.mark.parametrize("content", [None, "this is not xml", "<mujoco><worldbody/></mujoco>"])
def test_script_bad_model_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, content):
    model = tmp_path / "model.xml"
    if content is not None:
        model.write_text(content)
    out = tmp_path / "out" / "cc.json"
    out.parent.mkdir()
    code = _script().main(["--model", str(model), "--json", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "model.xml" in err
    assert not any(out.parent.iterdir())


def test_script_unwritable_json_exits_2(tmp_path, capsys):
    code = _script().main(["--json", str(tmp_path / "missing_dir" / "cc.json")])
    assert code == 2 and "missing_dir" in capsys.readouterr().err


def test_script_help(capsys):
    with pytest.raises(SystemExit) as exc:
        _script().main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "--json" in text and "--model" in text
