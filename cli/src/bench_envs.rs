//! `maple bench envs`: env steps/s of env plugins through the ABI (host Registry, `dyn Env`:
//! clipping, finiteness checks, time limit), on 1 and 2 threads and in 2 processes.
//!
//! The binary depends on no plugin, so the in-process baseline (the same env called directly,
//! no boundary) lives in the plugin's crate: `cargo bench -p maple-env-mujoco --bench direct`
//! does the same work (envs, default task, actions, resets) as this loop, so the two tables side
//! by side isolate the boundary (BENCHMARKS.md).
//!
//! Targets (issue 3): ABI / direct ≥ 0.95 on one thread; 2 threads ≥ 1.8× one thread; the
//! 2-thread rate ≥ 0.9 of two independent processes. Each figure is the median of `--runs`.

use anyhow::{Context, bail};
use maple_core::env::EnvFactory;
use rand::{Rng, SeedableRng};
use serde::Serialize;
use std::path::PathBuf;
use std::process::{Command, ExitCode, Stdio};
use std::time::Instant;

/// The paper's six MuJoCo envs, measured when `--envs` is not given.
const PAPER_ENVS: [&str; 6] = [
    "Swimmer-v5",
    "HalfCheetah-v5",
    "Walker2d-v5",
    "Ant-v5",
    "Humanoid-v5",
    "HumanoidStandup-v5",
];

/// Where the in-process baseline of the MuJoCo envs is measured.
const DIRECT_BASELINE: &str = "cargo bench -p maple-env-mujoco --bench direct";

#[derive(clap::Args)]
pub struct BenchEnvsArgs {
    /// Env steps per measurement (per thread / process).
    #[arg(long, default_value_t = 20_000)]
    steps: usize,
    /// Comma-separated env ids of any loaded plugin (default: the six MuJoCo envs).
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
    /// Internal: run one ABI loop of this env and print its rate (the two-process figure).
    #[arg(long, hide = true)]
    abi_worker: Option<String>,
    /// Internal: the seed of `--abi-worker`.
    #[arg(long, hide = true, default_value_t = 1)]
    worker_seed: u64,
}

#[derive(Serialize)]
struct Row {
    env: String,
    abi_1t: f64,
    abi_2t: f64,
    abi_2t_over_1t: f64,
    abi_2proc: f64,
    abi_2t_over_2proc: f64,
}

/// Steps/s of one thread stepping a host env: every task parameter at its declared default,
/// uniform random actions from ChaCha8 seeded by `seed` (`lo + (hi - lo) * u`), the first reset
/// with `seed`, a reset with `seed + t` on termination or truncation: the work of the direct
/// baseline, through the boundary.
fn abi_rate(factory: &dyn EnvFactory, steps: usize, seed: u64) -> anyhow::Result<f64> {
    let spec = factory.spec().clone();
    let mut env = factory.make(&default_task(factory))?;
    let mut obs = vec![0.0; spec.obs_dim];
    let mut terms = vec![0.0; spec.reward_terms.len()];
    let mut a = vec![0.0; spec.act_dim];
    let mut rng = maple_core::seed::Rng::seed_from_u64(seed);
    env.reset(seed, &mut obs)?;
    let start = Instant::now();
    for t in 0..steps {
        for (i, x) in a.iter_mut().enumerate() {
            let (lo, hi) = (spec.act_low[i], spec.act_high[i]);
            *x = lo + (hi - lo) * rng.random::<f64>();
        }
        let s = env.step(&a, &mut obs, &mut terms)?;
        if s.terminated || s.truncated {
            env.reset(seed.wrapping_add(t as u64), &mut obs)?;
        }
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}

/// Every task parameter at its declared default (Ant's differs from the raw model; see the
/// plugin README), as the direct baseline creates it.
fn default_task(factory: &dyn EnvFactory) -> Vec<f64> {
    factory
        .spec()
        .task_params
        .iter()
        .map(|p| p.default_value)
        .collect()
}

/// Two threads at once, seeds 1 and 2; the summed rate.
fn abi_two_threads(factory: &dyn EnvFactory, steps: usize) -> anyhow::Result<f64> {
    std::thread::scope(|s| {
        let handles: Vec<_> = (1..=2u64)
            .map(|seed| s.spawn(move || abi_rate(factory, steps, seed)))
            .collect();
        let mut total = 0.0;
        for h in handles {
            total += h
                .join()
                .map_err(|_| anyhow::anyhow!("a benchmark thread panicked"))??;
        }
        Ok(total)
    })
}

/// Two `maple` processes at once running the ABI loop, seeds 1 and 2; the summed rate (the
/// machine's own parallel limit, which two threads in one process should reach).
fn abi_two_processes(id: &str, steps: usize, plugins: &[PathBuf]) -> anyhow::Result<f64> {
    let exe = std::env::current_exe().context("locating the maple binary")?;
    let children: Vec<_> = (1..=2u64)
        .map(|seed| {
            let mut c = Command::new(&exe);
            c.args(["bench", "envs", "--abi-worker", id])
                .args(["--worker-seed", &seed.to_string()])
                .args(["--steps", &steps.to_string()]);
            for p in plugins {
                c.arg("--plugin").arg(p);
            }
            c.stdout(Stdio::piped())
                .spawn()
                .context("spawning an ABI-loop worker")
        })
        .collect::<Result<_, _>>()?;
    let mut total = 0.0;
    for c in children {
        let out = c.wait_with_output()?;
        if !out.status.success() {
            bail!("the ABI-loop worker for {id} failed");
        }
        total += String::from_utf8_lossy(&out.stdout)
            .trim()
            .parse::<f64>()
            .context("worker output")?;
    }
    Ok(total)
}

pub fn run(a: BenchEnvsArgs) -> anyhow::Result<ExitCode> {
    if a.steps == 0 || a.runs == 0 {
        bail!("--steps and --runs must be at least 1");
    }
    let registry =
        maple_env_host::Registry::discover(&a.plugins).context("discovering env plugins")?;
    if let Some(id) = &a.abi_worker {
        let factory = registry.factory(id)?;
        println!("{}", abi_rate(factory.as_ref(), a.steps, a.worker_seed)?);
        return Ok(ExitCode::SUCCESS);
    }
    let ids: Vec<String> = if a.envs.is_empty() {
        PAPER_ENVS.map(String::from).to_vec()
    } else {
        a.envs.clone()
    };
    let mut rows = Vec::new();
    for id in &ids {
        let factory = registry.factory(id).with_context(|| {
            format!("{id}: is its plugin (e.g. libmaple_env_mujoco.so) next to maple?")
        })?;
        let f = factory.as_ref();
        let m = |g: &dyn Fn() -> anyhow::Result<f64>| -> anyhow::Result<f64> {
            let v: Vec<f64> = (0..a.runs).map(|_| g()).collect::<anyhow::Result<_>>()?;
            Ok(median(&v))
        };
        let abi_1t = m(&|| abi_rate(f, a.steps, 1))?;
        let abi_2t = m(&|| abi_two_threads(f, a.steps))?;
        let abi_2proc = m(&|| abi_two_processes(id, a.steps, &a.plugins))?;
        rows.push(Row {
            env: id.clone(),
            abi_1t,
            abi_2t,
            abi_2t_over_1t: abi_2t / abi_1t,
            abi_2proc,
            abi_2t_over_2proc: abi_2t / abi_2proc,
        });
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        println!(
            "| env | ABI 1t | ABI 2t | ABI 2t/1t | ABI 2 proc | ABI 2t / 2 proc |\n| --- | ---: | ---: | ---: | ---: | ---: |"
        );
        for r in &rows {
            println!(
                "| {} | {:.0} | {:.0} | {:.2} | {:.0} | {:.3} |",
                r.env, r.abi_1t, r.abi_2t, r.abi_2t_over_1t, r.abi_2proc, r.abi_2t_over_2proc
            );
        }
        println!(
            "(env steps/s through the plugin ABI, medians of {} runs of {} steps per thread/process; \
             the in-process baseline of the MuJoCo envs: `{DIRECT_BASELINE}`)",
            a.runs, a.steps
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Median of `xs` (NaN-free); 0 for an empty slice.
fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => 0.0,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}
