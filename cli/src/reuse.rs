//! (being written)

use std::process::ExitCode;

#[derive(clap::Args)]
pub struct ReuseArgs {}

pub fn run(_a: ReuseArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("not implemented yet")
}
