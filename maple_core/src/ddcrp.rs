//! The number of groups K by the distance-dependent Chinese restaurant process
//! (step 3 of MAPLE).
//!
//! Blei, D. M. & Frazier, P. I. (2011). *Distance dependent Chinese restaurant
//! processes.* JMLR 12, 2461-2488. MAPLE uses the prior only, with the
//! exponential decay `f(d) = exp(-d / ρ)` and symmetric (non-sequential)
//! distances between normalised reward vectors.
//!
//! Each task (customer) `i` draws one link `c_i` independently:
//! `p(c_i = j) ∝ exp(-‖v_i − v_j‖₂ / ρ)` for `j ≠ i` and `p(c_i = i) ∝ α`.
//! The tables are the connected components of the link graph with the link
//! direction ignored (union-find over the edges `(i, c_i)`). The estimate of K
//! is the rounded mean table count over `samples` independent draws.
//!
//! Because the distances are not sequential, a table need not contain a
//! self-link: every component of this functional graph holds exactly one cycle
//! (a self-link or a 2-, 3-, ... cycle), so #tables = #cycles. A consequence
//! worth knowing: even a perfectly tight group of `g` identical vectors splits
//! into more than one table on average (about 1.29 tables for `g = 10` with the
//! paper's α = 0.05), so K can exceed the number of visible clusters when groups
//! are large. This is the method as the paper defines it; the tests check the
//! exact expectation.

use rand::Rng as _;
use thiserror::Error;

use crate::seed::Rng;

/// Unchecked dd-CRP hyperparameters. Defaults are the paper's:
/// `alpha = 0.05`, `rho = 0.1`, `samples = 500`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
// Every table: missing keys take their defaults, unknown keys are refused.
#[serde(default, deny_unknown_fields)]
pub struct DdCrpConfig {
    /// Self-link weight α (> 0, finite). Larger α gives more tables. Default 0.05.
    pub alpha: f64,
    /// Decay scale ρ of `exp(-d / ρ)` (> 0, finite). Smaller ρ gives more tables. Default 0.1.
    pub rho: f64,
    /// Number S of independent link draws averaged (≥ 1). Default 500.
    pub samples: usize,
}

impl Default for DdCrpConfig {
    fn default() -> Self {
        Self {
            alpha: 0.05,
            rho: 0.1,
            samples: 500,
        }
    }
}

/// Why a [`DdCrpConfig`] is invalid.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DdCrpConfigError {
    /// α must be finite and > 0.
    #[error("dd-CRP alpha must be finite and > 0, got {0}")]
    InvalidAlpha(f64),
    /// ρ must be finite and > 0.
    #[error("dd-CRP rho must be finite and > 0, got {0}")]
    InvalidRho(f64),
    /// At least one sample is needed.
    #[error("dd-CRP needs at least 1 sample, got 0")]
    ZeroSamples,
}

/// Why [`DdCrp::estimate`] rejected its input.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DdCrpError {
    /// No vectors were given.
    #[error("dd-CRP needs at least one vector, got none")]
    Empty,
    /// Vector `index` has `len` entries where vector 0 has `expected`.
    #[error("dd-CRP vector {index} has length {len}, expected {expected}")]
    RaggedVectors {
        /// Index of the offending vector.
        index: usize,
        /// Its length.
        len: usize,
        /// The length of vector 0.
        expected: usize,
    },
    /// Vector `index` holds a NaN or infinite entry.
    #[error("dd-CRP vector {index} has a non-finite entry")]
    NonFinite {
        /// Index of the offending vector.
        index: usize,
    },
}

impl DdCrpConfig {
    /// Validates the hyperparameters once and returns the runnable [`DdCrp`].
    ///
    /// # Errors
    /// [`DdCrpConfigError`] when α or ρ is not finite and positive, or
    /// `samples == 0`.
    pub fn check(&self) -> Result<DdCrp, DdCrpConfigError> {
        if !(self.alpha.is_finite() && self.alpha > 0.0) {
            return Err(DdCrpConfigError::InvalidAlpha(self.alpha));
        }
        if !(self.rho.is_finite() && self.rho > 0.0) {
            return Err(DdCrpConfigError::InvalidRho(self.rho));
        }
        if self.samples == 0 {
            return Err(DdCrpConfigError::ZeroSamples);
        }
        Ok(DdCrp { config: *self })
    }
}

/// Validated dd-CRP hyperparameters (made by [`DdCrpConfig::check`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DdCrp {
    config: DdCrpConfig,
}

/// The result of [`DdCrp::estimate`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DdCrpEstimate {
    /// K = `mean_tables` rounded half away from zero; always ≥ 1 and ≤ n.
    pub k: usize,
    /// Mean table count over the samples (an estimate of E[#tables]).
    pub mean_tables: f64,
    /// The table count of every sample, in draw order (`samples` entries).
    pub table_counts: Vec<usize>,
}

impl DdCrp {
    /// The validated hyperparameters.
    pub fn config(&self) -> &DdCrpConfig {
        &self.config
    }

    /// Estimates the number of groups of `vectors` (n vectors of equal length d,
    /// usually unit-normalised reward vectors).
    ///
    /// Draws `samples` link configurations from `rng` (consumed in a fixed
    /// order: sample by sample, customer by customer, one `f64` each), so the
    /// result is a pure function of the inputs and the RNG state. Cost:
    /// O(n² d) for the link probabilities plus O(samples · n log n).
    ///
    /// # Errors
    /// [`DdCrpError`] when `vectors` is empty, ragged or holds a NaN/infinity.
    ///
    /// # Example
    /// ```
    /// use maple_core::ddcrp::DdCrpConfig;
    ///
    /// // Two tight, far-apart groups of 4 unit vectors.
    /// let mut v = vec![vec![1.0, 0.0]; 4];
    /// v.extend(vec![vec![-1.0, 0.0]; 4]);
    /// let ddcrp = DdCrpConfig::default().check()?;
    /// let mut rng = maple_core::seed::rng(42, "ddcrp", 0);
    /// let est = ddcrp.estimate(&v, &mut rng)?;
    /// assert_eq!(est.k, 2);
    /// assert_eq!(est.table_counts.len(), 500);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn estimate(
        &self,
        vectors: &[Vec<f64>],
        rng: &mut Rng,
    ) -> Result<DdCrpEstimate, DdCrpError> {
        validate(vectors)?;
        let cumulative = self.link_cumulative(vectors);
        let n = vectors.len();
        let mut table_counts = Vec::with_capacity(self.config.samples);
        let mut uf = UnionFind::new(n);
        for _ in 0..self.config.samples {
            uf.reset();
            for (i, row) in cumulative.iter().enumerate() {
                let j = sample_row(row, rng.random::<f64>());
                uf.union(i, j);
            }
            table_counts.push(uf.components());
        }
        // Sum of at most `samples` counts ≤ n each: exact in f64 for any
        // realistic size.
        let total: usize = table_counts.iter().sum();
        let mean_tables = total as f64 / table_counts.len() as f64;
        let k = (mean_tables.round() as usize).clamp(1, n);
        Ok(DdCrpEstimate {
            k,
            mean_tables,
            table_counts,
        })
    }

    /// The normalised link probabilities `p[i][j]` (each row sums to 1).
    ///
    /// Computed in log space: `log w_ij = -‖v_i − v_j‖₂ / ρ` (j ≠ i) and
    /// `log w_ii = ln α`. Subtracting the row maximum before exponentiating
    /// makes the largest weight of every row exactly 1, so a row can never
    /// underflow to all zeros when ρ is tiny (naively `exp(-d/ρ)` is 0.0 for
    /// `d/ρ > 745`), and the ratios between the surviving weights stay exact.
    fn link_probabilities(&self, vectors: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let n = vectors.len();
        let ln_alpha = self.config.alpha.ln();
        let mut probs = Vec::with_capacity(n);
        for (i, vi) in vectors.iter().enumerate() {
            let mut logw: Vec<f64> = vectors
                .iter()
                .enumerate()
                .map(|(j, vj)| {
                    if i == j {
                        ln_alpha
                    } else {
                        -euclidean(vi, vj) / self.config.rho
                    }
                })
                .collect();
            let max = logw.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let mut sum = 0.0;
            for lw in &mut logw {
                *lw = (*lw - max).exp();
                sum += *lw;
            }
            // sum ≥ 1 because the maximal entry became exp(0) = 1.
            for w in &mut logw {
                *w /= sum;
            }
            probs.push(logw);
        }
        probs
    }

    /// Cumulative link probabilities per row, for inverse-CDF sampling.
    fn link_cumulative(&self, vectors: &[Vec<f64>]) -> Vec<Vec<f64>> {
        self.link_probabilities(vectors)
            .into_iter()
            .map(|row| {
                let mut acc = 0.0;
                row.into_iter()
                    .map(|p| {
                        acc += p;
                        acc
                    })
                    .collect()
            })
            .collect()
    }
}

/// Inverse-CDF draw from one cumulative row with `u ∈ [0, 1)`.
///
/// Picks the first `j` with `cum[j] > u · cum[n-1]`, which never selects a
/// zero-probability entry; if rounding pushes the target past the last
/// increment, the last entry with positive probability is taken.
fn sample_row(cum: &[f64], u: f64) -> usize {
    // Rows have n ≥ 1 entries (validated input), so the index exists.
    let total = cum[cum.len() - 1];
    let target = u * total;
    let j = cum.partition_point(|&c| c <= target);
    if j < cum.len() {
        return j;
    }
    // Last index whose cumulative value increased (has positive probability);
    // index 0 if only it is positive.
    (1..cum.len())
        .rev()
        .find(|&j| cum[j] > cum[j - 1])
        .unwrap_or(0)
}

fn euclidean(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

fn validate(vectors: &[Vec<f64>]) -> Result<(), DdCrpError> {
    let first = vectors.first().ok_or(DdCrpError::Empty)?;
    let expected = first.len();
    for (index, v) in vectors.iter().enumerate() {
        if v.len() != expected {
            return Err(DdCrpError::RaggedVectors {
                index,
                len: v.len(),
                expected,
            });
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(DdCrpError::NonFinite { index });
        }
    }
    Ok(())
}

/// Disjoint sets with path halving and union by size.
struct UnionFind {
    parent: Vec<usize>,
    size: Vec<usize>,
    components: usize,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        Self {
            parent: (0..n).collect(),
            size: vec![1; n],
            components: n,
        }
    }

    fn reset(&mut self) {
        for (i, p) in self.parent.iter_mut().enumerate() {
            *p = i;
        }
        self.size.fill(1);
        self.components = self.parent.len();
    }

    fn find(&mut self, mut x: usize) -> usize {
        while self.parent[x] != x {
            self.parent[x] = self.parent[self.parent[x]];
            x = self.parent[x];
        }
        x
    }

    fn union(&mut self, a: usize, b: usize) {
        let (mut ra, mut rb) = (self.find(a), self.find(b));
        if ra == rb {
            return;
        }
        if self.size[ra] < self.size[rb] {
            std::mem::swap(&mut ra, &mut rb);
        }
        self.parent[rb] = ra;
        self.size[ra] += self.size[rb];
        self.components -= 1;
    }

    fn components(&self) -> usize {
        self.components
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn ddcrp(alpha: f64, rho: f64, samples: usize) -> DdCrp {
        DdCrpConfig {
            alpha,
            rho,
            samples,
        }
        .check()
        .expect("valid config")
    }

    /// E[#tables] for one group of `g` identical vectors (all off-diagonal
    /// weights 1): E[#cycles] = g·s + Σ_{k≥2} (g)_k / k · q^k with
    /// s = α/(α+g−1), q = 1/(α+g−1) ((g)_k the falling factorial: the k-cycles
    /// through k chosen customers in a chosen cyclic order).
    fn expected_tables_identical(g: usize, alpha: f64) -> f64 {
        let denom = alpha + (g as f64 - 1.0);
        let (s, q) = (alpha / denom, 1.0 / denom);
        let mut e = g as f64 * s;
        let mut falling = g as f64; // (g)_1
        for k in 2..=g {
            falling *= (g - k + 1) as f64;
            e += falling / k as f64 * q.powi(k as i32);
        }
        e
    }

    /// Exact E[#tables] by enumerating all n^n link configurations.
    fn expected_tables_enumerated(p: &[Vec<f64>]) -> f64 {
        let n = p.len();
        let total = n.pow(n as u32);
        let mut e = 0.0;
        for code in 0..total {
            let mut c = code;
            let mut prob = 1.0;
            let mut uf = UnionFind::new(n);
            for (i, row) in p.iter().enumerate() {
                let j = c % n;
                c /= n;
                prob *= row[j];
                uf.union(i, j);
            }
            e += prob * uf.components() as f64;
        }
        e
    }

    fn mean_and_se(counts: &[usize]) -> (f64, f64) {
        let s = counts.len() as f64;
        let mean = counts.iter().sum::<usize>() as f64 / s;
        let var = counts
            .iter()
            .map(|&c| (c as f64 - mean).powi(2))
            .sum::<f64>()
            / (s - 1.0);
        (mean, (var / s).sqrt())
    }

    /// `g` unit vectors within ~1e-4 of angle `theta`.
    fn tight_group(theta: f64, g: usize, rng: &mut Rng) -> Vec<Vec<f64>> {
        (0..g)
            .map(|_| {
                let t = theta + 1e-4 * (rng.random::<f64>() - 0.5);
                vec![t.cos(), t.sin()]
            })
            .collect()
    }

    #[test]
    fn defaults_are_the_papers() {
        let c = DdCrpConfig::default();
        assert_eq!((c.alpha, c.rho, c.samples), (0.05, 0.1, 500));
    }

    #[test]
    fn config_errors() {
        let bad = |alpha, rho, samples| {
            DdCrpConfig {
                alpha,
                rho,
                samples,
            }
            .check()
        };
        assert_eq!(bad(0.0, 0.1, 1), Err(DdCrpConfigError::InvalidAlpha(0.0)));
        assert!(matches!(
            bad(f64::NAN, 0.1, 1),
            Err(DdCrpConfigError::InvalidAlpha(_))
        ));
        assert_eq!(bad(0.05, -1.0, 1), Err(DdCrpConfigError::InvalidRho(-1.0)));
        assert_eq!(
            bad(0.05, f64::INFINITY, 1),
            Err(DdCrpConfigError::InvalidRho(f64::INFINITY))
        );
        assert_eq!(bad(0.05, 0.1, 0), Err(DdCrpConfigError::ZeroSamples));
    }

    #[test]
    fn input_errors() {
        let d = DdCrpConfig::default().check().expect("valid");
        let mut rng = Rng::seed_from_u64(0);
        assert_eq!(d.estimate(&[], &mut rng), Err(DdCrpError::Empty));
        assert_eq!(
            d.estimate(&[vec![1.0, 0.0], vec![1.0]], &mut rng),
            Err(DdCrpError::RaggedVectors {
                index: 1,
                len: 1,
                expected: 2
            })
        );
        assert_eq!(
            d.estimate(&[vec![1.0], vec![f64::NAN]], &mut rng),
            Err(DdCrpError::NonFinite { index: 1 })
        );
    }

    #[test]
    fn rows_sum_to_one_even_for_tiny_rho() {
        let v: Vec<Vec<f64>> = (0..5).map(|i| vec![i as f64]).collect();
        for rho in [1e-300, 1e-6, 0.1, 1e6] {
            for row in ddcrp(0.05, rho, 1).link_probabilities(&v) {
                assert!(row.iter().all(|p| p.is_finite() && *p >= 0.0));
                assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            }
        }
        // α itself tiny and ρ tiny: naive weights would all be ~0 or subnormal.
        let p = ddcrp(1e-300, 1e-3, 1).link_probabilities(&v);
        assert!((p[0].iter().sum::<f64>() - 1.0).abs() < 1e-12);
        // Row 0's nearest neighbour (distance 1) dominates: log w = -1000 vs -690.8 for α.
        assert!(p[0][0] > 0.999, "{:?}", p[0]);
    }

    /// Two well-separated groups (distance ≈ 2 between groups: weight
    /// exp(-20) ≈ 2e-9; within a group ≈ 1e-4: weight ≈ 1) of 5 vectors.
    /// Exact expectation: 2 · 1.106 = 2.21 → K = 2.
    #[test]
    fn two_separated_groups_of_five_give_two() {
        let mut data_rng = Rng::seed_from_u64(1);
        let mut v = tight_group(0.0, 5, &mut data_rng);
        v.extend(tight_group(std::f64::consts::PI, 5, &mut data_rng));
        let d = ddcrp(0.05, 0.1, 4000);
        let est = d.estimate(&v, &mut Rng::seed_from_u64(2)).expect("ok");
        let exact = 2.0 * expected_tables_identical(5, 0.05);
        let (mean, se) = mean_and_se(&est.table_counts);
        assert!((exact - 2.2122).abs() < 1e-3, "{exact}");
        assert!((mean - exact).abs() < 4.0 * se + 2e-3, "{mean} vs {exact}");
        assert_eq!(est.mean_tables, mean);
        assert_eq!(est.k, 2);
        // With the paper's S = 500 as well.
        let est500 = DdCrpConfig::default()
            .check()
            .expect("valid")
            .estimate(&v, &mut Rng::seed_from_u64(3))
            .expect("ok");
        assert_eq!(est500.k, 2);
    }

    /// The brief's 10 + 10 case: the math says E[#tables] = 2 · 1.285 = 2.57,
    /// so K = 3, not 2 (2-, 3-, 4-cycles inside a tight group each form a table).
    #[test]
    fn two_separated_groups_of_ten_give_what_the_math_says() {
        let mut data_rng = Rng::seed_from_u64(4);
        let mut v = tight_group(0.0, 10, &mut data_rng);
        v.extend(tight_group(std::f64::consts::PI, 10, &mut data_rng));
        let est = ddcrp(0.05, 0.1, 4000)
            .estimate(&v, &mut Rng::seed_from_u64(5))
            .expect("ok");
        let exact = 2.0 * expected_tables_identical(10, 0.05);
        assert!((exact - 2.5705).abs() < 1e-3, "{exact}");
        let (mean, se) = mean_and_se(&est.table_counts);
        assert!((mean - exact).abs() < 4.0 * se + 2e-3, "{mean} vs {exact}");
        assert_eq!(est.k, 3);
        // Tables never merge across the groups in practice: at most 20, at least 2.
        assert!(est.table_counts.iter().all(|&c| (2..=20).contains(&c)));
    }

    /// All identical: E[#tables] = expected_tables_identical(n) ≈ 1.285 for n = 10 → K = 1.
    #[test]
    fn identical_vectors() {
        let v = vec![vec![0.6, 0.8]; 10];
        let est = ddcrp(0.05, 0.1, 4000)
            .estimate(&v, &mut Rng::seed_from_u64(6))
            .expect("ok");
        let exact = expected_tables_identical(10, 0.05);
        let (mean, se) = mean_and_se(&est.table_counts);
        assert!((mean - exact).abs() < 4.0 * se + 2e-3, "{mean} vs {exact}");
        assert_eq!(est.k, 1);
    }

    /// ρ → 0: every link to another customer is ~exp(-1/ρ), self-links win → K = n.
    #[test]
    fn tiny_rho_gives_every_customer_alone() {
        let v: Vec<Vec<f64>> = (0..12)
            .map(|i| {
                let t = i as f64 * 0.5;
                vec![t.cos(), t.sin()]
            })
            .collect();
        let est = ddcrp(0.05, 1e-4, 200)
            .estimate(&v, &mut Rng::seed_from_u64(7))
            .expect("ok");
        assert_eq!(est.k, 12);
        assert!(est.table_counts.iter().all(|&c| c == 12));
    }

    /// n = 2: two tables iff both self-link, P = (α/(α+w))², so E = 1 + P.
    #[test]
    fn two_customers_exact() {
        let (alpha, rho) = (0.5, 1.0);
        let v = vec![vec![0.0, 0.0], vec![0.3, 0.4]]; // distance 0.5
        let w = (-0.5f64 / rho).exp();
        let p_two = (alpha / (alpha + w)).powi(2);
        let samples = 20_000;
        let est = ddcrp(alpha, rho, samples)
            .estimate(&v, &mut Rng::seed_from_u64(8))
            .expect("ok");
        let se = (p_two * (1.0 - p_two) / samples as f64).sqrt();
        assert!(
            (est.mean_tables - (1.0 + p_two)).abs() < 4.0 * se,
            "{} vs {}",
            est.mean_tables,
            1.0 + p_two
        );
        assert_eq!(est.k, 1);
    }

    /// n = 4 with unequal distances: the sample mean matches the exact
    /// expectation obtained by enumerating all 4^4 link configurations.
    #[test]
    fn four_customers_match_enumeration() {
        let v = vec![vec![0.0], vec![0.05], vec![0.3], vec![0.32]];
        let d = ddcrp(0.1, 0.1, 40_000);
        let exact = expected_tables_enumerated(&d.link_probabilities(&v));
        let est = d.estimate(&v, &mut Rng::seed_from_u64(9)).expect("ok");
        let (mean, se) = mean_and_se(&est.table_counts);
        assert!((mean - exact).abs() < 4.0 * se, "{mean} vs {exact}");
        // The enumeration agrees with the closed form when all weights are equal.
        let same = vec![vec![1.0]; 4];
        let p = d.link_probabilities(&same);
        let closed = expected_tables_identical(4, 0.1);
        assert!((expected_tables_enumerated(&p) - closed).abs() < 1e-12);
    }

    #[test]
    fn single_vector_is_one_table() {
        let est = DdCrpConfig::default()
            .check()
            .expect("valid")
            .estimate(&[vec![1.0, 2.0]], &mut Rng::seed_from_u64(0))
            .expect("ok");
        assert_eq!(est.k, 1);
        assert!(est.table_counts.iter().all(|&c| c == 1));
    }

    #[test]
    fn deterministic_given_the_seed() {
        let v: Vec<Vec<f64>> = (0..15)
            .map(|i| {
                let t = i as f64 * 0.07;
                vec![t.cos(), t.sin()]
            })
            .collect();
        let d = DdCrpConfig::default().check().expect("valid");
        let a = d.estimate(&v, &mut crate::seed::rng(11, "ddcrp", 0));
        let b = d.estimate(&v, &mut crate::seed::rng(11, "ddcrp", 0));
        let c = d.estimate(&v, &mut crate::seed::rng(11, "ddcrp", 1));
        assert_eq!(a, b);
        assert_ne!(a.expect("ok").table_counts, c.expect("ok").table_counts);
    }

    #[test]
    fn sample_row_never_picks_zero_probability() {
        let cum = [0.0, 0.5, 0.5, 1.0, 1.0];
        assert_eq!(sample_row(&cum, 0.0), 1);
        assert_eq!(sample_row(&cum, 0.4999), 1);
        assert_eq!(sample_row(&cum, 0.5), 3);
        assert_eq!(sample_row(&cum, 1.0), 3); // past the end: last positive entry
    }
}
