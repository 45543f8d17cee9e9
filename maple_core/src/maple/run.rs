//! The run machinery: labelled policy searches, the run folder's log and
//! checkpoint, and resume.
//!
//! Words: a **run** is one whole training (one run folder); a **search** is
//! one labelled policy search inside it (`prototype-3`, `group-1`,
//! `single-0`, `lstm`), driven by the [`Executor`]. Searches happen in a fixed
//! order, their seeds derive from the run seed by label, and the checkpoint
//! records the finished searches, the reward matrix, and the state of the
//! current search at an iteration boundary, so [`Run::resume`] continues a
//! killed run to the same result as an uninterrupted one.

use super::{MapleError, Reporter};
use crate::artifact::TrainedPolicy;
use crate::policy::Policy;
use crate::problem::{PolicyProblem, PolicyProblemConfig};
use crate::rollout::TaskSet;
use crate::search::{
    Budget, Checkpointer, Counts, Executor, IterRecord, Observer, Optimizer, Problem, SearchError,
    Snapshot,
};
use crate::seed;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::checkpoint::{self, Checkpoint, InProgress};
use super::reward_matrix::RewardMatrix;
use super::snapshots::{PolicySnapshot, SnapshotKeeper};
use crate::search::Objective as _;
use std::cell::RefCell;

/// The policy a fresh search of `make`'s optimizer (seed `optimizer_seed`)
/// starts from on `problem`, before any update: the optimizer's
/// [`Optimizer::current`] after its `init` (CMA-ES's mean, TRPO's initial
/// weights), else the problem's initial point (RACOS, whose first sample it
/// is), with the problem's normaliser. `init` evaluates nothing, so this
/// costs no episode and the probe is thrown away.
pub fn starting_policy(
    make: &MakeOptimizer<'_>,
    optimizer_seed: u64,
    budget: &Budget,
    mut problem: PolicyProblem,
) -> Result<TrainedPolicy, SearchError> {
    let mut probe = make(optimizer_seed, budget)?;
    probe.init(&mut problem)?;
    let params = probe
        .current()
        .map(<[f64]>::to_vec)
        .unwrap_or_else(|| problem.initial_point());
    Ok(TrainedPolicy {
        policy: problem.policy_ref().clone(),
        normalizer: problem.normalizer().clone(),
        params,
    })
}

/// Makes the optimizer of a search from its seed and its budget (the CLI maps
/// names to backends; RACOS sizes its sets from the budget, as ZOOpt's `auto_set`).
pub type MakeOptimizer<'a> =
    dyn Fn(u64, &Budget) -> Result<Box<dyn Optimizer>, SearchError> + Sync + 'a;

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

/// One search to run: what it optimises, on which tasks, for how long.
pub struct SearchSpec<'s> {
    pub label: &'s str,
    pub tasks: Arc<TaskSet>,
    pub policy: Policy,
    pub budget: Budget,
    /// Keep snapshots of this search when the run takes them (the searches
    /// that make the meta-policy; not the prototypes).
    pub snapshots: bool,
}

/// A run folder's searches, log and checkpoint.
pub struct Run<'a> {
    dir: PathBuf,
    seed: u64,
    problem: PolicyProblemConfig,
    checkpoint_every: Duration,
    make_optimizer: &'a MakeOptimizer<'a>,
    checkpoint: Checkpoint,
    snapshot_every: u64,
    clock: Clock,
}

/// The run's wall time: seconds spent by earlier sessions plus this one's.
#[derive(Debug, Clone, Copy)]
struct Clock {
    earlier: f64,
    since: Instant,
}

impl Clock {
    fn seconds(&self) -> f64 {
        self.earlier + self.since.elapsed().as_secs_f64()
    }
}

impl<'a> Run<'a> {
    /// A run writing `log.jsonl` and `checkpoint.json` into `dir`.
    pub fn new(
        dir: &Path,
        seed: u64,
        problem: PolicyProblemConfig,
        checkpoint_secs: f64,
        make_optimizer: &'a MakeOptimizer<'a>,
    ) -> Self {
        Self {
            dir: dir.to_path_buf(),
            seed,
            problem,
            checkpoint_every: Duration::from_secs_f64(checkpoint_secs.max(0.0)),
            make_optimizer,
            checkpoint: Checkpoint::default(),
            clock: Clock {
                earlier: 0.0,
                since: Instant::now(),
            },
            snapshot_every: 0,
        }
    }

    /// Keep snapshots every `every` iterations of the searches that ask for
    /// them (0 = none, the default; see [`super::snapshots`]).
    pub fn with_snapshots(mut self, every: u64) -> Self {
        self.snapshot_every = every;
        self
    }

    /// Bind the run to its config: `digest` is the checksum of the run
    /// folder's `config.json` bytes. Every checkpoint records it, and
    /// [`Run::resume`] refuses a checkpoint bound to another config.
    pub fn bind_config(&mut self, digest: String) {
        self.checkpoint.config_digest = digest;
    }

    /// Seconds of wall time of the whole run: those recorded by the
    /// checkpoint it resumed from plus those of this session.
    pub fn wall_time(&self) -> f64 {
        self.clock.seconds()
    }

    /// Every finished search so far, by label.
    pub fn searches(&self) -> &BTreeMap<String, CompletedSearch> {
        &self.checkpoint.searches
    }

    fn checkpoint_path(&self) -> PathBuf {
        self.dir.join("checkpoint.json")
    }

    fn log_path(&self) -> PathBuf {
        self.dir.join("log.jsonl")
    }

    /// Continue from the run folder's checkpoint (if there is one): finished
    /// searches are kept, the interrupted one continues from its last iteration
    /// boundary, and log lines written after that boundary are dropped (they
    /// will be written again, identically). Without a checkpoint the run starts
    /// from the beginning and the log is emptied, so no stale line stays.
    ///
    /// Refused, before anything is changed: a checkpoint that is damaged or
    /// edited (checksum), one bound to another `config.json` than
    /// [`Run::bind_config`] gave, and a log shorter than the checkpoint
    /// recorded or cut inside a line (the log would lose or garble lines).
    pub fn resume(&mut self) -> Result<bool, MapleError> {
        let path = self.checkpoint_path();
        let err = |detail: String| MapleError::Checkpoint {
            path: path.display().to_string(),
            detail,
        };
        let log = self.log_path();
        let io = |source| MapleError::Io {
            path: log.display().to_string(),
            source,
        };
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                match std::fs::OpenOptions::new().write(true).open(&log) {
                    Ok(f) => f.set_len(0).map_err(io)?,
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                    Err(e) => return Err(io(e)),
                }
                return Ok(false);
            }
            Err(e) => return Err(err(e.to_string())),
        };
        let ckpt = checkpoint::parse(&bytes).map_err(err)?;
        if ckpt.config_digest != self.checkpoint.config_digest {
            return Err(err(format!(
                "config.json changed since this checkpoint was written (the checkpoint belongs to \
                 a config.json with checksum {}, the file now has {}): restore config.json, or \
                 start a new run in another folder",
                display_digest(&ckpt.config_digest),
                display_digest(&self.checkpoint.config_digest)
            )));
        }
        let log_err = |detail: String| MapleError::RunFile {
            path: log.display().to_string(),
            detail,
        };
        let log_len = match std::fs::metadata(&log) {
            Ok(m) => m.len(),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => 0,
            Err(e) => return Err(io(e)),
        };
        if log_len < ckpt.log_bytes {
            return Err(log_err(format!(
                "has {log_len} bytes, fewer than the {} the checkpoint recorded: the log was cut or \
                 replaced after the checkpoint; restore it, or start the run again in a new folder",
                ckpt.log_bytes
            )));
        }
        if ckpt.log_bytes > 0 {
            use std::io::{Read, Seek, SeekFrom};
            let mut last = [0u8; 1];
            std::fs::File::open(&log)
                .and_then(|mut f| {
                    f.seek(SeekFrom::Start(ckpt.log_bytes - 1))?;
                    f.read_exact(&mut last)
                })
                .map_err(io)?;
            if last[0] != b'\n' {
                return Err(log_err(format!(
                    "byte {} (where the checkpoint says the log ends) is not the end of a line: \
                     the log was edited after the checkpoint",
                    ckpt.log_bytes
                )));
            }
            std::fs::OpenOptions::new()
                .write(true)
                .open(&log)
                .and_then(|f| f.set_len(ckpt.log_bytes))
                .map_err(io)?;
        }
        self.clock = Clock {
            earlier: ckpt.elapsed,
            since: Instant::now(),
        };
        self.checkpoint = ckpt;
        Ok(true)
    }

    /// The reward matrix of `m` tasks, evaluated once per run (checkpointed;
    /// a checkpointed one of another size is refused).
    pub fn reward_matrix(
        &mut self,
        m: usize,
        evaluate: impl FnOnce() -> Result<RewardMatrix, MapleError>,
    ) -> Result<RewardMatrix, MapleError> {
        if let Some(r) = &self.checkpoint.reward_matrix {
            if r.returns.len() != m {
                return Err(MapleError::Checkpoint {
                    path: self.checkpoint_path().display().to_string(),
                    detail: format!(
                        "its reward matrix has {} rows, the run has {m} training tasks: the \
                         checkpoint does not fit this run",
                        r.returns.len()
                    ),
                });
            }
            return Ok(r.clone());
        }
        let r = evaluate()?;
        self.checkpoint.reward_matrix = Some(r.clone());
        self.save_checkpoint()?;
        Ok(r)
    }

    fn save_checkpoint(&mut self) -> Result<(), MapleError> {
        self.checkpoint.log_bytes = std::fs::metadata(self.log_path())
            .map(|m| m.len())
            .unwrap_or(0);
        self.checkpoint.elapsed = self.clock.seconds();
        save_checkpoint_file(&self.checkpoint_path(), &self.checkpoint)
    }

    /// One policy search (or its checkpointed result).
    pub fn search(
        &mut self,
        spec: SearchSpec<'_>,
        reporter: &mut dyn Reporter,
    ) -> Result<CompletedSearch, MapleError> {
        let label = spec.label;
        let ckpt_path = self.checkpoint_path().display().to_string();
        let ckpt_err = |detail: String| MapleError::Checkpoint {
            path: ckpt_path.clone(),
            detail: format!("search {label}: {detail}: the checkpoint does not fit this run"),
        };
        let same_net = |p: &TrainedPolicy| p.policy == spec.policy;
        if let Some(done) = self.checkpoint.searches.get(label) {
            if !same_net(&done.policy) || !done.snapshots.iter().all(|s| same_net(&s.policy)) {
                return Err(ckpt_err("its policy has another network shape".into()));
            }
            return Ok(done.clone());
        }
        let search_err = |source| MapleError::Search {
            search: label.to_string(),
            source,
        };
        let search_seed = seed::derive(self.seed, label, 0);
        let initial = spec
            .policy
            .init_params(&mut seed::rng(search_seed, "init", 0));
        let mut problem = PolicyProblem::new(
            spec.tasks.clone(),
            spec.policy.clone(),
            initial,
            self.problem.clone(),
            seed::derive(search_seed, "problem", 0),
        );
        let optimizer_seed = seed::derive(search_seed, "optimizer", 0);
        let mut optimizer =
            (self.make_optimizer)(optimizer_seed, &spec.budget).map_err(search_err)?;
        let every = if spec.snapshots {
            self.snapshot_every
        } else {
            0
        };
        // Searches happen in a fixed order, so the interrupted one is the first unfinished one.
        let resumed = self.checkpoint.current.take_if(|cur| cur.label == label);
        let (history, kept) = match resumed {
            Some(cur) => {
                // The checkpoint is consistent in itself (checkpoint::parse); here it must
                // also fit this search's network.
                let obs = spec.policy.obs_dim;
                if cur.problem.normalizer.consistent_dim() != Some(obs) {
                    return Err(ckpt_err(format!(
                        "its normaliser does not have the observation's {obs} coordinates"
                    )));
                }
                if let Some(best) = &cur.problem.best {
                    spec.policy
                        .check_params(&best.params)
                        .map_err(|e| ckpt_err(format!("its best candidate: {e}")))?;
                }
                if !cur.snapshots.iter().all(|s| same_net(&s.policy)) {
                    return Err(ckpt_err("a snapshot has another network shape".into()));
                }
                optimizer.load_state(cur.optimizer).map_err(search_err)?;
                problem.restore(cur.problem);
                (cur.history, cur.snapshots)
            }
            None if every > 0 => {
                // Iteration 0: what the optimizer starts from, before any update.
                let fresh = PolicyProblem::new(
                    spec.tasks.clone(),
                    spec.policy.clone(),
                    problem.initial_point(),
                    self.problem.clone(),
                    seed::derive(search_seed, "problem", 0),
                );
                let start =
                    starting_policy(self.make_optimizer, optimizer_seed, &spec.budget, fresh)
                        .map_err(search_err)?;
                (
                    Vec::new(),
                    vec![PolicySnapshot {
                        iteration: 0,
                        policy: start,
                    }],
                )
            }
            None => (Vec::new(), Vec::new()),
        };
        let kept = RefCell::new(kept);
        let mut keeper = SnapshotKeeper {
            every,
            policy: spec.policy.clone(),
            kept: &kept,
        };
        reporter.begin_run(
            label,
            spec.budget.max_iterations.unwrap_or(0),
            history.last().map_or(0, |r| r.iteration),
        );
        let mut log = SearchLog {
            label,
            path: self.log_path(),
            reporter,
        };
        let mut saver = CheckpointSaver {
            label,
            path: self.checkpoint_path(),
            log: self.log_path(),
            checkpoint: &mut self.checkpoint,
            snapshots: &kept,
            clock: self.clock,
        };
        let mut executor = Executor::new(spec.budget).observe(&mut log);
        if every > 0 {
            executor = executor.observe(&mut keeper);
        }
        let result = executor
            .checkpoint(&mut saver, self.checkpoint_every)
            .resume(history)
            .optimize(optimizer.as_mut(), &mut problem)
            .map_err(search_err)?;
        log.reporter.end_run(label);
        // Every candidate was checked against the dimension before it was
        // scored; an optimizer's own record of its best (restored from a
        // checkpoint) is checked here, before it is stored as a policy.
        spec.policy
            .check_params(&result.best_params)
            .map_err(|e| ckpt_err(format!("its solution does not fit the network ({e})")))?;
        let completed = CompletedSearch {
            policy: TrainedPolicy {
                policy: spec.policy,
                // Deployed as it was scored: a best candidate with the normaliser
                // of its evaluation, not the one the search ended with.
                normalizer: problem.deployed_normalizer(&result.best_params).clone(),
                params: result.best_params,
            },
            history: result.history,
            counts: result.counts,
            stop_reason: result.stop_reason.to_string(),
            wall_time: result.wall_time,
            snapshots: kept.into_inner(),
        };
        self.checkpoint.current = None;
        self.checkpoint
            .searches
            .insert(label.to_string(), completed.clone());
        self.save_checkpoint()?;
        Ok(completed)
    }
}

fn save_checkpoint_file(path: &Path, ckpt: &Checkpoint) -> Result<(), MapleError> {
    checkpoint::save(path, ckpt).map_err(|detail| MapleError::Checkpoint {
        path: path.display().to_string(),
        detail,
    })
}

/// A config digest for a message (an unbound checkpoint has none).
fn display_digest(d: &str) -> &str {
    if d.is_empty() { "none" } else { d }
}

/// Appends one line per iteration to `log.jsonl` and reports progress.
struct SearchLog<'l, 'r> {
    label: &'l str,
    path: PathBuf,
    reporter: &'r mut dyn Reporter,
}

#[derive(Serialize)]
struct LogLine<'a> {
    run: &'a str,
    #[serde(flatten)]
    record: &'a IterRecord,
}

impl Observer for SearchLog<'_, '_> {
    fn observe(
        &mut self,
        record: &IterRecord,
        _: &dyn Optimizer,
        _: &dyn Problem,
    ) -> Result<(), SearchError> {
        self.reporter.iteration(self.label, record);
        let io = |e: std::io::Error| {
            SearchError::Observer(format!("cannot write {}: {e}", self.path.display()))
        };
        let mut line = serde_json::to_vec(&LogLine {
            run: self.label,
            record,
        })
        .map_err(|e| SearchError::Observer(format!("log line: {e}")))?;
        line.push(b'\n');
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.path)
            .and_then(|mut f| f.write_all(&line))
            .map_err(io)
    }
}

/// Writes the run's checkpoint with the current search's state.
struct CheckpointSaver<'l, 'c> {
    label: &'l str,
    path: PathBuf,
    log: PathBuf,
    checkpoint: &'c mut Checkpoint,
    snapshots: &'c RefCell<Vec<PolicySnapshot>>,
    clock: Clock,
}

impl Checkpointer for CheckpointSaver<'_, '_> {
    fn save(&mut self, snapshot: Snapshot<'_>) -> Result<(), SearchError> {
        let fail = |detail: String| {
            SearchError::Observer(format!("checkpoint {}: {detail}", self.path.display()))
        };
        if snapshot.history.is_empty() {
            return Err(fail("no iteration to checkpoint".into()));
        }
        let problem = snapshot
            .problem
            .and_then(|v| serde_json::from_value(v).ok())
            .ok_or_else(|| fail("the problem state cannot be saved".into()))?;
        self.checkpoint.current = Some(InProgress {
            label: self.label.to_string(),
            optimizer: snapshot.optimizer,
            problem,
            history: snapshot.history.to_vec(),
            snapshots: self.snapshots.borrow().clone(),
        });
        self.checkpoint.log_bytes = std::fs::metadata(&self.log)
            .map(|m| m.len())
            .map_err(|e| fail(format!("cannot read {}: {e}", self.log.display())))?;
        self.checkpoint.elapsed = self.clock.seconds();
        save_checkpoint_file(&self.path, self.checkpoint).map_err(|e| fail(e.to_string()))
    }
}
