"""The environments against oracles: the hover command holds, 5 % more thrust climbs as the motor lag says,
the action spaces act the way their docs say, the expert beats the random policy by a stated margin,
randomisation is the robustness study's draw, and scripts/evaluate_policy.py writes its set."""
from __future__ import annotations

import csv
import json
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import mjquad.envs as envs
from mjquad.envs.actions import TILT_MAX
from mjquad.envs.evaluate import evaluate
from mjquad.envs.randomize import draw
from mjquad.study.robust import condition_runs
from mjquad.vehicle import state as S

ROOT = Path(__file__).resolve().parents[1]
AIRFRAMES = ROOT / "tests" / "airframes"


def _fly(env, action, steps):
    ts = env.reset()
    for _ in range(steps):
        ts = env.step(action)
        assert not ts.last() or ts.discount == 1.0, env.physics.fleet.status(0)
    return env.physics.paper_state()


# ------------------------------------------------------------------------------------ the action spaces
@pytest.mark.parametrize("model", [None, AIRFRAMES / "xframe.xml", AIRFRAMES / "crazyflie.xml"])
def test_rotors_at_the_hover_command_hold_altitude(model):
    """From the nominal start (level, at rest, 1 m) the hover command of each rotor holds the vehicle for
    5 s (the X frame's centre of mass is off the rotors' centre: unequal commands)."""
    env = envs.load("hover", model=model, start_scale=0.0, action="rotors")
    X = _fly(env, env.physics.fleet.hover_action(), 499)
    assert abs(X[S.Z] - 1.0) < 1e-6 and np.abs(X[[S.X, S.Y]]).max() < 1e-6
    assert np.abs(X[[S.PHI, S.THETA, S.PSI]]).max() < 1e-6


def test_five_percent_more_thrust_climbs_as_the_motor_lag_says():
    """Commands x1.05 (thrust kp w): a = 0.05 g after a first-order lag tau, so
    z(t) - 1 = 0.05 g (t^2 / 2 - tau t + tau^2 (1 - exp(-t / tau)))."""
    env = envs.load("hover", start_scale=0.0, action="rotors")
    f = env.physics.fleet
    a = 2.0 * 1.05 * f.params.hover_commands / f.mixer.w_hi - 1.0
    X = _fly(env, a, 100)
    t, tau, g = 1.0, f.params.motor_tau, f.params.g
    assert tau > 0
    expected = 0.05 * g * (t * t / 2 - tau * t + tau * tau * (1 - np.exp(-t / tau)))
    assert X[S.Z] - 1.0 == pytest.approx(expected, rel=2e-3)


def test_wrench_hover_and_a_roll_torque():
    env = envs.load("hover", start_scale=0.0, action="wrench")
    f = env.physics.fleet
    hover = f.hover_action()
    assert hover[0] == pytest.approx(2 * f.params.mass * f.params.g / f.action_map.t_max - 1)
    X = _fly(env, hover, 200)
    assert abs(X[S.Z] - 1.0) < 1e-6
    X = _fly(env, hover + [0.0, 0.05, 0.0, 0.0], 5)      # +tau_x: rolls positive (the rotors' gyroscopic
    assert X[S.DPHI] > 0.1                               # torque, once their net speed is not 0, couples pitch)
    assert abs(X[S.DTHETA]) < 1e-3 * X[S.DPHI] and abs(X[S.DPSI]) < 1e-3 * X[S.DPHI]


def test_attitude_set_points_are_tracked():
    """Roll a = 0.2 (0.2 pi/4 rad) and a yaw rate a = 0.25 (0.5 rad/s) at hover thrust: after 2 s the roll
    is the set-point, the yaw rate 0.5 rad/s and the heading the integral of the set-point (1 rad)."""
    env = envs.load("hover", start_scale=0.0, action="attitude", time_limit=3.0)
    X = _fly(env, env.physics.fleet.hover_action() + [0.0, 0.2, 0.0, 0.25], 200)
    psi_d = env.physics.fleet.action_map.psi_d[0]
    assert psi_d == pytest.approx(1.0, abs=1e-12)
    assert X[S.PHI] == pytest.approx(0.2 * TILT_MAX, abs=5e-3)
    assert X[S.DPSI] == pytest.approx(0.5, abs=0.02) and X[S.PSI] == pytest.approx(psi_d, abs=0.05)


# ---------------------------------------------------------------------------------- expert and random
#: Episode lengths of this test, s (shorter than the tasks' defaults; goto keeps its 6 s to settle).
LIMITS = {"hover": 3.0, "goto": 6.0, "track-helix": 3.0, "track-figure8": 3.0, "recover": 3.0}
#: The stated margin: the expert's mean return beats the random policy's by half the largest possible
#: return (one per step).
MARGIN = 0.5


@pytest.mark.parametrize("action", envs.ACTIONS)
@pytest.mark.parametrize("task", sorted(LIMITS))
def test_expert_beats_random_by_half_the_best_return(task, action):
    env = envs.load(task, action=action, seed=0, time_limit=LIMITS[task])
    episodes = 2 if action == "rotors" else 1
    e = evaluate(env, "expert", episodes=episodes, seed=0)
    r = evaluate(env, "random", episodes=episodes, seed=0)
    best = env.physics.fleet.steps
    assert e["mean_return"] - r["mean_return"] >= MARGIN * best, (e["mean_return"], r["mean_return"], best)
    assert all(x["status"] == "ok" for x in e["episodes"])
    if task != "recover" or action != "attitude":   # recovering through attitude set-points settles slower
        assert e["success_rate"] == 1.0, e["episodes"]
    assert r["success_rate"] == 0.0


@pytest.mark.parametrize("model", ["xframe.xml", "crazyflie.xml"])
@pytest.mark.parametrize("task, action", [("track-figure8", "attitude"), ("recover", "rotors")])
def test_the_expert_flies_the_other_airframes(model, task, action):
    env = envs.load(task, model=AIRFRAMES / model, action=action, seed=1, time_limit=3.0)
    e = evaluate(env, "expert", episodes=1, seed=1)
    assert e["success_rate"] == 1.0 and e["mean_return"] > 0.8 * env.physics.fleet.steps, e


# -------------------------------------------------------------------------------------- randomisation
def test_draws_are_the_robustness_studys():
    for s in (0, 7):
        pert, dist = draw("mass-inertia", s)
        run = condition_runs("mass-inertia", 1, s)[0]
        assert pert == run.perturbation and dist == run.disturbances[0]
        pert, dist = draw("combined", s)
        run = condition_runs("combined", 1, s)[0]
        assert (pert, dist) == (run.perturbation, run.disturbances[0]) and dist.delay_steps == 1
    lag = draw("all", 3)[0]
    assert 0.5 <= lag.motor_tau_scale <= 2.0 and lag.mass_scale != 1.0


def test_randomisation_differs_per_episode_repeats_per_seed_and_is_applied():
    env = envs.load("hover", randomize="all", seed=5)
    f = env.physics.fleet
    nominal = f.perturber.nominal[0].sum()
    seen = []
    for _ in range(3):
        ts = env.reset()
        p = f.perturbations[0]
        seen.append(p)
        assert f.plant.model.body_mass.sum() == pytest.approx(nominal * p.mass_scale, rel=1e-12)
        assert f.delay[0] == 1 and f.wind is not None and np.abs(f.wind[0]).max() > 0.1
        X = env.physics.paper_state()                      # observations carry the episode's noise
        assert not np.allclose(ts.observation["velocity"], X[[S.DX, S.DY, S.DZ]], atol=1e-6)
    assert len({(p.mass_scale, p.inertia_scale, p.thrust_scale, p.motor_tau_scale) for p in seen}) == 3
    env.task.reseed(5)
    again = [(env.reset(), f.perturbations[0])[1] for _ in range(3)]
    assert again == seen
    v = envs.VectorEnv("hover", num_envs=3, randomize="mass-inertia", seed=5)
    v.reset(seed=5)
    assert len({p.mass_scale for p in v.fleet.perturbations}) == 3


# ------------------------------------------------------------------------------------ evaluate_policy
def _run(args):
    from mjquad.apps.evaluate_policy import main
    return main(args)


def test_evaluate_policy_writes_returns_summary_and_video(tmp_path, capsys):
    import imageio_ffmpeg
    out = tmp_path / "ev"
    assert _run(["--task", "hover", "--episodes", "2", "--time-limit", "3", "--out", str(out), "--seed", "3",
                 "--width", "160", "--height", "120", "--fps", "10"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    rows = list(csv.DictReader((out / "returns.csv").open()))
    assert [float(r["return"]) for r in rows] == [e["return"] for e in summary["per_episode"]]
    assert summary["mean_return"] == pytest.approx(np.mean([float(r["return"]) for r in rows]))
    assert summary["success_rate"] == 1.0 and all(r["steps"] == "300" for r in rows)
    frames = imageio_ffmpeg.read_frames(str(out / "episode.mp4"))
    meta = next(frames)
    assert meta["size"] == (160, 120) and sum(1 for _ in frames) == 31     # 3 s at 10 fps, both ends
    again = tmp_path / "again"
    assert _run(["--task", "hover", "--episodes", "2", "--time-limit", "3", "--out", str(again), "--seed", "3",
                 "--no-video"]) == 0
    assert (again / "returns.csv").read_text() == (out / "returns.csv").read_text()
    assert not (again / "episode.mp4").exists()


def test_evaluate_policy_takes_a_users_factory_and_refuses_bad_input(tmp_path, monkeypatch, capsys):
    (tmp_path / "mypolicy.py").write_text(textwrap.dedent("""
        import numpy as np
        def make(env):
            hover = env.physics.fleet.hover_action()
            return lambda observation: hover
        def broken(env):
            return lambda observation: np.zeros(3)
        def nan(env):
            return lambda observation: np.full(4, np.nan)
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "mypolicy", raising=False)
    out = tmp_path / "user"
    assert _run(["--task", "recover", "--policy", "mypolicy:make", "--episodes", "1", "--time-limit", "0.5",
                 "--out", str(out), "--no-video"]) == 0
    assert json.loads((out / "summary.json").read_text())["policy"] == "mypolicy:make"
    capsys.readouterr()
    for args, message in ((["--policy", "mypolicy:broken"], "must return 4 finite numbers, got shape (3,)"),
                          (["--policy", "mypolicy:nan"], "returned non-finite values [nan, nan, nan, nan]"),
                          (["--policy", "nomodule:x"], "cannot import module"),
                          (["--task", "fly-away"], "unknown task"), (["--episodes", "0"], "--episodes"),
                          (["--randomize", "storm"], "randomize must be")):
        bad = tmp_path / "bad"
        assert _run([*args, "--out", str(bad), "--no-video", "--time-limit", "0.2", "--episodes", "1"]
                    if args[0] != "--episodes" else [*args, "--out", str(bad)]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1 and not bad.exists()
