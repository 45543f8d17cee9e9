//! `maple bench optimizers`: an optimizer's own time per 1,000 samples on
//! ZOOpt's shifted Sphere/Ackley, the objective's time excluded.
//!
//! The executor's guard times every call into the test function; that time is
//! subtracted from the wall time, so the
//! figure is what the optimizer itself costs (sampling, learning, updates, the
//! executor's bookkeeping). `scripts/bench_optimizers.py` prints the same
//! measure for ZOOpt and pycma.

use anyhow::{Context, bail};
use maple_cmaes::{CmaEs, CmaEsConfig, CmaMode};
use maple_core::search::functions::{FunctionProblem, TestFunction};
use maple_core::search::{Budget, Executor, Optimizer};
use maple_racos::{Racos, RacosConfig, RacosMode};
use serde::Serialize;
use std::process::ExitCode;
use std::time::Instant;

/// The optimizer names this bench knows.
const NAMES: &str = "cmaes, cmaes-full, sep-cmaes, racos, sracos, racos-parallel";

#[derive(clap::Args)]
pub struct BenchOptimizersArgs {
    /// Test function: sphere or ackley (ZOOpt's, optimum at 0.2, box [-1, 1]^D).
    #[arg(long, default_value = "sphere")]
    function: String,
    /// Dimension D.
    #[arg(long, default_value_t = 100)]
    dim: usize,
    /// Evaluation budget.
    #[arg(long, default_value_t = 10_000)]
    budget: u64,
    /// cmaes (auto: full up to D = 100, separable above), cmaes-full, sep-cmaes,
    /// racos (batch RACOS), sracos (SRACOS), racos-parallel (SRACOS updates, 8 per batch).
    #[arg(long, default_value = "sracos")]
    optimizer: String,
    /// Optimizer seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

/// Build a benchmarked optimizer by its bench name.
fn make(name: &str, seed: u64, budget: u64) -> anyhow::Result<Box<dyn Optimizer>> {
    let cma = |mode| -> anyhow::Result<Box<dyn Optimizer>> {
        Ok(Box::new(CmaEs::new(
            CmaEsConfig::new(seed).with_mode(mode),
        )?))
    };
    let racos = |mode| -> anyhow::Result<Box<dyn Optimizer>> {
        let config = RacosConfig::new(seed)
            .with_budget_hint(budget)
            .with_mode(mode)?;
        Ok(Box::new(Racos::new(config)?))
    };
    match name {
        "cmaes" => cma(CmaMode::Auto),
        "cmaes-full" => cma(CmaMode::Full),
        "sep-cmaes" => cma(CmaMode::Separable),
        "racos" => racos(RacosMode::Batch),
        "sracos" => racos(RacosMode::Sequential),
        "racos-parallel" => racos(RacosMode::Parallel { batch: 8 }),
        other => bail!("unknown optimizer `{other}` (known: {NAMES})"),
    }
}

#[derive(Serialize)]
struct Report {
    optimizer: String,
    function: String,
    dim: usize,
    budget: u64,
    seed: u64,
    best_value: f64,
    evaluations: u64,
    iterations: u64,
    stop_reason: String,
    wall_s: f64,
    objective_s: f64,
    /// Optimizer time (wall − objective) per 1,000 evaluations, milliseconds.
    optimizer_ms_per_1000: f64,
}

pub fn run(a: BenchOptimizersArgs) -> anyhow::Result<ExitCode> {
    let function = TestFunction::from_name(&a.function)
        .with_context(|| format!("unknown function `{}` (sphere or ackley)", a.function))?;
    if a.dim == 0 {
        bail!("--dim must be at least 1");
    }
    let mut opt = make(&a.optimizer, a.seed, a.budget)?;
    let mut problem = FunctionProblem::new(function, a.dim);
    let start = Instant::now();
    let result =
        Executor::new(Budget::evaluations(a.budget)).optimize(opt.as_mut(), &mut problem)?;
    let wall = start.elapsed().as_secs_f64();
    // The executor's guard times every call into the objective.
    let objective_s = result.objective_time;
    let evaluations = result.counts.evaluations;
    let report = Report {
        optimizer: a.optimizer.clone(),
        function: a.function.clone(),
        dim: a.dim,
        budget: a.budget,
        seed: a.seed,
        best_value: result.best_cost,
        evaluations,
        iterations: result.iterations,
        stop_reason: result.stop_reason.to_string(),
        wall_s: wall,
        objective_s,
        optimizer_ms_per_1000: (wall - objective_s) * 1e3 / evaluations.max(1) as f64 * 1e3,
    };
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "{} on {} (D = {}, budget {}, seed {})",
            report.optimizer, report.function, report.dim, report.budget, report.seed
        );
        println!("  best value            {:.6e}", report.best_value);
        println!(
            "  evaluations           {} in {} iterations ({})",
            report.evaluations, report.iterations, report.stop_reason
        );
        println!(
            "  wall                  {:.3} s (objective {:.3} s)",
            report.wall_s, report.objective_s
        );
        println!(
            "  optimizer time        {:.3} ms per 1,000 samples (objective excluded)",
            report.optimizer_ms_per_1000
        );
    }
    Ok(ExitCode::SUCCESS)
}
