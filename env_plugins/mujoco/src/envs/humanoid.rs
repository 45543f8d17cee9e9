//! `Humanoid-v5`: a 3-D humanoid walking forward (`gymnasium/envs/mujoco/humanoid_v5.py`).
//! MAPLE task: the range of right_hip_x.

use super::{Data, EnvSpec, JointLimit, Noise, ObsWriter, Side, StepView, cfrc_ext_sq, sum_sq};

pub(super) static SPEC: EnvSpec = EnvSpec {
    id: "Humanoid-v5",
    description: "Gymnasium Humanoid-v5 (3-D humanoid, walk forward); MAPLE task: right_hip_x range",
    xml: include_str!("../../assets/humanoid.xml"),
    frame_skip: 5,
    reset_noise_scale: 1e-2,
    qvel_noise: Noise::Uniform,
    angles_in_degrees: true,
    obs_dim: 348,
    obs_layout: &[("qpos[2:]", 22), ("qvel", 23), ("cinert[1:]", 130), ("cvel[1:]", 78), ("qfrc_actuator[6:]", 17), ("cfrc_ext[1:]", 78)],
    nq: 24,
    nv: 23,
    act_dim: 17,
    action_bound: 0.4,
    reward_terms: &[
        "reward_forward",
        "reward_ctrl",
        "reward_contact",
        "reward_survive",
    ],
    task_params: RIGHT_HIP_X,
    observe,
    forward_x: Some(mass_centre_x),
    reward,
};

/// MAPLE.md's right_hip_x range; HumanoidStandup-v5 takes the same task.
pub(super) const RIGHT_HIP_X: &[JointLimit] = &[
    JointLimit {
        name: "right_hip_x_lower",
        joint: "right_hip_x",
        side: Side::Lower,
        low: -29.0,
        high: -20.0,
        default: -25.0,
    },
    JointLimit {
        name: "right_hip_x_upper",
        joint: "right_hip_x",
        side: Side::Upper,
        low: 5.0,
        high: 14.0,
        default: 5.0,
    },
];

/// qpos[2:], qvel, cinert[1:], cvel[1:], qfrc_actuator[6:], cfrc_ext[1:] (v5 defaults: no
/// world body, no free joint's actuator forces). HumanoidStandup-v5 observes the same.
pub(super) fn observe(d: &Data, w: &mut ObsWriter<'_>) {
    w.put(&d.qpos()[2..]);
    w.put(d.qvel());
    for c in &d.cinert()[1..] {
        w.put(c);
    }
    for c in &d.cvel()[1..] {
        w.put(c);
    }
    w.put(&d.qfrc_actuator()[6..]);
    for f in &d.cfrc_ext()[1..] {
        w.put(f);
    }
}

/// The mass-weighted centre of the bodies' `xipos` (Gymnasium's `mass_center`), x.
fn mass_centre_x(d: &Data) -> f64 {
    let mass = d.model().body_mass();
    let num: f64 = mass.iter().zip(d.xipos()).map(|(m, p)| m * p[0]).sum();
    num / mass.iter().sum::<f64>()
}

/// forward_reward_weight 1.25, ctrl_cost_weight 0.1, contact_cost_weight 5e-7 (capped at 10),
/// healthy_reward 5; healthy while 1 < z < 2 (open).
fn reward(s: &StepView<'_>, terms: &mut [f64]) -> (f64, bool) {
    let d = s.data;
    let qpos = d.qpos();
    let healthy = 1.0 < qpos[2] && qpos[2] < 2.0;
    let forward = 1.25 * s.vx;
    let survive = if healthy { 5.0 } else { 0.0 };
    let ctrl = 0.1 * sum_sq(d.ctrl());
    let contact = (5e-7 * cfrc_ext_sq(d, None)).min(10.0);
    terms.copy_from_slice(&[forward, -ctrl, -contact, survive]);
    ((forward + survive) - (ctrl + contact), !healthy)
}
