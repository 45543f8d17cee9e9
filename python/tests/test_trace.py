"""A trace of maple.make equals one of Gymnasium's own MuJoCo env started in the same state.

Both start from Gymnasium's post-reset state (ABI 1.1's set_state) and take the
same actions. Observations and terminated flags are compared bit for bit;
rewards and reward terms to 1e-12 relative, since sums of squares (control and
contact costs) are added in another order than numpy's pairwise sum (measured:
at most 1.1e-14, Ant-v5).
"""

from __future__ import annotations

import math

import gymnasium
import mujoco
import numpy as np
import pytest

import maple

STEPS = 100
REL = 1e-12
# The plugin's reward terms under Gymnasium's `info` names.
TERMS = {
    "Swimmer-v5": ["reward_forward", "reward_ctrl"],
    "HalfCheetah-v5": ["reward_forward", "reward_ctrl"],
    "Walker2d-v5": ["reward_forward", "reward_ctrl", "reward_survive"],
    "Ant-v5": ["reward_forward", "reward_ctrl", "reward_contact", "reward_survive"],
    "Humanoid-v5": ["reward_forward", "reward_ctrl", "reward_contact", "reward_survive"],
    "HumanoidStandup-v5": ["reward_linup", "reward_quadctrl", "reward_impact"],
}
# Task parameters that are joint range ends: (joint, 0 lower / 1 upper, in degrees).
# Ant-v5's declared defaults (-55 deg) are not its model file's (-30 deg), so its
# Gymnasium model gets the same ranges as maple's default task.
JOINTS = {
    "Ant-v5": {"ankle_2_upper": ("ankle_2", 1, True), "ankle_3_upper": ("ankle_3", 1, True)},
    "HalfCheetah-v5": {"bthigh_lower": ("bthigh", 0, False)},
}


def same_task(gym_env, env_id, task):
    """Give Gymnasium's model the joint ranges of maple's task."""
    u = gym_env.unwrapped
    for name, value in task.items():
        if name not in JOINTS.get(env_id, {}):
            continue
        joint, side, degrees = JOINTS[env_id][name]
        jid = mujoco.mj_name2id(u.model, mujoco.mjtObj.mjOBJ_JOINT, joint)
        # The plugin's conversion, Rust's f64::to_radians: x * (pi / 180).
        u.model.jnt_range[jid, side] = value * (math.pi / 180.0) if degrees else value
        u.model.jnt_limited[jid] = 1


def assert_trace_equal(env_id, task):
    ours = maple.make(env_id, task=task)
    gym_env = gymnasium.make(env_id)
    u = gym_env.unwrapped
    same_task(gym_env, env_id, ours.task if task is None else task)
    gym_obs, _ = gym_env.reset(seed=3)
    ours.reset(seed=0)  # another seed: the state comes from set_state
    obs = ours.set_state(np.concatenate([u.data.qpos, u.data.qvel]))
    np.testing.assert_array_equal(obs, gym_obs)
    rng = np.random.default_rng(11)
    low, high = u.action_space.low.astype(np.float64), u.action_space.high.astype(np.float64)
    for t in range(STEPS):
        a = rng.uniform(low, high)
        g = u.step(a)
        m = ours.step(a)
        np.testing.assert_array_equal(m[0], g[0], err_msg=f"{env_id} obs at step {t}")
        assert m[1] == pytest.approx(g[1], rel=REL, abs=1e-300), f"{env_id} reward at step {t}"
        assert m[2] == g[2], f"{env_id} terminated at step {t}"
        for term in TERMS[env_id]:
            assert m[4][term] == pytest.approx(g[4][term], rel=REL, abs=1e-300), f"{env_id} {term} at step {t}"
        if g[2]:
            break


@pytest.mark.parametrize("env_id", sorted(TERMS))
def test_default_task_traces_equal_gymnasium(env_id):
    assert_trace_equal(env_id, None)


def test_a_varied_task_traces_equal_gymnasium_with_the_same_joint_range():
    # HalfCheetah's task parameters are joint range ends in radians (its model file's unit).
    assert_trace_equal("HalfCheetah-v5", {"bthigh_lower": 0.3})
