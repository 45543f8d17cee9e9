//! `maple`: parse → run → exit code. Errors are printed once, as a chain.

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
use std::process::ExitCode;

mod bench;
mod bench_compare;
mod bench_envs;
mod bench_learning;
mod bench_optimizers;
mod config;
mod csv_file;
mod distributed;
mod envs;
mod experiment;
mod optimizers;
mod plots;
mod plugins;
mod progress;
mod reuse;
mod run_folder;
mod train;

/// Short examples of each job, shown by `maple --help`.
const EXAMPLES: &str = "\
Examples:
  maple --env PointGoal-v0 --optimizer racos --out runs/pg
      train (the default job, same as `maple train ...`)
  maple train --env HalfCheetah-v5 --method maple-p --optimizer trpo --policy mlp:64,64
  maple train --resume runs/pg
      continue an interrupted run
  maple reuse --run runs/pg --test-tasks 20
      score the trained meta-policy on unseen tasks
  maple envs list
  maple envs check PointGoal-v0
  maple bench optimizers --optimizer sracos --dim 100
  maple bench learning --env Swimmer-v5 --out bench/swimmer
  maple bench compare --env PointGoal-v0 --optimizers cmaes,racos --env-steps 20000 --out bench/cmp
      methods × optimizers × seeds at one budget, scored on the same unseen tasks
  maple experiment q1 --env Swimmer-v5 --optimizers cmaes,racos --seeds 1,2,3 --out exp/q1
  maple experiment q3 --env Swimmer-v5 --depths 1,2 --task-counts 5,10 --out exp/q3

Every setting of a run can also come from a TOML file (--config, docs/CONFIG.md).";

/// maple: reusable policies over a distribution of RL tasks (MAPLE, shallow trails).
///
/// Without a subcommand, maple trains: `maple --optimizer racos ...` is
/// `maple train --optimizer racos ...`.
#[derive(Parser)]
#[command(
    name = "maple",
    version,
    propagate_version = true,
    args_conflicts_with_subcommands = true,
    arg_required_else_help = true,
    after_help = EXAMPLES
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// `maple train`'s flags, for `maple` without a subcommand.
    #[command(
        flatten,
        next_help_heading = "Train (the job when no subcommand is given)"
    )]
    train: train::TrainArgs,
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
    /// Measure speed and learning: envs, optimizers, learning curves.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// The paper's experiments (Q1, Q3) over optimizers and seeds, resumable.
    #[command(subcommand)]
    Experiment(experiment::ExperimentCommand),
}

fn main() -> ExitCode {
    let matches = Cli::command().get_matches();
    let cli = match Cli::from_arg_matches(&matches) {
        Ok(cli) => cli,
        Err(e) => e.exit(),
    };
    // Under mpirun/srun (feature `mpi`): every rank but 0 serves batches of
    // episodes and runs no command (docs/CLUSTER.md).
    let cluster = match distributed::Cluster::start() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e:#}");
            return ExitCode::FAILURE;
        }
    };
    if cluster.is_worker() {
        cluster.serve(&plugin_args(&matches));
        return ExitCode::SUCCESS;
    }
    let result = match cli.command {
        None => train::run(cli.train.with_sources(&matches)),
        Some(Command::Envs(c)) => envs::run(c),
        Some(Command::Train(a)) => {
            let m = matches.subcommand_matches("train").unwrap_or(&matches);
            train::run(a.with_sources(m))
        }
        Some(Command::Reuse(a)) => reuse::run(a),
        Some(Command::Bench(c)) => bench::run(c),
        Some(Command::Experiment(c)) => experiment::run(c),
    };
    cluster.finish();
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

/// The `--plugin` paths of whichever (sub)command was given: what a worker rank loads.
fn plugin_args(matches: &clap::ArgMatches) -> plugins::PluginArgs {
    let mut m = matches;
    let mut found = Vec::new();
    loop {
        if let Ok(Some(paths)) = m.try_get_many::<std::path::PathBuf>("plugins") {
            found = paths.cloned().collect();
        }
        match m.subcommand() {
            Some((_, sub)) => m = sub,
            None => break,
        }
    }
    plugins::PluginArgs { plugins: found }
}
