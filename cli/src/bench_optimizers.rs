//! (being written)

use std::process::ExitCode;

#[derive(clap::Args)]
pub struct BenchOptimizersArgs {}

pub fn run(_a: BenchOptimizersArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("not implemented yet")
}
