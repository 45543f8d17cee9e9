"""``MapleVectorEnv``: many instances stepped from Rust threads."""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .env import spaces_of, spec_of
from .registration import add_plugin, registry


class MapleVectorEnv(VectorEnv):
    """``num_envs`` instances of one plugin env, stepped on ``threads`` Rust
    threads (rayon, the GIL released), with Gymnasium's next-step autoreset.

    ``task`` is every instance's task, or ``tasks`` one per instance.
    ``reset(seed=s)`` seeds instance i with ``s + i`` (Gymnasium's rule); an
    automatic reset of instance i uses ``derive_seed(seed_i, "autoreset", k)``
    for its k-th, so results never depend on ``threads``.
    ``info`` holds each reward term as an array (with its ``_name`` mask).
    A bad action (NaN, wrong shape) or a failing instance raises for the whole
    step, naming the first such instance by index; the other instances have
    stepped, so reset before going on.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        env_id: str,
        num_envs: int = 1,
        task: Any = None,
        tasks: list | None = None,
        plugin: str | os.PathLike | None = None,
        options: str | None = None,
        threads: int = 1,
        render_mode: str | None = None,
        max_episode_steps: int | None = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"{env_id}: maple envs do not render")
        if plugin is not None:
            add_plugin(plugin)
        spec = spec_of(env_id)
        if max_episode_steps is not None and max_episode_steps != spec["max_episode_steps"]:
            # gymnasium.make_vec passes the registered limit; the host enforces the plugin's.
            raise ValueError(
                f"{env_id}: max_episode_steps={max_episode_steps}, but the env's step limit is "
                f"{spec['max_episode_steps']} (the plugin declares it)"
            )
        if tasks is None:
            tasks = [task] * int(num_envs)
        elif task is not None:
            raise ValueError("give task or tasks, not both")
        self._env = registry().make_vec(env_id, list(tasks), options, int(threads))
        self.env_id = env_id
        self.maple_spec = spec
        self.num_envs = len(tasks)
        self.single_observation_space, self.single_action_space = spaces_of(spec)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self._term_names = list(spec["reward_terms"])
        n, d, k = self.num_envs, spec["obs_dim"], len(self._term_names)
        self._act_shape = (n, spec["act_dim"])
        self._obs_shape = (n, d)
        self._k = k

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if options:
            raise ValueError(f"{self.env_id}: reset takes no options, got {options!r}")
        if seed is None:
            # Gymnasium's VectorEnv seeding: np_random from `seed`, else from entropy.
            seeds = [int(s) for s in self.np_random.integers(0, 2**63 - 1, size=self.num_envs)]
        elif isinstance(seed, int):
            super().reset(seed=seed)
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = [int(s) for s in seed]
        obs = np.empty(self._obs_shape, dtype=np.float64)
        self._env.reset(seeds, obs)
        return obs, {}

    def step(self, actions):
        a = np.ascontiguousarray(actions, dtype=np.float64)
        if a.shape != self._act_shape:
            raise ValueError(f"{self.env_id}: actions have shape {a.shape}, expected {self._act_shape}")
        obs = np.empty(self._obs_shape, dtype=np.float64)
        rewards = np.empty(self.num_envs, dtype=np.float64)
        flags = np.empty((self.num_envs, 2), dtype=np.float64)
        terms = np.empty((self.num_envs, self._k), dtype=np.float64)
        self._env.step(a, obs, rewards, flags, terms)
        info: dict[str, Any] = {}
        mask = np.ones(self.num_envs, dtype=bool)
        for j, name in enumerate(self._term_names):
            info[name] = terms[:, j].copy()
            info[f"_{name}"] = mask
        return obs, rewards, flags[:, 0] != 0, flags[:, 1] != 0, info


def make_vec(
    env_id: str,
    num_envs: int = 1,
    task: Any = None,
    tasks: list | None = None,
    plugin: str | os.PathLike | None = None,
    options: str | None = None,
    threads: int = 1,
) -> MapleVectorEnv:
    """A :class:`MapleVectorEnv` of ``num_envs`` instances of ``env_id``."""
    return MapleVectorEnv(
        env_id, num_envs, task=task, tasks=tasks, plugin=plugin, options=options, threads=threads
    )
