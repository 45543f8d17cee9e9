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

/// A method, by the name `--method` and the config files use; the CLI's face of
/// [`maple_core::maple::Method`] (the core does not depend on clap).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum MethodName {
    /// MAPLE with the task parameters τ as the task feature.
    MapleP,
    /// MAPLE with reward vectors (returns of the prototypes) as the task feature.
    MapleR,
    /// One policy per training task; an unseen task gets its nearest neighbour's.
    Single,
    /// MAPLE-P with one group (K = 1).
    NogroupingP,
    /// MAPLE-R with one group (K = 1).
    NogroupingR,
    /// One recurrent (LSTM) policy over all training tasks, RL²-style.
    Lstm,
    /// A fresh, untrained policy: the floor every method must beat.
    #[serde(rename = "none")]
    #[value(name = "none")]
    Untrained,
}

impl MethodName {
    /// The name as written on the command line and in config files.
    pub fn name(self) -> &'static str {
        Method::from(self).name()
    }
}

impl From<MethodName> for Method {
    fn from(m: MethodName) -> Self {
        match m {
            MethodName::MapleP => Method::MapleP,
            MethodName::MapleR => Method::MapleR,
            MethodName::Single => Method::Single,
            MethodName::NogroupingP => Method::NogroupingP,
            MethodName::NogroupingR => Method::NogroupingR,
            MethodName::Lstm => Method::Lstm,
            MethodName::Untrained => Method::Untrained,
        }
    }
}

impl std::fmt::Display for MethodName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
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

/// Every setting of a run, as written to the run folder's `config.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    pub env: String,
    pub method: MethodName,
    pub optimizer: OptimizerName,
    pub policy: PolicyName,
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
    /// Settings of the CMA-ES backend (`maple_cmaes::CmaEsConfig`); read only
    /// when it is the chosen optimizer.
    #[serde(deserialize_with = "null_is_default")]
    pub cmaes: CmaEsConfig,
    /// Settings of the RACOS backend (`maple_racos::RacosConfig`).
    #[serde(deserialize_with = "null_is_default")]
    pub racos: RacosConfig,
    /// Settings of the TRPO backend (`maple_trpo::TrpoConfig`).
    #[serde(deserialize_with = "null_is_default")]
    pub trpo: TrpoConfig,
    /// A user-defined task distribution replacing the env's own.
    pub task_params: Option<Vec<TaskParamEntry>>,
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
    /// ρ = 0.1, a 100-tree random forest. Days of compute on 2 cores.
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
            method: MethodName::MapleR,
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
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read config {}", path.display()))?;
        toml::from_str(&text).map_err(|e| {
            let hint = if e.message().contains("unknown field `seed`") {
                " (an optimizer's seed derives from the run's seed: set `seed` at the top level)"
            } else {
                ""
            };
            anyhow::anyhow!("config {} is malformed{hint}: {e}", path.display())
        })
    }

    /// Read a TOML config file laid over `base` (a preset's settings):
    /// keys in the file win, nested tables are merged key by key, unknown
    /// keys are errors.
    pub fn load_toml_over(path: &Path, base: &RunConfig) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read config {}", path.display()))?;
        let file: toml::Table = toml::from_str(&text)
            .map_err(|e| anyhow::anyhow!("config {} is malformed: {e}", path.display()))?;
        let mut merged = serde_json::to_value(base)?;
        merge(&mut merged, serde_json::to_value(file)?);
        serde_json::from_value(merged)
            .map_err(|e| anyhow::anyhow!("config {} is malformed: {e}", path.display()))
    }

    /// Read a run folder's `config.json`.
    pub fn load_json(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {} (is this a run folder?)", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("{} is malformed", path.display()))
    }

    /// Validate and turn into the library configs.
    pub fn resolve(&self) -> anyhow::Result<Resolved> {
        let method = Method::from(self.method);
        let backend = self.optimizer.select(&self.cmaes, &self.racos, &self.trpo);
        backend.check()?;
        if self.optimizer.uses_gradients() && method == Method::Lstm {
            bail!(
                "the lstm baseline cannot be trained with {} (it needs backpropagation through time, which maple-trpo does not implement); use --optimizer cmaes or racos",
                self.optimizer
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
                policy: self.policy.0.clone(),
                lstm_hidden: self.lstm_hidden,
                eval_episodes: self.eval_episodes,
                ddcrp: self.ddcrp,
                kmeans_restarts: self.kmeans_restarts,
                forest: self.forest,
                problem: self.problem.clone(),
                seed: self.seed,
                checkpoint_secs: self.checkpoint_secs,
            },
            backend,
        })
    }

    /// The env factory, with the user-defined distribution passed to the plugin.
    pub fn factory(&self, registry: &Registry) -> anyhow::Result<Arc<dyn EnvFactory>> {
        let source = |options: Option<String>, spec_override: Option<EnvSpec>| {
            crate::distributed::EnvSource {
                id: self.env.clone(),
                options,
                spec_override,
            }
        };
        match &self.task_params {
            None => Ok(crate::distributed::attach(
                registry.factory(&self.env)?,
                source(None, None),
            )),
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
                let factory =
                    registry.factory_with_options(&self.env, Some(&options), Some(spec.clone()))?;
                // Worker ranks rebuild the same factory from the same inputs.
                Ok(crate::distributed::attach(
                    factory,
                    source(Some(options), Some(spec)),
                ))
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
        use clap::ValueEnum;
        for m in MethodName::value_variants() {
            let clap_name = m.to_possible_value().expect("no hidden variants");
            assert_eq!(clap_name.get_name(), m.name());
            assert_eq!(serde_json::to_value(m).unwrap(), m.name());
            assert_eq!(Method::from_name(m.name()), Some(Method::from(*m)));
        }
        assert_eq!(MethodName::value_variants().len(), Method::ALL.len());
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
}
