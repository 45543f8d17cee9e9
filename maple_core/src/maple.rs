//! MAPLE-P / MAPLE-R training and reuse, and the baselines (MAPLE.md steps 1-8).
//!
//! Every policy search in the pipeline (prototypes, group policies, Single,
//! LSTM) is one *run*: a [`PolicyProblem`] driven by an optimizer from the
//! caller's factory through the [`Executor`]. Runs have stable labels
//! (`prototype-3`, `group-1`, `single-0`, `lstm`), their seeds derive from the
//! run seed by label, and a checkpoint records the finished runs and the state
//! of the current one at iteration boundaries, so `resume` continues a killed
//! run to the same result as an uninterrupted one.

use crate::artifact::{MetaPolicy, TrainedPolicy, write_atomic};
use crate::ddcrp::DdCrpConfig;
use crate::env::{EnvError, EnvFactory};
use crate::forest::ForestConfig;
use crate::kmeans::KMeansConfig;
use crate::policy::{Policy, PolicyArch};
use crate::problem::{PolicyProblem, PolicyProblemConfig, ProblemState};
use crate::rollout::{Task, TaskSet, evaluate_on_tasks};
use crate::search::{
    Budget, Counts, Executor, IterRecord, Observer, Optimizer, Problem, SearchError,
};
use crate::seed;
use crate::task::{TaskDistribution, TaskError};
use crate::trail::RewardMatrix;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;
use thiserror::Error;

/// Which method to train.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// One policy per training task, state input only; reuse = Neighbor.
    Single,
    /// MAPLE with task parameters as the feature.
    MapleP,
    /// MAPLE with reward vectors as the feature.
    MapleR,
    /// MAPLE-P with K forced to 1.
    NogroupingP,
    /// MAPLE-R with K forced to 1.
    NogroupingR,
    /// One recurrent policy over all training tasks (RL²-style).
    Lstm,
    /// A fresh, untrained policy (named `none` on the command line and in files).
    #[serde(rename = "none")]
    Untrained,
}

impl Method {
    /// All methods with their command-line names.
    pub const ALL: [(Method, &'static str); 7] = [
        (Method::Single, "single"),
        (Method::MapleP, "maple-p"),
        (Method::MapleR, "maple-r"),
        (Method::NogroupingP, "nogrouping-p"),
        (Method::NogroupingR, "nogrouping-r"),
        (Method::Lstm, "lstm"),
        (Method::Untrained, "none"),
    ];

    /// Parse a command-line name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().find(|(_, n)| *n == name).map(|(m, _)| *m)
    }

    /// The command-line name.
    pub fn name(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(m, _)| *m == self)
            .map(|(_, n)| *n)
            .unwrap_or("?")
    }

    fn uses_trails(self) -> bool {
        matches!(
            self,
            Self::MapleP | Self::MapleR | Self::NogroupingP | Self::NogroupingR
        )
    }

    fn reward_feature(self) -> bool {
        matches!(self, Self::MapleR | Self::NogroupingR)
    }

    fn grouped(self) -> bool {
        matches!(self, Self::MapleP | Self::MapleR)
    }
}

/// Settings of a MAPLE (or baseline) training run. Defaults are the paper's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapleConfig {
    pub method: Method,
    /// m, the number of training tasks (default 40).
    pub train_tasks: usize,
    /// N, iterations of a shallow trail (default 2).
    pub depth: u64,
    /// T, iterations of each group (or Single, LSTM) policy (default 100).
    pub iterations: u64,
    /// Also stop each group (Single, LSTM) policy after this many env steps
    /// (checked between iterations; default none). Prototypes use `depth` only.
    pub env_steps: Option<u64>,
    /// Policy network of prototypes and sub-policies (default linear).
    pub policy: PolicyArch,
    /// Hidden units of the LSTM baseline (default 32).
    pub lstm_hidden: usize,
    /// E, episodes per (prototype, task) in the reward matrix and at reuse (default 1).
    pub eval_episodes: usize,
    pub ddcrp: DdCrpConfig,
    /// k-means restarts (default 10).
    pub kmeans_restarts: usize,
    pub forest: ForestConfig,
    pub problem: PolicyProblemConfig,
    pub seed: u64,
    /// Seconds between checkpoints within a run (0 = every iteration; default 30).
    pub checkpoint_secs: f64,
}

impl Default for MapleConfig {
    fn default() -> Self {
        Self {
            method: Method::MapleR,
            train_tasks: 40,
            depth: 2,
            iterations: 100,
            env_steps: None,
            policy: PolicyArch::Linear,
            lstm_hidden: 32,
            eval_episodes: 1,
            ddcrp: DdCrpConfig::default(),
            kmeans_restarts: 10,
            forest: ForestConfig::default(),
            problem: PolicyProblemConfig::default(),
            seed: 0,
            checkpoint_secs: 30.0,
        }
    }
}

/// Why training or reuse failed.
#[derive(Debug, Error)]
pub enum MapleError {
    #[error("invalid config: {0}")]
    Config(String),
    #[error(transparent)]
    Task(#[from] TaskError),
    #[error("run `{run}`: {source}")]
    Search { run: String, source: SearchError },
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error("{0}")]
    Grouping(String),
    #[error("checkpoint {path}: {detail}")]
    Checkpoint { path: String, detail: String },
    #[error("run folder {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
}

/// Makes the optimizer of a run from its seed (the CLI maps names to backends).
pub type MakeOptimizer<'a> = dyn Fn(u64) -> Result<Box<dyn Optimizer>, SearchError> + Sync + 'a;

/// Receives progress (a progress bar, quiet for tests).
pub trait Reporter {
    /// A stage starts (`shallow trails`, `reward matrix`, ...).
    fn stage(&mut self, _name: &str) {}
    /// A run starts: its label and iteration budget.
    fn begin_run(&mut self, _label: &str, _iterations: u64, _done: u64) {}
    /// A run finished an iteration.
    fn iteration(&mut self, _label: &str, _record: &IterRecord) {}
    /// A run ended.
    fn end_run(&mut self, _label: &str) {}
}

/// A reporter that reports nothing.
#[derive(Debug, Default)]
pub struct Quiet;
impl Reporter for Quiet {}

/// A finished run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompletedRun {
    pub policy: TrainedPolicy,
    pub history: Vec<IterRecord>,
    pub counts: Counts,
    pub stop_reason: String,
    pub wall_time: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct InProgress {
    label: String,
    iterations: u64,
    elapsed: f64,
    optimizer: serde_json::Value,
    problem: ProblemState,
    history: Vec<IterRecord>,
}

/// Everything needed to resume: finished runs, the reward matrix, the current run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct Checkpoint {
    version: u32,
    completed: BTreeMap<String, CompletedRun>,
    reward_matrix: Option<RewardMatrix>,
    current: Option<InProgress>,
    /// Length of `log.jsonl` at the time of the checkpoint (later lines are replayed).
    log_bytes: u64,
}

const CHECKPOINT_VERSION: u32 = 1;

/// Wall time of each stage, in seconds.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimes {
    pub shallow_trails: f64,
    pub reward_matrix: f64,
    pub ddcrp_kmeans: f64,
    pub classifier: f64,
    pub policy_training: f64,
    pub train_evaluation: f64,
}

/// What training produced, for the run folder's files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainOutcome {
    pub meta: MetaPolicy,
    /// Reward matrix (methods with trails).
    pub reward_matrix: Option<RewardMatrix>,
    /// dd-CRP's mean table count (grouped methods).
    pub ddcrp_mean_tables: Option<f64>,
    /// Mean training return after each iteration (Q1's curve).
    pub curve: Vec<f64>,
    /// Cumulative env steps at each point of the curve (all runs so far).
    pub curve_env_steps: Vec<u64>,
    /// Final deterministic return of the meta-policy on each training task.
    pub train_returns: Vec<f64>,
    pub counts: Counts,
    pub stage_times: StageTimes,
    /// Every run, by label.
    pub runs: BTreeMap<String, CompletedRun>,
}

/// The MAPLE trainer over one env.
pub struct Trainer<'a> {
    config: MapleConfig,
    factory: Arc<dyn EnvFactory>,
    distribution: TaskDistribution,
    make_optimizer: &'a MakeOptimizer<'a>,
    run_dir: PathBuf,
    checkpoint: Checkpoint,
    resolved: serde_json::Value,
}

impl<'a> Trainer<'a> {
    /// A trainer writing `log.jsonl` and `checkpoint.json` into `run_dir`.
    /// `resolved` is the full config as the run folder records it.
    pub fn new(
        config: MapleConfig,
        factory: Arc<dyn EnvFactory>,
        distribution: TaskDistribution,
        make_optimizer: &'a MakeOptimizer<'a>,
        run_dir: &Path,
        resolved: serde_json::Value,
    ) -> Result<Self, MapleError> {
        if config.train_tasks == 0 {
            return Err(MapleError::Config("train_tasks must be at least 1".into()));
        }
        if config.eval_episodes == 0 || config.problem.episodes_per_task == 0 {
            return Err(MapleError::Config(
                "episode counts must be at least 1".into(),
            ));
        }
        if config.method.uses_trails() && config.depth == 0 {
            return Err(MapleError::Config("depth must be at least 1".into()));
        }
        if distribution.dim() != factory.spec().task_params.len() {
            return Err(MapleError::Config(format!(
                "task distribution has {} parameters, env {} takes {}",
                distribution.dim(),
                factory.spec().id,
                factory.spec().task_params.len()
            )));
        }
        config
            .ddcrp
            .check()
            .map_err(|e| MapleError::Config(e.to_string()))?;
        config
            .forest
            .check()
            .map_err(|e| MapleError::Config(e.to_string()))?;
        Ok(Self {
            config,
            factory,
            distribution,
            make_optimizer,
            run_dir: run_dir.to_path_buf(),
            checkpoint: Checkpoint {
                version: CHECKPOINT_VERSION,
                ..Checkpoint::default()
            },
            resolved,
        })
    }

    fn checkpoint_path(&self) -> PathBuf {
        self.run_dir.join("checkpoint.json")
    }

    fn log_path(&self) -> PathBuf {
        self.run_dir.join("log.jsonl")
    }

    /// Continue from the run folder's checkpoint (if there is one): finished
    /// runs are kept, the interrupted one continues from its last iteration
    /// boundary, and log lines written after that boundary are dropped (they
    /// will be written again, identically).
    pub fn resume(&mut self) -> Result<bool, MapleError> {
        let path = self.checkpoint_path();
        let err = |detail: String| MapleError::Checkpoint {
            path: path.display().to_string(),
            detail,
        };
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(false),
            Err(e) => return Err(err(e.to_string())),
        };
        let ckpt: Checkpoint = serde_json::from_slice(&bytes)
            .map_err(|e| err(format!("does not parse ({e}); the file is damaged")))?;
        if ckpt.version != CHECKPOINT_VERSION {
            return Err(err(format!(
                "version {}, this maple writes {CHECKPOINT_VERSION}",
                ckpt.version
            )));
        }
        let log = self.log_path();
        if let Ok(f) = std::fs::OpenOptions::new().write(true).open(&log) {
            f.set_len(ckpt.log_bytes).map_err(|source| MapleError::Io {
                path: log.display().to_string(),
                source,
            })?;
        }
        self.checkpoint = ckpt;
        Ok(true)
    }

    fn save_checkpoint(&mut self) -> Result<(), MapleError> {
        self.checkpoint.log_bytes = std::fs::metadata(self.log_path())
            .map(|m| m.len())
            .unwrap_or(0);
        save_checkpoint_file(&self.checkpoint_path(), &self.checkpoint)
    }

    fn tasks(&self, params: &[Vec<f64>], features: Vec<Vec<f64>>) -> Arc<TaskSet> {
        let tasks = params
            .iter()
            .zip(features)
            .map(|(p, f)| Task {
                params: p.clone(),
                feature: f,
            })
            .collect();
        Arc::new(TaskSet::new(self.factory.clone(), tasks))
    }

    fn policy(&self, arch: PolicyArch, feature_dim: usize) -> Policy {
        let spec = self.factory.spec();
        Policy::new(arch, spec.obs_dim, feature_dim, spec.act_dim)
    }

    /// One policy search run (or its checkpointed result).
    fn run(
        &mut self,
        label: &str,
        tasks: Arc<TaskSet>,
        policy: Policy,
        budget: Budget,
        reporter: &mut dyn Reporter,
    ) -> Result<CompletedRun, MapleError> {
        if let Some(done) = self.checkpoint.completed.get(label) {
            return Ok(done.clone());
        }
        let search_err = |source| MapleError::Search {
            run: label.to_string(),
            source,
        };
        let run_seed = seed::derive(self.config.seed, label, 0);
        let initial = policy.init_params(&mut seed::rng(run_seed, "init", 0));
        let mut problem = PolicyProblem::new(
            tasks,
            policy.clone(),
            initial,
            self.config.problem.clone(),
            seed::derive(run_seed, "problem", 0),
        );
        let mut optimizer =
            (self.make_optimizer)(seed::derive(run_seed, "optimizer", 0)).map_err(search_err)?;
        // Runs happen in a fixed order, so the interrupted run is the first unfinished one.
        let resumed = self.checkpoint.current.take_if(|cur| cur.label == label);
        let (done, elapsed, history) = match resumed {
            Some(cur) => {
                optimizer.load_state(cur.optimizer).map_err(search_err)?;
                problem.restore(cur.problem);
                (cur.iterations, cur.elapsed, cur.history)
            }
            None => (0, 0.0, Vec::new()),
        };
        reporter.begin_run(label, budget.max_iterations.unwrap_or(0), done);
        let mut observer = RunObserver {
            label: label.to_string(),
            log: self.log_path(),
            checkpoint_path: self.checkpoint_path(),
            checkpoint: &mut self.checkpoint,
            every: self.config.checkpoint_secs,
            last: Instant::now(),
            history,
            reporter,
            error: None,
        };
        let result = Executor::new(budget)
            .observe(&mut observer)
            .resume_after(done, elapsed)
            .run(optimizer.as_mut(), &mut problem)
            .map_err(search_err)?;
        if let Some(e) = observer.error.take() {
            return Err(e);
        }
        let history = std::mem::take(&mut observer.history);
        observer.reporter.end_run(label);
        let completed = CompletedRun {
            policy: TrainedPolicy {
                policy,
                params: result.best_params,
                normalizer: problem.normalizer().clone(),
            },
            history,
            counts: problem.counts(),
            stop_reason: result.stop_reason.to_string(),
            wall_time: result.wall_time,
        };
        self.checkpoint.current = None;
        self.checkpoint
            .completed
            .insert(label.to_string(), completed.clone());
        self.save_checkpoint()?;
        Ok(completed)
    }

    /// Train the configured method to the end.
    pub fn train(&mut self, reporter: &mut dyn Reporter) -> Result<TrainOutcome, MapleError> {
        let cfg = self.config.clone();
        let m = cfg.train_tasks;
        let budget = Budget {
            max_iterations: Some(cfg.iterations),
            max_env_steps: cfg.env_steps,
            ..Budget::default()
        };
        let train = self.distribution.sample_tasks(m, cfg.seed, "train-task")?;
        let mut times = StageTimes::default();
        let mut runs = BTreeMap::new();
        let mut groups = Vec::new();
        let mut k = 1;
        let mut classifier = None;
        let mut prototypes = Vec::new();
        let mut reward_matrix = None;
        let mut ddcrp_mean = None;
        let mut policies = Vec::new();
        // (run label, number of tasks) whose histories make the training curve.
        let mut curve_parts: Vec<(String, usize)> = Vec::new();
        let mut extra_steps = 0u64;

        if cfg.method == Method::Lstm && cfg.policy != PolicyArch::Linear {
            // The LSTM baseline has its own network; say so rather than ignore the flag silently.
            reporter.stage(
                "note: the lstm method uses an LSTM policy (lstm_hidden); --policy is ignored",
            );
        }

        let features: Vec<Vec<f64>>;
        if cfg.method.uses_trails() {
            // Steps 1-2: shallow trails and reward vectors.
            reporter.stage("shallow trails");
            let t0 = Instant::now();
            for i in 0..m {
                let tasks = self.tasks(&train[i..=i], vec![Vec::new()]);
                let run = self.run(
                    &format!("prototype-{i}"),
                    tasks,
                    self.policy(cfg.policy.clone(), 0),
                    Budget::iterations(cfg.depth),
                    reporter,
                )?;
                prototypes.push(run.policy.clone());
                runs.insert(format!("prototype-{i}"), run);
            }
            times.shallow_trails = t0.elapsed().as_secs_f64();
            reporter.stage("reward matrix");
            let t0 = Instant::now();
            let matrix = match self.checkpoint.reward_matrix.clone() {
                Some(r) => r,
                None => {
                    let tasks = self.tasks(&train, vec![Vec::new(); m]);
                    let r = RewardMatrix::evaluate(
                        &tasks,
                        &prototypes,
                        cfg.eval_episodes,
                        seed::derive(cfg.seed, "reward-matrix", 0),
                    )?;
                    self.checkpoint.reward_matrix = Some(r.clone());
                    self.save_checkpoint()?;
                    r
                }
            };
            extra_steps += matrix.env_steps;
            times.reward_matrix = t0.elapsed().as_secs_f64();
            let vectors = matrix.reward_vectors();
            reward_matrix = Some(matrix);

            // Steps 3-4: K by dd-CRP, groups by k-means.
            let t0 = Instant::now();
            if cfg.method.grouped() && m > 1 {
                let est = cfg
                    .ddcrp
                    .check()
                    .map_err(|e| MapleError::Config(e.to_string()))?
                    .estimate(&vectors, &mut seed::rng(cfg.seed, "ddcrp", 0))
                    .map_err(|e| MapleError::Grouping(e.to_string()))?;
                ddcrp_mean = Some(est.mean_tables);
                k = est.k.clamp(1, m);
            }
            groups = if k > 1 {
                let mut km = KMeansConfig::new(k);
                km.restarts = cfg.kmeans_restarts;
                let model = km
                    .check()
                    .map_err(|e| MapleError::Config(e.to_string()))?
                    .fit(&vectors, &mut seed::rng(cfg.seed, "kmeans", 0))
                    .map_err(|e| MapleError::Grouping(e.to_string()))?;
                relabel(model.assignments())
            } else {
                vec![0; m]
            };
            k = groups.iter().copied().max().map_or(1, |g| g + 1);
            times.ddcrp_kmeans = t0.elapsed().as_secs_f64();

            features = if cfg.method.reward_feature() {
                vectors
            } else {
                train
                    .iter()
                    .map(|t| self.distribution.normalize(t))
                    .collect()
            };

            // Step 5: the group classifier Ψ (feature → group).
            let t0 = Instant::now();
            if k > 1 {
                let forest = cfg
                    .forest
                    .check()
                    .map_err(|e| MapleError::Config(e.to_string()))?
                    .fit(&features, &groups, &mut seed::rng(cfg.seed, "forest", 0))
                    .map_err(|e| MapleError::Grouping(e.to_string()))?;
                classifier = Some(forest);
            }
            times.classifier = t0.elapsed().as_secs_f64();

            // Step 6: one sub-policy per group on the sum of its tasks' returns.
            reporter.stage("group policies");
            let t0 = Instant::now();
            let feature_dim = features[0].len();
            for g in 0..k {
                let members: Vec<usize> = (0..m).filter(|&i| groups[i] == g).collect();
                let params: Vec<Vec<f64>> = members.iter().map(|&i| train[i].clone()).collect();
                let feats: Vec<Vec<f64>> = members.iter().map(|&i| features[i].clone()).collect();
                let tasks = self.tasks(&params, feats);
                let label = format!("group-{g}");
                let run = self.run(
                    &label,
                    tasks,
                    self.policy(cfg.policy.clone(), feature_dim),
                    budget.clone(),
                    reporter,
                )?;
                policies.push(run.policy.clone());
                curve_parts.push((label.clone(), members.len()));
                runs.insert(label, run);
            }
            times.policy_training = t0.elapsed().as_secs_f64();
        } else {
            features = vec![Vec::new(); m];
            let t0 = Instant::now();
            match cfg.method {
                Method::Single => {
                    reporter.stage("single-task policies");
                    for i in 0..m {
                        let label = format!("single-{i}");
                        let tasks = self.tasks(&train[i..=i], vec![Vec::new()]);
                        let run = self.run(
                            &label,
                            tasks,
                            self.policy(cfg.policy.clone(), 0),
                            budget.clone(),
                            reporter,
                        )?;
                        policies.push(run.policy.clone());
                        curve_parts.push((label.clone(), 1));
                        runs.insert(label, run);
                    }
                }
                Method::Lstm => {
                    reporter.stage("lstm policy");
                    let tasks = self.tasks(&train, vec![Vec::new(); m]);
                    let arch = PolicyArch::Lstm {
                        hidden: cfg.lstm_hidden,
                    };
                    let run = self.run(
                        "lstm",
                        tasks,
                        self.policy(arch, 0),
                        budget.clone(),
                        reporter,
                    )?;
                    policies.push(run.policy.clone());
                    curve_parts.push(("lstm".into(), m));
                    runs.insert("lstm".into(), run);
                }
                Method::Untrained => {
                    let policy = self.policy(cfg.policy.clone(), 0);
                    let params = policy.init_params(&mut seed::rng(cfg.seed, "none", 0));
                    policies.push(TrainedPolicy {
                        normalizer: crate::policy::ObsNormalizer::new(policy.obs_dim, false),
                        policy,
                        params,
                    });
                }
                _ => unreachable!("methods with trails are handled above"),
            }
            times.policy_training = t0.elapsed().as_secs_f64();
        }

        // Training curve: mean over training tasks of each run's return per iteration.
        let (curve, curve_env_steps) = training_curve(&runs, &curve_parts, m);

        // The meta-policy's final return on each training task.
        reporter.stage("evaluating on training tasks");
        let t0 = Instant::now();
        let mut train_returns = vec![0.0; m];
        for (p_idx, policy) in policies.iter().enumerate() {
            let members: Vec<usize> = match cfg.method {
                Method::Single => vec![p_idx],
                Method::Lstm | Method::Untrained => (0..m).collect(),
                _ => (0..m).filter(|&i| groups[i] == p_idx).collect(),
            };
            let params: Vec<Vec<f64>> = members.iter().map(|&i| train[i].clone()).collect();
            let feats: Vec<Vec<f64>> = members.iter().map(|&i| features[i].clone()).collect();
            let tasks = self.tasks(&params, feats.clone());
            let (rets, steps) = evaluate_on_tasks(
                &tasks,
                &policy.policy,
                &policy.params,
                &policy.normalizer,
                &feats,
                cfg.eval_episodes,
                seed::derive(cfg.seed, "train-eval", 0),
            )?;
            extra_steps += steps;
            for (&i, r) in members.iter().zip(rets) {
                train_returns[i] = r;
            }
        }
        times.train_evaluation = t0.elapsed().as_secs_f64();

        let mut counts = Counts::default();
        for r in runs.values() {
            counts.evaluations += r.counts.evaluations;
            counts.episodes += r.counts.episodes;
            counts.env_steps += r.counts.env_steps;
        }
        counts.env_steps += extra_steps;

        let meta = MetaPolicy {
            method: cfg.method.name().into(),
            env_id: self.factory.spec().id.clone(),
            config: self.resolved.clone(),
            distribution: self.distribution.clone(),
            train_tasks: train,
            groups,
            k,
            classifier,
            policies,
            prototypes: if cfg.method.reward_feature() {
                prototypes
            } else {
                Vec::new()
            },
            eval_episodes: cfg.eval_episodes,
        };
        Ok(TrainOutcome {
            meta,
            reward_matrix,
            ddcrp_mean_tables: ddcrp_mean,
            curve,
            curve_env_steps,
            train_returns,
            counts,
            stage_times: times,
            runs,
        })
    }
}

fn save_checkpoint_file(path: &Path, ckpt: &Checkpoint) -> Result<(), MapleError> {
    let bytes = serde_json::to_vec(ckpt).map_err(|e| MapleError::Checkpoint {
        path: path.display().to_string(),
        detail: e.to_string(),
    })?;
    write_atomic(path, &bytes).map_err(|source| MapleError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// Group ids renumbered 0.. in order of first appearance (k-means may leave gaps).
fn relabel(assignments: &[usize]) -> Vec<usize> {
    let mut map = BTreeMap::new();
    assignments
        .iter()
        .map(|a| {
            let next = map.len();
            *map.entry(*a).or_insert(next)
        })
        .collect()
}

/// Mean training return per iteration over all training tasks, weighting each
/// run by its number of tasks; a run that stopped early holds its last value.
fn training_curve(
    runs: &BTreeMap<String, CompletedRun>,
    parts: &[(String, usize)],
    m: usize,
) -> (Vec<f64>, Vec<u64>) {
    if parts.is_empty() {
        return (Vec::new(), Vec::new());
    }
    let base_steps: u64 = runs
        .iter()
        .filter(|(l, _)| !parts.iter().any(|(p, _)| p == *l))
        .map(|(_, r)| r.counts.env_steps)
        .sum();
    let len = parts
        .iter()
        .map(|(l, _)| runs[l].history.len())
        .max()
        .unwrap_or(0);
    let mut curve = vec![0.0; len];
    let mut steps = vec![base_steps; len];
    for (label, n) in parts {
        let h = &runs[label].history;
        for t in 0..len {
            if let Some(rec) = h.get(t).or(h.last()) {
                curve[t] += -rec.best_cost * *n as f64 / m as f64;
                steps[t] += rec.env_steps;
            }
        }
    }
    (curve, steps)
}

/// Writes log lines, reports progress and checkpoints at iteration boundaries.
struct RunObserver<'c, 'r> {
    label: String,
    log: PathBuf,
    checkpoint_path: PathBuf,
    checkpoint: &'c mut Checkpoint,
    every: f64,
    last: Instant,
    history: Vec<IterRecord>,
    reporter: &'r mut dyn Reporter,
    error: Option<MapleError>,
}

#[derive(Serialize)]
struct LogLine<'a> {
    run: &'a str,
    #[serde(flatten)]
    record: &'a IterRecord,
}

impl RunObserver<'_, '_> {
    fn write(
        &mut self,
        record: &IterRecord,
        optimizer: &dyn Optimizer,
        problem: &dyn Problem,
    ) -> Result<(), MapleError> {
        let io = |source| MapleError::Io {
            path: self.log.display().to_string(),
            source,
        };
        let mut line = serde_json::to_vec(&LogLine {
            run: &self.label,
            record,
        })
        .map_err(|e| MapleError::Config(e.to_string()))?;
        line.push(b'\n');
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.log)
            .map_err(io)?;
        f.write_all(&line).map_err(io)?;
        if self.last.elapsed().as_secs_f64() >= self.every {
            let ckpt_err = |detail: String| MapleError::Checkpoint {
                path: self.checkpoint_path.display().to_string(),
                detail,
            };
            let optimizer_state = optimizer
                .save_state()
                .map_err(|e| ckpt_err(format!("cannot save the optimizer state: {e}")))?;
            let problem_state = problem
                .save_state()
                .and_then(|v| serde_json::from_value(v).ok())
                .ok_or_else(|| ckpt_err("the problem state cannot be saved".into()))?;
            self.checkpoint.current = Some(InProgress {
                label: self.label.clone(),
                iterations: record.iteration,
                elapsed: record.wall_time,
                optimizer: optimizer_state,
                problem: problem_state,
                history: self.history.clone(),
            });
            self.checkpoint.log_bytes = f.metadata().map(|m| m.len()).unwrap_or(0);
            save_checkpoint_file(&self.checkpoint_path, self.checkpoint)?;
            self.last = Instant::now();
        }
        Ok(())
    }
}

impl Observer for RunObserver<'_, '_> {
    fn observe(&mut self, record: &IterRecord, optimizer: &dyn Optimizer, problem: &dyn Problem) {
        self.history.push(record.clone());
        self.reporter.iteration(&self.label, record);
        if self.error.is_none()
            && let Err(e) = self.write(record, optimizer, problem)
        {
            self.error = Some(e);
        }
    }
}

/// One unseen task scored by reuse.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReuseResult {
    pub params: Vec<f64>,
    /// The group (or, for Single/Neighbor, the training task) whose policy ran.
    pub group: usize,
    pub ret: f64,
}

/// Reuse a meta-policy on unseen tasks (MAPLE step 8; Neighbor for Single).
///
/// MAPLE-P: k = Ψ(τ̂), run π_k(s, τ̂) with τ̂ the normalised parameters.
/// MAPLE-R: run the stored prototypes on the task, v = normalised returns,
/// k = Ψ(v), run π_k(s, v). Single: the policy of the nearest training task
/// in normalised parameter space (the Neighbor baseline). Returns are means
/// over `episodes` deterministic episodes with seeds from `seed`.
pub fn reuse(
    meta: &MetaPolicy,
    factory: Arc<dyn EnvFactory>,
    tasks: &[Vec<f64>],
    episodes: usize,
    seed: u64,
) -> Result<(Vec<ReuseResult>, u64), MapleError> {
    let method = Method::from_name(&meta.method)
        .ok_or_else(|| MapleError::Config(format!("unknown method `{}`", meta.method)))?;
    if factory.spec().id != meta.env_id {
        return Err(MapleError::Config(format!(
            "the meta-policy was trained on {}, not {}",
            meta.env_id,
            factory.spec().id
        )));
    }
    let set = Arc::new(TaskSet::new(
        factory,
        tasks
            .iter()
            .map(|t| Task {
                params: t.clone(),
                feature: Vec::new(),
            })
            .collect(),
    ));
    let mut steps = 0u64;
    // The task feature of every test task.
    let features: Vec<Vec<f64>> = match method {
        Method::MapleR | Method::NogroupingR => {
            let m = RewardMatrix::evaluate(
                &set,
                &meta.prototypes,
                meta.eval_episodes,
                seed::derive(seed, "reuse-prototypes", 0),
            )?;
            steps += m.env_steps;
            m.reward_vectors()
        }
        Method::MapleP | Method::NogroupingP => tasks
            .iter()
            .map(|t| meta.distribution.normalize(t))
            .collect(),
        _ => vec![Vec::new(); tasks.len()],
    };
    let choose = |i: usize| -> Result<usize, MapleError> {
        match method {
            Method::Single => {
                let x = meta.distribution.normalize(&tasks[i]);
                let dist = |t: &Vec<f64>| {
                    meta.distribution
                        .normalize(t)
                        .iter()
                        .zip(&x)
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum::<f64>()
                };
                Ok((0..meta.train_tasks.len())
                    .min_by(|&a, &b| {
                        dist(&meta.train_tasks[a]).total_cmp(&dist(&meta.train_tasks[b]))
                    })
                    .unwrap_or(0))
            }
            _ => match &meta.classifier {
                Some(c) => c
                    .predict(&features[i])
                    .map_err(|e| MapleError::Grouping(e.to_string())),
                None => Ok(0),
            },
        }
    };
    // Every test task in parallel, collected in order (results do not depend on threads).
    let scored: Vec<(ReuseResult, u64)> = (0..tasks.len())
        .into_par_iter()
        .map(|i| -> Result<(ReuseResult, u64), MapleError> {
            let g = choose(i)?;
            let p = meta.policies.get(g).ok_or_else(|| {
                MapleError::Grouping(format!("group {g} has no policy in the meta-policy file"))
            })?;
            let one = TaskSet::new(
                set.factory().clone(),
                vec![Task {
                    params: tasks[i].clone(),
                    feature: features[i].clone(),
                }],
            );
            let (rets, s) = evaluate_on_tasks(
                &one,
                &p.policy,
                &p.params,
                &p.normalizer,
                &features[i..=i],
                episodes,
                seed::derive(seed, "test-task", i as u64),
            )?;
            Ok((
                ReuseResult {
                    params: tasks[i].clone(),
                    group: g,
                    ret: rets[0],
                },
                s,
            ))
        })
        .collect::<Result<_, _>>()?;
    steps += scored.iter().map(|(_, s)| s).sum::<u64>();
    let results = scored.into_iter().map(|(r, _)| r).collect();
    Ok((results, steps))
}
