//! The diagonal Gaussian policy `π(a|s) = N(μ_θ(s), diag(σ²))` with a
//! state-independent `log σ`: log-likelihoods, the mean KL divergence, and
//! their gradients with respect to `μ` (per sample) and `log σ`.
//!
//! Shapes: `mu` and `actions` are `n × act_dim` (one sample per row), `log_std`
//! has `act_dim` entries.

use nalgebra::DMatrix;

const HALF_LOG_2PI: f64 = 0.918_938_533_204_672_8;

/// `log π(a_i|s_i)` for every sample `i`.
pub(crate) fn log_prob(mu: &DMatrix<f64>, actions: &DMatrix<f64>, log_std: &[f64]) -> Vec<f64> {
    let mut lp = vec![0.0; mu.nrows()];
    for (j, &ls) in log_std.iter().enumerate() {
        let inv = (-ls).exp();
        for (i, l) in lp.iter_mut().enumerate() {
            let z = (actions[(i, j)] - mu[(i, j)]) * inv;
            *l += -0.5 * z * z - ls - HALF_LOG_2PI;
        }
    }
    lp
}

/// Gradient of `(1/n) Σ_i w_i log π(a_i|s_i)` with respect to `μ` (`n × act_dim`)
/// and `log σ`: `∂/∂μ = w (a−μ)/σ² / n`, `∂/∂log σ = Σ_i w_i (((a−μ)/σ)² − 1) / n`.
pub(crate) fn weighted_log_prob_grad(
    mu: &DMatrix<f64>,
    actions: &DMatrix<f64>,
    log_std: &[f64],
    w: &[f64],
) -> (DMatrix<f64>, Vec<f64>) {
    let n = mu.nrows() as f64;
    let mut d_mu = DMatrix::zeros(mu.nrows(), mu.ncols());
    let mut d_ls = vec![0.0; log_std.len()];
    for (j, &ls) in log_std.iter().enumerate() {
        let inv = (-ls).exp();
        for (i, wi) in w.iter().enumerate() {
            let z = (actions[(i, j)] - mu[(i, j)]) * inv;
            d_mu[(i, j)] = wi * z * inv / n;
            d_ls[j] += wi * (z * z - 1.0) / n;
        }
    }
    (d_mu, d_ls)
}

/// Mean over samples of `KL(new ‖ old)` (SB3's order):
/// `Σ_j log σ_old − log σ_new + (σ_new² + (μ_new − μ_old)²) / (2σ_old²) − ½`.
pub(crate) fn mean_kl(
    mu_new: &DMatrix<f64>,
    ls_new: &[f64],
    mu_old: &DMatrix<f64>,
    ls_old: &[f64],
) -> f64 {
    let n = mu_new.nrows();
    let mut kl = 0.0;
    for (j, (&ln, &lo)) in ls_new.iter().zip(ls_old).enumerate() {
        let var_old = (2.0 * lo).exp();
        let var_new = (2.0 * ln).exp();
        let mut sq = 0.0;
        for i in 0..n {
            let d = mu_new[(i, j)] - mu_old[(i, j)];
            sq += d * d;
        }
        kl += (lo - ln + (var_new - var_old) / (2.0 * var_old)) * n as f64 + sq / (2.0 * var_old);
    }
    kl / n.max(1) as f64
}

/// Gradient of [`mean_kl`] with respect to `μ_new` (`n × act_dim`) and `log σ_new`.
#[cfg(test)]
pub(crate) fn mean_kl_grad(
    mu_new: &DMatrix<f64>,
    ls_new: &[f64],
    mu_old: &DMatrix<f64>,
    ls_old: &[f64],
) -> (DMatrix<f64>, Vec<f64>) {
    let n = mu_new.nrows() as f64;
    let mut d_mu = DMatrix::zeros(mu_new.nrows(), mu_new.ncols());
    let mut d_ls = vec![0.0; ls_new.len()];
    for (j, (&ln, &lo)) in ls_new.iter().zip(ls_old).enumerate() {
        let inv_var_old = (-2.0 * lo).exp();
        for i in 0..mu_new.nrows() {
            d_mu[(i, j)] = (mu_new[(i, j)] - mu_old[(i, j)]) * inv_var_old / n;
        }
        d_ls[j] = (2.0 * ln).exp() * inv_var_old - 1.0;
    }
    (d_mu, d_ls)
}
