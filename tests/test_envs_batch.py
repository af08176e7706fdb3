"""The vector environment on MuJoCo's batch engine (mjquad.plant.batch_plant): each sub-environment flies, bit
for bit, the episodes of one QuadEnv seeded as it (the one-vehicle composed model, one vehicle at a time),
through episode ends, at 1 and 2 threads, under a random policy, the expert policy and domain randomisation,
every agent step on the batch's C-side inner loop (mjquad.envs.inner_batch; against the Python loop:
tests/test_envs_batch_inner.py)."""
from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from mjquad import envs
from mjquad.envs.fleet import Fleet
from mjquad.envs.gymnasium_env import MAX_VECTOR_ENVS
from mjquad.envs.inner_batch import BatchInnerLoop
from mjquad.envs.policies import ExpertPolicy
from mjquad.errors import InputError
from mjquad.plant.batch_plant import BatchPlant

SEED = 11


def _fly_vector(v: envs.VectorEnv, policy: str, steps: int) -> tuple:
    """The vector env's first observations and each step's (actions, obs, rewards, terminated, truncated,
    final obs by sub-environment)."""
    obs0, _ = v.reset(seed=SEED)
    expert = ExpertPolicy(v) if policy == "expert" else None
    rng = np.random.default_rng(3)
    rows = []
    for _ in range(steps):
        a = expert() if expert is not None else rng.uniform(-1.0, 1.0, (v.num_envs, 4))
        obs, r, term, trunc, info = v.step(a)
        finals = {int(i): info["final_obs"][i] for i in np.flatnonzero(info.get("_final_obs", []))}
        rows.append((np.array(a), obs, r, term, trunc, finals))
    return obs0, rows


def _same_obs(a: Any, b: Any, i: int | None = None) -> bool:
    return all(np.array_equal(a[k] if i is None else a[k][i], b[k]) for k in b)


@pytest.mark.parametrize("n, threads, policy, randomize, action", [
    (1, 1, "random", "all", "rotors"),
    (3, 2, "random", "all", "attitude"),
    (3, 1, "expert", "mass-inertia", "wrench"),
    (64, 2, "random", "all", "rotors"),
    (64, 1, "expert", "all", "attitude"),
])
def test_batched_vector_env_equals_its_vehicles_one_at_a_time(n, threads, policy, randomize, action):
    """Sub-environment i of a batched VectorEnv seeded SEED against one QuadEnv reset with seed SEED + i and
    given the same actions (the expert's: computed by the QuadEnv's own expert, equal to the batched one's):
    observations, rewards, terminations, truncations and final observations equal bit for bit, episode ends
    included (the random policy crashes vehicles, the 0.1 s limit truncates them)."""
    opts: dict[str, Any] = dict(time_limit=0.1, randomize=randomize, action=action)
    v = envs.VectorEnv("recover", num_envs=n, seed=SEED, threads=threads, **opts)
    plant = v.fleet.plant
    assert v.fleet.engine == "batch" and isinstance(plant, BatchPlant) and plant.batch.nthread == threads
    loop = v.fleet.inner_loop
    assert isinstance(loop, BatchInnerLoop)       # every agent step in one Batch.step (mjquad.envs.inner_batch)
    run, flown = loop.run, []
    loop.run = lambda: flown.append(run()) or flown[-1]
    obs0, rows = _fly_vector(v, policy, 15)
    assert flown == [True] * 15
    q = envs.QuadEnv("recover", **opts)
    assert q.fleet.engine == "composed"
    expert = ExpertPolicy(q) if policy == "expert" else None
    ends = 0
    for i in range(n):
        o, _ = q.reset(seed=SEED + i)
        assert _same_obs(obs0, o, i), i
        for a, obs, r, term, trunc, finals in rows:
            if expert is not None:
                assert np.array_equal(expert(), a[i])
            o, ri, ti, tri, _ = q.step(a[i])
            assert (r[i], term[i], trunc[i]) == (ri, ti, tri), i
            if ti or tri:
                ends += 1
                assert _same_obs(finals[i], o), i
                o, _ = q.reset()
            assert _same_obs(obs, o, i), i
    assert ends >= n                           # every vehicle went through at least one episode end


def test_a_bad_physics_state_fails_that_vehicle_only_as_it_fails_alone():
    """A start MuJoCo cannot step (start_scale 1e6 makes qacc invalid at once) for vehicle 1 of 3: its episode
    ends "diverged" with MuJoCo's warning, the state and reason of a one-vehicle fleet that flew it alone; the
    other two fly on untouched (a composed model's reset would have failed all three)."""
    f = Fleet("recover", n=3, engine="batch")
    assert f.engine == "batch"
    f.reset(np.ones(3, dtype=bool), [1, 2, 3])
    f.start_scale = 1e6
    f.reset(np.array([False, True, False]), [2])
    f.set_action(np.zeros((3, 4)))
    f.advance()
    alone = Fleet("recover", n=1)
    alone.start_scale = 1e6
    alone.reset(np.ones(1, dtype=bool), [2])
    alone.set_action(np.zeros(4))
    alone.advance()
    assert alone.status(0)[0] == "diverged"
    assert f.status(1) == alone.status(0) and np.array_equal(f.X[1], alone.X[0])
    assert list(f.codes[[0, 2]]) == [0, 0]
    ok = Fleet("recover", n=3, engine="batch")
    ok.reset(np.ones(3, dtype=bool), [1, 2, 3])
    ok.set_action(np.zeros((3, 4)))
    ok.advance()
    assert np.array_equal(f.X[[0, 2]], ok.X[[0, 2]])


def test_engines_and_their_limits():
    """"auto" takes the batch for the state observation and the composed model for the sensing ones; "batch"
    where it cannot is one clear error; the composed model's vehicle limit does not bind the batch."""
    assert envs.VectorEnv("hover", num_envs=2, seed=0).fleet.engine == "batch"
    assert envs.VectorEnv("hover", num_envs=2, seed=0, observation="estimate").fleet.engine == "composed"
    with pytest.raises(InputError, match="engine='batch' is not possible here: observation 'estimate'"):
        envs.VectorEnv("hover", num_envs=2, seed=0, observation="estimate", engine="batch")
    with pytest.raises(InputError, match="engine must be one of auto, batch, composed"):
        envs.VectorEnv("hover", num_envs=2, seed=0, engine="gpu")
    with pytest.raises(InputError, match="threads must be a whole number"):
        envs.VectorEnv("hover", num_envs=2, seed=0, threads=0)
    big = envs.VectorEnv("hover", num_envs=MAX_VECTOR_ENVS + 1, seed=0, time_limit=0.05)
    obs: Any = big.reset(seed=0)[0]
    assert big.fleet.engine == "batch" and obs["velocity"].shape == (MAX_VECTOR_ENVS + 1, 3)
