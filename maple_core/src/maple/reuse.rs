//! MAPLE steps 7-8: the meta-policy π_meta(s, f) = π_{Ψ(f)}(s, f), reused on
//! unseen tasks without retraining.
//!
//! MAPLE-P: k = Ψ(τ̂), run π_k(s, τ̂) with τ̂ the normalised parameters.
//! MAPLE-R: run the stored prototypes on the task, v = normalised returns,
//! k = Ψ(v), run π_k(s, v). Single: the policy of the nearest training task
//! in normalised parameter space (the Neighbor baseline).

use super::reward_matrix::RewardMatrix;
use super::{Feature, MapleError};
use crate::env::EnvFactory;
use crate::maple::MetaPolicy;
use crate::policy::TrainedPolicy;
use crate::runner::{ActionMode, Candidate, EpisodeBatch, EpisodeJob};
use crate::runner::{Task, TaskSet};
use crate::seed;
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

/// What reuse knows of an unseen task, for [`MetaPolicy::assign`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TaskInfo<'a> {
    /// The task's parameters τ (un-normalised): MAPLE-P and NoGrouping-P
    /// (Ψ(τ̂), τ̂ also the feature), Single (the nearest training task). The
    /// methods of one policy accept and ignore them.
    Params(&'a [f64]),
    /// The task's reward vector v, the prototypes' normalised returns on it
    /// ([`MetaPolicy::reward_vectors`]): MAPLE-R and NoGrouping-R.
    RewardVector(&'a [f64]),
    /// Nothing: enough for the methods of one policy (LSTM, the untrained one).
    Nothing,
}

/// The [`TaskInfo`] a meta-policy picks its sub-policy from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Needs {
    /// [`TaskInfo::Params`].
    Params,
    /// [`TaskInfo::RewardVector`]: run the prototypes on the task first.
    RewardVector,
    /// Nothing ([`TaskInfo::Nothing`]; task parameters are accepted too).
    Nothing,
}

impl Needs {
    fn describe(self) -> &'static str {
        match self {
            Self::Params => "the task parameters",
            Self::RewardVector => "the reward vector (the prototypes' returns on the task)",
            Self::Nothing => "nothing",
        }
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

impl MetaPolicy {
    /// What [`MetaPolicy::assign`] needs to know of a task: the reward
    /// vector when the sub-policies take one, the task parameters when they
    /// take them or Ψ reads them (Neighbor), else nothing.
    pub fn needs(&self) -> Needs {
        match self.method.feature() {
            Feature::RewardVector => Needs::RewardVector,
            Feature::TaskParams => Needs::Params,
            Feature::None if self.classifier.reads_task_params() => Needs::Params,
            Feature::None => Needs::Nothing,
        }
    }

    /// The sub-policy that runs on a task, and the feature its input is
    /// joined with: k = Ψ(f), π_k(s, f) (MAPLE-P: f = τ̂, the parameters
    /// normalised by the distribution; MAPLE-R: f = v; Single: Ψ is the
    /// nearest training task in τ̂, f is empty; LSTM, untrained: policy 0).
    /// Fails when `info` is not what [`MetaPolicy::needs`] says.
    pub fn assign(&self, info: TaskInfo<'_>) -> Result<Assignment, MapleError> {
        let dim = self.distribution.dim();
        let (read, feature) = match (self.needs(), info) {
            (Needs::Params, TaskInfo::Params(tau)) | (Needs::Nothing, TaskInfo::Params(tau))
                if tau.len() != dim =>
            {
                return Err(MapleError::Reuse(format!(
                    "a task of {} has {dim} parameters, not {}",
                    self.env_id,
                    tau.len()
                )));
            }
            (Needs::Params, TaskInfo::Params(tau)) => {
                let normalised = self.distribution.normalize(tau);
                let feature = match self.method.feature() {
                    Feature::TaskParams => normalised.clone(),
                    _ => Vec::new(),
                };
                (normalised, feature)
            }
            (Needs::RewardVector, TaskInfo::RewardVector(v)) => {
                if v.len() != self.prototypes.len() {
                    return Err(MapleError::Reuse(format!(
                        "a reward vector of {} has {} values (one per prototype), not {}",
                        self.method.name(),
                        self.prototypes.len(),
                        v.len()
                    )));
                }
                (v.to_vec(), v.to_vec())
            }
            (Needs::Nothing, TaskInfo::Params(_) | TaskInfo::Nothing) => (Vec::new(), Vec::new()),
            (needs, given) => {
                let given = match given {
                    TaskInfo::Params(_) => Needs::Params,
                    TaskInfo::RewardVector(_) => Needs::RewardVector,
                    TaskInfo::Nothing => Needs::Nothing,
                };
                return Err(MapleError::Reuse(format!(
                    "{} picks its policy from {}, not from {}",
                    self.method.name(),
                    needs.describe(),
                    given.describe()
                )));
            }
        };
        let group = self.classifier.predict(&read)?;
        if group >= self.policies.len() {
            return Err(MapleError::Grouping(format!(
                "group {group} has no policy in the meta-policy file"
            )));
        }
        Ok(Assignment { group, feature })
    }

    /// The policy an assignment runs.
    pub fn policy(&self, a: &Assignment) -> &TrainedPolicy {
        &self.policies[a.group]
    }

    /// The reward vector v of each of `tasks`: the stored prototypes' mean
    /// returns over `eval_episodes` episodes each, seeded from `seed` under
    /// label `reuse-prototypes`, normalised. Also returns the env steps taken.
    pub fn reward_vectors(
        &self,
        factory: Arc<dyn EnvFactory>,
        tasks: &[Vec<f64>],
        seed: u64,
    ) -> Result<(Vec<Vec<f64>>, u64), MapleError> {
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
            &self.prototypes,
            self.eval_episodes,
            seed::derive(seed, "reuse-prototypes", 0),
        )?;
        Ok((m.reward_vectors(), m.env_steps))
    }

    /// [`MetaPolicy::assign`] for each of `tasks` on `factory`'s env (which
    /// must be the one trained on), with what it needs: the parameters, or
    /// the reward vectors ([`MetaPolicy::reward_vectors`] with `seed`). Also
    /// returns the env steps taken (the prototype episodes').
    pub fn assign_tasks(
        &self,
        factory: Arc<dyn EnvFactory>,
        tasks: &[Vec<f64>],
        seed: u64,
    ) -> Result<(Vec<Assignment>, u64), MapleError> {
        if factory.spec().id != self.env_id {
            return Err(MapleError::Config(format!(
                "the meta-policy was trained on {}, not {}",
                self.env_id,
                factory.spec().id
            )));
        }
        match self.needs() {
            Needs::RewardVector => {
                let (vectors, steps) = self.reward_vectors(factory, tasks, seed)?;
                let assigned = vectors
                    .iter()
                    .map(|v| self.assign(TaskInfo::RewardVector(v)))
                    .collect::<Result<_, _>>()?;
                Ok((assigned, steps))
            }
            Needs::Params | Needs::Nothing => {
                let assigned = tasks
                    .iter()
                    .map(|t| self.assign(TaskInfo::Params(t)))
                    .collect::<Result<_, _>>()?;
                Ok((assigned, 0))
            }
        }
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
    let (assigned, mut steps) = meta.assign_tasks(factory.clone(), tasks, seed)?;
    // One batch: task i runs its group's policy `episodes` times, seeds
    // `(("test-episode", i), "eval", e)`; results in order.
    let featured = TaskSet::new(
        factory,
        tasks
            .iter()
            .zip(&assigned)
            .map(|(t, a)| Task {
                params: t.clone(),
                feature: a.feature.clone(),
            })
            .collect(),
    );
    let batch = EpisodeBatch {
        candidates: meta
            .policies
            .iter()
            .enumerate()
            .map(|(g, p)| Candidate {
                policy: p.policy.clone(),
                params: p.params.clone(),
                normalizer: g,
            })
            .collect(),
        normalizers: meta.policies.iter().map(|p| p.normalizer.clone()).collect(),
        jobs: (0..tasks.len() * episodes)
            .map(|k| {
                let (i, e) = (k / episodes, k % episodes);
                EpisodeJob {
                    candidate: assigned[i].group as u32,
                    task: i as u32,
                    seed: seed::derive(
                        seed::derive(seed, "test-episode", i as u64),
                        "eval",
                        e as u64,
                    ),
                }
            })
            .collect(),
        actions: ActionMode::Deterministic,
        record: false,
        collect_stats: false,
    };
    let outs = featured.run(&batch)?;
    steps += outs.iter().map(|r| r.outcome.steps).sum::<u64>();
    let results = outs
        .chunks(episodes.max(1))
        .zip(&assigned)
        .enumerate()
        .map(|(i, (per, a))| ReuseResult {
            params: tasks[i].clone(),
            group: a.group,
            ret: per.iter().map(|r| r.outcome.ret).sum::<f64>() / episodes as f64,
        })
        .collect();
    Ok((results, steps))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::TaskParamSpec;
    use crate::maple::{GroupClassifier, Grouping, Method};
    use crate::policy::{ObsNormalizer, Policy, PolicyArch};
    use crate::task::TaskDistribution;

    /// A meta-policy of `method` on one task parameter in [0, 2], with
    /// `policies` sub-policies taking `feature_dim` feature values.
    fn meta(method: Method, policies: usize, feature_dim: usize) -> MetaPolicy {
        let policy = Policy::new(PolicyArch::Linear, 2, feature_dim, 1);
        let trained = TrainedPolicy {
            params: vec![0.0; policy.n_params()],
            normalizer: ObsNormalizer::new(2, false),
            policy,
            log_std: None,
        };
        MetaPolicy {
            method,
            env_id: "Toy-v0".into(),
            config: serde_json::Value::Null,
            distribution: TaskDistribution::from_params(vec![TaskParamSpec {
                name: "x".into(),
                low: 0.0,
                high: 2.0,
                default_value: 0.0,
            }])
            .unwrap(),
            train_tasks: vec![vec![0.0], vec![2.0]],
            grouping: method.uses_trails().then(|| Grouping::one(2)),
            classifier: GroupClassifier::One,
            policies: vec![trained; policies],
            prototypes: Vec::new(),
            eval_episodes: 1,
        }
    }

    #[test]
    fn assign_takes_what_the_method_reads_and_refuses_the_rest() {
        let p = meta(Method::NogroupingP, 1, 1);
        assert_eq!(p.needs(), Needs::Params);
        let a = p.assign(TaskInfo::Params(&[1.5])).unwrap();
        assert_eq!((a.group, a.feature), (0, vec![0.5]));
        let e = p.assign(TaskInfo::Nothing).unwrap_err().to_string();
        assert!(
            e.contains("from the task parameters, not from nothing"),
            "{e}"
        );
        let e = p
            .assign(TaskInfo::Params(&[1.0, 2.0]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("1 parameters, not 2"), "{e}");

        let mut single = meta(Method::Single, 2, 0);
        single.classifier = GroupClassifier::Neighbor(vec![vec![-1.0], vec![1.0]]);
        assert_eq!(single.needs(), Needs::Params);
        let a = single.assign(TaskInfo::Params(&[1.8])).unwrap();
        assert_eq!((a.group, a.feature.len()), (1, 0));

        let lstm = meta(Method::Lstm, 1, 0);
        assert_eq!(lstm.needs(), Needs::Nothing);
        assert_eq!(lstm.assign(TaskInfo::Nothing).unwrap().group, 0);
        assert_eq!(lstm.assign(TaskInfo::Params(&[1.0])).unwrap().group, 0);
        let e = lstm
            .assign(TaskInfo::RewardVector(&[1.0]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("lstm picks its policy from nothing"), "{e}");

        let r = meta(Method::NogroupingR, 1, 2);
        assert_eq!(r.needs(), Needs::RewardVector);
        let e = r.assign(TaskInfo::Params(&[1.0])).unwrap_err().to_string();
        assert!(e.contains("from the reward vector"), "{e}");
        let e = r
            .assign(TaskInfo::RewardVector(&[0.5, 0.5]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("0 values (one per prototype), not 2"), "{e}");
    }
}
