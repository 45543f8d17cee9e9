//! `maple train`: one run folder per run (config, log, CSVs, plots, artifact, summary).

use crate::config::RunConfig;
use crate::optimizers;
use crate::plots::{Figure, HeatMap, Panel, Series};
use crate::plugins::PluginArgs;
use crate::progress::Progress;
use anyhow::{Context, bail};
use maple_core::maple::{TrainOutcome, Trainer};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Train policies into a run folder. Every setting also comes from `--config FILE.toml`;
/// flags override the file.
#[derive(clap::Args)]
pub struct TrainArgs {
    /// Env id, e.g. HalfCheetah-v5 or PointGoal-v0 (`maple envs list`).
    #[arg(long)]
    env: Option<String>,
    /// maple-p | maple-r | single | nogrouping-p | nogrouping-r | lstm | none.
    #[arg(long)]
    method: Option<String>,
    /// trpo | cmaes | racos.
    #[arg(long)]
    optimizer: Option<String>,
    /// linear | mlp:H1,H2,... (default linear).
    #[arg(long)]
    policy: Option<String>,
    /// m: number of training tasks drawn from the env's task distribution.
    #[arg(long)]
    train_tasks: Option<usize>,
    /// N: iterations of each shallow trail (prototype).
    #[arg(long)]
    depth: Option<u64>,
    /// T: iterations of each trained policy.
    #[arg(long)]
    iterations: Option<u64>,
    /// Also stop each trained policy after this many env steps.
    #[arg(long)]
    env_steps: Option<u64>,
    #[arg(long)]
    seed: Option<u64>,
    /// Worker threads (0 = one per core). Results do not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// Run folder (default runs/<env>-<method>-<optimizer>-s<seed>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// TOML file with any of the settings (see docs/CONFIG.md).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Continue the run in this folder after an interruption (settings come from its config.json).
    #[arg(long, conflicts_with_all = ["env", "method", "optimizer", "policy", "train_tasks", "depth", "iterations", "env_steps", "seed", "out", "config"])]
    resume: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    plugins: PluginArgs,
}

impl TrainArgs {
    fn apply(&self, cfg: &mut RunConfig) {
        macro_rules! set {
            ($($f:ident),*) => {$( if let Some(v) = &self.$f { cfg.$f = v.clone(); } )*};
        }
        set!(
            env,
            method,
            optimizer,
            policy,
            train_tasks,
            depth,
            iterations,
            seed,
            threads
        );
    }
}

pub fn run(args: TrainArgs) -> anyhow::Result<ExitCode> {
    let (cfg, dir, resuming) = match &args.resume {
        Some(dir) => {
            let mut cfg = RunConfig::load_json(&dir.join("config.json"))?;
            if let Some(t) = args.threads {
                cfg.threads = t;
            }
            (cfg, dir.clone(), true)
        }
        None => {
            let mut cfg = match &args.config {
                Some(p) => RunConfig::load_toml(p)?,
                None => RunConfig::default(),
            };
            args.apply(&mut cfg);
            let dir = args.out.clone().unwrap_or_else(|| {
                PathBuf::from(format!(
                    "runs/{}-{}-{}-s{}",
                    cfg.env, cfg.method, cfg.optimizer, cfg.seed
                ))
            });
            (cfg, dir, false)
        }
    };
    let resolved = cfg.resolve()?;
    if !resuming {
        if dir.join("checkpoint.json").exists() || dir.join("summary.json").exists() {
            bail!(
                "{} already holds a run: continue it with `maple train --resume {}` or choose another --out",
                dir.display(),
                dir.display()
            );
        }
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create run folder {}", dir.display()))?;
        let _ = std::fs::remove_file(dir.join("log.jsonl"));
        write(
            &dir.join("config.json"),
            &serde_json::to_string_pretty(&cfg)?,
        )?;
    }

    let registry = crate::plugins::registry(&args.plugins)?;
    let factory = cfg.factory(&registry)?;
    let distribution = cfg.distribution(factory.spec())?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(cfg.threads)
        .build()
        .context("cannot start worker threads")?;
    let (outcome, wall) = train_in(
        &cfg,
        &resolved,
        factory,
        distribution,
        &dir,
        resuming,
        &pool,
    )?;
    let summary = write_run_folder(&dir, &cfg, &outcome, wall)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!(
            "{} on {} with {}: K = {}, mean training return {:.2} over {} tasks, {} env steps, {:.1} s",
            cfg.method,
            cfg.env,
            cfg.optimizer,
            outcome.meta.k,
            mean(&outcome.train_returns),
            outcome.train_returns.len(),
            outcome.counts.env_steps,
            wall
        );
        println!("run folder: {}", dir.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// Train `cfg` into `dir` on `pool` (resuming from its checkpoint if asked);
/// the outcome and the wall time in seconds.
pub(crate) fn train_in(
    cfg: &RunConfig,
    resolved: &crate::config::Resolved,
    factory: std::sync::Arc<dyn maple_core::env::EnvFactory>,
    distribution: maple_core::task::TaskDistribution,
    dir: &Path,
    resuming: bool,
    pool: &rayon::ThreadPool,
) -> anyhow::Result<(TrainOutcome, f64)> {
    let make =
        |seed: u64| optimizers::make(&resolved.optimizer, &resolved.optimizer_settings, seed);
    let mut trainer = Trainer::new(
        resolved.maple.clone(),
        factory,
        distribution,
        &make,
        dir,
        serde_json::to_value(cfg)?,
    )?;
    if resuming && !trainer.resume()? {
        eprintln!(
            "note: {} has no checkpoint; starting from the beginning",
            dir.display()
        );
    }
    let start = Instant::now();
    let mut progress = Progress::new();
    let outcome = pool.install(|| trainer.train(&mut progress))?;
    progress.finish();
    Ok((outcome, start.elapsed().as_secs_f64()))
}

pub(crate) fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

pub(crate) fn write(path: &Path, text: &str) -> anyhow::Result<()> {
    maple_core::artifact::write_atomic(path, text.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Write every result file; returns the summary.
pub(crate) fn write_run_folder(
    dir: &Path,
    cfg: &RunConfig,
    out: &TrainOutcome,
    wall: f64,
) -> anyhow::Result<serde_json::Value> {
    out.meta.save(&dir.join("meta_policy.json"))?;
    let names: Vec<String> = out
        .meta
        .distribution
        .params
        .iter()
        .map(|p| p.name.clone())
        .collect();

    // Curve of the mean training return per iteration.
    let mut csv = String::from("iteration,env_steps,mean_train_return\n");
    for (t, (r, s)) in out.curve.iter().zip(&out.curve_env_steps).enumerate() {
        let _ = writeln!(csv, "{},{},{}", t + 1, s, r);
    }
    write(&dir.join("returns.csv"), &csv)?;

    // Every run's own history.
    let mut csv = String::from(
        "run,iteration,evaluations,episodes,env_steps,best_return,mean_return,wall_time\n",
    );
    for (label, run) in &out.runs {
        for h in &run.history {
            let _ = writeln!(
                csv,
                "{label},{},{},{},{},{},{},{:.3}",
                h.iteration,
                h.evaluations,
                h.episodes,
                h.env_steps,
                -h.best_cost,
                -h.mean_cost,
                h.wall_time
            );
        }
    }
    write(&dir.join("runs.csv"), &csv)?;

    // Training tasks: parameters, group, final return.
    let mut csv = String::from("task,");
    for n in &names {
        let _ = write!(csv, "{n},");
    }
    csv.push_str("group,train_return\n");
    for (i, tau) in out.meta.train_tasks.iter().enumerate() {
        let _ = write!(csv, "{i},");
        for v in tau {
            let _ = write!(csv, "{v},");
        }
        let g = out
            .meta
            .groups
            .get(i)
            .map_or(String::new(), |g| g.to_string());
        let _ = writeln!(csv, "{g},{}", out.train_returns[i]);
    }
    write(&dir.join("train_tasks.csv"), &csv)?;

    let label = format!("{} / {} on {}", cfg.method, cfg.optimizer, cfg.env);
    if !out.curve.is_empty() {
        let by_iter = out
            .curve
            .iter()
            .enumerate()
            .map(|(t, r)| ((t + 1) as f64, *r));
        let by_steps = out
            .curve_env_steps
            .iter()
            .zip(&out.curve)
            .map(|(s, r)| (*s as f64, *r));
        for (stem, x_label, points) in [
            ("learning_curve", "iteration", by_iter.collect::<Vec<_>>()),
            ("learning_curve_steps", "env steps", by_steps.collect()),
        ] {
            Figure::new(label.as_str())
                .with_panel(
                    Panel::new("", x_label, "mean return over training tasks")
                        .with_series(Series::line(cfg.method.as_str(), points)),
                )
                .save(&dir.join(stem))?;
        }
    }
    if let Some(rm) = &out.reward_matrix {
        let mut csv = String::from("task");
        for j in 0..rm.returns.len() {
            let _ = write!(csv, ",prototype_{j}");
        }
        csv.push('\n');
        for (i, row) in rm.returns.iter().enumerate() {
            let _ = write!(csv, "{i}");
            for v in row {
                let _ = write!(csv, ",{v}");
            }
            csv.push('\n');
        }
        write(&dir.join("reward_matrix.csv"), &csv)?;
        // Rows sorted by group so that blocks are visible.
        let mut order: Vec<usize> = (0..rm.returns.len()).collect();
        order.sort_by_key(|&i| (out.meta.groups.get(i).copied().unwrap_or(0), i));
        let vectors = rm.reward_vectors();
        let sorted: Vec<Vec<f64>> = order
            .iter()
            .map(|&i| order.iter().map(|&j| vectors[i][j]).collect())
            .collect();
        HeatMap {
            title: format!(
                "normalised reward vectors (K = {}), sorted by group",
                out.meta.k
            ),
            row_label: "task i".into(),
            col_label: "prototype j".into(),
            values: sorted,
        }
        .save(&dir.join("reward_matrix"))?;
    }
    if !out.meta.groups.is_empty() && !names.is_empty() {
        let mut panel = Panel::new(
            "",
            names[0].as_str(),
            names.get(1).map_or("-", |s| s.as_str()),
        );
        for g in 0..=out.meta.groups.iter().copied().max().unwrap_or(0) {
            let points = out
                .meta
                .train_tasks
                .iter()
                .zip(&out.meta.groups)
                .filter(|(_, group)| **group == g)
                .map(|(t, _)| (t[0], t.get(1).copied().unwrap_or(0.0)))
                .collect();
            panel = panel.with_series(Series::markers(format!("group {g}"), points));
        }
        Figure::new("training tasks by group")
            .with_panel(panel)
            .save(&dir.join("groups"))?;
    }

    let summary = serde_json::json!({
        "env": cfg.env,
        "method": cfg.method,
        "optimizer": cfg.optimizer,
        "policy": cfg.policy,
        "seed": cfg.seed,
        "train_tasks": out.meta.train_tasks.len(),
        "k": out.meta.k,
        "groups": out.meta.groups,
        "ddcrp_mean_tables": out.ddcrp_mean_tables,
        "mean_return_per_iteration": out.curve,
        "env_steps_per_iteration": out.curve_env_steps,
        "train_returns": out.train_returns,
        "mean_train_return": mean(&out.train_returns),
        "env_steps": out.counts.env_steps,
        "episodes": out.counts.episodes,
        "evaluations": out.counts.evaluations,
        "wall_time": wall,
        "stage_times": out.stage_times,
        "artifact": "meta_policy.json",
    });
    write(
        &dir.join("summary.json"),
        &serde_json::to_string_pretty(&summary)?,
    )?;
    Ok(summary)
}
