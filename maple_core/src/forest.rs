//! Random-forest group classifier Ψ (step 5 of MAPLE): task feature → group id.
//!
//! Breiman, L. (2001). *Random forests.* Machine Learning 45(1), 5-32; CART
//! trees with Gini impurity (Breiman, Friedman, Olshen & Stone, 1984). The
//! defaults follow scikit-learn's `RandomForestClassifier`: 100 trees, ⌊√d⌋
//! candidate features per split, bootstrap samples of size n, grow until pure
//! (`min_samples_split = 2`, no depth limit), and **soft voting**: the forest's
//! class probabilities are the mean of the trees' leaf class fractions, and the
//! prediction is their argmax (ties to the lowest class id).
//!
//! Why our own and not a crate: smartcore 0.7's `RandomForestClassifier`
//! predicts by hard majority vote (one vote per tree), not by averaging leaf
//! fractions, and brings 35 crates; linfa-ensemble has no serde and breaks vote
//! ties in hash order. This file (~350 lines of code) gives soft voting, serde and bit-exact
//! determinism from our RNG.
//!
//! Details, as scikit-learn does them:
//! - at each node a random subset of `max_features` features is searched;
//!   features constant within the node do not count towards that number, and
//!   the search goes on through further random features until that many
//!   non-constant ones were tried or none are left;
//! - thresholds are midpoints of consecutive distinct sorted values; `x[f] ≤ t`
//!   goes left;
//! - the best split is taken even when it does not lower the impurity (a node
//!   stops only when pure, too small, at `max_depth`, or constant in every
//!   feature), which is what lets a forest learn XOR-like labels;
//! - leaf class fractions count bootstrap duplicates (they are sample weights).
//!
//! Leaves store integer class counts, so a saved model's probabilities are
//! exact after any serde round trip.
//!
//! Determinism: each tree gets its own ChaCha8 stream seeded by one `u64`
//! drawn from the caller's RNG in tree order, so a model is a pure function of
//! the data, the config and the RNG state (and trees could be grown in
//! parallel without changing it).

use rand::{Rng as _, SeedableRng};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::seed::Rng;

/// How many candidate features each split searches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum MaxFeatures {
    /// ⌊√d⌋, at least 1 (the default, as in scikit-learn's classifier).
    #[default]
    Sqrt,
    /// All d features (bagged trees, no feature subsampling).
    All,
    /// A fixed number (≥ 1); more than d means d.
    Fixed(usize),
}

impl MaxFeatures {
    /// The number of features searched per split for `d` features (1 ≤ m ≤ d for d ≥ 1).
    pub fn resolve(self, d: usize) -> usize {
        let m = match self {
            MaxFeatures::Sqrt => (d as f64).sqrt().floor() as usize,
            MaxFeatures::All => d,
            MaxFeatures::Fixed(m) => m,
        };
        m.clamp(1, d.max(1))
    }
}

/// Unchecked random-forest hyperparameters. Defaults (scikit-learn's):
/// `n_trees = 100`, `max_features = Sqrt`, `bootstrap = true`,
/// `min_samples_split = 2`, `max_depth = None`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
// Every table: missing keys take their defaults, unknown keys are refused.
#[serde(default, deny_unknown_fields)]
pub struct ForestConfig {
    /// Number of trees (≥ 1). Default 100.
    pub n_trees: usize,
    /// Candidate features per split. Default [`MaxFeatures::Sqrt`].
    pub max_features: MaxFeatures,
    /// Grow each tree on a bootstrap sample of size n (else on all samples). Default true.
    pub bootstrap: bool,
    /// A node with fewer samples (counting bootstrap duplicates) becomes a leaf (≥ 2). Default 2.
    pub min_samples_split: usize,
    /// Depth limit (root at depth 0; `Some(m)` with m ≥ 1), or `None` to grow until pure. Default None.
    pub max_depth: Option<usize>,
}

impl Default for ForestConfig {
    fn default() -> Self {
        Self {
            n_trees: 100,
            max_features: MaxFeatures::Sqrt,
            bootstrap: true,
            min_samples_split: 2,
            max_depth: None,
        }
    }
}

/// Why a [`ForestConfig`] is invalid.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum ForestConfigError {
    /// `n_trees` must be ≥ 1.
    #[error("random forest needs at least 1 tree, got 0")]
    ZeroTrees,
    /// `MaxFeatures::Fixed(0)`.
    #[error("random forest max_features must be >= 1, got 0")]
    ZeroMaxFeatures,
    /// `min_samples_split` must be ≥ 2.
    #[error("random forest min_samples_split must be >= 2, got {0}")]
    MinSamplesSplitTooSmall(usize),
    /// `max_depth = Some(0)`.
    #[error("random forest max_depth must be >= 1 (or None), got 0")]
    ZeroMaxDepth,
}

/// Why fitting or predicting rejected its input.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum ForestError {
    /// No samples were given.
    #[error("random forest needs at least one sample, got none")]
    Empty,
    /// The samples have zero features.
    #[error("random forest needs at least one feature, got 0")]
    NoFeatures,
    /// `x` and `y` differ in length.
    #[error("random forest got {x} feature rows but {y} labels")]
    LengthMismatch {
        /// Rows of `x`.
        x: usize,
        /// Entries of `y`.
        y: usize,
    },
    /// Row `index` has `len` features where `expected` were required.
    #[error("random forest row {index} has {len} features, expected {expected}")]
    DimensionMismatch {
        /// Index of the offending row (0 for a single prediction).
        index: usize,
        /// Its length.
        len: usize,
        /// The required length.
        expected: usize,
    },
    /// Row `index` holds a NaN or infinite feature.
    #[error("random forest row {index} has a non-finite feature")]
    NonFinite {
        /// Index of the offending row (0 for a single prediction).
        index: usize,
    },
}

/// Validated random-forest hyperparameters (made by [`ForestConfig::check`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RandomForest {
    config: ForestConfig,
}

impl ForestConfig {
    /// Validates the hyperparameters once and returns the runnable [`RandomForest`].
    ///
    /// # Errors
    /// [`ForestConfigError`] when `n_trees == 0`, `max_features == Fixed(0)`,
    /// `min_samples_split < 2` or `max_depth == Some(0)`.
    pub fn check(&self) -> Result<RandomForest, ForestConfigError> {
        if self.n_trees == 0 {
            return Err(ForestConfigError::ZeroTrees);
        }
        if self.max_features == MaxFeatures::Fixed(0) {
            return Err(ForestConfigError::ZeroMaxFeatures);
        }
        if self.min_samples_split < 2 {
            return Err(ForestConfigError::MinSamplesSplitTooSmall(
                self.min_samples_split,
            ));
        }
        if self.max_depth == Some(0) {
            return Err(ForestConfigError::ZeroMaxDepth);
        }
        Ok(RandomForest { config: *self })
    }
}

/// One node of a tree. Children always have larger indices than their parent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
enum Node {
    /// `x[feature] <= threshold` goes to `left`, else to `right`.
    Split {
        feature: usize,
        threshold: f64,
        left: usize,
        right: usize,
    },
    /// Class counts of the (bootstrap) samples that reached the leaf
    /// (u32: a node never holds more than n ≤ u32::MAX samples in practice).
    Leaf { counts: Vec<u32> },
}

/// One CART tree; node 0 is the root.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Tree {
    nodes: Vec<Node>,
}

impl Tree {
    /// The leaf class counts reached by `x` (which has the model's dimension).
    fn leaf(&self, x: &[f64]) -> &[u32] {
        let mut i = 0;
        loop {
            match &self.nodes[i] {
                Node::Leaf { counts } => return counts,
                Node::Split {
                    feature,
                    threshold,
                    left,
                    right,
                } => {
                    i = if x[*feature] <= *threshold {
                        *left
                    } else {
                        *right
                    }
                }
            }
        }
    }
}

/// A fitted forest: predicts the group id (0..n_classes) of a feature vector.
///
/// Invariants (checked again on deserialisation, so a corrupt artifact is
/// rejected instead of panicking): ≥ 1 tree; every split names a feature
/// `< n_features`, has a finite threshold and children with larger indices
/// inside the tree; every leaf has `n_classes` counts with a positive sum.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ForestModelRaw")]
pub struct ForestModel {
    n_features: usize,
    n_classes: usize,
    trees: Vec<Tree>,
}

#[derive(Deserialize)]
struct ForestModelRaw {
    n_features: usize,
    n_classes: usize,
    trees: Vec<Tree>,
}

impl TryFrom<ForestModelRaw> for ForestModel {
    type Error = String;

    fn try_from(raw: ForestModelRaw) -> Result<Self, String> {
        if raw.trees.is_empty() || raw.n_features == 0 || raw.n_classes == 0 {
            return Err("forest model needs >= 1 tree, feature and class".into());
        }
        for (t, tree) in raw.trees.iter().enumerate() {
            let len = tree.nodes.len();
            if len == 0 {
                return Err(format!("forest tree {t} has no nodes"));
            }
            for (i, node) in tree.nodes.iter().enumerate() {
                let ok = match node {
                    Node::Split {
                        feature,
                        threshold,
                        left,
                        right,
                    } => {
                        *feature < raw.n_features
                            && threshold.is_finite()
                            && (i + 1..len).contains(left)
                            && (i + 1..len).contains(right)
                    }
                    Node::Leaf { counts } => {
                        counts.len() == raw.n_classes && counts.iter().any(|&c| c > 0)
                    }
                };
                if !ok {
                    return Err(format!("forest tree {t} node {i} is invalid"));
                }
            }
        }
        Ok(Self {
            n_features: raw.n_features,
            n_classes: raw.n_classes,
            trees: raw.trees,
        })
    }
}

impl RandomForest {
    /// The validated hyperparameters.
    pub fn config(&self) -> &ForestConfig {
        &self.config
    }

    /// Fits a forest on `x` (n rows of d features) with labels `y` (group ids;
    /// the model knows `max(y) + 1` classes, absent ids get probability 0).
    ///
    /// With a single class (K = 1) every tree is one leaf and the model always
    /// predicts 0 with probability 1. Deterministic given the RNG state.
    ///
    /// # Errors
    /// [`ForestError`] when `x` is empty, has 0 features, is ragged or
    /// non-finite, or `x.len() != y.len()`.
    ///
    /// # Example
    /// ```
    /// use maple_core::forest::ForestConfig;
    ///
    /// let x = vec![vec![0.0, 1.0], vec![0.2, 0.9], vec![1.0, 0.0], vec![0.9, 0.1]];
    /// let y = vec![0, 0, 1, 1];
    /// let forest = ForestConfig::default().check()?;
    /// let mut rng = maple_core::seed::rng(42, "forest", 0);
    /// let model = forest.fit(&x, &y, &mut rng)?;
    /// assert_eq!(model.predict(&[0.1, 0.95])?, 0);
    /// assert_eq!(model.predict(&[0.95, 0.05])?, 1);
    /// let p = model.predict_proba(&[0.95, 0.05])?;
    /// assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn fit(
        &self,
        x: &[Vec<f64>],
        y: &[usize],
        rng: &mut Rng,
    ) -> Result<ForestModel, ForestError> {
        let d = validate(x)?;
        if x.len() != y.len() {
            return Err(ForestError::LengthMismatch {
                x: x.len(),
                y: y.len(),
            });
        }
        // x is non-empty (validated) and y has the same length.
        let n_classes = y.iter().copied().max().map_or(1, |m| m + 1);
        let builder = Builder {
            x,
            y,
            n_classes,
            mtry: self.config.max_features.resolve(d),
            min_samples_split: self.config.min_samples_split,
            max_depth: self.config.max_depth,
        };
        let trees = (0..self.config.n_trees)
            .map(|_| {
                let mut tree_rng = Rng::seed_from_u64(rng.random::<u64>());
                let n = x.len();
                let samples: Vec<usize> = if self.config.bootstrap {
                    (0..n).map(|_| tree_rng.random_range(0..n)).collect()
                } else {
                    (0..n).collect()
                };
                builder.grow(samples, &mut tree_rng)
            })
            .collect();
        Ok(ForestModel {
            n_features: d,
            n_classes,
            trees,
        })
    }
}

impl ForestModel {
    /// Number of input features d.
    pub fn n_features(&self) -> usize {
        self.n_features
    }

    /// Number of classes K (`max(y) + 1` at fit time).
    pub fn n_classes(&self) -> usize {
        self.n_classes
    }

    /// Number of trees.
    pub fn n_trees(&self) -> usize {
        self.trees.len()
    }

    /// Class probabilities of `x` (K entries summing to 1 up to rounding): the
    /// mean over trees of the leaf class fractions (soft voting).
    ///
    /// # Errors
    /// [`ForestError::DimensionMismatch`] or [`ForestError::NonFinite`].
    pub fn predict_proba(&self, x: &[f64]) -> Result<Vec<f64>, ForestError> {
        if x.len() != self.n_features {
            return Err(ForestError::DimensionMismatch {
                index: 0,
                len: x.len(),
                expected: self.n_features,
            });
        }
        if x.iter().any(|v| !v.is_finite()) {
            return Err(ForestError::NonFinite { index: 0 });
        }
        let mut proba = vec![0.0; self.n_classes];
        for tree in &self.trees {
            let counts = tree.leaf(x);
            let total: f64 = counts.iter().map(|&c| f64::from(c)).sum();
            for (p, &c) in proba.iter_mut().zip(counts) {
                *p += f64::from(c) / total;
            }
        }
        let n_trees = self.trees.len() as f64;
        for p in &mut proba {
            *p /= n_trees;
        }
        Ok(proba)
    }

    /// The group id of `x`: the argmax of [`ForestModel::predict_proba`], ties
    /// to the lowest id.
    ///
    /// # Errors
    /// As [`ForestModel::predict_proba`].
    pub fn predict(&self, x: &[f64]) -> Result<usize, ForestError> {
        let proba = self.predict_proba(x)?;
        let mut best = 0;
        for (k, &p) in proba.iter().enumerate() {
            if p > proba[best] {
                best = k;
            }
        }
        Ok(best)
    }
}

/// Everything a tree needs that is shared by all trees.
struct Builder<'a> {
    x: &'a [Vec<f64>],
    y: &'a [usize],
    n_classes: usize,
    mtry: usize,
    min_samples_split: usize,
    max_depth: Option<usize>,
}

/// The best split found at a node.
struct Split {
    feature: usize,
    threshold: f64,
    /// Weighted impurity n_L·Gini_L + n_R·Gini_R (lower is better).
    impurity: f64,
}

impl Builder<'_> {
    /// Grows one tree on `samples` (indices into x, duplicates allowed),
    /// depth-first with an explicit stack; children get larger indices.
    fn grow(&self, samples: Vec<usize>, rng: &mut Rng) -> Tree {
        let mut nodes = vec![Node::Leaf { counts: Vec::new() }];
        let mut stack = vec![(0usize, samples, 0usize)];
        while let Some((id, samples, depth)) = stack.pop() {
            let counts = self.counts(&samples);
            let pure = counts.iter().filter(|&&c| c > 0).count() <= 1;
            let depth_reached = self.max_depth.is_some_and(|m| depth >= m);
            let split = if pure || depth_reached || samples.len() < self.min_samples_split {
                None
            } else {
                self.best_split(&samples, rng)
            };
            match split {
                None => nodes[id] = Node::Leaf { counts },
                Some(s) => {
                    let (left, right): (Vec<usize>, Vec<usize>) = samples
                        .iter()
                        .partition(|&&i| self.x[i][s.feature] <= s.threshold);
                    let (l, r) = (nodes.len(), nodes.len() + 1);
                    nodes.push(Node::Leaf { counts: Vec::new() });
                    nodes.push(Node::Leaf { counts: Vec::new() });
                    nodes[id] = Node::Split {
                        feature: s.feature,
                        threshold: s.threshold,
                        left: l,
                        right: r,
                    };
                    // Right pushed first so the left subtree is grown first.
                    stack.push((r, right, depth + 1));
                    stack.push((l, left, depth + 1));
                }
            }
        }
        Tree { nodes }
    }

    fn counts(&self, samples: &[usize]) -> Vec<u32> {
        let mut counts = vec![0u32; self.n_classes];
        for &i in samples {
            counts[self.y[i]] += 1;
        }
        counts
    }

    /// Searches random features (without replacement) until `mtry`
    /// non-constant ones were tried; `None` if every feature is constant.
    fn best_split(&self, samples: &[usize], rng: &mut Rng) -> Option<Split> {
        let d = self.x[0].len();
        let mut features: Vec<usize> = (0..d).collect();
        let mut best: Option<Split> = None;
        let mut tried = 0;
        let mut order: Vec<(f64, usize)> = Vec::with_capacity(samples.len());
        for f in 0..d {
            if tried == self.mtry {
                break;
            }
            // Partial Fisher-Yates: features[f] becomes a uniform pick of the rest.
            let j = rng.random_range(f..d);
            features.swap(f, j);
            let feature = features[f];
            order.clear();
            order.extend(samples.iter().map(|&i| (self.x[i][feature], self.y[i])));
            order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            if order[0].0 == order[order.len() - 1].0 {
                continue; // constant here: does not count towards mtry
            }
            tried += 1;
            if let Some(s) = self.best_threshold(feature, &order)
                && best.as_ref().is_none_or(|b| s.impurity < b.impurity)
            {
                best = Some(s);
            }
        }
        best
    }

    /// Best midpoint threshold of one feature; `order` is sorted by value.
    fn best_threshold(&self, feature: usize, order: &[(f64, usize)]) -> Option<Split> {
        let n = order.len();
        let mut right = vec![0u64; self.n_classes];
        for &(_, c) in order {
            right[c] += 1;
        }
        let mut left = vec![0u64; self.n_classes];
        // Σ c² per side, updated incrementally: Gini·n = n − Σc²/n.
        let mut sq_left: u64 = 0;
        let mut sq_right: u64 = right.iter().map(|&c| c * c).sum();
        let mut best: Option<Split> = None;
        for i in 0..n - 1 {
            let c = order[i].1;
            sq_left += 2 * left[c] + 1;
            left[c] += 1;
            sq_right -= 2 * right[c] - 1;
            right[c] -= 1;
            let (a, b) = (order[i].0, order[i + 1].0);
            if a == b {
                continue;
            }
            let (nl, nr) = ((i + 1) as f64, (n - i - 1) as f64);
            let impurity = (nl - sq_left as f64 / nl) + (nr - sq_right as f64 / nr);
            if best.as_ref().is_none_or(|s| impurity < s.impurity) {
                let mid = a + (b - a) / 2.0;
                // If rounding lands on b, b would go left too: use a instead.
                let threshold = if mid >= b { a } else { mid };
                best = Some(Split {
                    feature,
                    threshold,
                    impurity,
                });
            }
        }
        best
    }
}

/// Checks shape and finiteness; returns the dimension d.
fn validate(x: &[Vec<f64>]) -> Result<usize, ForestError> {
    let d = x.first().ok_or(ForestError::Empty)?.len();
    if d == 0 {
        return Err(ForestError::NoFeatures);
    }
    for (index, row) in x.iter().enumerate() {
        if row.len() != d {
            return Err(ForestError::DimensionMismatch {
                index,
                len: row.len(),
                expected: d,
            });
        }
        if row.iter().any(|v| !v.is_finite()) {
            return Err(ForestError::NonFinite { index });
        }
    }
    Ok(d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_distr::{Distribution, Normal};

    /// 4 classes: blobs (σ = 0.5) at the corners of a square of side 4 in
    /// features 0-1, plus `noise` standard-normal features.
    fn blobs(n: usize, noise: usize, rng: &mut Rng) -> (Vec<Vec<f64>>, Vec<usize>) {
        let centres = [[0.0, 0.0], [4.0, 0.0], [0.0, 4.0], [4.0, 4.0]];
        let blob = Normal::new(0.0, 0.5).expect("valid sigma");
        let unit = Normal::new(0.0, 1.0).expect("valid sigma");
        let mut x = Vec::new();
        let mut y = Vec::new();
        for i in 0..n {
            let c = i % 4;
            let mut row: Vec<f64> = centres[c].iter().map(|m| m + blob.sample(rng)).collect();
            row.extend((0..noise).map(|_| unit.sample(rng)));
            x.push(row);
            y.push(c);
        }
        (x, y)
    }

    fn accuracy(model: &ForestModel, x: &[Vec<f64>], y: &[usize]) -> f64 {
        let hits = x
            .iter()
            .zip(y)
            .filter(|(xi, yi)| model.predict(xi).expect("ok") == **yi)
            .count();
        hits as f64 / y.len() as f64
    }

    #[test]
    fn defaults_and_config_errors() {
        let c = ForestConfig::default();
        assert_eq!(c.n_trees, 100);
        assert_eq!(c.max_features, MaxFeatures::Sqrt);
        assert!(c.bootstrap);
        assert_eq!(c.min_samples_split, 2);
        assert_eq!(c.max_depth, None);
        assert_eq!(
            ForestConfig { n_trees: 0, ..c }.check(),
            Err(ForestConfigError::ZeroTrees)
        );
        assert_eq!(
            ForestConfig {
                max_features: MaxFeatures::Fixed(0),
                ..c
            }
            .check(),
            Err(ForestConfigError::ZeroMaxFeatures)
        );
        assert_eq!(
            ForestConfig {
                min_samples_split: 1,
                ..c
            }
            .check(),
            Err(ForestConfigError::MinSamplesSplitTooSmall(1))
        );
        assert_eq!(
            ForestConfig {
                max_depth: Some(0),
                ..c
            }
            .check(),
            Err(ForestConfigError::ZeroMaxDepth)
        );
    }

    #[test]
    fn max_features_resolution() {
        assert_eq!(MaxFeatures::Sqrt.resolve(1), 1);
        assert_eq!(MaxFeatures::Sqrt.resolve(3), 1);
        assert_eq!(MaxFeatures::Sqrt.resolve(4), 2);
        assert_eq!(MaxFeatures::Sqrt.resolve(40), 6);
        assert_eq!(MaxFeatures::All.resolve(7), 7);
        assert_eq!(MaxFeatures::Fixed(9).resolve(7), 7);
    }

    #[test]
    fn input_errors() {
        let f = ForestConfig::default().check().expect("valid");
        let mut rng = Rng::seed_from_u64(0);
        assert_eq!(f.fit(&[], &[], &mut rng), Err(ForestError::Empty));
        assert_eq!(
            f.fit(&[vec![]], &[0], &mut rng),
            Err(ForestError::NoFeatures)
        );
        assert_eq!(
            f.fit(&[vec![1.0]], &[0, 1], &mut rng),
            Err(ForestError::LengthMismatch { x: 1, y: 2 })
        );
        assert_eq!(
            f.fit(&[vec![1.0], vec![1.0, 2.0]], &[0, 1], &mut rng),
            Err(ForestError::DimensionMismatch {
                index: 1,
                len: 2,
                expected: 1
            })
        );
        assert_eq!(
            f.fit(&[vec![f64::NAN]], &[0], &mut rng),
            Err(ForestError::NonFinite { index: 0 })
        );
        let m = f
            .fit(&[vec![1.0], vec![2.0]], &[0, 1], &mut rng)
            .expect("ok");
        assert!(matches!(
            m.predict(&[1.0, 2.0]),
            Err(ForestError::DimensionMismatch { .. })
        ));
        assert!(matches!(
            m.predict(&[f64::NAN]),
            Err(ForestError::NonFinite { .. })
        ));
    }

    /// 4 separable classes + 8 noise features (d = 10, 3 features per split):
    /// 120 train / 200 test.
    #[test]
    fn separable_blobs_with_noise_features() {
        let mut data_rng = Rng::seed_from_u64(1);
        let (xtr, ytr) = blobs(120, 8, &mut data_rng);
        let (xte, yte) = blobs(200, 8, &mut data_rng);
        let model = ForestConfig::default()
            .check()
            .expect("valid")
            .fit(&xtr, &ytr, &mut Rng::seed_from_u64(2))
            .expect("ok");
        assert_eq!(model.n_classes(), 4);
        assert_eq!(model.n_trees(), 100);
        let acc = accuracy(&model, &xte, &yte);
        assert!(acc >= 0.9, "test accuracy {acc}");
        assert!(accuracy(&model, &xtr, &ytr) >= 0.99);
    }

    /// XOR of the signs of features 0 and 1: no single axis split lowers the
    /// Gini impurity, two levels solve it.
    #[test]
    fn xor_needs_more_than_one_split() {
        let mut rng = Rng::seed_from_u64(3);
        let mut make = |n: usize| -> (Vec<Vec<f64>>, Vec<usize>) {
            let mut x = Vec::new();
            let mut y = Vec::new();
            for _ in 0..n {
                let a = rng.random_range(-1.0..1.0f64);
                let b = rng.random_range(-1.0..1.0f64);
                y.push(usize::from((a > 0.0) != (b > 0.0)));
                x.push(vec![a, b]);
            }
            (x, y)
        };
        let (xtr, ytr) = make(200);
        let (xte, yte) = make(400);
        // Depth 1 (a stump forest) cannot do it; unlimited depth can.
        let stumps = ForestConfig {
            max_depth: Some(1),
            ..ForestConfig::default()
        }
        .check()
        .expect("valid")
        .fit(&xtr, &ytr, &mut Rng::seed_from_u64(4))
        .expect("ok");
        let full = ForestConfig::default()
            .check()
            .expect("valid")
            .fit(&xtr, &ytr, &mut Rng::seed_from_u64(4))
            .expect("ok");
        let (acc_stumps, acc_full) = (accuracy(&stumps, &xte, &yte), accuracy(&full, &xte, &yte));
        assert!(acc_stumps < 0.75, "stumps {acc_stumps}");
        assert!(acc_full >= 0.9, "full {acc_full}");
        // The exact XOR of four points: each root split is zero-gain, still solved.
        let x4 = vec![
            vec![0.0, 0.0],
            vec![1.0, 1.0],
            vec![0.0, 1.0],
            vec![1.0, 0.0],
        ];
        let y4 = vec![0, 0, 1, 1];
        let m4 = ForestConfig {
            bootstrap: false,
            n_trees: 5,
            ..ForestConfig::default()
        }
        .check()
        .expect("valid")
        .fit(&x4, &y4, &mut Rng::seed_from_u64(5))
        .expect("ok");
        assert_eq!(accuracy(&m4, &x4, &y4), 1.0);
    }

    #[test]
    fn proba_rows_sum_to_one_and_predict_is_their_argmax() {
        let mut data_rng = Rng::seed_from_u64(6);
        let (x, y) = blobs(80, 2, &mut data_rng);
        let (xq, _) = blobs(50, 2, &mut data_rng);
        let model = ForestConfig::default()
            .check()
            .expect("valid")
            .fit(&x, &y, &mut Rng::seed_from_u64(7))
            .expect("ok");
        for q in &xq {
            let p = model.predict_proba(q).expect("ok");
            assert_eq!(p.len(), 4);
            assert!(p.iter().all(|v| (0.0..=1.0).contains(v)));
            assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            let k = model.predict(q).expect("ok");
            assert!(p.iter().all(|&v| v <= p[k]));
            assert!(p[..k].iter().all(|&v| v < p[k])); // ties to the lowest id
        }
    }

    #[test]
    fn ties_go_to_the_lowest_class() {
        // One sample per class at the same point: every leaf is a 50/50 tie.
        let x = vec![vec![1.0], vec![1.0]];
        let y = vec![1, 0];
        let m = ForestConfig {
            bootstrap: false,
            ..ForestConfig::default()
        }
        .check()
        .expect("valid")
        .fit(&x, &y, &mut Rng::seed_from_u64(8))
        .expect("ok");
        assert_eq!(m.predict_proba(&[1.0]).expect("ok"), vec![0.5, 0.5]);
        assert_eq!(m.predict(&[1.0]).expect("ok"), 0);
    }

    #[test]
    fn single_class() {
        let mut data_rng = Rng::seed_from_u64(9);
        let (x, _) = blobs(20, 1, &mut data_rng);
        let y = vec![0; 20];
        let m = ForestConfig::default()
            .check()
            .expect("valid")
            .fit(&x, &y, &mut Rng::seed_from_u64(10))
            .expect("ok");
        assert_eq!(m.n_classes(), 1);
        assert!(m.trees.iter().all(|t| t.nodes.len() == 1));
        assert_eq!(m.predict_proba(&[9.0, -9.0, 0.0]).expect("ok"), vec![1.0]);
        assert_eq!(m.predict(&x[3]).expect("ok"), 0);
    }

    #[test]
    fn same_seed_same_model() {
        let (x, y) = blobs(60, 4, &mut Rng::seed_from_u64(11));
        let f = ForestConfig::default().check().expect("valid");
        let a = f
            .fit(&x, &y, &mut crate::seed::rng(3, "forest", 0))
            .expect("ok");
        let b = f
            .fit(&x, &y, &mut crate::seed::rng(3, "forest", 0))
            .expect("ok");
        let c = f
            .fit(&x, &y, &mut crate::seed::rng(3, "forest", 1))
            .expect("ok");
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn serde_round_trip_predicts_identically() {
        let mut data_rng = Rng::seed_from_u64(12);
        let (x, y) = blobs(80, 3, &mut data_rng);
        let (xq, _) = blobs(100, 3, &mut data_rng);
        let m = ForestConfig::default()
            .check()
            .expect("valid")
            .fit(&x, &y, &mut Rng::seed_from_u64(13))
            .expect("ok");
        let json = serde_json::to_string(&m).expect("serialize");
        let back: ForestModel = serde_json::from_str(&json).expect("deserialize");
        for q in xq.iter().chain(&x) {
            assert_eq!(m.predict(q), back.predict(q));
            let (p, pb) = (
                m.predict_proba(q).expect("ok"),
                back.predict_proba(q).expect("ok"),
            );
            assert_eq!(p, pb);
        }
        // Structure and counts are exact. Thresholds are exact only if
        // serde_json's `float_roundtrip` feature is on; without it its parser
        // may return the neighbouring f64 (1 ULP), as measured here.
        assert_eq!(m.n_features, back.n_features);
        assert_eq!(m.n_classes, back.n_classes);
        assert_eq!(m.trees.len(), back.trees.len());
        for (ta, tb) in m.trees.iter().zip(&back.trees) {
            assert_eq!(ta.nodes.len(), tb.nodes.len());
            for (a, b) in ta.nodes.iter().zip(&tb.nodes) {
                match (a, b) {
                    (
                        Node::Split {
                            feature: fa,
                            threshold: xa,
                            left: la,
                            right: ra,
                        },
                        Node::Split {
                            feature: fb,
                            threshold: xb,
                            left: lb,
                            right: rb,
                        },
                    ) => {
                        assert_eq!((fa, la, ra), (fb, lb, rb));
                        assert!(xa.to_bits().abs_diff(xb.to_bits()) <= 1, "{xa} vs {xb}");
                    }
                    (Node::Leaf { counts: ca }, Node::Leaf { counts: cb }) => assert_eq!(ca, cb),
                    _ => panic!("node kinds differ"),
                }
            }
        }
    }

    #[test]
    fn corrupt_artifacts_are_rejected() {
        let ok = r#"{"n_features":1,"n_classes":2,"trees":[{"nodes":[
            {"Split":{"feature":0,"threshold":0.5,"left":1,"right":2}},
            {"Leaf":{"counts":[1,0]}},{"Leaf":{"counts":[0,1]}}]}]}"#;
        let m: ForestModel = serde_json::from_str(ok).expect("valid artifact");
        assert_eq!(m.predict(&[0.0]).expect("ok"), 0);
        assert_eq!(m.predict(&[1.0]).expect("ok"), 1);
        for bad in [
            // cycle: child index not larger than parent
            ok.replace(r#""left":1"#, r#""left":0"#),
            // child out of range
            ok.replace(r#""right":2"#, r#""right":7"#),
            // feature out of range
            ok.replace(r#""feature":0"#, r#""feature":1"#),
            // wrong number of class counts
            ok.replace("[1,0]", "[1,0,0]"),
            // empty leaf
            ok.replace("[1,0]", "[0,0]"),
        ] {
            assert!(serde_json::from_str::<ForestModel>(&bad).is_err(), "{bad}");
        }
    }
}
