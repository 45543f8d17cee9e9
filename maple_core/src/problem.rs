//! Policy search over a set of tasks as a [`Problem`]: the bridge between
//! optimizers and rollouts.
//!
//! It offers both capabilities: a black-box objective (cost = −mean return of
//! the deterministic policy over the tasks, for CMA-ES and RACOS) and a
//! trajectory source (Gaussian episodes over the tasks, for TRPO). It counts
//! every episode and env step (the executor counts evaluations), and owns the observation
//! normaliser, folding each iteration's statistics in at `end_iteration`.
//!
//! Seeds: the `k`-th call to `evaluate` uses episode seeds derived from
//! `(seed, "evaluate", k)` and the same seeds for every candidate of the batch
//! (common random numbers), so candidates are compared on equal terms.

use crate::policy::{ObsNormalizer, Policy, RunningStats};
use crate::rollout::{Actions, Batch, Episode, EpisodeOutcome, EpisodeSpec, TaskSet, run_episode};
use crate::search::{Counts, Objective, Problem, SearchError, TrajectorySource};
use crate::seed;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Settings of a policy-search problem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyProblemConfig {
    /// Episodes per task per candidate evaluation (default 1).
    pub episodes_per_task: usize,
    /// Half-width of the search box for methods that need one (RACOS): [-b, b]^n (default 1).
    pub param_bound: f64,
    /// Running observation normalisation, ARS-style (default on).
    pub normalize_obs: bool,
}

impl Default for PolicyProblemConfig {
    fn default() -> Self {
        Self {
            episodes_per_task: 1,
            param_bound: 1.0,
            normalize_obs: true,
        }
    }
}

/// The part of a problem that a checkpoint must carry to resume exactly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProblemState {
    pub counts: Counts,
    pub normalizer: ObsNormalizer,
    pub pending: RunningStats,
    pub calls: u64,
}

/// Policy search on a set of tasks.
pub struct PolicyProblem {
    tasks: Arc<TaskSet>,
    policy: Policy,
    config: PolicyProblemConfig,
    initial: Vec<f64>,
    seed: u64,
    state: ProblemState,
}

impl PolicyProblem {
    /// A problem over every task of `tasks`; `initial` are the starting parameters.
    pub fn new(
        tasks: Arc<TaskSet>,
        policy: Policy,
        initial: Vec<f64>,
        config: PolicyProblemConfig,
        seed: u64,
    ) -> Self {
        let normalizer = ObsNormalizer::new(policy.obs_dim, config.normalize_obs);
        Self {
            state: ProblemState {
                counts: Counts::default(),
                normalizer,
                pending: RunningStats::new(policy.obs_dim),
                calls: 0,
            },
            tasks,
            policy,
            config,
            initial,
            seed,
        }
    }

    /// Start from an existing normaliser (fine-tuning, warm starts).
    pub fn with_normalizer(mut self, normalizer: ObsNormalizer) -> Self {
        self.state.pending = RunningStats::new(normalizer.stats.mean.len());
        self.state.normalizer = normalizer;
        self
    }

    /// The policy being optimised.
    pub fn policy_ref(&self) -> &Policy {
        &self.policy
    }

    /// The current (frozen) normaliser.
    pub fn normalizer(&self) -> &ObsNormalizer {
        &self.state.normalizer
    }

    /// The tasks.
    pub fn tasks(&self) -> &Arc<TaskSet> {
        &self.tasks
    }

    /// State for a checkpoint.
    pub fn state(&self) -> &ProblemState {
        &self.state
    }

    /// Restore a checkpointed state.
    pub fn restore(&mut self, state: ProblemState) {
        self.state = state;
    }

    fn next_call_seed(&mut self, label: &str) -> u64 {
        let s = seed::derive(self.seed, label, self.state.calls);
        self.state.calls += 1;
        s
    }

    fn account(&mut self, outs: &[EpisodeOutcome]) {
        for o in outs {
            self.state.counts.episodes += 1;
            self.state.counts.env_steps += o.steps;
            if let Some(s) = &o.stats {
                self.state.pending.merge(s);
            }
        }
    }

    fn run_many<'p>(
        &self,
        n: usize,
        per: impl Fn(usize) -> (usize, &'p [f64], u64) + Sync,
        actions: Actions<'_>,
        record: bool,
        collect_stats: bool,
    ) -> Result<Vec<(EpisodeOutcome, Option<Episode>)>, SearchError> {
        let tasks = &self.tasks;
        let policy = &self.policy;
        let normalizer = &self.state.normalizer;
        let outs = (0..n)
            .into_par_iter()
            .map(|k| {
                let (j, params, s) = per(k);
                tasks.with_env(j, |env| {
                    let mut ep = record.then(|| Episode {
                        task: j,
                        ..Episode::default()
                    });
                    let out = run_episode(
                        env,
                        EpisodeSpec {
                            policy,
                            params,
                            normalizer,
                            feature: &tasks.tasks()[j].feature,
                            seed: s,
                            actions,
                            collect_stats,
                        },
                        ep.as_mut(),
                    )?;
                    Ok((out, ep))
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(outs)
    }
}

impl Objective for PolicyProblem {
    fn dim(&self) -> usize {
        self.policy.n_params()
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let b = self.config.param_bound;
        (vec![-b; self.dim()], vec![b; self.dim()])
    }
    fn initial_point(&self) -> Vec<f64> {
        self.initial.clone()
    }
    fn initial_step(&self) -> f64 {
        0.3 * self.config.param_bound
    }
    fn evaluate(&mut self, candidates: &[Vec<f64>]) -> Result<Vec<f64>, SearchError> {
        // Lengths, budget and finiteness are the executor's guard's to check.
        let call_seed = self.next_call_seed("evaluate");
        let (m, e) = (self.tasks.len(), self.config.episodes_per_task);
        let per_candidate = m * e;
        let outs = self.run_many(
            candidates.len() * per_candidate,
            |k| {
                let (c, r) = (k / per_candidate, k % per_candidate);
                (
                    r / e,
                    candidates[c].as_slice(),
                    seed::derive(call_seed, "episode", r as u64),
                )
            },
            Actions::Deterministic,
            false,
            self.config.normalize_obs,
        )?;
        let outs: Vec<EpisodeOutcome> = outs.into_iter().map(|(o, _)| o).collect();
        self.account(&outs);
        Ok(outs
            .chunks(per_candidate)
            .map(|c| -c.iter().map(|o| o.ret).sum::<f64>() / per_candidate as f64)
            .collect())
    }
}

impl TrajectorySource for PolicyProblem {
    fn policy(&self) -> &Policy {
        &self.policy
    }

    fn sample(
        &mut self,
        params: &[f64],
        log_std: &[f64],
        min_steps: usize,
    ) -> Result<Batch, SearchError> {
        self.policy
            .check_params(params)
            .map_err(|e| SearchError::Other(e.to_string()))?;
        let call_seed = self.next_call_seed("sample");
        let m = self.tasks.len();
        let mut batch = Batch {
            input_dim: self.policy.input_dim(),
            act_dim: self.policy.act_dim,
            episodes: Vec::new(),
        };
        let mut round = 0u64;
        // One episode per task per round, in parallel, until enough steps.
        while batch.steps() < min_steps.max(1) {
            let outs = self.run_many(
                m,
                |j| {
                    (
                        j,
                        params,
                        seed::derive(call_seed, "episode", round * m as u64 + j as u64),
                    )
                },
                Actions::Gaussian { log_std },
                true,
                self.config.normalize_obs,
            )?;
            let (outs, eps): (Vec<_>, Vec<_>) = outs.into_iter().unzip();
            self.account(&outs);
            batch.episodes.extend(eps.into_iter().flatten());
            round += 1;
        }
        Ok(batch)
    }

    fn evaluate_mean_return(&mut self, params: &[f64]) -> Result<f64, SearchError> {
        let call_seed = self.next_call_seed("report");
        let m = self.tasks.len();
        let outs = self.run_many(
            m,
            |j| (j, params, seed::derive(call_seed, "episode", j as u64)),
            Actions::Deterministic,
            false,
            false,
        )?;
        let outs: Vec<EpisodeOutcome> = outs.into_iter().map(|(o, _)| o).collect();
        self.account(&outs);
        Ok(outs.iter().map(|o| o.ret).sum::<f64>() / m.max(1) as f64)
    }
}

impl Problem for PolicyProblem {
    fn objective(&mut self) -> Option<&mut dyn Objective> {
        Some(self)
    }
    fn objective_ref(&self) -> Option<&dyn Objective> {
        Some(self)
    }
    fn trajectories(&mut self) -> Option<&mut dyn TrajectorySource> {
        Some(self)
    }
    fn counts(&self) -> Counts {
        self.state.counts
    }
    fn end_iteration(&mut self) {
        let pending = std::mem::replace(
            &mut self.state.pending,
            RunningStats::new(self.policy.obs_dim),
        );
        self.state.normalizer.update(&pending);
    }
    fn save_state(&self) -> Option<serde_json::Value> {
        serde_json::to_value(&self.state).ok()
    }
}
