//! Where the episodes of a batch run: the one seam between maple's batch call
//! sites and the machinery that runs episodes.
//!
//! Every batch maple runs (a candidate evaluation, a TRPO round, a scoring
//! call, the reward matrix, reuse on test tasks) is written down as an
//! [`EpisodeBatch`]: plain data (policies, parameters, normalisers, and one
//! [`EpisodeJob`] per episode: candidate, task, seed). A [`EpisodeRunner`]
//! runs the jobs of a batch on a [`TaskSet`] and returns one [`EpisodeResult`]
//! per job, **in job order**. Each episode depends only on its job (the env is
//! fully reset by the seed), so any runner that keeps that order gives the same
//! bits: [`LocalRunner`] runs the jobs on the current rayon pool; the `maple`
//! binary's MPI runner (feature `mpi`, `docs/CLUSTER.md`) spreads contiguous
//! ranges of jobs over MPI ranks and concatenates their results.
//!
//! A task set picks its runner from its env factory ([`crate::env::EnvFactory::runner`]),
//! so code that builds task sets from a factory needs no change to run distributed.

use crate::env::{EnvError, EnvFactory};
use crate::policy::{ObsNormalizer, Policy};
use crate::rollout::{Actions, Episode, EpisodeOutcome, EpisodeSpec, TaskSet, run_episode};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// How the actions of a batch are chosen (the owned form of [`Actions`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ActionMode {
    /// The policy's mean action.
    Deterministic,
    /// `mean + exp(log_std) ⊙ ε`, ε from the episode seed (TRPO).
    Gaussian { log_std: Vec<f64> },
}

impl ActionMode {
    /// The borrowed form `run_episode` takes.
    pub fn as_actions(&self) -> Actions<'_> {
        match self {
            Self::Deterministic => Actions::Deterministic,
            Self::Gaussian { log_std } => Actions::Gaussian { log_std },
        }
    }
}

/// One policy of a batch: its network, parameters and (by index into
/// [`EpisodeBatch::normalizers`]) the normaliser it acts under.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    pub policy: Policy,
    pub params: Vec<f64>,
    pub normalizer: usize,
}

/// One episode: which candidate, on which task of the task set, with which seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct EpisodeJob {
    pub candidate: u32,
    pub task: u32,
    pub seed: u64,
}

/// A batch of episodes, as data (what a remote rank receives).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeBatch {
    pub candidates: Vec<Candidate>,
    /// Normalisers, shared by index (most batches have one).
    pub normalizers: Vec<ObsNormalizer>,
    pub jobs: Vec<EpisodeJob>,
    pub actions: ActionMode,
    /// Keep every step (inputs, actions, rewards) for gradient methods.
    pub record: bool,
    /// Gather raw-observation statistics for the normaliser.
    pub collect_stats: bool,
}

impl EpisodeBatch {
    /// Check that every index points somewhere, before any episode runs.
    pub fn check(&self, n_tasks: usize) -> Result<(), EnvError> {
        if let Some(c) = self
            .candidates
            .iter()
            .find(|c| c.normalizer >= self.normalizers.len())
        {
            return Err(EnvError::InvalidArgument(format!(
                "batch candidate refers to normaliser {} of {}",
                c.normalizer,
                self.normalizers.len()
            )));
        }
        if let Some(j) = self
            .jobs
            .iter()
            .find(|j| j.candidate as usize >= self.candidates.len() || j.task as usize >= n_tasks)
        {
            return Err(EnvError::InvalidArgument(format!(
                "batch job refers to candidate {} of {} / task {} of {n_tasks}",
                j.candidate,
                self.candidates.len(),
                j.task
            )));
        }
        Ok(())
    }

    /// The same batch restricted to jobs `range` (what one rank runs).
    pub fn slice(&self, range: std::ops::Range<usize>) -> EpisodeBatch {
        EpisodeBatch {
            candidates: self.candidates.clone(),
            normalizers: self.normalizers.clone(),
            jobs: self.jobs[range].to_vec(),
            actions: self.actions.clone(),
            record: self.record,
            collect_stats: self.collect_stats,
        }
    }
}

/// What one job returned: the outcome, and the recorded episode when the batch records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    pub outcome: EpisodeOutcome,
    pub episode: Option<Episode>,
}

/// Runs the jobs of a batch on a task set and returns their results in job order.
///
/// Contract: the result for job `k` is what [`run_job`] returns for it, so
/// every runner gives the same bits. Implementations may be called from any
/// thread, one batch at a time or concurrently.
pub trait EpisodeRunner: Send + Sync {
    /// A short name for logs (`local`, `mpi:3`).
    fn name(&self) -> String;
    /// Every job of `batch` on `tasks`, results in job order.
    fn run(&self, tasks: &TaskSet, batch: &EpisodeBatch) -> Result<Vec<EpisodeResult>, EnvError>;
}

/// Runs the jobs on the current rayon pool, collected in job order.
#[derive(Debug, Clone, Copy, Default)]
pub struct LocalRunner;

impl EpisodeRunner for LocalRunner {
    fn name(&self) -> String {
        "local".into()
    }
    fn run(&self, tasks: &TaskSet, batch: &EpisodeBatch) -> Result<Vec<EpisodeResult>, EnvError> {
        run_local(tasks, batch)
    }
}

/// Every job of `batch` on the current rayon pool, in job order.
pub fn run_local(tasks: &TaskSet, batch: &EpisodeBatch) -> Result<Vec<EpisodeResult>, EnvError> {
    use rayon::prelude::*;
    batch.check(tasks.len())?;
    batch
        .jobs
        .par_iter()
        .map(|job| run_job(tasks, batch, job))
        .collect()
}

/// One job of `batch` on an env of its task (pooled by the task set).
pub fn run_job(
    tasks: &TaskSet,
    batch: &EpisodeBatch,
    job: &EpisodeJob,
) -> Result<EpisodeResult, EnvError> {
    let j = job.task as usize;
    let c = &batch.candidates[job.candidate as usize];
    tasks.with_env(j, |env| {
        let mut ep = batch.record.then(|| Episode {
            task: j,
            ..Episode::default()
        });
        let outcome = run_episode(
            env,
            EpisodeSpec {
                policy: &c.policy,
                params: &c.params,
                normalizer: &batch.normalizers[c.normalizer],
                feature: &tasks.tasks()[j].feature,
                seed: job.seed,
                actions: batch.actions.as_actions(),
                collect_stats: batch.collect_stats,
            },
            ep.as_mut(),
        )?;
        Ok(EpisodeResult {
            outcome,
            episode: ep,
        })
    })
}

/// The runner for task sets of `factory`: its own, or [`LocalRunner`].
pub fn runner_for(factory: &Arc<dyn EnvFactory>) -> Arc<dyn EpisodeRunner> {
    factory.runner().unwrap_or_else(|| Arc::new(LocalRunner))
}
