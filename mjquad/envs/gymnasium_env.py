"""The Gymnasium adapter of the suite and its vectorised variant.

``QuadEnv`` wraps the dm_env environment of :func:`mjquad.envs.load`: the spaces come from its specs (a
``Dict`` of float64 ``Box`` observations, a ``Box(-1, 1, (4,))`` action), ``terminated`` is a failure
(discount 0; also on the last step of the time limit, where dm_control reports the limit), ``truncated``
the time limit otherwise; ``reset(seed=s)`` reseeds the task (episode e after it draws from
``episode_seed(s, e)``), ``reset()`` goes on to the next episode. ``info``: ``time`` (s), ``success`` (the
task's rule, so far), ``status`` ("ok" | "diverged" | "crashed") and ``reason``.

``VectorEnv`` is N vehicles in one MuJoCo model (``MujocoPlant(n_vehicles=N)``) behind
``gymnasium.vector.VectorEnv``: sub-environment i seeded ``seed + i`` (as Gymnasium's own vector
environments seed theirs) flies bit for bit the episodes of a ``QuadEnv`` seeded ``seed + i`` given the same
actions. Autoreset is ``SAME_STEP``: a sub-environment that ends is reset in the same step, its last
observation and info in ``infos["final_obs"]`` and ``infos["final_info"]`` (with the ``_final_obs`` mask).
"""
from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from mjquad.envs.fleet import Fleet, episode_seed
from mjquad.envs.render import FrameRenderer
from mjquad.envs.suite import _fresh_seed, load
from mjquad.envs.tasks import get_task
from mjquad.errors import InputError, check_seed

RENDER_FPS = 30
#: Gymnasium id -> task name (registered when mjquad.envs is imported).
GYM_IDS = {"mjquad/Hover-v0": "hover", "mjquad/Goto-v0": "goto", "mjquad/TrackHelix-v0": "track-helix",
           "mjquad/TrackFigure8-v0": "track-figure8", "mjquad/Recover-v0": "recover"}


def _spaces(fleet: Fleet) -> tuple[spaces.Dict, spaces.Box]:
    obs = spaces.Dict({k: spaces.Box(-np.inf, np.inf, s, np.float64) for k, s in fleet.observation_shapes().items()})
    return obs, spaces.Box(-1.0, 1.0, (4,), np.float64)


def _check_render_mode(mode):
    if mode not in (None, "rgb_array"):
        raise InputError(f"render_mode must be None or 'rgb_array', got {mode!r}")
    return mode


class QuadEnv(gymnasium.Env):
    """One vehicle, one task (``gymnasium.make("mjquad/Hover-v0", action="wrench", ...)``; keywords as
    :func:`mjquad.envs.load`, plus render_mode, width, height)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": RENDER_FPS}

    def __init__(self, task: str = "hover", *, render_mode: str | None = None, width: int = 640,
                 height: int = 480, **options):
        self.render_mode = _check_render_mode(render_mode)
        self.env = load(task, **options)
        self.fleet: Fleet = self.env.physics.fleet
        self.observation_space, self.action_space = _spaces(self.fleet)
        self._frames = FrameRenderer(self.fleet, width, height)

    def _info(self) -> dict:
        status, reason = self.fleet.status(0)
        return {"time": float(self.fleet.time[0]), "success": bool(self.fleet.success()[0]), "status": status,
                "reason": reason}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.env.task.reseed(seed)
        ts = self.env.reset()
        return dict(ts.observation), self._info()

    def step(self, action):
        ts = self.env.step(np.asarray(action, dtype=np.float64))
        # a failure on the time limit's last step is terminated too (dm_control's Environment reports the
        # limit, discount 1, there): the same rule as the vector environment's
        terminated = bool(ts.last() and self.fleet.failed[0])
        truncated = bool(ts.last() and not terminated)
        return dict(ts.observation), float(ts.reward), terminated, truncated, self._info()

    def render(self):
        if self.render_mode == "rgb_array":
            return self._frames.frame(0)
        return None

    def close(self):
        self._frames.close()


class VectorEnv(gymnasium.vector.VectorEnv):
    """num_envs vehicles in one MuJoCo model (module docstring); keywords as :func:`mjquad.envs.load`."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": ["rgb_array"],
                "render_fps": RENDER_FPS}

    def __init__(self, task: str = "hover", num_envs: int = 8, *, render_mode: str | None = None,
                 width: int = 640, height: int = 480, seed: int | None = None, **options):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise InputError(f"num_envs must be a whole number >= 1, got {num_envs!r}")
        self.render_mode = _check_render_mode(render_mode)
        self.fleet = Fleet(get_task(task), n=int(num_envs), **options)
        self.num_envs = self.fleet.n
        self.single_observation_space, self.single_action_space = _spaces(self.fleet)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        base = _fresh_seed() if seed is None else check_seed(seed)
        self._seeds = (base + np.arange(self.num_envs)) % (1 << 32)
        self._episodes = np.full(self.num_envs, -1, dtype=np.int64)
        self._all = np.ones(self.num_envs, dtype=bool)
        self._frames = FrameRenderer(self.fleet, width, height)

    def _start(self, mask: np.ndarray) -> None:
        self._episodes[mask] += 1
        seeds = [episode_seed(s, e) for s, e in zip(self._seeds[mask], self._episodes[mask])]
        self.fleet.reset(mask, seeds)

    def _obs(self) -> dict:
        return self.fleet.observation()

    def _infos(self) -> dict:
        f = self.fleet
        return {"time": f.time.astype(float), "_time": self._all.copy(), "success": f.success(),
                "_success": self._all.copy()}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._seeds = (check_seed(seed) + np.arange(self.num_envs)) % (1 << 32)
            self._episodes[:] = -1
        self._start(self._all)
        return self._obs(), self._infos()

    def step(self, actions):
        f = self.fleet
        f.set_action(np.asarray(actions, dtype=np.float64))
        f.advance()
        rewards = f.reward.copy()
        terminated = f.failed.copy()
        truncated = f.truncated.copy()
        obs = self._obs()
        infos = self._infos()
        done = terminated | truncated
        if done.any():
            for i in np.flatnonzero(done):
                status, reason = f.status(i)
                final_obs = {k: v[i].copy() for k, v in obs.items()}
                final_info = {"time": float(f.time[i]), "success": bool(infos["success"][i]), "status": status,
                              "reason": reason}
                infos = self._add_info(infos, {"final_obs": final_obs, "final_info": final_info}, int(i))
            self._start(done)
            fresh = self._obs()
            for k in obs:
                obs[k][done] = fresh[k][done]
        return obs, rewards, terminated, truncated, infos

    def render(self):
        if self.render_mode == "rgb_array":
            return tuple(self._frames.frame(i) for i in range(self.num_envs))
        return None

    def close_extras(self, **kwargs):
        self._frames.close()


def register_ids() -> None:
    """Register the ids of GYM_IDS with Gymnasium (idempotent)."""
    for gym_id, task in GYM_IDS.items():
        if gym_id not in gymnasium.registry:
            gymnasium.register(id=gym_id, entry_point="mjquad.envs.gymnasium_env:QuadEnv",
                               vector_entry_point="mjquad.envs.gymnasium_env:VectorEnv", kwargs={"task": task})
