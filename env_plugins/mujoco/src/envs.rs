//! The six Gymnasium v5 envs on mujoco-rs: models, observations, rewards, termination, reset.
//!
//! Each follows `gymnasium/envs/mujoco/<env>_v5.py` (gymnasium 1.4.0) with its constructor
//! defaults: one step writes the action into `ctrl`, runs `mj_step` frame_skip times and one
//! `mj_rnePostConstraint` (so `cfrc_ext` is current), then reads observation and reward.

use crate::rng::SplitMix64;
use crate::task::{self, ResolvedParam, TaskParamSpec};
use crate::{MujocoEnvError, log_hook};
use mujoco_rs::prelude::{MjData, MjModel};
use std::sync::{Arc, OnceLock};

/// One of the six tasks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EnvKind {
    /// `Swimmer-v5` (swimmer.xml).
    Swimmer,
    /// `HalfCheetah-v5` (half_cheetah.xml).
    HalfCheetah,
    /// `Walker2d-v5` (walker2d_v5.xml).
    Walker2d,
    /// `Ant-v5` (ant.xml).
    Ant,
    /// `Humanoid-v5` (humanoid.xml).
    Humanoid,
    /// `HumanoidStandup-v5` (humanoidstandup.xml).
    HumanoidStandup,
}

/// A default task parameter: (name, joint, 0 lower / 1 upper, low, high, default), model-file unit.
type DefaultParam = (&'static str, &'static str, usize, f64, f64, f64);

impl EnvKind {
    /// All six, in the plugin's index order.
    pub const ALL: [EnvKind; 6] = [
        EnvKind::Swimmer,
        EnvKind::HalfCheetah,
        EnvKind::Walker2d,
        EnvKind::Ant,
        EnvKind::Humanoid,
        EnvKind::HumanoidStandup,
    ];

    /// The versioned id, as in Gymnasium.
    pub fn id(self) -> &'static str {
        match self {
            EnvKind::Swimmer => "Swimmer-v5",
            EnvKind::HalfCheetah => "HalfCheetah-v5",
            EnvKind::Walker2d => "Walker2d-v5",
            EnvKind::Ant => "Ant-v5",
            EnvKind::Humanoid => "Humanoid-v5",
            EnvKind::HumanoidStandup => "HumanoidStandup-v5",
        }
    }

    /// The env with this id, if any.
    pub fn from_id(id: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.id() == id)
    }

    /// One line for `maple envs list`.
    pub fn description(self) -> &'static str {
        match self {
            EnvKind::Swimmer => {
                "Gymnasium Swimmer-v5 (3-link swimmer in viscous fluid); MAPLE task: rotor joint limits"
            }
            EnvKind::HalfCheetah => {
                "Gymnasium HalfCheetah-v5 (planar cheetah, run forward); MAPLE task: back-thigh range"
            }
            EnvKind::Walker2d => {
                "Gymnasium Walker2d-v5 (planar biped, walk forward); MAPLE task: left leg and right foot limits"
            }
            EnvKind::Ant => {
                "Gymnasium Ant-v5 (quadruped, walk forward); MAPLE task: ankle_2 and ankle_3 upper limits"
            }
            EnvKind::Humanoid => {
                "Gymnasium Humanoid-v5 (3-D humanoid, walk forward); MAPLE task: right_hip_x range"
            }
            EnvKind::HumanoidStandup => {
                "Gymnasium HumanoidStandup-v5 (stand up from lying); MAPLE task: right_hip_x range"
            }
        }
    }

    /// The model file, embedded so the plugin has no run-time file dependency.
    pub fn xml(self) -> &'static str {
        match self {
            EnvKind::Swimmer => include_str!("../assets/swimmer.xml"),
            EnvKind::HalfCheetah => include_str!("../assets/half_cheetah.xml"),
            EnvKind::Walker2d => include_str!("../assets/walker2d_v5.xml"),
            EnvKind::Ant => include_str!("../assets/ant.xml"),
            EnvKind::Humanoid => include_str!("../assets/humanoid.xml"),
            EnvKind::HumanoidStandup => include_str!("../assets/humanoidstandup.xml"),
        }
    }

    /// `frame_skip`: MuJoCo steps per env step.
    pub fn frame_skip(self) -> usize {
        match self {
            EnvKind::Swimmer | EnvKind::Walker2d => 4,
            _ => 5,
        }
    }

    /// `reset_noise_scale`.
    pub fn reset_noise_scale(self) -> f64 {
        match self {
            EnvKind::Swimmer | EnvKind::HalfCheetah | EnvKind::Ant => 0.1,
            EnvKind::Walker2d => 5e-3,
            EnvKind::Humanoid | EnvKind::HumanoidStandup => 1e-2,
        }
    }

    /// Whether qvel noise is Gaussian (HalfCheetah, Ant) rather than uniform.
    fn gaussian_qvel_noise(self) -> bool {
        matches!(self, EnvKind::HalfCheetah | EnvKind::Ant)
    }

    /// Whether the model file states angles in degrees (all but HalfCheetah).
    pub fn angle_in_degrees(self) -> bool {
        self != EnvKind::HalfCheetah
    }

    /// Observation length (Gymnasium v5 defaults).
    pub fn obs_dim(self) -> usize {
        match self {
            EnvKind::Swimmer => 8,
            EnvKind::HalfCheetah | EnvKind::Walker2d => 17,
            EnvKind::Ant => 105,
            EnvKind::Humanoid | EnvKind::HumanoidStandup => 348,
        }
    }

    /// Action bounds (the actuators' ctrlrange; checked against the model by a test).
    pub fn action_bounds(self) -> (Vec<f64>, Vec<f64>) {
        let (n, b) = match self {
            EnvKind::Swimmer => (2, 1.0),
            EnvKind::HalfCheetah | EnvKind::Walker2d => (6, 1.0),
            EnvKind::Ant => (8, 1.0),
            EnvKind::Humanoid | EnvKind::HumanoidStandup => (17, 0.4),
        };
        (vec![-b; n], vec![b; n])
    }

    /// Names of the per-step reward terms, Gymnasium's `info` keys. Their sum is the reward,
    /// except HumanoidStandup, whose reward adds a constant +1.
    pub fn reward_terms(self) -> &'static [&'static str] {
        match self {
            EnvKind::Swimmer | EnvKind::HalfCheetah => &["reward_forward", "reward_ctrl"],
            EnvKind::Walker2d => &["reward_forward", "reward_ctrl", "reward_survive"],
            EnvKind::Ant | EnvKind::Humanoid => &[
                "reward_forward",
                "reward_ctrl",
                "reward_contact",
                "reward_survive",
            ],
            EnvKind::HumanoidStandup => &["reward_linup", "reward_quadctrl", "reward_impact"],
        }
    }

    fn default_params_table(self) -> &'static [DefaultParam] {
        match self {
            EnvKind::Swimmer => &[
                ("motor1_rot_lower", "motor1_rot", 0, -129.0, -80.0, -100.0),
                ("motor2_rot_upper", "motor2_rot", 1, 80.0, 129.0, 100.0),
            ],
            EnvKind::HalfCheetah => &[
                ("bthigh_lower", "bthigh", 0, -1.0, 1.45, -0.52),
                ("bthigh_upper", "bthigh", 1, 0.5, 2.95, 1.05),
            ],
            EnvKind::Walker2d => &[
                (
                    "thigh_left_joint_lower",
                    "thigh_left_joint",
                    0,
                    -150.0,
                    -135.0,
                    -150.0,
                ),
                (
                    "leg_left_joint_lower",
                    "leg_left_joint",
                    0,
                    -150.0,
                    -135.0,
                    -150.0,
                ),
                (
                    "foot_left_joint_lower",
                    "foot_left_joint",
                    0,
                    -70.0,
                    -45.0,
                    -45.0,
                ),
                ("foot_joint_upper", "foot_joint", 1, 45.0, 70.0, 45.0),
            ],
            // The model's -30 lies outside MAPLE's [-64, -55]; the ABI needs low <= default <= high,
            // so the declared default is the nearest bound, -55 (README).
            EnvKind::Ant => &[
                ("ankle_2_upper", "ankle_2", 1, -64.0, -55.0, -55.0),
                ("ankle_3_upper", "ankle_3", 1, -64.0, -55.0, -55.0),
            ],
            EnvKind::Humanoid | EnvKind::HumanoidStandup => &[
                ("right_hip_x_lower", "right_hip_x", 0, -29.0, -20.0, -25.0),
                ("right_hip_x_upper", "right_hip_x", 1, 5.0, 14.0, 5.0),
            ],
        }
    }

    /// MAPLE.md's task distribution for this env, in the model file's unit.
    pub fn default_task_params(self) -> Vec<TaskParamSpec> {
        self.default_params_table()
            .iter()
            .map(|&(name, joint, side, low, high, default)| TaskParamSpec {
                name: name.to_string(),
                attribute: if side == 0 {
                    task::Attribute::JointRangeLower
                } else {
                    task::Attribute::JointRangeUpper
                },
                target: joint.to_string(),
                low,
                high,
                default: Some(default),
                unit: None,
            })
            .collect()
    }
}

/// The compiled, unmodified model of `env`, compiled once per process.
///
/// Why cached: compiling takes milliseconds and logs a deprecation warning for
/// half_cheetah.xml; copying a compiled model is much cheaper.
pub(crate) fn base_model(env: EnvKind) -> Result<&'static MjModel, MujocoEnvError> {
    static MODELS: [OnceLock<Result<MjModel, String>>; 6] = [
        OnceLock::new(),
        OnceLock::new(),
        OnceLock::new(),
        OnceLock::new(),
        OnceLock::new(),
        OnceLock::new(),
    ];
    log_hook::ensure_installed();
    // The index is in range: ALL lists every variant.
    let i = EnvKind::ALL.iter().position(|&k| k == env).unwrap_or(0);
    MODELS[i]
        .get_or_init(|| {
            MjModel::from_xml_string(env.xml())
                .map_err(|e| format!("{}: compiling the model failed: {e}", env.id()))
        })
        .as_ref()
        .map_err(|e| MujocoEnvError::Model(e.clone()))
}

/// What one step produced besides the observation and reward terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOut {
    /// The scalar reward.
    pub reward: f64,
    /// The MDP reached a terminal state (unhealthy). Never set by Swimmer, HalfCheetah, HumanoidStandup.
    pub terminated: bool,
}

/// One env instance: a task's model and its simulation state.
///
/// Truncation at 1000 steps is the host's job (`max_episode_steps`); stepping on after a
/// termination is allowed (the fidelity fixtures do so).
pub struct MujocoEnv {
    kind: EnvKind,
    data: MjData<Arc<MjModel>>,
    init_qpos: Vec<f64>,
    init_qvel: Vec<f64>,
    dt: f64,
    params: Vec<ResolvedParam>,
}

impl std::fmt::Debug for MujocoEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MujocoEnv")
            .field("kind", &self.kind)
            .field("params", &self.params)
            .finish()
    }
}

impl MujocoEnv {
    /// The unmodified Gymnasium v5 env (no task parameter applied; Ant keeps its -30° limits).
    pub fn new(kind: EnvKind) -> Result<Self, MujocoEnvError> {
        let model = base_model(kind)?.clone();
        Self::from_model(kind, model, Vec::new())
    }

    /// The env of one task: `task_params` in the order of [`crate::task_spec`] for `options`
    /// (MAPLE.md's distribution when `options` is `None`). Refuses a wrong count, NaN,
    /// out-of-bounds values, a joint whose lower limit is not below its upper one, and bad options.
    pub fn with_task(
        kind: EnvKind,
        task_params: &[f64],
        options: Option<&str>,
    ) -> Result<Self, MujocoEnvError> {
        let specs = task::parse_options(options)?.unwrap_or_else(|| kind.default_task_params());
        let mut model = base_model(kind)?.clone();
        let params = task::resolve(kind, &model, &specs)?;
        let mass_changed = task::apply(kind, &mut model, &params, task_params)?;
        if mass_changed {
            // mj_setConst recomputes what depends on masses (subtree masses, dof_M0, ...).
            let mut data = MjData::new(&mut model);
            data.set_const();
        }
        Self::from_model(kind, model, params)
    }

    fn from_model(
        kind: EnvKind,
        model: MjModel,
        params: Vec<ResolvedParam>,
    ) -> Result<Self, MujocoEnvError> {
        let dt = model.opt().timestep * kind.frame_skip() as f64;
        let model = Arc::new(model);
        let data = MjData::try_new(model)
            .map_err(|e| MujocoEnvError::Model(format!("{}: {e}", kind.id())))?;
        // Gymnasium's init_qpos / init_qvel: the fresh data's state (qpos0, zero velocity).
        let init_qpos = data.qpos().to_vec();
        let init_qvel = data.qvel().to_vec();
        Ok(Self {
            kind,
            data,
            init_qpos,
            init_qvel,
            dt,
            params,
        })
    }

    /// Which env this is.
    pub fn kind(&self) -> EnvKind {
        self.kind
    }

    /// The compiled model of this task.
    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// The simulation state (read-only), for tests and diagnostics.
    pub fn data(&self) -> &MjData<Arc<MjModel>> {
        &self.data
    }

    /// Control period: model timestep × frame_skip.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Start an episode: `mj_resetData`, then qpos = qpos0 + U(-c, c), qvel = 0 + noise
    /// (uniform, or c·N(0,1) for HalfCheetah and Ant) from a SplitMix64 stream seeded by
    /// `seed`, then `mj_forward`. Writes the first observation.
    pub fn reset(&mut self, seed: u64, obs: &mut [f64]) -> Result<(), MujocoEnvError> {
        let c = self.kind.reset_noise_scale();
        let mut rng = SplitMix64::new(seed);
        let qpos: Vec<f64> = self
            .init_qpos
            .iter()
            .map(|&q| q + rng.uniform(-c, c))
            .collect();
        let qvel: Vec<f64> = if self.kind.gaussian_qvel_noise() {
            self.init_qvel
                .iter()
                .map(|&v| v + c * rng.standard_normal())
                .collect()
        } else {
            self.init_qvel
                .iter()
                .map(|&v| v + rng.uniform(-c, c))
                .collect()
        };
        self.set_state(&qpos, &qvel)?;
        self.observe(obs)
    }

    /// Reset to a given state, as Gymnasium's `reset` does with its noisy one: `mj_resetData`
    /// (time, controls and warm start to zero), write qpos and qvel, `mj_forward`.
    /// Why: the fidelity tests start from the state Gymnasium recorded.
    pub fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<(), MujocoEnvError> {
        let (nq, nv) = (self.init_qpos.len(), self.init_qvel.len());
        if qpos.len() != nq || qvel.len() != nv {
            return Err(MujocoEnvError::InvalidState(format!(
                "{}: set_state needs {nq} qpos and {nv} qvel values, got {} and {}",
                self.kind.id(),
                qpos.len(),
                qvel.len()
            )));
        }
        if !qpos.iter().chain(qvel).all(|x| x.is_finite()) {
            return Err(MujocoEnvError::InvalidState(format!(
                "{}: set_state values must be finite",
                self.kind.id()
            )));
        }
        self.data.reset();
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().copy_from_slice(qvel);
        self.data.forward();
        Ok(())
    }

    /// Write the current observation (length [`EnvKind::obs_dim`]).
    pub fn observe(&self, obs: &mut [f64]) -> Result<(), MujocoEnvError> {
        let want = self.kind.obs_dim();
        if obs.len() != want {
            return Err(MujocoEnvError::InvalidState(format!(
                "{}: observation buffer has {} entries, needs {want}",
                self.kind.id(),
                obs.len()
            )));
        }
        let d = &self.data;
        let mut w = Writer { out: obs, at: 0 };
        match self.kind {
            EnvKind::Swimmer => {
                w.put(&d.qpos()[2..]);
                w.put(d.qvel());
            }
            EnvKind::HalfCheetah => {
                w.put(&d.qpos()[1..]);
                w.put(d.qvel());
            }
            EnvKind::Walker2d => {
                w.put(&d.qpos()[1..]);
                for &v in d.qvel() {
                    w.push(v.clamp(-10.0, 10.0));
                }
            }
            EnvKind::Ant => {
                w.put(&d.qpos()[2..]);
                w.put(d.qvel());
                for f in &d.cfrc_ext()[1..] {
                    for &x in f {
                        w.push(x.clamp(-1.0, 1.0));
                    }
                }
            }
            EnvKind::Humanoid | EnvKind::HumanoidStandup => {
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
        }
        debug_assert_eq!(w.at, want);
        Ok(())
    }

    /// x position the forward reward differentiates: qpos[0], the torso's xpos (Ant), or the
    /// mass-weighted centre of `xipos` (Humanoid).
    fn forward_x(&self) -> f64 {
        let d = &self.data;
        match self.kind {
            EnvKind::Swimmer | EnvKind::HalfCheetah | EnvKind::Walker2d => d.qpos()[0],
            EnvKind::Ant => d.xpos()[1][0],
            EnvKind::Humanoid => {
                let mass = self.model().body_mass();
                let num: f64 = mass.iter().zip(d.xipos()).map(|(m, p)| m * p[0]).sum();
                num / mass.iter().sum::<f64>()
            }
            EnvKind::HumanoidStandup => 0.0,
        }
    }

    /// Apply `action`, advance frame_skip MuJoCo steps, write observation and reward terms.
    ///
    /// Fails with [`MujocoEnvError::InvalidState`] on wrong buffer lengths and with
    /// [`MujocoEnvError::Simulation`] when the state, observation or reward is not finite
    /// (reset before stepping again).
    pub fn step(
        &mut self,
        action: &[f64],
        obs: &mut [f64],
        reward_terms: &mut [f64],
    ) -> Result<StepOut, MujocoEnvError> {
        let k = self.kind;
        let nu = self.data.ctrl().len();
        if action.len() != nu || reward_terms.len() != k.reward_terms().len() {
            return Err(MujocoEnvError::InvalidState(format!(
                "{}: step needs {nu} actions and {} reward terms, got {} and {}",
                k.id(),
                k.reward_terms().len(),
                action.len(),
                reward_terms.len()
            )));
        }
        let x_before = self.forward_x();
        self.data.ctrl_mut().copy_from_slice(action);
        for _ in 0..k.frame_skip() {
            self.data.step();
        }
        self.data.rne_post_constraint();
        let x_after = self.forward_x();
        let vx = (x_after - x_before) / self.dt;
        self.observe(obs)?;

        let d = &self.data;
        let qpos = d.qpos();
        let sum_sq = |xs: &[f64]| xs.iter().map(|x| x * x).sum::<f64>();
        let cfrc_sq = |clip: Option<f64>| -> f64 {
            d.cfrc_ext()
                .iter()
                .flatten()
                .map(|&x| {
                    let x = clip.map_or(x, |c| x.clamp(-c, c));
                    x * x
                })
                .sum()
        };
        let (reward, terminated) = match k {
            EnvKind::Swimmer | EnvKind::HalfCheetah => {
                let w = if k == EnvKind::Swimmer { 1e-4 } else { 0.1 };
                let forward = vx;
                let ctrl = w * sum_sq(action);
                reward_terms.copy_from_slice(&[forward, -ctrl]);
                (forward - ctrl, false)
            }
            EnvKind::Walker2d => {
                let (z, angle) = (qpos[1], qpos[2]);
                let healthy = 0.8 < z && z < 2.0 && -1.0 < angle && angle < 1.0;
                let forward = vx;
                let survive = if healthy { 1.0 } else { 0.0 };
                let ctrl = 1e-3 * sum_sq(action);
                reward_terms.copy_from_slice(&[forward, -ctrl, survive]);
                ((forward + survive) - ctrl, !healthy)
            }
            EnvKind::Ant => {
                let finite = qpos.iter().chain(d.qvel()).all(|x| x.is_finite());
                let healthy = finite && 0.2 <= qpos[2] && qpos[2] <= 1.0;
                let forward = vx;
                let survive = if healthy { 1.0 } else { 0.0 };
                let ctrl = 0.5 * sum_sq(action);
                let contact = 5e-4 * cfrc_sq(Some(1.0));
                reward_terms.copy_from_slice(&[forward, -ctrl, -contact, survive]);
                ((forward + survive) - (ctrl + contact), !healthy)
            }
            EnvKind::Humanoid => {
                let healthy = 1.0 < qpos[2] && qpos[2] < 2.0;
                let forward = 1.25 * vx;
                let survive = if healthy { 5.0 } else { 0.0 };
                let ctrl = 0.1 * sum_sq(d.ctrl());
                let contact = (5e-7 * cfrc_sq(None)).min(10.0);
                reward_terms.copy_from_slice(&[forward, -ctrl, -contact, survive]);
                ((forward + survive) - (ctrl + contact), !healthy)
            }
            EnvKind::HumanoidStandup => {
                let linup = qpos[2] / self.model().opt().timestep;
                let quadctrl = 0.1 * sum_sq(d.ctrl());
                let impact = (0.5e-6 * cfrc_sq(None)).min(10.0);
                reward_terms.copy_from_slice(&[linup, -quadctrl, -impact]);
                (linup - quadctrl - impact + 1.0, false)
            }
        };
        if !(reward.is_finite() && obs.iter().all(|x| x.is_finite())) {
            return Err(MujocoEnvError::Simulation(format!(
                "{}: the simulation diverged (non-finite observation or reward); reset before stepping again",
                k.id()
            )));
        }
        Ok(StepOut { reward, terminated })
    }
}

struct Writer<'a> {
    out: &'a mut [f64],
    at: usize,
}

impl Writer<'_> {
    fn put(&mut self, xs: &[f64]) {
        self.out[self.at..self.at + xs.len()].copy_from_slice(xs);
        self.at += xs.len();
    }
    fn push(&mut self, x: f64) {
        self.out[self.at] = x;
        self.at += 1;
    }
}
