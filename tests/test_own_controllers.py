"""mjquad's own controllers on the real flights' setpoint streams: gains through closed_loop's seam, the
own_controllers block (every controller, a user's plain-numpy one, a crash counted) and its command."""
from __future__ import annotations

import dataclasses
import gzip
import json
import textwrap

import numpy as np
import pytest

from mjquad import DEFAULT_MODEL, InputError
from mjquad.controllers.gains import DEFAULT_BACKSTEPPING
from mjquad.flightdata import Segment, load_nanobench
from mjquad.sim2real import closed_loop

ROOT = DEFAULT_MODEL.parent.parent
SHIPPED = ROOT / "tests" / "data" / "nanobench"
IDENTIFIED = str(DEFAULT_MODEL.parent / "crazyflie21.xml")
#: different from the defaults (6, 6, 6, 6, 3, 3, 2, 2) in every pair
OTHER = {"k": [9.0, 8.0, 9.0, 8.0, 4.0, 5.0, 3.0, 4.0], "position": [1.5, 1.5, 1.5, 1.5]}

USER_MODULE = textwrap.dedent('''
    """A user's controllers in plain numpy, through the public contract only."""
    import numpy as np

    from mjquad.controllers.contract import Command


    class CascadePD:
        """Position PD -> tilt and thrust; attitude PD -> torques (a Crazyflie-sized hand design)."""

        name = "cascade-pd"

        def __init__(self, params):
            self.m, self.g, self.J = params.mass, params.g, np.diag(params.inertia)

        def reset(self, n_vehicles, *, dt):
            self.n = n_vehicles

        def compute(self, t, X, ref):
            pos, vel = X[:, [8, 10, 6]], X[:, [9, 11, 7]]           # x, y, z and their rates
            r_pos, r_vel, r_acc = (ref[:, [4, 5, 3], i] for i in range(3))
            a = 4.0 * (r_pos - pos) + 3.0 * (r_vel - vel) + r_acc
            psi = X[:, 4]
            c, s = np.cos(psi), np.sin(psi)
            ax, ay = c * a[:, 0] + s * a[:, 1], -s * a[:, 0] + c * a[:, 1]      # heading frame
            phi_d, theta_d = np.clip(-ay / self.g, -0.4, 0.4), np.clip(ax / self.g, -0.4, 0.4)
            err = np.stack([phi_d - X[:, 0], theta_d - X[:, 2], np.angle(np.exp(1j * (ref[:, 2, 0] - psi)))], 1)
            rates = X[:, [1, 3, 5]]
            tau = self.J * (100.0 * err - 14.0 * rates) * np.array([1.0, 1.0, 0.25])
            T = self.m * (self.g + a[:, 2]) / np.maximum(np.cos(X[:, 0]) * np.cos(X[:, 2]), 0.5)
            return Command(wrench=np.column_stack([T, tau]))


    class Cutoff(CascadePD):
        """Stops the motors: the vehicle falls to the floor (a crash)."""

        name = "cutoff"

        def compute(self, t, X, ref):
            return Command(wrench=np.zeros((len(X), 4)))
''')


def _short(flight, seconds: float):
    """The flight with its longest flying segment cut to its first ``seconds`` s."""
    seg = max(flight.segments, key=lambda s: s.duration)
    stop = min(int(np.searchsorted(flight.t, seg.t0 + seconds)), seg.stop)
    return dataclasses.replace(flight, segments=(Segment(seg.start, stop, seg.t0, float(flight.t[stop - 1])),))


@pytest.fixture(scope="module")
def pid_flight():
    return _short(load_nanobench(SHIPPED / "B3_figure8_slow_rep1.csv.gz"), 2.0)


@pytest.fixture(scope="module")
def mellinger_flight():
    return _short(load_nanobench(SHIPPED / "B9_trefoil_medium_rep1.csv.gz"), 1.5)


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "own_user_ctrl.py").write_text(USER_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    return "own_user_ctrl"


# ---------------------------------------------------------------------------------- gains through the seam
def test_gains_change_the_flight_deterministically(pid_flight, tmp_path):
    """A hand-made gains object flies another flight than the defaults, the same one twice bit for bit, and
    the same as its file."""
    fly = lambda gains: closed_loop(pid_flight, IDENTIFIED, pre_roll=1.0, controller="backstepping",  # noqa: E731
                                    gains=gains)[0]
    default, other, again = fly(None), fly(OTHER), fly(OTHER)
    explicit = fly({"k": list(DEFAULT_BACKSTEPPING)})
    path = tmp_path / "other.json"
    path.write_text(json.dumps(OTHER))
    from_file = fly(str(path))
    assert default.status == other.status == "ok"
    np.testing.assert_array_equal(default.sim_pos, explicit.sim_pos)          # the defaults, named
    assert np.max(np.abs(other.sim_pos - default.sim_pos)) > 1e-3               # the gains are flown
    np.testing.assert_array_equal(other.sim_pos, again.sim_pos)
    np.testing.assert_array_equal(other.sim_pos, from_file.sim_pos)
    assert other.tracking_rms_sim_m != default.tracking_rms_sim_m


@pytest.mark.parametrize("controller, gains, match", [
    ("backstepping", {"k": [1.0] * 8, "integral_gains": [0, 0, 0, 3, 0.5, 0.5]}, "integral_gains"),
    ("backstepping", str(ROOT / "assets" / "gains" / "ibs_robust.json"), "'integral-backstepping' gains"),
    ("lqr", OTHER, "brings its own gains"),
    ("se3", OTHER, "brings its own gains"),
    ("cf-pid", OTHER, "firmware"),
    (None, OTHER, "firmware"),
    ("backstepping", {"k": [1.0] * 7}, "8 entries"),
    ("backstepping", {"gains": [1.0] * 8}, "key \"k\""),
    ("backstepping", [1.0] * 8, "gains file path or a mapping"),
])
def test_wrong_gains_are_an_input_error(pid_flight, controller, gains, match):
    with pytest.raises(InputError, match=match):
        closed_loop(pid_flight, IDENTIFIED, pre_roll=1.0, controller=controller, gains=gains)


def test_a_user_controller_flies_through_closed_loop(pid_flight, user_module):
    r = closed_loop(pid_flight, IDENTIFIED, pre_roll=1.0, controller=f"{user_module}:CascadePD")[0]
    assert r.status == "ok" and r.controller == f"{user_module}:CascadePD"
    assert 0.0 < r.tracking_rms_sim_m < 0.3, r.summary()
    assert np.isnan(r.pwm_sim).all() or r.pwm_sim.size == 0                     # no firmware, no PWM


# ---------------------------------------------------------------------------------- the block
def test_own_controllers_block(pid_flight, mellinger_flight, user_module):
    """Every controller on a PID and a Mellinger flight: one group per (firmware, trajectory type), the
    counts, the medians equal to the one flight's numbers, a user's controller its own column, and the
    cut-off's crash counted and named, its flight left out of the median."""
    from mjquad.sim2real.comparison import markdown, own_controllers_block
    names = ["backstepping", "lqr", "se3", f"{user_module}:CascadePD", f"{user_module}:Cutoff"]
    flights = [pid_flight, mellinger_flight]
    firmware = closed_loop(flights, IDENTIFIED, pre_roll=0.5)
    block = own_controllers_block(flights, IDENTIFIED, names, gains={"backstepping": OTHER}, pre_roll=0.5,
                                  firmware=firmware)
    json.dumps(block)
    assert block["controllers"] == names and block["gains"] == {"backstepping": "given"}
    assert sorted(block["types"]) == ["cf-mellinger:trefoil", "cf-pid:figure_eight"]
    backstepping = closed_loop(flights, IDENTIFIED, pre_roll=0.5, controller="backstepping", gains=OTHER)
    for i, (f, group) in enumerate(zip(flights, ["cf-pid:figure_eight", "cf-mellinger:trefoil"])):
        row, entry = block["types"][group], block["flights"][f.name]
        assert row["flights"] == 1 and entry["firmware"] == firmware[i].controller
        real = np.sqrt(np.mean(np.sum((firmware[i].real_pos - firmware[i].setpoint) ** 2, axis=1)))
        assert row["real_rms_median_m"] == pytest.approx(real, rel=1e-12)
        assert row["firmware_sim"]["rms_median_m"] == firmware[i].tracking_rms_sim_m
        for n in names[:4]:
            col = row["own"][n]
            assert col["failed"] == 0 and col["flown_to_end"] == 1, (n, col)
            assert col["rms_median_m"] == col["rms_median_all_m"] == entry["own"][n]["tracking_rms_sim_m"] > 0
        assert row["own"]["backstepping"]["rms_median_m"] == backstepping[i].tracking_rms_sim_m   # its gains
        cut = row["own"][f"{user_module}:Cutoff"]
        cut_entry = entry["own"][f"{user_module}:Cutoff"]
        assert cut == {"flights": 1, "flown_to_end": 0, "rms_median_m": None, "failed": 1,
                       "failed_flights": [f.name], "rms_median_all_m": cut_entry["tracking_rms_sim_m"]}
        assert entry["own"][f"{user_module}:Cutoff"]["status"] == "crashed"
    text = markdown(block)
    assert "| cf-pid:figure_eight | 1 |" in text and "- (1 failed; all " in text and f"{user_module}:CascadePD" in text


@pytest.mark.parametrize("controllers, gains, match", [
    ([], None, "at least one"),
    (["backstepping", "cf-pid"], None, "already fly"),
    (["lqr", "lqr"], None, "twice"),
    (["lqr"], {"backstepping": OTHER}, "not among"),
])
def test_own_controllers_refuse_bad_names(pid_flight, controllers, gains, match):
    from mjquad.sim2real.comparison import own_controllers_block
    with pytest.raises(InputError, match=match):
        own_controllers_block([pid_flight], IDENTIFIED, controllers, gains=gains)


def test_closed_loop_hands_on_what_the_contract_gives(pid_flight, user_module, tmp_path, monkeypatch):
    """A controller's observe gets the applied commands at every control step (LQR predicts its actuator
    states from them), and a reset without ``position_loop`` is called without it."""
    (tmp_path / "own_observer.py").write_text(textwrap.dedent('''
        from own_user_ctrl import CascadePD

        class Observer(CascadePD):
            name = "observer"
            calls = []

            def observe(self, applied):
                Observer.calls.append(applied.rotor_speeds.shape)
    '''))
    r = closed_loop(pid_flight, IDENTIFIED, pre_roll=1.0, controller="own_observer:Observer")[0]
    import own_observer
    assert r.status == "ok"
    steps = round((1.0 + (r.t1 - r.t0)) * 500)
    # every control step of the flight (its duration holds two control periods more than pre-roll + segment)
    assert 0 <= len(own_observer.Observer.calls) - steps <= 4 and own_observer.Observer.calls[0] == (1, 4)


# ---------------------------------------------------------------------------------- the command
def _validate(args) -> int:
    from mjquad.apps.validate import main
    return main(args)


def test_validate_writes_the_block_and_its_table(tmp_path, capsys):
    out = tmp_path / "v"
    flight = SHIPPED / "B9_trefoil_medium_rep1.csv.gz"
    assert _validate(["--flights", str(flight), "--closed-loop", "--controllers", "lqr", "--no-translational",
                      "--no-figures", "--baseline-model", "none", "--every", "1.0", "--out", str(out)]) == 0
    v = json.loads((out / "validation.json").read_text())
    block = v["own_controllers"]
    assert block["controllers"] == ["lqr"] and list(block["types"]) == ["cf-mellinger:trefoil"]
    row = block["types"]["cf-mellinger:trefoil"]
    entry = v["closed_loop"]["flights"]["B9_trefoil_medium_rep1"]
    assert row["flights"] == 1 and row["firmware_sim"]["rms_median_m"] == entry["tracking_rms_sim_m"]
    assert row["own"]["lqr"]["failed"] + row["own"]["lqr"]["flown_to_end"] == 1
    assert "| cf-mellinger:trefoil | 1 |" in (out / "report.md").read_text()
    assert "own controllers cf-mellinger:trefoil" in capsys.readouterr().out


def test_validate_refuses_a_missing_controller_class_even_without_a_flying_segment(tmp_path, capsys):
    """A module:Class controller is imported before any work: a flight that never leaves the ground (nothing
    flown) must not hide a controller that does not exist."""
    lines = gzip.open(SHIPPED / "B3_figure8_slow_rep1.csv.gz", "rt").read().splitlines()
    grounded = tmp_path / "grounded.csv"
    grounded.write_text("\n".join(lines[:301]) + "\n")       # 3 s at rest before take-off
    for spec in ("mjquad_no_such_module:Nope", "mjquad.controllers:NoSuchController"):
        assert _validate(["--flights", str(grounded), "--closed-loop", "--controllers", spec,
                          "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1 and spec.split(":")[0] in err, err
        assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("args, words", [
    (["--controllers", "lqr"], "add --closed-loop"),
    (["--gains", "backstepping=x.json"], "--gains is for the --controllers"),
    (["--closed-loop", "--controllers", "backstepping", "--gains", "backstepping"], "NAME=FILE"),
    (["--closed-loop", "--controllers", "nope"], "unknown nope"),
    (["--closed-loop", "--controllers", "mjquad_no_such_module:Nope"], "mjquad_no_such_module"),
    (["--closed-loop", "--controllers", "mjquad.controllers:NoSuchController"], "NoSuchController"),
    (["--closed-loop", "--controllers", "backstepping,cf-pid"], "already fly"),
    (["--closed-loop", "--controllers", "lqr", "--gains", "lqr=" + str(ROOT / "assets/gains/ga.json")], "brings its own"),
    (["--closed-loop", "--controllers", "backstepping", "--gains", "backstepping={tmp}/missing.json"], "does not exist"),
    (["--closed-loop", "--controllers", "backstepping", "--gains", "backstepping={tmp}/bad.json"], "8 entries"),
])
def test_validate_refuses_bad_controllers_before_work(tmp_path, capsys, args, words):
    (tmp_path / "bad.json").write_text(json.dumps({"k": [1.0] * 3}))
    args = [a.format(tmp=tmp_path) for a in args]
    flight = SHIPPED / "B9_trefoil_medium_rep1.csv.gz"
    assert _validate(["--flights", str(flight), "--out", str(tmp_path / "o"), *args]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1 and words in err, err
    assert not (tmp_path / "o").exists()


def test_validate_passes_the_feedforward_choice_through(tmp_path, capsys):
    """--setpoint-feedforward reaches the firmware's closed loop and the own-controllers block (both say so,
    and the firmware's simulated Mellinger flight tracks better with it); mjquad's own controllers get the
    feed-forward either way (the same numbers); without --closed-loop the flag is bad input (exit 2)."""
    flight = SHIPPED / "B9_trefoil_medium_rep1.csv.gz"
    runs = {}
    for ff in (False, True):
        out = tmp_path / f"v{int(ff)}"
        args = ["--flights", str(flight), "--closed-loop", "--controllers", "se3", "--no-translational",
                "--no-figures", "--baseline-model", "none", "--every", "1.0", "--out", str(out)]
        assert _validate(args + (["--setpoint-feedforward"] if ff else [])) == 0
        runs[ff] = json.loads((out / "validation.json").read_text())
        assert runs[ff]["closed_loop"]["setpoint_feedforward"] is ff
        assert runs[ff]["own_controllers"]["firmware_setpoint_feedforward"] is ff
    sim = {ff: runs[ff]["closed_loop"]["flights"]["B9_trefoil_medium_rep1"]["tracking_rms_sim_m"] for ff in runs}
    assert sim[True] < sim[False]
    own = {ff: runs[ff]["own_controllers"]["types"]["cf-mellinger:trefoil"]["own"]["se3"] for ff in runs}
    assert own[True] == own[False]
    capsys.readouterr()
    assert _validate(["--flights", str(flight), "--setpoint-feedforward", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "--setpoint-feedforward" in err and "--closed-loop" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_mjquads_own_controllers_get_the_feedforward_by_default():
    """closed_loop's default gives mjquad's own controllers the setpoint stream's velocity and acceleration
    (the same flight as feedforward=True, bit for bit; not the one of feedforward=False)."""
    from mjquad.sim2real import closed_loop
    flight = load_nanobench(SHIPPED / "B9_trefoil_medium_rep1.csv.gz")
    default, fed, plain = (closed_loop(flight, IDENTIFIED, pre_roll=0.5, controller="se3", feedforward=ff)[0]
                           for ff in (None, True, False))
    np.testing.assert_array_equal(default.sim_pos, fed.sim_pos)
    assert not np.allclose(default.sim_pos, plain.sim_pos, equal_nan=True)
