"""The open lab from the outside: registries with register(), one factory for plants and controllers, a
user's controller through fly.py (module:Class), provenance in every output, a light top-level import."""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import mjquad
from mjquad import factory
from mjquad.apps.fly import main as fly_main
from mjquad.errors import InputError
from mjquad.tuning import tuners

ROOT = Path(__file__).resolve().parent.parent

USER_MODULE = textwrap.dedent('''
    import numpy as np
    from mjquad import Command


    class HoverPD:
        """Holds the reference's x, y, z, psi with a PD on position and attitude (plain numpy)."""

        name = "hover-pd"

        def __init__(self, params):
            self.m, self.g = params.mass, params.g
            self.J = np.array([params.Ixx, params.Iyy, params.Izz])
            self.times = []

        def reset(self, n_vehicles, *, dt):
            self.n, self.dt = n_vehicles, dt

        def compute(self, t, X, ref):
            self.times.append(t)
            p, v = X[:, [8, 10, 6]], X[:, [9, 11, 7]]
            a = ref[:, [4, 5, 3], 2] + 4.0 * (ref[:, [4, 5, 3], 0] - p) + 3.0 * (ref[:, [4, 5, 3], 1] - v)
            a[:, 2] += self.g
            c, s = np.cos(X[:, 4]), np.sin(X[:, 4])
            fwd, left = c * a[:, 0] + s * a[:, 1], -s * a[:, 0] + c * a[:, 1]
            att = np.stack([np.arctan2(-left, np.hypot(fwd, a[:, 2])), np.arctan2(fwd, a[:, 2]), ref[:, 2, 0]], 1)
            e = att - X[:, [0, 2, 4]]
            tau = self.J * (150.0 * e - 25.0 * X[:, [1, 3, 5]])
            return Command(wrench=np.column_stack([self.m * np.linalg.norm(a, axis=1), tau]))


    class NotAController:
        def __init__(self, params):
            pass
''')


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "my_lab_controllers.py").write_text(USER_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("my_lab_controllers", None)
    yield "my_lab_controllers"
    sys.modules.pop("my_lab_controllers", None)


# --------------------------------------------------------------------------------------------- registries
def test_scenario_registry_register_as_decorator_and_call():
    from mjquad.references import SCENARIOS, Scenario, get_scenario, register, scenario_names

    @register("test-hover-2m")
    def hover_2m() -> Scenario:
        base = get_scenario("hover")
        x0 = np.array(base.initial_state)
        x0[6] = 2.0
        return Scenario("test-hover-2m", "hover at 2 m", mjquad.references.ChannelReference(z=2.0), 2.0, x0, True)

    try:
        assert "test-hover-2m" in scenario_names() and SCENARIOS["test-hover-2m"] is hover_2m
        sc = get_scenario("test-hover-2m")
        log = mjquad.simulate(mjquad.MujocoPlant(), mjquad.BacksteppingController(mjquad.MujocoPlant().params), sc)
        assert log.ok and abs(log.state[-1, 6] - 2.0) < 1e-6
        with pytest.raises(InputError, match="already registered"):
            register("test-hover-2m", lambda: None)
        register("test-hover-2m", hover_2m, replace=True)
        register("test-bad", lambda: 42)
        with pytest.raises(InputError, match="not a Scenario"):
            get_scenario("test-bad")
    finally:
        for name in ("test-hover-2m", "test-bad"):
            if name in SCENARIOS:
                SCENARIOS.unregister(name)
    assert "test-hover-2m" not in scenario_names()


@pytest.mark.parametrize("bad", ["", " x", "a:b", 3, None])
def test_registry_names_are_checked(bad):
    with pytest.raises(InputError):
        mjquad.register_controller(bad, object)


def test_registry_refuses_a_non_callable_and_lists_names_for_unknown():
    with pytest.raises(InputError, match="callable"):
        mjquad.register_scenario("test-x", 3)
    with pytest.raises(InputError, match="backstepping, iofl"):
        mjquad.CONTROLLERS.get("nope")


def test_a_registered_user_controller_flies_through_fly_py(tmp_path, user_module, capsys):
    import importlib
    cls = importlib.import_module(user_module).HoverPD
    mjquad.register_controller("test-hover-pd", cls)
    try:
        code = fly_main(["--controller", "test-hover-pd", "--scenario", "hover", "--duration", "1", "--no-video",
                         "--out", str(tmp_path / "o")])
        assert code == 0, capsys.readouterr().err
        s = json.loads((tmp_path / "o" / "summary.json").read_text())
        assert s["status"] == "ok" and s["path"] == "contract" and s["config"]["controller"] == "test-hover-pd"
        assert s["metrics"]["z"]["rms"] is not None and s["metrics"]["z"]["rms"] < 1e-3
    finally:
        mjquad.CONTROLLERS.unregister("test-hover-pd")


def test_a_user_controller_registered_over_a_built_in_name_flies_with_its_own_summary(tmp_path, user_module,
                                                                                       capsys):
    """A user's class registered in place of integral-backstepping (replace=True) is the user's controller:
    it flies, and the summary records no integral gains (the built-in's) instead of failing on them."""
    import importlib
    cls = importlib.import_module(user_module).HoverPD
    builtin = mjquad.CONTROLLERS["integral-backstepping"]
    mjquad.register_controller("integral-backstepping", cls, replace=True)
    try:
        code = fly_main(["--controller", "integral-backstepping", "--scenario", "hover", "--duration", "0.5",
                         "--no-video", "--out", str(tmp_path / "o")])
        assert code == 0, capsys.readouterr().err
        s = json.loads((tmp_path / "o" / "summary.json").read_text())
        assert s["status"] == "ok" and s["path"] == "contract"
        assert s["config"]["integral_gains"] is None and s["config"]["position_gains"] is None
    finally:
        mjquad.register_controller("integral-backstepping", builtin, replace=True)
    assert mjquad.CONTROLLERS["integral-backstepping"] is builtin


def test_tuner_registry_feeds_fly(tmp_path, capsys):
    seen = []

    def doubled(gains_file=None):
        base = tuners.tuned_gains("fixed")
        seen.append(gains_file)
        return tuners.Tuning(2.0 * base.k, source="twice the hand-tuned gains")

    tuners.register_tuner("test-doubled", doubled)
    try:
        code = fly_main(["--tuner", "test-doubled", "--scenario", "hover", "--duration", "0.5", "--no-video",
                         "--out", str(tmp_path / "o")])
        assert code == 0, capsys.readouterr().err
        s = json.loads((tmp_path / "o" / "summary.json").read_text())
        assert s["config"]["gains_source"] == "twice the hand-tuned gains"
        from mjquad.controllers.gains import DEFAULT_BACKSTEPPING
        np.testing.assert_allclose(s["config"]["base_gains"], 2.0 * np.array(DEFAULT_BACKSTEPPING))
        assert seen == [None]
    finally:
        tuners.TUNERS.unregister("test-doubled")


# ---------------------------------------------------------------------------------- module:Class on fly.py
def test_fly_flies_a_user_controller_module_class(tmp_path):
    (tmp_path / "my_lab_controllers.py").write_text(USER_MODULE)
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "fly.py"), "--controller",
                           "my_lab_controllers:HoverPD", "--scenario", "helix", "--no-video", "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, env=env, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["status"] == "ok" and s["path"] == "contract"
    assert s["position_rms_m"] < 0.05
    for ch in ("psi", "z", "x", "y"):
        assert None not in (s["metrics"][ch]["ise"], s["metrics"][ch]["rms"]), ch
    assert {"summary.json", "flight.npz", "tracking.png"} <= {p.name for p in (tmp_path / "out").iterdir()}


@pytest.mark.parametrize("spec, message", [
    ("no_such_module_xyz:Thing", "cannot import module"),
    ("my_lab_controllers:Missing", "has no attribute"),
    ("my_lab_controllers:NotAController", "is not a controller"),
    ("my_lab_controllers:", "expected 'module:attribute'"),
])
def test_bad_user_controllers_are_input_errors(tmp_path, user_module, capsys, spec, message):
    code = fly_main(["--controller", spec, "--scenario", "hover", "--no-video", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()


def test_tuner_options_are_refused_for_a_user_controller(tmp_path, user_module, capsys):
    code = fly_main(["--controller", f"{user_module}:HoverPD", "--tuner", "fuzzy", "--no-video", "--out",
                     str(tmp_path / "o")])
    assert code == 2 and "built-in" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------------ factory
def test_factory_plants_and_presets():
    p = factory.make_plant("ideal", n_vehicles=2)
    assert isinstance(p, mjquad.MujocoPlant) and p.ideal and p.n_vehicles == 2
    a = factory.make_plant("analytic-ideal")
    assert isinstance(a, mjquad.AnalyticPlant) and a.ideal
    assert factory.default_control_rate(p, True) == pytest.approx(1.0 / p.timestep)
    assert factory.default_control_rate(p, False) == 500.0
    with pytest.raises(InputError, match="plant must be one of"):
        factory.make_plant("gazebo")


@pytest.mark.parametrize("kind", ["dir", "missing", ""])
def test_model_paths_are_checked_with_the_right_words(tmp_path, kind):
    path = {"dir": tmp_path, "missing": tmp_path / "nope.xml", "": ""}[kind]
    words = {"dir": "is a directory", "missing": "does not exist", "": "must be the path"}[kind]
    with pytest.raises(InputError, match=words):
        factory.check_model_path(path)


def test_factory_controllers_match_the_classes():
    params = mjquad.MujocoPlant().params
    k = (4.0, 4.0, 4.0, 4.0, 3.0, 3.0, 2.0, 2.0)
    bs = factory.make_controller("backstepping", params, gains=k)
    io = factory.make_controller("iofl", params, gains=k, mapped=True)
    sc = mjquad.get_scenario("step-roll")
    a = mjquad.simulate(mjquad.MujocoPlant(), bs, sc, duration=1.0)
    b = mjquad.simulate(mjquad.MujocoPlant(), io, sc, duration=1.0)
    np.testing.assert_allclose(a.state, b.state, atol=1e-9)
    with pytest.raises(InputError, match="cannot import module"):
        factory.make_controller("my_lab_controllers_absent:X", params, gains=k)
    with pytest.raises(InputError, match="unknown controller"):
        factory.make_controller("pid", params)


# ---------------------------------------------------------------------------------------------- provenance
def test_summary_carries_provenance(tmp_path, capsys):
    gains = ROOT / "assets" / "gains" / "ga.json"
    code = fly_main(["--tuner", "ga", "--scenario", "hover", "--duration", "0.5", "--no-video", "--seed", "7",
                     "--out", str(tmp_path / "o")])
    assert code == 0, capsys.readouterr().err
    prov = json.loads((tmp_path / "o" / "summary.json").read_text())["provenance"]
    assert prov["mjquad"] == mjquad.__version__
    import mujoco
    assert prov["mujoco"] == mujoco.__version__
    assert prov["model_sha256"] == hashlib.sha256(mjquad.DEFAULT_MODEL.read_bytes()).hexdigest()
    assert prov["gains_sha256"] == hashlib.sha256(gains.read_bytes()).hexdigest()
    assert prov["seed"] == 7 and prov["command"].startswith("fly.py --tuner ga")
    assert prov["git_commit"] is None or len(prov["git_commit"].split("-")[0]) == 40


def test_tune_takes_model_and_records_provenance(tmp_path):
    from mjquad.apps.tune import main as tune_main
    out = tmp_path / "ga.json"
    code = tune_main(["--plant", "analytic", "--population", "4", "--generations", "1", "--horizon", "0.2",
                      "--workers", "1", "--no-progress", "--model", str(mjquad.DEFAULT_MODEL), "--out", str(out)])
    assert code == 0
    meta = json.loads(out.read_text())["meta"]
    assert meta["problem"]["model"] == str(mjquad.DEFAULT_MODEL)
    assert meta["provenance"]["model_sha256"] == hashlib.sha256(mjquad.DEFAULT_MODEL.read_bytes()).hexdigest()


def test_compare_rejects_a_model_directory(tmp_path, capsys):
    from mjquad.apps.compare import main as compare_main
    code = compare_main(["--quick", "--model", str(tmp_path), "--out", str(tmp_path / "c")])
    assert code == 2 and "is a directory" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------------- import
def test_import_mjquad_stays_light():
    code = ("import sys, mjquad\n"
            "from mjquad import simulate, MujocoPlant, BacksteppingController, Command, Controller, Mixer, state\n"
            "from mjquad import AnalyticPlant, get_scenario, flight_metrics, IOFLController\n"
            "heavy = [m for m in ('matplotlib', 'skfuzzy', 'mjquad.viz.render', 'mediapy') if m in sys.modules]\n"
            "print(heavy)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_public_api_names_resolve():
    for name in mjquad.__all__:
        assert getattr(mjquad, name) is not None, name
    with pytest.raises(AttributeError):
        mjquad.no_such_thing  # noqa: B018


# --------------------------------------------------------------------------------- a user's mistakes
BUGGY = textwrap.dedent('''
    import numpy as np
    from mjquad import Command


    class Buggy:
        name = "buggy"

        def __init__(self, params):
            pass

        def reset(self, n_vehicles, *, dt):
            self.k = 0

        def compute(self, t, X, ref):
            self.k += 1
            if self.k > 3:
                raise ZeroDivisionError("the user's bug")
            return Command(wrench=np.tile([6.4, 0.0, 0.0, 0.0], (len(X), 1)))


    class OldReset:
        name = "old-reset"

        def __init__(self, params):
            pass

        def reset(self, n_vehicles):
            pass

        def compute(self, t, X, ref):
            return None
''')


@pytest.mark.parametrize("cls, words", [("Buggy", "compute() raised ZeroDivisionError: the user's bug at"),
                                        ("OldReset", "reset must accept reset(n_vehicles, *, dt)")])
def test_a_users_bug_is_one_line_naming_the_controller(tmp_path, cls, words):
    (tmp_path / "buggy_ctrl.py").write_text(BUGGY)
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "fly.py"), "--controller", f"buggy_ctrl:{cls}",
                           "--scenario", "hover", "--no-video", "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120, check=False)
    assert proc.returncode == 2, proc.stderr
    assert words in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not (tmp_path / "o").exists()


def test_the_current_folder_is_searched_for_module_class(tmp_path):
    """From the folder holding the module, without PYTHONPATH (the README says the current folder counts)."""
    (tmp_path / "my_lab_controllers.py").write_text(USER_MODULE)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "fly.py"), "--controller",
                           "my_lab_controllers:HoverPD", "--scenario", "hover", "--duration", "0.5", "--no-video",
                           "--out", str(tmp_path / "o")], capture_output=True, text=True, cwd=tmp_path, env=env,
                          timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["config"]["tuner"] is None and s["path"] == "contract"


RAISING_MODULE = textwrap.dedent('''
    class RaisesValue:
        name = "raises-value"
        def __init__(self, params):
            raise ValueError("no gains for this airframe")

    class RaisesType:
        name = "raises-type"
        def __init__(self, params):
            return len(3)

    class Exits:
        def __init__(self, params):
            raise SystemExit(4)

    def factory_raises(params):
        return {}["missing"]

    NOT_A_CLASS = 3
''')


@pytest.mark.parametrize("attr, message", [
    ("RaisesValue", "RaisesValue.__init__() raised ValueError: no gains for this airframe at lab_raising.py:"),
    ("RaisesType", "RaisesType.__init__() raised TypeError: object of type 'int' has no len() at lab_raising.py:"),
    ("Exits", "Exits.__init__() raised SystemExit: 4 at lab_raising.py:"),
    ("factory_raises", "factory_raises() raised KeyError: 'missing' at lab_raising.py:"),
    ("NOT_A_CLASS", "is not a class or factory of controllers (got int)"),
])
def test_a_user_controller_whose_constructor_raises_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys, attr,
                                                                             message):
    """The constructor's exception (also a TypeError inside it, also sys.exit) is one line
    naming the controller, the exception and where, exit 2, nothing written (not a traceback and exit 1)."""
    (tmp_path / "lab_raising.py").write_text(RAISING_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "lab_raising", raising=False)
    code = fly_main(["--controller", f"lab_raising:{attr}", "--no-video", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()


def test_a_user_module_that_exits_on_import_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys):
    (tmp_path / "lab_exits.py").write_text("import sys\nsys.exit(7)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "lab_exits", raising=False)
    code = fly_main(["--controller", "lab_exits:X", "--no-video", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "importing 'lab_exits' for 'lab_exits:X' failed: SystemExit: 7 at lab_exits.py:2" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "o").exists()


def test_tune_refuses_a_user_controller_in_one_line(tmp_path, user_module, capsys):
    """tune.py tunes the families of mjquad/tuning/families.py only: module:Class is exit 2 before any work."""
    from mjquad.apps.tune import main as tune_main
    code = tune_main(["--controller", f"{user_module}:HoverPD", "--out", str(tmp_path / "t.json"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "--controller must be one of" in err and len(err.strip().splitlines()) == 1
    assert not list(tmp_path.glob("t*"))


@pytest.mark.parametrize("attr, message", [("raises", "policy factory 'lab_policy:raises' raised ValueError"),
                                           ("exits", "policy factory 'lab_policy:exits' raised SystemExit: 5"),
                                           ("exits_later", "policy 'lab_policy:exits_later' raised SystemExit: 6")])
def test_evaluate_policy_reports_a_failing_user_factory_in_one_line(tmp_path, monkeypatch, capsys, attr, message):
    """evaluate_policy.py --policy module:factory: a factory or policy that raises or calls sys.exit is one
    line and exit 2 (sys.exit was the user's own exit code, no line)."""
    from mjquad.apps.evaluate_policy import main as evaluate_main
    (tmp_path / "lab_policy.py").write_text(textwrap.dedent("""
        def raises(env):
            raise ValueError("bad env")
        def exits(env):
            raise SystemExit(5)
        def exits_later(env):
            def policy(observation):
                raise SystemExit(6)
            return policy
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "lab_policy", raising=False)
    code = evaluate_main(["--policy", f"lab_policy:{attr}", "--episodes", "1", "--time-limit", "0.2", "--no-video",
                          "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()
