//! The executor: the one loop every optimizer runs in.
//!
//! It checks the budgets between iterations, gives the problem the remaining
//! evaluation budget so that a batch never exceeds it, times the run, and
//! hands one [`IterRecord`] per iteration to every observer.

use super::{Counts, IterReport, Optimizer, Problem, SearchError};
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// Limits on a run; `None` = no limit. At least one should be set.
///
/// The evaluation budget is exact (batches that would exceed it are refused).
/// Episode, env-step and wall-time budgets are checked between iterations, so
/// a run may pass them by at most one iteration's worth.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Budget {
    pub max_iterations: Option<u64>,
    pub max_evaluations: Option<u64>,
    pub max_episodes: Option<u64>,
    pub max_env_steps: Option<u64>,
    pub max_wall_time: Option<Duration>,
    /// Stop once the best cost is at or below this value.
    pub target_cost: Option<f64>,
}

impl Budget {
    /// A budget of `n` iterations.
    pub fn iterations(n: u64) -> Self {
        Self {
            max_iterations: Some(n),
            ..Self::default()
        }
    }
    /// A budget of `n` evaluations.
    pub fn evaluations(n: u64) -> Self {
        Self {
            max_evaluations: Some(n),
            ..Self::default()
        }
    }
}

/// Why a run stopped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    MaxIterations,
    MaxEvaluations,
    MaxEpisodes,
    MaxEnvSteps,
    MaxWallTime,
    TargetReached,
    /// The optimizer converged (its reason).
    Converged(String),
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::MaxIterations => write!(f, "iteration budget reached"),
            Self::MaxEvaluations => write!(f, "evaluation budget reached"),
            Self::MaxEpisodes => write!(f, "episode budget reached"),
            Self::MaxEnvSteps => write!(f, "env-step budget reached"),
            Self::MaxWallTime => write!(f, "wall-time budget reached"),
            Self::TargetReached => write!(f, "target cost reached"),
            Self::Converged(why) => write!(f, "converged: {why}"),
        }
    }
}

/// One line of the run log: everything known after an iteration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IterRecord {
    /// 1-based iteration number.
    pub iteration: u64,
    pub evaluations: u64,
    pub episodes: u64,
    pub env_steps: u64,
    pub best_cost: f64,
    pub mean_cost: f64,
    /// Seconds since the run started (excluding time before a resume).
    pub wall_time: f64,
    pub metrics: Vec<(String, f64)>,
}

/// Receives every iteration record (progress bars, JSON-lines logs, checkpoints).
///
/// Observers see the optimizer and the problem after the iteration, so a
/// checkpointing observer can save both states at an iteration boundary.
pub trait Observer {
    fn observe(&mut self, record: &IterRecord, optimizer: &dyn Optimizer, problem: &dyn Problem);
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    pub best_params: Vec<f64>,
    pub best_cost: f64,
    pub stop_reason: StopReason,
    pub iterations: u64,
    pub counts: Counts,
    pub wall_time: f64,
    pub history: Vec<IterRecord>,
}

/// Owns the loop: budgets, termination and observers.
pub struct Executor<'o> {
    budget: Budget,
    observers: Vec<&'o mut dyn Observer>,
    start_iteration: u64,
    elapsed_offset: f64,
}

impl<'o> Executor<'o> {
    /// An executor with the given budget and no observers.
    pub fn new(budget: Budget) -> Self {
        Self {
            budget,
            observers: Vec::new(),
            start_iteration: 0,
            elapsed_offset: 0.0,
        }
    }

    /// Add an observer (called after every iteration, in the order added).
    pub fn observe(mut self, observer: &'o mut dyn Observer) -> Self {
        self.observers.push(observer);
        self
    }

    /// Continue a resumed run: the first iteration run is `done + 1`, and the
    /// iteration budget counts the `done` ones.
    /// `elapsed` is the wall time (s) the interrupted run had used; it is added
    /// to every record's `wall_time`.
    pub fn resume_after(mut self, done: u64, elapsed: f64) -> Self {
        self.start_iteration = done;
        self.elapsed_offset = elapsed;
        self
    }

    fn exhausted(&self, iteration: u64, counts: Counts, elapsed: Duration) -> Option<StopReason> {
        let b = &self.budget;
        if b.max_iterations.is_some_and(|m| iteration >= m) {
            return Some(StopReason::MaxIterations);
        }
        if b.max_evaluations.is_some_and(|m| counts.evaluations >= m) {
            return Some(StopReason::MaxEvaluations);
        }
        if b.max_episodes.is_some_and(|m| counts.episodes >= m) {
            return Some(StopReason::MaxEpisodes);
        }
        if b.max_env_steps.is_some_and(|m| counts.env_steps >= m) {
            return Some(StopReason::MaxEnvSteps);
        }
        if b.max_wall_time
            .is_some_and(|m| elapsed.as_secs_f64() + self.elapsed_offset >= m.as_secs_f64())
        {
            return Some(StopReason::MaxWallTime);
        }
        None
    }

    /// Run `optimizer` on `problem` until a budget or a stop criterion is met.
    pub fn run(
        mut self,
        optimizer: &mut dyn Optimizer,
        problem: &mut dyn Problem,
    ) -> Result<RunResult, SearchError> {
        let start = Instant::now();
        let mut iteration = self.start_iteration;
        let mut history = Vec::new();
        let stop_reason = loop {
            let counts = problem.counts();
            if let Some(reason) = self.exhausted(iteration, counts, start.elapsed()) {
                break reason;
            }
            problem.set_evaluation_limit(
                self.budget
                    .max_evaluations
                    .map(|m| m.saturating_sub(counts.evaluations)),
            );
            let report: IterReport = match optimizer.next_iter(problem) {
                Ok(r) => r,
                // The next batch would pass the evaluation budget: stop cleanly.
                Err(SearchError::BudgetExhausted) => break StopReason::MaxEvaluations,
                Err(e) => return Err(e),
            };
            problem.end_iteration();
            iteration += 1;
            let counts = problem.counts();
            let record = IterRecord {
                iteration,
                evaluations: counts.evaluations,
                episodes: counts.episodes,
                env_steps: counts.env_steps,
                best_cost: report.best_cost,
                mean_cost: report.mean_cost,
                wall_time: self.elapsed_offset + start.elapsed().as_secs_f64(),
                metrics: report.metrics,
            };
            for o in self.observers.iter_mut() {
                o.observe(&record, optimizer, problem);
            }
            history.push(record);
            if let Some(why) = report.converged {
                break StopReason::Converged(why);
            }
            if self
                .budget
                .target_cost
                .is_some_and(|t| report.best_cost <= t)
            {
                break StopReason::TargetReached;
            }
        };
        let (best_params, best_cost) = optimizer
            .best()
            .map(|(p, c)| (p.to_vec(), c))
            .unwrap_or_else(|| (Vec::new(), f64::INFINITY));
        Ok(RunResult {
            best_params,
            best_cost,
            stop_reason,
            iterations: iteration,
            counts: problem.counts(),
            wall_time: self.elapsed_offset + start.elapsed().as_secs_f64(),
            history,
        })
    }
}
