//! `Ant-v5`: a quadruped walking forward (`gymnasium/envs/mujoco/ant_v5.py`).
//! MAPLE task: the upper limits of ankle_2 and ankle_3.

use super::{Data, EnvSpec, JointLimit, Noise, ObsWriter, Side, StepView, cfrc_ext_sq, sum_sq};

pub(super) static SPEC: EnvSpec = EnvSpec {
    id: "Ant-v5",
    description: "Gymnasium Ant-v5 (quadruped, walk forward); MAPLE task: ankle_2 and ankle_3 upper limits",
    xml: include_str!("../../assets/ant.xml"),
    frame_skip: 5,
    reset_noise_scale: 0.1,
    qvel_noise: Noise::Gaussian,
    angles_in_degrees: true,
    obs_dim: 105,
    obs_layout: &[("qpos[2:]", 13), ("qvel", 14), ("cfrc_ext[1:] (clipped to [-1, 1])", 78)],
    nq: 15,
    nv: 14,
    act_dim: 8,
    action_bound: 1.0,
    reward_terms: &[
        "reward_forward",
        "reward_ctrl",
        "reward_contact",
        "reward_survive",
    ],
    // The model's -30 lies outside MAPLE's [-64, -55]; the ABI needs low <= default <= high,
    // so the declared default is the nearest bound, -55 (README).
    task_params: &[
        JointLimit {
            name: "ankle_2_upper",
            joint: "ankle_2",
            side: Side::Upper,
            low: -64.0,
            high: -55.0,
            default: -55.0,
        },
        JointLimit {
            name: "ankle_3_upper",
            joint: "ankle_3",
            side: Side::Upper,
            low: -64.0,
            high: -55.0,
            default: -55.0,
        },
    ],
    observe,
    forward_x: Some(torso_x),
    reward,
};

/// qpos[2:], qvel, cfrc_ext of every body but the world clipped to ±1 (v5 default
/// `include_cfrc_ext_in_observation`).
fn observe(d: &Data, w: &mut ObsWriter<'_>) {
    w.put(&d.qpos()[2..]);
    w.put(d.qvel());
    for f in &d.cfrc_ext()[1..] {
        for &x in f {
            w.push(x.clamp(-1.0, 1.0));
        }
    }
}

/// The torso's xpos x (`main_body` 1).
fn torso_x(d: &Data) -> f64 {
    d.xpos()[1][0]
}

/// forward_reward_weight 1, ctrl_cost_weight 0.5, contact_cost_weight 5e-4 on clipped
/// cfrc_ext, healthy_reward 1; healthy while the state is finite and 0.2 <= z <= 1 (closed).
fn reward(s: &StepView<'_>, terms: &mut [f64]) -> (f64, bool) {
    let d = s.data;
    let qpos = d.qpos();
    let finite = qpos.iter().chain(d.qvel()).all(|x| x.is_finite());
    let healthy = finite && 0.2 <= qpos[2] && qpos[2] <= 1.0;
    let forward = s.vx;
    let survive = if healthy { 1.0 } else { 0.0 };
    let ctrl = 0.5 * sum_sq(s.action);
    let contact = 5e-4 * cfrc_ext_sq(d, Some(1.0));
    terms.copy_from_slice(&[forward, -ctrl, -contact, survive]);
    ((forward + survive) - (ctrl + contact), !healthy)
}
