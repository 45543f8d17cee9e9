//! What a finished search leaves (its policy, history, counts and the
//! snapshots it kept), and the observer that keeps the snapshots while it
//! runs ([`super::snapshots`] makes the Q2 meta-policies of them).

use crate::policy::{Policy, TrainedPolicy};
use crate::problem::ProblemState;
use crate::search::{Counts, IterRecord, Observer, Optimizer, Problem, SearchError};
use serde::{Deserialize, Serialize};
use std::cell::RefCell;

/// A finished search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompletedSearch {
    pub policy: TrainedPolicy,
    pub history: Vec<IterRecord>,
    pub counts: Counts,
    pub stop_reason: String,
    pub wall_time: f64,
    /// Its solution at iteration 0 and every `snapshot_every` iterations
    /// (empty when snapshots are off, and then absent from the checkpoint).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub snapshots: Vec<PolicySnapshot>,
}

/// One search's policy as it stood after `iteration` iterations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicySnapshot {
    pub iteration: u64,
    pub policy: TrainedPolicy,
}

/// An observer keeping the search's solution after every `every`-th iteration.
pub(crate) struct SnapshotKeeper<'k> {
    pub every: u64,
    pub policy: Policy,
    pub kept: &'k RefCell<Vec<PolicySnapshot>>,
}

impl Observer for SnapshotKeeper<'_> {
    fn observe(
        &mut self,
        record: &IterRecord,
        optimizer: &dyn Optimizer,
        problem: &dyn Problem,
    ) -> Result<(), SearchError> {
        if self.every == 0 || !record.iteration.is_multiple_of(self.every) {
            return Ok(());
        }
        let fail = |what: &str| SearchError::Observer(format!("snapshot: {what}"));
        let params = optimizer
            .solution()
            .map(|(p, _)| p.to_vec())
            .ok_or_else(|| fail("the optimizer has no solution after an iteration"))?;
        // The problem is seen as `dyn Problem`: its checkpoint state says
        // which normaliser the solution was scored under.
        let state: ProblemState = problem
            .save_state()
            .and_then(|v| serde_json::from_value(v).ok())
            .ok_or_else(|| fail("the problem state cannot be read"))?;
        let normalizer = state.deployed_normalizer(&params).clone();
        self.kept.borrow_mut().push(PolicySnapshot {
            iteration: record.iteration,
            policy: TrainedPolicy {
                policy: self.policy.clone(),
                params,
                normalizer,
                log_std: optimizer.exploration_log_std().map(<[f64]>::to_vec),
            },
        });
        Ok(())
    }
}
