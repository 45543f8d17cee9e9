//! `maple experiment q1|q2|q3|q4`: the paper's questions as commands, built on the
//! cells of [`cells`] (one resumable run folder per method, optimizer, seed and
//! setting) and the files of [`report`].
//!
//! - **q1** ([`q1`]): training curves (mean return over the training tasks against
//!   iteration and against env steps) of MAPLE-P, MAPLE-R, LSTM and Single.
//!   Files: `q1.csv`, `q1_per_task.csv`, `q1_table.{csv,json,md}`,
//!   `q1_iterations`, `q1_env_steps`.
//! - **q2** ([`q2`]): test curves: the meta-policy after iteration 0, K, 2K,
//!   …, T of its searches (run-folder snapshots), scored on the same unseen
//!   tasks for MAPLE-P, MAPLE-R, LSTM and Neighbor.
//! - **q4** ([`q4`]): fine-tuning on unseen tasks from None, Neighbor, LSTM,
//!   MAPLE-P and MAPLE-R: return against fine-tune iteration.
//! - **q3** ([`q3`]): depth N (MAPLE-P/R), grouping (MAPLE-P/R against NoGrouping-P/R)
//!   and number of training tasks m (MAPLE-P/R), train and test returns.
//!   Files: `q3.csv`, `q3_per_task.csv`, `q3_table.{csv,json,md}`, `test_tasks.csv`, `q3_depth`,
//!   `q3_grouping`, `q3_tasks` (each SVG and PNG).
//!
//! Every figure has one panel per optimizer, mean line and ±std band over seeds.
//! Every long CSV carries each cell's K; every experiment also writes a
//! per-task file ([`per_task`]: train and test tasks with their parameters
//! and returns, training tasks with their group), read by
//! `maple experiment report` ([`claims`]).
//!
//! What every experiment takes and shares (the common arguments, the table
//! header, the test tasks' seed label) is [`common`]'s; this file only
//! declares the modules and dispatches the subcommands.

pub(crate) mod cells;
mod claims;
mod common;
mod curves;
pub(crate) mod per_task;
mod q1;
mod q2;
mod q3;
mod q4;
pub(crate) mod report;
pub(crate) mod settings;

use clap::Subcommand;
use std::process::ExitCode;

#[derive(Subcommand)]
pub enum ExperimentCommand {
    /// Q1: training curves of MAPLE-P, MAPLE-R, LSTM and Single.
    Q1(q1::Q1Args),
    /// Q2: test curves, the meta-policy after iteration 0, K, 2K, … on unseen tasks.
    Q2(q2::Q2Args),
    /// Q3: depth N, grouping against NoGrouping, and training-task count m.
    Q3(q3::Q3Args),
    /// Q4: fine-tuning on unseen tasks from None, Neighbor, LSTM, MAPLE-P and MAPLE-R.
    Q4(q4::Q4Args),
    /// The paper's claims judged by a rule over experiment folders (docs/REPORT.md).
    Report(claims::ReportArgs),
}

pub fn run(c: ExperimentCommand) -> anyhow::Result<ExitCode> {
    match c {
        ExperimentCommand::Q1(a) => q1::run(a),
        ExperimentCommand::Q2(a) => q2::run(a),
        ExperimentCommand::Q3(a) => q3::run(a),
        ExperimentCommand::Q4(a) => q4::run(a),
        ExperimentCommand::Report(a) => claims::run(a),
    }
}
