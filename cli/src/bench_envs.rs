//! `maple bench envs`: env steps/s of the MuJoCo plugin through the ABI (host Registry) against
//! a raw mujoco-rs loop on the same model in the same process, on 1 and 2 threads, and two
//! independent processes stepping the raw model (the machine's own parallel limit).
//!
//! Targets (issue 3): ABI / raw ≥ 0.95 on one thread; 2 threads ≥ 1.8× one thread; the
//! 2-thread ABI rate ≥ 0.9 of the two-process raw rate. Each figure is the median of `--runs`.

use anyhow::{Context, bail};
use maple_env_mujoco::EnvKind;
use maple_env_mujoco::bench::{median, on_threads, raw_steps_per_sec};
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
fn abi_rate(
    factory: &dyn maple_core::env::EnvFactory,
    steps: usize,
    seed: u64,
) -> anyhow::Result<f64> {
    let spec = factory.spec().clone();
    let task: Vec<f64> = spec.task_params.iter().map(|p| p.default_value).collect();
    let mut env = factory.make(&task)?;
    let mut obs = vec![0.0; spec.obs_dim];
    let mut terms = vec![0.0; spec.reward_terms.len()];
    let mut a = vec![0.0; spec.act_dim];
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    env.reset(seed, &mut obs)?;
    let start = Instant::now();
    for t in 0..steps {
        for (i, ai) in a.iter_mut().enumerate() {
            // xorshift64: cheap pseudo-random actions inside the box.
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let u = (x >> 11) as f64 / (1u64 << 53) as f64;
            *ai = spec.act_low[i] + (spec.act_high[i] - spec.act_low[i]) * u;
        }
        let s = env.step(&a, &mut obs, &mut terms)?;
        if s.terminated || s.truncated {
            env.reset(seed.wrapping_add(t as u64), &mut obs)?;
        }
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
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
        println!("{}", raw_steps_per_sec(kind, a.steps, 1)?);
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
        let raw_1t = m(&|| Ok(raw_steps_per_sec(kind, steps, 1)?))?;
        let abi_1t = m(&|| abi_rate(factory.as_ref(), steps, 1))?;
        let raw_2t = m(&|| {
            on_threads(2, |i| {
                raw_steps_per_sec(kind, steps, i as u64 + 1).map_err(|e| e.to_string())
            })
            .map_err(anyhow::Error::msg)
        })?;
        let abi_2t = m(&|| {
            on_threads(2, |i| {
                abi_rate(factory.as_ref(), steps, i as u64 + 1).map_err(|e| format!("{e:#}"))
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
            "| env | raw 1t | ABI 1t | ABI/raw | raw 2t | ABI 2t | ABI 2t/1t | raw 2 proc | ABI 2t / 2 proc |\n| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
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
