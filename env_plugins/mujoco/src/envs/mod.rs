//! The six Gymnasium v5 envs, one module each, as Gymnasium keeps one file per env.
//!
//! Each module states everything about its env in one [`EnvSpec`] table: id, model file, frame
//! skip, reset noise, observation layout, reward terms, termination and MAPLE.md's task
//! parameters (following `gymnasium/envs/mujoco/<env>_v5.py` of gymnasium 1.4.0 with its
//! constructor defaults). [`crate::MujocoEnv`] runs any table the same way, so adding an env is
//! one new file plus one line in `register!` below.

use crate::task::{self, TaskParamSpec};
use mujoco_rs::prelude::{MjData, MjModel};
use std::sync::Arc;

/// The simulation state every env function reads.
pub(crate) type Data = MjData<Arc<MjModel>>;

/// What one env is, as its Gymnasium file states it.
pub(crate) struct EnvSpec {
    /// The versioned id, as in Gymnasium.
    pub(crate) id: &'static str,
    /// One line for `maple envs list`.
    pub(crate) description: &'static str,
    /// The model file, embedded so the plugin has no run-time file dependency.
    pub(crate) xml: &'static str,
    /// MuJoCo steps per env step.
    pub(crate) frame_skip: usize,
    /// `reset_noise_scale` c: qpos += U(-c, c) and qvel += c-scaled noise of [`Self::qvel_noise`].
    pub(crate) reset_noise_scale: f64,
    /// The distribution of the qvel reset noise.
    pub(crate) qvel_noise: Noise,
    /// Whether the model file states angles in degrees (the unit of its task parameters).
    pub(crate) angles_in_degrees: bool,
    /// Observation length.
    pub(crate) obs_dim: usize,
    /// The observation as consecutive named ranges (name, length), summing to `obs_dim`.
    pub(crate) obs_layout: &'static [(&'static str, usize)],
    /// Lengths of qpos and qvel (checked against the compiled model by a test); the state
    /// vector of `get_state`/`set_state` is qpos then qvel.
    pub(crate) nq: usize,
    /// See [`Self::nq`].
    pub(crate) nv: usize,
    /// Number of actuators; every action lies in `[-action_bound, action_bound]` (the
    /// actuators' ctrlrange, checked against the model by a test).
    pub(crate) act_dim: usize,
    /// See [`Self::act_dim`].
    pub(crate) action_bound: f64,
    /// Names of the per-step reward terms (Gymnasium's `info` keys), in the order
    /// [`Self::reward`] writes them.
    pub(crate) reward_terms: &'static [&'static str],
    /// MAPLE.md's task distribution, in the model file's unit.
    pub(crate) task_params: &'static [JointLimit],
    /// Writes the observation (exactly `obs_dim` values).
    pub(crate) observe: fn(&Data, &mut ObsWriter<'_>),
    /// The x position whose finite difference is the forward velocity; `None` when the reward
    /// has no forward term.
    pub(crate) forward_x: Option<fn(&Data) -> f64>,
    /// Writes the reward terms and returns (reward, terminated) after a step.
    pub(crate) reward: fn(&StepView<'_>, &mut [f64]) -> (f64, bool),
}

/// How qvel is perturbed at reset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Noise {
    /// U(-c, c).
    Uniform,
    /// c · N(0, 1) (HalfCheetah, Ant).
    Gaussian,
}

/// Which end of a joint's range a task parameter sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Side {
    Lower,
    Upper,
}

/// A default task parameter: one end of one joint's range, in the model file's unit.
#[derive(Debug, Clone, Copy)]
pub(crate) struct JointLimit {
    pub(crate) name: &'static str,
    pub(crate) joint: &'static str,
    pub(crate) side: Side,
    pub(crate) low: f64,
    pub(crate) high: f64,
    pub(crate) default: f64,
}

/// What a reward function sees after a step.
pub(crate) struct StepView<'a> {
    /// The state after frame_skip MuJoCo steps and `mj_rnePostConstraint`.
    pub(crate) data: &'a Data,
    /// The action applied (already in `ctrl`).
    pub(crate) action: &'a [f64],
    /// (x after − x before) / dt of [`EnvSpec::forward_x`]; 0 without one.
    pub(crate) vx: f64,
}

/// Σ x² in order (numpy sums pairwise, so Gymnasium's rewards may differ in the last bits).
pub(crate) fn sum_sq(xs: &[f64]) -> f64 {
    xs.iter().map(|x| x * x).sum::<f64>()
}

/// Σ cfrc_ext² over every body, each entry first clipped to `±clip` if given.
pub(crate) fn cfrc_ext_sq(d: &Data, clip: Option<f64>) -> f64 {
    d.cfrc_ext()
        .iter()
        .flatten()
        .map(|&x| {
            let x = clip.map_or(x, |c| x.clamp(-c, c));
            x * x
        })
        .sum()
}

/// qpos[0], the root slide joint's x: the forward position of the planar envs.
pub(crate) fn root_x(d: &Data) -> f64 {
    d.qpos()[0]
}

/// Appends to an observation buffer; [`crate::MujocoEnv::observe`] checks the length first.
pub(crate) struct ObsWriter<'a> {
    pub(crate) out: &'a mut [f64],
    pub(crate) at: usize,
}

impl ObsWriter<'_> {
    /// Append a slice.
    pub(crate) fn put(&mut self, xs: &[f64]) {
        self.out[self.at..self.at + xs.len()].copy_from_slice(xs);
        self.at += xs.len();
    }
    /// Append one value.
    pub(crate) fn push(&mut self, x: f64) {
        self.out[self.at] = x;
        self.at += 1;
    }
}

/// Declares the env modules, the public [`EnvKind`] enum, [`EnvKind::ALL`] (the plugin's index
/// order) and the variant → table map, from one line per env.
macro_rules! register {
    ($($(#[$doc:meta])* $variant:ident => $module:ident,)+) => {
        $(mod $module;)+

        /// One of the envs of this plugin.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum EnvKind {
            $($(#[$doc])* $variant,)+
        }

        impl EnvKind {
            /// Every env, in the plugin's index order.
            pub const ALL: [EnvKind; [$(stringify!($variant)),+].len()] = [$(EnvKind::$variant),+];

            /// The table of this env.
            pub(crate) fn spec(self) -> &'static EnvSpec {
                match self {
                    $(EnvKind::$variant => &$module::SPEC,)+
                }
            }
        }
    };
}

register! {
    /// `Swimmer-v5` (swimmer.xml).
    Swimmer => swimmer,
    /// `HalfCheetah-v5` (half_cheetah.xml).
    HalfCheetah => half_cheetah,
    /// `Walker2d-v5` (walker2d_v5.xml).
    Walker2d => walker2d,
    /// `Ant-v5` (ant.xml).
    Ant => ant,
    /// `Humanoid-v5` (humanoid.xml).
    Humanoid => humanoid,
    /// `HumanoidStandup-v5` (humanoidstandup.xml).
    HumanoidStandup => humanoid_standup,
}

impl EnvKind {
    /// The versioned id, as in Gymnasium.
    pub fn id(self) -> &'static str {
        self.spec().id
    }

    /// The env with this id, if any.
    pub fn from_id(id: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.id() == id)
    }

    /// One line for `maple envs list`.
    pub fn description(self) -> &'static str {
        self.spec().description
    }

    /// The model file, embedded so the plugin has no run-time file dependency.
    pub fn xml(self) -> &'static str {
        self.spec().xml
    }

    /// `frame_skip`: MuJoCo steps per env step.
    pub fn frame_skip(self) -> usize {
        self.spec().frame_skip
    }

    /// `reset_noise_scale`.
    pub fn reset_noise_scale(self) -> f64 {
        self.spec().reset_noise_scale
    }

    /// Whether the model file states angles in degrees (all but HalfCheetah).
    pub fn angle_in_degrees(self) -> bool {
        self.spec().angles_in_degrees
    }

    /// Observation length (Gymnasium v5 defaults).
    pub fn obs_dim(self) -> usize {
        self.spec().obs_dim
    }

    /// Length of the state vector: qpos then qvel (nq + nv).
    pub fn state_dim(self) -> usize {
        self.spec().nq + self.spec().nv
    }

    /// The observation as named ranges, in order, for ABI 1.1's layout.
    pub fn obs_layout(self) -> Vec<maple_env_abi::export::ObsRangeDef> {
        let mut start = 0;
        self.spec()
            .obs_layout
            .iter()
            .map(|&(name, len)| {
                let r = maple_env_abi::export::ObsRangeDef {
                    name: name.to_string(),
                    start,
                    len,
                };
                start += len;
                r
            })
            .collect()
    }

    /// Action bounds (the actuators' ctrlrange; checked against the model by a test).
    pub fn action_bounds(self) -> (Vec<f64>, Vec<f64>) {
        let s = self.spec();
        (
            vec![-s.action_bound; s.act_dim],
            vec![s.action_bound; s.act_dim],
        )
    }

    /// Names of the per-step reward terms, Gymnasium's `info` keys. Their sum is the reward,
    /// except HumanoidStandup, whose reward adds a constant +1.
    pub fn reward_terms(self) -> &'static [&'static str] {
        self.spec().reward_terms
    }

    /// MAPLE.md's task distribution for this env, in the model file's unit.
    pub fn default_task_params(self) -> Vec<TaskParamSpec> {
        self.spec()
            .task_params
            .iter()
            .map(|p| TaskParamSpec {
                name: p.name.to_string(),
                attribute: match p.side {
                    Side::Lower => task::Attribute::JointRangeLower,
                    Side::Upper => task::Attribute::JointRangeUpper,
                },
                target: p.joint.to_string(),
                low: p.low,
                high: p.high,
                default: Some(p.default),
                unit: None,
            })
            .collect()
    }
}
