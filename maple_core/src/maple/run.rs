//! The run machinery: labelled policy searches, the run folder's log and
//! checkpoint, and resume.
//!
//! Words: a **run** is one whole training (one run folder); a **search** is
//! one labelled policy search inside it (`prototype-3`, `group-1`,
//! `single-0`, `lstm`), driven by the [`Executor`]. Independent searches (a
//! *batch*: the trails, the groups, Single's searches) run side by side on the
//! worker pool ([`Run::search_all`]); their seeds derive from the run seed by
//! label, their log lines are committed in label order, and the checkpoint
//! records the finished searches, the reward matrix, and the state of every
//! search in flight at an iteration boundary of its own, so [`Run::resume`]
//! continues a killed run to the same result as an uninterrupted one.

use super::{MapleError, Reporter};
use crate::policy::Policy;
use crate::policy::TrainedPolicy;
use crate::problem::{PolicyProblem, PolicyProblemConfig};
use crate::runner::TaskSet;
use crate::search::{
    Budget, Checkpointer, Executor, IterRecord, Observer, Optimizer, Problem, SearchError,
    SearchState,
};
use crate::seed;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::checkpoint::{self, Checkpoint, InProgress};
use super::completed::{CompletedSearch, PolicySnapshot, SnapshotKeeper};
use super::reward_matrix::RewardMatrix;
use super::search_log::{self, OrderedLog};
use crate::search::Objective as _;
use std::cell::RefCell;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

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
        log_std: probe.exploration_log_std().map(<[f64]>::to_vec),
    })
}

/// Makes the optimizer of a search from its seed and its budget (the CLI maps
/// names to backends; RACOS sizes its sets from the budget, as ZOOpt's `auto_set`).
pub type MakeOptimizer<'a> =
    dyn Fn(u64, &Budget) -> Result<Box<dyn Optimizer>, SearchError> + Sync + 'a;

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
    score_every: u64,
    side_by_side: bool,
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
            // Beyond what a Duration holds (about 5.8e11 years) means never.
            checkpoint_every: Duration::try_from_secs_f64(checkpoint_secs.max(0.0))
                .unwrap_or(Duration::MAX),
            make_optimizer,
            checkpoint: Checkpoint::default(),
            clock: Clock {
                earlier: 0.0,
                since: Instant::now(),
            },
            snapshot_every: 0,
            score_every: 1,
            side_by_side: true,
        }
    }

    /// Score the current solution every `k` iterations only (and at the
    /// last; see [`Executor::score_every`]); 1, the default, scores every one.
    pub fn with_score_every(mut self, k: u64) -> Self {
        self.score_every = k.max(1);
        self
    }

    /// Run the searches of a batch one after another instead of side by side
    /// (the results, log and checkpoint are the same bits; for comparison).
    pub fn one_at_a_time(mut self) -> Self {
        self.side_by_side = false;
        self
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
        let bytes = match crate::artifact::read_capped(&path, checkpoint::MAX_BYTES, "a checkpoint")
        {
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
        }
        // Cut after the last committed search (possibly to nothing: the
        // first searches were all still in flight); the rest is replayed.
        if log_len > ckpt.log_bytes {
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
        let mut done = self.search_all(vec![spec], reporter)?;
        Ok(done.remove(0))
    }

    /// Independent policy searches (or their checkpointed results), in the
    /// order given: side by side on the worker pool unless
    /// [`Run::one_at_a_time`] was asked, so that the episodes of one fill the
    /// cores while another updates. Each search keeps its own seeds (by
    /// label), its log lines are committed in the order given
    /// ([`super::search_log`]), and every search in flight is checkpointed,
    /// so the results, the log and the checkpoint are the same bits at any
    /// thread count and in either schedule. When one search fails, the others
    /// stop at their next iteration and the first failure (in order) is returned.
    pub fn search_all(
        &mut self,
        specs: Vec<SearchSpec<'_>>,
        reporter: &mut dyn Reporter,
    ) -> Result<Vec<CompletedSearch>, MapleError> {
        use rayon::prelude::*;
        let ckpt_path = self.checkpoint_path().display().to_string();
        let ckpt_err = |label: &str, detail: String| MapleError::Checkpoint {
            path: ckpt_path.clone(),
            detail: format!("search {label}: {detail}: the checkpoint does not fit this run"),
        };
        for spec in &specs {
            let same_net = |p: &TrainedPolicy| p.policy == spec.policy;
            if let Some(done) = self.checkpoint.searches.get(spec.label)
                && (!same_net(&done.policy) || !done.snapshots.iter().all(|s| same_net(&s.policy)))
            {
                return Err(ckpt_err(
                    spec.label,
                    "its policy has another network shape".into(),
                ));
            }
        }
        // The searches whose lines are in the file come first; replay the
        // lines of the rest from their checkpointed histories.
        let committed = |l: &str| {
            self.checkpoint.searches.contains_key(l)
                && !self.checkpoint.uncommitted.iter().any(|u| u == l)
        };
        let first = specs.iter().take_while(|s| committed(s.label)).count();
        if let Some(late) = specs[first..].iter().find(|s| committed(s.label)) {
            return Err(ckpt_err(
                late.label,
                format!(
                    "its log lines are recorded before those of {}, which comes first",
                    specs[first].label
                ),
            ));
        }
        let log_path = self.log_path();
        let io = |source| MapleError::Io {
            path: log_path.display().to_string(),
            source,
        };
        let mut log = OrderedLog::open(&log_path, specs.len(), first).map_err(io)?;
        for (i, spec) in specs.iter().enumerate().skip(first) {
            let label = spec.label;
            let replayed = match self.checkpoint.searches.get(label) {
                Some(done) => log.replay(i, label, &done.history, true),
                None => match self.checkpoint.in_flight.iter().find(|c| c.label == label) {
                    Some(cur) => log.replay(i, label, &cur.history, false),
                    None => Ok(()),
                },
            };
            replayed.map_err(|detail| MapleError::RunFile {
                path: log_path.display().to_string(),
                detail,
            })?;
        }
        let side_by_side = self.side_by_side && specs.len() > 1;
        let batch = Batch {
            seed: self.seed,
            problem: &self.problem,
            checkpoint_every: self.checkpoint_every,
            make_optimizer: self.make_optimizer,
            snapshot_every: self.snapshot_every,
            score_every: self.score_every,
            clock: self.clock,
            checkpoint_path: self.checkpoint_path(),
            labels: specs.iter().map(|s| s.label.to_string()).collect(),
            shared: Mutex::new(Shared {
                checkpoint: std::mem::take(&mut self.checkpoint),
                log,
                last_write: Instant::now(),
            }),
            reporter: Mutex::new(reporter),
            failed: AtomicBool::new(false),
        };
        let results: Vec<Result<CompletedSearch, MapleError>> = if side_by_side {
            specs
                .into_par_iter()
                .enumerate()
                .map(|(i, spec)| batch.run_one(i, spec))
                .collect()
        } else {
            let mut out = Vec::new();
            for (i, spec) in specs.into_iter().enumerate() {
                let r = batch.run_one(i, spec);
                let failed = r.is_err();
                out.push(r);
                if failed {
                    break;
                }
            }
            out
        };
        self.checkpoint = batch
            .shared
            .into_inner()
            .unwrap_or_else(|p| p.into_inner())
            .checkpoint;
        // The first failure in order that is not another search's stop.
        let mut done = Vec::with_capacity(results.len());
        let mut stopped = None;
        for r in results {
            match r {
                Ok(c) => done.push(c),
                Err(MapleError::Search {
                    source: SearchError::Observer(ref why),
                    ..
                }) if why == STOPPED => stopped = stopped.or(Some(r.err())),
                Err(e) => return Err(e),
            }
        }
        if let Some(Some(e)) = stopped {
            return Err(e);
        }
        Ok(done)
    }
}

/// Why a search stopped when another of its batch failed.
const STOPPED: &str = "stopped: another search of the batch failed";

/// What the searches of one batch share while they run side by side.
struct Batch<'b, 'r> {
    seed: u64,
    problem: &'b PolicyProblemConfig,
    checkpoint_every: Duration,
    make_optimizer: &'b MakeOptimizer<'b>,
    snapshot_every: u64,
    score_every: u64,
    clock: Clock,
    checkpoint_path: PathBuf,
    labels: Vec<String>,
    shared: Mutex<Shared>,
    reporter: Mutex<&'r mut dyn Reporter>,
    /// Set by the first search that fails; the others stop at their next iteration.
    failed: AtomicBool,
}

/// The checkpoint and the log, changed by one search at a time.
struct Shared {
    checkpoint: Checkpoint,
    log: OrderedLog,
    last_write: Instant,
}

impl Shared {
    /// Write `checkpoint.json` as the run stands: finished searches, the
    /// latest state each search in flight handed in, the log up to the last
    /// committed search.
    fn save(&mut self, path: &Path, labels: &[String], clock: Clock) -> Result<(), MapleError> {
        self.checkpoint.log_bytes = self.log.committed_bytes();
        self.checkpoint.uncommitted = self
            .log
            .finished_uncommitted()
            .map(|i| labels[i].clone())
            .collect();
        self.checkpoint.elapsed = clock.seconds();
        self.last_write = Instant::now();
        save_checkpoint_file(path, &self.checkpoint)
    }
}

impl Batch<'_, '_> {
    fn lock(&self) -> std::sync::MutexGuard<'_, Shared> {
        // A poisoned lock means another search panicked, and the panic is
        // propagated by rayon; the state itself is whole (every change is one assignment).
        self.shared.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn report(&self, f: impl FnOnce(&mut dyn Reporter)) {
        let mut r = self.reporter.lock().unwrap_or_else(|p| p.into_inner());
        f(&mut **r);
    }

    fn run_one(&self, i: usize, spec: SearchSpec<'_>) -> Result<CompletedSearch, MapleError> {
        let r = self.search(i, spec);
        if r.is_err() {
            self.failed.store(true, Ordering::Relaxed);
        }
        r
    }

    /// One search of the batch: its checkpointed result, or the search run
    /// from where the checkpoint left it (or from the start) to its end,
    /// committed to the checkpoint and the log.
    fn search(&self, i: usize, spec: SearchSpec<'_>) -> Result<CompletedSearch, MapleError> {
        let label = spec.label;
        let finished = self.lock().checkpoint.searches.get(label).cloned();
        if let Some(done) = finished {
            self.report(|r| r.resumed(label, &done.history));
            return Ok(done);
        }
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
            (self.make_optimizer)(optimizer_seed, &spec.budget).map_err(search_err(label))?;
        let every = if spec.snapshots {
            self.snapshot_every
        } else {
            0
        };
        let (history, kept) = self.starting_point(
            &spec,
            optimizer.as_mut(),
            &mut problem,
            search_seed,
            optimizer_seed,
            every,
        )?;
        let kept = RefCell::new(kept);
        let result = self.optimize(
            i,
            &spec,
            optimizer.as_mut(),
            &mut problem,
            history,
            &kept,
            every,
        )?;
        // Every candidate was checked against the dimension before it was
        // scored; an optimizer's own record of its best (restored from a
        // checkpoint) is checked here, before it is stored as a policy.
        spec.policy.check_params(&result.best_params).map_err(|e| {
            self.ckpt_err(
                label,
                format!("its solution does not fit the network ({e})"),
            )
        })?;
        let completed = CompletedSearch {
            policy: TrainedPolicy {
                policy: spec.policy,
                // Deployed as it was scored: a best candidate with the normaliser
                // of its evaluation, not the one the search ended with.
                normalizer: problem.deployed_normalizer(&result.best_params).clone(),
                params: result.best_params,
                // TRPO's deployed solution is its current policy, whose σ this is.
                log_std: optimizer.exploration_log_std().map(<[f64]>::to_vec),
            },
            history: result.history,
            counts: result.counts,
            stop_reason: result.stop_reason.to_string(),
            wall_time: result.wall_time,
            snapshots: kept.into_inner(),
        };
        self.commit(i, label, &completed)?;
        Ok(completed)
    }

    /// A checkpoint that does not fit search `label`, saying why.
    fn ckpt_err(&self, label: &str, detail: String) -> MapleError {
        MapleError::Checkpoint {
            path: self.checkpoint_path.display().to_string(),
            detail: format!("search {label}: {detail}: the checkpoint does not fit this run"),
        }
    }

    /// Where a search starts: its history and snapshots so far, with the
    /// optimizer and the problem restored from the checkpoint's state of it
    /// in flight (checked against this search's network); else an empty
    /// history, and the snapshot of iteration 0 when it keeps snapshots.
    fn starting_point(
        &self,
        spec: &SearchSpec<'_>,
        optimizer: &mut dyn Optimizer,
        problem: &mut PolicyProblem,
        search_seed: u64,
        optimizer_seed: u64,
        every: u64,
    ) -> Result<(Vec<IterRecord>, Vec<PolicySnapshot>), MapleError> {
        let label = spec.label;
        let ckpt_err = |detail: String| self.ckpt_err(label, detail);
        let same_net = |p: &TrainedPolicy| p.policy == spec.policy;
        let resumed = self
            .lock()
            .checkpoint
            .in_flight
            .iter()
            .find(|cur| cur.label == label)
            .cloned();
        Ok(match resumed {
            Some(cur) => {
                self.report(|r| r.resumed(label, &cur.history));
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
                optimizer
                    .load_state(cur.optimizer)
                    .map_err(search_err(label))?;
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
                        .map_err(search_err(label))?;
                (
                    Vec::new(),
                    vec![PolicySnapshot {
                        iteration: 0,
                        policy: start,
                    }],
                )
            }
            None => (Vec::new(), Vec::new()),
        })
    }

    /// The search's iterations from `history` on, through the executor with
    /// the log, the snapshot keeper (`every` > 0) and the checkpoint saver
    /// observing it.
    #[allow(clippy::too_many_arguments)] // the search's parts, each used once
    fn optimize(
        &self,
        i: usize,
        spec: &SearchSpec<'_>,
        optimizer: &mut dyn Optimizer,
        problem: &mut PolicyProblem,
        history: Vec<IterRecord>,
        kept: &RefCell<Vec<PolicySnapshot>>,
        every: u64,
    ) -> Result<crate::search::SearchResult, MapleError> {
        let label = spec.label;
        let mut keeper = SnapshotKeeper {
            every,
            policy: spec.policy.clone(),
            kept,
        };
        let (iterations, done) = (
            spec.budget.max_iterations.unwrap_or(0),
            history.last().map_or(0, |r| r.iteration),
        );
        self.report(|r| r.begin_search(label, iterations, done));
        let mut log = SearchLog {
            index: i,
            label,
            batch: self,
        };
        let mut saver = CheckpointSaver {
            label,
            batch: self,
            snapshots: kept,
        };
        let mut executor = Executor::new(spec.budget.clone())
            .score_every(self.score_every)
            .observe(&mut log);
        if every > 0 {
            executor = executor.observe(&mut keeper);
        }
        let result = executor
            .checkpoint(&mut saver, self.checkpoint_every)
            .resume(history)
            .optimize(optimizer, problem)
            .map_err(search_err(label))?;
        self.report(|r| r.end_search(label));
        Ok(result)
    }

    /// Record the finished search `i` in the checkpoint, commit its log
    /// lines, and write the checkpoint.
    fn commit(&self, i: usize, label: &str, completed: &CompletedSearch) -> Result<(), MapleError> {
        let mut shared = self.lock();
        shared.checkpoint.in_flight.retain(|c| c.label != label);
        shared
            .checkpoint
            .searches
            .insert(label.to_string(), completed.clone());
        shared.log.finish(i).map_err(|source| MapleError::Io {
            path: self
                .checkpoint_path
                .with_file_name("log.jsonl")
                .display()
                .to_string(),
            source,
        })?;
        shared.save(&self.checkpoint_path, &self.labels, self.clock)
    }
}

/// The error of search `label` failing.
fn search_err(label: &str) -> impl Fn(SearchError) -> MapleError + '_ {
    move |source| MapleError::Search {
        search: label.to_string(),
        source,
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

/// Hands one line per iteration to the batch's log and reports progress.
struct SearchLog<'b, 'c, 'r> {
    index: usize,
    label: &'b str,
    batch: &'c Batch<'c, 'r>,
}

impl Observer for SearchLog<'_, '_, '_> {
    fn observe(
        &mut self,
        record: &IterRecord,
        _: &dyn Optimizer,
        _: &dyn Problem,
    ) -> Result<(), SearchError> {
        if self.batch.failed.load(Ordering::Relaxed) {
            return Err(SearchError::Observer(STOPPED.into()));
        }
        self.batch.report(|r| r.iteration(self.label, record));
        let line = search_log::line(self.label, record).map_err(SearchError::Observer)?;
        let mut shared = self.batch.lock();
        let path = self.batch.checkpoint_path.with_file_name("log.jsonl");
        shared
            .log
            .push(self.index, &line)
            .map_err(|e| SearchError::Observer(format!("cannot write {}: {e}", path.display())))
    }
}

/// Hands the search's state to the batch's checkpoint, and writes the file
/// when `checkpoint_secs` have passed since it was last written.
struct CheckpointSaver<'b, 'c, 'r> {
    label: &'b str,
    batch: &'c Batch<'c, 'r>,
    snapshots: &'c RefCell<Vec<PolicySnapshot>>,
}

impl Checkpointer for CheckpointSaver<'_, '_, '_> {
    fn save(&mut self, state: SearchState<'_>) -> Result<(), SearchError> {
        let path = &self.batch.checkpoint_path;
        let fail = |detail: String| {
            SearchError::Observer(format!("checkpoint {}: {detail}", path.display()))
        };
        if state.history.is_empty() {
            return Err(fail("no iteration to checkpoint".into()));
        }
        let problem = state
            .problem
            .and_then(|v| serde_json::from_value(v).ok())
            .ok_or_else(|| fail("the problem state cannot be saved".into()))?;
        let search = InProgress {
            label: self.label.to_string(),
            optimizer: state.optimizer,
            problem,
            history: state.history.to_vec(),
            snapshots: self.snapshots.borrow().clone(),
        };
        let mut shared = self.batch.lock();
        let in_flight = &mut shared.checkpoint.in_flight;
        match in_flight.iter_mut().find(|c| c.label == self.label) {
            Some(slot) => *slot = search,
            None => in_flight.push(search),
        }
        if shared.last_write.elapsed() >= self.batch.checkpoint_every {
            shared
                .save(path, &self.batch.labels, self.batch.clock)
                .map_err(|e| fail(e.to_string()))?;
        }
        Ok(())
    }
}
