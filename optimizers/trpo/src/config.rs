//! TRPO's settings: every hyperparameter with sb3-contrib's default, the size
//! limits, and the one check that runs before anything is allocated.

use super::*;

/// Every hyperparameter of TRPO. Defaults are sb3-contrib's `TRPO` defaults
/// (the rl-zoo MuJoCo values in brackets where they differ).
///
/// Differences from sb3-contrib: conjugate gradient starts from 0 (baselines)
/// instead of `1e-4·N(0, I)`; observations are normalised by the problem
/// (ARS-style), not by a `VecNormalize` wrapper, and rewards are not scaled.
///
/// The seed is not a setting: it is given to [`Trpo::new`]. Read from TOML or
/// JSON, missing keys take the defaults and unknown keys are errors. Sizes are
/// bounded (see [`TrpoConfig::check`]) so that a typo cannot allocate or loop
/// without end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrpoConfig {
    /// Minimum env steps sampled per iteration (SB3 `n_steps · n_envs`): default
    /// 2048. Whole episodes are run in rounds of parallel episodes (the
    /// problem's `n_envs`, default 2: ⌈n_envs / m⌉ per task per round), so a
    /// batch may be longer: 4,000 steps for 1,000-step episodes and `n_envs` 2.
    pub steps_per_iteration: usize,
    /// Discount γ: default 0.99 (zoo Swimmer: 0.9999).
    pub gamma: f64,
    /// GAE λ (eq. 16 of the GAE paper): default 0.95.
    pub gae_lambda: f64,
    /// Bound δ on the mean KL(new ‖ old): default 0.01 (zoo HalfCheetah: 0.04).
    /// A line-search candidate is accepted iff its KL is strictly below it.
    pub target_kl: f64,
    /// Conjugate-gradient iterations: default 15 (zoo: 25).
    pub cg_max_steps: usize,
    /// Damping added to the Fisher-vector product, `(F + c I) v`: default 0.1.
    pub cg_damping: f64,
    /// CG stops when the squared residual `rᵀr` falls below this: default 1e-10.
    pub cg_residual_tol: f64,
    /// Line-search backtracking factor: step `β sᵏ` for k = 0.. : default 0.8.
    pub line_search_shrinking_factor: f64,
    /// Line-search tries: default 10.
    pub line_search_max_iter: usize,
    /// Critic Adam learning rate: default 1e-3.
    pub critic_learning_rate: f64,
    /// Critic Adam ε: default 1e-5 (SB3's policy optimizer setting).
    pub critic_adam_eps: f64,
    /// Critic Adam (β₁, β₂): default (0.9, 0.999).
    pub critic_adam_betas: (f64, f64),
    /// Critic epochs over the batch per iteration: default 10 (zoo: 20).
    pub n_critic_updates: usize,
    /// Critic minibatch size: default 128.
    pub batch_size: usize,
    /// sb3-contrib's `sub_sampling_factor`: the policy step (gradient,
    /// Fisher-vector products, line search, and the advantage standardisation
    /// before them) uses every k-th step of the batch, the critic all of it.
    /// Default 1, the whole batch; k > 1 is a cheaper update with other numbers
    /// (TRPO's paper ran its Fisher products on about a tenth of the batch), and
    /// needs a feed-forward policy: the LSTM's gradient runs through whole
    /// episodes. Left out of written settings while it is 1, so that run
    /// folders of the exact update read as before it existed.
    #[serde(skip_serializing_if = "is_one")]
    pub sub_sampling_factor: usize,
    /// Standardise advantages `(A − mean) / (std + advantage_eps)` (unbiased std,
    /// as torch): default true.
    pub normalize_advantage: bool,
    /// ε of the advantage standardisation: default 1e-8.
    pub advantage_eps: f64,
    /// Initial state-independent log σ of every action: default 0 (σ = 1).
    pub log_std_init: f64,
    /// Hidden sizes of the value network (tanh MLP over the policy's input,
    /// separate from the policy): default [64, 64].
    pub value_hidden: Vec<usize>,
    /// Orthogonal-init gain of hidden layers (policy and value): default √2.
    pub hidden_gain: f64,
    /// Orthogonal-init gain of the policy's output layer: default 0.01.
    pub policy_head_gain: f64,
    /// Orthogonal-init gain of the value output layer: default 1.
    pub value_head_gain: f64,
    /// Warm start: initial policy-mean parameters (length = the problem policy's
    /// `n_params`). `None` (default): orthogonal init on the first iteration,
    /// ignoring the problem's initial point.
    pub initial: Option<Vec<f64>>,
    /// Warm start: initial log σ per action (the trained policy's, which a
    /// fine-tune continues from). `None` (default): `log_std_init` for every
    /// action. Not written when `None`, so run folders read as before.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub initial_log_std: Option<Vec<f64>>,
}

impl Default for TrpoConfig {
    fn default() -> Self {
        Self {
            steps_per_iteration: 2048,
            gamma: 0.99,
            gae_lambda: 0.95,
            target_kl: 0.01,
            cg_max_steps: 15,
            cg_damping: 0.1,
            cg_residual_tol: 1e-10,
            line_search_shrinking_factor: 0.8,
            line_search_max_iter: 10,
            critic_learning_rate: 1e-3,
            critic_adam_eps: 1e-5,
            critic_adam_betas: (0.9, 0.999),
            n_critic_updates: 10,
            batch_size: 128,
            sub_sampling_factor: 1,
            normalize_advantage: true,
            advantage_eps: 1e-8,
            log_std_init: 0.0,
            value_hidden: vec![64, 64],
            hidden_gain: std::f64::consts::SQRT_2,
            policy_head_gain: 0.01,
            value_head_gain: 1.0,
            initial: None,
            initial_log_std: None,
        }
    }
}

fn is_one(k: &usize) -> bool {
    *k == 1
}

/// Largest [`TrpoConfig::sub_sampling_factor`].
pub const MAX_SUB_SAMPLING_FACTOR: usize = 1000;

/// Most hidden layers of the value network.
pub const MAX_VALUE_LAYERS: usize = 16;
/// Widest hidden layer of the value network.
pub const MAX_VALUE_WIDTH: usize = 4096;
/// Most env steps per iteration (and largest critic minibatch): the batch is held in memory.
pub const MAX_STEPS_PER_ITERATION: usize = 10_000_000;

/// An invalid [`TrpoConfig`] (found once, by [`TrpoConfig::check`]).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TrpoConfigError {
    #[error("`{name}` must be {requirement}, got {value}")]
    OutOfRange {
        name: &'static str,
        requirement: &'static str,
        value: f64,
    },
    #[error(
        "`value_hidden` must have at most {MAX_VALUE_LAYERS} layers of 1 to {MAX_VALUE_WIDTH} units, got {0:?}"
    )]
    ValueHidden(Vec<usize>),
    #[error("`initial` has a non-finite value at {0}")]
    NonFiniteInitial(usize),
    #[error("`initial_log_std` has {1} at {0}: a log σ must be in [-20, 20]")]
    InitialLogStd(usize, f64),
}

impl From<TrpoConfigError> for SearchError {
    fn from(e: TrpoConfigError) -> Self {
        SearchError::Config {
            optimizer: "trpo",
            message: e.to_string(),
        }
    }
}

impl TrpoConfig {
    /// Check every setting; [`Trpo::new`] calls it.
    pub fn check(&self) -> Result<(), TrpoConfigError> {
        let range = |name, requirement, value: f64, ok: bool| {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(TrpoConfigError::OutOfRange {
                    name,
                    requirement,
                    value,
                })
            }
        };
        let unit = |v: f64| (0.0..=1.0).contains(&v);
        let size = |name, requirement, value: usize, max: usize| {
            range(name, requirement, value as f64, (1..=max).contains(&value))
        };
        size(
            "steps_per_iteration",
            "in [1, 10000000]",
            self.steps_per_iteration,
            MAX_STEPS_PER_ITERATION,
        )?;
        range("gamma", "in [0, 1]", self.gamma, unit(self.gamma))?;
        range(
            "gae_lambda",
            "in [0, 1]",
            self.gae_lambda,
            unit(self.gae_lambda),
        )?;
        // Upper limits well past any published setting: a value beyond them
        // overflows to inf or NaN inside an update, mid-run.
        let within = |v: f64, hi: f64| v > 0.0 && v <= hi;
        let upto = |v: f64, hi: f64| (0.0..=hi).contains(&v);
        range(
            "target_kl",
            "in (0, 10]",
            self.target_kl,
            within(self.target_kl, 10.0),
        )?;
        size("cg_max_steps", "in [1, 1000]", self.cg_max_steps, 1000)?;
        range(
            "cg_damping",
            "in [0, 1000000]",
            self.cg_damping,
            upto(self.cg_damping, 1e6),
        )?;
        range(
            "cg_residual_tol",
            "in [0, 1000000]",
            self.cg_residual_tol,
            upto(self.cg_residual_tol, 1e6),
        )?;
        let f = self.line_search_shrinking_factor;
        range(
            "line_search_shrinking_factor",
            "in (0, 1)",
            f,
            f > 0.0 && f < 1.0,
        )?;
        size(
            "line_search_max_iter",
            "in [1, 1000]",
            self.line_search_max_iter,
            1000,
        )?;
        range(
            "critic_learning_rate",
            "in (0, 10]",
            self.critic_learning_rate,
            within(self.critic_learning_rate, 10.0),
        )?;
        range(
            "critic_adam_eps",
            "in (0, 1]",
            self.critic_adam_eps,
            within(self.critic_adam_eps, 1.0),
        )?;
        let (b1, b2) = self.critic_adam_betas;
        range(
            "critic_adam_betas.0",
            "in [0, 1)",
            b1,
            (0.0..1.0).contains(&b1),
        )?;
        range(
            "critic_adam_betas.1",
            "in [0, 1)",
            b2,
            (0.0..1.0).contains(&b2),
        )?;
        size(
            "batch_size",
            "in [1, 10000000]",
            self.batch_size,
            MAX_STEPS_PER_ITERATION,
        )?;
        size(
            "sub_sampling_factor",
            "in [1, 1000]",
            self.sub_sampling_factor,
            MAX_SUB_SAMPLING_FACTOR,
        )?;
        range(
            "n_critic_updates",
            "at most 10000",
            self.n_critic_updates as f64,
            self.n_critic_updates <= 10_000,
        )?;
        range(
            "advantage_eps",
            "in [0, 1]",
            self.advantage_eps,
            upto(self.advantage_eps, 1.0),
        )?;
        range(
            "log_std_init",
            "in [-20, 20]",
            self.log_std_init,
            (-20.0..=20.0).contains(&self.log_std_init),
        )?;
        range(
            "hidden_gain",
            "in (0, 100]",
            self.hidden_gain,
            within(self.hidden_gain, 100.0),
        )?;
        range(
            "policy_head_gain",
            "in [0, 100]",
            self.policy_head_gain,
            upto(self.policy_head_gain, 100.0),
        )?;
        range(
            "value_head_gain",
            "in (0, 100]",
            self.value_head_gain,
            within(self.value_head_gain, 100.0),
        )?;
        if self.value_hidden.len() > MAX_VALUE_LAYERS
            || self
                .value_hidden
                .iter()
                .any(|w| !(1..=MAX_VALUE_WIDTH).contains(w))
        {
            return Err(TrpoConfigError::ValueHidden(self.value_hidden.clone()));
        }
        if let Some(p) = &self.initial
            && let Some(i) = p.iter().position(|v| !v.is_finite())
        {
            return Err(TrpoConfigError::NonFiniteInitial(i));
        }
        if let Some(ls) = &self.initial_log_std
            && let Some(i) = ls.iter().position(|v| !(-20.0..=20.0).contains(v))
        {
            return Err(TrpoConfigError::InitialLogStd(i, ls[i]));
        }
        Ok(())
    }
}
