//! `Walker2d-v5`: a planar biped walking forward (`gymnasium/envs/mujoco/walker2d_v5.py`, with
//! its v5 model walker2d_v5.xml). MAPLE task: the left leg's and the right foot's limits (the
//! paper's foot_right_joint is `foot_joint`).

use super::{Data, EnvSpec, JointLimit, Noise, ObsWriter, Side, StepView, root_x, sum_sq};

pub(super) static SPEC: EnvSpec = EnvSpec {
    id: "Walker2d-v5",
    description: "Gymnasium Walker2d-v5 (planar biped, walk forward); MAPLE task: left leg and right foot limits",
    xml: include_str!("../../assets/walker2d_v5.xml"),
    frame_skip: 4,
    reset_noise_scale: 5e-3,
    qvel_noise: Noise::Uniform,
    angles_in_degrees: true,
    obs_dim: 17,
    obs_layout: &[("qpos[1:]", 8), ("qvel (clipped to [-10, 10])", 9)],
    nq: 9,
    nv: 9,
    act_dim: 6,
    action_bound: 1.0,
    reward_terms: &["reward_forward", "reward_ctrl", "reward_survive"],
    task_params: &[
        JointLimit {
            name: "thigh_left_joint_lower",
            joint: "thigh_left_joint",
            side: Side::Lower,
            low: -150.0,
            high: -135.0,
            default: -150.0,
        },
        JointLimit {
            name: "leg_left_joint_lower",
            joint: "leg_left_joint",
            side: Side::Lower,
            low: -150.0,
            high: -135.0,
            default: -150.0,
        },
        JointLimit {
            name: "foot_left_joint_lower",
            joint: "foot_left_joint",
            side: Side::Lower,
            low: -70.0,
            high: -45.0,
            default: -45.0,
        },
        JointLimit {
            name: "foot_joint_upper",
            joint: "foot_joint",
            side: Side::Upper,
            low: 45.0,
            high: 70.0,
            default: 45.0,
        },
    ],
    observe,
    forward_x: Some(root_x),
    reward,
};

/// qpos[1:], qvel clipped to ±10.
fn observe(d: &Data, w: &mut ObsWriter<'_>) {
    w.put(&d.qpos()[1..]);
    for &v in d.qvel() {
        w.push(v.clamp(-10.0, 10.0));
    }
}

/// forward_reward_weight 1, ctrl_cost_weight 1e-3, healthy_reward 1; healthy while
/// 0.8 < z < 2 and -1 < angle < 1 (open intervals), terminated when not.
fn reward(s: &StepView<'_>, terms: &mut [f64]) -> (f64, bool) {
    let qpos = s.data.qpos();
    let (z, angle) = (qpos[1], qpos[2]);
    let healthy = 0.8 < z && z < 2.0 && -1.0 < angle && angle < 1.0;
    let forward = s.vx;
    let survive = if healthy { 1.0 } else { 0.0 };
    let ctrl = 1e-3 * sum_sq(s.action);
    terms.copy_from_slice(&[forward, -ctrl, survive]);
    ((forward + survive) - ctrl, !healthy)
}
