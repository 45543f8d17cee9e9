//! (being written)

use std::process::ExitCode;

#[derive(clap::Subcommand)]
pub enum EnvsCommand {
    List,
}

pub fn run(_c: EnvsCommand) -> anyhow::Result<ExitCode> {
    anyhow::bail!("not implemented yet")
}
