//! The conformance checker behind `maple envs check` (after Gymnasium's
//! `check_env` and dm_env's test mixin): runs any [`EnvFactory`] through the
//! contract the method relies on and reports every check by name.
//!
//! Checks, in order: `spec`, `create_default`, `create_low`, `create_high`,
//! `bad_task_params_refused`, `reset`, `step`, `same_seed_same_trajectory`,
//! `other_seed_differs`, `truncation_at_limit`, `action_bounds_clipped`,
//! `nan_action_refused`. A panic inside a check is a failed check, not a crash.

use maple_core::env::{Env, EnvError, EnvFactory, EnvSpec};
use serde::Serialize;
use std::panic::{AssertUnwindSafe, catch_unwind};

/// Settings of [`check_env`].
#[derive(Debug, Clone)]
pub struct CheckConfig {
    /// Seed of the episodes and of the pseudo-random test actions. Default 0.
    pub seed: u64,
    /// Longest episode the checker steps through (protects against huge
    /// step limits). Default 100,000.
    pub max_steps: u32,
}

impl Default for CheckConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            max_steps: 100_000,
        }
    }
}

/// The outcome of one named check.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CheckResult {
    pub name: &'static str,
    pub passed: bool,
    /// What was verified, or why it failed.
    pub detail: String,
}

/// All checks of one env.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CheckReport {
    pub env_id: String,
    pub checks: Vec<CheckResult>,
}

impl CheckReport {
    /// True when every check passed.
    pub fn passed(&self) -> bool {
        self.checks.iter().all(|c| c.passed)
    }
    /// The failed checks.
    pub fn failures(&self) -> impl Iterator<Item = &CheckResult> {
        self.checks.iter().filter(|c| !c.passed)
    }
}

type Outcome = Result<String, String>;

/// Runs every check on `factory` (see the module docs for the list).
pub fn check_env(factory: &dyn EnvFactory, config: &CheckConfig) -> CheckReport {
    let spec = factory.spec().clone();
    let c = Checker {
        factory,
        spec: &spec,
        config,
    };
    let checks: [(&'static str, &dyn Fn() -> Outcome); 12] = [
        ("spec", &|| c.spec()),
        ("create_default", &|| {
            c.create_at("default", defaults(&spec))
        }),
        ("create_low", &|| {
            c.create_at("low", spec.task_params.iter().map(|p| p.low).collect())
        }),
        ("create_high", &|| {
            c.create_at("high", spec.task_params.iter().map(|p| p.high).collect())
        }),
        ("bad_task_params_refused", &|| c.bad_task_params()),
        ("reset", &|| c.reset()),
        ("step", &|| c.step()),
        ("same_seed_same_trajectory", &|| c.same_seed()),
        ("other_seed_differs", &|| c.other_seed()),
        ("truncation_at_limit", &|| c.truncation()),
        ("action_bounds_clipped", &|| c.action_bounds()),
        ("nan_action_refused", &|| c.nan_action()),
    ];
    let checks = checks
        .into_iter()
        .map(|(name, f)| {
            let outcome = catch_unwind(AssertUnwindSafe(f))
                .unwrap_or_else(|p| Err(format!("the check panicked: {}", panic_text(&p))));
            let (passed, detail) = match outcome {
                Ok(d) => (true, d),
                Err(d) => (false, d),
            };
            CheckResult {
                name,
                passed,
                detail,
            }
        })
        .collect();
    CheckReport {
        env_id: spec.id.clone(),
        checks,
    }
}

fn panic_text(p: &Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".into())
}

fn defaults(spec: &EnvSpec) -> Vec<f64> {
    spec.task_params.iter().map(|p| p.default_value).collect()
}

/// One episode as recorded by the checker.
#[derive(Debug, PartialEq)]
struct Trajectory {
    /// Bit patterns of the initial observation and every later one, rewards, terms.
    bits: Vec<u64>,
    steps: u32,
    terminated: bool,
    truncated: bool,
}

struct Checker<'a> {
    factory: &'a dyn EnvFactory,
    spec: &'a EnvSpec,
    config: &'a CheckConfig,
}

impl Checker<'_> {
    fn make(&self) -> Result<Box<dyn Env>, String> {
        self.factory
            .make(&defaults(self.spec))
            .map_err(|e| format!("creating with default task parameters failed: {e}"))
    }

    /// Runs one episode from `seed`, at most `limit` steps, with `action(t, buf)`.
    fn rollout(
        &self,
        env: &mut dyn Env,
        seed: u64,
        limit: u32,
        action: &mut dyn FnMut(u32, &mut [f64]),
    ) -> Result<Trajectory, String> {
        let s = self.spec;
        let mut obs = vec![f64::NAN; s.obs_dim];
        let mut act = vec![0.0; s.act_dim];
        let mut terms = vec![f64::NAN; s.reward_terms.len()];
        env.reset(seed, &mut obs)
            .map_err(|e| format!("reset({seed}): {e}"))?;
        let mut bits: Vec<u64> = obs.iter().map(|v| v.to_bits()).collect();
        let mut t = Trajectory {
            bits: Vec::new(),
            steps: 0,
            terminated: false,
            truncated: false,
        };
        while t.steps < limit {
            action(t.steps, &mut act);
            let step = env
                .step(&act, &mut obs, &mut terms)
                .map_err(|e| format!("step {} after reset({seed}): {e}", t.steps))?;
            t.steps += 1;
            bits.extend(obs.iter().map(|v| v.to_bits()));
            bits.push(step.reward.to_bits());
            bits.extend(terms.iter().map(|v| v.to_bits()));
            if let Some(v) = obs
                .iter()
                .chain(&terms)
                .chain([&step.reward])
                .find(|v| !v.is_finite())
            {
                return Err(format!(
                    "non-finite value {v} at step {} passed through",
                    t.steps - 1
                ));
            }
            if step.done() {
                t.terminated = step.terminated;
                t.truncated = step.truncated;
                break;
            }
        }
        t.bits = bits;
        Ok(t)
    }

    /// Pseudo-random actions inside the bounds, determined by `seed`.
    fn random_actions(&self, seed: u64) -> impl FnMut(u32, &mut [f64]) + '_ {
        // The plugins' SplitMix64: the checker stays free of a rand dependency.
        let mut mix = maple_env_abi::SplitMix64::new(seed ^ 0xC0FF_EE00_D15E_A5E5);
        move |_, a: &mut [f64]| {
            for (i, v) in a.iter_mut().enumerate() {
                let (lo, hi) = (self.spec.act_low[i], self.spec.act_high[i]);
                *v = lo + (hi - lo) * mix.next_f64();
            }
        }
    }

    fn episode_limit(&self) -> u32 {
        self.spec.max_episode_steps.min(self.config.max_steps)
    }

    fn spec(&self) -> Outcome {
        let s = self.spec;
        let mut problems = Vec::new();
        if s.obs_dim == 0 || s.act_dim == 0 {
            problems.push(format!(
                "obs_dim {} / act_dim {} must be >= 1",
                s.obs_dim, s.act_dim
            ));
        }
        if s.act_low.len() != s.act_dim || s.act_high.len() != s.act_dim {
            problems.push("action bounds do not have act_dim values".into());
        }
        for (i, (lo, hi)) in s.act_low.iter().zip(&s.act_high).enumerate() {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                problems.push(format!("action bounds [{lo}, {hi}] of dimension {i}"));
            }
        }
        for p in &s.task_params {
            if !(p.low.is_finite()
                && p.high.is_finite()
                && p.default_value.is_finite()
                && p.low <= p.default_value
                && p.default_value <= p.high)
            {
                problems.push(format!("task parameter `{}` bounds", p.name));
            }
        }
        if s.max_episode_steps == 0 {
            problems.push("max_episode_steps is 0".into());
        }
        if problems.is_empty() {
            Ok(format!(
                "obs {} / act {} / {} task params / {} reward terms / {} steps",
                s.obs_dim,
                s.act_dim,
                s.task_params.len(),
                s.reward_terms.len(),
                s.max_episode_steps
            ))
        } else {
            Err(problems.join("; "))
        }
    }

    fn create_at(&self, which: &str, task: Vec<f64>) -> Outcome {
        let mut env = self
            .factory
            .make(&task)
            .map_err(|e| format!("creating with {which} task parameters {task:?} failed: {e}"))?;
        let mut obs = vec![f64::NAN; self.spec.obs_dim];
        env.reset(self.config.seed, &mut obs)
            .map_err(|e| format!("reset with {which} task parameters {task:?}: {e}"))?;
        Ok(format!("created and reset with {task:?}"))
    }

    fn bad_task_params(&self) -> Outcome {
        let d = defaults(self.spec);
        let mut cases: Vec<(String, Vec<f64>)> = Vec::new();
        let mut longer = d.clone();
        longer.push(0.0);
        cases.push((
            format!("{} values instead of {}", longer.len(), d.len()),
            longer,
        ));
        for (i, p) in self.spec.task_params.iter().enumerate() {
            let span = (p.high - p.low).abs().max(1.0);
            for (what, v) in [
                ("NaN", f64::NAN),
                ("+inf", f64::INFINITY),
                ("below low", p.low - span),
                ("above high", p.high + span),
            ] {
                let mut t = d.clone();
                t[i] = v;
                cases.push((format!("`{}` {what} ({v})", p.name), t));
            }
        }
        for (what, task) in &cases {
            match self.factory.make(task) {
                Ok(_) => return Err(format!("task parameters with {what} were accepted")),
                Err(EnvError::InvalidArgument(_)) => {}
                Err(e) => {
                    return Err(format!(
                        "task parameters with {what} were refused, but not as an invalid argument: {e}"
                    ));
                }
            }
        }
        Ok(format!(
            "{} bad task parameter vectors refused",
            cases.len()
        ))
    }

    fn reset(&self) -> Outcome {
        let mut env = self.make()?;
        let mut obs = vec![f64::NAN; self.spec.obs_dim];
        env.reset(self.config.seed, &mut obs)
            .map_err(|e| format!("reset: {e}"))?;
        if let Some(v) = obs.iter().find(|v| !v.is_finite()) {
            return Err(format!("reset left a non-finite observation value {v}"));
        }
        // A second reset with the same seed on the same instance gives the same observation.
        let mut again = vec![f64::NAN; self.spec.obs_dim];
        env.reset(self.config.seed, &mut again)
            .map_err(|e| format!("second reset: {e}"))?;
        if obs
            .iter()
            .zip(&again)
            .any(|(a, b)| a.to_bits() != b.to_bits())
        {
            return Err(format!(
                "reset with the same seed gave {obs:?}, then {again:?}"
            ));
        }
        Ok(format!("{} finite values, repeatable", obs.len()))
    }

    fn step(&self) -> Outcome {
        let s = self.spec;
        let mut env = self.make()?;
        let mut obs = vec![f64::NAN; s.obs_dim];
        let mid: Vec<f64> = s
            .act_low
            .iter()
            .zip(&s.act_high)
            .map(|(l, h)| 0.5 * (l + h))
            .collect();
        let mut terms = vec![f64::NAN; s.reward_terms.len()];
        env.reset(self.config.seed, &mut obs)
            .map_err(|e| format!("reset: {e}"))?;
        obs.fill(f64::NAN);
        let st = env
            .step(&mid, &mut obs, &mut terms)
            .map_err(|e| format!("step 0: {e}"))?;
        if let Some(v) = obs
            .iter()
            .chain(&terms)
            .chain([&st.reward])
            .find(|v| !v.is_finite())
        {
            return Err(format!("step 0 produced the non-finite value {v}"));
        }
        if !st.done() {
            // Reward terms may be skipped with an empty slice.
            env.step(&mid, &mut obs, &mut [])
                .map_err(|e| format!("step 1 without reward terms: {e}"))?;
        }
        Ok(format!("reward {} with terms {terms:?}", st.reward))
    }

    fn same_seed(&self) -> Outcome {
        let limit = self.episode_limit();
        let seed = self.config.seed;
        let mut env = self.make()?;
        let a = self.rollout(&mut *env, seed, limit, &mut self.random_actions(seed))?;
        let b = self.rollout(&mut *env, seed, limit, &mut self.random_actions(seed))?;
        let mut fresh = self.make()?;
        let c = self.rollout(&mut *fresh, seed, limit, &mut self.random_actions(seed))?;
        if a != b {
            return Err(format!(
                "two episodes from seed {seed} on one instance differ"
            ));
        }
        if a != c {
            return Err(format!("episodes from seed {seed} on two instances differ"));
        }
        Ok(format!(
            "{} steps bit-identical, on one and on two instances",
            a.steps
        ))
    }

    fn other_seed(&self) -> Outcome {
        let limit = self.episode_limit();
        let (s1, s2) = (self.config.seed, self.config.seed.wrapping_add(1));
        let mut env = self.make()?;
        // Same actions for both seeds, so only the seed differs.
        let a = self.rollout(&mut *env, s1, limit, &mut self.random_actions(s1))?;
        let b = self.rollout(&mut *env, s2, limit, &mut self.random_actions(s1))?;
        if a == b {
            return Err(format!(
                "seeds {s1} and {s2} gave identical episodes: reset ignores its seed"
            ));
        }
        Ok(format!("seeds {s1} and {s2} differ"))
    }

    fn truncation(&self) -> Outcome {
        let max = self.spec.max_episode_steps;
        if max > self.config.max_steps {
            return Ok(format!(
                "not exercised: the limit {max} exceeds {} steps",
                self.config.max_steps
            ));
        }
        let mut env = self.make()?;
        let mut early = Vec::new();
        for k in 0..3u64 {
            let seed = self.config.seed.wrapping_add(100 + k);
            // One step past the limit, to see a missing truncation.
            let t = self.rollout(&mut *env, seed, max + 1, &mut self.random_actions(seed))?;
            if t.truncated && t.steps != max {
                return Err(format!(
                    "truncated at step {} of {max} (seed {seed})",
                    t.steps
                ));
            }
            if !t.terminated && !t.truncated {
                return Err(format!(
                    "not truncated after {} steps, the limit is {max}",
                    t.steps
                ));
            }
            if t.truncated {
                return Ok(format!("truncated exactly at step {max}"));
            }
            early.push(t.steps);
        }
        Ok(format!(
            "not exercised: episodes terminated before the limit {max} (at steps {early:?})"
        ))
    }

    fn action_bounds(&self) -> Outcome {
        let s = self.spec;
        let seed = self.config.seed;
        let steps = self.episode_limit().min(20);
        let mut env = self.make()?;
        // Alternate between the two corners of the action box.
        let mut at = |t: u32, a: &mut [f64]| {
            for (i, v) in a.iter_mut().enumerate() {
                *v = if (t as usize + i).is_multiple_of(2) {
                    s.act_low[i]
                } else {
                    s.act_high[i]
                };
            }
        };
        let reference = self.rollout(&mut *env, seed, steps, &mut at)?;
        type Widen = fn(f64, f64) -> (f64, f64);
        let beyond_cases: [(&str, Widen); 3] = [
            ("10 widths beyond", |lo, hi| {
                (lo - 10.0 * (hi - lo), hi + 10.0 * (hi - lo))
            }),
            ("±f64::MAX", |_, _| (-f64::MAX, f64::MAX)),
            ("±inf", |_, _| (f64::NEG_INFINITY, f64::INFINITY)),
        ];
        for (what, far) in beyond_cases {
            let mut beyond = |t: u32, a: &mut [f64]| {
                for (i, v) in a.iter_mut().enumerate() {
                    let (lo, hi) = far(s.act_low[i], s.act_high[i]);
                    *v = if (t as usize + i).is_multiple_of(2) {
                        lo
                    } else {
                        hi
                    };
                }
            };
            let t = self
                .rollout(&mut *env, seed, steps, &mut beyond)
                .map_err(|e| format!("actions {what} the bounds: {e}"))?;
            if t != reference {
                return Err(format!(
                    "actions {what} the bounds are not clipped: the episode differs from one at the bounds"
                ));
            }
        }
        Ok(format!(
            "{steps} steps at the bounds equal the same steps beyond them (clipped)"
        ))
    }

    fn nan_action(&self) -> Outcome {
        let mut env = self.make()?;
        let mut obs = vec![0.0; self.spec.obs_dim];
        env.reset(self.config.seed, &mut obs)
            .map_err(|e| format!("reset: {e}"))?;
        let act = vec![f64::NAN; self.spec.act_dim];
        match env.step(&act, &mut obs, &mut []) {
            Ok(_) => Err("a NaN action was accepted".into()),
            Err(_) => Ok("refused".into()),
        }
    }
}
