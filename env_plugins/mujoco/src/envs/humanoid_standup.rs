//! `HumanoidStandup-v5`: the humanoid stands up from lying
//! (`gymnasium/envs/mujoco/humanoidstandup_v5.py`). MAPLE task: the range of right_hip_x, as
//! for Humanoid-v5. Its model differs from humanoid.xml (e.g. left_hip_y's range is -120..20).

use super::humanoid::{RIGHT_HIP_X, observe};
use super::{EnvSpec, Noise, StepView, cfrc_ext_sq, sum_sq};

pub(super) static SPEC: EnvSpec = EnvSpec {
    id: "HumanoidStandup-v5",
    description: "Gymnasium HumanoidStandup-v5 (stand up from lying); MAPLE task: right_hip_x range",
    xml: include_str!("../../assets/humanoidstandup.xml"),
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
    reward_terms: &["reward_linup", "reward_quadctrl", "reward_impact"],
    task_params: RIGHT_HIP_X,
    observe,
    forward_x: None,
    reward,
};

/// uph_cost_weight 1 on z / timestep, ctrl_cost_weight 0.1, impact_cost_weight 0.5e-6
/// (capped at 10), plus a constant +1 that has no term of its own; never terminates.
fn reward(s: &StepView<'_>, terms: &mut [f64]) -> (f64, bool) {
    let d = s.data;
    let linup = d.qpos()[2] / d.model().opt().timestep;
    let quadctrl = 0.1 * sum_sq(d.ctrl());
    let impact = (0.5e-6 * cfrc_ext_sq(d, None)).min(10.0);
    terms.copy_from_slice(&[linup, -quadctrl, -impact]);
    (linup - quadctrl - impact + 1.0, false)
}
