//! What every experiment takes and shares: the common arguments
//! ([`CommonArgs`]: env, grid, budget, cell settings, output folder), the
//! JSON header of every table, who a trained cell's per-task rows are about,
//! the test tasks' seed label and the sweep limit.

use super::cells::{self, CellFolder, CellResult};
use super::per_task::Who;
use super::settings::CellSettings;
use crate::optimizers::OptimizerName;
use crate::plugins::PluginArgs;
use std::path::PathBuf;
use std::process::ExitCode;

/// The label of the experiments' test tasks' child seeds.
pub(super) const TEST_LABEL: &str = "experiment-test-task";
/// At most this many values in a sweep (--depths, --task-counts).
pub(super) const MAX_SWEEP: usize = 64;

/// What every experiment takes.
#[derive(clap::Args)]
pub struct CommonArgs {
    /// Env id (`maple envs list`).
    #[arg(long)]
    pub(super) env: String,
    #[command(flatten)]
    pub(super) grid: cells::GridArgs,
    /// Env-step budget of each trained policy, the same in every cell
    /// [default: the config file's, else none: --iterations only].
    #[arg(long)]
    pub(super) env_steps: Option<u64>,
    #[command(flatten)]
    pub(super) settings: CellSettings,
    /// Output folder (cells under runs/, the combined files at the top).
    #[arg(long)]
    pub(super) out: PathBuf,
    /// Print the table as JSON.
    #[arg(long)]
    pub(super) json: bool,
    #[command(flatten)]
    pub(super) plugins: PluginArgs,
}

impl CommonArgs {
    pub(super) fn check(&self) -> anyhow::Result<(crate::config::RunConfig, Vec<OptimizerName>)> {
        let optimizers = self.grid.check()?;
        if let Some(b) = self.env_steps {
            anyhow::ensure!(b >= 1, "--env-steps must be at least 1");
        }
        Ok((self.settings.base(&self.env, self.env_steps)?, optimizers))
    }

    pub(super) fn folder(&self) -> CellFolder {
        CellFolder {
            out: self.out.clone(),
            owner: &crate::run_folder::EXPERIMENT,
            plugins: self.plugins.clone(),
            threads: self.settings.threads,
        }
    }

    /// Print the table (JSON with --json) once the files are written.
    pub(super) fn finish(&self, json: &serde_json::Value, md: &str) -> anyhow::Result<ExitCode> {
        if self.json {
            println!("{}", serde_json::to_string_pretty(json)?);
        } else {
            print!("{}", std::fs::read_to_string(self.out.join(md))?);
            println!("files: {}", self.out.display());
        }
        Ok(ExitCode::SUCCESS)
    }
}

/// Who the per-task rows of a trained cell are about.
pub(super) fn who<'a>(experiment: &'a str, r: &'a CellResult, method: &'a str) -> Who<'a> {
    Who {
        experiment,
        cfg: &r.cell.cfg,
        method,
        k: r.outcome.as_ref().ok().and_then(|d| d.k),
    }
}

/// The JSON header every experiment's table starts with.
pub(super) fn header(
    experiment: &str,
    c: &CommonArgs,
    base: &crate::config::RunConfig,
) -> serde_json::Value {
    serde_json::json!({
        "experiment": experiment,
        "env": c.env,
        "env_steps_per_policy": base.env_steps,
        "iterations_limit": base.iterations,
        "train_tasks": base.train_tasks,
        "depth": base.depth,
        "policy": base.policy.to_string(),
        "seeds": c.grid.seeds,
    })
}
