//! The baselines that need no trails: Single, LSTM and Untrained (MAPLE.md,
//! "Baselines"). NoGrouping-P/R are MAPLE with K forced to 1 and live in the
//! main sequence; Neighbor is Single's reuse (see [`super::classifier`]).

use super::completed::CompletedSearch;
use super::run::{Run, SearchSpec};
use super::tasks::task_set;
use super::{GroupClassifier, Grouping, MapleConfig, MapleError, Method, Parts, Reporter};
use crate::env::EnvFactory;
use crate::policy::{ObsNormalizer, Policy, PolicyArch, TrainedPolicy};
use crate::search::Budget;
use crate::seed;
use crate::task::TaskDistribution;
use std::sync::Arc;

/// The policies of a baseline (`config.method`: Single, LSTM or Untrained)
/// on the training tasks `train`, as the parts of its meta-policy: no
/// prototypes, one group, no feature; Ψ is Neighbor over the normalised
/// training tasks for Single, else the one policy.
pub fn train(
    run: &mut Run<'_>,
    factory: &Arc<dyn EnvFactory>,
    distribution: &TaskDistribution,
    train: Vec<Vec<f64>>,
    config: &MapleConfig,
    budget: &Budget,
    reporter: &mut dyn Reporter,
) -> Result<Parts, MapleError> {
    let m = train.len();
    let (policies, classifier, searches) = match config.method {
        Method::Single => {
            reporter.stage("single-task policies");
            let singles = single(run, factory, &train, &config.policy, budget, reporter)?;
            let searches = (0..m).map(|i| (format!("single-{i}"), 1)).collect();
            // Its Ψ (Neighbor): the nearest training task in normalised parameters.
            let classifier = GroupClassifier::Neighbor(
                train.iter().map(|t| distribution.normalize(t)).collect(),
            );
            (
                singles.into_iter().map(|s| s.policy).collect(),
                classifier,
                searches,
            )
        }
        Method::Lstm => {
            reporter.stage("lstm policy");
            let lstm = lstm(run, factory, &train, config.lstm_hidden, budget, reporter)?;
            (
                vec![lstm.policy],
                GroupClassifier::One,
                vec![("lstm".into(), m)],
            )
        }
        Method::Untrained => (
            vec![untrained(factory, &config.policy, config.seed)],
            GroupClassifier::One,
            Vec::new(),
        ),
        _ => unreachable!("methods with trails are MAPLE's steps 1-6, not a baseline"),
    };
    Ok(Parts {
        train_tasks: train,
        prototypes: Vec::new(),
        reward_matrix: None,
        grouping: Grouping::one(m),
        features: vec![Vec::new(); m],
        classifier,
        policies,
        searches,
    })
}

/// Single: one policy per training task, state input only (search `single-i`).
pub fn single(
    run: &mut Run<'_>,
    factory: &Arc<dyn EnvFactory>,
    train: &[Vec<f64>],
    arch: &PolicyArch,
    budget: &Budget,
    reporter: &mut dyn Reporter,
) -> Result<Vec<CompletedSearch>, MapleError> {
    let spec = factory.spec();
    let labels: Vec<String> = (0..train.len()).map(|i| format!("single-{i}")).collect();
    let specs = labels
        .iter()
        .enumerate()
        .map(|(i, l)| SearchSpec {
            label: l,
            tasks: task_set(factory, &train[i..=i], vec![Vec::new()]),
            policy: Policy::new(arch.clone(), spec.obs_dim, 0, spec.act_dim),
            budget: budget.clone(),
            snapshots: true,
        })
        .collect();
    run.search_all(specs, reporter)
}

/// LSTM: one recurrent policy over all training tasks, no task feature; its
/// hidden state carries what it learns about the task through the episode
/// (search `lstm`).
pub fn lstm(
    run: &mut Run<'_>,
    factory: &Arc<dyn EnvFactory>,
    train: &[Vec<f64>],
    hidden: usize,
    budget: &Budget,
    reporter: &mut dyn Reporter,
) -> Result<CompletedSearch, MapleError> {
    let spec = factory.spec();
    run.search(
        SearchSpec {
            label: "lstm",
            tasks: task_set(factory, train, vec![Vec::new(); train.len()]),
            policy: Policy::new(PolicyArch::Lstm { hidden }, spec.obs_dim, 0, spec.act_dim),
            budget: budget.clone(),
            snapshots: true,
        },
        reporter,
    )
}

/// Untrained: a fresh random policy (seed label `none`), the starting point of
/// fine-tuning from scratch (Q4).
pub fn untrained(factory: &Arc<dyn EnvFactory>, arch: &PolicyArch, run_seed: u64) -> TrainedPolicy {
    let spec = factory.spec();
    let policy = Policy::new(arch.clone(), spec.obs_dim, 0, spec.act_dim);
    let params = policy.init_params(&mut seed::rng(run_seed, "none", 0));
    TrainedPolicy {
        normalizer: ObsNormalizer::new(policy.obs_dim, false),
        policy,
        params,
        log_std: None,
    }
}
