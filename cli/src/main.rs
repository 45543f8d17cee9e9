//! `maple`: parse → run → exit code. Errors are printed once, as a chain.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod bench;
mod bench_envs;
mod bench_learning;
mod bench_optimizers;
mod config;
mod csv_file;
mod envs;
mod optimizers;
mod plots;
mod plugins;
mod progress;
mod reuse;
mod run_folder;
mod train;

/// maple: reusable policies over a distribution of RL tasks (MAPLE, shallow trails).
#[derive(Parser)]
#[command(name = "maple", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List and check environment plugins.
    #[command(subcommand)]
    Envs(envs::EnvsCommand),
    /// Train policies (single-task, MAPLE-P/R or a baseline) into a run folder.
    Train(train::TrainArgs),
    /// Reuse a trained meta-policy on unseen tasks.
    Reuse(reuse::ReuseArgs),
    /// Measure speed: envs, optimizers.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Envs(c) => envs::run(c),
        Command::Train(a) => train::run(a),
        Command::Reuse(a) => reuse::run(a),
        Command::Bench(c) => bench::run(c),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            // Library errors often embed their source in their own message; print
            // a cause only when it adds something.
            let mut said = e.to_string();
            eprintln!("error: {said}");
            for cause in e.chain().skip(1) {
                let c = cause.to_string();
                if !said.contains(&c) {
                    eprintln!("  caused by: {c}");
                    said = c;
                }
            }
            ExitCode::FAILURE
        }
    }
}
