//! maple-trpo: Trust Region Policy Optimization over maple-core's policies
//! (linear, tanh MLP, and the RL²-style LSTM by backpropagation through time).
//!
//! - J. Schulman, S. Levine, P. Moritz, M. I. Jordan, P. Abbeel, *Trust Region
//!   Policy Optimization*, ICML 2015 (arXiv:1502.05477): the surrogate
//!   objective under a mean-KL bound (eq. 14, the sample form of eq. 12),
//!   solved by conjugate gradient on Fisher-vector products, a step scaled to
//!   the bound and a backtracking line search (Appendix C).
//! - J. Schulman, P. Moritz, S. Levine, M. I. Jordan, P. Abbeel,
//!   *High-Dimensional Continuous Control Using Generalized Advantage
//!   Estimation*, ICLR 2016 (arXiv:1506.02438): advantages GAE(γ, λ) (eq. 16) from the TD
//!   residuals δᵛ of a learned value function (§3).
//!
//! The update follows sb3-contrib's `TRPO` (defaults in [`TrpoConfig`]); the
//! differences are listed there. Gradients are written by hand over the flat
//! layout of `maple_core::policy` (batched on nalgebra) and checked against
//! finite differences in the tests.
//!
//! Speed: every pass over the batch is a few gemm calls per layer on row
//! chunks of the batch (module `chunks`), run on the rayon pool, with buffers
//! reused from pass to pass (module `net`). The LSTM's passes run episode by
//! episode in parallel; within one, only the recurrence runs step by step, the
//! rest is one product over the episode (module `recurrent`).
//!
//! Determinism: the chunks have a fixed number of rows and their partial sums
//! are added in chunk order, so the linear algebra gives the same bits on any
//! number of threads; trajectories come
//! from the problem, which is bit-identical across rayon thread counts; the
//! only randomness of TRPO itself (initial weights, critic minibatch order)
//! comes from child seeds derived from the construction seed by label and
//! iteration. So a run, and a resumed run, is a function of its seeds alone.
//!
//! ```
//! use maple_trpo::{Trpo, TrpoConfig};
//! use maple_core::search::Optimizer;
//! let trpo = Trpo::new(TrpoConfig { steps_per_iteration: 1024, ..TrpoConfig::default() }, 7).unwrap();
//! assert_eq!(trpo.name(), "trpo");
//! assert!(trpo.solution().is_none()); // no policy before the first iteration
//! ```
#![forbid(unsafe_code)]

mod chunks;
mod config;
mod critic;
mod fisher;
mod gae;
mod gaussian;
mod line_search;
mod mean_net;
mod net;
mod recurrent;
mod state;

use chunks::Chunks;
pub use config::{
    MAX_STEPS_PER_ITERATION, MAX_SUB_SAMPLING_FACTOR, MAX_VALUE_LAYERS, MAX_VALUE_WIDTH,
    TrpoConfig, TrpoConfigError,
};
#[cfg(test)]
use critic::value_loss_grad;
use critic::{Adam, fit_value};
use fisher::{Fisher, conjugate_gradient, policy_gradient};
use gae::{gae, normalize};
use line_search::{LineSearchInputs, line_search};
use maple_core::episode::Batch;
use maple_core::policy::{Lstm, Mlp, Policy, PolicyArch};
use maple_core::search::{IterReport, Optimizer, Problem, SearchError, TrajectorySource};
use maple_core::seed;
use mean_net::MeanNet;
use nalgebra::DMatrix;
use net::Net;
use rand::seq::SliceRandom;
use rayon::prelude::*;
use recurrent::{LstmNet, Sequences};
use serde::{Deserialize, Serialize};
use state::TrpoState;
use std::borrow::Cow;
use thiserror::Error;

/// TRPO as an [`Optimizer`] (name `trpo`) over a problem's [`TrajectorySource`].
///
/// The policy is the problem's policy (linear, tanh MLP or LSTM) as the
/// Gaussian mean, with a state-independent log σ that TRPO optimises too (it
/// is part of the natural-gradient step, and stays internal: [`Optimizer::solution`]
/// returns the mean parameters only). The value network is TRPO's own tanh MLP
/// over the policy's per-step input; for the LSTM that input is the RL² row
/// (observation, feature, previous action, reward, done flag), so the critic is
/// not recurrent but sees the last transition. An LSTM mean is differentiated
/// by backpropagation through time over each episode (module `recurrent`),
/// its hidden state starting at zero in every episode as the policy's does.
///
/// Failure modes: [`SearchError::MissingCapability`] for a problem without
/// trajectories; [`SearchError::Config`] for a warm start of the wrong
/// length; [`SearchError::State`] for a restored state for another policy shape.
pub struct Trpo {
    config: TrpoConfig,
    seed: u64,
    state: Option<TrpoState>,
    /// The value fit of the last iteration, when [`Optimizer::next_iter`] left it
    /// to [`Optimizer::finish_iter`] (run alongside the executor's scoring episode).
    pending: Option<ValueFit>,
}

/// Step 7 of an iteration, split off from steps 1-6: the critic's regression
/// inputs and targets and the minibatch RNG of that iteration. It changes only the
/// value network, never the policy that `current()` returns.
struct ValueFit {
    inputs: DMatrix<f64>,
    returns: Vec<f64>,
    rng: seed::Rng,
}

/// The samples of a batch as matrices, one row per step, episodes in order.
struct Samples {
    /// `n × input_dim`.
    inputs: DMatrix<f64>,
    /// `n × act_dim`.
    actions: DMatrix<f64>,
    rewards: Vec<f64>,
    /// `[start, end)` per episode.
    episodes: Vec<(usize, usize)>,
    terminated: Vec<bool>,
    /// `episodes × input_dim`: the input after each episode's last step.
    final_inputs: DMatrix<f64>,
}

impl Trpo {
    /// TRPO with `config` (validated here) and the run's `seed`; every random
    /// choice of TRPO derives from it.
    pub fn new(config: TrpoConfig, seed: u64) -> Result<Self, TrpoConfigError> {
        config.check()?;
        Ok(Self {
            config,
            seed,
            state: None,
            pending: None,
        })
    }

    /// The settings.
    pub fn config(&self) -> &TrpoConfig {
        &self.config
    }

    /// The current log σ (empty before the first iteration).
    pub fn log_std(&self) -> &[f64] {
        self.state.as_ref().map_or(&[], |s| &s.log_std)
    }

    /// Completed iterations.
    pub fn iterations(&self) -> u64 {
        self.state.as_ref().map_or(0, |s| s.iteration)
    }

    /// One TRPO iteration on `source`, in the order of the papers:
    /// collect → GAE → policy gradient → conjugate gradient → scaled step →
    /// line search under the KL bound → value fit.
    /// Fails unless [`Trpo::initialize`] (or [`Optimizer::init`]) ran first or a
    /// state was loaded.
    pub fn step(&mut self, source: &mut dyn TrajectorySource) -> Result<IterReport, SearchError> {
        let mut report = self.step_policy(source)?;
        report.metrics.extend(self.fit_pending()?);
        Ok(report)
    }

    /// Steps 1-6 of [`Trpo::step`], leaving the value fit (step 7) pending.
    fn step_policy(
        &mut self,
        source: &mut dyn TrajectorySource,
    ) -> Result<IterReport, SearchError> {
        self.fit_pending()?;
        if self.state.is_none() {
            return Err(SearchError::Other(
                "trpo is not initialised: Optimizer::init (called by the executor) comes first"
                    .into(),
            ));
        }
        // With a state present this only checks that it fits the problem's policy
        // (a restored checkpoint for another network is refused here).
        self.ensure_initialized(source.policy())?;
        let st = self
            .state
            .as_ref()
            .ok_or_else(|| SearchError::Other("uninitialised".into()))?;
        // 1. Collect: whole Gaussian episodes `μ_θ(s) + σ ⊙ ε` over every task.
        let batch = source.sample(&st.params, &st.log_std, self.config.steps_per_iteration)?;
        let (report, fit) = self.update_policy(&batch)?;
        self.pending = Some(fit);
        Ok(report)
    }

    /// Step 7 of the last iteration if it is still pending: Adam on the critic;
    /// the iteration's mean minibatch loss as the `losses/value` metric.
    fn fit_pending(&mut self) -> Result<Vec<(String, f64)>, SearchError> {
        let Some(mut fit) = self.pending.take() else {
            return Ok(Vec::new());
        };
        let st = self
            .state
            .as_mut()
            .ok_or_else(|| SearchError::State("a value fit without a policy".into()))?;
        let vf = Net::new(&Mlp {
            sizes: st.value_sizes.clone(),
        });
        let loss = fit_value(
            &self.config,
            &vf,
            st,
            &fit.inputs,
            &fit.returns,
            &mut fit.rng,
        );
        Ok(vec![("losses/value".into(), loss)])
    }

    /// Set up for `policy`: the policy-mean parameters (orthogonal init or the
    /// warm start), log σ and the value network. What [`Optimizer::init`] does
    /// with the problem's policy; public for callers driving [`Trpo::step`] themselves.
    pub fn initialize(&mut self, policy: &Policy) -> Result<(), SearchError> {
        self.ensure_initialized(policy)
    }

    /// Steps 2–7 of [`Trpo::step`] on a batch sampled with the current policy.
    pub fn update(&mut self, batch: &Batch) -> Result<IterReport, SearchError> {
        self.fit_pending()?;
        let (mut report, fit) = self.update_policy(batch)?;
        self.pending = Some(fit);
        report.metrics.extend(self.fit_pending()?);
        Ok(report)
    }

    /// Steps 2–6 on `batch`: the new policy, and the value fit still to do.
    fn update_policy(&mut self, batch: &Batch) -> Result<(IterReport, ValueFit), SearchError> {
        let config = &self.config;
        let st = self
            .state
            .as_mut()
            .ok_or_else(|| SearchError::State("update before the policy was initialised".into()))?;
        let pi_net = Net::new(&Mlp {
            sizes: st.policy_sizes.clone(),
        });
        let vf = Net::new(&Mlp {
            sizes: st.value_sizes.clone(),
        });
        let data = Samples::from_batch(batch, st.policy_sizes[0], st.log_std.len())?;

        // 2. GAE (GAE paper eq. 16) with V from the current critic; time-limit
        //    truncations bootstrap V(final input), terminations do not.
        let mut value_chunks = Chunks::split(&data.inputs, CHUNK_ROWS);
        value_chunks.forward(&vf, &st.value_params);
        let values = column(&value_chunks.output());
        let bootstrap = column(vf.forward(&st.value_params, &data.final_inputs).output());
        let (adv, returns) = gae(&data, &values, &bootstrap, config.gamma, config.gae_lambda);
        // Steps 3-6 run on every k-th step when `sub_sampling_factor` k > 1
        // (sb3-contrib's sub-sampling, standardised on the subsample as there);
        // the value fit (step 7) keeps the whole batch.
        let (inputs, actions, mut adv) = data.policy_rows(adv, config.sub_sampling_factor);
        if config.normalize_advantage {
            normalize(&mut adv, config.advantage_eps);
        }

        // 3. Policy gradient of the surrogate L(θ) = mean(r_θ A) at θ_old (TRPO eq. 14);
        //    for the LSTM by backpropagation through each episode.
        let mut pi = match st.lstm_hidden {
            None => MeanNet::FeedForward {
                net: &pi_net,
                chunks: Chunks::split(&inputs, CHUNK_ROWS),
            },
            Some(_) if config.sub_sampling_factor > 1 => {
                return Err(sub_sampled_lstm());
            }
            Some(hidden) => MeanNet::Recurrent(Sequences::split(
                lstm_net(&st.policy_sizes, hidden),
                &data.inputs,
                &data.episodes,
            )),
        };
        pi.forward(&st.params);
        let old_mu = pi.output();
        let old_log_prob = gaussian::log_prob(&old_mu, &actions, &st.log_std);
        let g = policy_gradient(&mut pi, &st.params, &old_mu, &actions, &st.log_std, &adv);

        // 4. Conjugate gradient: s ≈ (F + cI)⁻¹ g (Appendix C).
        let mut fisher = Fisher::new(&mut pi, &st.params, &st.log_std, config.cg_damping);
        let s = conjugate_gradient(
            |v, out| fisher.apply_into(v, out),
            &g,
            config.cg_max_steps,
            config.cg_residual_tol,
        );

        // 5. Scale to the trust region: β = √(2δ / sᵀ(F + cI)s) (Appendix C).
        let mut fs = vec![0.0; s.len()];
        fisher.apply_into(&s, &mut fs);
        let shs = dot(&s, &fs);
        let beta = if shs > 0.0 && shs.is_finite() {
            (2.0 * config.target_kl / shs).sqrt()
        } else {
            0.0
        };

        // 6. Backtracking line search under the KL bound (the chunks' forward
        //    buffers are reused for the candidates: θ_old's outputs are in `old_mu`).
        let surrogate_old = mean(&adv);
        let ls = line_search(
            config,
            LineSearchInputs {
                pi: &mut pi,
                actions: &actions,
                adv: &adv,
                old_mu: &old_mu,
                old_log_prob: &old_log_prob,
                surrogate_old,
            },
            st,
            &s,
            beta,
        );

        // 7. Value fit: Adam on the MSE to the GAE returns, shuffled minibatches,
        //    returned to the caller (it does not change the policy).
        let fit = ValueFit {
            inputs: data.inputs,
            returns,
            rng: seed::rng(self.seed, "trpo/critic-minibatches", st.iteration),
        };

        st.iteration += 1;
        let cost = -batch.mean_return();
        st.last_cost = Some(cost);
        let std = st.log_std.iter().map(|l| l.exp()).sum::<f64>() / st.log_std.len().max(1) as f64;
        let report = IterReport {
            best_cost: cost,
            mean_cost: cost,
            metrics: vec![
                ("losses/kl".into(), ls.kl),
                (
                    "losses/surrogate_improvement".into(),
                    ls.surrogate_improvement,
                ),
                ("losses/line_search_steps".into(), ls.steps as f64),
                (
                    "losses/line_search_success".into(),
                    f64::from(u8::from(ls.accepted)),
                ),
                ("losses/step_size".into(), beta),
                ("charts/mean_return".into(), batch.mean_return()),
                ("charts/episodes".into(), batch.episodes.len() as f64),
                ("charts/steps".into(), data.rewards.len() as f64),
                ("policy/std".into(), std),
            ],
            converged: None,
        };
        Ok((report, fit))
    }

    /// On the first iteration: the policy-mean parameters (orthogonal init or the
    /// warm start), log σ and the value network. Checks a restored state fits `policy`.
    fn ensure_initialized(&mut self, policy: &Policy) -> Result<(), SearchError> {
        // The mean network's shape: layer sizes, and the LSTM's hidden units.
        let (sizes, lstm_hidden) = match (&policy.arch, policy.mlp()) {
            (PolicyArch::Lstm { hidden }, _) => {
                (vec![policy.input_dim(), policy.act_dim], Some(*hidden))
            }
            (_, Some(mlp)) => (mlp.sizes, None),
            (arch, None) => {
                return Err(SearchError::Config {
                    optimizer: "trpo",
                    message: format!("cannot train a {} policy", arch.name()),
                });
            }
        };
        if lstm_hidden.is_some() && self.config.sub_sampling_factor > 1 {
            return Err(sub_sampled_lstm());
        }
        if let Some(st) = &self.state {
            if st.policy_sizes != sizes
                || st.lstm_hidden != lstm_hidden
                || st.log_std.len() != policy.act_dim
            {
                return Err(SearchError::State(format!(
                    "restored TRPO state is for a policy of sizes {:?} (LSTM hidden {:?}), the problem's has {:?} (LSTM hidden {:?})",
                    st.policy_sizes, st.lstm_hidden, sizes, lstm_hidden
                )));
            }
            return Ok(());
        }
        let n_params = policy.n_params();
        let c = &self.config;
        let params = match &c.initial {
            Some(p) if p.len() == n_params => p.clone(),
            Some(p) => {
                return Err(SearchError::Config {
                    optimizer: "trpo",
                    message: format!(
                        "`initial` has {} parameters, the policy {}",
                        p.len(),
                        n_params
                    ),
                });
            }
            None => {
                let mut rng = seed::rng(self.seed, "trpo/policy-init", 0);
                match lstm_hidden {
                    None => Net::new(&Mlp {
                        sizes: sizes.clone(),
                    })
                    .orthogonal_init(
                        c.hidden_gain,
                        c.policy_head_gain,
                        &mut rng,
                    ),
                    Some(h) => {
                        // maple-core's LSTM init (Gaussian / √fan-in, forget bias 1),
                        // the head orthogonal with the policy head's gain, as SB3's action head.
                        let mut p = policy.init_params(&mut rng);
                        let head = Net::new(&Mlp::new(h, &[], policy.act_dim)).orthogonal_init(
                            c.hidden_gain,
                            c.policy_head_gain,
                            &mut rng,
                        );
                        let at = p.len() - head.len();
                        p[at..].copy_from_slice(&head);
                        p
                    }
                }
            }
        };
        let log_std = match &c.initial_log_std {
            None => vec![c.log_std_init; policy.act_dim],
            Some(ls) if ls.len() == policy.act_dim => ls.clone(),
            Some(ls) => {
                return Err(SearchError::Config {
                    optimizer: "trpo",
                    message: format!(
                        "`initial_log_std` has {} values, the policy {} actions",
                        ls.len(),
                        policy.act_dim
                    ),
                });
            }
        };
        let value_mlp = Mlp::new(policy.input_dim(), &c.value_hidden, 1);
        let vf = Net::new(&value_mlp);
        let mut rng = seed::rng(self.seed, "trpo/value-init", 0);
        let value_params = vf.orthogonal_init(c.hidden_gain, c.value_head_gain, &mut rng);
        self.state = Some(TrpoState {
            iteration: 0,
            policy_sizes: sizes,
            lstm_hidden,
            params,
            log_std,
            value_sizes: value_mlp.sizes,
            adam: Adam::new(vf.n_params()),
            value_params,
            last_cost: None,
        });
        Ok(())
    }
}

/// The refusal of `sub_sampling_factor` > 1 for an LSTM policy.
fn sub_sampled_lstm() -> SearchError {
    SearchError::Config {
        optimizer: "trpo",
        message: "`sub_sampling_factor` > 1 needs a feed-forward policy: \
                  the LSTM's gradient runs through whole episodes"
            .into(),
    }
}

impl Samples {
    /// The rows the policy step (steps 3-6) works on, with their advantages:
    /// every `k`-th step of the batch from the first (sb3-contrib's
    /// `[::sub_sampling_factor]`), or the whole batch, borrowed, for `k` = 1.
    fn policy_rows(
        &self,
        adv: Vec<f64>,
        k: usize,
    ) -> (Cow<'_, DMatrix<f64>>, Cow<'_, DMatrix<f64>>, Vec<f64>) {
        if k <= 1 {
            return (
                Cow::Borrowed(&self.inputs),
                Cow::Borrowed(&self.actions),
                adv,
            );
        }
        let rows: Vec<usize> = (0..adv.len()).step_by(k).collect();
        (
            Cow::Owned(self.inputs.select_rows(&rows)),
            Cow::Owned(self.actions.select_rows(&rows)),
            rows.iter().map(|&i| adv[i]).collect(),
        )
    }

    fn from_batch(batch: &Batch, input_dim: usize, act_dim: usize) -> Result<Self, SearchError> {
        if batch.input_dim != input_dim || batch.act_dim != act_dim {
            return Err(SearchError::Other(format!(
                "batch is for input {} / act {}, the policy has {input_dim} / {act_dim}",
                batch.input_dim, batch.act_dim
            )));
        }
        let n = batch.steps();
        if n == 0 {
            return Err(SearchError::Other("empty batch".into()));
        }
        let (mut inputs, mut actions, mut finals) = (
            Vec::with_capacity(n * input_dim),
            Vec::with_capacity(n * act_dim),
            Vec::with_capacity(batch.episodes.len() * input_dim),
        );
        let (mut rewards, mut episodes, mut terminated) =
            (Vec::with_capacity(n), Vec::new(), Vec::new());
        for e in &batch.episodes {
            let len = e.len();
            if e.inputs.len() != len * input_dim
                || e.actions.len() != len * act_dim
                || e.final_input.len() != input_dim
            {
                return Err(SearchError::Other("malformed episode in batch".into()));
            }
            episodes.push((rewards.len(), rewards.len() + len));
            inputs.extend_from_slice(&e.inputs);
            actions.extend_from_slice(&e.actions);
            rewards.extend_from_slice(&e.rewards);
            finals.extend_from_slice(&e.final_input);
            terminated.push(e.terminated);
        }
        Ok(Self {
            inputs: DMatrix::from_row_slice(n, input_dim, &inputs),
            actions: DMatrix::from_row_slice(n, act_dim, &actions),
            rewards,
            final_inputs: DMatrix::from_row_slice(batch.episodes.len(), input_dim, &finals),
            episodes,
            terminated,
        })
    }
}

/// Rows per chunk of the batch in the policy passes (value estimates, policy
/// gradient, Fisher-vector products, line search): fixed, so that the sums,
/// and so the results, do not depend on the thread count; 256 rows keep each
/// gemm call efficient and give a 2,048-step batch 8 chunks to share.
const CHUNK_ROWS: usize = 256;

/// The LSTM of sizes `[input, act]` with `hidden` units.
fn lstm_net(sizes: &[usize], hidden: usize) -> LstmNet {
    LstmNet::new(&Lstm::new(sizes[0], hidden, sizes[sizes.len() - 1]))
}

fn column(m: &DMatrix<f64>) -> Vec<f64> {
    m.column(0).iter().copied().collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn mean(a: &[f64]) -> f64 {
    a.iter().sum::<f64>() / a.len().max(1) as f64
}

impl Optimizer for Trpo {
    fn name(&self) -> &'static str {
        "trpo"
    }

    fn init(&mut self, problem: &mut dyn Problem) -> Result<(), SearchError> {
        let source = problem
            .trajectories()
            .ok_or(SearchError::MissingCapability {
                optimizer: "trpo",
                needs: "a trajectory source",
            })?;
        let policy = source.policy().clone();
        self.ensure_initialized(&policy)
    }

    fn next_iter(&mut self, problem: &mut dyn Problem) -> Result<IterReport, SearchError> {
        let source = problem
            .trajectories()
            .ok_or(SearchError::MissingCapability {
                optimizer: "trpo",
                needs: "a trajectory source",
            })?;
        self.step_policy(source)
    }

    /// The value fit of the iteration `next_iter` just ran (it cannot change
    /// `current()`), so that the executor can score the policy meanwhile.
    fn finish_iter(&mut self) -> Result<Vec<(String, f64)>, SearchError> {
        self.fit_pending()
    }

    /// The current policy-mean parameters and −(mean return of the last batch).
    fn solution(&self) -> Option<(&[f64], f64)> {
        let st = self.state.as_ref()?;
        Some((&st.params, st.last_cost?))
    }

    /// The policy mean, also after `init` and before the first iteration (the
    /// orthogonal init or the warm start): iteration 0 of a snapshot series or
    /// of a fine-tuning curve. After any iteration it is `solution`'s.
    fn current(&self) -> Option<&[f64]> {
        self.state.as_ref().map(|st| st.params.as_slice())
    }

    /// The state-independent log σ, also after `init` (`log_std_init` or the
    /// warm start's): kept with the trained policy for a later fine-tune.
    fn exploration_log_std(&self) -> Option<&[f64]> {
        self.state.as_ref().map(|st| st.log_std.as_slice())
    }

    fn save_state(&self) -> Result<serde_json::Value, SearchError> {
        if self.pending.is_some() {
            return Err(SearchError::State(
                "the last iteration's value fit is pending: finish_iter comes before a save".into(),
            ));
        }
        serde_json::to_value(&self.state).map_err(|e| SearchError::State(e.to_string()))
    }

    fn load_state(&mut self, state: serde_json::Value) -> Result<(), SearchError> {
        let st: Option<TrpoState> =
            serde_json::from_value(state).map_err(|e| SearchError::State(e.to_string()))?;
        if let Some(s) = &st {
            let vf = Mlp {
                sizes: s.value_sizes.clone(),
            };
            let pi_params = match s.lstm_hidden {
                None => Mlp {
                    sizes: s.policy_sizes.clone(),
                }
                .n_params(),
                Some(h) if s.policy_sizes.len() == 2 => lstm_net(&s.policy_sizes, h).n_params(),
                Some(_) => usize::MAX,
            };
            let ok = s.policy_sizes.len() >= 2
                && s.value_sizes.len() >= 2
                && pi_params == s.params.len()
                && vf.n_params() == s.value_params.len()
                && s.adam.m.len() == s.value_params.len()
                && s.adam.v.len() == s.value_params.len()
                && s.log_std.len() == s.policy_sizes[s.policy_sizes.len() - 1];
            if !ok {
                return Err(SearchError::State("inconsistent TRPO state".into()));
            }
        }
        self.state = st;
        self.pending = None;
        Ok(())
    }
}

#[cfg(test)]
mod tests;
