//! The one table of optimizer backends: each name, its config type and its
//! constructor. Every other module goes through [`OptimizerName`] and
//! [`BackendConfig`]; no other file matches on backend names.

use maple_cmaes::{CmaEs, CmaEsConfig};
use maple_core::policy::TrainedPolicy;
use maple_core::search::{Budget, Optimizer, SearchError};
use maple_racos::{Racos, RacosConfig};
use maple_trpo::{Trpo, TrpoConfig};
use serde::{Deserialize, Serialize};

/// A backend, by the name `--optimizer` and the config files use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum OptimizerName {
    /// CMA-ES (full covariance up to 100 parameters, sep-CMA above); `[cmaes]` table.
    Cmaes,
    /// RACOS/SRACOS, classification-based; `[racos]` table.
    Racos,
    /// TRPO, a policy-gradient method learning from trajectories; `[trpo]` table.
    Trpo,
}

impl OptimizerName {
    /// The name as written on the command line and in config files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Cmaes => "cmaes",
            Self::Racos => "racos",
            Self::Trpo => "trpo",
        }
    }

    /// Whether the backend learns from trajectories through the policy's
    /// gradient (TRPO) rather than from episode returns alone. Such a backend
    /// needs a feed-forward policy it can backpropagate through.
    pub fn uses_gradients(self) -> bool {
        matches!(self, Self::Trpo)
    }

    /// The settings of this backend among a run's three tables.
    pub fn select(
        self,
        cmaes: &CmaEsConfig,
        racos: &RacosConfig,
        trpo: &TrpoConfig,
    ) -> BackendConfig {
        match self {
            Self::Cmaes => BackendConfig::Cmaes(cmaes.clone()),
            Self::Racos => BackendConfig::Racos(racos.clone()),
            Self::Trpo => BackendConfig::Trpo(trpo.clone()),
        }
    }
}

impl std::fmt::Display for OptimizerName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// CMA-ES's σ₀ for a search that starts from a trained policy, as a fraction
/// of `param_bound` (a fresh search takes 0.3, [`Objective::initial_step`]).
/// The fresh step spreads the first population over a third of the box and
/// throws a good start away in the first iteration: fine-tuning HalfCheetah-v5
/// from MAPLE-R and LSTM starts, σ₀ 0.1 kept the start and ended highest of
/// 0.3, 0.1 and 0.03 (docs/results/LOG.md, "σ₀ of a warm-started CMA-ES").
///
/// [`Objective::initial_step`]: maple_core::search::Objective::initial_step
pub const WARM_START_SIGMA0: f64 = 0.1;

/// One backend with its settings; [`BackendConfig::check`] validates them once,
/// [`BackendConfig::make`] builds an optimizer for a seed.
#[derive(Debug, Clone, PartialEq)]
pub enum BackendConfig {
    Cmaes(CmaEsConfig),
    Racos(RacosConfig),
    Trpo(TrpoConfig),
}

impl BackendConfig {
    /// Which backend.
    pub fn name(&self) -> OptimizerName {
        match self {
            Self::Cmaes(_) => OptimizerName::Cmaes,
            Self::Racos(_) => OptimizerName::Racos,
            Self::Trpo(_) => OptimizerName::Trpo,
        }
    }

    /// Check the settings with the backend's own `check()`; the error names
    /// the table, the field and the limit.
    pub fn check(&self) -> anyhow::Result<()> {
        let result = match self {
            Self::Cmaes(c) => c.check().map_err(|e| e.to_string()),
            Self::Racos(c) => c.check().map_err(|e| e.to_string()),
            Self::Trpo(c) => c.check().map_err(|e| e.to_string()),
        };
        result.map_err(|e| anyhow::anyhow!("[{}] {e}", self.name()))
    }

    /// The settings for one search with `budget`: RACOS without a
    /// `budget_hint` gets iterations × samples per iteration, so its sets are
    /// sized as ZOOpt's `auto_set` sizes them (without it, a depth-2 trail
    /// would be 22 uniform samples and 8 from the model: random search).
    pub fn for_budget(&self, budget: &Budget) -> BackendConfig {
        match (self, budget.max_iterations) {
            (Self::Racos(c), Some(iterations)) if c.budget_hint.is_none() => {
                let hint = iterations.saturating_mul(c.samples_per_iteration()).max(3);
                Self::Racos(c.clone().with_budget_hint(hint))
            }
            _ => self.clone(),
        }
    }

    /// The settings for a search that starts from `start` (fine-tuning):
    /// TRPO through `initial`, exploring with the policy's trained log σ
    /// (`initial_log_std`) when it has one, else `log_std_init`; RACOS with
    /// the problem's initial point (the warm start) forced among its first
    /// samples; CMA-ES, whose mean starts
    /// at the problem's initial point (the warm start), with the smaller step
    /// [`WARM_START_SIGMA0`] · `param_bound` unless `[cmaes] sigma0` is set.
    pub fn warm_started(&self, start: &TrainedPolicy, param_bound: f64) -> BackendConfig {
        match self {
            Self::Trpo(c) => Self::Trpo(TrpoConfig {
                initial: Some(start.params.clone()),
                initial_log_std: start.log_std.clone(),
                ..c.clone()
            }),
            Self::Racos(c) => Self::Racos(c.clone().with_initial_point(true)),
            Self::Cmaes(c) => Self::Cmaes(CmaEsConfig {
                sigma0: self.warm_sigma0(param_bound),
                ..c.clone()
            }),
        }
    }

    /// What a user should know of a warm start from `start` with these
    /// settings: TRPO on a policy stored without its trained σ (a file from
    /// before maple kept it) explores from `log_std_init` instead.
    pub fn warm_note(&self, start: &TrainedPolicy) -> Option<String> {
        match self {
            Self::Trpo(c) if start.log_std.is_none() => Some(format!(
                "the meta-policy keeps no trained exploration σ (written before maple kept it): TRPO explores from σ = exp(log_std_init) = {:.3}",
                c.log_std_init.exp()
            )),
            _ => None,
        }
    }

    /// CMA-ES's σ₀ for a search warm-started by [`BackendConfig::warm_started`]
    /// (`None` for the other backends).
    pub fn warm_sigma0(&self, param_bound: f64) -> Option<f64> {
        match self {
            Self::Cmaes(c) => Some(c.sigma0.unwrap_or(WARM_START_SIGMA0 * param_bound)),
            _ => None,
        }
    }

    /// A fresh optimizer seeded by `seed` (a run derives one per policy search).
    pub fn make(&self, seed: u64) -> Result<Box<dyn Optimizer>, SearchError> {
        Ok(match self {
            Self::Cmaes(c) => Box::new(CmaEs::new(c.clone(), seed)?),
            Self::Racos(c) => Box::new(Racos::new(c.clone(), seed)?),
            Self::Trpo(c) => Box::new(Trpo::new(c.clone(), seed)?),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::ValueEnum;

    #[test]
    fn issue_13_racos_sizes_its_sets_from_the_search_budget() {
        let racos = BackendConfig::Racos(RacosConfig::default());
        // A depth-2 trail at 8 samples per iteration: ZOOpt's auto_set(16) = (4, 1).
        let BackendConfig::Racos(trail) = racos.for_budget(&Budget::iterations(2)) else {
            unreachable!()
        };
        assert_eq!(trail.budget_hint, Some(16));
        assert_eq!(trail.sizes().unwrap(), (4, 1));
        // A group policy of T = 100: auto_set(800) = (12, 2).
        let BackendConfig::Racos(group) = racos.for_budget(&Budget::iterations(100)) else {
            unreachable!()
        };
        assert_eq!(group.sizes().unwrap(), (12, 2));
        // A hint the user set is kept; other backends are unchanged.
        let own = BackendConfig::Racos(RacosConfig::default().with_budget_hint(5_000));
        assert_eq!(own.for_budget(&Budget::iterations(2)), own);
        let cma = BackendConfig::Cmaes(CmaEsConfig::default());
        assert_eq!(cma.for_budget(&Budget::iterations(2)), cma);
    }

    /// A linear 1-obs, 1-action policy (3 parameters), with `log_std` if given.
    fn start(log_std: Option<Vec<f64>>) -> TrainedPolicy {
        use maple_core::policy::{ObsNormalizer, Policy, PolicyArch};
        let policy = Policy::new(PolicyArch::Linear, 1, 1, 1);
        TrainedPolicy {
            params: vec![0.5; policy.n_params()],
            normalizer: ObsNormalizer::new(1, false),
            policy,
            log_std,
        }
    }

    #[test]
    fn a_warm_started_cma_es_takes_the_smaller_step_unless_the_user_set_one() {
        let warm = |c: CmaEsConfig| match BackendConfig::Cmaes(c).warm_started(&start(None), 2.0) {
            BackendConfig::Cmaes(c) => c.sigma0,
            _ => unreachable!(),
        };
        assert_eq!(warm(CmaEsConfig::default()), Some(WARM_START_SIGMA0 * 2.0));
        let own = CmaEsConfig::default().with_sigma0(0.7).unwrap();
        assert_eq!(warm(own), Some(0.7));
        // TRPO starts from the parameters, RACOS samples them first.
        let trpo = |s: &TrainedPolicy| match BackendConfig::Trpo(TrpoConfig::default())
            .warm_started(s, 2.0)
        {
            BackendConfig::Trpo(t) => t,
            _ => unreachable!(),
        };
        let t = trpo(&start(None));
        assert_eq!(t.initial, Some(vec![0.5; 3]));
        // Without a trained σ (a file from before it was kept): log_std_init.
        assert_eq!(t.initial_log_std, None);
    }

    #[test]
    fn a_warm_started_trpo_explores_with_the_trained_sigma() {
        let s = start(Some(vec![-0.79]));
        let BackendConfig::Trpo(t) =
            BackendConfig::Trpo(TrpoConfig::default()).warm_started(&s, 2.0)
        else {
            unreachable!()
        };
        assert_eq!(t.initial_log_std, Some(vec![-0.79]));
    }

    #[test]
    fn names_agree_between_clap_serde_and_the_backends() {
        for n in OptimizerName::value_variants() {
            let clap_name = n.to_possible_value().expect("no hidden variants");
            assert_eq!(clap_name.get_name(), n.name());
            assert_eq!(serde_json::to_value(n).unwrap(), n.name());
            let backend = n.select(
                &CmaEsConfig::default(),
                &RacosConfig::default(),
                &TrpoConfig::default(),
            );
            assert_eq!(backend.name(), *n);
            let opt = backend.make(0).expect("defaults are valid");
            assert_eq!(opt.name(), n.name());
        }
    }

    #[test]
    fn check_names_the_table_and_the_field() {
        let bad = BackendConfig::Racos(RacosConfig {
            probability: 2.0,
            ..RacosConfig::default()
        });
        let e = bad.check().unwrap_err().to_string();
        assert!(e.contains("[racos]") && e.contains("probability"), "{e}");
    }
}
