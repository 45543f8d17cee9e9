//! The direct-call baseline of `maple bench envs`: env steps/s of [`MujocoEnv`] called
//! in-process (mujoco-rs, no plugin boundary), on 1 and 2 threads and in 2 processes.
//!
//! It does exactly the work `maple bench envs` measures through the ABI, so the two tables side
//! by side isolate the boundary: the same envs, every task parameter at its declared default
//! (Ant's differs from the raw model; see the README), uniform random actions from ChaCha8
//! seeded by the thread or process index + 1 (`lo + (hi - lo) * u`, u = `random::<f64>()`), the
//! first reset with that seed, a reset with `seed + t` on termination and every 1000 steps (the
//! host's time limit). Each figure is the median of `--runs` runs.
//!
//! Run: `cargo bench -p maple-env-mujoco --bench direct [-- --steps N --runs N --envs A,B --json]`.
//! Without `--bench` (as in `cargo test --all-targets`) it runs a smoke version of a few hundred
//! steps per env.

use maple_env_mujoco::{EnvKind, MujocoEnv, MujocoEnvError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::process::{Command, ExitCode, Stdio};
use std::time::Instant;

/// Episode length: the host truncates every MuJoCo env at 1000 steps.
const EPISODE: usize = 1000;

/// Parsed command line.
struct Args {
    steps: usize,
    runs: usize,
    envs: Vec<EnvKind>,
    json: bool,
    /// Internal: run one loop of this env with this seed and print its rate (2-process figure).
    worker: Option<(EnvKind, u64)>,
}

fn parse_env(id: &str) -> Result<EnvKind, String> {
    EnvKind::from_id(id).ok_or_else(|| {
        format!(
            "unknown env {id:?} (this plugin offers {})",
            EnvKind::ALL.map(EnvKind::id).join(", ")
        )
    })
}

fn parse_args() -> Result<Args, String> {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let full = argv.iter().any(|a| a == "--bench");
    let mut args = Args {
        steps: if full { 20_000 } else { 300 },
        runs: if full { 3 } else { 1 },
        envs: EnvKind::ALL.to_vec(),
        json: false,
        worker: None,
    };
    let mut worker_env = None;
    let mut worker_seed = 1;
    let mut it = argv.iter();
    while let Some(flag) = it.next() {
        let mut value = || {
            it.next()
                .ok_or_else(|| format!("{flag} needs a value"))
                .cloned()
        };
        let count = |v: String| {
            v.parse::<usize>()
                .ok()
                .filter(|&n| n >= 1)
                .ok_or_else(|| format!("{flag} takes a whole number >= 1, got {v:?}"))
        };
        match flag.as_str() {
            "--bench" => {}
            "--json" => args.json = true,
            "--steps" => args.steps = count(value()?)?,
            "--runs" => args.runs = count(value()?)?,
            "--envs" => {
                args.envs = value()?
                    .split(',')
                    .map(parse_env)
                    .collect::<Result<_, _>>()?
            }
            "--worker" => worker_env = Some(parse_env(&value()?)?),
            "--worker-seed" => {
                let v = value()?;
                worker_seed = v.parse().map_err(|_| format!("bad --worker-seed {v:?}"))?;
            }
            other => {
                return Err(format!(
                    "unknown argument {other:?} (takes --steps N, --runs N, --envs A,B, --json)"
                ));
            }
        }
    }
    args.worker = worker_env.map(|k| (k, worker_seed));
    Ok(args)
}

/// Every task parameter at its declared default: the task `maple bench envs` creates.
fn default_task(kind: EnvKind) -> Vec<f64> {
    kind.default_task_params()
        .iter()
        .map(|p| p.default.unwrap_or(p.low))
        .collect()
}

/// Steps/s of one thread stepping `kind` directly for `steps` steps.
fn direct_rate(kind: EnvKind, steps: usize, seed: u64) -> Result<f64, MujocoEnvError> {
    let mut env = MujocoEnv::with_task(kind, &default_task(kind), None)?;
    let (lo, hi) = kind.action_bounds();
    let mut obs = vec![0.0; kind.obs_dim()];
    let mut terms = vec![0.0; kind.reward_terms().len()];
    let mut a = vec![0.0; lo.len()];
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut t_ep = 0;
    env.reset(seed, &mut obs)?;
    let start = Instant::now();
    for t in 0..steps {
        for (i, x) in a.iter_mut().enumerate() {
            *x = lo[i] + (hi[i] - lo[i]) * rng.random::<f64>();
        }
        let out = env.step(&a, &mut obs, &mut terms)?;
        t_ep += 1;
        if out.terminated || t_ep == EPISODE {
            env.reset(seed.wrapping_add(t as u64), &mut obs)?;
            t_ep = 0;
        }
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}

/// Two threads at once, seeds 1 and 2; the summed rate.
fn two_threads(kind: EnvKind, steps: usize) -> Result<f64, String> {
    std::thread::scope(|s| {
        let handles: Vec<_> = (1..=2u64)
            .map(|seed| s.spawn(move || direct_rate(kind, steps, seed)))
            .collect();
        let mut total = 0.0;
        for h in handles {
            total += h
                .join()
                .map_err(|_| "a benchmark thread panicked".to_string())?
                .map_err(|e| e.to_string())?;
        }
        Ok(total)
    })
}

/// Two processes of this binary at once, seeds 1 and 2; the summed rate.
fn two_processes(kind: EnvKind, steps: usize) -> Result<f64, String> {
    let exe = std::env::current_exe().map_err(|e| format!("locating this benchmark: {e}"))?;
    let children = (1..=2u64)
        .map(|seed| {
            Command::new(&exe)
                .args(["--worker", kind.id(), "--worker-seed", &seed.to_string()])
                .args(["--steps", &steps.to_string()])
                .stdout(Stdio::piped())
                .spawn()
                .map_err(|e| format!("spawning a worker process: {e}"))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut total = 0.0;
    for c in children {
        let out = c
            .wait_with_output()
            .map_err(|e| format!("waiting for a worker: {e}"))?;
        let text = String::from_utf8_lossy(&out.stdout);
        if !out.status.success() {
            return Err(format!("the worker process for {} failed", kind.id()));
        }
        total += text
            .trim()
            .parse::<f64>()
            .map_err(|_| format!("worker printed {text:?}, not a rate"))?;
    }
    Ok(total)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn run(args: &Args) -> Result<(), String> {
    if let Some((kind, seed)) = args.worker {
        println!(
            "{}",
            direct_rate(kind, args.steps, seed).map_err(|e| e.to_string())?
        );
        return Ok(());
    }
    let mut rows = Vec::new();
    for &kind in &args.envs {
        let m = |f: &dyn Fn() -> Result<f64, String>| -> Result<f64, String> {
            Ok(median(
                (0..args.runs).map(|_| f()).collect::<Result<_, _>>()?,
            ))
        };
        let one = m(&|| direct_rate(kind, args.steps, 1).map_err(|e| e.to_string()))?;
        let two = m(&|| two_threads(kind, args.steps))?;
        let procs = m(&|| two_processes(kind, args.steps))?;
        rows.push((kind.id(), one, two, procs));
    }
    if args.json {
        let items: Vec<serde_json::Value> = rows
            .iter()
            .map(|&(id, one, two, procs)| {
                serde_json::json!({
                    "env": id,
                    "direct_1t": one,
                    "direct_2t": two,
                    "direct_2t_over_1t": two / one,
                    "direct_2proc": procs,
                })
            })
            .collect();
        let text = serde_json::to_string_pretty(&items).map_err(|e| e.to_string())?;
        println!("{text}");
    } else {
        println!(
            "| env | direct 1t | direct 2t | direct 2t/1t | direct 2 proc |\n| --- | ---: | ---: | ---: | ---: |"
        );
        for (id, one, two, procs) in &rows {
            println!(
                "| {id} | {one:.0} | {two:.0} | {:.2} | {procs:.0} |",
                two / one
            );
        }
        println!(
            "(env steps/s of MujocoEnv called in-process, medians of {} runs of {} steps per thread/process)",
            args.runs, args.steps
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    match parse_args().and_then(|a| run(&a)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
