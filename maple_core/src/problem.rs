//! Policy search over a set of tasks as a [`Problem`]: the bridge between
//! optimizers and rollouts.
//!
//! It offers both capabilities: a black-box objective (cost = −mean return of
//! the deterministic policy over the tasks, for CMA-ES and RACOS) and a
//! trajectory source (Gaussian episodes over the tasks, for TRPO). It counts
//! every evaluation, episode and env step, and owns the observation
//! normaliser, folding each iteration's statistics in at `end_iteration`.
//!
//! Seeds: the `k`-th call to `evaluate` uses episode seeds derived from
//! `(seed, "evaluate", k)` and the same seeds for every candidate of the batch
//! (common random numbers), so candidates are compared on equal terms.
//!
//! Trajectory batches (TRPO): rounds of `m · ⌈n_envs / m⌉` whole Gaussian
//! episodes (every task alike) run in parallel until the batch holds at least
//! the asked number of steps, episode seeds derived from
//! `(seed, "sample", k)` then `("episode", index)`. With `n_envs` parallel
//! slots a single-task batch no longer runs its episodes one after another.

use crate::policy::{ObsNormalizer, Policy, RunningStats};
use crate::rollout::{Actions, Batch, Episode, EpisodeOutcome, EpisodeSpec, TaskSet, run_episode};
use crate::search::{Counts, Objective, Problem, SearchError, TrajectorySource};
use crate::seed;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Settings of a policy-search problem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PolicyProblemConfig {
    /// Episodes per task per candidate evaluation (default 1).
    pub episodes_per_task: usize,
    /// Half-width of the search box for methods that need one (RACOS): [-b, b]^n (default 1).
    pub param_bound: f64,
    /// Running observation normalisation, ARS-style (default on).
    pub normalize_obs: bool,
    /// Gaussian episodes run side by side in each round of a trajectory batch
    /// (TRPO), as sb3's `n_envs`: each round runs ⌈n_envs / m⌉ episodes of
    /// every one of the m tasks, in parallel. Default 2, rl-zoo's `n_envs`
    /// for TRPO on MuJoCo (sb3's own default is 1). At most
    /// [`MAX_PARALLEL_EPISODES`]. The batch depends on this setting and the
    /// seed, never on the thread count.
    pub n_envs: usize,
}

/// Upper limit of [`PolicyProblemConfig::n_envs`] (every episode of a round is held in memory).
pub const MAX_PARALLEL_EPISODES: usize = 1024;

impl Default for PolicyProblemConfig {
    fn default() -> Self {
        Self {
            episodes_per_task: 1,
            param_bound: 1.0,
            normalize_obs: true,
            n_envs: 2,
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
    limit: Option<u64>,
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
            limit: None,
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
        if let Some(l) = self.limit {
            if candidates.len() as u64 > l {
                return Err(SearchError::BudgetExhausted);
            }
            self.limit = Some(l - candidates.len() as u64);
        }
        for c in candidates {
            self.policy
                .check_params(c)
                .map_err(|e| SearchError::Other(e.to_string()))?;
        }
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
        self.state.counts.evaluations += candidates.len() as u64;
        let costs: Vec<f64> = outs
            .chunks(per_candidate)
            .map(|c| -c.iter().map(|o| o.ret).sum::<f64>() / per_candidate as f64)
            .collect();
        if let Some((i, v)) = costs.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(SearchError::NonFinite(*v, i));
        }
        Ok(costs)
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
        let n_envs = self.config.n_envs;
        if !(1..=MAX_PARALLEL_EPISODES).contains(&n_envs) {
            return Err(SearchError::Other(format!(
                "problem.n_envs must be between 1 and {MAX_PARALLEL_EPISODES}, got {n_envs}"
            )));
        }
        let call_seed = self.next_call_seed("sample");
        let m = self.tasks.len();
        // r episodes of every task per round: m·r ≥ n_envs run side by side.
        let r = n_envs.div_ceil(m.max(1));
        let per_round = m * r;
        let mut batch = Batch {
            input_dim: self.policy.input_dim(),
            act_dim: self.policy.act_dim,
            episodes: Vec::new(),
        };
        let mut round = 0u64;
        // Rounds of m·r episodes in parallel until enough steps. Episode k of
        // round t is task ⌊k / r⌋ with seed index t·m·r + k (for r = 1 the rule
        // of one episode per task per round).
        while batch.steps() < min_steps.max(1) {
            let outs = self.run_many(
                per_round,
                |k| {
                    (
                        k / r,
                        params,
                        seed::derive(call_seed, "episode", round * per_round as u64 + k as u64),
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
    fn set_evaluation_limit(&mut self, remaining: Option<u64>) {
        self.limit = remaining;
    }
    fn save_state(&self) -> Option<serde_json::Value> {
        serde_json::to_value(&self.state).ok()
    }
}
