//! `maple bench ...`: speed measurements that print tables (and `--json`).

use clap::Subcommand;
use std::process::ExitCode;

#[derive(Subcommand)]
pub enum BenchCommand {
    /// Env steps per second through the plugin ABI, 1 and 2 threads and 2 processes.
    Envs(crate::bench_envs::BenchEnvsArgs),
    /// Optimizer time per 1,000 samples on sphere/ackley.
    Optimizers(crate::bench_optimizers::BenchOptimizersArgs),
    /// Single-task learning curves of several optimizers and seeds on one env.
    Learning(crate::bench_learning::BenchLearningArgs),
    /// Methods × optimizers × seeds at one env-step budget, scored on the same unseen tasks.
    Compare(crate::bench_compare::BenchCompareArgs),
}

pub fn run(c: BenchCommand) -> anyhow::Result<ExitCode> {
    match c {
        BenchCommand::Envs(a) => crate::bench_envs::run(a),
        BenchCommand::Optimizers(a) => crate::bench_optimizers::run(a),
        BenchCommand::Learning(a) => crate::bench_learning::run(a),
        BenchCommand::Compare(a) => crate::bench_compare::run(a),
    }
}
