//! `maple finetune`: fine-tune a trained run's meta-policy on unseen tasks
//! (Q4). For each of K unseen test tasks (drawn as `maple reuse` draws them:
//! label `test-task`, `--seed`), a single-task policy search with the chosen
//! optimizer starts from the policy the meta-policy picks for the task (with
//! its feature and observation normaliser; `--start none`: a fresh policy as
//! the optimizer's own init), and the deterministic return of its current
//! solution is logged after every iteration, iteration 0 being the start.

use crate::config::RunConfig;
use crate::csv_file::CsvFile;
use crate::optimizers::{BackendConfig, OptimizerName};
use crate::plugins::PluginArgs;
use anyhow::Context;
use maple_core::env::EnvFactory;
use maple_core::maple::MetaPolicy;
use maple_core::maple::finetune::{self, FinetunePoint, FinetuneSpec, WarmStart};
use maple_core::problem::PolicyProblemConfig;
use maple_core::search::Budget;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

/// Most fine-tune iterations (each is at least one episode).
pub(crate) const MAX_ITERATIONS: u64 = 1_000_000;

/// Where a fine-tune starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Start {
    /// The policy the run's meta-policy picks for the task (MAPLE-P/R: its
    /// group's, with the feature; Single: Neighbor; LSTM: its one policy).
    Meta,
    /// A fresh policy of the run's network, as the optimizer's own init makes it.
    None,
}

/// Fine-tune a trained meta-policy on unseen tasks and log return against
/// fine-tune iteration.
#[derive(clap::Args)]
pub struct FinetuneArgs {
    /// A run folder written by `maple train`.
    #[arg(long)]
    run: PathBuf,
    /// K: unseen test tasks (drawn as `maple reuse` draws them).
    #[arg(long, default_value_t = 10)]
    test_tasks: usize,
    /// Optimizer of the fine-tune; its settings are the run's `[cmaes]`,
    /// `[racos]` or `[trpo]` table.
    #[arg(long, value_enum)]
    optimizer: OptimizerName,
    /// T: fine-tune iterations per task.
    #[arg(long, default_value_t = 10)]
    iterations: u64,
    /// Seed of the test tasks, MAPLE-R's prototype episodes and the fine-tunes.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Where to start.
    #[arg(long, value_enum, default_value = "meta")]
    start: Start,
    /// Output: a folder (files `finetune-<start>-<optimizer>-s<seed>.csv/.json`
    /// inside; new, empty, a run folder or an earlier fine-tune's) or a
    /// `.csv` file, the only file then written (the JSON goes to stdout with
    /// --json) [default: the run folder].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Worker threads (0 = one per core). Results do not depend on it.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Print the curves as JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    plugins: PluginArgs,
}

/// One fine-tune of `start` on `task` with `backend` (warm-started unless
/// `fresh`), for `iterations` iterations.
#[allow(clippy::too_many_arguments)] // one per input of a fine-tune
pub(crate) fn finetune_one(
    factory: Arc<dyn EnvFactory>,
    backend: &BackendConfig,
    start: &WarmStart,
    fresh: bool,
    task: &[f64],
    iterations: u64,
    problem: &PolicyProblemConfig,
    seed: u64,
    index: u64,
) -> anyhow::Result<Vec<FinetunePoint>> {
    let backend = if fresh {
        backend.clone()
    } else {
        backend.warm_started(&start.policy, problem.param_bound)
    };
    let make = |s: u64, budget: &Budget| backend.for_budget(budget).make(s);
    Ok(finetune::finetune(
        factory,
        FinetuneSpec {
            task,
            start,
            iterations,
            problem: problem.clone(),
            seed,
            index,
        },
        &make,
    )?)
}

/// The fine-tune starts of `tasks` from `meta` (`Start::Meta`) or fresh.
pub(crate) fn starts(
    start: Start,
    meta: &MetaPolicy,
    cfg: &RunConfig,
    factory: &Arc<dyn EnvFactory>,
    tasks: &[Vec<f64>],
    seed: u64,
) -> anyhow::Result<Vec<WarmStart>> {
    Ok(match start {
        Start::Meta => finetune::warm_starts(meta, factory.clone(), tasks, seed)?.0,
        Start::None => (0..tasks.len())
            .map(|i| {
                finetune::fresh_start(
                    factory,
                    &cfg.policy.0,
                    cfg.problem.normalize_obs,
                    seed,
                    i as u64,
                )
            })
            .collect(),
    })
}

/// The output files: the CSV, and the JSON unless `--out` names a `.csv`
/// file (a file `--out` writes only that file).
fn outputs(a: &FinetuneArgs) -> (PathBuf, Option<PathBuf>) {
    let name = format!(
        "finetune-{}-{}-s{}",
        match a.start {
            Start::Meta => "meta",
            Start::None => "none",
        },
        a.optimizer,
        a.seed
    );
    match &a.out {
        Some(p) if p.extension().is_some_and(|e| e == "csv") => (p.clone(), None),
        Some(dir) => (
            dir.join(format!("{name}.csv")),
            Some(dir.join(format!("{name}.json"))),
        ),
        None => (
            a.run.join(format!("{name}.csv")),
            Some(a.run.join(format!("{name}.json"))),
        ),
    }
}

pub fn run(a: FinetuneArgs) -> anyhow::Result<ExitCode> {
    crate::limits::check_range("--test-tasks", a.test_tasks, crate::limits::TEST_TASKS)?;
    anyhow::ensure!(
        a.iterations <= MAX_ITERATIONS,
        "--iterations must be at most {MAX_ITERATIONS}, not {}",
        a.iterations
    );
    let cfg = RunConfig::load_json(&a.run.join("config.json"))?;
    let meta = MetaPolicy::load(&a.run.join("meta_policy.json"))?;
    let backend = a.optimizer.select(&cfg.cmaes, &cfg.racos, &cfg.trpo);
    backend.check()?;
    let (csv_path, json_path) = outputs(&a);
    let out_dir = a.out.as_ref().filter(|_| json_path.is_some());
    if let Some(dir) = out_dir {
        crate::run_folder::check_out(dir, &crate::run_folder::FINETUNE, "--out")?;
    }
    let registry = crate::plugins::registry_for_run(&a.run, &a.plugins)?;
    let factory = cfg.factory(&registry)?;
    let tasks = meta
        .distribution
        .sample_tasks(a.test_tasks, a.seed, "test-task")?;
    let pool = crate::limits::thread_pool("--threads", a.threads)?;
    let starts = pool.install(|| starts(a.start, &meta, &cfg, &factory, &tasks, a.seed))?;
    let start_name = match a.start {
        Start::Meta => meta.method.reuse_name().to_string(),
        Start::None => "none".into(),
    };
    if a.start == Start::Meta
        && let Some(note) = starts.first().and_then(|s| backend.warm_note(&s.policy))
    {
        eprintln!("note: {note}");
    }
    let mut curves = Vec::with_capacity(tasks.len());
    for (i, (task, start)) in tasks.iter().zip(&starts).enumerate() {
        let curve = pool
            .install(|| {
                finetune_one(
                    factory.clone(),
                    &backend,
                    start,
                    a.start == Start::None,
                    task,
                    a.iterations,
                    &cfg.problem,
                    a.seed,
                    i as u64,
                )
            })
            .with_context(|| format!("fine-tuning {start_name} on test task {i}"))?;
        eprintln!(
            "[{}/{}] test task {i}: return {:.2} at iteration 0, {:.2} at {}",
            i + 1,
            tasks.len(),
            curve[0].ret,
            curve[curve.len() - 1].ret,
            curve[curve.len() - 1].iteration
        );
        curves.push(curve);
    }
    match out_dir {
        Some(dir) => crate::run_folder::claim(dir, &crate::run_folder::FINETUNE, "--out")?,
        None => {
            if let Some(dir) = csv_path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("cannot create {}", dir.display()))?;
            }
        }
    }
    write_outputs(
        &csv_path,
        json_path.as_deref(),
        &a,
        &meta,
        &start_name,
        &tasks,
        &curves,
    )
}

/// The per-iteration mean over tasks: (iteration, mean env steps, mean return).
pub(crate) fn mean_curve(curves: &[Vec<FinetunePoint>]) -> Vec<(u64, f64, f64, f64)> {
    let len = curves.iter().map(Vec::len).max().unwrap_or(0);
    (0..len)
        .map(|t| {
            let at: Vec<&FinetunePoint> = curves
                .iter()
                .filter_map(|c| c.get(t).or(c.last()))
                .collect();
            let mean = |f: &dyn Fn(&FinetunePoint) -> f64| {
                at.iter().map(|p| f(p)).sum::<f64>() / at.len().max(1) as f64
            };
            (
                at.iter().map(|p| p.iteration).max().unwrap_or(0),
                mean(&|p| p.env_steps as f64),
                mean(&|p| p.wall_s),
                mean(&|p| p.ret),
            )
        })
        .collect()
}

#[allow(clippy::too_many_arguments)]
fn write_outputs(
    csv_path: &Path,
    json_path: Option<&Path>,
    a: &FinetuneArgs,
    meta: &MetaPolicy,
    start: &str,
    tasks: &[Vec<f64>],
    curves: &[Vec<FinetunePoint>],
) -> anyhow::Result<ExitCode> {
    let mut csv = CsvFile::new(["task", "iteration", "env_steps", "wall_s", "return"])?;
    for (i, c) in curves.iter().enumerate() {
        for p in c {
            csv.row([
                i.to_string(),
                p.iteration.to_string(),
                p.env_steps.to_string(),
                format!("{:.3}", p.wall_s),
                p.ret.to_string(),
            ])?;
        }
    }
    csv.write(csv_path)?;
    let mean: Vec<serde_json::Value> = mean_curve(curves)
        .into_iter()
        .map(|(t, s, _, r)| serde_json::json!({"iteration": t, "env_steps_mean": s, "return_mean": r}))
        .collect();
    let report = serde_json::json!({
        "run_method": meta.method.name(),
        "start": start,
        "env": meta.env_id,
        "optimizer": a.optimizer.name(),
        "iterations": a.iterations,
        "seed": a.seed,
        "test_tasks": tasks,
        "mean": mean,
        "curves": curves.iter().map(|c| c.iter().map(|p| serde_json::json!({
            "iteration": p.iteration, "env_steps": p.env_steps, "return": p.ret,
        })).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "csv": csv_path,
        "meaning": "return: deterministic return of the fine-tune's current solution on the task (fresh seeds), iteration 0 = the start before any update; env_steps: the fine-tune's so far",
    });
    if let Some(json_path) = json_path {
        crate::text_file::write(json_path, &serde_json::to_string_pretty(&report)?)?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        let m = mean_curve(curves);
        println!(
            "{start} on {} with {}: mean return {:.2} at iteration 0, {:.2} at iteration {} over {} unseen tasks; per task: {}",
            meta.env_id,
            a.optimizer,
            m[0].3,
            m[m.len() - 1].3,
            m[m.len() - 1].0,
            tasks.len(),
            csv_path.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}
