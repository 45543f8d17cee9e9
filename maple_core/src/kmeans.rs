//! k-means with k-means++ seeding and best-of-restarts (step 4 of MAPLE:
//! grouping the reward vectors into K groups).
//!
//! Seeding: Arthur, D. & Vassilvitskii, S. (2007). *k-means++: the advantages
//! of careful seeding.* SODA '07, 1027-1035. Iterations: Lloyd's algorithm.
//!
//! Each restart seeds with k-means++ (first centroid uniform, each next one
//! drawn with probability ∝ D², the squared distance to the nearest chosen
//! centroid), then alternates assignment (nearest centroid, ties to the lowest
//! index) and update (cluster means). A cluster left empty is re-seeded at the
//! point farthest from its current centroid. The restart with the lowest
//! inertia wins (ties to the earliest). With unit-normalised inputs, squared
//! Euclidean distance is `2 − 2 cos`, so this is cosine-distance grouping.
//!
//! Everything is a function of the data and the RNG stream: no thread pool, a
//! fixed summation order, so results are bit-identical across runs and
//! machines.

use rand::Rng as _;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::seed::Rng;

/// Unchecked k-means hyperparameters. Defaults: `restarts = 10`,
/// `max_iter = 300`, `tol = 1e-8`; `k` has no default (see [`KMeansConfig::new`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KMeansConfig {
    /// Number of clusters (≥ 1; at most the number of points, checked at fit).
    pub k: usize,
    /// Independent k-means++ restarts; the lowest inertia wins (≥ 1). Default 10.
    pub restarts: usize,
    /// Maximum Lloyd iterations per restart (≥ 1). Default 300.
    pub max_iter: usize,
    /// A restart stops when the summed squared centroid shift of an iteration
    /// is ≤ `tol` (finite, ≥ 0), or when no assignment changes. Default 1e-8.
    pub tol: f64,
}

impl KMeansConfig {
    /// `k` clusters with the default `restarts = 10`, `max_iter = 300`, `tol = 1e-8`.
    pub fn new(k: usize) -> Self {
        Self {
            k,
            restarts: 10,
            max_iter: 300,
            tol: 1e-8,
        }
    }

    /// Validates the hyperparameters once and returns the runnable [`KMeans`].
    ///
    /// # Errors
    /// [`KMeansConfigError`] when `k`, `restarts` or `max_iter` is 0, or `tol`
    /// is negative or not finite.
    pub fn check(&self) -> Result<KMeans, KMeansConfigError> {
        if self.k == 0 {
            return Err(KMeansConfigError::ZeroClusters);
        }
        if self.restarts == 0 {
            return Err(KMeansConfigError::ZeroRestarts);
        }
        if self.max_iter == 0 {
            return Err(KMeansConfigError::ZeroMaxIter);
        }
        if !(self.tol.is_finite() && self.tol >= 0.0) {
            return Err(KMeansConfigError::InvalidTol(self.tol));
        }
        Ok(KMeans { config: *self })
    }
}

/// Why a [`KMeansConfig`] is invalid.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum KMeansConfigError {
    /// `k` must be ≥ 1.
    #[error("k-means needs k >= 1, got 0")]
    ZeroClusters,
    /// `restarts` must be ≥ 1.
    #[error("k-means needs at least 1 restart, got 0")]
    ZeroRestarts,
    /// `max_iter` must be ≥ 1.
    #[error("k-means needs max_iter >= 1, got 0")]
    ZeroMaxIter,
    /// `tol` must be finite and ≥ 0.
    #[error("k-means tol must be finite and >= 0, got {0}")]
    InvalidTol(f64),
}

/// Why fitting or predicting rejected its input.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum KMeansError {
    /// No points were given.
    #[error("k-means needs at least one point, got none")]
    Empty,
    /// The points have zero coordinates.
    #[error("k-means needs points of dimension >= 1, got 0")]
    ZeroDimension,
    /// More clusters than points.
    #[error("k-means with k = {k} needs at least {k} points, got {n}")]
    TooManyClusters {
        /// Requested clusters.
        k: usize,
        /// Points given.
        n: usize,
    },
    /// Point `index` has `len` coordinates where `expected` were required.
    #[error("k-means point {index} has dimension {len}, expected {expected}")]
    DimensionMismatch {
        /// Index of the offending point (0 for [`KMeansModel::predict`]).
        index: usize,
        /// Its dimension.
        len: usize,
        /// The required dimension.
        expected: usize,
    },
    /// Point `index` holds a NaN or infinite coordinate.
    #[error("k-means point {index} has a non-finite coordinate")]
    NonFinite {
        /// Index of the offending point (0 for [`KMeansModel::predict`]).
        index: usize,
    },
}

/// Validated k-means hyperparameters (made by [`KMeansConfig::check`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KMeans {
    config: KMeansConfig,
}

/// A fitted k-means model: k centroids of dimension d.
///
/// Invariants: `k ≥ 1` centroids of equal dimension `d ≥ 1`, all finite;
/// `assignments[i]` is the nearest centroid of training point `i` (ties to the
/// lowest index); `inertia` is the sum of squared distances of the training
/// points to their assigned centroids. Deserialisation checks the invariants
/// it can see (shapes, finiteness, assignment range).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "KMeansModelRaw")]
pub struct KMeansModel {
    centroids: Vec<Vec<f64>>,
    assignments: Vec<usize>,
    inertia: f64,
}

#[derive(Deserialize)]
struct KMeansModelRaw {
    centroids: Vec<Vec<f64>>,
    assignments: Vec<usize>,
    inertia: f64,
}

impl TryFrom<KMeansModelRaw> for KMeansModel {
    type Error = String;

    fn try_from(raw: KMeansModelRaw) -> Result<Self, String> {
        let d = raw.centroids.first().map_or(0, Vec::len);
        if d == 0 {
            return Err("k-means model needs >= 1 centroid of dimension >= 1".into());
        }
        if raw
            .centroids
            .iter()
            .any(|c| c.len() != d || c.iter().any(|x| !x.is_finite()))
        {
            return Err("k-means model centroids are ragged or non-finite".into());
        }
        if raw.assignments.iter().any(|&a| a >= raw.centroids.len()) {
            return Err("k-means model assignment out of range".into());
        }
        Ok(Self {
            centroids: raw.centroids,
            assignments: raw.assignments,
            inertia: raw.inertia,
        })
    }
}

impl KMeans {
    /// The validated hyperparameters.
    pub fn config(&self) -> &KMeansConfig {
        &self.config
    }

    /// Clusters `data` (n points of dimension d) into `k` groups.
    ///
    /// Deterministic given the RNG state: restarts run in order on the one
    /// stream. Every cluster of the result is non-empty when the data hold at
    /// least `k` distinct points (with fewer, duplicate centroids appear and
    /// some clusters stay empty).
    ///
    /// # Errors
    /// [`KMeansError`] when `data` is empty, of dimension 0, ragged,
    /// non-finite, or has fewer than `k` points.
    ///
    /// # Example
    /// ```
    /// use maple_core::kmeans::KMeansConfig;
    ///
    /// let data = vec![vec![0.0, 0.0], vec![0.1, 0.0], vec![5.0, 5.0], vec![5.1, 5.0]];
    /// let kmeans = KMeansConfig::new(2).check()?;
    /// let mut rng = maple_core::seed::rng(42, "kmeans", 0);
    /// let model = kmeans.fit(&data, &mut rng)?;
    /// let a = model.assignments();
    /// assert_eq!(a[0], a[1]);
    /// assert_eq!(a[2], a[3]);
    /// assert_ne!(a[0], a[2]);
    /// assert_eq!(model.predict(&[4.9, 5.2])?, a[2]);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn fit(&self, data: &[Vec<f64>], rng: &mut Rng) -> Result<KMeansModel, KMeansError> {
        validate(data)?;
        let (n, k) = (data.len(), self.config.k);
        if k > n {
            return Err(KMeansError::TooManyClusters { k, n });
        }
        let mut best: Option<KMeansModel> = None;
        for _ in 0..self.config.restarts {
            let model = self.lloyd(data, plus_plus(data, k, rng));
            if best.as_ref().is_none_or(|b| model.inertia < b.inertia) {
                best = Some(model);
            }
        }
        // restarts ≥ 1 (checked), so at least one model was stored.
        best.ok_or(KMeansError::Empty)
    }

    /// Lloyd iterations from the given centroids; returns the final model.
    fn lloyd(&self, data: &[Vec<f64>], mut centroids: Vec<Vec<f64>>) -> KMeansModel {
        let (k, d) = (centroids.len(), data[0].len());
        let mut assignments = vec![usize::MAX; data.len()];
        for _ in 0..self.config.max_iter {
            // Assignment step.
            let mut changed = false;
            let mut dist = Vec::with_capacity(data.len());
            for (x, a) in data.iter().zip(assignments.iter_mut()) {
                let (c, d2) = nearest(&centroids, x);
                changed |= *a != c;
                *a = c;
                dist.push(d2);
            }
            if !changed {
                break;
            }
            // Update step: means, in point order.
            let mut sums = vec![vec![0.0; d]; k];
            let mut counts = vec![0usize; k];
            for (x, &a) in data.iter().zip(&assignments) {
                counts[a] += 1;
                for (s, xi) in sums[a].iter_mut().zip(x) {
                    *s += xi;
                }
            }
            let mut shift = 0.0;
            for c in 0..k {
                let new = if counts[c] > 0 {
                    sums[c].iter().map(|s| s / counts[c] as f64).collect()
                } else {
                    // Empty cluster: re-seed at the point farthest from its
                    // centroid (ties to the lowest index), then mark it so a
                    // second empty cluster takes a different point.
                    let far = argmax(&dist);
                    dist[far] = f64::NEG_INFINITY;
                    data[far].clone()
                };
                shift += sq_dist(&centroids[c], &new);
                centroids[c] = new;
            }
            if shift <= self.config.tol {
                break;
            }
        }
        // Final assignment against the returned centroids, so the invariants
        // (nearest centroid, inertia) hold exactly.
        let mut inertia = 0.0;
        for (x, a) in data.iter().zip(assignments.iter_mut()) {
            let (c, d2) = nearest(&centroids, x);
            *a = c;
            inertia += d2;
        }
        KMeansModel {
            centroids,
            assignments,
            inertia,
        }
    }
}

impl KMeansModel {
    /// The k centroids, each of dimension d.
    pub fn centroids(&self) -> &[Vec<f64>] {
        &self.centroids
    }

    /// The cluster of every training point, in input order.
    pub fn assignments(&self) -> &[usize] {
        &self.assignments
    }

    /// Sum of squared distances of the training points to their centroids.
    pub fn inertia(&self) -> f64 {
        self.inertia
    }

    /// Number of clusters k.
    pub fn k(&self) -> usize {
        self.centroids.len()
    }

    /// Dimension d of the points.
    pub fn dim(&self) -> usize {
        // k ≥ 1 is an invariant of fit and of deserialisation, so [0] exists.
        self.centroids[0].len()
    }

    /// The nearest centroid of `point` (ties to the lowest index).
    ///
    /// # Errors
    /// [`KMeansError::DimensionMismatch`] or [`KMeansError::NonFinite`].
    pub fn predict(&self, point: &[f64]) -> Result<usize, KMeansError> {
        if point.len() != self.dim() {
            return Err(KMeansError::DimensionMismatch {
                index: 0,
                len: point.len(),
                expected: self.dim(),
            });
        }
        if point.iter().any(|x| !x.is_finite()) {
            return Err(KMeansError::NonFinite { index: 0 });
        }
        Ok(nearest(&self.centroids, point).0)
    }
}

/// k-means++ seeding: the first centroid uniform, the next ones ∝ D².
fn plus_plus(data: &[Vec<f64>], k: usize, rng: &mut Rng) -> Vec<Vec<f64>> {
    let n = data.len();
    let first = rng.random_range(0..n);
    let mut centroids = vec![data[first].clone()];
    let mut d2: Vec<f64> = data.iter().map(|x| sq_dist(x, &data[first])).collect();
    while centroids.len() < k {
        let total: f64 = d2.iter().sum();
        let u = rng.random::<f64>();
        let next = if total > 0.0 {
            // Inverse CDF; never a point with D² = 0 (already a centroid).
            let target = u * total;
            let mut acc = 0.0;
            let mut pick = None;
            for (i, &w) in d2.iter().enumerate() {
                acc += w;
                if w > 0.0 {
                    pick = Some(i);
                    if acc > target {
                        break;
                    }
                }
            }
            // total > 0 means some w > 0, so `pick` is set.
            pick.unwrap_or(0)
        } else {
            // Fewer distinct points than k: every point is already a centroid.
            ((u * n as f64) as usize).min(n - 1)
        };
        for (x, dd) in data.iter().zip(d2.iter_mut()) {
            *dd = dd.min(sq_dist(x, &data[next]));
        }
        centroids.push(data[next].clone());
    }
    centroids
}

/// Index and squared distance of the nearest centroid (ties to the lowest index).
fn nearest(centroids: &[Vec<f64>], x: &[f64]) -> (usize, f64) {
    let mut best = (0, f64::INFINITY);
    for (c, cent) in centroids.iter().enumerate() {
        let d2 = sq_dist(cent, x);
        if d2 < best.1 {
            best = (c, d2);
        }
    }
    best
}

fn argmax(v: &[f64]) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate() {
        if x > v[best] {
            best = i;
        }
    }
    best
}

fn sq_dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

fn validate(data: &[Vec<f64>]) -> Result<(), KMeansError> {
    let expected = data.first().ok_or(KMeansError::Empty)?.len();
    if expected == 0 {
        return Err(KMeansError::ZeroDimension);
    }
    for (index, x) in data.iter().enumerate() {
        if x.len() != expected {
            return Err(KMeansError::DimensionMismatch {
                index,
                len: x.len(),
                expected,
            });
        }
        if x.iter().any(|v| !v.is_finite()) {
            return Err(KMeansError::NonFinite { index });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// Three Gaussian blobs (σ = 0.3) of 30 points around far-apart centres.
    fn blobs(rng: &mut Rng) -> (Vec<Vec<f64>>, Vec<usize>) {
        let centres = [[0.0, 0.0, 0.0], [5.0, 5.0, 0.0], [-5.0, 5.0, 3.0]];
        let noise = Normal::new(0.0, 0.3).expect("valid sigma");
        let mut x = Vec::new();
        let mut y = Vec::new();
        for i in 0..30 {
            let c = i % 3;
            x.push(centres[c].iter().map(|m| m + noise.sample(rng)).collect());
            y.push(c);
        }
        (x, y)
    }

    /// True when the two labelings define the same partition.
    fn same_partition(a: &[usize], b: &[usize]) -> bool {
        (0..a.len()).all(|i| (0..a.len()).all(|j| (a[i] == a[j]) == (b[i] == b[j])))
    }

    #[test]
    fn config_errors() {
        assert_eq!(
            KMeansConfig::new(0).check(),
            Err(KMeansConfigError::ZeroClusters)
        );
        let c = KMeansConfig::new(2);
        assert_eq!(
            KMeansConfig { restarts: 0, ..c }.check(),
            Err(KMeansConfigError::ZeroRestarts)
        );
        assert_eq!(
            KMeansConfig { max_iter: 0, ..c }.check(),
            Err(KMeansConfigError::ZeroMaxIter)
        );
        assert_eq!(
            KMeansConfig { tol: -1.0, ..c }.check(),
            Err(KMeansConfigError::InvalidTol(-1.0))
        );
        assert_eq!(c.restarts, 10);
        assert_eq!(c.max_iter, 300);
        assert_eq!(c.tol, 1e-8);
    }

    #[test]
    fn input_errors() {
        let km = KMeansConfig::new(3).check().expect("valid");
        let mut rng = Rng::seed_from_u64(0);
        assert_eq!(km.fit(&[], &mut rng), Err(KMeansError::Empty));
        assert_eq!(
            km.fit(&[vec![1.0], vec![2.0]], &mut rng),
            Err(KMeansError::TooManyClusters { k: 3, n: 2 })
        );
        assert_eq!(
            km.fit(&[vec![1.0], vec![2.0, 1.0], vec![3.0]], &mut rng),
            Err(KMeansError::DimensionMismatch {
                index: 1,
                len: 2,
                expected: 1
            })
        );
        assert_eq!(
            km.fit(&[vec![1.0], vec![f64::INFINITY], vec![3.0]], &mut rng),
            Err(KMeansError::NonFinite { index: 1 })
        );
        assert_eq!(
            km.fit(&[vec![], vec![], vec![]], &mut rng),
            Err(KMeansError::ZeroDimension)
        );
    }

    #[test]
    fn recovers_three_blobs() {
        let (x, y) = blobs(&mut Rng::seed_from_u64(1));
        let model = KMeansConfig::new(3)
            .check()
            .expect("valid")
            .fit(&x, &mut Rng::seed_from_u64(2))
            .expect("ok");
        assert!(same_partition(model.assignments(), &y));
        // Inertia ≈ n · d · σ² = 30 · 3 · 0.09 = 8.1 (less the fitted means).
        assert!(model.inertia() < 15.0, "{}", model.inertia());
        // Predict agrees with the training assignments and with new points.
        for (xi, &a) in x.iter().zip(model.assignments()) {
            assert_eq!(model.predict(xi).expect("ok"), a);
        }
        let a0 = model.assignments()[0];
        assert_eq!(model.predict(&[0.2, -0.1, 0.1]).expect("ok"), a0);
        assert!(matches!(
            model.predict(&[0.0]),
            Err(KMeansError::DimensionMismatch { .. })
        ));
    }

    #[test]
    fn single_restart_from_every_seed_is_a_local_optimum_and_best_of_ten_is_global() {
        let (x, y) = blobs(&mut Rng::seed_from_u64(3));
        let km = KMeansConfig::new(3).check().expect("valid");
        let best = km.fit(&x, &mut Rng::seed_from_u64(4)).expect("ok");
        for seed in 0..20 {
            let one = KMeansConfig {
                restarts: 1,
                ..KMeansConfig::new(3)
            }
            .check()
            .expect("valid")
            .fit(&x, &mut Rng::seed_from_u64(seed))
            .expect("ok");
            assert!(best.inertia() <= one.inertia());
        }
        assert!(same_partition(best.assignments(), &y));
    }

    #[test]
    fn deterministic_given_the_seed() {
        let (x, _) = blobs(&mut Rng::seed_from_u64(5));
        let km = KMeansConfig::new(4).check().expect("valid");
        let a = km
            .fit(&x, &mut crate::seed::rng(9, "kmeans", 0))
            .expect("ok");
        let b = km
            .fit(&x, &mut crate::seed::rng(9, "kmeans", 0))
            .expect("ok");
        assert_eq!(a, b);
        assert_eq!(a.inertia().to_bits(), b.inertia().to_bits());
    }

    #[test]
    fn k_equals_n_puts_every_point_alone() {
        let x = vec![vec![0.0], vec![1.0], vec![3.0], vec![7.0]];
        let m = KMeansConfig::new(4)
            .check()
            .expect("valid")
            .fit(&x, &mut Rng::seed_from_u64(6))
            .expect("ok");
        assert_eq!(m.inertia(), 0.0);
        let mut a = m.assignments().to_vec();
        a.sort_unstable();
        assert_eq!(a, vec![0, 1, 2, 3]);
    }

    #[test]
    fn duplicates_fewer_distinct_than_k() {
        // Two distinct points, k = 3: no panic, inertia 0.
        let x = vec![vec![1.0], vec![1.0], vec![2.0], vec![2.0]];
        let m = KMeansConfig::new(3)
            .check()
            .expect("valid")
            .fit(&x, &mut Rng::seed_from_u64(7))
            .expect("ok");
        assert_eq!(m.inertia(), 0.0);
        assert_eq!(m.k(), 3);
    }

    #[test]
    fn empty_cluster_is_reseeded_at_the_farthest_point() {
        // Start with two centroids on the left; the second gets no points
        // (tie goes to centroid 0), so it must jump to the farthest point (10).
        let x = vec![vec![0.0], vec![1.0], vec![10.0]];
        let km = KMeansConfig::new(2).check().expect("valid");
        let m = km.lloyd(&x, vec![vec![0.0], vec![0.0]]);
        assert_eq!(m.assignments()[0], m.assignments()[1]);
        assert_ne!(m.assignments()[0], m.assignments()[2]);
        assert!((m.inertia() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn serde_round_trip() {
        let (x, _) = blobs(&mut Rng::seed_from_u64(8));
        let m = KMeansConfig::new(3)
            .check()
            .expect("valid")
            .fit(&x, &mut Rng::seed_from_u64(9))
            .expect("ok");
        let json = serde_json::to_string(&m).expect("serialize");
        let back: KMeansModel = serde_json::from_str(&json).expect("deserialize");
        for xi in &x {
            assert_eq!(m.predict(xi), back.predict(xi));
        }
        let bad = r#"{"centroids":[[1.0],[2.0,3.0]],"assignments":[],"inertia":0.0}"#;
        assert!(serde_json::from_str::<KMeansModel>(bad).is_err());
    }
}
