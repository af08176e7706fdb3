"""Baseline policies: the expert (mjquad's back-stepping controller acting through the environment's own
action space) and a seeded uniform random policy.

A policy is a callable ``policy(observation) -> action``: (4,) for a dm_env or Gymnasium environment,
(N, 4) for the vector environment. ``expert_policy(env)`` is bound to one environment: it reads the state
the agent would measure (sensor noise included) and the task's reference with its derivatives from the
environment (privileged: the derivatives are not all in the observation), so it ignores its argument.
"""
from __future__ import annotations

import numpy as np

from mjquad.controllers.backstepping import BacksteppingController
from mjquad.controllers.contract import Applied
from mjquad.envs.fleet import Fleet
from mjquad.errors import InputError


def fleet_of(env) -> Fleet:
    """The Fleet under a dm_env environment of :func:`mjquad.envs.load`, a Gymnasium environment (wrapped
    or not) or the vector environment; InputError for anything else."""
    for obj in (env, getattr(env, "unwrapped", None)):
        fleet = getattr(obj, "fleet", None)
        if isinstance(fleet, Fleet):
            return fleet
        of_physics = getattr(getattr(obj, "physics", None), "fleet", None)
        if isinstance(of_physics, Fleet):
            return of_physics
    raise InputError(f"{type(env).__name__} is not an mjquad environment (mjquad.envs.load, gymnasium.make"
                     "('mjquad/...') or mjquad.envs.VectorEnv)")


class ExpertPolicy:
    """The back-stepping controller (default gains, outer position loop on) at the agent's rate, its
    command turned into the environment's action (mjquad.envs.actions ``to_action``). One controller per
    vehicle, reset when that vehicle starts a new episode."""

    def __init__(self, env):
        self.fleet = fleet = fleet_of(env)
        self.controllers = [BacksteppingController(fleet.params) for _ in range(fleet.n)]
        self.seen = np.full(fleet.n, -1, dtype=np.int64)      # the episode seed each controller follows
        self.batched = _batched(env)

    def __call__(self, observation=None) -> np.ndarray:
        f = self.fleet
        X, ref = f.measured_state(), f.reference_now()
        W = np.empty((f.n, 4))
        att = np.empty((f.n, 2, 3))
        speeds = f.plant.rotor_speeds.reshape(f.n, 4)
        for i, c in enumerate(self.controllers):
            if f.k[i] == 0 or self.seen[i] != f.seeds[i]:      # a new episode: start the controller afresh
                c.reset(1, dt=f.dt, position_loop=True)
                self.seen[i] = f.seeds[i]
            else:
                c.observe(Applied(0.0, speeds[i:i + 1], f.mixer.wrench(speeds[i:i + 1]), np.zeros(1, bool)))
            cmd = c.compute(float(f.time[i]), X[i:i + 1], ref[i:i + 1])
            assert cmd.wrench is not None and cmd.attitude_ref is not None    # back-stepping gives both
            W[i], att[i] = cmd.wrench[0], cmd.attitude_ref[0]
        a = f.action_map.to_action(W, att, X, ref)
        return a if self.batched else a[0]


def _batched(env) -> bool:
    """Whether env takes (N, 4) actions (a Gymnasium vector environment)."""
    return hasattr(env, "num_envs")


def expert_policy(env) -> ExpertPolicy:
    """The expert policy of ``env`` (module docstring)."""
    return ExpertPolicy(env)


def random_policy(env, seed: int = 0):
    """Actions uniform in [-1, 1]^4 (one row per vehicle of a vector environment), seeded."""
    n, batched = fleet_of(env).n, _batched(env)
    rng = np.random.default_rng(seed)

    def policy(observation=None) -> np.ndarray:
        a = rng.uniform(-1.0, 1.0, (n, 4))
        return a if batched else a[0]
    return policy
