//! `maple experiment q4`: fine-tuning. The cells MAPLE-P, MAPLE-R, LSTM and
//! Single train as in Q1; then on every one of the experiment's unseen test
//! tasks a single-task search with the cell's optimizer starts from the
//! policy the cell's meta-policy picks (Single's: Neighbor), and from None (a
//! fresh policy, no training), and logs the deterministic return of its
//! current solution per fine-tune iteration (0 = the start). Curves are kept
//! per cell in `finetune.json`, one task at a time, so a killed run resumes
//! with the tasks it had finished (an interrupted fine-tune restarts; it is
//! deterministic). Files: `q4.csv`, `q4_per_task.csv` (the return on each
//! test task at each fine-tune iteration, the final return on each training
//! task), `q4_table.{csv,json,md}`,
//! `test_tasks.csv`, `q4_finetune` (SVG and PNG).

use super::cells::{self, Cell, CellData, TestTasks};
use super::common::{self, CommonArgs, TEST_LABEL};
use super::curves;
use super::per_task::{self, PerTaskCsv, Who};
use crate::config::RunConfig;
use crate::finetune::{Start, finetune_one, mean_curve};
use anyhow::Context;
use maple_core::maple::finetune::{FinetunePoint, WarmStart, fresh_start};
use maple_core::maple::{MetaPolicy, Method};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::process::ExitCode;

/// Q4: return against fine-tune iteration from each warm start.
#[derive(clap::Args)]
pub struct Q4Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Fine-tune iterations on each test task.
    #[arg(long, default_value_t = 10)]
    finetune_iterations: u64,
    /// Unseen test tasks, drawn once and shared by every cell.
    #[arg(long, default_value_t = 10)]
    test_tasks: usize,
    /// Seed of the test tasks, MAPLE-R's prototype episodes on them, and the fine-tunes.
    #[arg(long, default_value_t = 1)]
    test_seed: u64,
}

const METHODS: [Method; 4] = [Method::MapleP, Method::MapleR, Method::Lstm, Method::Single];

const COLUMN: &str = "finetune_return";
const MEANING: &str = "deterministic return of the fine-tune's current solution on fresh seeds, mean over the unseen test tasks, after this fine-tune iteration (0 = the warm start before any update); env_steps and wall_s: the fine-tune's so far, mean over tasks";

/// A cell's fine-tunes (`finetune.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Finetunes {
    test: TestTasks,
    optimizer: String,
    iterations: u64,
    /// CMA-ES's σ₀ of a fine-tune from the meta-policy (`None`: a fresh start
    /// or another optimizer). A file without it was written before warm
    /// starts had their own σ₀ and is fine-tuned again, not read back.
    #[serde(default)]
    warm_sigma0: Option<f64>,
    /// The fine-tunes from the meta-policy explore with its policies' trained
    /// log σ (TRPO, a meta-policy that keeps them); false: with `log_std_init`
    /// (σ 1), as in every file from before they were kept, which is read back
    /// only for a meta-policy that keeps none either.
    #[serde(default)]
    trained_std: bool,
    /// One curve per test task, in order (the first `curves.len()` tasks done).
    curves: Vec<Vec<FinetunePoint>>,
}

pub(super) fn run(a: Q4Args) -> anyhow::Result<ExitCode> {
    let c = &a.common;
    let (base, optimizers) = c.check()?;
    anyhow::ensure!(
        a.finetune_iterations <= crate::finetune::MAX_ITERATIONS,
        "--finetune-iterations must be at most {}, not {}",
        crate::finetune::MAX_ITERATIONS,
        a.finetune_iterations
    );
    let test = cells::draw_test_tasks(&base, &c.plugins, a.test_tasks, a.test_seed, TEST_LABEL, 1)?;
    let mut list = Vec::new();
    for &o in &optimizers {
        for m in METHODS {
            for &s in &c.grid.seeds {
                list.push(Cell::new(&base, m, o, s));
            }
        }
    }
    let folder = c.folder();
    let results = folder.run(&list, None)?;
    let registry = folder.registry(&list)?;
    let pool = crate::limits::thread_pool("--threads", base.threads)?;
    let runs = folder.out.join("runs");

    // (cell, start): None first for each optimizer and seed, then the trained cells.
    // The trained cell's data is None for a start from None.
    type Job<'r> = (Cell, Result<Option<&'r CellData>, String>, Start);
    let mut jobs: Vec<Job<'_>> = Vec::new();
    for &o in &optimizers {
        for &s in &c.grid.seeds {
            jobs.push((
                Cell::new(&base, Method::Untrained, o, s),
                Ok(None),
                Start::None,
            ));
        }
        for r in results.iter().filter(|r| r.cell.cfg.optimizer == o) {
            jobs.push((
                r.cell.clone(),
                r.outcome.as_ref().map(Some).map_err(Clone::clone),
                Start::Meta,
            ));
        }
    }
    let n = jobs.len();
    let names = super::cells::param_names(&base, &c.plugins)?;
    let mut per = PerTaskCsv::new(&names)?;
    let mut all = Vec::new();
    for (i, (cell, ok, start)) in jobs.iter().enumerate() {
        let tag = format!("[finetune {}/{n}] {}", i + 1, cell.name);
        let method = super::cells::reuse_label(cell.cfg.method);
        let k = ok.as_ref().ok().copied().flatten().and_then(|d| d.k);
        let points = match ok {
            Err(reason) => Err(reason.clone()),
            Ok(data) => {
                let curves = finetune_cell(
                    &runs.join(&cell.name),
                    &cell.cfg,
                    *start,
                    &test,
                    a.finetune_iterations,
                    &registry,
                    &pool,
                    &tag,
                )?;
                let who = Who {
                    experiment: "q4",
                    cfg: &cell.cfg,
                    method: &method,
                    k,
                };
                if let Some(d) = data {
                    per.train(&who, d)?;
                }
                write_per_task(&mut per, &who, &test, &curves)?;
                Ok(mean_curve(&curves)
                    .into_iter()
                    .map(|(t, steps, wall, ret)| curves::Point {
                        iteration: t,
                        env_steps: steps.round() as u64,
                        wall_s: Some(wall),
                        ret,
                    })
                    .collect())
            }
        };
        all.push(curves::SeedCurve {
            cfg: cell.cfg.clone(),
            method,
            k,
            points,
        });
    }
    per.write(&c.out.join(per_task::file_name("q4")))?;

    let names = super::cells::param_names(&base, &c.plugins)?;
    super::report::write_test_tasks(&c.out.join("test_tasks.csv"), &names, &test)?;
    curves::write_long(&c.out.join("q4.csv"), "q4", COLUMN, MEANING, &all)?;
    let scale = format!(
        "m = {}, N = {}, T ≤ {}, {} fine-tune iterations, {} unseen test tasks, {}",
        base.train_tasks,
        base.depth,
        base.iterations,
        a.finetune_iterations,
        a.test_tasks,
        super::report::seeds(c.grid.seeds.len())
    ) + &sigma0_note(&list)?;
    let mut header = common::header("q4", c, &base);
    header["finetune_iterations"] = serde_json::json!(a.finetune_iterations);
    header["test_tasks"] = serde_json::json!(a.test_tasks);
    header["test_seed"] = serde_json::json!(a.test_seed);
    let json = curves::write_table(
        &c.out.join("q4_table"),
        &format!(
            "Q4 on {}: fine-tuning, return at the start and at the last fine-tune iteration ({scale})",
            c.env
        ),
        header,
        &all,
    )?;
    curves::figure(
        &format!("Q4 on {}: fine-tuning on unseen tasks ({scale})", c.env),
        "fine-tune iteration",
        "test return (mean ± std over seeds)",
        &all,
    )
    .save(&c.out.join("q4_finetune"))?;
    c.finish(&json, "q4_table.md")
}

/// What a Q4 title says of CMA-ES's first step (empty without a CMA-ES cell):
/// a fine-tune from a meta-policy starts with the warm σ₀, one from None with
/// the fresh step, unless `[cmaes] sigma0` sets both; the curves' first
/// iterations depend on it (docs/results/LOG.md, "σ₀ of a warm-started CMA-ES").
fn sigma0_note(cells: &[Cell]) -> anyhow::Result<String> {
    for cell in cells {
        let param_bound = cell.cfg.problem.param_bound;
        let Some(warm) = cell.cfg.resolve()?.backend.warm_sigma0(param_bound) else {
            continue;
        };
        // Six decimals: 0.3 × 3 is 0.8999999999999999 in binary.
        let short = |x: f64| (x * 1e6).round() / 1e6;
        let warm = short(warm);
        return Ok(if cell.cfg.cmaes.sigma0.is_some() {
            format!(", CMA-ES σ₀ {warm}")
        } else {
            let fresh = short(maple_core::problem::INITIAL_STEP * param_bound);
            format!(", CMA-ES σ₀ {warm} from a meta-policy, {fresh} from None")
        });
    }
    Ok(String::new())
}

/// The fine-tunes of one cell on every test task, from `finetune.json` as
/// far as it got on the same tasks and settings, the rest computed (and the
/// file rewritten after each task).
#[allow(clippy::too_many_arguments)]
fn finetune_cell(
    dir: &Path,
    cfg: &RunConfig,
    start: Start,
    test: &TestTasks,
    iterations: u64,
    registry: &maple_env_host::Registry,
    pool: &rayon::ThreadPool,
    tag: &str,
) -> anyhow::Result<Vec<Vec<FinetunePoint>>> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let path = dir.join("finetune.json");
    let optimizer = cfg.optimizer.to_string();
    let resolved = cfg.resolve()?;
    let warm_sigma0 = match start {
        Start::Meta => resolved.backend.warm_sigma0(cfg.problem.param_bound),
        Start::None => None,
    };
    let meta = match start {
        Start::Meta => Some(MetaPolicy::load(&dir.join("meta_policy.json"))?),
        Start::None => None,
    };
    // Only TRPO trains a σ, and the cell's fine-tunes use the cell's optimizer.
    let trained_std = meta
        .as_ref()
        .is_some_and(|m| m.policies.iter().all(|p| p.log_std.is_some()));
    let mut done = std::fs::read_to_string(&path)
        .ok()
        .and_then(|t| serde_json::from_str::<Finetunes>(&t).ok())
        .filter(|f| {
            f.test == *test
                && f.optimizer == optimizer
                && f.iterations == iterations
                && f.warm_sigma0 == warm_sigma0
                && f.trained_std == trained_std
        })
        .unwrap_or(Finetunes {
            test: test.clone(),
            optimizer,
            iterations,
            warm_sigma0,
            trained_std,
            curves: Vec::new(),
        });
    if done.curves.len() >= test.tasks.len() {
        done.curves.truncate(test.tasks.len());
        eprintln!("{tag}: fine-tuned earlier, read back");
        return Ok(done.curves);
    }
    if let Some(note) = meta
        .as_ref()
        .and_then(|m| m.policies.first())
        .and_then(|p| resolved.backend.warm_note(p))
    {
        eprintln!("{tag}: note: {note}");
    }
    let factory = cfg.factory(registry)?;
    let warm: Vec<WarmStart> = match &meta {
        Some(m) => pool.install(|| warm_starts(m.clone(), &factory, &test.tasks, test.seed))?,
        None => (0..test.tasks.len())
            .map(|i| {
                fresh_start(
                    &factory,
                    &cfg.policy.0,
                    cfg.problem.normalize_obs,
                    cfg.seed,
                    i as u64,
                )
            })
            .collect(),
    };
    for (i, start_i) in warm.iter().enumerate().skip(done.curves.len()) {
        let curve = pool
            .install(|| {
                finetune_one(
                    factory.clone(),
                    &resolved.backend,
                    start_i,
                    start == Start::None,
                    &test.tasks[i],
                    iterations,
                    &cfg.problem,
                    cfg.seed,
                    i as u64,
                )
            })
            .with_context(|| format!("fine-tuning {} on test task {i}", dir.display()))?;
        eprintln!(
            "{tag}: test task {i}: return {:.2} at iteration 0, {:.2} at {}",
            curve[0].ret,
            curve[curve.len() - 1].ret,
            curve[curve.len() - 1].iteration
        );
        done.curves.push(curve);
        crate::text_file::write(&path, &serde_json::to_string_pretty(&done)?)?;
    }
    Ok(done.curves)
}

/// The fine-tune curves of one start, one row per test task and fine-tune
/// iteration (an iteration that some task's curve lacks, e.g. after a search
/// stopped early, is written for no task).
fn write_per_task(
    per: &mut PerTaskCsv,
    who: &Who<'_>,
    test: &TestTasks,
    curves: &[Vec<FinetunePoint>],
) -> anyhow::Result<()> {
    let mut iterations: Vec<u64> = curves.iter().flatten().map(|p| p.iteration).collect();
    iterations.sort_unstable();
    iterations.dedup();
    for t in iterations {
        let returns: Option<Vec<f64>> = curves
            .iter()
            .map(|c| c.iter().find(|p| p.iteration == t).map(|p| p.ret))
            .collect();
        if let Some(returns) = returns {
            per.test(who, COLUMN, t, test, &returns, &[])?;
        }
    }
    Ok(())
}

fn warm_starts(
    meta: MetaPolicy,
    factory: &std::sync::Arc<dyn maple_core::env::EnvFactory>,
    tasks: &[Vec<f64>],
    seed: u64,
) -> anyhow::Result<Vec<WarmStart>> {
    Ok(maple_core::maple::finetune::warm_starts(&meta, factory.clone(), tasks, seed)?.0)
}
