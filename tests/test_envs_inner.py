"""The environments' C-side inner loop (mjquad.envs.inner): the same observations, rewards, failures and physics
bit for bit as the Python inner loop, over every task and action space, one vehicle and a vector env, with
the randomisation's noise, gusts, delays and perturbed vehicles; and the process-global hook is installed
only for an agent step and is given up where it cannot hold."""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

import mjquad.envs as envs
from mjquad.envs import inner
from mjquad.envs.fleet import Fleet
from mjquad.plant import MujocoPlant
from mjquad.plant.perturbations import Perturber
from mjquad.sim import cloop

CRAZYFLIE = Path(__file__).parent / "airframes" / "crazyflie.xml"


def _episodes(task, action, randomize, n, c_side, steps, seed=3, model=None, ideal=False):
    """Agent steps of a fleet of n under seeded random actions, episodes restarted as they end; per step the
    observations, rewards, failure codes and the plant's whole integration state. ideal: the fleet's plant
    replaced by one without motor lag."""
    f = Fleet(task, n=n, model=model, action=action, randomize=randomize, time_limit=0.25)
    if ideal:
        f.plant = MujocoPlant(model, ideal=True, n_vehicles=n)
        f.perturber = Perturber(f.plant)
        f.inner_loop = inner.prepare(f)
    assert f.inner_loop is not None
    if not c_side:
        f.inner_loop = None
    flown = []
    run = f.inner_loop.run if c_side else None
    if c_side:
        def counted():
            ok = run()
            flown.append(ok)
            return ok
        f.inner_loop.run = counted
    rng = np.random.default_rng(seed)
    f.reset(np.ones(n, bool), np.arange(n) + 11)
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    out, ends = [], np.zeros(n, int)
    for _ in range(steps):
        f.set_action(np.clip(f.hover_action() + rng.normal(0.0, 0.4, (n, 4)), -1.0, 1.0))
        f.advance()
        state = np.empty(mujoco.mj_stateSize(f.plant.model, spec))
        mujoco.mj_getState(f.plant.model, f.plant.data, state, spec)
        out.append((f.observation(), f.reward.copy(), f.codes.copy(), f.values.copy(), state))
        done = f.failed | f.truncated
        ends += done
        if done.any():
            f.reset(done, rng.integers(0, 2 ** 32, int(done.sum())))
    assert ends.min() >= 1                # every vehicle's episode ended (time limit or failure) and restarted
    return out, flown


def _same(a, b):
    for (oa, *ra), (ob, *rb) in zip(a, b):
        assert oa.keys() == ob.keys()
        for k in oa:
            assert np.array_equal(oa[k], ob[k]), k
        for x, y in zip(ra, rb):
            assert np.array_equal(x, y, equal_nan=True)


@pytest.mark.parametrize("task", envs.TASKS)
@pytest.mark.parametrize("action", envs.ACTIONS)
def test_every_task_and_action_bit_for_bit(task, action):
    """A vector fleet of 3 with every randomisation (noise, gusts, delays, perturbed vehicles: each inner
    period its own) and a single vehicle without: the C-side inner loop flew every agent step (no fallback),
    and the episodes (each vehicle's restarted at least once) are those of the Python loop bit for bit."""
    for randomize, n in (("all", 3), (None, 1)):
        a, flown = _episodes(task, action, randomize, n, True, 40)
        b, _ = _episodes(task, action, randomize, n, False, 40)
        assert len(flown) == 40 and all(flown)
        _same(a, b)


@pytest.mark.parametrize("model, ideal", [(CRAZYFLIE, False), (None, True)])
@pytest.mark.parametrize("action", ["rotors", "attitude"])
def test_an_airframe_without_rotor_bodies_and_ideal_motors_bit_for_bit(model, ideal, action):
    """The Crazyflie (no rotor bodies: the hinge speeds are a scratch) and a plant without motor lag (the
    speeds set once a hold): the same episodes on both loops, every randomisation, a fleet of 2."""
    a, flown = _episodes("recover", action, "all", 2, True, 30, model=model, ideal=ideal)
    b, _ = _episodes("recover", action, "all", 2, False, 30, model=model, ideal=ideal)
    assert all(flown)
    _same(a, b)


@pytest.mark.parametrize("action", envs.ACTIONS)
def test_the_public_envs_step_the_same_on_both_loops(action):
    """QuadEnv and the composed VectorEnv (8 sub-environments; the batch's: tests/test_envs_batch_inner.py), seeded,
    random actions through episode ends: observations,
    rewards, terminations and truncations equal with and without the C-side inner loop."""
    for make in (lambda: envs.QuadEnv("recover", time_limit=0.3, randomize="all", action=action),
                 lambda: envs.VectorEnv("recover", num_envs=8, time_limit=0.3, randomize="all", action=action,
                                        engine="composed")):
        x, y = make(), make()
        y.fleet.inner_loop = None
        assert x.fleet.inner_loop is not None
        ox, _ = x.reset(seed=5)
        oy, _ = y.reset(seed=5)
        rng = np.random.default_rng(0)
        shape = (4,) if isinstance(x, envs.QuadEnv) else (8, 4)
        for _ in range(50):
            a = rng.uniform(-1.0, 1.0, shape)
            rx, ry = x.step(a), y.step(a)
            for k in ox:
                assert np.array_equal(rx[0][k], ry[0][k]), k
            for u, v in zip(rx[1:4], ry[1:4]):
                assert np.array_equal(u, v)
            if isinstance(x, envs.QuadEnv) and (rx[2] or rx[3]):
                x.reset()
                y.reset()


def test_a_state_mujoco_resets_is_flown_again_by_the_python_loop():
    """A start that makes MuJoCo's qacc invalid on the first physics step: MuJoCo resets the data inside the
    agent step, the C-side run gives the step back (restored to its start) and the Python loop flies it: the
    episode ends "diverged" with MuJoCo's warning as on the Python loop, and the next episode flies C-side."""
    logs = []
    for c_side in (True, False):
        f = Fleet("hover", action="attitude")
        if not c_side:
            f.inner_loop = None
        f.start_scale = 1e6
        f.reset(np.ones(1, bool), [0])
        f.set_action(np.zeros(4))
        if c_side:
            assert f.inner_loop.run() is False          # given back, the plant where it was
            assert f.plant.data.warning.number[int(mujoco.mjtWarning.mjWARN_BADQACC)] == 0
        f.plant.data.warning.number[:] = 0
        f.advance()
        assert f.status(0)[0] == "diverged" and f.status(0)[1].startswith("MuJoCo's mjWARN_BAD")
        f.start_scale = 1.0
        f.reset(np.ones(1, bool), [1])
        f.set_action(f.hover_action())
        f.advance()
        logs.append((f.status(0), f.observation(), f.plant.data.qpos.copy()))
        if c_side:
            assert f.inner_loop.run() is True
    (sa, oa, qa), (sb, ob, qb) = logs
    assert sa == sb and np.array_equal(qa, qb) and all(np.array_equal(oa[k], ob[k]) for k in oa)


def test_the_hook_is_installed_for_the_agent_step_only_and_given_up_where_it_cannot_hold():
    """No passive callback before or after an agent step; a user's own passive callback stays installed and
    the agent step is flown by the Python loop (the same numbers); while another C-side loop of the process
    holds the hook lock, the same."""
    assert mujoco.get_mjcb_passive() is None
    ref = Fleet("hover", action="attitude")
    ref.inner_loop = None
    fl = Fleet("hover", action="attitude")
    for f in (ref, fl):
        f.reset(np.ones(1, bool), [4])
        f.set_action(np.array([0.1, 0.2, -0.1, 0.3]))
    seen = []

    def spy(m, d):
        seen.append(mujoco.get_mjcb_passive())
    # the hook is there during the agent step (seen through a control callback), and gone after it
    mujoco.set_mjcb_control(spy)
    try:
        fl.advance()
    finally:
        mujoco.set_mjcb_control(None)
    ref.advance()
    assert len(seen) == fl.n_sub and all(s is not None for s in seen)
    assert mujoco.get_mjcb_passive() is None

    calls = []

    def user(m, d):
        calls.append(1)
    mujoco.set_mjcb_passive(user)
    try:
        assert fl.inner_loop.run() is False
        fl.advance()
        ref.advance()
        assert mujoco.get_mjcb_passive() is user and len(calls) == 2 * fl.n_sub
    finally:
        mujoco.set_mjcb_passive(None)
    with cloop._LOCK:                     # another flight of the process (a thread) holds the hook
        assert fl.inner_loop.run() is False
        fl.advance()
    ref.advance()
    assert mujoco.get_mjcb_passive() is None
    assert np.array_equal(fl.plant.data.qpos, ref.plant.data.qpos)
    assert np.array_equal(fl.action_map.psi_d, ref.action_map.psi_d)


def test_fleets_that_share_the_hook_keep_their_own_numbers():
    """Two fleets (one vehicle, a vector of 3) stepped alternately take turns on the process's one hook
    context: each flies as it does alone on the Python loop."""
    pairs = []
    for n in (1, 3):
        a, b = Fleet("goto", n=n, action="attitude", randomize="all"), Fleet("goto", n=n, action="attitude",
                                                                             randomize="all")
        b.inner_loop = None
        for f in (a, b):
            f.reset(np.ones(n, bool), np.arange(n) + 7)
        pairs.append((a, b))
    rng = np.random.default_rng(2)
    for _ in range(20):
        for a, b in pairs:
            act = rng.uniform(-0.5, 0.5, (a.n, 4))
            for f in (a, b):
                f.set_action(act)
                f.advance()
            assert np.array_equal(a.plant.data.qpos, b.plant.data.qpos)
            assert np.array_equal(a.reward, b.reward)


def test_which_fleets_get_the_c_side_inner_loop():
    """Every action map of mjquad on the default plant; a plant the C-side loop refuses, or an action map of
    the user's, keeps the Python loop (with the reason)."""
    for action in envs.ACTIONS:
        assert inner.unsupported(Fleet("hover", action=action)) is None
    f = Fleet("hover")
    f.plant = MujocoPlant(integrator="rk4")
    assert "RK4" in inner.unsupported(f)

    class Mine(type(f.action_map)):
        pass
    g = Fleet("hover")
    g.action_map = Mine(g.mixer, 1, g.inner_dt)
    assert "Mine" in inner.unsupported(g)


def test_a_copied_fleet_flies_its_own_physics_on_its_own_inner_loop():
    """copy.deepcopy (and pickle) of a fleet copies its inner loop as data: the copy flies its own mjData on
    the C-side, the same agent steps as the original."""
    import copy
    import pickle
    f = Fleet("hover", action="attitude")
    f.reset(np.ones(1, bool), [3])
    g, h = copy.deepcopy(f), pickle.loads(pickle.dumps(f))
    for x in (f, g, h):
        x.set_action(np.array([0.1, -0.2, 0.3, 0.1]))
        assert x.inner_loop.run() is True
    assert g.plant.data is not f.plant.data
    assert np.array_equal(f.plant.data.qpos, g.plant.data.qpos) and np.array_equal(f.plant.data.qpos, h.plant.data.qpos)


def test_a_copy_in_a_process_without_the_hook_flies_the_python_loop(monkeypatch):
    """A fleet copied into a process where the C-side hook cannot be built (the copy rebuilds it on its first
    agent step) flies that step with the Python loop: the same agent steps as a fleet without an inner loop."""
    import copy
    f = Fleet("hover", action="attitude")
    f.reset(np.ones(1, bool), [3])
    g, ref = copy.deepcopy(f), copy.deepcopy(f)
    ref.inner_loop = None
    monkeypatch.setattr(cloop, "hook_for", lambda body, size: "the C-side hook could not be built (no cfunc)")
    for _ in range(3):
        for x in (g, ref):
            x.set_action(np.array([0.1, -0.2, 0.3, 0.1]))
        assert g.inner_loop.run() is False
        g.advance()
        ref.advance()
        assert np.array_equal(g.plant.data.qpos, ref.plant.data.qpos)
        assert np.array_equal(g.reward, ref.reward)
