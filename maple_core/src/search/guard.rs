//! The one wrapper between an optimizer and a problem.
//!
//! The executor hands every optimizer a [`Guard`] instead of the problem
//! itself. The guard is where the contracts of [`Objective::evaluate`] are
//! enforced for every backend and every problem at once:
//! - the evaluation budget: a batch that would pass it is refused with
//!   [`SearchError::BudgetExhausted`] before anything is evaluated;
//! - candidates have the objective's dimension and are finite;
//! - one finite cost comes back per candidate ([`SearchError::NonFinite`] otherwise);
//! - evaluations are counted, and the time inside the objective is measured
//!   (what `maple bench optimizers` subtracts to time the optimizer alone).

use super::{Counts, Objective, Problem, SearchError, TrajectorySource};
use std::time::{Duration, Instant};

/// A problem as an optimizer sees it inside the executor.
pub struct Guard<'p> {
    inner: &'p mut dyn Problem,
    evaluations: u64,
    limit: Option<u64>,
    in_objective: Duration,
}

impl<'p> Guard<'p> {
    /// Wrap `inner`; `evaluations` were already made (a resumed search).
    pub(crate) fn new(inner: &'p mut dyn Problem, evaluations: u64) -> Self {
        Self {
            inner,
            evaluations,
            limit: None,
            in_objective: Duration::ZERO,
        }
    }

    /// At most `remaining` more evaluations (`None` = unlimited).
    pub(crate) fn limit_to(&mut self, remaining: Option<u64>) {
        self.limit = remaining;
    }

    /// The wrapped problem.
    pub(crate) fn inner(&self) -> &dyn Problem {
        self.inner
    }

    pub(crate) fn end_iteration(&mut self) {
        self.inner.end_iteration();
    }

    /// Time spent inside the wrapped objective.
    pub(crate) fn objective_time(&self) -> Duration {
        self.in_objective
    }

    fn objective_mut(&mut self) -> Result<&mut dyn Objective, SearchError> {
        self.inner
            .objective()
            .ok_or_else(|| SearchError::Other("the problem has no objective".into()))
    }
}

impl Objective for Guard<'_> {
    // The guard is only offered as an objective when the problem has one
    // (see `Problem::objective` below), so these delegations find it.
    fn dim(&self) -> usize {
        // `Problem::objective` needs `&mut`; the read-only methods go through
        // `objective_ref`.
        self.inner.objective_ref().map_or(0, |o| o.dim())
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.inner
            .objective_ref()
            .map_or((Vec::new(), Vec::new()), |o| o.bounds())
    }
    fn initial_point(&self) -> Vec<f64> {
        self.inner
            .objective_ref()
            .map_or(Vec::new(), |o| o.initial_point())
    }
    fn initial_step(&self) -> f64 {
        self.inner.objective_ref().map_or(1.0, |o| o.initial_step())
    }
    fn evaluate(&mut self, candidates: &[Vec<f64>]) -> Result<Vec<f64>, SearchError> {
        let n = candidates.len() as u64;
        if self.limit.is_some_and(|l| n > l) {
            return Err(SearchError::BudgetExhausted);
        }
        let dim = self.dim();
        for (i, c) in candidates.iter().enumerate() {
            if c.len() != dim {
                return Err(SearchError::Other(format!(
                    "candidate {i} has {} values, the objective's dimension is {dim}",
                    c.len()
                )));
            }
            if let Some(v) = c.iter().find(|v| !v.is_finite()) {
                return Err(SearchError::Other(format!(
                    "candidate {i} has a non-finite value ({v})"
                )));
            }
        }
        let t = Instant::now();
        let costs = self.objective_mut()?.evaluate(candidates);
        self.in_objective += t.elapsed();
        let costs = costs?;
        if costs.len() != candidates.len() {
            return Err(SearchError::Other(format!(
                "objective returned {} costs for {} candidates",
                costs.len(),
                candidates.len()
            )));
        }
        if let Some((i, &v)) = costs.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(SearchError::NonFinite(v, i));
        }
        self.evaluations += n;
        if let Some(l) = self.limit.as_mut() {
            *l -= n;
        }
        Ok(costs)
    }
}

impl Problem for Guard<'_> {
    fn objective(&mut self) -> Option<&mut dyn Objective> {
        if self.inner.objective().is_some() {
            Some(self)
        } else {
            None
        }
    }
    fn objective_ref(&self) -> Option<&dyn Objective> {
        self.inner.objective_ref()
    }
    fn trajectories(&mut self) -> Option<&mut dyn TrajectorySource> {
        self.inner.trajectories()
    }
    fn counts(&self) -> Counts {
        Counts {
            evaluations: self.evaluations,
            ..self.inner.counts()
        }
    }
    fn end_iteration(&mut self) {
        self.inner.end_iteration();
    }
    fn score(&mut self, params: &[f64], iteration: u64) -> Result<Option<f64>, SearchError> {
        let cost = self.inner.score(params, iteration)?;
        if let Some(c) = cost
            && !c.is_finite()
        {
            return Err(SearchError::NonFinite(c, 0));
        }
        Ok(cost)
    }
    fn save_state(&self) -> Option<serde_json::Value> {
        self.inner.save_state()
    }
}
