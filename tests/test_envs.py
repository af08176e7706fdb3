"""The environment suite's contracts: dm_env conformance (dm_env.test_utils.EnvironmentTestMixin) for every
task and action space, Gymnasium's check_env for every registered id, seed determinism, observations read
by name against the fleet's, the vector environment against single ones."""
from __future__ import annotations

import re
import warnings

import dm_env
import gymnasium
import numpy as np
import pytest
from absl.testing import absltest
from dm_env import test_utils
from gymnasium.utils.env_checker import check_env

import mjquad.envs as envs
from mjquad.envs.tasks import CRASH_PENALTY
from mjquad.errors import InputError
from mjquad.vehicle import state as S

TASK_NAMES = ("hover", "goto", "track-helix", "track-figure8", "recover")


# ------------------------------------------------------------------------------------ dm_env conformance
class _Conformance(test_utils.EnvironmentTestMixin):
    """The mixin's checks (specs, step types, FIRST after LAST), with seeded random actions over an episode of
    0.3 s so that the longer sequence crosses an end of episode; and that it did."""

    task = action = None

    def make_object_under_test(self):
        return envs.load(self.task, action=self.action, seed=7, time_limit=0.3)

    def make_action_sequence(self):
        rng = np.random.default_rng(3)
        for _ in range(70):
            yield rng.uniform(-1.0, 1.0, 4)

    def test_sequence_crosses_an_episode_end(self):
        kinds = []
        self.environment.reset()
        for a in self.make_action_sequence():
            kinds.append(self.environment.step(a).step_type)
        assert dm_env.StepType.LAST in kinds and dm_env.StepType.FIRST in kinds[1:]


for _task in TASK_NAMES:
    for _action in envs.ACTIONS:
        _name = f"TestConformance_{_task.replace('-', '_')}_{_action}"
        globals()[_name] = type(_name, (_Conformance, absltest.TestCase), {"task": _task, "action": _action})
del _task, _action, _name


def test_registries_name_every_task_and_id():
    assert tuple(envs.TASKS) == TASK_NAMES
    assert sorted(envs.GYM_IDS.values()) == sorted(TASK_NAMES)
    assert all(i in gymnasium.registry for i in envs.GYM_IDS)


@pytest.mark.parametrize("kwargs, match", [
    ({"task": "nope"}, "unknown task"), ({"task": "hover", "action": "thrust"}, "action must be"),
    ({"task": "hover", "randomize": "windy"}, "randomize must be"), ({"task": "hover", "seed": -1}, "seed"),
    ({"task": "hover", "time_limit": 0.0}, "time_limit"), ({"task": "hover", "control_rate": 300.0}, "control period"),
    ({"task": "hover", "orientation": "euler"}, "orientation"),
    ({"task": "hover", "model": "/no/such.xml"}, "^model file '/no/such.xml' does not exist"),
    ({"task": "hover", "start_scale": 1e6}, r"start_scale must be a number in \[0, 10\]"),
    ({"task": "hover", "start_scale": -0.5}, "start_scale"), ({"task": "hover", "start_scale": np.nan}, "start_scale"),
])
def test_bad_options_are_input_errors(kwargs, match):
    with pytest.raises(InputError, match=match) as info:
        envs.load(**kwargs)
    assert "--" not in str(info.value)          # Python callers are not told about command-line flags


def test_an_episode_whose_tables_exceed_the_memory_budget_is_an_input_error():
    """time_limit 1e6 s at 100 Hz is 1e8 control steps: the reference table alone would be 13.4 GiB (it was
    allocated); the error names the size and the longest episode that fits. At the limit's edge, by hand:
    2 vehicles at 100 Hz without randomize fit 2**30 // (144 * 2) = 3728270 steps (hover's lookahead adds
    none), so 37282.69 s builds and 37282.71 s does not (the tables are allocated, not filled, until reset)."""
    from mjquad.envs.fleet import MAX_TABLE_BYTES, Fleet
    from mjquad.envs.tasks import get_task
    with pytest.raises(InputError, match=r"would take 13\.4 GiB .* 7456540 control steps per vehicle"):
        envs.QuadEnv("hover", time_limit=1e6)
    assert MAX_TABLE_BYTES // (144 * 2) == 3728270
    spec = get_task("hover")
    assert not spec.lookahead
    Fleet(spec, n=2, time_limit=37282.69)
    with pytest.raises(InputError, match="fewer vehicles"):
        Fleet(spec, n=2, time_limit=37282.71)


def test_an_invalid_physics_state_ends_the_episode_as_a_failure():
    """The start start_scale=1e6 gave (~3e5 m, 3e5 m/s, 1.5e5 rad off; load now refuses the scale, so it is
    set behind its back) makes MuJoCo's qacc invalid on the first step: the episode ends there with
    discount 0 and reward -CRASH_PENALTY (README "Termination"), no PhysicsError; the next episode flies."""
    env = envs.load("hover", seed=0)
    fleet = env.physics.fleet
    fleet.start_scale = 1e6
    env.reset()
    assert np.abs(fleet.plant.state[[S.X, S.Y, S.Z]]).max() > 1e4
    ts = env.step(np.zeros(4))
    assert ts.last() and ts.discount == 0.0 and ts.reward == -CRASH_PENALTY
    assert fleet.status(0)[0] == "diverged" and fleet.status(0)[1].startswith("MuJoCo's mjWARN_BAD")
    fleet.start_scale = 1.0
    ts = env.reset()
    ts = env.step(fleet.hover_action())
    assert ts.mid() and ts.discount == 1.0 and 0.0 <= ts.reward <= 1.0
    fleet.start_scale = 1e6          # a second blow-up in the same physics (its warning counts not reset) ends too
    env.reset()
    ts = env.step(np.zeros(4))
    assert ts.last() and ts.discount == 0.0 and fleet.status(0)[0] == "diverged"


def test_vector_env_refuses_a_wrong_action_shape_as_input_error():
    v = envs.VectorEnv("hover", num_envs=2, seed=0)
    v.reset(seed=0)
    for bad in (np.zeros((3, 4)), np.zeros(8), np.zeros(4)):
        with pytest.raises(InputError, match=re.escape(f"an action has shape (2, 4), got {bad.shape}")):
            v.step(bad)
    v.step(np.zeros((2, 4)))


# ------------------------------------------------------------------------------------------- Gymnasium
@pytest.mark.parametrize("gym_id", sorted(envs.GYM_IDS))
def test_check_env_passes_for_every_id(gym_id):
    env = gymnasium.make(gym_id, render_mode="rgb_array", width=64, height=48, time_limit=0.5)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    # the only warnings: unbounded observation boxes (positions and velocities have no natural bound)
    assert all("infinity" in str(w.message) for w in caught), [str(w.message) for w in caught]
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and frame.std() > 5   # a picture, not blank
    env.close()


def test_gym_spaces_come_from_the_dm_specs():
    g = gymnasium.make("mjquad/TrackHelix-v0", action="attitude").unwrapped
    spec = g.env.observation_spec()
    assert set(g.observation_space.spaces) == set(spec)
    for k, s in spec.items():     # the dm_env side in float64, Gymnasium's in float32 (learners expect it)
        assert g.observation_space[k].shape == s.shape and (s.dtype, g.observation_space[k].dtype) == (
            np.float64, np.float32)
    assert spec["lookahead"].shape == (4, 6)
    a = g.env.action_spec()
    assert g.action_space.shape == a.shape and np.all(g.action_space.low == a.minimum)
    assert np.all(g.action_space.high == a.maximum)


# ---------------------------------------------------------------------------------------- determinism
def _episode(env, actions):
    ts = env.reset()
    obs, rewards = [ts.observation], []
    for a in actions:
        ts = env.step(a)
        obs.append(ts.observation)
        rewards.append(ts.reward)
        if ts.last():
            break
    return obs, rewards


@pytest.mark.parametrize("randomize", [None, "all"])
def test_same_seed_same_episode_bit_for_bit_and_another_seed_another_start(randomize):
    actions = np.random.default_rng(0).uniform(-0.2, 0.2, (60, 4)) + envs.load("hover").physics.fleet.hover_action()
    a = _episode(envs.load("hover", seed=11, randomize=randomize, action="attitude"), actions)
    b = _episode(envs.load("hover", seed=11, randomize=randomize, action="attitude"), actions)
    c = _episode(envs.load("hover", seed=12, randomize=randomize, action="attitude"), actions)
    assert a[1] == b[1] and len(a[1]) == 60
    for oa, ob in zip(a[0], b[0]):
        assert all(np.array_equal(oa[k], ob[k]) for k in oa)
    assert not np.array_equal(a[0][0]["position_error"], c[0][0]["position_error"])


def test_reseeding_repeats_the_episodes_and_next_episodes_differ():
    env = envs.load("goto", seed=0)
    first = [env.reset().observation["position_error"] for _ in range(3)]
    env.task.reseed(0)
    again = [env.reset().observation["position_error"] for _ in range(3)]
    assert all(np.array_equal(x, y) for x, y in zip(first, again))
    assert not np.array_equal(first[0], first[1]) and not np.array_equal(first[1], first[2])


def test_observations_agree_with_the_physics_read_by_name():
    env = envs.load("track-figure8", seed=4, orientation="quaternion")
    ts = env.reset()
    for _ in range(5):
        ts = env.step(env.physics.fleet.hover_action())
    ph, obs = env.physics, ts.observation
    q = ph.quaternion()
    assert obs["orientation"] == pytest.approx(q * np.sign(q[0] * obs["orientation"][0]), abs=1e-12)
    assert obs["body_rates"] == pytest.approx(ph.body_rates(), abs=1e-12)
    X = ph.paper_state()
    ref = env.physics.fleet.reference_now()[0]
    assert obs["position_error"] == pytest.approx(X[[S.X, S.Y, S.Z]] - ref[[4, 5, 3], 0], abs=1e-12)
    assert obs["previous_action"] == pytest.approx(env.physics.fleet.hover_action())
    # the 1 s lookahead is the figure-eight 100 steps on: x = 1.5 sin(0.4 t), y = 0.75 sin(0.8 t), t = 0.05 + 1
    t = 0.05 + 1.0
    la = obs["lookahead"][-1]
    assert la[:3] + X[[S.X, S.Y, S.Z]] == pytest.approx([1.5 * np.sin(0.4 * t), 0.75 * np.sin(0.8 * t), 1.5], abs=1e-12)
    assert la[3:] == pytest.approx([0.6 * np.cos(0.4 * t), 0.6 * np.cos(0.8 * t), 0.0], abs=1e-12)


# ----------------------------------------------------------------------------------------- vector env
@pytest.mark.parametrize("randomize, action", [(None, "rotors"), ("all", "attitude")])
def test_vector_env_of_8_equals_8_single_envs(randomize, action):
    """Sub-environment i seeded seed + i against a QuadEnv seeded seed + i, same actions, through two
    episode ends each (crashes and time limits): bit for bit, autoreset included."""
    N, seed = 8, 20
    v = envs.VectorEnv("recover", num_envs=N, seed=seed, time_limit=0.4, randomize=randomize, action=action)
    singles = [envs.QuadEnv("recover", time_limit=0.4, randomize=randomize, action=action) for _ in range(N)]
    obs, _ = v.reset(seed=seed)
    first = [s.reset(seed=seed + i)[0] for i, s in enumerate(singles)]
    for i in range(N):
        assert all(np.array_equal(obs[k][i], first[i][k]) for k in obs)
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(100):
        a = np.clip(singles[0].fleet.hover_action() + rng.normal(0.0, 0.3, (N, 4)), -1.0, 1.0)
        obs, r, term, trunc, info = v.step(a)
        for i, s in enumerate(singles):
            o, ri, ti, tri, _ = s.step(a[i])
            assert (r[i], term[i], trunc[i]) == (ri, ti, tri)
            if ti or tri:
                ends += 1
                assert info["_final_obs"][i]
                assert all(np.array_equal(info["final_obs"][i][k], o[k]) for k in o)
                o, _ = s.reset()
            assert all(np.array_equal(obs[k][i], o[k]) for k in o)
    assert ends >= 2 * N
    assert v.observation_space.contains(obs) and obs["position_error"].shape == (N, 3)


def test_vector_env_through_gymnasium_make_vec():
    v = gymnasium.make_vec("mjquad/Hover-v0", num_envs=3, vectorization_mode="vector_entry_point", seed=0)
    obs, _ = v.reset(seed=5)
    assert obs["velocity"].shape == (3, 3) and v.unwrapped.num_envs == 3
    obs, r, term, trunc, _ = v.step(np.zeros((3, 4)))
    assert r.shape == (3,) and term.dtype == bool and trunc.dtype == bool


def test_a_failure_on_the_last_step_is_terminated_in_both_gymnasium_envs():
    """Find the step a seeded random flight crashes at, then end the episode exactly there: dm_control's
    Environment reports the time limit (discount 1), QuadEnv and VectorEnv both say terminated."""
    actions = np.random.default_rng(2).uniform(-1.0, 1.0, (200, 4))
    probe = envs.QuadEnv("hover", seed=0)
    probe.reset(seed=0)
    k = next(i for i, a in enumerate(actions, 1) if probe.step(a)[2])
    limit = k * probe.fleet.dt
    single = envs.QuadEnv("hover", time_limit=limit)
    vector = envs.VectorEnv("hover", num_envs=1, time_limit=limit)
    dm = envs.load("hover", seed=0, time_limit=limit)
    single.reset(seed=0)
    vector.reset(seed=0)
    dm.reset()
    for a in actions[:k]:
        s = single.step(a)
        v = vector.step(a[None])
        ts = dm.step(a)
    assert s[2] and not s[3] and v[2][0] and not v[3][0] and s[1] == v[1][0] == ts.reward
    assert ts.last() and ts.discount == 1.0
