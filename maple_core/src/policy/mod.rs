//! Policies over one flat parameter vector: linear, MLP (tanh) and LSTM.
//!
//! A policy maps an *input* (the normalised observation, optionally joined with
//! a task-feature vector: MAPLE's τ or reward vector) to an action mean. The
//! action is deterministic for evaluation; methods that sample (TRPO) add
//! Gaussian noise around it. Actions are clipped into the env's bounds by the
//! env host, not here.
//!
//! Parameter layout (stable, documented because TRPO backpropagates through it):
//! for each layer `l` with `n_in → n_out`, the weights `W_l` row-major
//! (`n_out × n_in`, row = output unit) followed by the bias `b_l` (`n_out`).
//! Hidden layers apply tanh; the output layer is linear.

mod lstm;
mod mlp;
mod normalizer;

pub use lstm::Lstm;
pub use mlp::Mlp;
pub use normalizer::{ObsNormalizer, RunningStats};

use crate::seed::Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The shape of a policy network.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PolicyArch {
    /// `a = W x + b`.
    Linear,
    /// tanh MLP with these hidden sizes.
    Mlp { hidden: Vec<usize> },
    /// One LSTM layer of `hidden` units, then a linear head; state carried through an episode.
    Lstm { hidden: usize },
}

/// A malformed policy description.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PolicyError {
    #[error("unknown policy `{0}`: expected linear, mlp:H1,H2,... or lstm:H")]
    Unknown(String),
    #[error("bad policy size in `{0}`: sizes must be positive integers")]
    BadSize(String),
    #[error("policy expects {expected} parameters, got {got}")]
    ParamCount { expected: usize, got: usize },
}

impl PolicyArch {
    /// Parse `linear`, `mlp:64,64` or `lstm:32`.
    pub fn parse(s: &str) -> Result<Self, PolicyError> {
        let sizes = |rest: &str| -> Result<Vec<usize>, PolicyError> {
            rest.split(',')
                .map(|t| match t.trim().parse::<usize>() {
                    Ok(n) if n > 0 => Ok(n),
                    _ => Err(PolicyError::BadSize(s.to_string())),
                })
                .collect()
        };
        if s == "linear" {
            Ok(Self::Linear)
        } else if let Some(rest) = s.strip_prefix("mlp:") {
            Ok(Self::Mlp {
                hidden: sizes(rest)?,
            })
        } else if s == "mlp" {
            Ok(Self::Mlp {
                hidden: vec![64, 64],
            })
        } else if let Some(rest) = s.strip_prefix("lstm:") {
            match sizes(rest)?.as_slice() {
                [h] => Ok(Self::Lstm { hidden: *h }),
                _ => Err(PolicyError::BadSize(s.to_string())),
            }
        } else {
            Err(PolicyError::Unknown(s.to_string()))
        }
    }

    /// The name as `parse` accepts it.
    pub fn name(&self) -> String {
        match self {
            Self::Linear => "linear".into(),
            Self::Mlp { hidden } => format!(
                "mlp:{}",
                hidden
                    .iter()
                    .map(|h| h.to_string())
                    .collect::<Vec<_>>()
                    .join(",")
            ),
            Self::Lstm { hidden } => format!("lstm:{hidden}"),
        }
    }
}

/// A policy network: architecture plus input and action sizes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Policy {
    pub arch: PolicyArch,
    /// Observation length.
    pub obs_dim: usize,
    /// Task-feature length joined after the observation (0 = none).
    pub feature_dim: usize,
    pub act_dim: usize,
}

/// Per-episode scratch buffers and recurrent state; reused across steps so that
/// acting allocates nothing.
#[derive(Debug, Clone)]
pub struct PolicyState {
    /// Layer sizes of the feed-forward network (empty for the LSTM), computed once per episode.
    pub(crate) sizes: Vec<usize>,
    pub(crate) buf_a: Vec<f64>,
    pub(crate) buf_b: Vec<f64>,
    pub(crate) h: Vec<f64>,
    pub(crate) c: Vec<f64>,
}

impl Policy {
    /// A policy for `obs_dim` observations, `feature_dim` task features, `act_dim` actions.
    pub fn new(arch: PolicyArch, obs_dim: usize, feature_dim: usize, act_dim: usize) -> Self {
        Self {
            arch,
            obs_dim,
            feature_dim,
            act_dim,
        }
    }

    /// Input length: observation plus task feature.
    pub fn input_dim(&self) -> usize {
        self.obs_dim + self.feature_dim
    }

    /// Layer sizes `[input, hidden.., act]` of the feed-forward part.
    pub fn mlp(&self) -> Option<Mlp> {
        match &self.arch {
            PolicyArch::Linear => Some(Mlp::new(self.input_dim(), &[], self.act_dim)),
            PolicyArch::Mlp { hidden } => Some(Mlp::new(self.input_dim(), hidden, self.act_dim)),
            PolicyArch::Lstm { .. } => None,
        }
    }

    fn lstm(&self) -> Option<Lstm> {
        match self.arch {
            PolicyArch::Lstm { hidden } => Some(Lstm::new(self.input_dim(), hidden, self.act_dim)),
            _ => None,
        }
    }

    /// Number of parameters.
    pub fn n_params(&self) -> usize {
        match (self.mlp(), self.lstm()) {
            (Some(m), _) => m.n_params(),
            (_, Some(l)) => l.n_params(),
            _ => unreachable!("every arch is an MLP or an LSTM"),
        }
    }

    /// Whether the policy carries state through an episode.
    pub fn is_recurrent(&self) -> bool {
        matches!(self.arch, PolicyArch::Lstm { .. })
    }

    /// Initial parameters: zeros for linear (as ARS), small random weights otherwise.
    pub fn init_params(&self, rng: &mut Rng) -> Vec<f64> {
        match (self.mlp(), self.lstm()) {
            (Some(m), _) if matches!(self.arch, PolicyArch::Linear) => vec![0.0; m.n_params()],
            (Some(m), _) => m.init_params(rng),
            (_, Some(l)) => l.init_params(rng),
            _ => unreachable!("every arch is an MLP or an LSTM"),
        }
    }

    /// Check a parameter vector's length.
    pub fn check_params(&self, params: &[f64]) -> Result<(), PolicyError> {
        let expected = self.n_params();
        if params.len() == expected {
            Ok(())
        } else {
            Err(PolicyError::ParamCount {
                expected,
                got: params.len(),
            })
        }
    }

    /// Fresh scratch and recurrent state for one episode.
    pub fn new_state(&self) -> PolicyState {
        let width = match &self.arch {
            PolicyArch::Linear => 0,
            PolicyArch::Mlp { hidden } => hidden.iter().copied().max().unwrap_or(0),
            PolicyArch::Lstm { hidden } => 4 * hidden,
        }
        .max(self.input_dim());
        let h = match self.arch {
            PolicyArch::Lstm { hidden } => hidden,
            _ => 0,
        };
        PolicyState {
            sizes: self.mlp().map(|m| m.sizes).unwrap_or_default(),
            buf_a: vec![0.0; width],
            buf_b: vec![0.0; width],
            h: vec![0.0; h],
            c: vec![0.0; h],
        }
    }

    /// The action mean for `input` (length `input_dim`), written into `action`.
    /// `params` must have `n_params` entries (checked once by the caller).
    pub fn act(&self, params: &[f64], input: &[f64], state: &mut PolicyState, action: &mut [f64]) {
        match &self.arch {
            PolicyArch::Lstm { hidden } => Lstm::new(self.input_dim(), *hidden, self.act_dim)
                .step(params, input, state, action),
            _ => {
                // The sizes live in the state so that a step allocates nothing.
                let sizes = std::mem::take(&mut state.sizes);
                mlp::forward(&sizes, params, input, state, action);
                state.sizes = sizes;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn parses_names_round_trip() {
        for s in ["linear", "mlp:64,64", "lstm:16"] {
            assert_eq!(PolicyArch::parse(s).unwrap().name(), s);
        }
        assert!(PolicyArch::parse("mlp:0").is_err());
        assert!(PolicyArch::parse("cnn").is_err());
    }

    #[test]
    fn linear_policy_is_affine() {
        let p = Policy::new(PolicyArch::Linear, 2, 1, 2);
        assert_eq!(p.n_params(), 2 * 3 + 2);
        // W = [[1,2,3],[4,5,6]], b = [0.5, -0.5]
        let params = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 0.5, -0.5];
        let mut st = p.new_state();
        let mut a = [0.0; 2];
        p.act(&params, &[1.0, 1.0, 1.0], &mut st, &mut a);
        assert_eq!(a, [6.5, 14.5]);
    }

    #[test]
    fn lstm_state_carries_through_an_episode() {
        let p = Policy::new(PolicyArch::Lstm { hidden: 4 }, 3, 0, 2);
        let mut rng = Rng::seed_from_u64(1);
        let params = p.init_params(&mut rng);
        let mut st = p.new_state();
        let (mut a1, mut a2) = ([0.0; 2], [0.0; 2]);
        p.act(&params, &[1.0, 0.0, -1.0], &mut st, &mut a1);
        p.act(&params, &[1.0, 0.0, -1.0], &mut st, &mut a2);
        assert_ne!(a1, a2, "same input, different state, different action");
        let mut fresh = p.new_state();
        let mut a3 = [0.0; 2];
        p.act(&params, &[1.0, 0.0, -1.0], &mut fresh, &mut a3);
        assert_eq!(a1, a3);
    }
}
