//! Step-rate measurement helpers, used by `maple bench envs`.
//!
//! Why here: the raw loop needs mujoco-rs and the embedded models, which the CLI gets through
//! this rlib rather than a second copy. Every rate is env steps per second (one env step =
//! frame_skip MuJoCo steps), with pseudo-random actions from a fixed seed.

use crate::rng::SplitMix64;
use crate::{EnvKind, MujocoEnv, MujocoEnvError, env as envs};
use mujoco_rs::prelude::MjData;
use std::sync::Arc;
use std::time::Instant;

/// Episode length of the raw loop: it resets every 1000 steps, as the time limit would.
const EPISODE: usize = 1000;

/// Uniform random actions inside the bounds, seeded; the same stream for every path measured.
pub fn actions(kind: EnvKind, seed: u64) -> impl FnMut(&mut [f64]) {
    let (lo, hi) = kind.action_bounds();
    let mut rng = SplitMix64::new(seed);
    move |a: &mut [f64]| {
        for (i, x) in a.iter_mut().enumerate() {
            *x = rng.uniform(lo[i], hi[i]);
        }
    }
}

/// The raw mujoco-rs loop on the unmodified model: write ctrl, `mj_step` × frame_skip,
/// `mj_rnePostConstraint`; no observation or reward. This is the ceiling an env can reach.
pub fn raw_steps_per_sec(kind: EnvKind, steps: usize, seed: u64) -> Result<f64, MujocoEnvError> {
    let model = Arc::new(envs::base_model(kind)?.clone());
    let mut data = MjData::try_new(model).map_err(|e| MujocoEnvError::Model(e.to_string()))?;
    let mut next = actions(kind, seed);
    let mut a = vec![0.0; kind.action_bounds().0.len()];
    let start = Instant::now();
    for t in 0..steps {
        if t % EPISODE == 0 {
            data.reset();
            data.forward();
        }
        next(&mut a);
        data.ctrl_mut().copy_from_slice(&a);
        for _ in 0..kind.frame_skip() {
            data.step();
        }
        data.rne_post_constraint();
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}

/// [`MujocoEnv`] called directly (observation and reward included, no ABI) for task
/// parameters `task` (empty = the unmodified model), resetting on termination and every
/// 1000 steps: the same work the plugin does behind the ABI.
pub fn env_steps_per_sec(
    kind: EnvKind,
    task: &[f64],
    steps: usize,
    seed: u64,
) -> Result<f64, MujocoEnvError> {
    let mut env = if task.is_empty() {
        MujocoEnv::new(kind)?
    } else {
        MujocoEnv::with_task(kind, task, None)?
    };
    let mut obs = vec![0.0; kind.obs_dim()];
    let mut terms = vec![0.0; kind.reward_terms().len()];
    let mut next = actions(kind, seed);
    let mut a = vec![0.0; kind.action_bounds().0.len()];
    let mut t_ep = 0;
    env.reset(seed, &mut obs)?;
    let start = Instant::now();
    for t in 0..steps {
        next(&mut a);
        let out = env.step(&a, &mut obs, &mut terms)?;
        t_ep += 1;
        if out.terminated || t_ep == EPISODE {
            env.reset(seed.wrapping_add(t as u64), &mut obs)?;
            t_ep = 0;
        }
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}

/// Run `f` on `threads` threads at once; the summed rate (each thread reports its own).
pub fn on_threads<F>(threads: usize, f: F) -> Result<f64, String>
where
    F: Fn(usize) -> Result<f64, String> + Sync,
{
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|i| {
                let f = &f;
                s.spawn(move || f(i))
            })
            .collect();
        let mut total = 0.0;
        for h in handles {
            total += h
                .join()
                .map_err(|_| "a benchmark thread panicked".to_string())??;
        }
        Ok(total)
    })
}

/// Median of `xs` (NaN-free); 0 for an empty slice.
pub fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => 0.0,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}
