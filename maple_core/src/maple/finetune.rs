//! Q4: fine-tuning on an unseen task from a warm start.
//!
//! A single-task policy search on the task, started from a policy (its
//! parameters, its observation normaliser, and the task feature its input is
//! joined with), logging after every iteration the deterministic return of
//! the current solution on the task: the figure of the training curves
//! ([`crate::search::IterRecord::current_cost`], scored on fresh seeds).
//! Iteration 0 is the start itself, scored the same way before any update.
//!
//! Warm starts ([`warm_starts`]): the policy a meta-policy picks for the task
//! (MAPLE-P/R: Ψ's group with its feature; Single: Neighbor; LSTM: its one
//! policy), or None: a fresh policy as the optimizer's own init would make
//! it. How an optimizer starts from a warm start is the caller's (the
//! [`MakeOptimizer`] it passes): CMA-ES takes the problem's initial point as
//! its mean, RACOS as its first sample, TRPO through `TrpoConfig::initial`.
//!
//! Seeds: fine-tune `i` of a call derives everything from `(seed, "finetune",
//! i)`: the problem (`problem`), the optimizer (`optimizer`), None's initial
//! parameters (`init`).

use super::MapleError;
use super::run::{MakeOptimizer, starting_policy};
use crate::env::EnvFactory;
use crate::maple::MetaPolicy;
use crate::policy::TrainedPolicy;
use crate::policy::{ObsNormalizer, Policy, PolicyArch};
use crate::problem::{PolicyProblem, PolicyProblemConfig};
use crate::runner::{Task, TaskSet};
use crate::search::{Budget, Executor, Problem};
use crate::seed;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Where a fine-tune starts: a policy and the feature its input takes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WarmStart {
    pub policy: TrainedPolicy,
    pub feature: Vec<f64>,
}

/// One point of a fine-tuning curve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FinetunePoint {
    /// Fine-tune iteration (0 = the warm start, before any update).
    pub iteration: u64,
    /// Env steps of the fine-tune so far (its scoring episodes included).
    pub env_steps: u64,
    /// Deterministic return of the current solution on the task (fresh seeds).
    pub ret: f64,
    /// Seconds since the fine-tune started.
    pub wall_s: f64,
}

/// The warm start of each of `tasks` from `meta`: the policy it would run
/// under reuse, with its feature and normaliser. Also returns the env steps
/// of choosing (MAPLE-R's prototype episodes, seeded from `seed`).
pub fn warm_starts(
    meta: &MetaPolicy,
    factory: Arc<dyn EnvFactory>,
    tasks: &[Vec<f64>],
    seed: u64,
) -> Result<(Vec<WarmStart>, u64), MapleError> {
    let (assigned, steps) = meta.assign_tasks(factory, tasks, seed)?;
    let starts = assigned
        .into_iter()
        .map(|a| WarmStart {
            policy: meta.policy(&a).clone(),
            feature: a.feature,
        })
        .collect();
    Ok((starts, steps))
}

/// None's start: a fresh policy of `arch` without a task feature, its
/// parameters drawn by the policy's own init (seed label `init`), a fresh
/// normaliser. The optimizer may replace the parameters at its init (TRPO's
/// orthogonal init); [`finetune`] scores what it actually starts from.
pub fn fresh_start(
    factory: &Arc<dyn EnvFactory>,
    arch: &PolicyArch,
    normalize_obs: bool,
    seed: u64,
    index: u64,
) -> WarmStart {
    let spec = factory.spec();
    let policy = Policy::new(arch.clone(), spec.obs_dim, 0, spec.act_dim);
    let s = seed::derive(seed, "finetune", index);
    let params = policy.init_params(&mut seed::rng(s, "init", 0));
    WarmStart {
        policy: TrainedPolicy {
            normalizer: ObsNormalizer::new(policy.obs_dim, normalize_obs),
            policy,
            params,
            log_std: None,
        },
        feature: Vec::new(),
    }
}

/// What one fine-tune is: the task, where it starts, for how long.
pub struct FinetuneSpec<'s> {
    pub task: &'s [f64],
    pub start: &'s WarmStart,
    pub iterations: u64,
    pub problem: PolicyProblemConfig,
    /// The call's seed; `index` is this fine-tune's (e.g. the test task's).
    pub seed: u64,
    pub index: u64,
}

/// Fine-tune `spec.start` on `spec.task` with `make`'s optimizer for
/// `spec.iterations` iterations; the curve from iteration 0.
pub fn finetune(
    factory: Arc<dyn EnvFactory>,
    spec: FinetuneSpec<'_>,
    make: &MakeOptimizer<'_>,
) -> Result<Vec<FinetunePoint>, MapleError> {
    let err = |source| MapleError::Search {
        search: format!("finetune-{}", spec.index),
        source,
    };
    if spec.problem.episodes_per_task == 0 {
        return Err(MapleError::Config(
            "episode counts must be at least 1".into(),
        ));
    }
    let start = &spec.start.policy;
    start
        .policy
        .check_params(&start.params)
        .map_err(|e| MapleError::Config(format!("warm start: {e}")))?;
    let tasks = Arc::new(TaskSet::new(
        factory,
        vec![Task {
            params: spec.task.to_vec(),
            feature: spec.start.feature.clone(),
        }],
    ));
    let s = seed::derive(spec.seed, "finetune", spec.index);
    let problem_at = || {
        PolicyProblem::new(
            tasks.clone(),
            start.policy.clone(),
            start.params.clone(),
            spec.problem.clone(),
            seed::derive(s, "problem", 0),
        )
        .with_normalizer(start.normalizer.clone())
    };
    let budget = Budget::iterations(spec.iterations);
    let optimizer_seed = seed::derive(s, "optimizer", 0);
    let clock = std::time::Instant::now();
    // Iteration 0: what the optimizer starts from, scored as every later point.
    let first = starting_policy(make, optimizer_seed, &budget, problem_at()).map_err(err)?;
    let mut problem = problem_at();
    let cost0 = problem
        .score(&first.params, 0)
        .map_err(err)?
        .ok_or_else(|| MapleError::Config("the problem cannot score a policy".into()))?;
    let steps0 = problem.counts().env_steps;
    let mut curve = vec![FinetunePoint {
        iteration: 0,
        env_steps: steps0,
        ret: -cost0,
        wall_s: clock.elapsed().as_secs_f64(),
    }];
    if spec.iterations > 0 {
        let mut optimizer = make(optimizer_seed, &budget).map_err(err)?;
        let result = Executor::new(budget)
            .optimize(optimizer.as_mut(), &mut problem)
            .map_err(err)?;
        let start_wall = curve[0].wall_s;
        for r in &result.history {
            let cost = r.current_cost.ok_or_else(|| {
                MapleError::Config(format!(
                    "{} has no current solution to score",
                    optimizer.name()
                ))
            })?;
            curve.push(FinetunePoint {
                iteration: r.iteration,
                env_steps: r.env_steps,
                ret: -cost,
                wall_s: start_wall + r.wall_time,
            });
        }
    }
    Ok(curve)
}
