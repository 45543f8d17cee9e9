//! `maple train`: one run folder per run (config, log, CSVs, plots, artifact, summary).

use crate::config::{MethodName, PolicyName, RunConfig};
use crate::optimizers::OptimizerName;
use crate::plugins::PluginArgs;
use crate::progress::Progress;
use crate::run_folder::write_run_folder;
use anyhow::{Context, bail};
use maple_core::maple::{TrainOutcome, Trainer};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// The defaults every train flag shows in `--help`: those of [`RunConfig`].
fn defaults() -> RunConfig {
    RunConfig::default()
}

/// Train policies into a run folder.
///
/// Every setting can also come from `--config FILE.toml` (docs/CONFIG.md):
/// flags given on the command line override the file, which overrides the
/// preset, which overrides the plain defaults shown here. The plain defaults
/// are maple's own, not the paper's: the paper's m, N, T, dd-CRP and forest
/// with a linear policy and CMA-ES. `--preset paper` is the paper's setting
/// (TRPO, 64×64 tanh MLP, γ 0.99); `--preset quick` a small one for 2 cores.
#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// Env id, e.g. HalfCheetah-v5 or PointGoal-v0 (`maple envs list`).
    #[arg(long, default_value_t = defaults().env)]
    env: String,
    /// Start from a named set of defaults: paper (TRPO, mlp:64,64, γ 0.99,
    /// m 40, N 2, T 100, dd-CRP α 0.05 ρ 0.1) or quick (CMA-ES, linear, m 10,
    /// N 2, T 20) [default: none, the plain defaults below].
    #[arg(long, value_enum)]
    preset: Option<crate::config::Preset>,
    /// Method to train.
    #[arg(long, value_enum, default_value_t = defaults().method)]
    method: MethodName,
    /// Optimizer of every policy search; its settings are the `[cmaes]`, `[racos]`
    /// or `[trpo]` table of --config.
    #[arg(long, value_enum, default_value_t = defaults().optimizer)]
    optimizer: OptimizerName,
    /// Policy network of prototypes and sub-policies: linear, or mlp:H1,H2,...
    /// (tanh hidden layers, e.g. mlp:64,64).
    #[arg(long, value_name = "linear|mlp:H1,H2,...", default_value_t = defaults().policy)]
    policy: PolicyName,
    /// m: number of training tasks drawn from the env's task distribution.
    #[arg(long, default_value_t = defaults().train_tasks)]
    train_tasks: usize,
    /// N: iterations of each shallow trail (prototype).
    #[arg(long, default_value_t = defaults().depth)]
    depth: u64,
    /// T: iterations of each trained policy.
    #[arg(long, default_value_t = defaults().iterations)]
    iterations: u64,
    /// Also stop each trained policy after this many env steps [default: no step limit].
    #[arg(long)]
    env_steps: Option<u64>,
    /// The run's seed; every random choice derives from it.
    #[arg(long, default_value_t = defaults().seed)]
    seed: u64,
    /// Worker threads (0 = one per core). Results do not depend on it.
    #[arg(long, default_value_t = defaults().threads)]
    threads: usize,
    /// Run folder [default: runs/<env>-<method>-<optimizer>-s<seed>].
    #[arg(long)]
    out: Option<PathBuf>,
    /// TOML file with any of the settings (see docs/CONFIG.md) [default: none].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Continue the run in this folder after an interruption (settings come
    /// from its config.json; only --threads may be given with it).
    #[arg(long, conflicts_with_all = ["env", "method", "optimizer", "policy", "train_tasks", "depth", "iterations", "env_steps", "seed", "out", "config", "preset"])]
    resume: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    plugins: PluginArgs,
    /// The ids of the flags given on the command line (the others keep the
    /// config file's value, or the default).
    #[arg(skip)]
    given: Vec<String>,
}

impl TrainArgs {
    /// Note which flags `matches` (of `maple train` or of plain `maple`) were
    /// given on the command line, so that defaults do not override the file.
    pub fn with_sources(mut self, matches: &clap::ArgMatches) -> Self {
        self.given = matches
            .ids()
            .filter(|id| {
                matches!(
                    matches.value_source(id.as_str()),
                    Some(clap::parser::ValueSource::CommandLine)
                )
            })
            .map(|id| id.as_str().to_owned())
            .collect();
        self
    }

    fn given(&self, id: &str) -> bool {
        self.given.iter().any(|g| g == id)
    }

    pub(crate) fn apply(&self, cfg: &mut RunConfig) {
        macro_rules! set {
            ($($f:ident),*) => {$( if self.given(stringify!($f)) { cfg.$f = self.$f.clone(); } )*};
        }
        set!(
            env,
            method,
            optimizer,
            policy,
            train_tasks,
            depth,
            iterations,
            env_steps,
            seed,
            threads
        );
    }
}

pub fn run(args: TrainArgs) -> anyhow::Result<ExitCode> {
    let (cfg, dir, resuming) = match &args.resume {
        Some(dir) => {
            let mut cfg = RunConfig::load_json(&dir.join("config.json"))?;
            if args.given("threads") {
                cfg.threads = args.threads;
            }
            (cfg, dir.clone(), true)
        }
        None => {
            let base = args.preset.map_or_else(RunConfig::default, |p| p.config());
            let mut cfg = match &args.config {
                Some(p) if args.preset.is_some() => RunConfig::load_toml_over(p, &base)?,
                Some(p) => RunConfig::load_toml(p)?,
                None => base,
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
    let pool = crate::limits::thread_pool("--threads", cfg.threads)?;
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
    let make = |seed: u64, budget: &maple_core::search::Budget| {
        resolved.backend.for_budget(budget).make(seed)
    };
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
