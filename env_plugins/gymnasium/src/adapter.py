"""The Python half of maple-env-gymnasium: one Gymnasium env behind maple's plugin ABI.

The Rust side (src/env.rs) calls `Adapter.reset(seed)` and `Adapter.step(action)` with plain
lists of floats and gets plain lists back, so every conversion between maple's flat float64
vectors and Gymnasium's spaces lives here, next to the rules it follows (README.md):

- a Box space is flattened (row-major) and read as float64; a Box action is reshaped and cast
  to the space's dtype after maple clipped it to the bounds;
- a Discrete(n, start) action is `start + argmax(scores)` of n scores (the first on a tie);
- a Discrete(n) observation is one-hot of length n;
- any other space is refused, by name, when the plugin loads.
"""

import math

import gymnasium
import numpy as np
from gymnasium import spaces


class Unsupported(Exception):
    """A space the ABI's flat float64 vectors cannot carry."""


def _space_name(space):
    return f"{type(space).__name__} {space}"


def describe_obs(space):
    """(kind, dim) of an observation space."""
    if isinstance(space, spaces.Box):
        return "box", int(np.prod(space.shape, dtype=np.int64))
    if isinstance(space, spaces.Discrete):
        return "discrete", int(space.n)
    raise Unsupported(
        f"observation space {_space_name(space)} is not supported "
        "(Box and Discrete are; wrap the env to flatten it)"
    )


def describe_action(space):
    """(kind, low, high) of an action space: maple's bounds of each action element."""
    if isinstance(space, spaces.Box):
        low = np.asarray(space.low, dtype=np.float64).ravel()
        high = np.asarray(space.high, dtype=np.float64).ravel()
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
            raise Unsupported(
                f"action space {_space_name(space)} has an infinite bound "
                "(maple needs finite action bounds; wrap the env with "
                "gymnasium.wrappers.RescaleAction or ClipAction)"
            )
        return "box", low.tolist(), high.tolist()
    if isinstance(space, spaces.Discrete):
        n = int(space.n)
        return "discrete", [-1.0] * n, [1.0] * n
    raise Unsupported(
        f"action space {_space_name(space)} is not supported (Box and Discrete are)"
    )


class _Attributes(dict):
    """The names a derived expression sees: every attribute of the unwrapped env
    (class attributes included), then `math` and `np`."""

    def __init__(self, env):
        super().__init__()
        self._env = env

    def __missing__(self, key):
        try:
            return getattr(self._env, key)
        except AttributeError:
            raise NameError(f"env.unwrapped has no attribute `{key}`") from None


class Adapter:
    """One env made by gymnasium.make and put into one task.

    params: [(name, "kwarg"|"attribute", key)], values: their floats in the same order,
    derived: [(attribute, expr)] evaluated in order after the parameters are set.
    """

    def __init__(self, env_id, make_kwargs, params, values, derived, max_episode_steps):
        kwargs = dict(make_kwargs)
        attributes = []
        for (name, kind, key), value in zip(params, values):
            if kind == "kwarg":
                kwargs[key] = float(value)
            else:
                attributes.append((name, key, float(value)))
        self.env = gymnasium.make(env_id, max_episode_steps=max_episode_steps, **kwargs)
        base = self.env.unwrapped
        for name, key, value in attributes:
            # setattr would create a misspelled attribute silently, and the task would vanish.
            if not hasattr(base, key):
                raise AttributeError(
                    f"task parameter `{name}`: {type(base).__name__} has no attribute `{key}`"
                )
            setattr(base, key, value)
        names = _Attributes(base)
        names["math"], names["np"] = math, np
        for attr, expr in derived:
            try:
                value = eval(compile(expr, f"<derived {attr}>", "eval"), {"__builtins__": {}}, names)
            except Exception as e:
                raise ValueError(f"derived `{attr}` = {expr!r}: {type(e).__name__}: {e}") from None
            setattr(base, attr, value)
        self.obs_kind, self.obs_dim = describe_obs(self.env.observation_space)
        self.act_kind, self.act_low, self.act_high = describe_action(self.env.action_space)
        space = self.env.action_space
        if self.act_kind == "box":
            self._act_dtype, self._act_shape = space.dtype, space.shape
        else:
            self._start = int(space.start)
            self._n = int(space.n)

    def max_episode_steps(self):
        spec = self.env.spec
        return None if spec is None else spec.max_episode_steps

    def _obs(self, obs):
        if self.obs_kind == "box":
            return np.asarray(obs, dtype=np.float64).ravel().tolist()
        out = [0.0] * self.obs_dim
        out[int(obs) - int(self.env.observation_space.start)] = 1.0
        return out

    def _action(self, action):
        if self.act_kind == "box":
            return np.asarray(action, dtype=self._act_dtype).reshape(self._act_shape)
        best = 0
        for i in range(1, self._n):
            if action[i] > action[best]:
                best = i
        return self._start + best

    def reset(self, seed):
        obs, _info = self.env.reset(seed=seed)
        return self._obs(obs)

    def step(self, action):
        obs, reward, terminated, truncated, _info = self.env.step(self._action(action))
        return self._obs(obs), float(reward), bool(terminated), bool(truncated)

    def close(self):
        self.env.close()


def describe_error(exc, tb=None):
    """`Type: message (at file:line in function)`: what maple prints of a Python exception
    (`tb`: its traceback, which Python 3.11 hands over apart from the exception)."""
    text = f"{type(exc).__name__}: {exc}"
    tb = tb if tb is not None else exc.__traceback__
    if tb is not None:
        import traceback

        frame = traceback.extract_tb(tb)[-1]
        text += f" (at {frame.filename}:{frame.lineno} in {frame.name})"
    return text
