//! `maple bench envs`: env steps/s of the MuJoCo plugin through the ABI (host Registry) against
//! the same env driven directly in-process (`maple_env_mujoco::MujocoEnv` on mujoco-rs: the same
//! model, observation, reward and resets, no plugin boundary), on 1 and 2 threads, and two
//! independent processes running the direct loop (the machine's own parallel limit).
//!
//! The direct loop does exactly the work of the plugin, so ABI / direct isolates the boundary.
//! (A bare `mj_step` loop without resets is a different workload: a fallen Humanoid that is
//! never reset has many contacts and steps several times slower than one reset on termination.)
//!
//! Targets (issue 3): ABI / direct ≥ 0.95 on one thread; 2 threads ≥ 1.8× one thread; the
//! 2-thread ABI rate ≥ 0.9 of the two-process direct rate. Each figure is the median of `--runs`.

use anyhow::{Context, bail};
use maple_env_mujoco::EnvKind;
use maple_env_mujoco::bench::{actions, env_steps_per_sec, median, on_threads};
use serde::Serialize;
use std::path::PathBuf;
use std::process::{Command, ExitCode, Stdio};
use std::time::Instant;

#[derive(clap::Args)]
pub struct BenchEnvsArgs {
    /// Env steps per measurement (per thread / process).
    #[arg(long, default_value_t = 20_000)]
    steps: usize,
    /// Comma-separated env ids (default: all six).
    #[arg(long, value_delimiter = ',')]
    envs: Vec<String>,
    /// Runs per figure; medians are reported.
    #[arg(long, default_value_t = 3)]
    runs: usize,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Extra plugin paths (besides the folder of `maple` and MAPLE_PLUGIN_PATH).
    #[arg(long = "plugin")]
    plugins: Vec<PathBuf>,
    /// Internal: run one raw loop and print its rate (used for the two-process figure).
    #[arg(long, hide = true)]
    raw_worker: Option<String>,
}

#[derive(Serialize)]
struct Row {
    env: String,
    raw_1t: f64,
    abi_1t: f64,
    abi_over_raw: f64,
    raw_2t: f64,
    abi_2t: f64,
    abi_2t_over_1t: f64,
    raw_2proc: f64,
    abi_2t_over_2proc: f64,
}

/// One thread stepping a host env (the ABI path), resetting on termination and truncation.
/// The plugin through the host: the same task, actions and resets as the direct loop.
fn abi_rate(
    factory: &dyn maple_core::env::EnvFactory,
    kind: EnvKind,
    steps: usize,
    seed: u64,
) -> anyhow::Result<f64> {
    let spec = factory.spec().clone();
    let mut env = factory.make(&default_task(factory))?;
    let mut obs = vec![0.0; spec.obs_dim];
    let mut terms = vec![0.0; spec.reward_terms.len()];
    let mut a = vec![0.0; spec.act_dim];
    let mut next = actions(kind, seed);
    let mut t_ep = 0;
    env.reset(seed, &mut obs)?;
    let start = Instant::now();
    for t in 0..steps {
        next(&mut a);
        let s = env.step(&a, &mut obs, &mut terms)?;
        t_ep += 1;
        if s.terminated || s.truncated {
            env.reset(seed.wrapping_add(t as u64), &mut obs)?;
            t_ep = 0;
        }
    }
    debug_assert!(t_ep < 1000);
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}

/// Every task parameter at its declared default (Ant's differs from the raw model; see the
/// plugin README), so both paths step the same model.
fn default_task(factory: &dyn maple_core::env::EnvFactory) -> Vec<f64> {
    factory
        .spec()
        .task_params
        .iter()
        .map(|p| p.default_value)
        .collect()
}

fn raw_two_processes(id: &str, steps: usize) -> anyhow::Result<f64> {
    let exe = std::env::current_exe().context("locating the maple binary")?;
    let children: Vec<_> = (0..2)
        .map(|_| {
            Command::new(&exe)
                .args([
                    "bench",
                    "envs",
                    "--raw-worker",
                    id,
                    "--steps",
                    &steps.to_string(),
                ])
                .stdout(Stdio::piped())
                .spawn()
                .context("spawning a raw-loop worker")
        })
        .collect::<Result<_, _>>()?;
    let mut total = 0.0;
    for c in children {
        let out = c.wait_with_output()?;
        if !out.status.success() {
            bail!("raw-loop worker for {id} failed");
        }
        total += String::from_utf8_lossy(&out.stdout)
            .trim()
            .parse::<f64>()
            .context("worker output")?;
    }
    Ok(total)
}

pub fn run(a: BenchEnvsArgs) -> anyhow::Result<ExitCode> {
    if let Some(id) = &a.raw_worker {
        let kind = EnvKind::from_id(id).with_context(|| format!("unknown env {id}"))?;
        let factory = maple_env_host::Registry::discover(&a.plugins)?.factory(id)?;
        println!(
            "{}",
            env_steps_per_sec(kind, &default_task(factory.as_ref()), a.steps, 1)?
        );
        return Ok(ExitCode::SUCCESS);
    }
    let kinds: Vec<EnvKind> = if a.envs.is_empty() {
        EnvKind::ALL.to_vec()
    } else {
        a.envs
            .iter()
            .map(|id| EnvKind::from_id(id).with_context(|| format!("unknown env {id}")))
            .collect::<anyhow::Result<_>>()?
    };
    let registry =
        maple_env_host::Registry::discover(&a.plugins).context("discovering env plugins")?;
    let runs = a.runs.max(1);
    let mut rows = Vec::new();
    for kind in kinds {
        let id = kind.id();
        let factory = registry.factory(id).with_context(|| {
            format!("{id}: is libmaple_env_mujoco.so next to maple (cargo build --workspace)?")
        })?;
        let m = |f: &dyn Fn() -> anyhow::Result<f64>| -> anyhow::Result<f64> {
            let v: Vec<f64> = (0..runs).map(|_| f()).collect::<anyhow::Result<_>>()?;
            Ok(median(&v))
        };
        let steps = a.steps;
        let task = default_task(factory.as_ref());
        let raw_1t = m(&|| Ok(env_steps_per_sec(kind, &task, steps, 1)?))?;
        let abi_1t = m(&|| abi_rate(factory.as_ref(), kind, steps, 1))?;
        let raw_2t = m(&|| {
            on_threads(2, |i| {
                env_steps_per_sec(kind, &task, steps, i as u64 + 1).map_err(|e| e.to_string())
            })
            .map_err(anyhow::Error::msg)
        })?;
        let abi_2t = m(&|| {
            on_threads(2, |i| {
                abi_rate(factory.as_ref(), kind, steps, i as u64 + 1).map_err(|e| format!("{e:#}"))
            })
            .map_err(anyhow::Error::msg)
        })?;
        let raw_2proc = m(&|| raw_two_processes(id, steps))?;
        rows.push(Row {
            env: id.to_string(),
            raw_1t,
            abi_1t,
            abi_over_raw: abi_1t / raw_1t,
            raw_2t,
            abi_2t,
            abi_2t_over_1t: abi_2t / abi_1t,
            raw_2proc,
            abi_2t_over_2proc: abi_2t / raw_2proc,
        });
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        println!(
            "| env | direct 1t | ABI 1t | ABI/direct | direct 2t | ABI 2t | ABI 2t/1t | direct 2 proc | ABI 2t / 2 proc |\n| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
        );
        for r in &rows {
            println!(
                "| {} | {:.0} | {:.0} | {:.3} | {:.0} | {:.0} | {:.2} | {:.0} | {:.3} |",
                r.env,
                r.raw_1t,
                r.abi_1t,
                r.abi_over_raw,
                r.raw_2t,
                r.abi_2t,
                r.abi_2t_over_1t,
                r.raw_2proc,
                r.abi_2t_over_2proc
            );
        }
        println!(
            "(env steps/s, medians of {runs} runs of {} steps per thread/process)",
            a.steps
        );
    }
    Ok(ExitCode::SUCCESS)
}
