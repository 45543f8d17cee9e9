//! MAPLE steps 7-8: the meta-policy π_meta(s, f) = π_{Ψ(f)}(s, f), reused on
//! unseen tasks without retraining.
//!
//! MAPLE-P: k = Ψ(τ̂), run π_k(s, τ̂) with τ̂ the normalised parameters.
//! MAPLE-R: run the stored prototypes on the task, v = normalised returns,
//! k = Ψ(v), run π_k(s, v). Single: the policy of the nearest training task
//! in normalised parameter space (the Neighbor baseline).

use super::classifier::GroupClassifier;
use super::reward_matrix::RewardMatrix;
use super::{MapleError, Method};
use crate::artifact::MetaPolicy;
use crate::env::EnvFactory;
use crate::rollout::{Task, TaskSet, evaluate_on_tasks};
use crate::seed;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// One unseen task scored by reuse.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReuseResult {
    pub params: Vec<f64>,
    /// The group (or, for Single/Neighbor, the training task) whose policy ran.
    pub group: usize,
    pub ret: f64,
}

/// Ψ of a stored meta-policy.
pub fn group_classifier(meta: &MetaPolicy, method: Method) -> GroupClassifier {
    match (method, &meta.classifier) {
        (Method::Single, _) => GroupClassifier::Neighbor(
            meta.train_tasks
                .iter()
                .map(|t| meta.distribution.normalize(t))
                .collect(),
        ),
        (_, Some(forest)) => GroupClassifier::Forest(forest.clone()),
        (_, None) => GroupClassifier::One,
    }
}

/// Which policy of a meta-policy runs on an unseen task, with the feature
/// its input is joined with.
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// The group (or, for Single/Neighbor, the training task) whose policy runs.
    pub group: usize,
    /// The task feature (normalised τ for P, reward vector for R, empty otherwise).
    pub feature: Vec<f64>,
}

fn method_of(meta: &MetaPolicy, factory: &Arc<dyn EnvFactory>) -> Result<Method, MapleError> {
    let method = Method::from_name(&meta.method)
        .ok_or_else(|| MapleError::Config(format!("unknown method `{}`", meta.method)))?;
    if factory.spec().id != meta.env_id {
        return Err(MapleError::Config(format!(
            "the meta-policy was trained on {}, not {}",
            meta.env_id,
            factory.spec().id
        )));
    }
    Ok(method)
}

/// Assign each of `tasks` its policy (MAPLE-P: Ψ(τ̂); MAPLE-R: the stored
/// prototypes' returns v, Ψ(v), prototype episodes seeded from `seed` under
/// label `reuse-prototypes`; Single: the nearest training task). Also
/// returns the env steps taken (MAPLE-R's prototype episodes).
pub fn assign(
    meta: &MetaPolicy,
    factory: Arc<dyn EnvFactory>,
    tasks: &[Vec<f64>],
    seed: u64,
) -> Result<(Vec<Assignment>, u64), MapleError> {
    let method = method_of(meta, &factory)?;
    let mut steps = 0u64;
    // The task feature of every test task: what its policy takes as input.
    let features: Vec<Vec<f64>> = match method {
        Method::MapleR | Method::NogroupingR => {
            let set = TaskSet::new(
                factory,
                tasks
                    .iter()
                    .map(|t| Task {
                        params: t.clone(),
                        feature: Vec::new(),
                    })
                    .collect(),
            );
            let m = RewardMatrix::evaluate(
                &set,
                &meta.prototypes,
                meta.eval_episodes,
                seed::derive(seed, "reuse-prototypes", 0),
            )?;
            steps += m.env_steps;
            m.reward_vectors()
        }
        Method::MapleP | Method::NogroupingP => tasks
            .iter()
            .map(|t| meta.distribution.normalize(t))
            .collect(),
        _ => vec![Vec::new(); tasks.len()],
    };
    let psi = group_classifier(meta, method);
    let assigned = features
        .into_iter()
        .enumerate()
        .map(|(i, feature)| {
            // What Ψ looks at: the feature, or for Neighbor the normalised parameters.
            let group = match method {
                Method::Single => psi.predict(&meta.distribution.normalize(&tasks[i]))?,
                _ => psi.predict(&feature)?,
            };
            if group >= meta.policies.len() {
                return Err(MapleError::Grouping(format!(
                    "group {group} has no policy in the meta-policy file"
                )));
            }
            Ok(Assignment { group, feature })
        })
        .collect::<Result<Vec<_>, MapleError>>()?;
    Ok((assigned, steps))
}

/// Reuse a meta-policy on unseen `tasks`. Returns are means over `episodes`
/// deterministic episodes with seeds from `seed` (label `test-episode`, index =
/// task); MAPLE-R's prototype episodes use label `reuse-prototypes`. Also
/// returns the env steps taken.
pub fn reuse(
    meta: &MetaPolicy,
    factory: Arc<dyn EnvFactory>,
    tasks: &[Vec<f64>],
    episodes: usize,
    seed: u64,
) -> Result<(Vec<ReuseResult>, u64), MapleError> {
    let (assigned, mut steps) = assign(meta, factory.clone(), tasks, seed)?;
    // Every test task in parallel, collected in order (results do not depend on threads).
    let scored: Vec<(ReuseResult, u64)> = (0..tasks.len())
        .into_par_iter()
        .map(|i| -> Result<(ReuseResult, u64), MapleError> {
            let Assignment { group: g, feature } = &assigned[i];
            let p = &meta.policies[*g];
            let one = TaskSet::new(
                factory.clone(),
                vec![Task {
                    params: tasks[i].clone(),
                    feature: feature.clone(),
                }],
            );
            let (rets, s) = evaluate_on_tasks(
                &one,
                &p.policy,
                &p.params,
                &p.normalizer,
                std::slice::from_ref(feature),
                episodes,
                seed::derive(seed, "test-episode", i as u64),
            )?;
            Ok((
                ReuseResult {
                    params: tasks[i].clone(),
                    group: *g,
                    ret: rets[0],
                },
                s,
            ))
        })
        .collect::<Result<_, _>>()?;
    steps += scored.iter().map(|(_, s)| s).sum::<u64>();
    let results = scored.into_iter().map(|(r, _)| r).collect();
    Ok((results, steps))
}
