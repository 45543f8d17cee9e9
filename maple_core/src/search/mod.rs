//! Policy search behind one trait, in the shape of argmin's core.
//!
//! - A [`Problem`] offers capabilities: a black-box [`Objective`] (for CMA-ES,
//!   RACOS) and/or a [`TrajectorySource`] (for TRPO).
//! - An [`Optimizer`] implements one iteration, [`Optimizer::next_iter`]; it never
//!   writes its own loop.
//! - The [`Executor`] owns the life cycle ([`Optimizer::init`] once, then
//!   iterations), budgets, termination, observers and checkpoints; its
//!   [`guard`] validates, counts and times every evaluation.
//!
//! Convention: objectives are **minimised** (argmin/ZOOpt style). RL problems
//! report the cost `-mean return`.

mod executor;
pub mod functions;
pub mod guard;

pub use executor::{
    Budget, Checkpointer, Executor, IterRecord, Observer, SearchResult, SearchState, StopReason,
};

use crate::episode::Batch;
use crate::policy::Policy;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why a search failed or stopped early.
#[derive(Debug, Error)]
pub enum SearchError {
    /// The problem lacks the capability this optimizer needs.
    #[error("optimizer `{optimizer}` needs {needs}, which this problem does not offer")]
    MissingCapability {
        optimizer: &'static str,
        needs: &'static str,
    },
    /// The evaluation budget would be exceeded by the requested batch; nothing was evaluated.
    #[error("evaluation budget exhausted")]
    BudgetExhausted,
    /// An env failed during a rollout.
    #[error("rollout failed: {0}")]
    Env(#[from] crate::env::EnvError),
    /// An objective returned a non-finite value.
    #[error("objective returned a non-finite value ({0}) for candidate {1}")]
    NonFinite(f64, usize),
    /// Invalid optimizer settings (validated once, at construction).
    #[error("invalid setting for {optimizer}: {message}")]
    Config {
        optimizer: &'static str,
        message: String,
    },
    /// The optimizer cannot save or restore its state.
    #[error("optimizer state: {0}")]
    State(String),
    /// An observer or the checkpointer failed (e.g. the log cannot be written).
    #[error("{0}")]
    Observer(String),
    /// Anything else an optimizer reports.
    #[error("{0}")]
    Other(String),
}

/// Evaluation counters. Episodes and env steps are counted by the problem
/// (which runs them), evaluations by the executor's guard: one place each, so
/// comparisons are fair by construction.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counts {
    /// Objective evaluations (candidates scored).
    pub evaluations: u64,
    /// Complete episodes run.
    pub episodes: u64,
    /// Env steps taken.
    pub env_steps: u64,
}

/// A black-box objective: a batch of candidates in, one cost each out (lower is better).
///
/// Implementations evaluate the batch in parallel and must return the same
/// costs for the same batch whatever the thread count. They need not check
/// budgets, lengths or finiteness: the executor's [`guard::Guard`] does.
pub trait Objective {
    /// Dimension of a candidate.
    fn dim(&self) -> usize;
    /// The search box, for methods that need one (RACOS). Same length as `dim`.
    fn bounds(&self) -> (Vec<f64>, Vec<f64>);
    /// Where a local method starts (CMA-ES mean, TRPO initial weights).
    fn initial_point(&self) -> Vec<f64>;
    /// A step-size hint for CMA-ES (initial σ in parameter units).
    fn initial_step(&self) -> f64 {
        let (lo, hi) = self.bounds();
        0.3 * lo.iter().zip(&hi).map(|(l, h)| h - l).sum::<f64>() / lo.len().max(1) as f64
    }
    /// Costs of every candidate, in order.
    fn evaluate(&mut self, candidates: &[Vec<f64>]) -> Result<Vec<f64>, SearchError>;
}

/// Sampled trajectories for gradient methods (TRPO).
pub trait TrajectorySource {
    /// The policy whose flat parameters are optimised (the Gaussian mean network).
    fn policy(&self) -> &Policy;
    /// Run whole episodes with Gaussian actions `mean(params) + exp(log_std) ⊙ ε`
    /// over every task of the problem until at least `min_steps` steps were taken.
    /// Inputs in the batch are already normalised (and joined with task features).
    fn sample(
        &mut self,
        params: &[f64],
        log_std: &[f64],
        min_steps: usize,
    ) -> Result<Batch, SearchError>;
    /// Mean undiscounted return of the deterministic policy over the problem's tasks
    /// (for reporting; counts its episodes like any rollout).
    fn evaluate_mean_return(&mut self, params: &[f64]) -> Result<f64, SearchError>;
}

/// A problem: what an optimizer may use. Capabilities default to absent.
pub trait Problem {
    /// The black-box capability.
    fn objective(&mut self) -> Option<&mut dyn Objective> {
        None
    }
    /// The black-box capability, read-only (dimension, bounds, start point).
    /// Must be `Some` exactly when [`Problem::objective`] is.
    fn objective_ref(&self) -> Option<&dyn Objective> {
        None
    }
    /// The trajectory capability.
    fn trajectories(&mut self) -> Option<&mut dyn TrajectorySource> {
        None
    }
    /// Counters so far: episodes and env steps (evaluations are counted by
    /// the executor; a problem may leave them 0).
    fn counts(&self) -> Counts;
    /// Called by the executor after every iteration (e.g. to fold the iteration's
    /// observation statistics into the normaliser, ARS-style).
    fn end_iteration(&mut self) {}
    /// The cost of `params` as it would be deployed now, on fresh evaluation
    /// seeds for `iteration` (none of the search's own), counted like any
    /// rollout but teaching the problem nothing (no normaliser statistics).
    /// The executor calls it after every iteration with the optimizer's
    /// [`Optimizer::current`], so curves of different optimizers measure the
    /// same thing. `None`: the problem has no such score (test functions).
    fn score(&mut self, _params: &[f64], _iteration: u64) -> Result<Option<f64>, SearchError> {
        Ok(None)
    }
    /// The problem's own state for a checkpoint (counters, normaliser, seeds
    /// used); `None` when it has nothing to save.
    fn save_state(&self) -> Option<serde_json::Value> {
        None
    }
}

/// What one iteration reports to the executor.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct IterReport {
    /// Cost of the best solution found so far.
    pub best_cost: f64,
    /// Mean cost of the candidates (or episodes) of this iteration.
    pub mean_cost: f64,
    /// Namespaced metrics, e.g. `("losses/kl", 0.008)`.
    pub metrics: Vec<(String, f64)>,
    /// The optimizer has converged and asks the executor to stop.
    pub converged: Option<String>,
}

/// One policy-search method. Object-safe: the CLI holds a `Box<dyn Optimizer>` chosen by name.
pub trait Optimizer: Send {
    /// The name used on the command line (`cmaes`, `racos`, `trpo`).
    fn name(&self) -> &'static str;
    /// Set up from the problem (dimension, bounds, start point, networks),
    /// evaluating nothing. The executor calls it once, before the first
    /// iteration of a fresh search, and never on resume (where
    /// [`Optimizer::load_state`] has restored the state instead).
    fn init(&mut self, problem: &mut dyn Problem) -> Result<(), SearchError>;
    /// One iteration: draw/evaluate through the problem, update the internal state.
    fn next_iter(&mut self, problem: &mut dyn Problem) -> Result<IterReport, SearchError>;
    /// Work of the iteration `next_iter` just ran that cannot change
    /// [`Optimizer::current`] (TRPO's value fit). The executor runs it on the
    /// thread pool while it scores `current()`, because that scoring is often one
    /// serial episode that would leave the other cores idle; it calls it after
    /// every `next_iter` and before any [`Optimizer::save_state`]. Returns metrics
    /// for the iteration's record. Default: nothing left to do.
    fn finish_iter(&mut self) -> Result<Vec<(String, f64)>, SearchError> {
        Ok(Vec::new())
    }
    /// The solution to deploy and its cost: the best candidate evaluated so far
    /// for derivative-free methods (CMA-ES, RACOS); for TRPO, which evaluates
    /// no candidates, the current policy and the cost of its last batch.
    /// `None` before the first iteration.
    fn solution(&self) -> Option<(&[f64], f64)>;
    /// The solution as it stands now, for the learning curve: CMA-ES's
    /// distribution mean, RACOS's best so far, TRPO's policy mean.
    /// Defaults to [`Optimizer::solution`].
    fn current(&self) -> Option<&[f64]> {
        self.solution().map(|(p, _)| p)
    }
    /// log σ per action of the Gaussian exploration the current policy is
    /// sampled with (TRPO's state-independent σ), kept with the trained policy
    /// so that a warm start continues from it. `None` (default) for a method
    /// that explores in parameter space (CMA-ES, RACOS) or before `init`.
    fn exploration_log_std(&self) -> Option<&[f64]> {
        None
    }
    /// The full internal state (for checkpoints), including the RNG.
    fn save_state(&self) -> Result<serde_json::Value, SearchError>;
    /// Restore a state written by [`Optimizer::save_state`].
    fn load_state(&mut self, state: serde_json::Value) -> Result<(), SearchError>;
}
