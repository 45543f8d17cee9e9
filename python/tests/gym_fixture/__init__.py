"""Gymnasium envs the tests of maple-env-gymnasium expose through their own envs files
(`id = "gym_fixture:Raising-v0"`: Gymnasium imports this package, which registers them)."""

import gymnasium
import numpy as np
from gymnasium import spaces


class RaisingEnv(gymnasium.Env):
    """A 1-D point whose step raises on step `fail_at` (an attribute, so a task parameter can
    move it): what a bug in a user's env looks like to maple."""

    observation_space = spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float64)
    action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float64)

    def __init__(self):
        self.fail_at = 3.0
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1), {}

    def step(self, action):
        self.t += 1
        if self.t >= self.fail_at:
            raise RuntimeError(f"the fixture env fails at step {self.t}")
        return np.full(1, float(self.t)), 0.0, False, False, {}


class TupleObsEnv(RaisingEnv):
    """An observation space the ABI's flat vectors cannot carry."""

    observation_space = spaces.Tuple((spaces.Discrete(2), spaces.Discrete(3)))


gymnasium.register("Raising-v0", entry_point=RaisingEnv, max_episode_steps=20)
gymnasium.register("TupleObs-v0", entry_point=TupleObsEnv, max_episode_steps=20)
