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
    let method = Method::from_name(&meta.method)
        .ok_or_else(|| MapleError::Config(format!("unknown method `{}`", meta.method)))?;
    if factory.spec().id != meta.env_id {
        return Err(MapleError::Config(format!(
            "the meta-policy was trained on {}, not {}",
            meta.env_id,
            factory.spec().id
        )));
    }
    let set = Arc::new(TaskSet::new(
        factory,
        tasks
            .iter()
            .map(|t| Task {
                params: t.clone(),
                feature: Vec::new(),
            })
            .collect(),
    ));
    let mut steps = 0u64;
    // The task feature of every test task: what its policy takes as input.
    let features: Vec<Vec<f64>> = match method {
        Method::MapleR | Method::NogroupingR => {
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
    // What Ψ looks at: the feature, or for Neighbor the normalised parameters.
    let key = |i: usize| match method {
        Method::Single => meta.distribution.normalize(&tasks[i]),
        _ => features[i].clone(),
    };
    // Every test task in parallel, collected in order (results do not depend on threads).
    let scored: Vec<(ReuseResult, u64)> = (0..tasks.len())
        .into_par_iter()
        .map(|i| -> Result<(ReuseResult, u64), MapleError> {
            let g = psi.predict(&key(i))?;
            let p = meta.policies.get(g).ok_or_else(|| {
                MapleError::Grouping(format!("group {g} has no policy in the meta-policy file"))
            })?;
            let one = TaskSet::new(
                set.factory().clone(),
                vec![Task {
                    params: tasks[i].clone(),
                    feature: features[i].clone(),
                }],
            );
            let (rets, s) = evaluate_on_tasks(
                &one,
                &p.policy,
                &p.params,
                &p.normalizer,
                &features[i..=i],
                episodes,
                seed::derive(seed, "test-episode", i as u64),
            )?;
            Ok((
                ReuseResult {
                    params: tasks[i].clone(),
                    group: g,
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
