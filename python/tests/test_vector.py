"""The vector form: many instances from Rust threads, results independent of the thread count."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import maple

ENV = "PointGoal-v0"
LIMIT = next(e["max_episode_steps"] for e in maple.envs() if e["id"] == ENV)
TASKS = [{"goal_angle": a} for a in (0.0, 1.0, 2.0, 4.5, 3.0)]


def run(threads, steps):
    venv = maple.make_vec(ENV, tasks=TASKS, threads=threads)
    rng = np.random.default_rng(5)
    obs, _ = venv.reset(seed=100)
    out = [obs]
    for _ in range(steps):
        a = rng.uniform(-1, 1, size=venv.action_space.shape)
        obs, r, term, trunc, info = venv.step(a)
        out += [obs, r, term, trunc, *info.values()]
    return out


def test_results_do_not_depend_on_the_thread_count():
    steps = 2 * LIMIT + 3  # two automatic resets
    one, two = run(1, steps), run(2, steps)
    assert len(one) == len(two)
    for x, y in zip(one, two):
        assert np.array_equal(x, y)


def test_each_instance_is_the_single_env_with_next_step_autoreset():
    venv = maple.make_vec(ENV, tasks=TASKS, threads=2)
    singles = [maple.make(ENV, task=t) for t in TASKS]
    rng = np.random.default_rng(9)
    obs, _ = venv.reset(seed=100)
    for i, env in enumerate(singles):
        o, _ = env.reset(seed=100 + i)
        assert np.array_equal(obs[i], o)
    ended = [False] * len(TASKS)
    autoresets = [0] * len(TASKS)
    for _ in range(LIMIT + 5):
        a = rng.uniform(-1, 1, size=venv.action_space.shape)
        obs, r, term, trunc, info = venv.step(a)
        for i, env in enumerate(singles):
            if ended[i]:
                seed = maple.derive_seed(100 + i, "autoreset", autoresets[i])
                autoresets[i] += 1
                o, _ = env.reset(seed=seed)
                assert np.array_equal(obs[i], o) and r[i] == 0.0 and not (term[i] or trunc[i])
                ended[i] = False
                continue
            o, ri, ti, tri, inf = env.step(a[i])
            assert np.array_equal(obs[i], o) and r[i] == ri and (term[i], trunc[i]) == (ti, tri)
            for name, v in inf.items():
                assert info[name][i] == v
            ended[i] = ti or tri
    assert sum(autoresets) >= len(TASKS)


def test_gymnasium_make_vec_uses_the_rust_vector_env():
    venv = gymnasium.make_vec(f"maple/{ENV}", num_envs=3, vectorization_mode="vector_entry_point", threads=2)
    assert isinstance(venv.unwrapped, maple.MapleVectorEnv)
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3,) + venv.single_observation_space.shape
    obs, r, term, trunc, _ = venv.step(venv.action_space.sample())
    assert r.shape == (3,) and term.dtype == bool


def test_bad_vector_input_is_a_value_error():
    venv = maple.make_vec(ENV, num_envs=2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions have shape \(2, 3\), expected \(2, 2\)"):
        venv.step(np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"instance 1: .*action\[0\] is NaN"):
        venv.step(np.array([[0.0, 0.0], [np.nan, 0.0]]))
    with pytest.raises(ValueError, match="threads = 0"):
        maple.make_vec(ENV, num_envs=2, threads=0)
