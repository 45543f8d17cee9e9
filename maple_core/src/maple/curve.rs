//! Q1's training curve from the searches' histories.

use super::run::CompletedSearch;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Mean return over all m training tasks after each iteration.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainingCurve {
    /// The deterministic return of each search's current solution on fresh
    /// evaluation seeds ([`crate::search::IterRecord::current_cost`]): the
    /// figure that compares optimizers.
    pub current_return: Vec<f64>,
    /// The optimizers' own figure ([`crate::search::IterRecord::best_cost`]):
    /// the best candidate's training return (CMA-ES, RACOS, rising by
    /// construction) or the stochastic batch mean (TRPO).
    pub optimizer_return: Vec<f64>,
    /// Env steps of the whole run up to each point: every earlier search
    /// (prototypes), the reward matrix, and the curve's searches so far.
    pub env_steps: Vec<u64>,
}

/// The curve of the searches in `parts` (label, number of its tasks), each
/// weighted by its number of tasks; a search that stopped early holds its
/// last value. `extra_steps` are env steps taken outside any search before
/// the curve starts (the reward matrix).
pub fn training_curve(
    searches: &BTreeMap<String, CompletedSearch>,
    parts: &[(String, usize)],
    m: usize,
    extra_steps: u64,
) -> TrainingCurve {
    if parts.is_empty() {
        return TrainingCurve::default();
    }
    let base_steps: u64 = extra_steps
        + searches
            .iter()
            .filter(|(l, _)| !parts.iter().any(|(p, _)| p == *l))
            .map(|(_, r)| r.counts.env_steps)
            .sum::<u64>();
    let len = parts
        .iter()
        .map(|(l, _)| searches[l].history.len())
        .max()
        .unwrap_or(0);
    let mut curve = TrainingCurve {
        current_return: vec![0.0; len],
        optimizer_return: vec![0.0; len],
        env_steps: vec![base_steps; len],
    };
    for (label, n) in parts {
        let h = &searches[label].history;
        let w = *n as f64 / m as f64;
        for t in 0..len {
            if let Some(rec) = h.get(t).or(h.last()) {
                curve.current_return[t] += -rec.current_cost.unwrap_or(rec.best_cost) * w;
                curve.optimizer_return[t] += -rec.best_cost * w;
                curve.env_steps[t] += rec.env_steps;
            }
        }
    }
    curve
}
