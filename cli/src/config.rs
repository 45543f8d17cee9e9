//! The run configuration: every setting of `maple train`, from TOML and flags,
//! validated once into the typed configs of the libraries.

use crate::optimizers::{BackendConfig, OptimizerName};
use anyhow::{Context, bail};
use maple_cmaes::CmaEsConfig;
use maple_core::ddcrp::DdCrpConfig;
use maple_core::env::{EnvFactory, EnvSpec, TaskParamSpec};
use maple_core::forest::ForestConfig;
use maple_core::maple::{MapleConfig, Method};
use maple_core::policy::PolicyArch;
use maple_core::problem::PolicyProblemConfig;
use maple_core::task::TaskDistribution;
use maple_env_host::Registry;
use maple_racos::RacosConfig;
use maple_trpo::TrpoConfig;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::path::Path;
use std::sync::Arc;

/// `--method`'s (and `--methods`') parser: a [`Method`] by its name
/// ([`Method::ALL`]), each listed in `--help` with [`Method::about`] (the
/// core does not depend on clap, so its parser is built here).
pub fn method_parser() -> impl clap::builder::TypedValueParser<Value = Method> {
    use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
    PossibleValuesParser::new(
        Method::ALL
            .iter()
            .map(|(m, name)| PossibleValue::new(*name).help(m.about())),
    )
    // The parser passes only the names of `Method::ALL`.
    .map(|name| Method::from_name(&name).expect("a name of Method::ALL"))
}

/// A policy network as `--policy` and the config files write it: `linear` or
/// `mlp:H1,H2,...` (tanh hidden layers). Parsing is the whole validation, so a
/// config that loads has a valid policy.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PolicyName(pub PolicyArch);

/// The forms `--policy` accepts, for help and error messages.
pub const POLICY_FORMS: &str = "linear, mlp:H1,H2,... (tanh hidden sizes, e.g. mlp:64,64)";

impl std::str::FromStr for PolicyName {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        PolicyArch::parse(s)
            .map(Self)
            .map_err(|e| format!("{e}; the forms are {POLICY_FORMS}"))
    }
}

impl std::fmt::Display for PolicyName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0.name())
    }
}

impl Serialize for PolicyName {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.0.name())
    }
}

impl<'de> Deserialize<'de> for PolicyName {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

/// A backend table that may be `null`: run folders written before the tables
/// were typed hold `"cmaes": null` for "the defaults", and still resume.
fn null_is_default<'de, D: Deserializer<'de>, T: Deserialize<'de> + Default>(
    d: D,
) -> Result<T, D::Error> {
    Ok(Option::<T>::deserialize(d)?.unwrap_or_default())
}

/// One task parameter of a user-defined distribution (`[[task_params]]`).
///
/// The entries are handed to the env plugin as its `options` (the MuJoCo
/// plugin reads `attribute`, `target`, `unit`), and their names and bounds
/// replace the env's declared task parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskParamEntry {
    pub name: String,
    pub low: f64,
    pub high: f64,
    /// Plugin-specific fields (e.g. `attribute = "joint_range_upper"`, `target = "bshin"`).
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

/// Every setting of a run, as written to the run folder's `config.json`:
/// each field is declared once, and is at the same time
///
/// - the TOML key and the `config.json` key (its name; serde),
/// - its flag of `maple train` (clap, `--` + its name in kebab case, with its
///   doc comment as the help), or `#[arg(skip)]` for a file-only setting,
/// - its default ([`RunConfig::default`], which `--help` shows),
/// - its check, one line of [`RunConfig::check_sizes`] or
///   [`RunConfig::resolve`] with the limit from [`crate::limits`].
///
/// Flags given on the command line are laid over the file by name
/// ([`RunConfig::lay_flags`]); a flag that a run folder fixes says
/// `conflicts_with = "resume"`. docs/CONFIG.md ("Adding a setting") counts
/// the edits a new setting costs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Env id, e.g. HalfCheetah-v5 or PointGoal-v0 (`maple envs list`).
    // First in --help, then `maple train`'s --preset (same order, names sort).
    #[arg(long, default_value_t = Self::default().env, conflicts_with = "resume", display_order = 0)]
    pub env: String,
    /// Method to train.
    #[arg(long, value_parser = method_parser(), default_value_t = Self::default().method,
          conflicts_with = "resume")]
    pub method: Method,
    /// Optimizer of every policy search; its settings are the `[cmaes]`, `[racos]`
    /// or `[trpo]` table of --config.
    #[arg(long, value_enum, default_value_t = Self::default().optimizer, conflicts_with = "resume")]
    pub optimizer: OptimizerName,
    /// Policy network of prototypes and sub-policies: linear, or mlp:H1,H2,...
    /// (tanh hidden layers, e.g. mlp:64,64).
    #[arg(long, value_name = "linear|mlp:H1,H2,...", default_value_t = Self::default().policy,
          conflicts_with = "resume")]
    pub policy: PolicyName,
    /// m: number of training tasks drawn from the env's task distribution.
    #[arg(long, default_value_t = Self::default().train_tasks, conflicts_with = "resume")]
    pub train_tasks: usize,
    /// N: iterations of each shallow trail (prototype).
    #[arg(long, default_value_t = Self::default().depth, conflicts_with = "resume")]
    pub depth: u64,
    /// T: iterations of each trained policy.
    #[arg(long, default_value_t = Self::default().iterations, conflicts_with = "resume")]
    pub iterations: u64,
    /// Also stop each trained policy after this many env steps [default: no step limit].
    #[arg(long, conflicts_with = "resume")]
    pub env_steps: Option<u64>,
    /// The run's seed; every random choice derives from it.
    #[arg(long, default_value_t = Self::default().seed, conflicts_with = "resume")]
    pub seed: u64,
    /// Worker threads (0 = one per core). Results do not depend on it.
    // With --resume: this session's workers only.
    #[arg(long, default_value_t = Self::default().threads)]
    pub threads: usize,
    /// E, episodes per (prototype, task) in the reward matrix and at reuse.
    #[arg(skip)]
    pub eval_episodes: usize,
    /// Hidden units of the LSTM baseline's recurrent policy.
    #[arg(skip)]
    pub lstm_hidden: usize,
    /// Seconds between checkpoints (0 = every iteration).
    #[arg(skip)]
    pub checkpoint_secs: f64,
    /// k-means restarts of the grouping.
    #[arg(skip)]
    pub kmeans_restarts: usize,
    #[arg(skip)]
    pub ddcrp: DdCrpConfig,
    #[arg(skip)]
    pub forest: ForestConfig,
    #[arg(skip)]
    pub problem: PolicyProblemConfig,
    /// Settings of the CMA-ES backend (`maple_cmaes::CmaEsConfig`); read only
    /// when it is the chosen optimizer.
    #[serde(deserialize_with = "null_is_default")]
    #[arg(skip)]
    pub cmaes: CmaEsConfig,
    /// Settings of the RACOS backend (`maple_racos::RacosConfig`).
    #[serde(deserialize_with = "null_is_default")]
    #[arg(skip)]
    pub racos: RacosConfig,
    /// Settings of the TRPO backend (`maple_trpo::TrpoConfig`).
    #[serde(deserialize_with = "null_is_default")]
    #[arg(skip)]
    pub trpo: TrpoConfig,
    /// A user-defined task distribution replacing the env's own.
    #[arg(skip)]
    pub task_params: Option<Vec<TaskParamEntry>>,
    /// K: also keep the meta-policy as it stood at iteration 0 and after every
    /// K-th iteration of its searches, in snapshots/ (`maple reuse --snapshot
    /// ITER` scores one); 0 = off.
    // Written to snapshots/iter-NNNN.json; left out of config.json when 0, so
    // runs without it keep their files.
    #[serde(skip_serializing_if = "is_zero")]
    #[arg(long, default_value_t = Self::default().snapshot_every, conflicts_with = "resume")]
    pub snapshot_every: u64,
    /// k: score each search's current solution (the curves' points) after
    /// every k-th iteration and the last only; 1 = every iteration. Saves
    /// env steps (docs/CONFIG.md); snapshots and the final solution are unaffected.
    // Left out of config.json when 1.
    #[serde(skip_serializing_if = "is_one")]
    #[arg(long, default_value_t = Self::default().score_every, conflicts_with = "resume")]
    pub score_every: u64,
    /// How the independent searches of a stage (trails, groups, Single's)
    /// run: side-by-side on the worker pool, or one-at-a-time. Results do
    /// not depend on it.
    // Left out of the checkpoint's config binding, as `threads`, and of
    // config.json at its default.
    #[serde(skip_serializing_if = "Schedule::is_default")]
    #[arg(long, value_enum, default_value_t = Self::default().schedule, conflicts_with = "resume")]
    pub schedule: Schedule,
    /// Write no TensorBoard event files (`tb/` in the run folder, on by
    /// default; `tensorboard = false` in --config). With --resume: for this
    /// session only (an existing tb/ is left as it stands).
    // Changes no result: left out of the checkpoint's config binding, as
    // `threads`, and of config.json when true.
    #[serde(skip_serializing_if = "is_true")]
    #[arg(long = "no-tensorboard", action = clap::ArgAction::SetFalse)]
    pub tensorboard: bool,
}

fn is_true(v: &bool) -> bool {
    *v
}

fn is_zero(v: &u64) -> bool {
    *v == 0
}

fn is_one(v: &u64) -> bool {
    *v == 1
}

/// How the independent searches of a stage run (`schedule`, `--schedule`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Schedule {
    /// Side by side on the worker pool: the episodes of one fill the cores
    /// while another updates.
    #[default]
    SideBySide,
    /// One after another, as maple did before (the same bits, slower).
    OneAtATime,
}

impl Schedule {
    fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

impl std::fmt::Display for Schedule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::SideBySide => "side-by-side",
            Self::OneAtATime => "one-at-a-time",
        })
    }
}

/// Lay `over` onto `base`: objects merge key by key, anything else replaces.
fn merge(base: &mut serde_json::Value, over: serde_json::Value) {
    match (base, over) {
        (serde_json::Value::Object(b), serde_json::Value::Object(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

/// A named set of defaults; a config file and flags override it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// The paper's setting: TRPO on a 64×64 tanh MLP, γ = 0.99, m = 40
    /// training tasks, depth N = 2, T = 100 iterations, dd-CRP α = 0.05,
    /// ρ = 0.1, a 100-tree random forest. Minutes per cell on 2 cores
    /// (BENCHMARKS.md, "Paper-scale cells": HalfCheetah MAPLE-R in full).
    Paper,
    /// A small setting for 2-core machines: m = 10, N = 2, T = 20, linear
    /// policy, CMA-ES; dd-CRP and forest as the paper.
    Quick,
}

impl Preset {
    /// The preset's settings (everything else at the plain defaults).
    pub fn config(self) -> RunConfig {
        let plain = RunConfig::default();
        match self {
            Self::Paper => RunConfig {
                optimizer: OptimizerName::Trpo,
                policy: PolicyName(PolicyArch::Mlp {
                    hidden: vec![64, 64],
                }),
                train_tasks: 40,
                depth: 2,
                iterations: 100,
                ddcrp: DdCrpConfig {
                    alpha: 0.05,
                    rho: 0.1,
                    ..plain.ddcrp
                },
                trpo: TrpoConfig {
                    gamma: 0.99,
                    ..plain.trpo.clone()
                },
                ..plain
            },
            Self::Quick => RunConfig {
                optimizer: OptimizerName::Cmaes,
                policy: PolicyName(PolicyArch::Linear),
                train_tasks: 10,
                depth: 2,
                iterations: 20,
                ..plain
            },
        }
    }
}

impl std::fmt::Display for Preset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Paper => "paper",
            Self::Quick => "quick",
        })
    }
}

impl Default for RunConfig {
    fn default() -> Self {
        let m = MapleConfig::default();
        Self {
            env: "PointGoal-v0".into(),
            method: m.method,
            optimizer: OptimizerName::Cmaes,
            policy: PolicyName(m.policy.clone()),
            train_tasks: m.train_tasks,
            depth: m.depth,
            iterations: m.iterations,
            env_steps: None,
            seed: 0,
            threads: 0,
            eval_episodes: m.eval_episodes,
            lstm_hidden: m.lstm_hidden,
            checkpoint_secs: m.checkpoint_secs,
            kmeans_restarts: m.kmeans_restarts,
            ddcrp: m.ddcrp,
            forest: m.forest,
            problem: m.problem,
            cmaes: CmaEsConfig::default(),
            racos: RacosConfig::default(),
            trpo: TrpoConfig::default(),
            task_params: None,
            snapshot_every: 0,
            score_every: m.score_every,
            schedule: Schedule::default(),
            tensorboard: true,
        }
    }
}

/// The validated form of a [`RunConfig`].
pub struct Resolved {
    pub maple: MapleConfig,
    /// The chosen backend with its checked settings.
    pub backend: BackendConfig,
}

impl RunConfig {
    /// Read a TOML config file; unknown keys are errors.
    pub fn load_toml(path: &Path) -> anyhow::Result<Self> {
        let text = read_text(path, "config")?;
        Self::from_toml_str(&text).map_err(|e| anyhow::anyhow!("config {} {e}", path.display()))
    }

    /// Parse TOML text: non-finite numbers (`nan`, `inf`) are refused naming
    /// their key, then unknown keys are refused and missing keys defaulted.
    /// The error reads after the file name (`is malformed: ...`).
    pub fn from_toml_str(text: &str) -> anyhow::Result<Self> {
        let table: toml::Table =
            toml::from_str(text).map_err(|e| anyhow::anyhow!("is malformed: {e}"))?;
        refuse_non_finite(&table)?;
        let cfg = toml::from_str(text).map_err(|e| {
            let hint = if e.message().contains("unknown field `seed`") {
                " (an optimizer's seed derives from the run's seed: set `seed` at the top level)"
            } else {
                ""
            };
            anyhow::anyhow!("is malformed{hint}: {e}")
        })?;
        check_list_lengths(&table, &cfg)?;
        Ok(cfg)
    }

    /// Read a TOML config file laid over `base` (a preset's settings):
    /// keys in the file win, nested tables are merged key by key, unknown
    /// keys are errors.
    pub fn load_toml_over(path: &Path, base: &RunConfig) -> anyhow::Result<Self> {
        let text = read_text(path, "config")?;
        let file: toml::Table = toml::from_str(&text)
            .map_err(|e| anyhow::anyhow!("config {} is malformed: {e}", path.display()))?;
        refuse_non_finite(&file).map_err(|e| anyhow::anyhow!("config {} {e}", path.display()))?;
        // The file's lists against the file read alone (over the preset,
        // serde_json refuses a wrong length without naming the key).
        if let Ok(alone) = toml::from_str::<RunConfig>(&text) {
            check_list_lengths(&file, &alone)
                .map_err(|e| anyhow::anyhow!("config {} {e}", path.display()))?;
        }
        let mut merged = serde_json::to_value(base)?;
        merge(&mut merged, serde_json::to_value(&file)?);
        let cfg = serde_json::from_value(merged)
            .map_err(|e| anyhow::anyhow!("config {} is malformed: {e}", path.display()))?;
        Ok(cfg)
    }

    /// Lay the settings whose flags were given on the command line over
    /// `self` (a file's or a preset's settings): `given` holds the ids of the
    /// flags given, which are the settings' keys, and `flags` their values
    /// (the other ids, such as `out`, are no key and change nothing).
    pub fn lay_flags(&mut self, flags: &RunConfig, given: &[String]) -> anyhow::Result<()> {
        let flags = serde_json::to_value(flags)?;
        let mut cfg = serde_json::to_value(&*self)?;
        let cfg_keys = cfg
            .as_object_mut()
            .context("a RunConfig is a JSON object")?;
        for key in given {
            match flags.get(key) {
                Some(value) => {
                    cfg_keys.insert(key.clone(), value.clone());
                }
                // `config.json` leaves a setting out at its default
                // (`snapshot_every = 0`): the flag gave the default.
                None => {
                    cfg_keys.remove(key);
                }
            }
        }
        *self = serde_json::from_value(cfg)?;
        Ok(())
    }

    /// Read a run folder's `config.json`.
    pub fn load_json(path: &Path) -> anyhow::Result<Self> {
        // A run folder's file is regular: a FIFO there is refused unread.
        let bytes = maple_core::artifact::read_capped(path, MAX_CONFIG_BYTES, "a run config")
            .with_context(|| format!("cannot read {} (is this a run folder?)", path.display()))?;
        let text = String::from_utf8(bytes)
            .with_context(|| format!("run config {} is not UTF-8 text", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("{} is malformed", path.display()))
    }

    /// Validate and turn into the library configs.
    pub fn resolve(&self) -> anyhow::Result<Resolved> {
        let backend = self.optimizer.select(&self.cmaes, &self.racos, &self.trpo);
        backend.check()?;
        // maple_core turns this into a Duration (`Duration::from_secs_f64`,
        // which panics above 1.8e19 s): bounded here, before anything runs.
        let max_wait = crate::limits::CHECKPOINT_SECS;
        if !(self.checkpoint_secs.is_finite() && (0.0..=max_wait).contains(&self.checkpoint_secs)) {
            bail!(
                "checkpoint_secs must be a number of seconds in [0, {max_wait}] (about 116 days), \
                 got {}",
                self.checkpoint_secs
            );
        }
        // Sane ranges for the numbers no library bounds above: a policy
        // weight of 1e308 overflows an action to NaN mid-run (issue 23).
        for (key, value, low, high) in [
            ("problem.param_bound", self.problem.param_bound, 0.0, 1e4),
            ("ddcrp.alpha", self.ddcrp.alpha, 0.0, 1e6),
            ("ddcrp.rho", self.ddcrp.rho, 0.0, 1e6),
        ] {
            if !(value.is_finite() && value > low && value <= high) {
                bail!("{key} must be a finite number > {low} and at most {high}, got {value}");
            }
        }
        self.check_sizes()?;
        // Every field named, so that a new setting does not compile until it
        // says where it goes: the trainer's settings, or the CLI's own.
        let RunConfig {
            env: _,
            method,
            optimizer: _,
            policy,
            train_tasks,
            depth,
            iterations,
            env_steps,
            seed,
            threads: _,
            eval_episodes,
            lstm_hidden,
            checkpoint_secs,
            kmeans_restarts,
            ddcrp,
            forest,
            problem,
            cmaes: _,
            racos: _,
            trpo: _,
            task_params: _,
            snapshot_every,
            score_every,
            schedule,
            tensorboard: _,
        } = self.clone();
        Ok(Resolved {
            maple: MapleConfig {
                method,
                train_tasks,
                depth,
                iterations,
                env_steps,
                policy: policy.0,
                lstm_hidden,
                eval_episodes,
                ddcrp,
                kmeans_restarts,
                forest,
                problem,
                seed,
                checkpoint_secs,
                snapshot_every,
                score_every,
                one_at_a_time: schedule == Schedule::OneAtATime,
            },
            backend,
        })
    }

    /// Every size of the run against its limit ([`crate::limits`]), before
    /// anything is allocated. The policy's parameter count needs the env's
    /// sizes and is checked by [`RunConfig::factory`].
    fn check_sizes(&self) -> anyhow::Result<()> {
        use crate::limits::*;
        check_threads("threads", self.threads)?;
        check_range("train_tasks", self.train_tasks, TRAIN_TASKS)?;
        let method = self.method;
        if method.trains() {
            check_range("iterations", self.iterations, ITERATIONS)?;
        }
        if self.env_steps == Some(0) {
            bail!("env_steps must be at least 1 (or left out: no step limit), got 0");
        }
        // Methods without trails ignore depth, but its upper limit holds for all.
        let trails = method.uses_trails();
        check_range("depth", self.depth.max(u64::from(!trails)), ITERATIONS)?;
        check_range("eval_episodes", self.eval_episodes, EPISODES)?;
        check_range(
            "problem.episodes_per_task",
            self.problem.episodes_per_task,
            EPISODES,
        )?;
        check_range(
            "problem.n_envs",
            self.problem.n_envs,
            1..=maple_core::problem::MAX_PARALLEL_EPISODES,
        )?;
        check_range("kmeans_restarts", self.kmeans_restarts, KMEANS_RESTARTS)?;
        check_range("score_every", self.score_every, 1..=*ITERATIONS.end())?;
        check_range("ddcrp.samples", self.ddcrp.samples, DDCRP_SAMPLES)?;
        check_range("forest.n_trees", self.forest.n_trees, FOREST_TREES)?;
        check_policy_shape("policy", &self.policy.0)?;
        if method.recurrent() {
            check_range("lstm_hidden", self.lstm_hidden, 1..=HIDDEN_UNITS)?;
            if self.optimizer == OptimizerName::Trpo && self.trpo.sub_sampling_factor > 1 {
                bail!(
                    "[trpo] sub_sampling_factor = {} needs a feed-forward policy; method {} \
                     trains an LSTM, whose gradient runs through whole episodes (use 1)",
                    self.trpo.sub_sampling_factor,
                    method
                );
            }
        }
        Ok(())
    }

    /// The length of the task feature a policy of this run takes beside the
    /// observation (MAPLE-P: τ̂; MAPLE-R: one return per prototype).
    fn feature_dim(&self, task_dim: usize) -> usize {
        self.method.feature_dim(task_dim, self.train_tasks)
    }

    /// The env factory, with the user-defined distribution passed to the
    /// plugin, checked against this config: the `[[task_params]]` entries
    /// (finite bounds, low <= high, distinct non-empty names), the plugin's
    /// acceptance of them (one instance is made at a task drawn from them, so
    /// the plugin's own ranges, e.g. the MuJoCo plugin's physical ones, are
    /// checked now and not at the first rollout), and the policy's parameter
    /// count for the env's sizes.
    pub fn factory(&self, registry: &Registry) -> anyhow::Result<Arc<dyn EnvFactory>> {
        let factory = self.unchecked_factory(registry)?;
        let spec = factory.spec();
        let feature = self.feature_dim(spec.task_params.len());
        let arch = if self.method.recurrent() {
            PolicyArch::Lstm {
                hidden: self.lstm_hidden,
            }
        } else {
            self.policy.0.clone()
        };
        crate::limits::check_policy_params(
            &format!("policy {}", PolicyName(arch.clone())),
            &arch,
            spec.obs_dim.saturating_add(feature),
            spec.act_dim,
        )?;
        if self.task_params.is_some() {
            let probe = TaskDistribution::from_params(spec.task_params.clone())?
                .sample(&mut maple_core::seed::rng(0, "task-params-probe", 0))?;
            factory.make(&probe).map(drop).with_context(|| {
                format!("env {} refuses the [[task_params]] of the config", self.env)
            })?;
        }
        Ok(factory)
    }

    /// The run's env as the host's concrete factory (same options and spec as
    /// [`RunConfig::factory`], without the distributed runner): for what only
    /// a plugin env offers, such as frames (`maple render`).
    pub fn host_factory(&self, registry: &Registry) -> anyhow::Result<maple_env_host::HostFactory> {
        let (options, spec) = self.env_inputs(registry)?;
        Ok(registry.host_factory(&self.env, options.as_deref(), spec)?)
    }

    fn unchecked_factory(&self, registry: &Registry) -> anyhow::Result<Arc<dyn EnvFactory>> {
        let (options, spec_override) = self.env_inputs(registry)?;
        let factory =
            registry.factory_with_options(&self.env, options.as_deref(), spec_override.clone())?;
        // Worker ranks rebuild the same factory from the same inputs.
        Ok(crate::distributed::attach(
            factory,
            crate::distributed::EnvSource {
                id: self.env.clone(),
                options,
                spec_override,
                plugin: crate::distributed::plugin_file(registry, &self.env),
            },
        ))
    }

    /// The options and spec override the run's env is made with: none without
    /// `[[task_params]]`, else their JSON and, for a plugin older than ABI 1.3
    /// (no `report_task_params`), the spec they define as the CLI reads them
    /// (each default is the entry's `low`, as before 1.3). A 1.3 plugin gets the
    /// options only: the host asks it what they define (names, bounds, and the
    /// defaults it uses), so nothing here invents them.
    fn env_inputs(&self, registry: &Registry) -> anyhow::Result<(Option<String>, Option<EnvSpec>)> {
        match &self.task_params {
            None => Ok((None, None)),
            Some(entries) => {
                check_task_params(entries)?;
                let base = registry.factory(&self.env)?.spec().clone();
                check_options_format(registry, &self.env, &base)?;
                let options = serde_json::json!({ "task_params": entries }).to_string();
                if registry
                    .plugin_of(&self.env)
                    .is_some_and(|p| p.reports_task_params())
                {
                    return Ok((Some(options), None));
                }
                let spec = EnvSpec {
                    task_params: entries
                        .iter()
                        .map(|e| TaskParamSpec {
                            name: e.name.clone(),
                            low: e.low,
                            high: e.high,
                            default_value: e.low,
                        })
                        .collect(),
                    ..base
                };
                Ok((Some(options), Some(spec)))
            }
        }
    }

    /// The task distribution of the run. An env without task parameters has
    /// one task (every "task" is the env itself): plain single-task RL.
    pub fn distribution(&self, spec: &EnvSpec) -> anyhow::Result<TaskDistribution> {
        Ok(TaskDistribution::from_params(spec.task_params.clone())?)
    }
}

/// `[[task_params]]` reaches the plugin as options (JSON), which only a
/// plugin of opaque options reads: refuse it for any other, naming the key,
/// the env's options format and its own task parameters, before the host
/// would refuse the JSON as a malformed `key=value` item.
fn check_options_format(registry: &Registry, env: &str, spec: &EnvSpec) -> anyhow::Result<()> {
    use maple_env_host::OptionsFormat;
    let Some(entry) = registry.envs().into_iter().find(|e| e.spec.id == env) else {
        return Ok(());
    };
    let format = match entry.info.options_format {
        OptionsFormat::Opaque => return Ok(()),
        OptionsFormat::None => "takes no options".to_string(),
        OptionsFormat::KeyValue => format!(
            "takes key=value options ({})",
            if entry.info.options.is_empty() {
                "none declared".to_string()
            } else {
                entry
                    .info
                    .options
                    .iter()
                    .map(|o| format!("{}: {}", o.key, o.kind))
                    .collect::<Vec<_>>()
                    .join(", ")
            }
        ),
    };
    let own = if spec.task_params.is_empty() {
        "none".to_string()
    } else {
        spec.task_params
            .iter()
            .map(|p| format!("{} in [{}, {}]", p.name, p.low, p.high))
            .collect::<Vec<_>>()
            .join(", ")
    };
    bail!(
        "`[[task_params]]` (config key `task_params`) cannot be used with env {env}: its plugin {} \
         ({}) {format}, and only a plugin of opaque options reads a task distribution from them \
         (the MuJoCo plugin does); leave `[[task_params]]` out to use the env's own task \
         parameters ({own})",
        entry.plugin_name,
        entry.plugin_path.display()
    )
}

/// Refuse any `nan` or `inf` in a TOML document, naming its key (`trpo.gamma`,
/// `task_params[1].low`): a non-finite setting has no meaning, and JSON
/// (the run folder's `config.json`) cannot hold one.
fn refuse_non_finite(table: &toml::Table) -> anyhow::Result<()> {
    fn walk(value: &toml::Value, key: &str) -> anyhow::Result<()> {
        match value {
            toml::Value::Float(x) if !x.is_finite() => {
                bail!("is refused: `{key}` = {x} is not a finite number")
            }
            toml::Value::Table(t) => t
                .iter()
                .try_for_each(|(k, v)| walk(v, &format!("{key}.{k}"))),
            toml::Value::Array(a) => a
                .iter()
                .enumerate()
                .try_for_each(|(i, v)| walk(v, &format!("{key}[{i}]"))),
            _ => Ok(()),
        }
    }
    table.iter().try_for_each(|(k, v)| walk(v, k))
}

/// The largest config file (TOML or `config.json`) maple reads: 16 MiB.
pub const MAX_CONFIG_BYTES: u64 = 1 << 24;

/// A config file's text, read with the limit [`MAX_CONFIG_BYTES`]; it may be
/// a pipe (`--config <(...)`).
fn read_text(path: &Path, what: &str) -> anyhow::Result<String> {
    let bytes = maple_core::artifact::read_capped_stream(path, MAX_CONFIG_BYTES, what)
        .with_context(|| format!("cannot read {what} {}", path.display()))?;
    String::from_utf8(bytes).with_context(|| format!("{what} {} is not UTF-8 text", path.display()))
}

/// The largest magnitude of a `[[task_params]]` bound.
const MAX_TASK_BOUND: f64 = 1e15;

/// Refuse any list of `input` that deserialised into `cfg` with another
/// length (serde reads `[0.9, 0.99, 0.999]` into a pair by dropping the
/// third value): every array of the input must come back from the config
/// with the same number of values, named by its key.
fn check_list_lengths(input: &toml::Table, cfg: &RunConfig) -> anyhow::Result<()> {
    fn walk(input: &serde_json::Value, read: &serde_json::Value, key: &str) -> anyhow::Result<()> {
        use serde_json::Value;
        match (input, read) {
            (Value::Array(a), Value::Array(b)) => {
                if a.len() != b.len() {
                    bail!(
                        "is refused: `{key}` has {} values, but it takes {}",
                        a.len(),
                        b.len()
                    );
                }
                a.iter()
                    .zip(b)
                    .enumerate()
                    .try_for_each(|(i, (x, y))| walk(x, y, &format!("{key}[{i}]")))
            }
            (Value::Object(a), Value::Object(b)) => {
                a.iter().try_for_each(|(k, x)| match b.get(k) {
                    Some(y) => walk(
                        x,
                        y,
                        &if key.is_empty() {
                            k.clone()
                        } else {
                            format!("{key}.{k}")
                        },
                    ),
                    None => Ok(()),
                })
            }
            _ => Ok(()),
        }
    }
    walk(
        &serde_json::to_value(input)?,
        &serde_json::to_value(cfg)?,
        "",
    )
}

/// The checks every `[[task_params]]` entry passes whatever the plugin.
fn check_task_params(entries: &[TaskParamEntry]) -> anyhow::Result<()> {
    if entries.is_empty() {
        bail!("[[task_params]] is empty: leave it out to use the env's own task parameters");
    }
    let mut seen = std::collections::HashSet::new();
    for (i, e) in entries.iter().enumerate() {
        if e.name.is_empty() || e.name.contains('\0') {
            bail!(
                "task_params[{i}]: the name {:?} is empty or contains NUL",
                e.name
            );
        }
        if !seen.insert(e.name.as_str()) {
            bail!("task_params[{i}]: `{}` is declared twice", e.name);
        }
        if !(e.low.is_finite() && e.high.is_finite() && e.low <= e.high) {
            bail!(
                "task_params[{i}] `{}`: bounds [{}, {}] must be finite with low <= high",
                e.name,
                e.low,
                e.high
            );
        }
        // high - low must stay finite when a task is drawn.
        if e.low.abs() > MAX_TASK_BOUND || e.high.abs() > MAX_TASK_BOUND {
            bail!(
                "task_params[{i}] `{}`: bounds [{}, {}] must lie in [-{MAX_TASK_BOUND:e}, {MAX_TASK_BOUND:e}]",
                e.name,
                e.low,
                e.high
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn issue_13_the_paper_preset_is_the_papers_setting() {
        let p = Preset::Paper.config();
        assert_eq!(p.optimizer, OptimizerName::Trpo);
        assert_eq!(p.policy.to_string(), "mlp:64,64");
        assert_eq!((p.train_tasks, p.depth, p.iterations), (40, 2, 100));
        assert_eq!((p.ddcrp.alpha, p.ddcrp.rho), (0.05, 0.1));
        assert_eq!(p.trpo.gamma, 0.99);
        assert_eq!(p.forest.n_trees, 100);
        p.resolve().expect("the paper preset is valid");
        let q = Preset::Quick.config();
        assert_eq!((q.train_tasks, q.depth, q.iterations), (10, 2, 20));
        q.resolve().expect("the quick preset is valid");
    }

    #[test]
    fn a_config_file_is_laid_over_the_preset_key_by_key() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.toml");
        std::fs::write(&path, "iterations = 7\n[ddcrp]\nrho = 0.3\n").unwrap();
        let c = RunConfig::load_toml_over(&path, &Preset::Paper.config()).unwrap();
        assert_eq!(c.iterations, 7);
        assert_eq!((c.ddcrp.alpha, c.ddcrp.rho), (0.05, 0.3));
        assert_eq!(c.optimizer, OptimizerName::Trpo);
        std::fs::write(&path, "[ddcrp]\nrhoo = 0.3\n").unwrap();
        let e = RunConfig::load_toml_over(&path, &Preset::Quick.config()).unwrap_err();
        assert!(e.to_string().contains("rhoo"), "{e}");
    }

    /// Flags given win over the file, also at their default value (which
    /// config.json leaves out); flags not given leave the file's values.
    #[test]
    fn given_flags_are_laid_over_the_file_by_key() {
        let file = RunConfig::from_toml_str(
            "snapshot_every = 5\nscore_every = 3\nseed = 9\ndepth = 4\nenv_steps = 70\n\
             tensorboard = false\n",
        )
        .unwrap();
        let flags = RunConfig {
            depth: 7,
            env_steps: None,
            ..RunConfig::default()
        };
        let given: Vec<String> = ["snapshot_every", "score_every", "depth", "env_steps", "out"]
            .map(String::from)
            .into();
        let mut cfg = file.clone();
        cfg.lay_flags(&flags, &given).unwrap();
        assert_eq!(
            (
                cfg.snapshot_every,
                cfg.score_every,
                cfg.depth,
                cfg.env_steps
            ),
            (0, 1, 7, None)
        );
        assert_eq!(
            (cfg.seed, cfg.tensorboard),
            (9, false),
            "not given: the file's"
        );
        let mut same = file.clone();
        same.lay_flags(&flags, &[]).unwrap();
        assert_eq!(same, file);
    }

    #[test]
    fn toml_with_unknown_keys_is_refused() {
        let e = toml::from_str::<RunConfig>("env = \"X\"\nitertions = 3\n").unwrap_err();
        assert!(e.to_string().contains("itertions"), "{e}");
        let c: RunConfig =
            toml::from_str("env = \"X\"\n[ddcrp]\nalpha = 0.1\nrho = 0.2\nsamples = 10\n").unwrap();
        assert_eq!(c.ddcrp.samples, 10);
    }

    #[test]
    fn bad_method_and_policy_are_named() {
        let e = toml::from_str::<RunConfig>("method = \"mapel\"\n").unwrap_err();
        assert!(e.to_string().contains("mapel"), "{e}");
        assert!(e.to_string().contains("maple-r"), "{e}");
        let e = toml::from_str::<RunConfig>("policy = \"mlp:x\"\n").unwrap_err();
        assert!(e.to_string().contains("mlp:x"), "{e}");
        let e = "mlp:0".parse::<PolicyName>().unwrap_err();
        assert!(e.contains("mlp:0") && e.contains("mlp:H1,H2"), "{e}");
    }

    #[test]
    fn method_names_are_the_cores() {
        use clap::builder::TypedValueParser;
        let cmd = clap::Command::new("t");
        let parser = method_parser();
        let listed: Vec<String> = parser
            .possible_values()
            .expect("the names are listed")
            .map(|v| v.get_name().to_owned())
            .collect();
        assert_eq!(listed.len(), Method::ALL.len());
        for (m, name) in Method::ALL {
            assert_eq!(listed.iter().filter(|l| *l == name).count(), 1, "{name}");
            assert_eq!(parser.parse_ref(&cmd, None, name.as_ref()).unwrap(), m);
            assert_eq!(serde_json::to_value(m).unwrap(), m.name());
        }
        assert!(parser.parse_ref(&cmd, None, "mapel".as_ref()).is_err());
    }

    #[test]
    fn a_partial_backend_table_lays_its_keys_over_the_defaults() {
        let c: RunConfig = toml::from_str(
            "optimizer = \"racos\"\n[racos]\nprobability = 0.5\n[trpo]\ngamma = 0.9\n",
        )
        .unwrap();
        assert_eq!(
            c.racos,
            RacosConfig {
                probability: 0.5,
                ..RacosConfig::default()
            }
        );
        assert_eq!(c.trpo.gamma, 0.9);
        assert_eq!(c.cmaes, CmaEsConfig::default());
        let e = toml::from_str::<RunConfig>("[racos]\nprobablity = 0.5\n").unwrap_err();
        assert!(e.to_string().contains("probablity"), "{e}");
        let e = toml::from_str::<RunConfig>("[cmaes]\nseed = 3\n").unwrap_err();
        assert!(e.to_string().contains("seed"), "{e}");
    }

    #[test]
    fn backend_limits_are_checked_at_resolve() {
        let c: RunConfig = toml::from_str("optimizer = \"cmaes\"\n[cmaes]\npopsize = 1\n").unwrap();
        let e = c.resolve().err().unwrap().to_string();
        assert!(e.contains("[cmaes]") && e.contains("popsize"), "{e}");
        // Only the chosen backend's table is checked.
        let c = RunConfig {
            optimizer: OptimizerName::Racos,
            ..c
        };
        assert!(c.resolve().is_ok());
    }

    #[test]
    fn config_json_round_trips_and_old_null_tables_mean_the_defaults() {
        let c = RunConfig {
            optimizer: OptimizerName::Trpo,
            policy: "mlp:64,64".parse().unwrap(),
            ..RunConfig::default()
        };
        let text = serde_json::to_string_pretty(&c).unwrap();
        assert_eq!(serde_json::from_str::<RunConfig>(&text).unwrap(), c);
        let mut old: serde_json::Value = serde_json::from_str(&text).unwrap();
        for t in ["cmaes", "racos", "trpo"] {
            old[t] = serde_json::Value::Null;
        }
        let back: RunConfig = serde_json::from_value(old).unwrap();
        assert_eq!(back, c);
    }

    /// Every object inside `v` (the top level too), as a path of keys.
    fn object_paths(v: &serde_json::Value, path: Vec<String>, out: &mut Vec<Vec<String>>) {
        if let Some(o) = v.as_object() {
            out.push(path.clone());
            for (k, child) in o {
                let mut p = path.clone();
                p.push(k.clone());
                object_paths(child, p, out);
            }
        }
    }

    fn at<'v>(v: &'v mut serde_json::Value, path: &[String]) -> &'v mut serde_json::Value {
        path.iter().fold(v, |v, k| &mut v[k.as_str()])
    }

    /// JSON without nulls (TOML has none: a missing key is the null).
    fn strip_nulls(v: &mut serde_json::Value) {
        if let Some(o) = v.as_object_mut() {
            o.retain(|_, x| !x.is_null());
            o.values_mut().for_each(strip_nulls);
        } else if let Some(a) = v.as_array_mut() {
            a.iter_mut().for_each(strip_nulls);
        }
    }

    fn toml_text(v: &serde_json::Value) -> String {
        let mut v = v.clone();
        strip_nulls(&mut v);
        toml::to_string(&v).expect("JSON without nulls is TOML")
    }

    fn defaults_json() -> serde_json::Value {
        serde_json::to_value(RunConfig::default()).unwrap()
    }

    /// Issue 10: at every level of every table (nested enum tables too), an
    /// unknown key is refused by name, and each top-level table may be
    /// partial: any one key left out takes its default.
    #[test]
    fn issue_10_every_table_refuses_unknown_keys_and_defaults_missing_ones() {
        let defaults = defaults_json();
        let mut paths = Vec::new();
        object_paths(&defaults, Vec::new(), &mut paths);
        assert!(paths.len() > 7, "the top level and the six tables at least");
        for path in &paths {
            let mut v = defaults.clone();
            at(&mut v, path)["bogus_key"] = 1.into();
            let e = RunConfig::from_toml_str(&toml_text(&v))
                .expect_err(&format!("bogus_key in {path:?}"))
                .to_string();
            // An enum written as a one-key table (`mode = { parallel = ... }`)
            // refuses a second key as a second variant, without its name.
            let enum_tag = e.contains("wanted exactly 1 element");
            assert!(e.contains("bogus_key") || enum_tag, "{path:?}: {e}");
        }
        assert_eq!(
            RunConfig::from_toml_str(&toml_text(&defaults)).unwrap(),
            RunConfig::default()
        );
        for (table, value) in defaults.as_object().unwrap() {
            let Some(obj) = value.as_object() else {
                continue;
            };
            let empty = RunConfig::from_toml_str(&format!("[{table}]\n")).unwrap();
            assert_eq!(empty, RunConfig::default(), "an empty [{table}]");
            for key in obj.keys() {
                let mut v = defaults.clone();
                v[table.as_str()].as_object_mut().unwrap().remove(key);
                let c = RunConfig::from_toml_str(&toml_text(&v))
                    .unwrap_or_else(|e| panic!("[{table}] without {key}: {e}"));
                assert_eq!(c, RunConfig::default(), "[{table}] without {key}");
            }
        }
    }

    /// Every float in `v` as a path (the keys whose values may be NaN).
    fn float_paths(v: &serde_json::Value, path: Vec<String>, out: &mut Vec<Vec<String>>) {
        match v {
            serde_json::Value::Number(n) if n.is_f64() => out.push(path),
            serde_json::Value::Object(o) => {
                for (k, child) in o {
                    let mut p = path.clone();
                    p.push(k.clone());
                    float_paths(child, p, out);
                }
            }
            _ => {}
        }
    }

    /// Issue 10: a NaN or an infinity anywhere is refused when the file is
    /// read, naming the key; none reaches `config.json` as `null`.
    #[test]
    fn issue_10_non_finite_numbers_are_refused_naming_the_key() {
        let defaults = defaults_json();
        let mut floats = Vec::new();
        float_paths(&defaults, Vec::new(), &mut floats);
        assert!(floats.len() >= 10, "{floats:?}");
        for path in &floats {
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let mut v = defaults.clone();
                strip_nulls(&mut v);
                let mut t: toml::Value = toml::Value::try_from(&v).unwrap();
                let slot = path.iter().fold(&mut t, |t, k| &mut t[k.as_str()]);
                *slot = toml::Value::Float(bad);
                let text = toml::to_string(&t).unwrap();
                let key = path.join(".");
                let e = RunConfig::from_toml_str(&text)
                    .expect_err(&text)
                    .to_string();
                assert!(
                    e.contains(&format!("`{key}`")) && e.contains("not a finite number"),
                    "{key} = {bad}: {e}"
                );
            }
        }
        let e = RunConfig::from_toml_str("[[task_params]]\nname = \"a\"\nlow = 0.0\nhigh = nan\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("`task_params[0].high`"), "{e}");
    }

    /// Issue 23: every float setting has a sane upper bound, checked at
    /// resolve naming its key: 1e308 (and 1e300 seconds between
    /// checkpoints, which panicked in `Duration::from_secs_f64`) is refused.
    #[test]
    fn issue_23_every_float_setting_is_bounded_naming_its_key() {
        let mut defaults = defaults_json();
        // sigma0 defaults to none: give it a value so that it is tried too.
        defaults["cmaes"]["sigma0"] = 0.3.into();
        let mut floats = Vec::new();
        float_paths(&defaults, Vec::new(), &mut floats);
        assert!(floats.iter().any(|p| p.join(".") == "cmaes.sigma0"));
        for path in &floats {
            for huge in [1e308, -1e308] {
                let mut v = defaults.clone();
                *path.iter().fold(&mut v, |t, k| &mut t[k.as_str()]) = huge.into();
                // Only the chosen backend's table is checked: choose it.
                if ["cmaes", "racos", "trpo"].contains(&path[0].as_str()) {
                    v["optimizer"] = path[0].clone().into();
                }
                let text = toml_text(&v);
                let key = path.last().unwrap();
                let e = match RunConfig::from_toml_str(&text) {
                    Err(e) => e,
                    Ok(cfg) => match cfg.resolve() {
                        Err(e) => e,
                        Ok(_) => panic!("{} = {huge} was accepted", path.join(".")),
                    },
                };
                let e = format!("{e:#}");
                assert!(e.contains(key.as_str()), "{} = {huge}: {e}", path.join("."));
            }
        }
        let cfg = RunConfig::from_toml_str("checkpoint_secs = 1e300\n").unwrap();
        let e = cfg.resolve().err().expect("refused").to_string();
        assert!(
            e.contains("checkpoint_secs") && e.contains("10000000"),
            "{e}"
        );
        let ok = RunConfig::from_toml_str("checkpoint_secs = 1e7\n").unwrap();
        assert!(ok.resolve().is_ok());
        let e =
            RunConfig::from_toml_str("[[task_params]]\nname = \"a\"\nlow = -1e308\nhigh = 1e308\n")
                .unwrap();
        let e = check_task_params(e.task_params.as_deref().unwrap())
            .unwrap_err()
            .to_string();
        assert!(e.contains("task_params[0]") && e.contains("1e15"), "{e}");
    }

    /// Issue 23: a list with another number of values than its setting takes
    /// is refused naming the key (a pair read from three values dropped one).
    #[test]
    fn issue_23_a_list_of_the_wrong_length_is_refused_naming_its_key() {
        for text in [
            "[trpo]\ncritic_adam_betas = [0.9, 0.99, 0.999]\n",
            "[trpo]\ncritic_adam_betas = [0.9]\n",
        ] {
            let e = match RunConfig::from_toml_str(text) {
                Err(e) => e.to_string(),
                Ok(c) => panic!("{text} read as {:?}", c.trpo.critic_adam_betas),
            };
            assert!(e.contains("critic_adam_betas"), "{e}");
        }
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("c.toml");
        std::fs::write(&file, "[trpo]\ncritic_adam_betas = [0.9, 0.99, 0.999]\n").unwrap();
        let base = Preset::Paper.config();
        let e = RunConfig::load_toml_over(&file, &base)
            .unwrap_err()
            .to_string();
        assert!(e.contains("critic_adam_betas"), "{e}");
        let ok = RunConfig::from_toml_str(
            "[trpo]\ncritic_adam_betas = [0.8, 0.99]\nvalue_hidden = [8, 8, 8]\n",
        )
        .unwrap();
        assert_eq!(ok.trpo.critic_adam_betas, (0.8, 0.99));
        assert_eq!(ok.trpo.value_hidden, [8, 8, 8]);
    }

    /// Issue 10: every size has a limit, checked at resolve with the limit in
    /// the message; the limits leave the presets and the defaults valid.
    #[test]
    fn issue_10_sizes_beyond_their_limits_are_refused_with_the_limit() {
        let threads = crate::limits::max_threads() + 1;
        for (text, needles) in [
            (format!("threads = {threads}"), vec!["threads", "per core"]),
            (
                "train_tasks = 1000000".into(),
                vec!["train_tasks", "at most 1000"],
            ),
            ("iterations = 0".into(), vec!["iterations", "at least 1"]),
            (
                "iterations = 100000000000".into(),
                vec!["iterations", "at most 1000000"],
            ),
            ("depth = 0".into(), vec!["depth", "at least 1"]),
            (
                "eval_episodes = 99999999".into(),
                vec!["eval_episodes", "10000"],
            ),
            (
                "kmeans_restarts = 0".into(),
                vec!["kmeans_restarts", "at least 1"],
            ),
            (
                "policy = \"mlp:64,10000000\"".into(),
                vec!["hidden layer", "4096"],
            ),
            (
                "method = \"lstm\"\nlstm_hidden = 1000000".into(),
                vec!["lstm_hidden", "4096"],
            ),
            (
                "method = \"lstm\"\noptimizer = \"trpo\"\n[trpo]\nsub_sampling_factor = 5".into(),
                vec!["sub_sampling_factor = 5", "LSTM", "use 1"],
            ),
            (
                "optimizer = \"trpo\"\n[trpo]\nsub_sampling_factor = 0".into(),
                vec!["sub_sampling_factor", "in [1, 1000]"],
            ),
            (
                "[problem]\nepisodes_per_task = 100000".into(),
                vec!["episodes_per_task", "10000"],
            ),
            ("[problem]\nn_envs = 0".into(), vec!["n_envs", "1024"]),
            (
                "[problem]\nparam_bound = 0.0".into(),
                vec!["param_bound", "> 0"],
            ),
            (
                "[ddcrp]\nsamples = 100000000".into(),
                vec!["ddcrp.samples", "1000000"],
            ),
            (
                "[forest]\nn_trees = 100000000".into(),
                vec!["forest.n_trees", "10000"],
            ),
        ] {
            let c = RunConfig::from_toml_str(&text).unwrap();
            let e = c
                .resolve()
                .err()
                .unwrap_or_else(|| panic!("{text} resolved"))
                .to_string();
            for n in needles {
                assert!(e.contains(n), "{text}: {e}");
            }
        }
        // The untrained method does no iteration: 0 is its natural setting.
        let c = RunConfig::from_toml_str("method = \"none\"\niterations = 0").unwrap();
        assert!(c.resolve().is_ok());
        let c = RunConfig::from_toml_str("method = \"single\"\ndepth = 0").unwrap();
        assert!(c.resolve().is_ok(), "single has no trails");
        RunConfig::default().resolve().unwrap();
    }

    mod props {
        use super::*;
        use proptest::prelude::*;

        /// A TOML value of any kind, with the numbers that break things.
        fn toml_value() -> impl Strategy<Value = toml::Value> {
            prop_oneof![
                any::<i64>().prop_map(toml::Value::Integer),
                prop_oneof![
                    any::<f64>(),
                    Just(f64::NAN),
                    Just(f64::INFINITY),
                    -10.0f64..10.0
                ]
                .prop_map(toml::Value::Float),
                any::<bool>().prop_map(toml::Value::Boolean),
                "[a-z:0-9,_-]{0,12}".prop_map(toml::Value::String),
                prop::collection::vec(0i64..100_000, 0..3)
                    .prop_map(|v| toml::Value::Array(v.into_iter().map(Into::into).collect())),
            ]
        }

        /// Every key path of the defaults (`trpo.gamma`, `ddcrp.samples`, ...).
        fn key_paths() -> Vec<Vec<String>> {
            fn walk(v: &serde_json::Value, path: Vec<String>, out: &mut Vec<Vec<String>>) {
                match v.as_object() {
                    Some(o) => o.iter().for_each(|(k, c)| {
                        let mut p = path.clone();
                        p.push(k.clone());
                        walk(c, p, out);
                    }),
                    None => out.push(path),
                }
            }
            let mut out = Vec::new();
            walk(&defaults_json(), Vec::new(), &mut out);
            out
        }

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(256))]

            /// Any text: a config or an error, never a panic.
            #[test]
            fn any_text_is_a_config_or_an_error(text in "\\PC{0,300}") {
                if let Ok(c) = RunConfig::from_toml_str(&text) {
                    let _ = c.resolve();
                }
            }

            /// Real keys set to values of any kind: parsed and resolved, or
            /// refused with a message naming the key; a config that resolves
            /// writes a config.json that reads back equal (no null from a NaN).
            #[test]
            fn any_values_of_real_keys_resolve_or_are_refused_by_name(
                picks in prop::collection::vec((any::<prop::sample::Index>(), toml_value()), 1..4)
            ) {
                let paths = key_paths();
                let mut doc = toml::Table::new();
                let mut named = Vec::new();
                for (at, value) in picks {
                    let path = &paths[at.index(paths.len())];
                    let (last, tables) = path.split_last().unwrap();
                    let mut t = &mut doc;
                    for k in tables {
                        t = t.entry(k.clone())
                            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                            .as_table_mut()
                            .unwrap();
                    }
                    t.insert(last.clone(), value);
                    named.push(last.clone());
                }
                let text = toml::to_string(&doc).unwrap();
                match RunConfig::from_toml_str(&text) {
                    Ok(c) => {
                        if c.resolve().is_ok() {
                            // A NaN written as null would not read back.
                            let json = serde_json::to_string(&c).unwrap();
                            let back: Result<RunConfig, _> = serde_json::from_str(&json);
                            prop_assert_eq!(back.ok(), Some(c), "{}", json);
                        }
                    }
                    Err(e) => {
                        let e = e.to_string();
                        prop_assert!(
                            named.iter().any(|k| e.contains(k.as_str())) || e.contains("invalid"),
                            "{}: {}", text, e
                        );
                    }
                }
            }
        }
    }
}
