//! `maple envs list` and `maple envs check`: what plugins offer, and whether
//! an env keeps the contract the method relies on.

use crate::plugins::{PluginArgs, registry};
use anyhow::Context;
use maple_env_host::{CheckConfig, EnvEntry, check_env};
use std::process::ExitCode;

#[derive(clap::Subcommand)]
pub enum EnvsCommand {
    /// List every env of the loaded plugins: sizes, task parameters, step limit, file.
    List(ListArgs),
    /// Run the conformance checks on one env; exits non-zero naming the failed checks.
    Check(CheckArgs),
}

#[derive(clap::Args)]
pub struct ListArgs {
    #[command(flatten)]
    plugins: PluginArgs,
    /// Print a JSON array instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
pub struct CheckArgs {
    /// The env id, e.g. PointGoal-v0.
    env_id: String,
    #[command(flatten)]
    plugins: PluginArgs,
    /// Options string passed to the plugin's create (its meaning is the plugin's).
    #[arg(long)]
    options: Option<String>,
    /// Seed of the check episodes.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(c: EnvsCommand) -> anyhow::Result<ExitCode> {
    match c {
        EnvsCommand::List(a) => list(a),
        EnvsCommand::Check(a) => check(a),
    }
}

fn list(a: ListArgs) -> anyhow::Result<ExitCode> {
    let envs = registry(&a.plugins)?.envs();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&envs)?);
    } else if envs.is_empty() {
        println!(
            "no env plugins found (looked next to the maple binary and in MAPLE_PLUGIN_PATH; add --plugin PATH)"
        );
    } else {
        print!("{}", table(&envs));
    }
    Ok(ExitCode::SUCCESS)
}

/// The `envs list` table, columns padded to their widest cell.
fn table(envs: &[EnvEntry]) -> String {
    let header = [
        "ID",
        "OBS",
        "ACT",
        "TASK PARAMS [low, high] default",
        "STEPS",
        "PLUGIN",
    ];
    let rows: Vec<[String; 6]> = envs
        .iter()
        .map(|e| {
            let s = &e.spec;
            let params = if s.task_params.is_empty() {
                "-".to_string()
            } else {
                s.task_params
                    .iter()
                    .map(|p| {
                        format!(
                            "{} [{}, {}] {}",
                            p.name,
                            fmt(p.low),
                            fmt(p.high),
                            fmt(p.default_value)
                        )
                    })
                    .collect::<Vec<_>>()
                    .join("; ")
            };
            [
                s.id.clone(),
                s.obs_dim.to_string(),
                s.act_dim.to_string(),
                params,
                s.max_episode_steps.to_string(),
                e.plugin_path.display().to_string(),
            ]
        })
        .collect();
    let mut width = header.map(str::len);
    for r in &rows {
        for (w, c) in width.iter_mut().zip(r) {
            *w = (*w).max(c.chars().count());
        }
    }
    let mut out = String::new();
    let mut line = |cells: &[&str]| {
        let padded: Vec<String> = cells
            .iter()
            .zip(width)
            .map(|(c, w)| format!("{c:<w$}"))
            .collect();
        out.push_str(padded.join("  ").trim_end());
        out.push('\n');
    };
    line(&header);
    for r in &rows {
        line(&r.each_ref().map(String::as_str));
    }
    out
}

/// Short numbers for the table (full precision is in --json).
fn fmt(x: f64) -> String {
    let s = format!("{x:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

fn check(a: CheckArgs) -> anyhow::Result<ExitCode> {
    let reg = registry(&a.plugins)?;
    let factory = reg
        .host_factory(&a.env_id, a.options.as_deref(), None)
        .with_context(|| format!("checking env `{}`", a.env_id))?;
    let plugin = factory.plugin().path().display().to_string();
    let config = CheckConfig {
        seed: a.seed,
        ..CheckConfig::default()
    };
    let report = check_env(&factory, &config);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("checking {} (plugin {plugin})", report.env_id);
        for c in &report.checks {
            let mark = if c.passed { "PASS" } else { "FAIL" };
            println!("  {mark} {:<26} {}", c.name, c.detail);
        }
    }
    let failed: Vec<_> = report.failures().collect();
    if let Some(first) = failed.first() {
        let names: Vec<&str> = failed.iter().map(|c| c.name).collect();
        anyhow::bail!(
            "env {} (plugin {plugin}) failed {} check(s): {}; first: {}: {}",
            report.env_id,
            failed.len(),
            names.join(", "),
            first.name,
            first.detail
        );
    }
    if !a.json {
        println!("all {} checks passed", report.checks.len());
    }
    Ok(ExitCode::SUCCESS)
}
