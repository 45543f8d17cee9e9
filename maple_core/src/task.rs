//! Task parameters and task distributions.
//!
//! A task is a vector τ of real task parameters (joint-range limits for the
//! MuJoCo tasks). The default distribution is the uniform box the env declares;
//! pairs named `X_lower` / `X_upper` are redrawn until lower < upper (the
//! HalfCheetah rule of MAPLE.md, made general). A config can replace the box.

use crate::env::TaskParamSpec;
use crate::seed::{self, Rng};
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A task distribution that cannot be sampled.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TaskError {
    #[error("task parameter `{name}`: bounds [{low}, {high}] are not finite with low <= high")]
    BadBounds { name: String, low: f64, high: f64 },
    #[error("could not draw `{lower}` < `{upper}` in 10000 tries: check the bounds")]
    Infeasible { lower: String, upper: String },
}

/// Uniform box over task parameters with `lower < upper` constraints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskDistribution {
    pub params: Vec<TaskParamSpec>,
    /// Index pairs `(a, b)` that must satisfy `τ[a] < τ[b]`.
    pub ordered: Vec<(usize, usize)>,
}

impl TaskDistribution {
    /// The distribution an env declares, with `X_lower < X_upper` pairs ordered.
    pub fn from_params(params: Vec<TaskParamSpec>) -> Result<Self, TaskError> {
        for p in &params {
            if !(p.low.is_finite() && p.high.is_finite() && p.low <= p.high) {
                return Err(TaskError::BadBounds {
                    name: p.name.clone(),
                    low: p.low,
                    high: p.high,
                });
            }
        }
        let mut ordered = Vec::new();
        for (a, p) in params.iter().enumerate() {
            if let Some(stem) = p.name.strip_suffix("_lower")
                && let Some(b) = params
                    .iter()
                    .position(|q| q.name == format!("{stem}_upper"))
            {
                ordered.push((a, b));
            }
        }
        Ok(Self { params, ordered })
    }

    /// Number of task parameters.
    pub fn dim(&self) -> usize {
        self.params.len()
    }

    /// One task, drawn uniformly and redrawn until every ordered pair holds.
    pub fn sample(&self, rng: &mut Rng) -> Result<Vec<f64>, TaskError> {
        for _ in 0..10_000 {
            let tau: Vec<f64> = self
                .params
                .iter()
                .map(|p| {
                    if p.high > p.low {
                        rng.random_range(p.low..p.high)
                    } else {
                        p.low
                    }
                })
                .collect();
            if self.ordered.iter().all(|&(a, b)| tau[a] < tau[b]) {
                return Ok(tau);
            }
        }
        let (a, b) = self.ordered[0];
        Err(TaskError::Infeasible {
            lower: self.params[a].name.clone(),
            upper: self.params[b].name.clone(),
        })
    }

    /// `m` tasks; task `i` drawn from the child seed `(seed, label, i)`, so that
    /// the first tasks do not change when `m` grows.
    pub fn sample_tasks(
        &self,
        m: usize,
        seed: u64,
        label: &str,
    ) -> Result<Vec<Vec<f64>>, TaskError> {
        (0..m)
            .map(|i| self.sample(&mut seed::rng(seed, label, i as u64)))
            .collect()
    }

    /// τ scaled to [-1, 1] per coordinate (the task feature of MAPLE-P).
    pub fn normalize(&self, tau: &[f64]) -> Vec<f64> {
        self.params
            .iter()
            .zip(tau)
            .map(|(p, t)| {
                if p.high > p.low {
                    2.0 * (t - p.low) / (p.high - p.low) - 1.0
                } else {
                    0.0
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(name: &str, low: f64, high: f64) -> TaskParamSpec {
        TaskParamSpec {
            name: name.into(),
            low,
            high,
            default_value: low,
        }
    }

    #[test]
    fn lower_upper_pairs_are_ordered() {
        let d = TaskDistribution::from_params(vec![
            spec("bthigh_lower", -1.0, 1.45),
            spec("bthigh_upper", 0.5, 2.95),
        ])
        .unwrap();
        assert_eq!(d.ordered, vec![(0, 1)]);
        for t in d.sample_tasks(200, 3, "train").unwrap() {
            assert!(t[0] < t[1]);
            assert!((-1.0..1.45).contains(&t[0]));
        }
    }

    #[test]
    fn tasks_are_a_prefix_stable_function_of_the_seed() {
        let d = TaskDistribution::from_params(vec![spec("g", 0.0, 6.0)]).unwrap();
        let a = d.sample_tasks(5, 9, "train").unwrap();
        let b = d.sample_tasks(8, 9, "train").unwrap();
        assert_eq!(a[..], b[..5]);
        assert_ne!(a, d.sample_tasks(5, 10, "train").unwrap());
    }

    #[test]
    fn bad_bounds_are_refused() {
        assert!(TaskDistribution::from_params(vec![spec("x", 1.0, 0.0)]).is_err());
        assert!(TaskDistribution::from_params(vec![spec("x", f64::NAN, 0.0)]).is_err());
    }
}
