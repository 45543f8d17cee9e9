//! The cost of the plugin ABI: steps/s of `PointGoal-v0` through the host
//! (dlopen'ed cdylib, `dyn Env`, clipping, finiteness checks, time limit,
//! catch_unwind in the plugin) against the same type called in-process
//! (`maple_env_toy::PointGoal` via `PluginEnv`), one thread.
//!
//! Two step sizes: the bare toy step (tens of ns, so the ABI cost dominates)
//! and a "MuJoCo-sized" step (`work=N` option, calibrated to ~20 µs), where
//! the host path should keep >= 0.95 of the direct speed.
//!
//! Run: `cargo bench -p maple-env-host --bench abi` (without `--bench`, as in
//! `cargo test --all-targets`, it runs a few-millisecond smoke version).
//! Reports the median of RUNS runs, interleaving host and direct runs.

use maple_core::env::Env;
use maple_env_abi::export::PluginEnv;
use maple_env_host::Registry;
use maple_env_toy::PointGoal;
use std::path::PathBuf;
use std::time::Instant;

const GOAL_ANGLE: f64 = 0.7;
const EPISODE: u32 = 50;

fn toy_lib() -> PathBuf {
    let exe = std::env::current_exe().expect("own path");
    let name = format!("libmaple_env_toy{}", std::env::consts::DLL_SUFFIX);
    exe.ancestors()
        .skip(1)
        .take(2)
        .flat_map(|d| [d.join(&name), d.join("deps").join(&name)])
        .find(|p| p.is_file())
        .unwrap_or_else(|| panic!("{name} not found near {}", exe.display()))
}

/// Deterministic actions in [-1, 1]^2 that change every step.
fn action(t: u32, a: &mut [f64; 2]) {
    let x = f64::from(t % 17) / 8.0 - 1.0;
    a[0] = x;
    a[1] = -x * 0.5;
}

/// Seconds for `steps` steps (whole episodes) of the direct type.
fn run_direct(env: &mut PointGoal, steps: u64) -> f64 {
    let (mut obs, mut terms, mut a) = ([0.0; 2], [0.0; 2], [0.0; 2]);
    let mut sum = 0.0;
    let start = Instant::now();
    let mut done = 0;
    let mut seed = 0;
    while done < steps {
        env.reset(seed, &mut obs).expect("reset");
        seed += 1;
        for t in 0..EPISODE {
            action(t, &mut a);
            sum += env.step(&a, &mut obs, &mut terms).expect("step").reward;
        }
        done += u64::from(EPISODE);
    }
    let secs = start.elapsed().as_secs_f64();
    std::hint::black_box(sum);
    secs
}

/// Seconds for `steps` steps through the host's `dyn Env`.
fn run_host(env: &mut dyn Env, steps: u64) -> f64 {
    let (mut obs, mut terms, mut a) = ([0.0; 2], [0.0; 2], [0.0; 2]);
    let mut sum = 0.0;
    let start = Instant::now();
    let mut done = 0;
    let mut seed = 0;
    while done < steps {
        env.reset(seed, &mut obs).expect("reset");
        seed += 1;
        for t in 0..EPISODE {
            action(t, &mut a);
            let s = env.step(&a, &mut obs, &mut terms).expect("step");
            sum += s.reward;
            if s.done() {
                break;
            }
        }
        done += u64::from(EPISODE);
    }
    let secs = start.elapsed().as_secs_f64();
    std::hint::black_box(sum);
    secs
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

struct Row {
    label: String,
    direct: f64,
    host: f64,
}

fn measure(reg: &Registry, label: &str, options: Option<&str>, steps: u64, runs: usize) -> Row {
    let mut direct_env = PointGoal::new(&[GOAL_ANGLE], options).expect("direct env");
    let factory = reg
        .factory_with_options("PointGoal-v0", options, None)
        .expect("factory");
    let mut host_env = factory.make(&[GOAL_ANGLE]).expect("host env");
    // Warm-up.
    run_direct(&mut direct_env, steps / 10 + 50);
    run_host(&mut *host_env, steps / 10 + 50);
    let (mut d, mut h) = (Vec::new(), Vec::new());
    for _ in 0..runs {
        d.push(steps as f64 / run_direct(&mut direct_env, steps));
        h.push(steps as f64 / run_host(&mut *host_env, steps));
    }
    Row {
        label: label.to_string(),
        direct: median(d),
        host: median(h),
    }
}

fn main() {
    let full = std::env::args().any(|a| a == "--bench");
    let (runs, light_steps, heavy_steps) = if full {
        (11, 2_000_000, 20_000)
    } else {
        (1, 10_000, 100)
    };
    let mut reg = Registry::new();
    reg.add_path(&toy_lib()).expect("load the toy plugin");

    // A fixed amount of dummy work per step (~20 µs on an idle 2020s x86 core);
    // the table reports the measured direct step time, so no calibration noise.
    let work = 1500u32;

    let rows = [
        measure(&reg, "toy step", None, light_steps, runs),
        measure(
            &reg,
            &format!("~20 µs step (work={work})"),
            Some(&format!("work={work}")),
            heavy_steps,
            runs,
        ),
    ];
    println!("(heavy direct step: {:.1} µs)", 1e6 / rows[1].direct);
    println!("ABI overhead, PointGoal-v0, one thread, median of {runs} run(s)");
    println!(
        "{:<28} {:>14} {:>14} {:>12} {:>16}",
        "step", "direct st/s", "host st/s", "host/direct", "overhead ns/st"
    );
    for r in &rows {
        let overhead_ns = (1.0 / r.host - 1.0 / r.direct) * 1e9;
        println!(
            "{:<28} {:>14.0} {:>14.0} {:>12.3} {:>16.1}",
            r.label,
            r.direct,
            r.host,
            r.host / r.direct,
            overhead_ns
        );
    }
}
