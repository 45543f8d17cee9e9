//! Batched forward, backward and forward-mode (Jacobian-vector) passes of a
//! tanh MLP stored in maple-core's flat layout.
//!
//! Layout (see `maple_core::policy`): per layer `W` row-major (`n_out × n_in`)
//! then `b` (`n_out`); hidden layers tanh, output linear. A row-major
//! `n_out × n_in` block is, read column-major, exactly `Wᵀ` (`n_in × n_out`),
//! so a batch `X` (`n × n_in`, one sample per row) maps to `Z = X Wᵀ + 1 bᵀ`
//! with no transposition, and the gradient `∂/∂Wᵀ = Xᵀ ∂Z` written
//! column-major *is* the row-major gradient of `W`.

use maple_core::policy::Mlp;
use maple_core::seed::Rng;
use nalgebra::DMatrix;
use rand_distr::{Distribution, StandardNormal};

/// Layer shapes of an MLP and their offsets in the flat vector.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Net {
    /// `(w_off, b_off, n_in, n_out)` per layer, input to output.
    layers: Vec<(usize, usize, usize, usize)>,
    n_params: usize,
}

/// Activations of one forward pass: `acts[0]` is the input, `acts[l]` the
/// output of layer `l` (tanh for hidden layers, linear for the last).
#[derive(Debug, Clone)]
pub(crate) struct Forward {
    pub acts: Vec<DMatrix<f64>>,
}

impl Forward {
    /// The network output (`n × n_out`).
    pub fn output(&self) -> &DMatrix<f64> {
        // A forward pass always holds the input and at least one layer.
        &self.acts[self.acts.len() - 1]
    }
}

impl Net {
    /// The shapes of `mlp`.
    pub fn new(mlp: &Mlp) -> Self {
        Self {
            layers: mlp.layers(),
            n_params: mlp.n_params(),
        }
    }

    /// Number of parameters.
    pub fn n_params(&self) -> usize {
        self.n_params
    }

    fn wt(&self, params: &[f64], l: usize) -> DMatrix<f64> {
        let (w, b, n_in, n_out) = self.layers[l];
        DMatrix::from_column_slice(n_in, n_out, &params[w..b])
    }

    fn bias<'p>(&self, params: &'p [f64], l: usize) -> &'p [f64] {
        let (_, b, _, n_out) = self.layers[l];
        &params[b..b + n_out]
    }

    /// Forward pass of the batch `x` (`n × n_in`).
    pub fn forward(&self, params: &[f64], x: &DMatrix<f64>) -> Forward {
        let last = self.layers.len() - 1;
        let mut acts = Vec::with_capacity(self.layers.len() + 1);
        acts.push(x.clone());
        for l in 0..self.layers.len() {
            let mut z = &acts[l] * self.wt(params, l);
            for (mut col, b) in z.column_iter_mut().zip(self.bias(params, l)) {
                col.add_scalar_mut(*b);
            }
            if l != last {
                z.apply(|v| *v = v.tanh());
            }
            acts.push(z);
        }
        Forward { acts }
    }

    /// Gradient of `Σ d_out ⊙ output` with respect to the parameters
    /// (reverse mode), in the flat layout.
    pub fn backward(&self, params: &[f64], fwd: &Forward, d_out: &DMatrix<f64>) -> Vec<f64> {
        let mut grad = vec![0.0; self.n_params];
        let mut dz = d_out.clone();
        for l in (0..self.layers.len()).rev() {
            let (w, b, _, n_out) = self.layers[l];
            // Aᵀ ∂Z through an explicit transpose: nalgebra's `tr_mul` is a loop of dots,
            // the product below goes to matrixmultiply's blocked kernel (3× faster here).
            let dwt = fwd.acts[l].transpose() * &dz;
            grad[w..b].copy_from_slice(dwt.as_slice());
            for (o, col) in dz.column_iter().enumerate().take(n_out) {
                grad[b + o] = col.sum();
            }
            if l > 0 {
                // ∂/∂A_{l-1} = ∂Z Wᵀᵀ, then through tanh: (1 − A²).
                let mut da = &dz * self.wt(params, l).transpose();
                da.zip_apply(&fwd.acts[l], |d, a| *d *= 1.0 - a * a);
                dz = da;
            }
        }
        grad
    }

    /// Directional derivative of the output along `v` (forward mode): `J v`, `n × n_out`.
    pub fn jvp(&self, params: &[f64], fwd: &Forward, v: &[f64]) -> DMatrix<f64> {
        let last = self.layers.len() - 1;
        let n = fwd.acts[0].nrows();
        let mut da: Option<DMatrix<f64>> = None; // the input does not move
        for l in 0..self.layers.len() {
            let mut dz = &fwd.acts[l] * self.wt(v, l);
            if let Some(d) = &da {
                dz += d * self.wt(params, l);
            }
            for (mut col, b) in dz.column_iter_mut().zip(self.bias(v, l)) {
                col.add_scalar_mut(*b);
            }
            if l != last {
                dz.zip_apply(&fwd.acts[l + 1], |d, a| *d *= 1.0 - a * a);
            }
            da = Some(dz);
        }
        da.unwrap_or_else(|| DMatrix::zeros(n, 0))
    }

    /// Orthogonal initialisation as in PyTorch's `orthogonal_` (SB3's
    /// `ortho_init`): each `W` is `gain ·` an orthogonal matrix, gains
    /// `hidden_gain` for hidden layers and `head_gain` for the output layer;
    /// biases are 0.
    pub fn orthogonal_init(&self, hidden_gain: f64, head_gain: f64, rng: &mut Rng) -> Vec<f64> {
        let mut p = vec![0.0; self.n_params];
        let last = self.layers.len() - 1;
        for (l, &(w, b, n_in, n_out)) in self.layers.iter().enumerate() {
            let gain = if l == last { head_gain } else { hidden_gain };
            let q = orthogonal(n_out, n_in, rng);
            // q is n_out × n_in; the layout wants it row-major.
            for o in 0..n_out {
                for i in 0..n_in {
                    p[w + o * n_in + i] = gain * q[(o, i)];
                }
            }
            debug_assert_eq!(b, w + n_out * n_in);
        }
        p
    }
}

/// A `rows × cols` matrix with orthonormal rows or columns (whichever are
/// fewer): QR of a Gaussian matrix with the signs of `diag(R)` folded into `Q`.
fn orthogonal(rows: usize, cols: usize, rng: &mut Rng) -> DMatrix<f64> {
    let (r, c) = if rows < cols {
        (cols, rows)
    } else {
        (rows, cols)
    };
    let a = DMatrix::<f64>::from_fn(r, c, |_, _| StandardNormal.sample(rng));
    let qr = a.qr();
    let mut q = qr.q(); // r × c
    let rr = qr.r();
    for j in 0..c {
        if rr[(j, j)] < 0.0 {
            q.column_mut(j).neg_mut();
        }
    }
    if rows < cols { q.transpose() } else { q }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maple_core::seed;

    fn tiny() -> (Net, Vec<f64>, DMatrix<f64>) {
        let mlp = Mlp::new(3, &[5, 4], 2);
        let net = Net::new(&mlp);
        let mut rng = seed::rng(1, "test", 0);
        let p: Vec<f64> = (0..net.n_params())
            .map(|_| 0.7 * Distribution::<f64>::sample(&StandardNormal, &mut rng))
            .collect::<Vec<f64>>();
        let x = DMatrix::from_fn(7, 3, |_, _| StandardNormal.sample(&mut rng));
        (net, p, x)
    }

    #[test]
    fn forward_matches_maple_core_policy() {
        use maple_core::policy::{Policy, PolicyArch};
        let policy = Policy::new(PolicyArch::Mlp { hidden: vec![5, 4] }, 2, 1, 2);
        let (net, p, x) = tiny();
        let out = net.forward(&p, &x);
        let mut st = policy.new_state();
        for i in 0..x.nrows() {
            let input: Vec<f64> = x.row(i).iter().copied().collect();
            let mut a = [0.0; 2];
            policy.act(&p, &input, &mut st, &mut a);
            for (j, aj) in a.iter().enumerate() {
                assert!((aj - out.output()[(i, j)]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn jvp_and_backward_match_finite_differences() {
        let (net, p, x) = tiny();
        let mut rng = seed::rng(2, "test", 0);
        let v: Vec<f64> = (0..net.n_params())
            .map(|_| StandardNormal.sample(&mut rng))
            .collect();
        let fwd = net.forward(&p, &x);
        let h = 1e-6;
        let shift = |s: f64| -> Vec<f64> { p.iter().zip(&v).map(|(a, b)| a + s * b).collect() };
        let fd = (net.forward(&shift(h), &x).output() - net.forward(&shift(-h), &x).output())
            / (2.0 * h);
        let jv = net.jvp(&p, &fwd, &v);
        assert!((&fd - &jv).amax() < 1e-8 * (1.0 + jv.amax()), "jvp");
        // ⟨d_out, J v⟩ = ⟨Jᵀ d_out, v⟩.
        let d_out = DMatrix::from_fn(7, 2, |_, _| StandardNormal.sample(&mut rng));
        let g = net.backward(&p, &fwd, &d_out);
        let lhs = d_out.dot(&jv);
        let rhs: f64 = g.iter().zip(&v).map(|(a, b)| a * b).sum();
        assert!((lhs - rhs).abs() < 1e-10 * (1.0 + lhs.abs()));
    }

    #[test]
    fn orthogonal_init_is_orthogonal() {
        let mut rng = seed::rng(3, "test", 0);
        for (r, c) in [(4, 7), (7, 4), (5, 5)] {
            let q = orthogonal(r, c, &mut rng);
            let gram = if r < c {
                &q * q.transpose()
            } else {
                q.transpose() * &q
            };
            let eye = DMatrix::<f64>::identity(gram.nrows(), gram.ncols());
            assert!((gram - eye).amax() < 1e-12);
        }
    }
}
