"""``MapleEnv``: one plugin env instance as a ``gymnasium.Env``."""

from __future__ import annotations

import os
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from .registration import add_plugin, registry


def spec_of(env_id: str) -> dict:
    """The declaration of ``env_id``; a ``ValueError`` naming the known ids if none."""
    known = registry().envs()
    for s in known:
        if s["id"] == env_id:
            return s
    names = ", ".join(s["id"] for s in known) or "none: no plugin loaded"
    raise ValueError(f"unknown env `{env_id}` (known: {names})")


def spaces_of(spec: dict) -> tuple[spaces.Box, spaces.Box]:
    """Observation and action spaces, float64 as the ABI's values."""
    obs = spaces.Box(-np.inf, np.inf, shape=(spec["obs_dim"],), dtype=np.float64)
    act = spaces.Box(
        np.asarray(spec["act_low"], dtype=np.float64),
        np.asarray(spec["act_high"], dtype=np.float64),
        dtype=np.float64,
    )
    return obs, act


class MapleEnv(gymnasium.Env):
    """A maple plugin env with Gymnasium's API.

    ``task``: a dict of task-parameter values by name (others keep their
    defaults) or a sequence in the spec's order; ``plugin``: one more plugin
    file to load; ``options``: the plugin's options string.

    Seeding: ``reset(seed=s)`` starts the plugin's episode from seed ``s``
    (the seed ``maple`` itself would pass); ``reset()`` draws the next episode
    seed from ``np_random``, seeded by the last explicit seed. The host clips
    actions into the bounds, refuses NaN actions (``ValueError``), truncates at
    the step limit and refuses stepping after the episode ended.
    ``info`` holds the plugin's reward terms by name.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        env_id: str,
        task: Any = None,
        plugin: str | os.PathLike | None = None,
        options: str | None = None,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"{env_id}: maple envs do not render (render_mode={render_mode!r})")
        if plugin is not None:
            add_plugin(plugin)
        spec = spec_of(env_id)
        self._env = registry().make(env_id, task, options)
        self.maple_spec = spec
        self.env_id = env_id
        self.task = dict(zip([p["name"] for p in spec["task_params"]], self._env.task))
        self.observation_space, self.action_space = spaces_of(spec)
        self.render_mode = None
        self._terms = np.zeros(len(spec["reward_terms"]), dtype=np.float64)
        self._term_names = list(spec["reward_terms"])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"{self.env_id}: reset takes no options, got {options!r}")
        episode_seed = seed if seed is not None else int(self.np_random.integers(0, 2**63 - 1))
        obs = np.empty(self.observation_space.shape, dtype=np.float64)
        self._env.reset(int(episode_seed), obs)
        return obs, {}

    def step(self, action):
        a = np.ascontiguousarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(
                f"{self.env_id}: action has shape {a.shape}, the env takes {self.action_space.shape}"
            )
        obs = np.empty(self.observation_space.shape, dtype=np.float64)
        reward, terminated, truncated = self._env.step(a, obs, self._terms)
        info = {name: float(v) for name, v in zip(self._term_names, self._terms)}
        return obs, reward, terminated, truncated, info

    def get_state(self) -> np.ndarray:
        """The state vector (ABI 1.1; for MuJoCo qpos then qvel)."""
        return np.asarray(self._env.get_state(), dtype=np.float64)

    def set_state(self, state) -> np.ndarray:
        """Put the env into ``state`` (as ``get_state`` gives it; for MuJoCo
        ``np.concatenate([qpos, qvel])``, what Gymnasium's ``set_state`` takes)
        after a reset; returns the observation there."""
        s = np.ascontiguousarray(state, dtype=np.float64).ravel()
        obs = np.empty(self.observation_space.shape, dtype=np.float64)
        self._env.set_state(s, obs)
        return obs

    def render(self):
        return None


def make(
    env_id: str,
    task: Any = None,
    plugin: str | os.PathLike | None = None,
    options: str | None = None,
) -> MapleEnv:
    """A :class:`MapleEnv` (a real ``gymnasium.Env``) for ``env_id``."""
    return MapleEnv(env_id, task=task, plugin=plugin, options=options)
