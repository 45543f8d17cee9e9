//! Backpropagation through time for maple-core's LSTM policy (module
//! `maple_core::policy::lstm`): the forward pass over whole episodes, the
//! gradient of `Σ_t d_μ_t · μ_t` (reverse mode through time) and the
//! directional derivative `J v` of every step's mean (forward mode through
//! time), which together give TRPO the surrogate gradient and the
//! Fisher-vector products `Jᵀ M J v` of a recurrent Gaussian policy.
//!
//! Layout (maple-core's): `W` (4h × (in + h), row-major, rows in gate order
//! i, f, g, o; columns the input then the previous hidden state), the gate
//! bias (4h), the head `W_out` (act × h) and its bias (act). At step t, with
//! `h₋₁ = c₋₁ = 0` at the start of every episode (the policy's state resets per
//! episode):
//!
//! ```text
//! z_t = W [x_t; h_{t−1}] + b          i, f, o = σ(z_i, z_f, z_o), g = tanh(z_g)
//! c_t = f ⊙ c_{t−1} + i ⊙ g           h_t = o ⊙ tanh(c_t)
//! μ_t = W_out h_t + b_out
//! ```
//!
//! Episodes are independent sequences: each pass runs them in parallel on
//! rayon, every episode with its own buffers and partial gradient, and the
//! partial gradients are added in episode order, so the bits do not depend
//! on the thread count. The sequential part is one `4h × h` matrix-vector
//! product per step and direction; nothing is allocated per step.

use maple_core::policy::Lstm;
use nalgebra::DMatrix;
use rayon::prelude::*;

/// The shapes of an LSTM policy and the offsets of its blocks in the flat vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct LstmNet {
    pub input: usize,
    pub hidden: usize,
    pub output: usize,
}

/// The parameter blocks of one flat vector.
struct Blocks<'p> {
    w: &'p [f64],
    b: &'p [f64],
    w_out: &'p [f64],
    b_out: &'p [f64],
}

/// Mutable parameter blocks (a gradient).
struct BlocksMut<'p> {
    w: &'p mut [f64],
    b: &'p mut [f64],
    w_out: &'p mut [f64],
    b_out: &'p mut [f64],
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

impl LstmNet {
    /// The shapes of `lstm`.
    pub fn new(lstm: &Lstm) -> Self {
        Self {
            input: lstm.input,
            hidden: lstm.hidden,
            output: lstm.output,
        }
    }

    /// Number of parameters (maple-core's count).
    pub fn n_params(&self) -> usize {
        Lstm::new(self.input, self.hidden, self.output).n_params()
    }

    fn cols(&self) -> usize {
        self.input + self.hidden
    }

    fn blocks<'p>(&self, p: &'p [f64]) -> Blocks<'p> {
        let h = self.hidden;
        let (w, rest) = p.split_at(4 * h * self.cols());
        let (b, rest) = rest.split_at(4 * h);
        let (w_out, b_out) = rest.split_at(self.output * h);
        Blocks { w, b, w_out, b_out }
    }

    fn blocks_mut<'p>(&self, p: &'p mut [f64]) -> BlocksMut<'p> {
        let h = self.hidden;
        let (w, rest) = p.split_at_mut(4 * h * self.cols());
        let (b, rest) = rest.split_at_mut(4 * h);
        let (w_out, b_out) = rest.split_at_mut(self.output * h);
        BlocksMut { w, b, w_out, b_out }
    }
}

/// One episode: its inputs and the buffers of every pass over it.
#[derive(Debug, Clone, Default)]
pub(crate) struct Seq {
    /// First row of the episode in the batch.
    pub start: usize,
    /// Steps.
    pub len: usize,
    /// `len × input`, row-major.
    x: Vec<f64>,
    /// Activated gates `[i, f, g, o]` per step (`len × 4h`).
    gates: Vec<f64>,
    /// Cell states (`len × h`).
    c: Vec<f64>,
    /// `tanh(c_t)` (`len × h`).
    tc: Vec<f64>,
    /// Hidden states (`len × h`).
    h: Vec<f64>,
    /// Means (`len × act`, row-major).
    pub mu: Vec<f64>,
    /// Gradient of the pre-activations, per step (`len × 4h`), for the weight gradient.
    dz: Vec<f64>,
    /// Forward-mode buffers of one step: `dz`, `dh`, `dc`.
    t_dz: Vec<f64>,
    t_dh: Vec<f64>,
    t_dc: Vec<f64>,
    /// Reverse-mode carries: `dh`, `dc` from the step after.
    r_dh: Vec<f64>,
    r_dc: Vec<f64>,
    /// `J v` of this episode (`len × act`, row-major).
    pub jv: Vec<f64>,
    /// Partial gradient over this episode (`n_params`).
    pub grad: Vec<f64>,
}

/// The episodes of one batch, in order.
#[derive(Debug, Clone)]
pub(crate) struct Sequences {
    pub net: LstmNet,
    pub seqs: Vec<Seq>,
}

impl Sequences {
    /// The episodes `[start, end)` of the rows of `inputs` (`n × input`).
    pub fn split(net: LstmNet, inputs: &DMatrix<f64>, episodes: &[(usize, usize)]) -> Self {
        let seqs = episodes
            .iter()
            .map(|&(start, end)| {
                let len = end - start;
                let mut x = Vec::with_capacity(len * net.input);
                for t in start..end {
                    x.extend(inputs.row(t).iter());
                }
                Seq {
                    start,
                    len,
                    x,
                    ..Seq::default()
                }
            })
            .collect();
        Self { net, seqs }
    }

    /// Total steps.
    pub fn rows(&self) -> usize {
        self.seqs.iter().map(|s| s.len).sum()
    }

    /// Forward pass of every episode, in parallel.
    pub fn forward(&mut self, params: &[f64]) {
        let net = self.net;
        self.seqs
            .par_iter_mut()
            .for_each(|s| s.forward(&net, params));
    }

    /// The means over the whole batch (`n × act`) into `out`.
    pub fn output_into(&self, out: &mut DMatrix<f64>) {
        crate::net::reshape(out, self.rows(), self.net.output);
        for s in &self.seqs {
            for t in 0..s.len {
                for k in 0..self.net.output {
                    out[(s.start + t, k)] = s.mu[t * self.net.output + k];
                }
            }
        }
    }

    /// Gradient of `Σ_t d_out_t · μ_t` (BPTT in every episode, in parallel,
    /// partials added in episode order) into `grad`. Needs [`Sequences::forward`] at `params`.
    pub fn backward_sum(&mut self, params: &[f64], d_out: &DMatrix<f64>, grad: &mut [f64]) {
        let net = self.net;
        self.seqs.par_iter_mut().for_each(|s| {
            let a = net.output;
            let mut d = std::mem::take(&mut s.jv);
            d.clear();
            for t in 0..s.len {
                d.extend((0..a).map(|k| d_out[(s.start + t, k)]));
            }
            s.backward(&net, params, &d);
            s.jv = d;
        });
        self.sum_grads(grad);
    }

    /// `Jᵀ diag(scale) J v` over the batch (forward mode, then BPTT, per
    /// episode in parallel), `scale` one factor per action, into `out`.
    pub fn jt_scale_j(&mut self, params: &[f64], v: &[f64], scale: &[f64], out: &mut [f64]) {
        let net = self.net;
        self.seqs.par_iter_mut().for_each(|s| {
            s.jvp(&net, params, v);
            let mut d = std::mem::take(&mut s.jv);
            for row in d.chunks_mut(net.output) {
                for (x, c) in row.iter_mut().zip(scale) {
                    *x *= c;
                }
            }
            s.backward(&net, params, &d);
            s.jv = d;
        });
        self.sum_grads(out);
    }

    /// `J v`, `n × act` (for the tests).
    #[cfg(test)]
    pub fn jvp(&mut self, params: &[f64], v: &[f64]) -> DMatrix<f64> {
        let net = self.net;
        let mut out = DMatrix::zeros(self.rows(), net.output);
        for s in &mut self.seqs {
            s.jvp(&net, params, v);
            for t in 0..s.len {
                for k in 0..net.output {
                    out[(s.start + t, k)] = s.jv[t * net.output + k];
                }
            }
        }
        out
    }

    fn sum_grads(&self, grad: &mut [f64]) {
        grad.fill(0.0);
        for s in &self.seqs {
            for (g, x) in grad.iter_mut().zip(&s.grad) {
                *g += x;
            }
        }
    }
}

impl Seq {
    fn forward(&mut self, net: &LstmNet, params: &[f64]) {
        let (h, n_in, a, cols) = (net.hidden, net.input, net.output, net.cols());
        let p = net.blocks(params);
        let len = self.len;
        resize(&mut self.gates, len * 4 * h);
        resize(&mut self.c, len * h);
        resize(&mut self.tc, len * h);
        resize(&mut self.h, len * h);
        resize(&mut self.mu, len * a);
        for t in 0..len {
            let x = &self.x[t * n_in..(t + 1) * n_in];
            let (h_prev, h_now) = split_prev(&mut self.h, t, h);
            let (c_prev, c_now) = split_prev(&mut self.c, t, h);
            let z = &mut self.gates[t * 4 * h..(t + 1) * 4 * h];
            for (r, zr) in z.iter_mut().enumerate() {
                let row = &p.w[r * cols..(r + 1) * cols];
                let mut s = p.b[r];
                for (w, xi) in row[..n_in].iter().zip(x) {
                    s += w * xi;
                }
                if let Some(hp) = h_prev {
                    for (w, hi) in row[n_in..].iter().zip(hp) {
                        s += w * hi;
                    }
                }
                *zr = s;
            }
            for j in 0..h {
                let i = sigmoid(z[j]);
                let f = sigmoid(z[h + j]);
                let g = z[2 * h + j].tanh();
                let o = sigmoid(z[3 * h + j]);
                z[j] = i;
                z[h + j] = f;
                z[2 * h + j] = g;
                z[3 * h + j] = o;
                let c = f * c_prev.map_or(0.0, |c| c[j]) + i * g;
                c_now[j] = c;
                let tc = c.tanh();
                self.tc[t * h + j] = tc;
                h_now[j] = o * tc;
            }
            let ht = &self.h[t * h..(t + 1) * h];
            for k in 0..a {
                let row = &p.w_out[k * h..(k + 1) * h];
                self.mu[t * a + k] =
                    p.b_out[k] + row.iter().zip(ht).map(|(w, x)| w * x).sum::<f64>();
            }
        }
    }

    /// Forward mode through time: `self.jv` = `J v` (per step, `len × act`).
    fn jvp(&mut self, net: &LstmNet, params: &[f64], v: &[f64]) {
        let (h, n_in, a, cols) = (net.hidden, net.input, net.output, net.cols());
        let p = net.blocks(params);
        let dv = net.blocks(v);
        resize(&mut self.t_dz, 4 * h);
        resize(&mut self.t_dh, h);
        resize(&mut self.t_dc, h);
        resize(&mut self.jv, self.len * a);
        self.t_dh.fill(0.0);
        self.t_dc.fill(0.0);
        for t in 0..self.len {
            let x = &self.x[t * n_in..(t + 1) * n_in];
            let h_prev = (t > 0).then(|| &self.h[(t - 1) * h..t * h]);
            // dz = vW [x; h_{t−1}] + vb + W_h dh_{t−1}.
            for r in 0..4 * h {
                let vrow = &dv.w[r * cols..(r + 1) * cols];
                let row = &p.w[r * cols..(r + 1) * cols];
                let mut s = dv.b[r];
                for (w, xi) in vrow[..n_in].iter().zip(x) {
                    s += w * xi;
                }
                if let Some(hp) = h_prev {
                    for (w, hi) in vrow[n_in..].iter().zip(hp) {
                        s += w * hi;
                    }
                    for (w, d) in row[n_in..].iter().zip(&self.t_dh) {
                        s += w * d;
                    }
                }
                self.t_dz[r] = s;
            }
            let gates = &self.gates[t * 4 * h..(t + 1) * 4 * h];
            for j in 0..h {
                let (i, f, g, o) = (gates[j], gates[h + j], gates[2 * h + j], gates[3 * h + j]);
                let di = i * (1.0 - i) * self.t_dz[j];
                let df = f * (1.0 - f) * self.t_dz[h + j];
                let dg = (1.0 - g * g) * self.t_dz[2 * h + j];
                let dov = o * (1.0 - o) * self.t_dz[3 * h + j];
                let c_prev = if t == 0 { 0.0 } else { self.c[(t - 1) * h + j] };
                let dc = df * c_prev + f * self.t_dc[j] + di * g + i * dg;
                let tc = self.tc[t * h + j];
                self.t_dc[j] = dc;
                self.t_dh[j] = dov * tc + o * (1.0 - tc * tc) * dc;
            }
            let ht = &self.h[t * h..(t + 1) * h];
            for k in 0..a {
                let row = &p.w_out[k * h..(k + 1) * h];
                let vrow = &dv.w_out[k * h..(k + 1) * h];
                let mut s = dv.b_out[k];
                for j in 0..h {
                    s += vrow[j] * ht[j] + row[j] * self.t_dh[j];
                }
                self.jv[t * a + k] = s;
            }
        }
    }

    /// Reverse mode through time: `self.grad` = gradient of `Σ_t d_t · μ_t`
    /// (`d` is `len × act`, row-major).
    fn backward(&mut self, net: &LstmNet, params: &[f64], d: &[f64]) {
        let (h, n_in, a, cols) = (net.hidden, net.input, net.output, net.cols());
        let p = net.blocks(params);
        resize(&mut self.grad, net.n_params());
        self.grad.fill(0.0);
        resize(&mut self.dz, self.len * 4 * h);
        resize(&mut self.r_dh, h);
        resize(&mut self.r_dc, h);
        self.r_dh.fill(0.0);
        self.r_dc.fill(0.0);
        let g = net.blocks_mut(&mut self.grad);
        for t in (0..self.len).rev() {
            let dmu = &d[t * a..(t + 1) * a];
            let ht = &self.h[t * h..(t + 1) * h];
            // Head: dW_out += dμ hᵀ, db_out += dμ, dh += W_outᵀ dμ.
            for (k, &dmu_k) in dmu.iter().enumerate() {
                g.b_out[k] += dmu_k;
                let row = &p.w_out[k * h..(k + 1) * h];
                let grow = &mut g.w_out[k * h..(k + 1) * h];
                for j in 0..h {
                    grow[j] += dmu_k * ht[j];
                    self.r_dh[j] += row[j] * dmu_k;
                }
            }
            let gates = &self.gates[t * 4 * h..(t + 1) * 4 * h];
            let dz = &mut self.dz[t * 4 * h..(t + 1) * 4 * h];
            for j in 0..h {
                let (i, f, gg, o) = (gates[j], gates[h + j], gates[2 * h + j], gates[3 * h + j]);
                let tc = self.tc[t * h + j];
                let dh = self.r_dh[j];
                let dc = dh * o * (1.0 - tc * tc) + self.r_dc[j];
                let c_prev = if t == 0 { 0.0 } else { self.c[(t - 1) * h + j] };
                dz[j] = dc * gg * i * (1.0 - i);
                dz[h + j] = dc * c_prev * f * (1.0 - f);
                dz[2 * h + j] = dc * i * (1.0 - gg * gg);
                dz[3 * h + j] = dh * tc * o * (1.0 - o);
                self.r_dc[j] = dc * f;
            }
            // dh_{t−1} = W_hᵀ dz; dW += dz [x; h_{t−1}]ᵀ, db += dz.
            self.r_dh.fill(0.0);
            let x = &self.x[t * n_in..(t + 1) * n_in];
            let h_prev = (t > 0).then(|| &self.h[(t - 1) * h..t * h]);
            for (r, &dzr) in dz.iter().enumerate() {
                g.b[r] += dzr;
                let grow = &mut g.w[r * cols..(r + 1) * cols];
                for (gw, xi) in grow[..n_in].iter_mut().zip(x) {
                    *gw += dzr * xi;
                }
                if let Some(hp) = h_prev {
                    let row = &p.w[r * cols..(r + 1) * cols];
                    for j in 0..h {
                        grow[n_in + j] += dzr * hp[j];
                        self.r_dh[j] += row[n_in + j] * dzr;
                    }
                }
            }
        }
    }
}

/// `h` as (the previous step's state, this step's), for step `t` of a `len × h` buffer.
fn split_prev(buf: &mut [f64], t: usize, h: usize) -> (Option<&[f64]>, &mut [f64]) {
    let (before, after) = buf.split_at_mut(t * h);
    let prev = (t > 0).then(|| &before[(t - 1) * h..]);
    (prev, &mut after[..h])
}

/// Give `v` length `n` (contents unspecified), reallocating only to grow.
fn resize(v: &mut Vec<f64>, n: usize) {
    v.resize(n, 0.0);
}

#[cfg(test)]
mod tests {
    use super::*;
    use maple_core::policy::{Policy, PolicyArch};
    use maple_core::seed;
    use rand_distr::{Distribution, StandardNormal};

    #[test]
    fn forward_matches_maple_core_policy_step_by_step() {
        let policy = Policy::new(PolicyArch::Lstm { hidden: 3 }, 2, 1, 2);
        let net = LstmNet::new(&Lstm::new(policy.input_dim(), 3, 2));
        let mut rng = seed::rng(1, "lstm-fwd", 0);
        let params: Vec<f64> = (0..net.n_params())
            .map(|_| 0.6 * Distribution::<f64>::sample(&StandardNormal, &mut rng))
            .collect();
        let (n, d) = (9, policy.input_dim());
        let x = DMatrix::from_fn(n, d, |_, _| StandardNormal.sample(&mut rng));
        // Two episodes: the state must reset at the second.
        let mut seqs = Sequences::split(net, &x, &[(0, 5), (5, 9)]);
        seqs.forward(&params);
        let mut mu = DMatrix::zeros(0, 0);
        seqs.output_into(&mut mu);
        for &(s, e) in &[(0, 5), (5, 9)] {
            let mut st = policy.new_state();
            for t in s..e {
                let input: Vec<f64> = x.row(t).iter().copied().collect();
                let mut act = [0.0; 2];
                policy.act(&params, &input, &mut st, &mut act);
                for k in 0..2 {
                    assert!((act[k] - mu[(t, k)]).abs() < 1e-13, "step {t}");
                }
            }
        }
    }
}
