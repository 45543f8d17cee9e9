//! The cells of an experiment: one training run folder per (method, optimizer,
//! seed, setting), each trained through `maple train`'s own path
//! ([`crate::train::train_in`] and [`crate::run_folder::write_run_folder`]),
//! each resumable, each scored on the same unseen test tasks.
//!
//! A cell folder `OUT/runs/<name>/` is a run folder like any other
//! (`maple reuse --run` reads it). On a rerun, a finished cell (its
//! `summary.json` exists) is read back instead of trained; an interrupted one
//! resumes from its `checkpoint.json`; the test score (`test_score.json`) is
//! kept while the test tasks are the same. Everything a report shows is read
//! from those files, so a rerun of a finished experiment writes the same bytes.

use crate::config::RunConfig;
use crate::optimizers::OptimizerName;
use crate::plugins::PluginArgs;
use anyhow::{Context, bail};
use maple_core::maple::{MetaPolicy, Method};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// At most this many seeds, methods × optimizers × settings are bounded by it too.
pub(crate) const MAX_SEEDS: usize = 1_000;

/// A method's name where its meta-policy is reused: Single's reuse is the
/// Neighbor baseline (the policy of the nearest training task).
pub(crate) fn reuse_label(m: Method) -> String {
    m.reuse_name().to_string()
}

/// One training run of an experiment.
#[derive(Debug, Clone)]
pub(crate) struct Cell {
    /// Its complete settings (written to the cell's `config.json`).
    pub cfg: RunConfig,
    /// Its folder name under `OUT/runs/`.
    pub name: String,
}

impl Cell {
    /// The cell of `base` with these method, optimizer and seed (depth and
    /// train_tasks as in `base`).
    pub fn new(base: &RunConfig, method: Method, optimizer: OptimizerName, seed: u64) -> Self {
        let cfg = RunConfig {
            method,
            optimizer,
            seed,
            ..base.clone()
        };
        let name = format!(
            "{method}-{optimizer}-N{}-m{}-s{seed}",
            cfg.depth, cfg.train_tasks
        );
        Self { cfg, name }
    }
}

/// The unseen tasks every cell is scored on, drawn once for the experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct TestTasks {
    /// Seed of the tasks (label below) and of the test episodes.
    pub seed: u64,
    /// The label of the tasks' child seeds (e.g. `compare-test-task`).
    pub label: String,
    /// Deterministic episodes per test task.
    pub episodes: usize,
    pub tasks: Vec<Vec<f64>>,
}

/// A cell's score on the test tasks (`test_score.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct TestScore {
    pub test: TestTasks,
    /// Return on each test task, in order.
    pub returns: Vec<f64>,
    /// The group whose policy ran on each test task, in order (MAPLE: Ψ's
    /// choice; Single/Neighbor: the nearest training task; one policy: 0).
    /// Absent from the files of builds before it was recorded.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub groups: Vec<usize>,
    pub mean_return: f64,
    /// Env steps of the scoring (MAPLE-R's prototype episodes included).
    pub env_steps: u64,
}

/// The fields of a run folder's `summary.json` that reports use.
#[derive(Debug, Clone, Deserialize)]
struct SummaryFile {
    /// K, the number of groups (absent from summaries of older runs).
    #[serde(default)]
    k: Option<usize>,
    mean_return_per_iteration: Vec<f64>,
    env_steps_per_iteration: Vec<u64>,
    /// The iteration of each point (absent: one point per iteration).
    #[serde(default)]
    curve_iterations: Option<Vec<u64>>,
    mean_train_return: f64,
    env_steps: u64,
    wall_time: f64,
}

/// What a cell gave: its training curve, final returns and cost.
#[derive(Debug, Clone)]
pub(crate) struct CellData {
    /// (iteration, env steps of the whole run so far, deterministic return of
    /// the current solutions, mean over training tasks) per iteration.
    pub curve: Vec<(u64, u64, f64)>,
    /// The meta-policy's final mean return over the training tasks.
    pub train_return: f64,
    /// Env steps of the whole run (trails, reward matrix, policies, final evaluation).
    pub env_steps: u64,
    /// Seconds of training (summed over the sessions of a resumed run).
    pub wall_s: f64,
    pub test: Option<TestScore>,
    /// K, the number of groups of the meta-policy (`summary.json`).
    pub k: Option<usize>,
    /// The training tasks with their final returns (`train_tasks.csv`).
    pub train_tasks: Vec<TrainTask>,
}

/// One training task of a cell as `train_tasks.csv` holds it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct TrainTask {
    /// The task parameters, as written (shortest round-trip decimals).
    pub params: Vec<String>,
    /// Its group (empty for methods without groups).
    pub group: String,
    /// The meta-policy's final deterministic return on it.
    pub ret: f64,
}

/// The training tasks of the run folder `dir` (`train_tasks.csv`: task, the
/// parameters, group, train_return).
pub(crate) fn read_train_tasks(dir: &Path) -> anyhow::Result<Vec<TrainTask>> {
    let path = dir.join("train_tasks.csv");
    let mut reader =
        csv::Reader::from_path(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let width = reader
        .headers()
        .with_context(|| format!("{} is malformed", path.display()))?
        .len();
    anyhow::ensure!(
        width >= 3,
        "{} is malformed: fewer than 3 columns",
        path.display()
    );
    let mut out = Vec::new();
    for (i, row) in reader.records().enumerate() {
        let row = row.with_context(|| format!("{} is malformed", path.display()))?;
        let bad = || anyhow::anyhow!("{} is malformed at row {}", path.display(), i + 1);
        if row.len() != width {
            return Err(bad());
        }
        let ret: f64 = row[width - 1].parse().map_err(|_| bad())?;
        out.push(TrainTask {
            params: (1..width - 2).map(|j| row[j].to_string()).collect(),
            group: row[width - 2].to_string(),
            ret,
        });
    }
    Ok(out)
}

/// A cell and what became of it.
#[derive(Debug, Clone)]
pub(crate) struct CellResult {
    pub cell: Cell,
    /// The data, or why the library refuses this combination.
    pub outcome: Result<CellData, String>,
}

/// An output folder of cells (under `runs/`), and how they run: the cells of
/// one experiment or `bench compare` command.
pub(crate) struct CellFolder {
    pub out: PathBuf,
    /// The command whose folder `out` is (its marker, see [`crate::run_folder::claim`]).
    pub owner: &'static crate::run_folder::Owner,
    pub plugins: PluginArgs,
    /// Worker threads (0 = one per core); results do not depend on it.
    pub threads: usize,
}

impl CellFolder {
    fn runs_dir(&self) -> PathBuf {
        self.out.join("runs")
    }

    /// Check every cell before the first write (settings, env, existing
    /// folders), then train or read back each in order and score it on `test`.
    /// A combination the library refuses becomes a result with its reason.
    pub fn run(&self, cells: &[Cell], test: Option<&TestTasks>) -> anyhow::Result<Vec<CellResult>> {
        crate::run_folder::check_out(&self.out, self.owner, "--out")?;
        let registry = self.registry(cells)?;
        // Settings errors that are not about one combination end the command.
        let mut checked_optimizers = Vec::new();
        for c in cells {
            if !checked_optimizers.contains(&c.cfg.optimizer) {
                let probe = RunConfig {
                    method: Method::MapleP,
                    ..c.cfg.clone()
                };
                probe.resolve()?;
                probe.factory(&registry)?;
                checked_optimizers.push(c.cfg.optimizer);
            }
        }
        let refused: Vec<Option<String>> = cells
            .iter()
            .map(|c| c.cfg.resolve().err().map(|e| format!("{e:#}")))
            .collect();
        for (c, r) in cells.iter().zip(&refused) {
            if r.is_none() {
                self.check_settings(c, &registry)?;
                self.check_existing(c)?;
            }
        }
        crate::run_folder::claim(&self.out, self.owner, "--out")?;
        std::fs::create_dir_all(self.runs_dir())
            .with_context(|| format!("cannot create {}", self.runs_dir().display()))?;
        let pool = crate::limits::thread_pool("--threads", self.threads)?;

        let n = cells.len();
        let mut results = Vec::with_capacity(n);
        for (i, (c, r)) in cells.iter().zip(refused).enumerate() {
            let tag = format!("[{}/{n}] {}", i + 1, c.name);
            let outcome = match r {
                Some(reason) => {
                    eprintln!("{tag}: refused by the library, skipped: {reason}");
                    Err(reason)
                }
                None => Ok(self.run_cell(c, &tag, &registry, &pool, test)?),
            };
            results.push(CellResult {
                cell: c.clone(),
                outcome,
            });
        }
        Ok(results)
    }

    /// The plugins of the command, and the recorded plugins of the cells
    /// started earlier checked against their checksums (a recorded plugin no
    /// loaded one provides is refused unless `--trust-recorded-plugins`: see
    /// [`crate::plugins::add_recorded`]).
    pub fn registry(&self, cells: &[Cell]) -> anyhow::Result<maple_env_host::Registry> {
        let mut registry = crate::plugins::registry(&self.plugins)?;
        for c in cells {
            let dir = self.runs_dir().join(&c.name);
            crate::plugins::add_recorded(&mut registry, &dir, &self.plugins)?;
        }
        Ok(registry)
    }

    /// The trainer's checks of the cell's settings (sizes, tables, the task
    /// distribution: [`maple_core::maple::check_config`]), run before
    /// anything is written.
    fn check_settings(&self, c: &Cell, registry: &maple_env_host::Registry) -> anyhow::Result<()> {
        let resolved = c.cfg.resolve()?;
        let factory = c.cfg.factory(registry)?;
        let distribution = c.cfg.distribution(factory.spec())?;
        maple_core::maple::check_config(&resolved.maple, factory.spec(), &distribution)
            .with_context(|| format!("the settings of cell {}", c.name))?;
        Ok(())
    }

    /// A cell folder that exists must hold a run of the same settings. A run
    /// that kept snapshots also serves a command that asks for none:
    /// snapshots leave training unchanged (test
    /// `snapshots_leave_training_unchanged_and_the_last_is_the_meta_policy`),
    /// so Q1, Q3 and Q4 read back the cells Q2 trained in the same folder.
    fn check_existing(&self, c: &Cell) -> anyhow::Result<()> {
        let dir = self.runs_dir().join(&c.name);
        let path = dir.join("config.json");
        if !path.exists() {
            return Ok(());
        }
        let mut stored = RunConfig::load_json(&path)?;
        stored.threads = c.cfg.threads;
        stored.tensorboard = c.cfg.tensorboard;
        if c.cfg.snapshot_every == 0 {
            stored.snapshot_every = 0;
        }
        if stored != c.cfg {
            bail!(
                "{} holds a run with other settings than this command's (compare its config.json); \
                 choose another --out or remove that folder",
                dir.display()
            );
        }
        Ok(())
    }

    fn run_cell(
        &self,
        c: &Cell,
        tag: &str,
        registry: &maple_env_host::Registry,
        pool: &rayon::ThreadPool,
        test: Option<&TestTasks>,
    ) -> anyhow::Result<CellData> {
        let dir = self.runs_dir().join(&c.name);
        let summary_path = dir.join("summary.json");
        let factory = c.cfg.factory(registry)?;
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        let _lock = crate::run_lock::RunLock::acquire(&dir)?;
        if summary_path.exists() {
            eprintln!("{tag}: finished earlier, read back");
        } else {
            let resuming = dir.join("checkpoint.json").exists();
            if resuming {
                eprintln!("{tag}: resuming from its checkpoint");
            } else {
                eprintln!("{tag}: training");
                std::fs::create_dir_all(&dir)
                    .with_context(|| format!("cannot create {}", dir.display()))?;
                let _ = std::fs::remove_file(dir.join("log.jsonl"));
                crate::text_file::write(
                    &dir.join("config.json"),
                    &serde_json::to_string_pretty(&c.cfg)?,
                )?;
                crate::plugins::PluginRecord::of(registry, &c.cfg.env)?.write(&dir)?;
            }
            let resolved = c.cfg.resolve()?;
            let distribution = c.cfg.distribution(factory.spec())?;
            let (outcome, wall) = crate::train::train_in(
                &c.cfg,
                &resolved,
                factory.clone(),
                distribution,
                &dir,
                crate::train::Session {
                    resuming,
                    tensorboard: c.cfg.tensorboard,
                },
                pool,
            )
            .with_context(|| format!("training {}", dir.display()))?;
            crate::run_folder::write_run_folder(&dir, &c.cfg, &outcome, wall)?;
        }
        let text = crate::run_folder::read_summary(&summary_path)?;
        let s: SummaryFile = serde_json::from_str(&text)
            .with_context(|| format!("{} is malformed", summary_path.display()))?;
        let curve = s
            .mean_return_per_iteration
            .iter()
            .zip(&s.env_steps_per_iteration)
            .enumerate()
            .map(|(t, (r, e))| {
                let it = s
                    .curve_iterations
                    .as_ref()
                    .and_then(|v| v.get(t).copied())
                    .unwrap_or(t as u64 + 1);
                (it, *e, *r)
            })
            .collect();
        let test = match test {
            Some(t) => Some(score(&dir, t, factory, pool)?),
            None => None,
        };
        let data = CellData {
            curve,
            train_return: s.mean_train_return,
            env_steps: s.env_steps,
            wall_s: s.wall_time,
            test,
            k: s.k,
            train_tasks: read_train_tasks(&dir)?,
        };
        eprintln!(
            "{tag}: train return {:.2}{}, {} env steps, {:.1} s",
            data.train_return,
            data.test.as_ref().map_or(String::new(), |t| format!(
                ", test return {:.2}",
                t.mean_return
            )),
            data.env_steps,
            data.wall_s
        );
        Ok(data)
    }
}

/// The cell's score on `test`, from `test_score.json` if it was computed on
/// the same tasks, else by [`maple_core::maple::reuse`] (and saved).
fn score(
    dir: &Path,
    test: &TestTasks,
    factory: std::sync::Arc<dyn maple_core::env::EnvFactory>,
    pool: &rayon::ThreadPool,
) -> anyhow::Result<TestScore> {
    let path = dir.join("test_score.json");
    if let Ok(text) = std::fs::read_to_string(&path)
        && let Ok(s) = serde_json::from_str::<TestScore>(&text)
        && s.test == *test
    {
        return Ok(s);
    }
    let meta = MetaPolicy::load(&dir.join("meta_policy.json"))?;
    let (results, env_steps) = pool.install(|| {
        maple_core::maple::reuse(&meta, factory, &test.tasks, test.episodes, test.seed)
    })?;
    let returns: Vec<f64> = results.iter().map(|r| r.ret).collect();
    let s = TestScore {
        test: test.clone(),
        mean_return: crate::stats::mean(&returns),
        returns,
        groups: results.iter().map(|r| r.group).collect(),
        env_steps,
    };
    crate::text_file::write(&path, &serde_json::to_string_pretty(&s)?)?;
    Ok(s)
}

/// Draw the `k` unseen test tasks of an experiment from the env's task
/// distribution (that of `base`, `[[task_params]]` included).
pub(crate) fn draw_test_tasks(
    base: &RunConfig,
    plugins: &PluginArgs,
    k: usize,
    seed: u64,
    label: &str,
    episodes: usize,
) -> anyhow::Result<TestTasks> {
    crate::limits::check_range("--test-tasks", k, crate::limits::TEST_TASKS)?;
    crate::limits::check_range("--test-episodes", episodes, crate::limits::EPISODES)?;
    let registry = crate::plugins::registry(plugins)?;
    let factory = base.factory(&registry)?;
    let tasks = base
        .distribution(factory.spec())?
        .sample_tasks(k, seed, label)?;
    Ok(TestTasks {
        seed,
        label: label.into(),
        episodes,
        tasks,
    })
}

/// Seeds as given, refused when empty, repeated or too many.
pub(crate) fn check_seeds(seeds: &[u64]) -> anyhow::Result<()> {
    anyhow::ensure!(!seeds.is_empty(), "--seeds must name at least one seed");
    anyhow::ensure!(
        seeds.len() <= MAX_SEEDS,
        "--seeds names {} seeds, at most {MAX_SEEDS} are allowed",
        seeds.len()
    );
    for (i, s) in seeds.iter().enumerate() {
        if seeds[..i].contains(s) {
            bail!("--seeds names seed {s} twice");
        }
    }
    Ok(())
}

/// `items` without repeats, in order of first appearance; refused when empty.
pub(crate) fn distinct<T: PartialEq + Copy>(items: &[T], flag: &str) -> anyhow::Result<Vec<T>> {
    anyhow::ensure!(!items.is_empty(), "{flag} must name at least one value");
    let mut out = Vec::new();
    for &x in items {
        if !out.contains(&x) {
            out.push(x);
        }
    }
    Ok(out)
}

/// The optimizers and seeds of a command that runs a grid of cells
/// (`experiment`, `bench compare`, `bench learning`): one definition, so one
/// default order everywhere.
#[derive(clap::Args)]
pub struct GridArgs {
    /// Comma-separated optimizers.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "trpo,cmaes,racos"
    )]
    pub optimizers: Vec<OptimizerName>,
    /// Comma-separated run seeds.
    #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
    pub seeds: Vec<u64>,
}

impl GridArgs {
    /// Refuse too many or repeated seeds and repeated optimizers; the optimizers.
    pub fn check(&self) -> anyhow::Result<Vec<OptimizerName>> {
        check_seeds(&self.seeds)?;
        distinct(&self.optimizers, "--optimizers")
    }
}

/// The unseen test tasks of a command that scores on them (Q2, Q3, `bench
/// compare`): drawn once and shared by every cell (and snapshot).
#[derive(clap::Args)]
pub struct TestTaskArgs {
    /// Unseen test tasks, drawn once and shared by every cell and snapshot.
    #[arg(long, default_value_t = 10)]
    pub test_tasks: usize,
    /// Seed of the test tasks and their episodes.
    #[arg(long, default_value_t = 1)]
    pub test_seed: u64,
    /// Deterministic episodes per test task.
    #[arg(long, default_value_t = 1)]
    pub test_episodes: usize,
}

impl TestTaskArgs {
    /// Draw the tasks from `base`'s distribution, seeded by `label` (each
    /// command has its own) and `--test-seed`.
    pub fn draw(
        &self,
        base: &RunConfig,
        plugins: &PluginArgs,
        label: &str,
    ) -> anyhow::Result<TestTasks> {
        draw_test_tasks(
            base,
            plugins,
            self.test_tasks,
            self.test_seed,
            label,
            self.test_episodes,
        )
    }

    /// Record them in a table's JSON header.
    pub fn record(&self, header: &mut serde_json::Value) {
        header["test_tasks"] = serde_json::json!(self.test_tasks);
        header["test_seed"] = serde_json::json!(self.test_seed);
        header["test_episodes"] = serde_json::json!(self.test_episodes);
    }
}

/// The names of the task parameters of `base`'s env.
pub(crate) fn param_names(
    base: &crate::config::RunConfig,
    plugins: &crate::plugins::PluginArgs,
) -> anyhow::Result<Vec<String>> {
    let registry = crate::plugins::registry(plugins)?;
    let factory = base.factory(&registry)?;
    Ok(factory
        .spec()
        .task_params
        .iter()
        .map(|p| p.name.clone())
        .collect())
}
