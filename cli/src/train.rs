//! `maple train`: one run folder per run (config, log, CSVs, plots, artifact, summary).

use crate::config::RunConfig;
use crate::optimizers;
use crate::plugins::PluginArgs;
use crate::progress::Progress;
use crate::run_folder::write_run_folder;
use anyhow::{Context, bail};
use maple_core::maple::{TrainOutcome, Trainer};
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
