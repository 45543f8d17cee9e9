//! A trained policy as it is stored and deployed (in a meta-policy file, a
//! checkpoint, a snapshot): network, parameters and normaliser, and the
//! size limits a stored policy is checked against.

use super::{ObsNormalizer, Policy, PolicyArch};
use serde::{Deserialize, Serialize};

/// A policy ready to run: network, parameters and the normaliser it was trained with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainedPolicy {
    pub policy: Policy,
    pub params: Vec<f64>,
    pub normalizer: ObsNormalizer,
    /// log σ per action of the Gaussian exploration the policy was trained
    /// with (TRPO's, [`crate::search::Optimizer::exploration_log_std`]), so a
    /// fine-tune explores from where training left it (as a saved sb3 policy
    /// keeps its `log_std`) instead of restarting at σ = 1. `None` for a
    /// deterministic search (CMA-ES, RACOS), an untrained policy, and files
    /// written before it was kept; running the policy never reads it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub log_std: Option<Vec<f64>>,
}

/// Largest size of any one dimension (observation, feature, action, layer)
/// a stored policy (meta-policy file, checkpoint) may declare: far above
/// any real env, and low enough that a parameter count computed from such sizes cannot overflow.
pub const MAX_DIM: usize = 1 << 20;
/// Most hidden layers a stored policy may declare.
pub const MAX_LAYERS: usize = 64;

impl TrainedPolicy {
    /// Check a stored policy: sizes bounded, parameters finite and as many
    /// as the network needs, the normaliser as wide as the observation.
    pub(crate) fn check(&self) -> Result<(), String> {
        let p = self;
        let net = &p.policy;
        let hidden: &[usize] = match &net.arch {
            PolicyArch::Linear => &[],
            PolicyArch::Mlp { hidden } => hidden,
            PolicyArch::Lstm { hidden } => std::slice::from_ref(hidden),
        };
        if hidden.len() > MAX_LAYERS
            || [net.obs_dim, net.feature_dim, net.act_dim]
                .iter()
                .chain(hidden)
                .any(|&d| d > MAX_DIM)
            || net.act_dim == 0
            || hidden.contains(&0)
        {
            return Err(format!(
                "sizes (obs {}, feature {}, act {}, hidden {hidden:?}) are zero or beyond {MAX_DIM} (or more than {MAX_LAYERS} layers)",
                net.obs_dim, net.feature_dim, net.act_dim
            ));
        }
        // Cannot overflow: at most 64 layers of products of two sizes <= 2^21.
        net.check_params(&p.params).map_err(|e| e.to_string())?;
        if p.params.iter().any(|v| !v.is_finite()) {
            return Err("a parameter is not finite".into());
        }
        if let Some(ls) = &p.log_std
            && (ls.len() != net.act_dim || ls.iter().any(|v| !v.is_finite()))
        {
            return Err(format!(
                "its exploration log σ has {} values for {} actions, or one is not finite",
                ls.len(),
                net.act_dim
            ));
        }
        if p.normalizer.consistent_dim() != Some(net.obs_dim) {
            return Err(format!(
                "the observation normaliser does not have {} coordinates",
                net.obs_dim
            ));
        }
        Ok(())
    }
}
