//! The MPI side: start-up, rank 0's runner, the workers' serve loop, shut-down.
//!
//! Rank 0 splits a batch of n episodes into contiguous ranges, range r =
//! [r·n/R, (r+1)·n/R) for R ranks, sends ranges 1..R out, runs range 0 on its
//! own rayon pool, then gathers the other ranges and concatenates them in rank
//! order, which is episode order. Waiting is polling with short sleeps
//! (`MPI_Improbe`/`MPI_Test`), never a blocking call, so an idle rank does not
//! spin a core and a silent rank is noticed: when rank r has not taken its
//! batch or answered within the timeout (`MAPLE_MPI_TIMEOUT_SECS`, default
//! [`DEFAULT_TIMEOUT_SECS`]), rank 0 prints an error naming rank r and aborts
//! the job (`MPI_Abort`). A rank that dies is reported by the launcher at once
//! (OpenMPI: "mpirun noticed that process rank r … exited on signal …"). Rank 0
//! writes checkpoints atomically between iterations, never during a batch, so
//! the last one is whole either way.
//!
//! MPI is process-wide by nature (one `MPI_Init` per process), so the cluster's
//! size and settings live in one `OnceLock`, set once by [`Cluster::start`].

use super::env_source::{EnvSource, PluginFile};
use super::wire::{self, BatchMsg, BatchMsgRef, ResultMsg, TAG_BATCH, TAG_RESULT, TAG_STOP};
use maple_core::env::{EnvError, EnvFactory};
use maple_core::runner::{
    EpisodeBatch, EpisodeResult, EpisodeRunner, Task, TaskSet, WithRunner, run_local,
};
use mpi::Threading;
use mpi::point_to_point::{Destination, MatchedReceiveVec, Source};
use mpi::topology::{Communicator, SimpleCommunicator};
use std::collections::HashMap;
use std::io::Write as _;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

/// Seconds rank 0 waits for a rank to take its batch and to answer.
pub const DEFAULT_TIMEOUT_SECS: f64 = 600.0;

/// Settings of the job, fixed at start-up (rank 0 only).
#[derive(Debug)]
struct Job {
    size: usize,
    timeout: Duration,
    /// Batch log (`MAPLE_MPI_STATS=FILE`): one CSV line per distributed batch.
    stats: Option<Mutex<std::fs::File>>,
}

static JOB: OnceLock<Job> = OnceLock::new();
/// One distributed batch at a time (MPI_THREAD_SERIALIZED); a batch started
/// while another is in flight on another thread runs locally (same bits).
static IN_FLIGHT: Mutex<()> = Mutex::new(());
static BATCH_ID: AtomicU64 = AtomicU64::new(0);
/// Whether the note on batches run locally was printed (once per process).
static SAID_LOCAL: AtomicBool = AtomicBool::new(false);

/// This process's place in the job; dropping it finalises MPI.
pub struct Cluster {
    universe: Option<mpi::environment::Universe>,
    rank: usize,
    size: usize,
}

impl Cluster {
    /// Initialise MPI when a launcher started this process (else a cluster of one
    /// that never touches MPI). Reads `MAPLE_MPI_TIMEOUT_SECS` and `MAPLE_MPI_STATS`.
    pub fn start() -> anyhow::Result<Cluster> {
        if super::launcher::launched_size().is_none() {
            return Ok(Cluster {
                universe: None,
                rank: 0,
                size: 1,
            });
        }
        let timeout = match std::env::var("MAPLE_MPI_TIMEOUT_SECS") {
            Err(_) => DEFAULT_TIMEOUT_SECS,
            Ok(s) => match s.trim().parse::<f64>() {
                Ok(t) if t > 0.0 && t <= 1e6 => t,
                _ => anyhow::bail!(
                    "MAPLE_MPI_TIMEOUT_SECS must be a number of seconds in (0, 1000000], got `{s}`"
                ),
            },
        };
        let (universe, level) = mpi::initialize_with_threading(Threading::Serialized)
            .ok_or_else(|| anyhow::anyhow!("MPI was already initialised"))?;
        let world = universe.world();
        let (rank, size) = (world.rank() as usize, world.size() as usize);
        if level < Threading::Serialized && size > 1 {
            anyhow::bail!("this MPI library offers thread level {level:?}; maple needs Serialized");
        }
        if rank == 0 && size > 1 {
            let stats = match std::env::var_os("MAPLE_MPI_STATS") {
                None => None,
                Some(p) => {
                    let mut f = std::fs::File::create(&p).map_err(|e| {
                        anyhow::anyhow!(
                            "cannot create MAPLE_MPI_STATS file {}: {e}",
                            p.to_string_lossy()
                        )
                    })?;
                    writeln!(
                        f,
                        "ranks,threads,episodes,steps,bytes_out,bytes_in,send_us,local_us,gather_us,total_us"
                    )?;
                    Some(Mutex::new(f))
                }
            };
            let _ = JOB.set(Job {
                size,
                timeout: Duration::from_secs_f64(timeout),
                stats,
            });
        }
        Ok(Cluster {
            universe: Some(universe),
            rank,
            size,
        })
    }

    /// True on every rank but 0: serve batches instead of running the command.
    pub fn is_worker(&self) -> bool {
        self.rank != 0
    }

    /// A worker's life: load the plugins, serve batches until rank 0 says stop.
    /// Writes nothing anywhere; errors go back to rank 0 in the answers.
    pub fn serve(self, plugins: &crate::plugins::PluginArgs) {
        let registry = crate::plugins::registry(plugins).map_err(|e| format!("{e:#}"));
        let mut worker = Worker {
            registry,
            trust_recorded: plugins.trust_recorded_plugins,
            factories: HashMap::new(),
            sets: HashMap::new(),
            pools: HashMap::new(),
        };
        let world = SimpleCommunicator::world();
        let root = world.process_at_rank(0);
        let mut wait = Backoff::new();
        loop {
            let Some(probed) = root.immediate_matched_probe() else {
                wait.pause();
                continue;
            };
            wait.reset();
            let (bytes, status) = probed.matched_receive_vec::<u8>();
            if status.tag() == TAG_STOP {
                break;
            }
            if status.tag() != TAG_BATCH {
                continue;
            }
            let reply = worker.answer(&bytes);
            let bytes = wire::encode(&reply).unwrap_or_else(|e| {
                wire::encode(&ResultMsg {
                    id: reply.id,
                    results: Err(e),
                })
                .unwrap_or_default()
            });
            send_polling(&world, 0, &bytes, TAG_RESULT);
        }
        drop(self);
    }

    /// Rank 0 at the end of the command: tell every worker to stop (then MPI is
    /// finalised when the cluster drops).
    pub fn finish(self) {
        if self.universe.is_some() && self.rank == 0 {
            let world = SimpleCommunicator::world();
            for r in 1..self.size {
                world
                    .process_at_rank(r as i32)
                    .send_with_tag(&[0u8; 0][..], TAG_STOP);
            }
        }
        drop(self);
    }
}

/// True on rank 0 of a job of several ranks (after [`Cluster::start`]).
pub fn is_root_of_many() -> bool {
    JOB.get().is_some()
}

/// `factory` with batches spread over the ranks when this is rank 0 of several
/// (a [`WithRunner`]: its task sets run their batches on the MPI ranks).
pub fn attach_runner(factory: Arc<dyn EnvFactory>, source: EnvSource) -> Arc<dyn EnvFactory> {
    if JOB.get().is_none() {
        return factory;
    }
    let runner: Arc<dyn EpisodeRunner> = Arc::new(MpiRunner { source });
    Arc::new(WithRunner::new(factory, runner))
}

/// Rank 0's runner for one env source.
struct MpiRunner {
    source: EnvSource,
}

impl EpisodeRunner for MpiRunner {
    fn name(&self) -> String {
        format!("mpi:{}", JOB.get().map_or(1, |j| j.size))
    }

    fn run(&self, tasks: &TaskSet, batch: &EpisodeBatch) -> Result<Vec<EpisodeResult>, EnvError> {
        let Some(job) = JOB.get() else {
            return run_local(tasks, batch);
        };
        // A poisoned lock only means another batch panicked; the MPI state is unchanged.
        let Ok(_guard) = IN_FLIGHT.try_lock() else {
            if !SAID_LOCAL.swap(true, Ordering::Relaxed) {
                eprintln!(
                    "note: searches run side by side and MPI takes one batch at a time: a batch \
                     that starts while another is on the ranks runs on rank 0's threads (the same \
                     bits); --schedule one-at-a-time sends every batch to the ranks"
                );
            }
            return run_local(tasks, batch);
        };
        let t0 = Instant::now();
        let n = batch.jobs.len();
        let r_count = job.size;
        let range = |r: usize| r * n / r_count..(r + 1) * n / r_count;
        let id = BATCH_ID.fetch_add(1, Ordering::Relaxed);
        let threads = rayon::current_num_threads();
        let world = SimpleCommunicator::world();
        // Ranges 1..R out; a rank with an empty range gets nothing.
        let mut bytes_out = 0usize;
        let mut sent = Vec::new();
        for r in 1..r_count {
            if range(r).is_empty() {
                continue;
            }
            let bytes = wire::encode(&BatchMsgRef {
                id,
                env: &self.source,
                threads,
                tasks: tasks.tasks(),
                batch: &batch.slice(range(r)),
            })
            .map_err(EnvError::Distributed)?;
            bytes_out += bytes.len();
            sent.push((r, bytes));
        }
        let deadline = t0 + job.timeout;
        send_all_polling(&world, &sent, (deadline, job.timeout));
        let t_sent = Instant::now();
        let mut results = run_local(tasks, &batch.slice(range(0)))?;
        let t_local = Instant::now();
        // Gather in rank order: ranges are contiguous, so this is episode order.
        let mut bytes_in = 0usize;
        let mut wait = Backoff::new();
        for (r, _) in &sent {
            let rank = world.process_at_rank(*r as i32);
            let (bytes, _) = loop {
                if let Some(probed) = rank.immediate_matched_probe_with_tag(TAG_RESULT) {
                    wait.reset();
                    break probed.matched_receive_vec::<u8>();
                }
                if Instant::now() > deadline {
                    die(*r, "sent no result for its batch", job.timeout);
                }
                wait.pause();
            };
            bytes_in += bytes.len();
            let msg: ResultMsg = wire::decode(&bytes, "a batch result")
                .map_err(|e| EnvError::Distributed(format!("rank {r}: {e}")))?;
            let part = msg
                .results
                .map_err(|e| EnvError::Distributed(format!("rank {r}: {e}")))?;
            if msg.id != id {
                return Err(EnvError::Distributed(format!(
                    "rank {r} answered batch {} when batch {id} was asked",
                    msg.id
                )));
            }
            if part.len() != range(*r).len() {
                return Err(EnvError::Distributed(format!(
                    "rank {r} returned {} results for {} episodes",
                    part.len(),
                    range(*r).len()
                )));
            }
            results.extend(part);
        }
        if let Some(f) = &job.stats {
            let us = |a: Instant, b: Instant| b.duration_since(a).as_micros();
            let t_end = Instant::now();
            let steps: u64 = results.iter().map(|r| r.outcome.steps).sum();
            if let Ok(mut f) = f.lock() {
                let _ = writeln!(
                    f,
                    "{r_count},{threads},{n},{steps},{bytes_out},{bytes_in},{},{},{},{}",
                    us(t0, t_sent),
                    us(t_sent, t_local),
                    us(t_local, t_end),
                    us(t0, t_end)
                );
            }
        }
        Ok(results)
    }
}

/// End the job because rank `r` stopped answering: the message names the rank
/// and the timeout, then every rank is stopped.
fn die(r: usize, what: &str, timeout: Duration) -> ! {
    eprintln!(
        "error: MPI rank {r} {what} within {:.0} s: it died or hangs; ending the job \
         (the last checkpoint is whole: continue with --resume, on any number of ranks; \
         the timeout is MAPLE_MPI_TIMEOUT_SECS)",
        timeout.as_secs_f64()
    );
    SimpleCommunicator::world().abort(3)
}

/// A worker's answer to rank 0, polling for completion with short sleeps (an
/// idle wait spins no core). No deadline: rank 0 watches its own.
fn send_polling(world: &SimpleCommunicator, to: usize, bytes: &[u8], tag: i32) {
    let dest = world.process_at_rank(to as i32);
    mpi::request::scope(|scope| {
        let mut req = dest.immediate_send_with_tag(scope, bytes, tag);
        let mut wait = Backoff::new();
        while let Err(r) = req.test() {
            req = r;
            wait.pause();
        }
    });
}

/// Send every rank its batch at once (all sends posted, then polled
/// together: the ranks take their batches in parallel, not one after the
/// other); a rank that has not taken its batch by the deadline ends the job.
fn send_all_polling(
    world: &SimpleCommunicator,
    sent: &[(usize, Vec<u8>)],
    (deadline, timeout): (Instant, Duration),
) {
    mpi::request::scope(|scope| {
        let mut pending: Vec<_> = sent
            .iter()
            .map(|(r, bytes)| {
                let req = world.process_at_rank(*r as i32).immediate_send_with_tag(
                    scope,
                    &bytes[..],
                    TAG_BATCH,
                );
                (*r, Some(req))
            })
            .collect();
        let mut wait = Backoff::new();
        loop {
            for (_, slot) in pending.iter_mut() {
                if let Some(req) = slot.take() {
                    *slot = req.test().err();
                }
            }
            let Some(&(r, _)) = pending.iter().find(|(_, slot)| slot.is_some()) else {
                return;
            };
            if Instant::now() > deadline {
                // Aborting inside the scope: no request is dropped unfinished.
                die(r, "did not take its batch", timeout);
            }
            wait.pause();
        }
    });
}

/// Sleeps that grow from a few µs to [`Backoff::MAX`] while nothing arrives.
struct Backoff(Duration);

impl Backoff {
    const MAX: Duration = Duration::from_micros(200);
    fn new() -> Self {
        Backoff(Duration::from_micros(2))
    }
    fn reset(&mut self) {
        self.0 = Duration::from_micros(2);
    }
    fn pause(&mut self) {
        std::thread::sleep(self.0);
        self.0 = (self.0 * 2).min(Self::MAX);
    }
}

/// A worker rank's caches: factories by env source, task sets (with their env
/// pools) by content, rayon pools by size.
struct Worker {
    registry: Result<maple_env_host::Registry, String>,
    /// `--trust-recorded-plugins`: load rank 0's plugin file when this rank
    /// has no plugin of the env (else it is refused, see `load_plugin_of`).
    trust_recorded: bool,
    factories: HashMap<Vec<u8>, Arc<dyn EnvFactory>>,
    sets: HashMap<Vec<u8>, Arc<TaskSet>>,
    pools: HashMap<usize, rayon::ThreadPool>,
}

impl Worker {
    /// Task sets kept with their envs; past this the cache starts over.
    const MAX_SETS: usize = 64;
    /// Rayon threads a worker starts at most (rank 0 asks for its own count).
    const MAX_THREADS: usize = 1024;

    fn answer(&mut self, bytes: &[u8]) -> ResultMsg {
        let msg: BatchMsg = match wire::decode(bytes, "a batch") {
            Ok(m) => m,
            Err(e) => {
                return ResultMsg {
                    id: u64::MAX,
                    results: Err(e),
                };
            }
        };
        let id = msg.id;
        // Rank 0 names the rank when it prints the error.
        let results = self.run(msg);
        ResultMsg { id, results }
    }

    fn run(&mut self, msg: BatchMsg) -> Result<Vec<EpisodeResult>, String> {
        let set = self.task_set(&msg.env, msg.tasks)?;
        let threads = msg.threads.clamp(1, Self::MAX_THREADS);
        let pool = match self.pools.entry(threads) {
            std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::hash_map::Entry::Vacant(e) => e.insert(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .map_err(|e| format!("cannot start {threads} worker threads: {e}"))?,
            ),
        };
        pool.install(|| run_local(&set, &msg.batch))
            .map_err(|e| e.to_string())
    }

    /// Make env `id` come from the file rank 0 takes it from, and refuse a
    /// plugin whose bytes differ from rank 0's. When no plugin of this rank
    /// provides `id` (rank 0 took it from a run folder's plugins.json), the
    /// file a message names is no licence: it is loaded only with
    /// `--trust-recorded-plugins`, as rank 0 would.
    fn load_plugin_of(&mut self, id: &str, file: &PluginFile) -> Result<(), String> {
        let registry = self.registry.as_mut().map_err(|e| e.clone())?;
        let loaded = registry.envs().into_iter().find(|e| e.spec.id == id);
        let path = match &loaded {
            Some(e) => e.plugin_path.clone(),
            None if !self.trust_recorded => {
                return Err(format!(
                    "env {id} comes from rank 0's plugin {}, which no plugin of this rank is: {}",
                    file.path.display(),
                    crate::plugins::not_named(&file.path, "rank 0")
                ));
            }
            None => file.path.clone(),
        };
        let checksum = crate::plugins::file_checksum(&path).map_err(|e| {
            format!(
                "cannot check plugin {} against rank 0's {} for env {id} ({e:#}); every rank \
                 needs rank 0's plugin at the same path",
                path.display(),
                file.path.display()
            )
        })?;
        if checksum != file.checksum {
            return Err(format!(
                "env {id}: this rank's plugin {} (checksum {checksum}) differs from rank 0's {} \
                 (checksum {}); every rank must load the same build",
                path.display(),
                file.path.display(),
                file.checksum
            ));
        }
        if loaded.is_none() {
            registry
                .add_path(&file.path)
                .map_err(|e| format!("loading rank 0's plugin {}: {e}", file.path.display()))?;
        }
        Ok(())
    }

    fn task_set(&mut self, env: &EnvSource, tasks: Vec<Task>) -> Result<Arc<TaskSet>, String> {
        let env_key = wire::encode(env)?;
        let factory = match self.factories.get(&env_key) {
            Some(f) => f.clone(),
            None => {
                if let Some(file) = &env.plugin {
                    self.load_plugin_of(&env.id, file)?;
                }
                let registry = self.registry.as_ref().map_err(Clone::clone)?;
                let f = registry
                    .factory_with_options(
                        &env.id,
                        env.options.as_deref(),
                        env.spec_override.clone(),
                    )
                    .map_err(|e| e.to_string())?;
                self.factories.insert(env_key.clone(), f.clone());
                f
            }
        };
        let mut key = env_key;
        key.extend(wire::encode(&tasks)?);
        if let Some(s) = self.sets.get(&key) {
            return Ok(s.clone());
        }
        if self.sets.len() >= Self::MAX_SETS {
            self.sets.clear();
        }
        let set = Arc::new(TaskSet::new(factory, tasks));
        self.sets.insert(key, set.clone());
        Ok(set)
    }
}
