//! Running observation normalisation, as ARS's `MeanStdFilter` does it.
//!
//! Statistics come from the states visited in *training* rollouts (Welford),
//! are gathered per episode, merged in a fixed order and folded in once per
//! iteration, so the normaliser is frozen within an iteration and the result
//! does not depend on the thread count. `x̃ = (x − μ) / (σ + 1e-8)`; coordinates
//! with σ < 1e-7 map to 0 (ARS sets σ = ∞ there). No clipping.

use serde::{Deserialize, Serialize};

/// Welford running mean and variance, mergeable (Chan et al.).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunningStats {
    pub count: f64,
    pub mean: Vec<f64>,
    /// Sum of squared deviations.
    pub m2: Vec<f64>,
}

impl RunningStats {
    /// Empty statistics over `dim` coordinates.
    pub fn new(dim: usize) -> Self {
        Self {
            count: 0.0,
            mean: vec![0.0; dim],
            m2: vec![0.0; dim],
        }
    }

    /// Add one observation.
    pub fn push(&mut self, x: &[f64]) {
        self.count += 1.0;
        for ((m, s), v) in self.mean.iter_mut().zip(&mut self.m2).zip(x) {
            let d = v - *m;
            *m += d / self.count;
            *s += d * (v - *m);
        }
    }

    /// Fold `other` into `self`.
    pub fn merge(&mut self, other: &RunningStats) {
        if other.count == 0.0 {
            return;
        }
        let n = self.count + other.count;
        for i in 0..self.mean.len() {
            let d = other.mean[i] - self.mean[i];
            self.mean[i] += d * other.count / n;
            self.m2[i] += other.m2[i] + d * d * self.count * other.count / n;
        }
        self.count = n;
    }

    /// Sample standard deviation per coordinate (0 with fewer than 2 samples).
    pub fn std(&self) -> Vec<f64> {
        self.m2
            .iter()
            .map(|s| {
                if self.count > 1.0 {
                    (s / (self.count - 1.0)).sqrt()
                } else {
                    0.0
                }
            })
            .collect()
    }
}

/// The frozen normaliser applied to observations, plus the statistics behind it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObsNormalizer {
    /// Whether normalisation is on; when off, observations pass through.
    pub enabled: bool,
    pub stats: RunningStats,
    mean: Vec<f64>,
    inv_std: Vec<f64>,
}

impl ObsNormalizer {
    /// Identity normaliser (until the first update) over `dim` coordinates.
    pub fn new(dim: usize, enabled: bool) -> Self {
        Self {
            enabled,
            stats: RunningStats::new(dim),
            mean: vec![0.0; dim],
            inv_std: vec![1.0; dim],
        }
    }

    /// The number of coordinates, if every vector inside agrees on it (a
    /// normaliser read from a file may not: `apply` would index past one).
    pub fn consistent_dim(&self) -> Option<usize> {
        let d = self.mean.len();
        (self.inv_std.len() == d && self.stats.mean.len() == d && self.stats.m2.len() == d)
            .then_some(d)
    }

    /// Fold an iteration's statistics in and refreeze μ and 1/σ.
    pub fn update(&mut self, batch: &RunningStats) {
        if !self.enabled {
            return;
        }
        self.stats.merge(batch);
        if self.stats.count < 2.0 {
            return;
        }
        self.mean.clone_from(&self.stats.mean);
        self.inv_std = self
            .stats
            .std()
            .iter()
            .map(|s| if *s < 1e-7 { 0.0 } else { 1.0 / (s + 1e-8) })
            .collect();
    }

    /// Normalise `obs` into `out` (same length).
    pub fn apply(&self, obs: &[f64], out: &mut [f64]) {
        if !self.enabled {
            out.copy_from_slice(obs);
            return;
        }
        for i in 0..obs.len() {
            out[i] = (obs[i] - self.mean[i]) * self.inv_std[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merged_stats_equal_sequential() {
        let xs: Vec<Vec<f64>> = (0..20).map(|i| vec![i as f64, (i * i) as f64]).collect();
        let mut all = RunningStats::new(2);
        xs.iter().for_each(|x| all.push(x));
        let (mut a, mut b) = (RunningStats::new(2), RunningStats::new(2));
        xs[..7].iter().for_each(|x| a.push(x));
        xs[7..].iter().for_each(|x| b.push(x));
        a.merge(&b);
        for i in 0..2 {
            assert!((a.mean[i] - all.mean[i]).abs() < 1e-9);
            assert!((a.m2[i] - all.m2[i]).abs() < 1e-6);
        }
    }

    #[test]
    fn normalised_observations_have_unit_scale() {
        let mut s = RunningStats::new(2);
        for i in 0..1000 {
            s.push(&[10.0 + (i % 10) as f64, 3.0]);
        }
        let mut n = ObsNormalizer::new(2, true);
        n.update(&s);
        let mut out = [0.0; 2];
        n.apply(&[10.0 + 4.5, 3.0], &mut out);
        assert!(out[0].abs() < 1e-6);
        assert_eq!(out[1], 0.0, "constant coordinate maps to 0");
    }
}
