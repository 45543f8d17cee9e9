//! `HalfCheetah-v5`: a planar cheetah running forward (`gymnasium/envs/mujoco/half_cheetah_v5.py`).
//! MAPLE task: the range of the back thigh.

use super::{Data, EnvSpec, JointLimit, Noise, ObsWriter, Side, StepView, root_x, sum_sq};

pub(super) static SPEC: EnvSpec = EnvSpec {
    id: "HalfCheetah-v5",
    description: "Gymnasium HalfCheetah-v5 (planar cheetah, run forward); MAPLE task: back-thigh range",
    xml: include_str!("../../assets/half_cheetah.xml"),
    frame_skip: 5,
    reset_noise_scale: 0.1,
    qvel_noise: Noise::Gaussian,
    // half_cheetah.xml sets `angle="radian"`.
    angles_in_degrees: false,
    obs_dim: 17,
    obs_layout: &[("qpos[1:]", 8), ("qvel", 9)],
    nq: 9,
    nv: 9,
    act_dim: 6,
    action_bound: 1.0,
    reward_terms: &["reward_forward", "reward_ctrl"],
    task_params: &[
        JointLimit {
            name: "bthigh_lower",
            joint: "bthigh",
            side: Side::Lower,
            low: -1.0,
            high: 1.45,
            default: -0.52,
        },
        JointLimit {
            name: "bthigh_upper",
            joint: "bthigh",
            side: Side::Upper,
            low: 0.5,
            high: 2.95,
            default: 1.05,
        },
    ],
    observe,
    forward_x: Some(root_x),
    reward,
};

/// qpos[1:] (without the root x), qvel.
fn observe(d: &Data, w: &mut ObsWriter<'_>) {
    w.put(&d.qpos()[1..]);
    w.put(d.qvel());
}

/// forward_reward_weight 1, ctrl_cost_weight 0.1; never terminates.
fn reward(s: &StepView<'_>, terms: &mut [f64]) -> (f64, bool) {
    let forward = s.vx;
    let ctrl = 0.1 * sum_sq(s.action);
    terms.copy_from_slice(&[forward, -ctrl]);
    (forward - ctrl, false)
}
