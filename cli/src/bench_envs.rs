//! (being written)

use std::process::ExitCode;

#[derive(clap::Args)]
pub struct BenchEnvsArgs {}

pub fn run(_a: BenchEnvsArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("not implemented yet")
}
