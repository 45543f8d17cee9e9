//! `Swimmer-v5`: a 3-link swimmer in viscous fluid (`gymnasium/envs/mujoco/swimmer_v5.py`).
//! MAPLE task: the limits of the two rotor joints (the paper's rot2/rot3).

use super::{Data, EnvSpec, JointLimit, Noise, ObsWriter, Side, StepView, root_x, sum_sq};

pub(super) static SPEC: EnvSpec = EnvSpec {
    id: "Swimmer-v5",
    description: "Gymnasium Swimmer-v5 (3-link swimmer in viscous fluid); MAPLE task: rotor joint limits",
    xml: include_str!("../../assets/swimmer.xml"),
    frame_skip: 4,
    reset_noise_scale: 0.1,
    qvel_noise: Noise::Uniform,
    angles_in_degrees: true,
    obs_dim: 8,
    obs_layout: &[("qpos[2:]", 3), ("qvel", 5)],
    nq: 5,
    nv: 5,
    act_dim: 2,
    action_bound: 1.0,
    reward_terms: &["reward_forward", "reward_ctrl"],
    task_params: &[
        JointLimit {
            name: "motor1_rot_lower",
            joint: "motor1_rot",
            side: Side::Lower,
            low: -129.0,
            high: -80.0,
            default: -100.0,
        },
        JointLimit {
            name: "motor2_rot_upper",
            joint: "motor2_rot",
            side: Side::Upper,
            low: 80.0,
            high: 129.0,
            default: 100.0,
        },
    ],
    observe,
    forward_x: Some(root_x),
    reward,
};

/// qpos[2:] (without the x, y of the front tip), qvel.
fn observe(d: &Data, w: &mut ObsWriter<'_>) {
    w.put(&d.qpos()[2..]);
    w.put(d.qvel());
}

/// forward_reward_weight 1, ctrl_cost_weight 1e-4; never terminates.
fn reward(s: &StepView<'_>, terms: &mut [f64]) -> (f64, bool) {
    let forward = s.vx;
    let ctrl = 1e-4 * sum_sq(s.action);
    terms.copy_from_slice(&[forward, -ctrl]);
    (forward - ctrl, false)
}
