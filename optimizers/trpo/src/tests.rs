//! Gradient checks: every analytic gradient and the Fisher-vector product
//! against central finite differences on tiny networks.

use super::*;
use rand_distr::{Distribution, StandardNormal};

/// Largest absolute difference relative to the larger magnitude (≥ 1).
fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = a.iter().chain(b).fold(1.0_f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
        / scale
}

fn normals(n: usize, scale: f64, rng: &mut seed::Rng) -> Vec<f64> {
    (0..n)
        .map(|_| scale * Distribution::<f64>::sample(&StandardNormal, rng))
        .collect::<Vec<f64>>()
}

/// Central differences of `f` at `x`, every coordinate.
fn fd_grad(f: impl Fn(&[f64]) -> f64, x: &[f64], h: f64) -> Vec<f64> {
    let mut y = x.to_vec();
    (0..x.len())
        .map(|i| {
            y[i] = x[i] + h;
            let up = f(&y);
            y[i] = x[i] - h;
            let down = f(&y);
            y[i] = x[i];
            (up - down) / (2.0 * h)
        })
        .collect()
}

struct Case {
    net: Net,
    /// θ = (mean parameters, log σ).
    theta: Vec<f64>,
    x: DMatrix<f64>,
    actions: DMatrix<f64>,
    w: Vec<f64>,
    act_dim: usize,
}

fn case(hidden: &[usize], seed_: u64) -> Case {
    let (in_dim, act_dim, n) = (3, 2, 9);
    let net = Net::new(&Mlp::new(in_dim, hidden, act_dim));
    let mut rng = seed::rng(seed_, "grad-case", 0);
    let mut theta = normals(net.n_params(), 0.6, &mut rng);
    theta.extend(normals(act_dim, 0.3, &mut rng));
    let x = DMatrix::from_vec(n, in_dim, normals(n * in_dim, 1.0, &mut rng));
    let actions = DMatrix::from_vec(n, act_dim, normals(n * act_dim, 1.0, &mut rng));
    let w = normals(n, 1.0, &mut rng);
    Case {
        net,
        theta,
        x,
        actions,
        w,
        act_dim,
    }
}

impl Case {
    fn split<'t>(&self, theta: &'t [f64]) -> (&'t [f64], &'t [f64]) {
        theta.split_at(theta.len() - self.act_dim)
    }
    fn weighted_log_lik(&self, theta: &[f64]) -> f64 {
        let (p, ls) = self.split(theta);
        let mu = self.net.forward(p, &self.x);
        let lp = gaussian::log_prob(mu.output(), &self.actions, ls);
        dot(&lp, &self.w) / self.w.len() as f64
    }
    fn kl_to(&self, theta: &[f64], old: &[f64]) -> f64 {
        let (p, ls) = self.split(theta);
        let (po, lso) = self.split(old);
        let mu = self.net.forward(p, &self.x);
        let mu_old = self.net.forward(po, &self.x);
        gaussian::mean_kl(mu.output(), ls, mu_old.output(), lso)
    }
    fn kl_grad(&self, theta: &[f64], old: &[f64]) -> Vec<f64> {
        let (p, ls) = self.split(theta);
        let (po, lso) = self.split(old);
        let fwd = self.net.forward(p, &self.x);
        let mu_old = self.net.forward(po, &self.x);
        let (d_mu, d_ls) = gaussian::mean_kl_grad(fwd.output(), ls, mu_old.output(), lso);
        let mut g = self.net.backward(p, &fwd, &d_mu);
        g.extend(d_ls);
        g
    }
    /// The batch in chunks of 4 rows (9 rows: 3 chunks, the last short), so
    /// that the checks go through the chunked sums the update uses.
    fn chunks(&self, params: &[f64]) -> Chunks {
        let mut c = Chunks::split(&self.x, 4);
        c.forward(&self.net, params);
        c
    }
    fn mean_net(&self, params: &[f64]) -> MeanNet<'_> {
        MeanNet::FeedForward {
            net: &self.net,
            chunks: self.chunks(params),
        }
    }
    fn fisher_apply(&self, v: &[f64], damping: f64) -> Vec<f64> {
        let (p, ls) = self.split(&self.theta);
        let mut pi = self.mean_net(p);
        Fisher::new(&mut pi, p, ls, damping).apply(v)
    }
}

const ARCHS: [&[usize]; 3] = [&[], &[5], &[5, 4]];

#[test]
fn log_likelihood_gradient_matches_finite_differences() {
    for (k, hidden) in ARCHS.iter().enumerate() {
        let c = case(hidden, k as u64);
        let (p, ls) = c.split(&c.theta);
        let mut pi = c.mean_net(p);
        let mu = pi.output();
        assert_eq!(mu, c.net.forward(p, &c.x).output().clone());
        let analytic = policy_gradient(&mut pi, p, &mu, &c.actions, ls, &c.w);
        let fd = fd_grad(|t| c.weighted_log_lik(t), &c.theta, 1e-5);
        let e = rel_err(&analytic, &fd);
        eprintln!("log-lik grad {hidden:?}: rel err {e:.2e}");
        assert!(e < 1e-8, "{hidden:?}: {e}");
    }
}

#[test]
fn kl_gradient_matches_finite_differences() {
    for (k, hidden) in ARCHS.iter().enumerate() {
        let c = case(hidden, 10 + k as u64);
        let mut rng = seed::rng(5, "kl-old", k as u64);
        let old: Vec<f64> = c
            .theta
            .iter()
            .map(|t| t + 0.2 * Distribution::<f64>::sample(&StandardNormal, &mut rng))
            .collect();
        let analytic = c.kl_grad(&c.theta, &old);
        let fd = fd_grad(|t| c.kl_to(t, &old), &c.theta, 1e-5);
        let e = rel_err(&analytic, &fd);
        eprintln!("KL grad {hidden:?}: rel err {e:.2e}");
        assert!(e < 1e-8, "{hidden:?}: {e}");
        // KL(θ ‖ θ) = 0 with zero gradient.
        assert!(c.kl_to(&c.theta, &c.theta).abs() < 1e-14);
        assert!(
            c.kl_grad(&c.theta, &c.theta)
                .iter()
                .all(|g| g.abs() < 1e-14)
        );
    }
}

#[test]
fn value_loss_gradient_matches_finite_differences() {
    for (k, hidden) in ARCHS.iter().enumerate() {
        let net = Net::new(&Mlp::new(3, hidden, 1));
        let mut rng = seed::rng(20 + k as u64, "value", 0);
        let p = normals(net.n_params(), 0.6, &mut rng);
        let x = DMatrix::from_vec(11, 3, normals(33, 1.0, &mut rng));
        let target = normals(11, 2.0, &mut rng);
        let (_, analytic) = value_loss_grad(&net, &p, &x, &target);
        let fd = fd_grad(|q| value_loss_grad(&net, q, &x, &target).0, &p, 1e-5);
        let e = rel_err(&analytic, &fd);
        eprintln!("value grad {hidden:?}: rel err {e:.2e}");
        assert!(e < 1e-8, "{hidden:?}: {e}");
    }
}

#[test]
fn fisher_vector_product_matches_hessian_of_kl_by_finite_differences() {
    for (k, hidden) in ARCHS.iter().enumerate() {
        let c = case(hidden, 30 + k as u64);
        let mut rng = seed::rng(6, "fvp", k as u64);
        let v = normals(c.theta.len(), 1.0, &mut rng);
        let fv = c.fisher_apply(&v, 0.0);
        // (∇KL(θ + hv ‖ θ) − ∇KL(θ − hv ‖ θ)) / 2h ≈ H v, and H = F at θ_old.
        let h = 1e-5;
        let shift =
            |s: f64| -> Vec<f64> { c.theta.iter().zip(&v).map(|(t, d)| t + s * d).collect() };
        let gp = c.kl_grad(&shift(h), &c.theta);
        let gm = c.kl_grad(&shift(-h), &c.theta);
        let fd: Vec<f64> = gp
            .iter()
            .zip(&gm)
            .map(|(a, b)| (a - b) / (2.0 * h))
            .collect();
        let e = rel_err(&fv, &fd);
        eprintln!("FVP vs FD of ∇KL {hidden:?}: rel err {e:.2e}");
        assert!(e < 1e-7, "{hidden:?}: {e}");
        // Damping adds c·v.
        let damped = c.fisher_apply(&v, 0.1);
        assert!(
            damped
                .iter()
                .zip(&fv)
                .zip(&v)
                .all(|((d, f), x)| (d - f - 0.1 * x).abs() < 1e-12)
        );
    }
}

#[test]
fn fisher_vector_product_matches_explicit_jt_m_j() {
    let c = case(&[4, 3], 40);
    let (p, ls) = c.split(&c.theta);
    let n_mu = p.len();
    let (n, a) = (c.x.nrows(), c.act_dim);
    // J (n·a × n_mu) by central differences of the forward pass alone.
    let h = 1e-6;
    let mut jac = DMatrix::<f64>::zeros(n * a, n_mu);
    let mut q = p.to_vec();
    for k in 0..n_mu {
        q[k] = p[k] + h;
        let up = c.net.forward(&q, &c.x).output().clone();
        q[k] = p[k] - h;
        let down = c.net.forward(&q, &c.x).output().clone();
        q[k] = p[k];
        for i in 0..n {
            for j in 0..a {
                jac[(i * a + j, k)] = (up[(i, j)] - down[(i, j)]) / (2.0 * h);
            }
        }
    }
    // M = diag(1/σ_j²)/n per output; the log-σ block is 2I.
    let m = DMatrix::<f64>::from_fn(n * a, n * a, |r, s| {
        if r == s {
            (-2.0 * ls[r % a]).exp() / n as f64
        } else {
            0.0
        }
    });
    let f_mu = jac.transpose() * &m * &jac;
    let mut f = DMatrix::<f64>::zeros(n_mu + a, n_mu + a);
    f.view_mut((0, 0), (n_mu, n_mu)).copy_from(&f_mu);
    for j in 0..a {
        f[(n_mu + j, n_mu + j)] = 2.0;
    }
    let mut rng = seed::rng(7, "fvp-explicit", 0);
    for _ in 0..3 {
        let v = normals(n_mu + a, 1.0, &mut rng);
        let explicit: Vec<f64> = (&f * nalgebra::DVector::from_column_slice(&v))
            .iter()
            .copied()
            .collect();
        let e = rel_err(&c.fisher_apply(&v, 0.0), &explicit);
        eprintln!("FVP vs explicit JᵀMJ: rel err {e:.2e}");
        assert!(e < 1e-8, "{e}");
    }
}

/// A recurrent case: the LSTM mean over two episodes of 4 and 5 steps (the
/// state resets between them), θ = (LSTM parameters, log σ).
struct LstmCase {
    net: LstmNet,
    theta: Vec<f64>,
    x: DMatrix<f64>,
    episodes: Vec<(usize, usize)>,
    actions: DMatrix<f64>,
    w: Vec<f64>,
    act_dim: usize,
}

fn lstm_case(seed_: u64) -> LstmCase {
    let (in_dim, hidden, act_dim, n) = (4, 3, 2, 9);
    let net = LstmNet::new(&Lstm::new(in_dim, hidden, act_dim));
    let mut rng = seed::rng(seed_, "lstm-grad-case", 0);
    let mut theta = normals(net.n_params(), 0.5, &mut rng);
    theta.extend(normals(act_dim, 0.3, &mut rng));
    LstmCase {
        net,
        theta,
        x: DMatrix::from_vec(n, in_dim, normals(n * in_dim, 1.0, &mut rng)),
        episodes: vec![(0, 4), (4, 9)],
        actions: DMatrix::from_vec(n, act_dim, normals(n * act_dim, 1.0, &mut rng)),
        w: normals(n, 1.0, &mut rng),
        act_dim,
    }
}

impl LstmCase {
    fn split<'t>(&self, theta: &'t [f64]) -> (&'t [f64], &'t [f64]) {
        theta.split_at(theta.len() - self.act_dim)
    }
    /// The mean net with its forward pass at `params`.
    fn mean_net(&self, params: &[f64]) -> MeanNet<'static> {
        let mut pi = MeanNet::Recurrent(Sequences::split(self.net, &self.x, &self.episodes));
        pi.forward(params);
        pi
    }
    fn mu(&self, params: &[f64]) -> DMatrix<f64> {
        self.mean_net(params).output()
    }
    fn weighted_log_lik(&self, theta: &[f64]) -> f64 {
        let (p, ls) = self.split(theta);
        let lp = gaussian::log_prob(&self.mu(p), &self.actions, ls);
        dot(&lp, &self.w) / self.w.len() as f64
    }
    fn kl_to(&self, theta: &[f64], old: &[f64]) -> f64 {
        let (p, ls) = self.split(theta);
        let (po, lso) = self.split(old);
        gaussian::mean_kl(&self.mu(p), ls, &self.mu(po), lso)
    }
    fn kl_grad(&self, theta: &[f64], old: &[f64]) -> Vec<f64> {
        let (p, ls) = self.split(theta);
        let (po, lso) = self.split(old);
        let mut pi = self.mean_net(p);
        let (d_mu, d_ls) = gaussian::mean_kl_grad(&pi.output(), ls, &self.mu(po), lso);
        let mut g = vec![0.0; self.net.n_params()];
        pi.backward_sum(p, &d_mu, &mut g);
        g.extend(d_ls);
        g
    }
}

#[test]
fn lstm_log_likelihood_gradient_by_bptt_matches_finite_differences() {
    for k in 0..3 {
        let c = lstm_case(50 + k);
        let (p, ls) = c.split(&c.theta);
        let mut pi = c.mean_net(p);
        let mu = pi.output();
        let analytic = policy_gradient(&mut pi, p, &mu, &c.actions, ls, &c.w);
        let fd = fd_grad(|t| c.weighted_log_lik(t), &c.theta, 1e-5);
        let e = rel_err(&analytic, &fd);
        eprintln!("LSTM log-lik grad (BPTT): rel err {e:.2e}");
        assert!(e < 1e-8, "{e}");
        // The recurrent weights matter: their gradient is not zero.
        let cols = 4 + 3;
        let recurrent = (0..12).flat_map(|r| r * cols + 4..(r + 1) * cols);
        assert!(recurrent.map(|i| analytic[i].abs()).sum::<f64>() > 1e-3);
    }
}

#[test]
fn lstm_kl_gradient_by_bptt_matches_finite_differences() {
    let c = lstm_case(60);
    let mut rng = seed::rng(9, "lstm-kl-old", 0);
    let old: Vec<f64> = c
        .theta
        .iter()
        .map(|t| t + 0.2 * Distribution::<f64>::sample(&StandardNormal, &mut rng))
        .collect();
    let analytic = c.kl_grad(&c.theta, &old);
    let fd = fd_grad(|t| c.kl_to(t, &old), &c.theta, 1e-5);
    let e = rel_err(&analytic, &fd);
    eprintln!("LSTM KL grad (BPTT): rel err {e:.2e}");
    assert!(e < 1e-8, "{e}");
}

#[test]
fn lstm_fisher_vector_product_matches_finite_differences_of_the_kl_gradient() {
    for k in 0..3 {
        let c = lstm_case(70 + k);
        let (p, ls) = c.split(&c.theta);
        let mut rng = seed::rng(10, "lstm-fvp", k);
        let v = normals(c.theta.len(), 1.0, &mut rng);
        let mut pi = c.mean_net(p);
        let fv = Fisher::new(&mut pi, p, ls, 0.0).apply(&v);
        let h = 1e-5;
        let shift =
            |s: f64| -> Vec<f64> { c.theta.iter().zip(&v).map(|(t, d)| t + s * d).collect() };
        let gp = c.kl_grad(&shift(h), &c.theta);
        let gm = c.kl_grad(&shift(-h), &c.theta);
        let fd: Vec<f64> = gp
            .iter()
            .zip(&gm)
            .map(|(a, b)| (a - b) / (2.0 * h))
            .collect();
        let e = rel_err(&fv, &fd);
        eprintln!("LSTM FVP vs FD of ∇KL: rel err {e:.2e}");
        assert!(e < 1e-7, "{e}");
    }
}

#[test]
fn lstm_jvp_through_time_matches_finite_differences_and_is_adjoint_to_bptt() {
    let c = lstm_case(80);
    let (p, _) = c.split(&c.theta);
    let mut rng = seed::rng(11, "lstm-jvp", 0);
    let v = normals(p.len(), 1.0, &mut rng);
    let h = 1e-6;
    let shift = |s: f64| -> Vec<f64> { p.iter().zip(&v).map(|(a, b)| a + s * b).collect() };
    let fd = (c.mu(&shift(h)) - c.mu(&shift(-h))) / (2.0 * h);
    let MeanNet::Recurrent(mut seqs) = c.mean_net(p) else {
        unreachable!("an LSTM case")
    };
    let jv = seqs.jvp(p, &v);
    assert!((&fd - &jv).amax() < 1e-8 * (1.0 + jv.amax()), "jvp");
    let d = DMatrix::from_vec(9, 2, normals(18, 1.0, &mut rng));
    let mut g = vec![0.0; p.len()];
    seqs.backward_sum(p, &d, &mut g);
    let (lhs, rhs) = (d.dot(&jv), dot(&g, &v));
    assert!((lhs - rhs).abs() < 1e-10 * (1.0 + lhs.abs()));
}

#[test]
fn conjugate_gradient_solves_spd_system() {
    let mut rng = seed::rng(8, "cg", 0);
    let b = DMatrix::from_vec(6, 6, normals(36, 1.0, &mut rng));
    let a = &b * b.transpose() + DMatrix::<f64>::identity(6, 6) * 0.5;
    let rhs = normals(6, 1.0, &mut rng);
    let apply = |v: &[f64], out: &mut [f64]| {
        out.copy_from_slice((&a * nalgebra::DVector::from_column_slice(v)).as_slice());
    };
    let x = conjugate_gradient(apply, &rhs, 50, 1e-20);
    let mut ax = vec![0.0; 6];
    apply(&x, &mut ax);
    assert!(rel_err(&ax, &rhs) < 1e-9);
}

#[test]
fn gae_bootstraps_truncation_but_not_termination() {
    // Two 2-step episodes, rewards 1; values 0.5 everywhere; bootstrap 10.
    let data = Samples {
        inputs: DMatrix::zeros(4, 1),
        actions: DMatrix::zeros(4, 1),
        rewards: vec![1.0; 4],
        episodes: vec![(0, 2), (2, 4)],
        terminated: vec![true, false],
        final_inputs: DMatrix::zeros(2, 1),
    };
    let (g, l) = (0.9, 0.5);
    let (adv, ret) = gae(&data, &[0.5; 4], &[10.0, 10.0], g, l);
    // Terminated: δ₁ = 1 − 0.5, δ₀ = 1 + 0.9·0.5 − 0.5; A₀ = δ₀ + γλ δ₁.
    let d1 = 0.5;
    let d0 = 1.0 + g * 0.5 - 0.5;
    assert!((adv[1] - d1).abs() < 1e-15);
    assert!((adv[0] - (d0 + g * l * d1)).abs() < 1e-15);
    // Truncated: δ₃ = 1 + 0.9·10 − 0.5.
    let d3 = 1.0 + g * 10.0 - 0.5;
    assert!((adv[3] - d3).abs() < 1e-15);
    assert!((adv[2] - (d0 + g * l * d3)).abs() < 1e-15);
    assert!((ret[3] - (d3 + 0.5)).abs() < 1e-15);
}

#[test]
fn config_is_checked_once() {
    assert!(Trpo::new(TrpoConfig::default(), 0).is_ok());
    let bad = TrpoConfig {
        gamma: 1.5,
        ..TrpoConfig::default()
    };
    assert!(matches!(
        Trpo::new(bad, 0),
        Err(TrpoConfigError::OutOfRange { name: "gamma", .. })
    ));
    let bad = TrpoConfig {
        line_search_shrinking_factor: 1.0,
        ..TrpoConfig::default()
    };
    assert!(Trpo::new(bad, 0).is_err());
    for bad in [
        TrpoConfig {
            steps_per_iteration: MAX_STEPS_PER_ITERATION + 1,
            ..TrpoConfig::default()
        },
        TrpoConfig {
            cg_damping: f64::NAN,
            ..TrpoConfig::default()
        },
        TrpoConfig {
            value_hidden: vec![64, MAX_VALUE_WIDTH + 1],
            ..TrpoConfig::default()
        },
    ] {
        let e = bad.check().unwrap_err().to_string();
        assert!(
            ["steps_per_iteration", "cg_damping", "value_hidden"]
                .iter()
                .any(|f| e.contains(f)),
            "{e}"
        );
    }
}

#[test]
fn partial_tables_take_the_defaults_and_unknown_keys_are_named() {
    let c: TrpoConfig = serde_json::from_str(r#"{"gamma": 0.9}"#).unwrap();
    assert_eq!(
        c,
        TrpoConfig {
            gamma: 0.9,
            ..TrpoConfig::default()
        }
    );
    let e = serde_json::from_str::<TrpoConfig>(r#"{"gamam": 0.9}"#).unwrap_err();
    assert!(e.to_string().contains("gamam"), "{e}");
}

#[test]
fn sub_sampled_policy_rows_are_every_kth_step_from_the_first() {
    let n = 7;
    let batch = Samples {
        inputs: DMatrix::from_fn(n, 2, |i, j| (10 * i + j) as f64),
        actions: DMatrix::from_fn(n, 1, |i, _| -(i as f64)),
        rewards: vec![0.0; n],
        episodes: vec![(0, n)],
        terminated: vec![false],
        final_inputs: DMatrix::zeros(1, 2),
    };
    let adv: Vec<f64> = (0..n).map(|i| i as f64 / 10.0).collect();
    let (x, a, d) = batch.policy_rows(adv.clone(), 3);
    assert_eq!(x.nrows(), 3);
    assert_eq!(x.row(2)[0], 60.0);
    assert_eq!(x.row(1)[1], 31.0);
    assert_eq!(a.column(0).as_slice(), &[0.0, -3.0, -6.0]);
    assert_eq!(d, vec![0.0, 0.3, 0.6]);
    let (x, a, d) = batch.policy_rows(adv.clone(), 1);
    assert!(matches!(x, std::borrow::Cow::Borrowed(_)));
    assert_eq!((x.nrows(), a.nrows(), d), (n, n, adv));
}
