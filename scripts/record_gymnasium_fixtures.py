#!/usr/bin/env python3
"""Record Gymnasium v5 MuJoCo trajectories as fidelity fixtures for maple-env-mujoco.

Run inside the pinned venv (scripts/setup_gymnasium_venv.sh):

    .venv-gymnasium/bin/python scripts/record_gymnasium_fixtures.py

For each of the six envs and two variants (the default model, and one task with varied
joint ranges set the Gymnasium way, `model.jnt_range[id] = ...` after construction) it
stores, in env_plugins/mujoco/tests/fixtures/<EnvId>_<variant>.json:
  - the state after `env.reset(seed=SEED)` (qpos, qvel) and the reset observation,
  - a fixed pseudo-random action sequence (numpy default_rng, uniform over the action box),
  - per step: observation, reward, Gymnasium's reward terms (info["reward_*"]), terminated.
Steps go on past a termination (on env.unwrapped, so no wrapper interferes): the dynamics
after a fall are still the dynamics, and the terminated flag is compared per step.
Floats are written with repr(), which round-trips float64 exactly.
"""
import json
import math
import os
import sys
import tempfile

import gymnasium as gym
import mujoco
import numpy as np

PINNED = {"gymnasium": "1.4.0", "mujoco": "3.17.0"}
SEED = 42
STEPS = 200
OUT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "env_plugins", "mujoco", "tests", "fixtures"))

# Varied task: task-parameter name -> (joint, 0 = lower / 1 = upper, value in the model file's unit).
VARIED = {
    "Swimmer-v5": {"motor1_rot_lower": ("motor1_rot", 0, -85.0), "motor2_rot_upper": ("motor2_rot", 1, 120.0)},
    "HalfCheetah-v5": {"bthigh_lower": ("bthigh", 0, 0.3), "bthigh_upper": ("bthigh", 1, 2.0)},
    "Walker2d-v5": {
        "thigh_left_joint_lower": ("thigh_left_joint", 0, -140.0),
        "leg_left_joint_lower": ("leg_left_joint", 0, -138.0),
        "foot_left_joint_lower": ("foot_left_joint", 0, -60.0),
        "foot_joint_upper": ("foot_joint", 1, 65.0),
    },
    "Ant-v5": {"ankle_2_upper": ("ankle_2", 1, -58.0), "ankle_3_upper": ("ankle_3", 1, -62.0)},
    "Humanoid-v5": {"right_hip_x_lower": ("right_hip_x", 0, -21.0), "right_hip_x_upper": ("right_hip_x", 1, 12.0)},
    "HumanoidStandup-v5": {"right_hip_x_lower": ("right_hip_x", 0, -28.0), "right_hip_x_upper": ("right_hip_x", 1, 9.0)},
}
DEGREES = {"Swimmer-v5", "Walker2d-v5", "Ant-v5", "Humanoid-v5", "HumanoidStandup-v5"}
TERMS = {
    "Swimmer-v5": ["reward_forward", "reward_ctrl"],
    "HalfCheetah-v5": ["reward_forward", "reward_ctrl"],
    "Walker2d-v5": ["reward_forward", "reward_ctrl", "reward_survive"],
    "Ant-v5": ["reward_forward", "reward_ctrl", "reward_contact", "reward_survive"],
    "Humanoid-v5": ["reward_forward", "reward_ctrl", "reward_contact", "reward_survive"],
    "HumanoidStandup-v5": ["reward_linup", "reward_quadctrl", "reward_impact"],
}


def floats(a):
    return [float(x) for x in np.asarray(a, dtype=np.float64).ravel()]


def record(env_id, variant):
    env = gym.make(env_id)
    u = env.unwrapped
    params = {}
    if variant == "varied":
        for name, (joint, side, value) in VARIED[env_id].items():
            jid = mujoco.mj_name2id(u.model, mujoco.mjtObj.mjOBJ_JOINT, joint)
            assert jid >= 0, joint
            # Same conversion as Rust's f64::to_radians: x * (pi / 180).
            rad = value * (math.pi / 180.0) if env_id in DEGREES else value
            u.model.jnt_range[jid, side] = rad
            u.model.jnt_limited[jid] = 1
            params[name] = value
    _, _ = env.reset(seed=SEED)
    reset_obs = u._get_obs()
    qpos0 = u.data.qpos.copy()
    qvel0 = u.data.qvel.copy()
    rng = np.random.default_rng(SEED + 1)
    low, high = env.action_space.low.astype(np.float64), env.action_space.high.astype(np.float64)
    actions, obs, rewards, terminated = [], [], [], []
    terms = {t: [] for t in TERMS[env_id]}
    for _ in range(STEPS):
        a = rng.uniform(low, high)
        o, r, term, trunc, info = u.step(a)
        assert not trunc
        actions.append(floats(a))
        obs.append(floats(o))
        rewards.append(float(r))
        terminated.append(bool(term))
        for t in terms:
            terms[t].append(float(info[t]))
    ranges = {}
    for j in range(u.model.njnt):
        if u.model.jnt_limited[j]:
            ranges[mujoco.mj_id2name(u.model, mujoco.mjtObj.mjOBJ_JOINT, j)] = floats(u.model.jnt_range[j])
    env.close()
    return {
        "env_id": env_id,
        "variant": variant,
        "versions": PINNED,
        "seed": SEED,
        "task_params": params,
        "jnt_range_rad": ranges,
        "qpos": floats(qpos0),
        "qvel": floats(qvel0),
        "reset_obs": floats(reset_obs),
        "actions": actions,
        "obs": obs,
        "rewards": rewards,
        "reward_terms": terms,
        "terminated": terminated,
    }


def main():
    got = {"gymnasium": gym.__version__, "mujoco": mujoco.__version__}
    if got != PINNED:
        sys.exit(f"record_gymnasium_fixtures: need {PINNED}, have {got}")
    os.makedirs(OUT, exist_ok=True)
    # MuJoCo writes MUJOCO_LOG.TXT (a settotalmass deprecation warning) into the working directory.
    os.chdir(tempfile.mkdtemp(prefix="maple-fixtures-"))
    for env_id in TERMS:
        for variant in ("default", "varied"):
            fx = record(env_id, variant)
            path = os.path.join(OUT, f"{env_id}_{variant}.json")
            with open(path, "w") as f:
                json.dump(fx, f, separators=(",", ":"))
            print(f"{path}: {STEPS} steps, first termination at "
                  f"{fx['terminated'].index(True) if True in fx['terminated'] else None}")


if __name__ == "__main__":
    main()
