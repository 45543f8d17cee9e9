//! Q1's training curve from the searches' histories.

use super::run::CompletedSearch;
use std::collections::BTreeMap;

/// Mean training return per iteration over all m training tasks, weighting
/// each search in `parts` (label, number of its tasks) by its number of
/// tasks; a search that stopped early holds its last value. The env-step axis
/// counts every search of the run: those not in `parts` (prototypes) by
/// their totals.
pub fn training_curve(
    searches: &BTreeMap<String, CompletedSearch>,
    parts: &[(String, usize)],
    m: usize,
) -> (Vec<f64>, Vec<u64>) {
    if parts.is_empty() {
        return (Vec::new(), Vec::new());
    }
    let base_steps: u64 = searches
        .iter()
        .filter(|(l, _)| !parts.iter().any(|(p, _)| p == *l))
        .map(|(_, r)| r.counts.env_steps)
        .sum();
    let len = parts
        .iter()
        .map(|(l, _)| searches[l].history.len())
        .max()
        .unwrap_or(0);
    let mut curve = vec![0.0; len];
    let mut steps = vec![base_steps; len];
    for (label, n) in parts {
        let h = &searches[label].history;
        for t in 0..len {
            if let Some(rec) = h.get(t).or(h.last()) {
                curve[t] += -rec.best_cost * *n as f64 / m as f64;
                steps[t] += rec.env_steps;
            }
        }
    }
    (curve, steps)
}
