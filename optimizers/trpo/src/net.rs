//! Batched forward, backward and forward-mode (Jacobian-vector) passes of a
//! tanh MLP stored in maple-core's flat layout.
//!
//! Layout (see `maple_core::policy`): per layer `W` row-major (`n_out × n_in`)
//! then `b` (`n_out`); hidden layers tanh, output linear. A row-major
//! `n_out × n_in` block is, read column-major, exactly `Wᵀ` (`n_in × n_out`),
//! so a batch `X` (`n × n_in`, one sample per row) maps to `Z = X Wᵀ + 1 bᵀ`
//! with no transposition, and the gradient `∂/∂Wᵀ = Xᵀ ∂Z` written
//! column-major *is* the row-major gradient of `W`.
//!
//! Cost: every pass is one or two gemm calls per layer over the whole batch
//! (matrixmultiply's blocked kernel through nalgebra), on views of the
//! parameter vector (no copy of `W`), into buffers kept in [`Forward`] and
//! [`Scratch`] and reused from call to call: nothing is allocated per sample,
//! and nothing per call once the buffers have their shapes. tanh is
//! [`tanh_slice`], a branch-free version the compiler vectorises (libm's tanh
//! was a third of the update's time).

use maple_core::policy::Mlp;
use maple_core::seed::Rng;
use nalgebra::{DMatrix, DMatrixView, DMatrixViewMut, Dyn};
use rand_distr::{Distribution, StandardNormal};

/// Layer shapes of an MLP and their offsets in the flat vector.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Net {
    /// `(w_off, b_off, n_in, n_out)` per layer, input to output.
    layers: Vec<(usize, usize, usize, usize)>,
    n_params: usize,
}

/// Activations of one forward pass: `acts[0]` is the input, `acts[l]` the
/// output of layer `l` (tanh for hidden layers, linear for the last). Kept
/// between passes so that a new pass over a batch of the same size reuses them.
#[derive(Debug, Clone, Default)]
pub(crate) struct Forward {
    pub acts: Vec<DMatrix<f64>>,
}

impl Forward {
    /// The network output (`n × n_out`).
    pub fn output(&self) -> &DMatrix<f64> {
        // A forward pass always holds the input and at least one layer.
        &self.acts[self.acts.len() - 1]
    }

    /// Rows in the batch.
    pub fn rows(&self) -> usize {
        self.acts.first().map_or(0, DMatrix::nrows)
    }

    /// The input buffer, shaped `n × dim` (contents unspecified until written).
    pub fn input_mut(&mut self, n: usize, dim: usize) -> &mut DMatrix<f64> {
        if self.acts.is_empty() {
            self.acts.push(DMatrix::zeros(0, 0));
        }
        reshape(&mut self.acts[0], n, dim);
        &mut self.acts[0]
    }
}

/// Per-layer buffers of a backward or forward-mode pass: `bufs[l]` is
/// `n × n_out(l)`, the derivative with respect to layer `l`'s output.
#[derive(Debug, Clone, Default)]
pub(crate) struct Scratch {
    bufs: Vec<DMatrix<f64>>,
}

impl Scratch {
    /// The buffer of the output layer, shaped for `n` rows: the input of
    /// [`Net::backward_into`], the result of [`Net::jvp_into`].
    pub fn out_mut(&mut self, net: &Net, n: usize) -> &mut DMatrix<f64> {
        self.shape(net, n);
        let last = self.bufs.len() - 1;
        &mut self.bufs[last]
    }

    fn shape(&mut self, net: &Net, n: usize) {
        self.bufs
            .resize_with(net.layers.len(), || DMatrix::zeros(0, 0));
        for (b, &(_, _, _, n_out)) in self.bufs.iter_mut().zip(&net.layers) {
            reshape(b, n, n_out);
        }
    }
}

/// Give `m` the shape `r × c`, reallocating only when the shape changes.
pub(crate) fn reshape(m: &mut DMatrix<f64>, r: usize, c: usize) {
    if m.shape() != (r, c) {
        *m = DMatrix::zeros(r, c);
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

    /// `Wᵀ` of layer `l` (`n_in × n_out`) as a view of `params`.
    fn wt<'p>(&self, params: &'p [f64], l: usize) -> View<'p> {
        let (w, b, n_in, n_out) = self.layers[l];
        DMatrixView::from_slice_with_strides(&params[w..b], n_in, n_out, 1, n_in)
    }

    /// `W` of layer `l` (`n_out × n_in`) as a strided view of `params`.
    fn w<'p>(&self, params: &'p [f64], l: usize) -> View<'p> {
        let (w, b, n_in, n_out) = self.layers[l];
        DMatrixView::from_slice_with_strides(&params[w..b], n_out, n_in, n_in, 1)
    }

    fn bias<'p>(&self, params: &'p [f64], l: usize) -> &'p [f64] {
        let (_, b, _, n_out) = self.layers[l];
        &params[b..b + n_out]
    }

    /// Forward pass of the batch `x` (`n × n_in`), allocating its buffers.
    pub fn forward(&self, params: &[f64], x: &DMatrix<f64>) -> Forward {
        let mut fwd = Forward::default();
        fwd.input_mut(x.nrows(), x.ncols()).copy_from(x);
        self.forward_into(params, &mut fwd);
        fwd
    }

    /// Forward pass of the input already in `fwd.acts[0]`, reusing `fwd`'s buffers.
    pub fn forward_into(&self, params: &[f64], fwd: &mut Forward) {
        let n = fwd.rows();
        let last = self.layers.len() - 1;
        fwd.acts
            .resize_with(self.layers.len() + 1, || DMatrix::zeros(0, 0));
        for l in 0..self.layers.len() {
            let (_, _, _, n_out) = self.layers[l];
            let (prev, next) = fwd.acts.split_at_mut(l + 1);
            let z = &mut next[0];
            reshape(z, n, n_out);
            fill_columns(z, self.bias(params, l));
            gemm(mat_mut(z), view(&prev[l]), self.wt(params, l), 1.0);
            if l != last {
                tanh_slice(z.as_mut_slice());
            }
        }
    }

    /// Gradient of `Σ d_out ⊙ output` with respect to the parameters
    /// (reverse mode), in the flat layout; allocating wrapper of [`Net::backward_into`].
    #[cfg(test)]
    pub fn backward(&self, params: &[f64], fwd: &Forward, d_out: &DMatrix<f64>) -> Vec<f64> {
        let mut s = Scratch::default();
        s.out_mut(self, d_out.nrows()).copy_from(d_out);
        let mut grad = vec![0.0; self.n_params];
        self.backward_into(params, fwd, &mut s, &mut grad);
        grad
    }

    /// Reverse mode: `grad` (length `n_params`) is overwritten with the gradient
    /// of `Σ D ⊙ output`, `D` the output buffer of `s` (see [`Scratch::out_mut`]).
    /// The other buffers of `s` are overwritten.
    pub fn backward_into(&self, params: &[f64], fwd: &Forward, s: &mut Scratch, grad: &mut [f64]) {
        for l in (0..self.layers.len()).rev() {
            let (w, b, n_in, n_out) = self.layers[l];
            let (lower, upper) = s.bufs.split_at_mut(l);
            let dz = &upper[0];
            // ∂/∂Wᵀ = Aᵀ ∂Z, Aᵀ a strided view (no copy), written in place into `grad`.
            let a = &fwd.acts[l];
            let at =
                DMatrixView::from_slice_with_strides(a.as_slice(), n_in, a.nrows(), a.nrows(), 1);
            let dwt = DMatrixViewMut::from_slice(&mut grad[w..b], n_in, n_out);
            gemm(dwt, at, view(dz), 0.0);
            for (o, col) in dz.column_iter().enumerate() {
                grad[b + o] = col.sum();
            }
            if l > 0 {
                // ∂/∂A_{l-1} = ∂Z W, then through tanh: (1 − A²).
                let da = &mut lower[l - 1];
                gemm(mat_mut(da), view(dz), self.w(params, l), 0.0);
                tanh_backward(da.as_mut_slice(), fwd.acts[l].as_slice());
            }
        }
    }

    /// Directional derivative of the output along `v` (forward mode): `J v`, `n × n_out`;
    /// allocating wrapper of [`Net::jvp_into`].
    #[cfg(test)]
    pub fn jvp(&self, params: &[f64], fwd: &Forward, v: &[f64]) -> DMatrix<f64> {
        let mut s = Scratch::default();
        self.jvp_into(params, fwd, v, &mut s);
        s.out_mut(self, fwd.rows()).clone()
    }

    /// Forward mode: writes `J v` into the output buffer of `s` (all buffers overwritten).
    pub fn jvp_into(&self, params: &[f64], fwd: &Forward, v: &[f64], s: &mut Scratch) {
        let last = self.layers.len() - 1;
        s.shape(self, fwd.rows());
        for l in 0..self.layers.len() {
            let (lower, upper) = s.bufs.split_at_mut(l);
            let dz = &mut upper[0];
            fill_columns(dz, self.bias(v, l));
            gemm(mat_mut(dz), view(&fwd.acts[l]), self.wt(v, l), 1.0);
            if l > 0 {
                // The input does not move, so the first layer has no `dA Wᵀ` term.
                gemm(mat_mut(dz), view(&lower[l - 1]), self.wt(params, l), 1.0);
            }
            if l != last {
                tanh_backward(dz.as_mut_slice(), fwd.acts[l + 1].as_slice());
            }
        }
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

/// A read-only matrix view with any strides (a matrix, its transpose, a block of parameters).
type View<'a> = DMatrixView<'a, f64, Dyn, Dyn>;

/// `m` as a [`View`].
fn view(m: &DMatrix<f64>) -> View<'_> {
    DMatrixView::from_slice_with_strides(m.as_slice(), m.nrows(), m.ncols(), 1, m.nrows())
}

/// `m` as a mutable view.
fn mat_mut(m: &mut DMatrix<f64>) -> DMatrixViewMut<'_, f64> {
    let (r, c) = m.shape();
    DMatrixViewMut::from_slice(m.as_mut_slice(), r, c)
}

/// `C = A B + β C`. Products with every dimension above 5 go to nalgebra's
/// gemm, i.e. matrixmultiply's blocked kernel, which takes any strides;
/// smaller ones (the value head's single column, tiny test nets) use the plain
/// loop below: nalgebra's own fallback for them writes out of bounds on views
/// whose row stride is not 1 (found by valgrind on the transposed views here).
fn gemm(mut c: DMatrixViewMut<'_, f64>, a: View<'_>, b: View<'_>, beta: f64) {
    let (m, k, n) = (a.nrows(), a.ncols(), b.ncols());
    assert_eq!((c.nrows(), c.ncols(), b.nrows()), (m, n, k), "gemm shapes");
    if m > 5 && k > 5 && n > 5 {
        c.gemm(1.0, &a, &b, beta);
        return;
    }
    if beta == 0.0 {
        c.fill(0.0);
    } else if beta != 1.0 {
        c *= beta;
    }
    for j in 0..n {
        for p in 0..k {
            let bpj = b[(p, j)];
            for i in 0..m {
                c[(i, j)] += a[(i, p)] * bpj;
            }
        }
    }
}

/// Every entry of column `j` of `m` set to `values[j]`.
fn fill_columns(m: &mut DMatrix<f64>, values: &[f64]) {
    for (mut col, v) in m.column_iter_mut().zip(values) {
        col.fill(*v);
    }
}

/// `d ⊙= 1 − a²`: the derivative of tanh given its output `a`.
fn tanh_backward(d: &mut [f64], a: &[f64]) {
    for (d, a) in d.iter_mut().zip(a) {
        *d *= 1.0 - a * a;
    }
}

/// `tanh` in place, branch-free so that the loop vectorises.
///
/// `tanh|x| = −t / (t + 2)` with `t = expm1(−2|x|)` (fdlibm's formula, no
/// cancellation for small |x|); `expm1(y) = 2ᵏ expm1(r) + (2ᵏ − 1)` with
/// `y = k ln 2 + r`, `|r| ≤ ln2 / 2`, and `expm1(r)` a degree-13 Taylor
/// polynomial (truncation < 2e-17 there). Within a few ulps of libm's tanh
/// (tested); |x| ≥ 20 gives ±1 exactly, NaN stays NaN.
pub(crate) fn tanh_slice(x: &mut [f64]) {
    for v in x.iter_mut() {
        *v = tanh_fast(*v);
    }
}

#[inline(always)]
fn tanh_fast(x: f64) -> f64 {
    // ln 2 split as fdlibm does: LN2_HI has its low 32 bits zero, so k · LN2_HI is exact.
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    const LOG2E: f64 = std::f64::consts::LOG2_E;
    // 1.5 · 2⁵², so that adding and subtracting it rounds to the nearest integer.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    let a = x.abs().min(20.0);
    let y = -2.0 * a; // in [−40, 0]
    let big = y * LOG2E + ROUND;
    let kf = big - ROUND;
    let r = (y - kf * LN2_HI) - kf * LN2_LO;
    // expm1(r) = r + r²/2! + … + r¹³/13!, Horner form.
    let mut p = 1.0 / 6_227_020_800.0;
    p = p * r + 1.0 / 479_001_600.0;
    p = p * r + 1.0 / 39_916_800.0;
    p = p * r + 1.0 / 3_628_800.0;
    p = p * r + 1.0 / 362_880.0;
    p = p * r + 1.0 / 40_320.0;
    p = p * r + 1.0 / 5_040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    let em1_r = r + r * r * p;
    // 2ᵏ for k in [−58, 0], built from the exponent bits: k sits in the low
    // mantissa bits of `big` (integer arithmetic only, so the loop stays vectorised).
    let k = big.to_bits().wrapping_sub(ROUND.to_bits());
    let two_k = f64::from_bits(k.wrapping_add(1023) << 52);
    let t = two_k * em1_r + (two_k - 1.0);
    let th = -t / (t + 2.0);
    let th = if x.is_nan() { x } else { th };
    th.copysign(x)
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
    fn tanh_is_within_a_few_ulps_of_libm() {
        let mut xs: Vec<f64> = (-400_000..=400_000).map(|i| i as f64 * 6.0e-5).collect();
        xs.extend([
            0.0,
            -0.0,
            1e-300,
            -1e-300,
            1e-12,
            0.346,
            0.347,
            0.35,
            19.99,
            20.0,
            25.0,
            700.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
        ]);
        let mut ys = xs.clone();
        tanh_slice(&mut ys);
        let mut worst = 0.0_f64;
        for (x, y) in xs.iter().zip(&ys) {
            let want = x.tanh();
            let ulp = f64::EPSILON * want.abs().max(f64::MIN_POSITIVE);
            worst = worst.max((y - want).abs() / ulp);
            assert_eq!(y.is_sign_negative(), want.is_sign_negative(), "sign at {x}");
        }
        assert!(worst <= 4.0, "worst error {worst} ulps");
        let mut nan = [f64::NAN];
        tanh_slice(&mut nan);
        assert!(nan[0].is_nan());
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
    fn buffers_are_reused_across_batch_sizes() {
        // A pass into buffers shaped for another batch gives the same result as a fresh one.
        let (net, p, x) = tiny();
        let mut fwd = Forward::default();
        let big = DMatrix::from_fn(11, 3, |r, c| (r * 3 + c) as f64 * 0.1 - 1.0);
        fwd.input_mut(11, 3).copy_from(&big);
        net.forward_into(&p, &mut fwd);
        fwd.input_mut(7, 3).copy_from(&x);
        net.forward_into(&p, &mut fwd);
        assert_eq!(fwd.output(), net.forward(&p, &x).output());
        let mut s = Scratch::default();
        net.jvp_into(&p, &net.forward(&p, &big), &p, &mut s);
        net.jvp_into(&p, &fwd, &p, &mut s);
        assert_eq!(s.out_mut(&net, 7).clone(), net.jvp(&p, &fwd, &p));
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
