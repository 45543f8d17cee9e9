//! A batch split into chunks of a fixed number of rows, each with its own
//! forward pass, pass buffers and partial gradient, processed in parallel.
//!
//! The split depends on the batch size alone (never on the thread count) and
//! partial gradients are summed in chunk order, so a pass gives the same bits
//! on one thread or many; the chunks only decide which rows share a gemm call.

use crate::net::{Forward, Net, Scratch};
use nalgebra::DMatrix;
use rayon::prelude::*;

/// One chunk: rows `[start, start + rows)` of the batch.
#[derive(Debug, Clone, Default)]
pub(crate) struct Part {
    pub start: usize,
    pub fwd: Forward,
    pub scratch: Scratch,
    /// Partial gradient over this chunk's rows (length `n_params` once used).
    pub grad: Vec<f64>,
    /// Partial loss (used by the critic fit).
    pub loss: f64,
}

impl Part {
    /// Rows in this chunk.
    pub fn rows(&self) -> usize {
        self.fwd.rows()
    }
}

/// The chunks of one batch, in row order.
#[derive(Debug, Clone, Default)]
pub(crate) struct Chunks {
    pub parts: Vec<Part>,
}

impl Chunks {
    /// `x` (`n × d`) cut into chunks of `rows` rows (the last one shorter).
    pub fn split(x: &DMatrix<f64>, rows: usize) -> Self {
        let mut c = Self::default();
        let n = x.nrows();
        c.shape(n, rows);
        for p in &mut c.parts {
            let len = rows.min(n - p.start);
            p.fwd
                .input_mut(len, x.ncols())
                .copy_from(&x.rows(p.start, len));
        }
        c
    }

    /// Rows `idx` of `x` (a minibatch), cut into chunks of `rows` rows,
    /// reusing the buffers of the previous minibatch.
    pub fn gather(&mut self, x: &DMatrix<f64>, idx: &[usize], rows: usize) {
        self.shape(idx.len(), rows);
        for p in &mut self.parts {
            let ids = &idx[p.start..(p.start + rows).min(idx.len())];
            let input = p.fwd.input_mut(ids.len(), x.ncols());
            for (mut dst, src) in input.column_iter_mut().zip(x.column_iter()) {
                for (d, &i) in dst.iter_mut().zip(ids) {
                    *d = src[i];
                }
            }
        }
    }

    fn shape(&mut self, n: usize, rows: usize) {
        let count = n.div_ceil(rows.max(1));
        self.parts.resize_with(count, Part::default);
        for (k, p) in self.parts.iter_mut().enumerate() {
            p.start = k * rows;
        }
    }

    /// Total rows.
    pub fn rows(&self) -> usize {
        self.parts.iter().map(Part::rows).sum()
    }

    /// Forward pass of every chunk, in parallel.
    pub fn forward(&mut self, net: &Net, params: &[f64]) {
        self.parts
            .par_iter_mut()
            .for_each(|p| net.forward_into(params, &mut p.fwd));
    }

    /// The network output over the whole batch, `n × n_out`, into `out`.
    pub fn output_into(&self, out: &mut DMatrix<f64>) {
        let cols = self.parts.first().map_or(0, |p| p.fwd.output().ncols());
        crate::net::reshape(out, self.rows(), cols);
        for p in &self.parts {
            out.rows_mut(p.start, p.rows()).copy_from(p.fwd.output());
        }
    }

    /// The network output over the whole batch (allocating).
    pub fn output(&self) -> DMatrix<f64> {
        let mut out = DMatrix::zeros(0, 0);
        self.output_into(&mut out);
        out
    }

    /// Gradient of `Σ d_out ⊙ output` (reverse mode over every chunk in
    /// parallel, partials summed in order) into `grad` (length `n_params`).
    pub fn backward_sum(
        &mut self,
        net: &Net,
        params: &[f64],
        d_out: &DMatrix<f64>,
        grad: &mut [f64],
    ) {
        self.parts.par_iter_mut().for_each(|p| {
            let n = p.rows();
            p.scratch.out_mut(net, n).copy_from(&d_out.rows(p.start, n));
            p.grad.resize(net.n_params(), 0.0);
            net.backward_into(params, &p.fwd, &mut p.scratch, &mut p.grad);
        });
        self.sum_grads(grad);
    }

    /// `grad = Σ_chunks part.grad`, in chunk order.
    pub fn sum_grads(&self, grad: &mut [f64]) {
        grad.fill(0.0);
        for p in &self.parts {
            for (g, x) in grad.iter_mut().zip(&p.grad) {
                *g += x;
            }
        }
    }
}
