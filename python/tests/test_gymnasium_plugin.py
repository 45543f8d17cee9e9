"""maple-env-gymnasium: installed Gymnasium envs as maple envs (`gym:<id>`), through the
`maple` binary (a process with no Python) and through maple's own package."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = Path(__file__).resolve().parent


def run(maple_bin, plugin, *args, envs_file=None, extra_env=None, check=False):
    """`maple ARGS --plugin PLUGIN` with the envs file (default: the compiled-in one)."""
    env = dict(os.environ)
    env.pop("MAPLE_GYM_ENVS", None)
    if envs_file is not None:
        env["MAPLE_GYM_ENVS"] = str(envs_file)
    # The fixture envs are imported from here (Gymnasium's `module:Id`).
    env["PYTHONPATH"] = str(FIXTURES)
    env.update(extra_env or {})
    r = subprocess.run(
        [str(maple_bin), *args, "--plugin", str(plugin)],
        capture_output=True, text=True, env=env, timeout=600,
    )
    if check and r.returncode != 0:
        pytest.fail(f"maple {' '.join(args)} failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")
    return r


def test_the_default_envs_are_listed_with_their_task_parameters(maple_bin, gym_plugin):
    r = run(maple_bin, gym_plugin, "envs", "list", "--json", check=True)
    envs = {e["spec"]["id"]: e for e in json.loads(r.stdout) if e["spec"]["id"].startswith("gym:")}
    assert sorted(envs) == ["gym:Acrobot-v1", "gym:CartPole-v1", "gym:Pendulum-v1"]
    cp = envs["gym:CartPole-v1"]
    assert [(p["name"], p["low"], p["high"], p["default_value"]) for p in cp["spec"]["task_params"]] == [
        ("length", 0.25, 1.0, 0.5), ("masspole", 0.05, 0.5, 0.1)]
    assert cp["info"]["task_param_units"] == ["m", "kg"]
    # Discrete(2): two scores in [-1, 1]; the spec's step limit.
    assert (cp["spec"]["act_low"], cp["spec"]["act_high"]) == ([-1.0, -1.0], [1.0, 1.0])
    assert cp["spec"]["max_episode_steps"] == 500
    pendulum = envs["gym:Pendulum-v1"]["spec"]
    assert (pendulum["act_low"], pendulum["act_high"], pendulum["max_episode_steps"]) == ([-2.0], [2.0], 200)


@pytest.mark.parametrize("env_id", ["gym:CartPole-v1", "gym:Pendulum-v1", "gym:Acrobot-v1"])
def test_envs_check_passes(maple_bin, gym_plugin, env_id):
    r = run(maple_bin, gym_plugin, "envs", "check", env_id, "--json")
    assert r.returncode == 0, r.stdout + r.stderr
    checks = {c["name"]: c for c in json.loads(r.stdout)["checks"]}
    assert not [c for c in checks.values() if c["status"] == "fail"]
    for name in ["same_seed_same_trajectory", "other_seed_differs", "bad_task_params_refused",
                 "action_bounds_clipped", "nan_action_refused", "create_low", "create_high"]:
        assert checks[name]["status"] == "pass", checks[name]
    if env_id == "gym:Pendulum-v1":
        # Never terminates: the host's truncation and Gymnasium's TimeLimit agree on step 200.
        assert checks["truncation_at_limit"]["status"] == "pass", checks["truncation_at_limit"]


def test_maple_trains_on_cartpole_the_same_at_one_and_two_threads(maple_bin, gym_plugin, tmp_path):
    runs = {}
    for threads in ["1", "2"]:
        out = tmp_path / f"run-t{threads}"
        run(maple_bin, gym_plugin, "train", "--env", "gym:CartPole-v1", "--method", "maple-p",
            "--optimizer", "cmaes", "--train-tasks", "3", "--depth", "1", "--iterations", "2",
            "--seed", "4", "--threads", threads, "--out", str(out), check=True)
        runs[threads] = out
    out = runs["1"]
    for f in ["config.json", "meta_policy.json", "returns.csv", "train_tasks.csv", "summary.json"]:
        assert (out / f).is_file(), f"{f} missing from the run folder"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["env"] == "gym:CartPole-v1"
    tasks = (out / "train_tasks.csv").read_text().splitlines()
    assert tasks[0].startswith("task,length,masspole,"), tasks[0]
    assert len(tasks) == 1 + 3
    # Episodes are fixed by their seeds, whichever thread runs them.
    for f in ["returns.csv", "train_tasks.csv", "reward_matrix.csv"]:
        assert (runs["1"] / f).read_bytes() == (runs["2"] / f).read_bytes(), f
    reuse = [
        json.loads(run(maple_bin, gym_plugin, "reuse", "--run", str(d), "--test-tasks", "2",
                       "--seed", "9", "--json", check=True).stdout)["returns"]
        for d in runs.values()
    ]
    assert reuse[0] == reuse[1]


def cartpole_reference(length, masspole, seed, actions):
    """The same episode in Gymnasium itself, the task set as the default envs file says."""
    env = gymnasium.make("CartPole-v1")
    u = env.unwrapped
    u.length, u.masspole = length, masspole
    u.polemass_length, u.total_mass = masspole * length, masspole + u.masscart
    obs, _ = env.reset(seed=seed)
    trace = [np.asarray(obs, dtype=np.float64)]
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        trace.append(np.asarray(obs, dtype=np.float64))
        if term or trunc:
            break
    return np.array(trace)


def maple_trace(plugin, task, seed, scores):
    import maple

    env = maple.make("gym:CartPole-v1", task=task, plugin=plugin)
    obs, _ = env.reset(seed=seed)
    trace = [obs]
    for s in scores:
        obs, r, term, trunc, _ = env.step(np.array(s, dtype=np.float64))
        trace.append(obs)
        if term or trunc:
            break
    env.close()
    return np.array(trace)


def test_the_task_reaches_the_env_and_the_seed_fixes_the_episode(gym_plugin):
    rng = np.random.default_rng(7)
    scores = rng.uniform(-1.0, 1.0, size=(40, 2))
    # Discrete(2): the action is the argmax of the two scores.
    actions = [int(np.argmax(s)) for s in scores]
    short = maple_trace(gym_plugin, {"length": 0.25, "masspole": 0.1}, 11, scores)
    long = maple_trace(gym_plugin, {"length": 1.0, "masspole": 0.1}, 11, scores)
    assert np.array_equal(short[0], long[0]), "the seed alone fixes the first observation"
    assert not np.array_equal(short[1:5], long[1:5]), "another pole length, another trajectory"
    assert np.array_equal(short, maple_trace(gym_plugin, {"length": 0.25, "masspole": 0.1}, 11, scores))
    # Bit for bit what Gymnasium gives with the attributes set by hand.
    for task, trace in [((0.25, 0.1), short), ((1.0, 0.1), long)]:
        ref = cartpole_reference(*task, 11, actions)
        assert trace.shape == ref.shape and np.array_equal(trace, ref), task
    heavy = maple_trace(gym_plugin, {"length": 0.5, "masspole": 0.5}, 11, scores)
    assert np.array_equal(heavy, cartpole_reference(0.5, 0.5, 11, actions))


def test_pendulum_gravity_is_a_constructor_argument(gym_plugin):
    import maple

    def trace(task):
        env = maple.make("gym:Pendulum-v1", task=task, plugin=gym_plugin)
        obs, _ = env.reset(seed=5)
        out = [obs]
        for _ in range(10):
            obs, *_ = env.step(np.array([0.5]))
            out.append(obs)
        return np.array(out)

    ref_env = gymnasium.make("Pendulum-v1", g=12.0)
    obs, _ = ref_env.reset(seed=5)
    ref = [np.asarray(obs, dtype=np.float64)]
    for _ in range(10):
        obs, *_ = ref_env.step(np.array([0.5], dtype=np.float32))
        ref.append(np.asarray(obs, dtype=np.float64))
    assert np.array_equal(trace({"g": 12.0}), np.array(ref))
    assert not np.array_equal(trace({"g": 8.0}), np.array(ref))


def write(tmp_path, text):
    p = tmp_path / "envs.toml"
    p.write_text(text)
    return p


CARTPOLE_PARAM = """
[[env.param]]
name = "length"
low = 0.25
high = 1.0
default = 0.5
attribute = "length"
"""


@pytest.mark.parametrize(
    "body, needles",
    [
        ("[[env]\nid = 1", ["MAPLE_GYM_ENVS=", "not a valid envs file", "line 1"]),
        ('[[env]]\nid = "CartPole-v1"\n' + CARTPOLE_PARAM.replace("low = 0.25", "low = 2.0"),
         ["`length`", "low <= default <= high"]),
        ('[[env]]\nid = "NoSuchEnv-v0"\n', ["env `NoSuchEnv-v0`", "NameNotFound", "doesn't exist", "(at "]),
        ('[[env]]\nid = "CartPole-v1"\n' + CARTPOLE_PARAM.replace('attribute = "length"', 'attribute = "lenght"'),
         ["`length`", "no attribute `lenght`"]),
        ('[[env]]\nid = "gym_fixture:TupleObs-v0"\n', ["observation space Tuple", "not supported"]),
        ('[[env]]\nid = "Pendulum-v1"\n[[env.param]]\nname = "g"\nlow = 8.0\nhigh = 12.0\n'
         'default = 10.0\nkwarg = "gravity"\n', ["Pendulum-v1", "gravity"]),
    ],
    ids=["toml-syntax", "low-above-default", "unknown-gymnasium-id", "misspelled-attribute",
         "unsupported-space", "unknown-kwarg"],
)
def test_a_bad_envs_file_refuses_the_plugin_naming_the_problem(maple_bin, gym_plugin, tmp_path, body, needles):
    r = run(maple_bin, gym_plugin, "envs", "list", envs_file=write(tmp_path, body))
    assert r.returncode not in (0, -6), r  # an error exit, never an abort
    assert r.returncode > 0
    for needle in needles:
        assert needle in r.stderr, f"{needle!r} not in:\n{r.stderr}"
    assert "returned NULL" in r.stderr


def test_an_unknown_gym_id_is_refused(maple_bin, gym_plugin, tmp_path):
    r = run(maple_bin, gym_plugin, "train", "--env", "gym:CartPole-v9", "--train-tasks", "2",
            "--out", str(tmp_path / "run"))
    assert r.returncode > 0
    assert "gym:CartPole-v9" in r.stderr
    assert not (tmp_path / "run").exists()


def test_an_exception_in_step_is_an_error_with_the_python_message(maple_bin, gym_plugin, tmp_path):
    envs = write(tmp_path, '[[env]]\nid = "gym_fixture:Raising-v0"\n')
    r = run(maple_bin, gym_plugin, "envs", "check", "gym:gym_fixture:Raising-v0", envs_file=envs)
    assert r.returncode > 0, r.stdout
    out = r.stdout + r.stderr
    assert "Python raised in step: RuntimeError: the fixture env fails at step 3" in out, out
    assert "gym_fixture/__init__.py" in out and "in step)" in out, out  # where it was raised


def test_a_venv_of_another_kind_is_refused_naming_what_to_set(maple_bin, gym_plugin, tmp_path):
    r = run(maple_bin, gym_plugin, "envs", "list", extra_env={"MAPLE_GYM_VENV": str(tmp_path)})
    assert r.returncode > 0
    assert f"MAPLE_GYM_VENV={tmp_path}" in r.stderr and "is not a venv of Python" in r.stderr, r.stderr


def test_a_venv_without_gymnasium_is_refused_naming_what_to_set(maple_bin, gym_plugin, tmp_path):
    version = f"python{sys.version_info.major}.{sys.version_info.minor}"
    (tmp_path / "lib" / version / "site-packages").mkdir(parents=True)
    r = run(maple_bin, gym_plugin, "envs", "list", extra_env={"MAPLE_GYM_VENV": str(tmp_path)})
    assert r.returncode > 0
    assert "cannot import gymnasium" in r.stderr and f"MAPLE_GYM_VENV={tmp_path} has no gymnasium" in r.stderr, r.stderr


def test_fixed_make_kwargs_and_the_step_limit_of_the_envs_file_reach_the_env(maple_bin, gym_plugin, tmp_path):
    envs = write(tmp_path, '[[env]]\nid = "CartPole-v1"\nmax_episode_steps = 100\n'
                           'make_kwargs = { sutton_barto_reward = true }\n')
    r = run(maple_bin, gym_plugin, "envs", "check", "gym:CartPole-v1", "--json", envs_file=envs, check=True)
    checks = {c["name"]: c["detail"] for c in json.loads(r.stdout)["checks"]}
    assert "/ 100 steps" in checks["spec"], checks["spec"]
    # Sutton and Barto's reward is 0 on a step that does not end the episode (Gymnasium's is 1).
    assert checks["step"].startswith("reward 0 "), checks["step"]
