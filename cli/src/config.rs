//! The run configuration: every setting of `maple train`, from TOML and flags,
//! validated once into the typed configs of the libraries.

use crate::optimizers;
use anyhow::{Context, bail};
use maple_core::ddcrp::DdCrpConfig;
use maple_core::env::{EnvFactory, EnvSpec, TaskParamSpec};
use maple_core::forest::ForestConfig;
use maple_core::maple::{MapleConfig, Method};
use maple_core::policy::PolicyArch;
use maple_core::problem::PolicyProblemConfig;
use maple_core::task::TaskDistribution;
use maple_env_host::Registry;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::Arc;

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

/// Every setting of a run, as written to the run folder's `config.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    pub env: String,
    pub method: String,
    pub optimizer: String,
    pub policy: String,
    pub train_tasks: usize,
    pub depth: u64,
    pub iterations: u64,
    /// Env-step budget of each trained policy (none = iterations only).
    pub env_steps: Option<u64>,
    pub seed: u64,
    /// Worker threads (0 = one per core).
    pub threads: usize,
    pub eval_episodes: usize,
    pub lstm_hidden: usize,
    pub checkpoint_secs: f64,
    pub kmeans_restarts: usize,
    pub ddcrp: DdCrpConfig,
    pub forest: ForestConfig,
    pub problem: PolicyProblemConfig,
    /// Settings of the CMA-ES backend (see `maple-cmaes`).
    pub cmaes: Option<serde_json::Value>,
    /// Settings of the RACOS backend (see `maple-racos`).
    pub racos: Option<serde_json::Value>,
    /// Settings of the TRPO backend (see `maple-trpo`).
    pub trpo: Option<serde_json::Value>,
    /// A user-defined task distribution replacing the env's own.
    pub task_params: Option<Vec<TaskParamEntry>>,
}

impl Default for RunConfig {
    fn default() -> Self {
        let m = MapleConfig::default();
        Self {
            env: "PointGoal-v0".into(),
            method: "maple-r".into(),
            optimizer: "cmaes".into(),
            policy: "linear".into(),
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
            cmaes: None,
            racos: None,
            trpo: None,
            task_params: None,
        }
    }
}

/// The validated form of a [`RunConfig`].
pub struct Resolved {
    pub maple: MapleConfig,
    pub optimizer: String,
    pub optimizer_settings: serde_json::Value,
}

impl RunConfig {
    /// Read a TOML config file; unknown keys are errors.
    pub fn load_toml(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read config {}", path.display()))?;
        toml::from_str(&text).with_context(|| format!("config {} is malformed", path.display()))
    }

    /// Read a run folder's `config.json`.
    pub fn load_json(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {} (is this a run folder?)", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("{} is malformed", path.display()))
    }

    /// Validate and turn into the library configs.
    pub fn resolve(&self) -> anyhow::Result<Resolved> {
        let method = Method::from_name(&self.method).with_context(|| {
            format!(
                "unknown method `{}`: expected one of {}",
                self.method,
                Method::ALL.map(|(_, n)| n).join(", ")
            )
        })?;
        let policy = PolicyArch::parse(&self.policy)?;
        let overlay = match self.optimizer.as_str() {
            "cmaes" => self.cmaes.as_ref(),
            "racos" => self.racos.as_ref(),
            "trpo" => self.trpo.as_ref(),
            _ => None,
        };
        let optimizer_settings = optimizers::resolve_settings(&self.optimizer, overlay)?;
        if self.optimizer == "trpo" && method == Method::Lstm {
            bail!(
                "the lstm baseline cannot be trained with trpo (it needs backpropagation through time, which maple-trpo does not implement); use --optimizer cmaes or racos"
            );
        }
        if self.checkpoint_secs.is_nan() || self.checkpoint_secs < 0.0 {
            bail!("checkpoint_secs must be a number >= 0");
        }
        Ok(Resolved {
            maple: MapleConfig {
                method,
                train_tasks: self.train_tasks,
                depth: self.depth,
                iterations: self.iterations,
                env_steps: self.env_steps,
                policy,
                lstm_hidden: self.lstm_hidden,
                eval_episodes: self.eval_episodes,
                ddcrp: self.ddcrp,
                kmeans_restarts: self.kmeans_restarts,
                forest: self.forest,
                problem: self.problem.clone(),
                seed: self.seed,
                checkpoint_secs: self.checkpoint_secs,
            },
            optimizer: self.optimizer.clone(),
            optimizer_settings,
        })
    }

    /// The env factory, with the user-defined distribution passed to the plugin.
    pub fn factory(&self, registry: &Registry) -> anyhow::Result<Arc<dyn EnvFactory>> {
        match &self.task_params {
            None => Ok(registry.factory(&self.env)?),
            Some(entries) => {
                let base = registry.factory(&self.env)?.spec().clone();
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
                let options = serde_json::json!({ "task_params": entries }).to_string();
                Ok(registry.factory_with_options(&self.env, Some(&options), Some(spec))?)
            }
        }
    }

    /// The task distribution of the run. An env without task parameters has
    /// one task (every "task" is the env itself): plain single-task RL.
    pub fn distribution(&self, spec: &EnvSpec) -> anyhow::Result<TaskDistribution> {
        Ok(TaskDistribution::from_params(spec.task_params.clone())?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let c = RunConfig {
            method: "mapel".into(),
            ..RunConfig::default()
        };
        assert!(c.resolve().err().unwrap().to_string().contains("mapel"));
        let c = RunConfig {
            policy: "mlp:x".into(),
            ..RunConfig::default()
        };
        assert!(c.resolve().err().unwrap().to_string().contains("mlp:x"));
    }
}
