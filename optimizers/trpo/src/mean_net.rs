//! The Gaussian policy's mean over one batch, whichever network computes it:
//! a feed-forward net on row chunks (module `chunks`: rows are independent)
//! or the LSTM over whole episodes (module `recurrent`: backpropagation
//! through time). The update asks it for four things: the forward pass at
//! some θ, the means, `Jᵀ d` (the surrogate gradient) and `Jᵀ M J v` (the
//! Fisher-vector product's mean block).

use crate::chunks::Chunks;
use crate::net::Net;
use crate::recurrent::Sequences;
use nalgebra::DMatrix;
use rayon::prelude::*;

/// The passes of the policy mean over a batch, with their buffers.
pub(crate) enum MeanNet<'n> {
    /// Linear or tanh MLP: one sample per row, in chunks of fixed size.
    FeedForward { net: &'n Net, chunks: Chunks },
    /// The LSTM: one sequence per episode.
    Recurrent(Sequences),
}

impl MeanNet<'_> {
    /// Number of mean parameters.
    pub fn n_params(&self) -> usize {
        match self {
            Self::FeedForward { net, .. } => net.n_params(),
            Self::Recurrent(s) => s.net.n_params(),
        }
    }

    /// Samples in the batch.
    pub fn rows(&self) -> usize {
        match self {
            Self::FeedForward { chunks, .. } => chunks.rows(),
            Self::Recurrent(s) => s.rows(),
        }
    }

    /// Forward pass at `params`; the later passes use it.
    pub fn forward(&mut self, params: &[f64]) {
        match self {
            Self::FeedForward { net, chunks } => chunks.forward(net, params),
            Self::Recurrent(s) => s.forward(params),
        }
    }

    /// The means of the last forward pass, `n × act`, into `out`.
    pub fn output_into(&self, out: &mut DMatrix<f64>) {
        match self {
            Self::FeedForward { chunks, .. } => chunks.output_into(out),
            Self::Recurrent(s) => s.output_into(out),
        }
    }

    /// The means of the last forward pass (allocating).
    pub fn output(&self) -> DMatrix<f64> {
        let mut out = DMatrix::zeros(0, 0);
        self.output_into(&mut out);
        out
    }

    /// `grad = Jᵀ d_mu`: the gradient of `Σ d_mu ⊙ μ` at the last forward pass's `params`.
    pub fn backward_sum(&mut self, params: &[f64], d_mu: &DMatrix<f64>, grad: &mut [f64]) {
        match self {
            Self::FeedForward { net, chunks } => chunks.backward_sum(net, params, d_mu, grad),
            Self::Recurrent(s) => s.backward_sum(params, d_mu, grad),
        }
    }

    /// `out = Jᵀ diag(scale) J v`, `scale` one factor per action, at the last
    /// forward pass's `params`.
    pub fn jt_scale_j(&mut self, params: &[f64], v: &[f64], scale: &[f64], out: &mut [f64]) {
        match self {
            Self::FeedForward { net, chunks } => {
                let net: &Net = net;
                chunks.parts.par_iter_mut().for_each(|p| {
                    let n = p.rows();
                    net.jvp_into(params, &p.fwd, v, &mut p.scratch);
                    for (mut col, s) in p.scratch.out_mut(net, n).column_iter_mut().zip(scale) {
                        col *= *s;
                    }
                    p.grad.resize(net.n_params(), 0.0);
                    net.backward_into(params, &p.fwd, &mut p.scratch, &mut p.grad);
                });
                chunks.sum_grads(out);
            }
            Self::Recurrent(s) => s.jt_scale_j(params, v, scale, out),
        }
    }
}
