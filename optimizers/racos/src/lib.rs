//! RACOS and SRACOS, classification-based derivative-free optimisation, as
//! ZOOpt implements them, behind maple's [`Optimizer`] trait.
//!
//! # References
//! - Y. Yu, H. Qian, Y.-Q. Hu, *Derivative-Free Optimization via Classification*,
//!   AAAI 2016 (RACOS, randomized coordinate shrinking).
//! - Y.-Q. Hu, H. Qian, Y. Yu, *Sequential Classification-Based Optimization for
//!   Direct Policy Search*, AAAI 2017 (SRACOS).
//! - ZOOpt (`zoopt/algos/opt_algorithms/racos/`): the defaults and the details below
//!   follow its code (continuous spaces only).
//!
//! # The method (continuous, ZOOpt's behaviour)
//! - **Initialisation** (first iteration): `train_size` distinct samples, uniform in
//!   [`Objective::bounds`] (the objective's `initial_point` first when
//!   [`RacosConfig::include_initial_point`]), evaluated in one batch, sorted: the best
//!   `positive_size` are the positives, the rest the negatives.
//! - **Learning** ([`RacosConfig::probability`] of the time, else a uniform sample):
//!   a fresh classifier per sample: pick x⁺ among the positives, shrink the box one
//!   random coordinate at a time (dimension drawn with replacement, negative drawn
//!   among the still-active ones, cut point r uniform between x⁺ₖ and x⁻ₖ, negatives
//!   beyond r deactivated) until every negative is excluded; then choose
//!   `uncertain_bits` distinct coordinates and redraw only those, uniformly in the
//!   shrunk box, keeping x⁺ elsewhere.
//! - **Distinct samples**: a sample equal (every coordinate within 1e-17) to a
//!   positive or negative is redrawn from the same classifier; after 110 draws (ZOOpt
//!   checks `times > 100` every tenth draw) the attempt fails. In sequential and
//!   parallel modes, failed attempts are counted cumulatively and never reset; at
//!   [`RacosConfig::max_not_distinct`] (100) the optimizer reports `converged`.
//! - **Sequential (SRACOS)**: one sample per iteration; the new solution is inserted
//!   sorted into the positives and the last one popped; the popped one replaces a
//!   negative by the [`Replacement`] strategy (WR by default).
//! - **Batch (RACOS)**: `negative_size = train_size − positive_size` samples per
//!   iteration from classifiers on the same sets, then all solutions are sorted and
//!   the best `train_size` kept. Unlike ZOOpt, a batch that would pass the evaluation
//!   budget is not run (ZOOpt may overrun by up to a batch).
//! - **Parallel { batch }** (maple's, not ZOOpt's): SRACOS updates, but `batch`
//!   samples per iteration are drawn from classifiers learned on the same sets and
//!   evaluated in one [`Objective::evaluate`] call (parallel in the problem), then
//!   folded in one by one in draw order. This is what RL runs use.
//!
//! # Defaults
//! [`RacosConfig::zoopt`] is ZOOpt's: probability 0.99; `(train_size, positive_size)` from `auto_set(budget_hint)`:
//! budget ≤ 50 → (4, 1), ≤ 100 → (6, 1), ≤ 1000 → (12, 2), else (22, 2) (no hint:
//! (22, 2)); uncertain bits from the dimension: n ≤ 100 → 1, n ≤ 1000 → 2, else 3;
//! replacement WR; 100 cumulative distinct-sample failures; no initial point.
//! [`RacosConfig::default`] is maple's setting for policies: the same, but
//! `Parallel { batch: 8 }` and the initial point (the zero policy) included.
//!
//! Deviations, all without effect on the distribution of the search: draws come
//! from a ChaCha8 stream (not numpy's), and the classifier keeps its own list of
//! active negatives instead of permuting the optimizer's negative list in place.
//!
//! # Example
//! ```
//! use maple_racos::{Racos, RacosConfig};
//! use maple_core::search::{Budget, Executor, functions::{FunctionProblem, TestFunction}};
//! let mut opt = Racos::new(RacosConfig::zoopt().with_budget_hint(2_000), 7).unwrap();
//! let mut problem = FunctionProblem::new(TestFunction::Sphere, 10);
//! let run = Executor::new(Budget::evaluations(2_000)).optimize(&mut opt, &mut problem).unwrap();
//! assert!(run.best_cost < 0.05);
//! ```
#![forbid(unsafe_code)]

use maple_core::exact::{self, RngState};
use maple_core::search::{IterReport, Objective, Optimizer, Problem, SearchError};
use maple_core::seed::Rng;
use rand::{Rng as _, SeedableRng};
use serde::{Deserialize, Serialize};
use thiserror::Error;

const NAME: &str = "racos";
/// ZOOpt's `gl.precision`: two solutions are equal if every coordinate differs by less.
const PRECISION: f64 = 1e-17;

/// Which RACOS variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RacosMode {
    /// SRACOS, one sample per iteration (ZOOpt's default).
    Sequential,
    /// Batch RACOS (ZOOpt's `sequential=False`).
    Batch,
    /// SRACOS updates, `batch` samples per iteration evaluated in one call (maple's).
    Parallel { batch: usize },
}

/// How the solution popped from the positives replaces a negative.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Replacement {
    /// Replace the worst negative if it is worse (ZOOpt's default).
    Wr,
    /// Replace a uniformly random negative.
    Rr,
    /// Replace the negative farthest from the best negative (ZOOpt's code).
    Lm,
}

/// Largest `train_size` a config may ask for (ZOOpt's default is 22; each
/// solution holds n parameters and every sample scans all of them).
pub const MAX_TRAIN_SIZE: usize = 10_000;

/// Largest `batch` of [`RacosMode::Parallel`]: samples drawn and held per iteration.
pub const MAX_BATCH: usize = 10_000;

/// Settings of [`Racos`]; the seed is not a setting, it is given to
/// [`Racos::new`] (a run derives it from its own seed).
///
/// [`Default`] is maple's setting for policy search: SRACOS updates with 8
/// samples per iteration evaluated in one parallel call
/// (`Parallel { batch: 8 }`), and the objective's initial point (the zero
/// policy) among the initial samples; everything else is ZOOpt's (see the crate
/// docs). [`RacosConfig::zoopt`] is ZOOpt's own default (SRACOS, one sample per
/// iteration, no initial point). Read from TOML or JSON, missing keys take the
/// [`Default`] values and unknown keys are errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RacosConfig {
    pub mode: RacosMode,
    /// The budget ZOOpt's `auto_set` sizes the sets for (≥ 3; the executor's
    /// budget is the real limit).
    pub budget_hint: Option<u64>,
    /// Chance of sampling from the learned region, in [0, 1] (default 0.99).
    pub probability: f64,
    /// Solutions kept, at most [`MAX_TRAIN_SIZE`] (default from `auto_set`).
    pub train_size: Option<usize>,
    /// Positives among them, in [1, train_size) (default from `auto_set`).
    pub positive_size: Option<usize>,
    /// Coordinates redrawn per sample, ≥ 1, at most the dimension (default from
    /// the dimension).
    pub uncertain_bits: Option<usize>,
    pub replacement: Replacement,
    /// Cumulative failed distinct-sample attempts before stopping (default 100).
    pub max_not_distinct: u32,
    /// Put the objective's initial point first among the initial samples
    /// (default true: the zero policy is in the set; ZOOpt: false).
    pub include_initial_point: bool,
}

impl Default for RacosConfig {
    fn default() -> Self {
        Self {
            mode: RacosMode::Parallel { batch: 8 },
            include_initial_point: true,
            ..Self::zoopt()
        }
    }
}

/// An invalid [`RacosConfig`], found once by [`RacosConfig::check`]: the field
/// and the limit it broke.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RacosConfigError {
    #[error("`{name}` must be {requirement}, got {value}")]
    OutOfRange {
        name: &'static str,
        requirement: &'static str,
        value: f64,
    },
    #[error("need 1 <= `positive_size` < `train_size`, got {positive} and {train}")]
    Sizes { train: usize, positive: usize },
}

impl From<RacosConfigError> for SearchError {
    fn from(e: RacosConfigError) -> Self {
        config_error(e.to_string())
    }
}

fn config_error(message: impl Into<String>) -> SearchError {
    SearchError::Config {
        optimizer: NAME,
        message: message.into(),
    }
}

/// ZOOpt's `auto_set(budget)`: (train_size, positive_size).
pub fn auto_set(budget: u64) -> Result<(usize, usize), RacosConfigError> {
    match budget {
        0..=2 => Err(RacosConfigError::OutOfRange {
            name: "budget_hint",
            requirement: "at least 3",
            value: budget as f64,
        }),
        3..=50 => Ok((4, 1)),
        51..=100 => Ok((6, 1)),
        101..=1000 => Ok((12, 2)),
        _ => Ok((22, 2)),
    }
}

/// ZOOpt's `choose_ub` for continuous spaces.
pub fn default_uncertain_bits(dim: usize) -> usize {
    match dim {
        0..=100 => 1,
        101..=1000 => 2,
        _ => 3,
    }
}

impl RacosConfig {
    /// ZOOpt's defaults: SRACOS (one sample per iteration), no initial point.
    pub fn zoopt() -> Self {
        Self {
            mode: RacosMode::Sequential,
            budget_hint: None,
            probability: 0.99,
            train_size: None,
            positive_size: None,
            uncertain_bits: None,
            replacement: Replacement::Wr,
            max_not_distinct: 100,
            include_initial_point: false,
        }
    }
    /// Set the variant; `Parallel { batch }` needs 1 ≤ batch ≤ [`MAX_BATCH`].
    pub fn with_mode(mut self, mode: RacosMode) -> Result<Self, RacosConfigError> {
        self.mode = mode;
        self.check()?;
        Ok(self)
    }
    /// Size the sets for this budget (≥ 3, checked by [`RacosConfig::check`]).
    pub fn with_budget_hint(mut self, budget: u64) -> Self {
        self.budget_hint = Some(budget);
        self
    }
    /// Set the probability of sampling from the learned region (in [0, 1]).
    pub fn with_probability(mut self, p: f64) -> Result<Self, RacosConfigError> {
        self.probability = p;
        self.check()?;
        Ok(self)
    }
    /// Set (train_size, positive_size); needs 1 ≤ positive_size < train_size ≤ [`MAX_TRAIN_SIZE`].
    pub fn with_sizes(mut self, train: usize, positive: usize) -> Result<Self, RacosConfigError> {
        self.train_size = Some(train);
        self.positive_size = Some(positive);
        self.check()?;
        Ok(self)
    }
    /// Set the uncertain bits (≥ 1).
    pub fn with_uncertain_bits(mut self, ub: usize) -> Result<Self, RacosConfigError> {
        self.uncertain_bits = Some(ub);
        self.check()?;
        Ok(self)
    }
    /// Set the negative-replacement strategy.
    pub fn with_replacement(mut self, r: Replacement) -> Self {
        self.replacement = r;
        self
    }
    /// Put the objective's initial point among the initial samples.
    pub fn with_initial_point(mut self, on: bool) -> Self {
        self.include_initial_point = on;
        self
    }

    /// Samples evaluated per iteration after the first: 1 (Sequential), the
    /// batch (Parallel), or ZOOpt's default 22 − 2 (Batch, before `auto_set`).
    pub fn samples_per_iteration(&self) -> u64 {
        match self.mode {
            RacosMode::Sequential => 1,
            RacosMode::Parallel { batch } => batch as u64,
            RacosMode::Batch => 20,
        }
    }

    /// (train_size, positive_size) after `auto_set`.
    pub fn sizes(&self) -> Result<(usize, usize), RacosConfigError> {
        let auto = match self.budget_hint {
            Some(b) => auto_set(b)?,
            None => (22, 2),
        };
        let train = self.train_size.unwrap_or(auto.0);
        let positive = self.positive_size.unwrap_or(auto.1);
        if train > MAX_TRAIN_SIZE {
            return Err(RacosConfigError::OutOfRange {
                name: "train_size",
                requirement: "at most 10000",
                value: train as f64,
            });
        }
        if positive == 0 || positive >= train {
            return Err(RacosConfigError::Sizes { train, positive });
        }
        Ok((train, positive))
    }

    /// Check every setting; [`Racos::new`] calls it.
    pub fn check(&self) -> Result<(), RacosConfigError> {
        let range = |name, requirement, value: f64, ok: bool| {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(RacosConfigError::OutOfRange {
                    name,
                    requirement,
                    value,
                })
            }
        };
        let p = self.probability;
        range("probability", "in [0, 1]", p, (0.0..=1.0).contains(&p))?;
        if let Some(ub) = self.uncertain_bits {
            range("uncertain_bits", "at least 1", ub as f64, ub >= 1)?;
        }
        if let RacosMode::Parallel { batch } = self.mode {
            range(
                "mode.parallel.batch",
                "in [1, 10000]",
                batch as f64,
                (1..=MAX_BATCH).contains(&batch),
            )?;
        }
        self.sizes().map(|_| ())
    }
}

/// A evaluated solution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Sol {
    #[serde(with = "exact::vec_bits")]
    x: Vec<f64>,
    #[serde(with = "exact::f64_bits")]
    f: f64,
}

/// Everything that changes during a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Data {
    #[serde(with = "exact::vec_bits")]
    lo: Vec<f64>,
    #[serde(with = "exact::vec_bits")]
    hi: Vec<f64>,
    /// Sorted ascending by cost.
    positives: Vec<Sol>,
    negatives: Vec<Sol>,
    best: Sol,
    not_distinct: u32,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Saved {
    format: String,
    rng: RngState,
    data: Option<Data>,
}

const FORMAT: &str = "maple-racos/1";

/// RACOS / SRACOS. Construct with [`Racos::new`].
#[derive(Debug, Clone)]
pub struct Racos {
    config: RacosConfig,
    train_size: usize,
    positive_size: usize,
    rng: Rng,
    data: Option<Data>,
}

fn is_equal(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < PRECISION)
}

fn uniform(rng: &mut Rng, a: f64, b: f64) -> f64 {
    a + (b - a) * rng.random::<f64>()
}

/// A learned region: the positive it was grown around, the box, the uncertain bits.
struct Classifier {
    xp: usize,
    lo: Vec<f64>,
    hi: Vec<f64>,
    bits: Vec<usize>,
}

impl Classifier {
    /// `RacosClassification.mixed_classification`, continuous part (randomized
    /// coordinate shrinking), then the choice of the uncertain bits.
    fn learn(rng: &mut Rng, data: &Data, ub: usize) -> Self {
        let n = data.lo.len();
        let xp_i = rng.random_range(0..data.positives.len());
        let xp = &data.positives[xp_i].x;
        let (mut lo, mut hi) = (data.lo.clone(), data.hi.clone());
        let mut active: Vec<usize> = (0..data.negatives.len()).collect();
        let mut len = active.len();
        while len > 0 {
            let k = rng.random_range(0..n);
            let xn = &data.negatives[active[rng.random_range(0..len)]].x;
            if xp[k] < xn[k] {
                let r = uniform(rng, xp[k], xn[k]);
                if r < hi[k] {
                    hi[k] = r;
                }
                let mut i = 0;
                while i < len {
                    if data.negatives[active[i]].x[k] >= r {
                        len -= 1;
                        active.swap(i, len);
                    } else {
                        i += 1;
                    }
                }
            } else {
                let r = uniform(rng, xn[k], xp[k]);
                if r > lo[k] {
                    lo[k] = r;
                }
                let mut i = 0;
                while i < len {
                    if data.negatives[active[i]].x[k] <= r {
                        len -= 1;
                        active.swap(i, len);
                    } else {
                        i += 1;
                    }
                }
            }
        }
        let bits = rand::seq::index::sample(rng, n, ub.min(n)).into_vec();
        Self {
            xp: xp_i,
            lo,
            hi,
            bits,
        }
    }

    /// `rand_sample`: x⁺ with the uncertain bits redrawn in the region.
    fn sample(&self, rng: &mut Rng, data: &Data) -> Vec<f64> {
        let mut x = data.positives[self.xp].x.clone();
        for &k in &self.bits {
            x[k] = uniform(rng, self.lo[k], self.hi[k]);
        }
        x
    }
}

/// SRACOS's positive update (insert sorted, pop the last) and negative update.
fn update_sequential(replacement: Replacement, rng: &mut Rng, data: &mut Data, s: Sol) {
    let pos = &mut data.positives;
    // ZOOpt's binary_search: before the first if ≤ it, after the last if ≥ it,
    // else before the first element ≥ it.
    let at = if s.f <= pos[0].f {
        0
    } else if s.f >= pos[pos.len() - 1].f {
        pos.len()
    } else {
        pos.partition_point(|p| p.f < s.f)
    };
    pos.insert(at, s);
    // The positives had `positive_size` ≥ 1 elements before the insert.
    let bad = pos
        .pop()
        .unwrap_or_else(|| unreachable!("positives are never empty"));
    let neg = &mut data.negatives;
    match replacement {
        Replacement::Wr => {
            let mut worst = 0;
            for (i, n) in neg.iter().enumerate() {
                if n.f > neg[worst].f {
                    worst = i;
                }
            }
            if neg[worst].f > bad.f {
                neg[worst] = bad;
            }
        }
        Replacement::Rr => {
            let i = rng.random_range(0..neg.len());
            neg[i] = bad;
        }
        Replacement::Lm => {
            let mut best = 0;
            for (i, n) in neg.iter().enumerate() {
                if n.f < neg[best].f {
                    best = i;
                }
            }
            let centre = neg[best].x.clone();
            let dist = |x: &[f64]| {
                x.iter()
                    .zip(&centre)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>()
            };
            let mut far = 0;
            let mut far_d = f64::NEG_INFINITY;
            for (i, n) in neg.iter().enumerate() {
                let d = dist(&n.x);
                if d > far_d {
                    far_d = d;
                    far = i;
                }
            }
            neg[far] = bad;
        }
    }
    data.best = data.positives[0].clone();
}

impl Racos {
    /// A fresh optimizer drawing from its own ChaCha8 stream seeded by `seed`;
    /// fails if the config is invalid.
    pub fn new(config: RacosConfig, seed: u64) -> Result<Self, RacosConfigError> {
        config.check()?;
        let (train_size, positive_size) = config.sizes()?;
        Ok(Self {
            rng: Rng::seed_from_u64(seed),
            config,
            train_size,
            positive_size,
            data: None,
        })
    }

    /// The settings.
    pub fn config(&self) -> &RacosConfig {
        &self.config
    }

    /// (train_size, positive_size) in use.
    pub fn sizes(&self) -> (usize, usize) {
        (self.train_size, self.positive_size)
    }

    fn distinct(data: &Data, extra: &[Vec<f64>], x: &[f64]) -> bool {
        !data
            .positives
            .iter()
            .chain(&data.negatives)
            .any(|s| is_equal(&s.x, x))
            && !extra.iter().any(|e| is_equal(e, x))
    }

    fn uniform_point(rng: &mut Rng, lo: &[f64], hi: &[f64]) -> Vec<f64> {
        lo.iter()
            .zip(hi)
            .map(|(&l, &h)| uniform(rng, l, h))
            .collect()
    }

    /// One attempt at a distinct sample: from a fresh classifier with probability
    /// `probability`, else uniform; redrawn until distinct, giving up after 110
    /// draws (ZOOpt's `times > 100` checked every tenth draw).
    #[allow(clippy::type_complexity)]
    fn attempt(
        &self,
        rng: &mut Rng,
        data: &Data,
        extra: &[Vec<f64>],
        ub: usize,
    ) -> Option<Vec<f64>> {
        let mut draw: Box<dyn FnMut(&mut Rng) -> Vec<f64>> =
            if rng.random::<f64>() < self.config.probability {
                let c = Classifier::learn(rng, data, ub);
                Box::new(move |r: &mut Rng| c.sample(r, data))
            } else {
                Box::new(|r: &mut Rng| Self::uniform_point(r, &data.lo, &data.hi))
            };
        let mut x = draw(rng);
        let mut times = 1u32;
        while !Self::distinct(data, extra, &x) {
            x = draw(rng);
            times += 1;
            if times.is_multiple_of(10) && times > 100 {
                return None;
            }
        }
        Some(x)
    }

    /// Draw `count` distinct samples; `None` when the cumulative failure limit is hit.
    fn draw(
        &self,
        rng: &mut Rng,
        data: &Data,
        not_distinct: &mut u32,
        count: usize,
        ub: usize,
    ) -> Option<Vec<Vec<f64>>> {
        let mut out: Vec<Vec<f64>> = Vec::with_capacity(count);
        while out.len() < count {
            match self.attempt(rng, data, &out, ub) {
                Some(x) => out.push(x),
                None => {
                    *not_distinct += 1;
                    if *not_distinct >= self.config.max_not_distinct {
                        return None;
                    }
                }
            }
        }
        Some(out)
    }

    /// The search box of `obj`, checked: non-empty, finite, `lo <= hi`.
    fn search_space(obj: &dyn Objective) -> Result<(Vec<f64>, Vec<f64>), SearchError> {
        let n = obj.dim();
        let (lo, hi) = obj.bounds();
        if n == 0 || lo.len() != n || hi.len() != n {
            return Err(config_error(
                "objective dimension is 0 or bounds have the wrong length",
            ));
        }
        if lo
            .iter()
            .zip(&hi)
            .any(|(l, h)| !(l.is_finite() && h.is_finite() && l <= h))
        {
            return Err(config_error("bounds must be finite with lo <= hi"));
        }
        Ok((lo, hi))
    }

    /// The first iteration, as ZOOpt's: draw and evaluate the initial training set.
    fn initialise(
        &self,
        rng: &mut Rng,
        obj: &mut dyn Objective,
    ) -> Result<(Data, f64), SearchError> {
        let n = obj.dim();
        let (lo, hi) = Self::search_space(obj)?;
        let mut xs: Vec<Vec<f64>> = Vec::with_capacity(self.train_size);
        if self.config.include_initial_point {
            let x0 = obj.initial_point();
            if x0.len() != n {
                return Err(config_error("initial point has the wrong length"));
            }
            xs.push(x0);
        }
        let mut failures = 0u32;
        while xs.len() < self.train_size {
            let x = Self::uniform_point(rng, &lo, &hi);
            if xs.iter().any(|e| is_equal(e, &x)) {
                failures += 1;
                if failures > 100 {
                    return Err(SearchError::Other(
                        "racos: cannot draw distinct initial samples (degenerate box?)".into(),
                    ));
                }
                continue;
            }
            xs.push(x);
        }
        let costs = obj.evaluate(&xs)?;
        let mean = costs.iter().sum::<f64>() / costs.len() as f64;
        let mut sols: Vec<Sol> = xs
            .into_iter()
            .zip(costs)
            .map(|(x, f)| Sol { x, f })
            .collect();
        sols.sort_by(|a, b| a.f.total_cmp(&b.f));
        let negatives = sols.split_off(self.positive_size);
        let data = Data {
            lo,
            hi,
            best: sols[0].clone(),
            positives: sols,
            negatives,
            not_distinct: 0,
        };
        Ok((data, mean))
    }
}

impl Optimizer for Racos {
    fn name(&self) -> &'static str {
        NAME
    }

    /// Checks the search space. Nothing is evaluated: the initial training set
    /// is drawn and scored by the first iteration, as in ZOOpt, so that it
    /// counts against the iteration and evaluation budgets like any sample.
    fn init(&mut self, problem: &mut dyn Problem) -> Result<(), SearchError> {
        let obj = problem.objective().ok_or(SearchError::MissingCapability {
            optimizer: NAME,
            needs: "a black-box objective",
        })?;
        Self::search_space(obj).map(|_| ())
    }

    fn next_iter(&mut self, problem: &mut dyn Problem) -> Result<IterReport, SearchError> {
        let obj = problem.objective().ok_or(SearchError::MissingCapability {
            optimizer: NAME,
            needs: "a black-box objective",
        })?;
        // Work on copies: a refused batch leaves the optimizer unchanged.
        let mut rng = self.rng.clone();
        let Some(old) = &self.data else {
            let (data, mean_cost) = self.initialise(&mut rng, obj)?;
            let report = IterReport {
                best_cost: data.best.f,
                mean_cost,
                metrics: vec![("racos/not_distinct".into(), 0.0)],
                converged: None,
            };
            self.rng = rng;
            self.data = Some(data);
            return Ok(report);
        };
        if obj.dim() != old.lo.len() {
            return Err(config_error(
                "objective dimension changed between iterations",
            ));
        }
        let ub = self
            .config
            .uncertain_bits
            .unwrap_or_else(|| default_uncertain_bits(old.lo.len()));
        let mut not_distinct = old.not_distinct;
        let count = match self.config.mode {
            RacosMode::Sequential => 1,
            RacosMode::Batch => self.train_size - self.positive_size,
            RacosMode::Parallel { batch } => batch,
        };
        let Some(xs) = self.draw(&mut rng, old, &mut not_distinct, count, ub) else {
            let best_cost = old.best.f;
            if let Some(d) = self.data.as_mut() {
                d.not_distinct = not_distinct;
            }
            self.rng = rng;
            return Ok(IterReport {
                best_cost,
                mean_cost: best_cost,
                metrics: vec![("racos/not_distinct".into(), not_distinct as f64)],
                converged: Some(format!(
                    "{not_distinct} attempts failed to draw a distinct sample"
                )),
            });
        };
        let costs = obj.evaluate(&xs)?;
        let mean_cost = costs.iter().sum::<f64>() / costs.len() as f64;
        // Evaluated: from here on the state is updated in place (no copy of the sets).
        let (mode, replacement) = (self.config.mode, self.config.replacement);
        let (train_size, positive_size) = (self.train_size, self.positive_size);
        let Some(data) = self.data.as_mut() else {
            unreachable!("checked above that the sets exist")
        };
        data.not_distinct = not_distinct;
        let new = xs.into_iter().zip(costs).map(|(x, f)| Sol { x, f });
        match mode {
            RacosMode::Sequential | RacosMode::Parallel { .. } => {
                for s in new {
                    update_sequential(replacement, &mut rng, data, s);
                }
            }
            RacosMode::Batch => {
                let mut all: Vec<Sol> = data
                    .positives
                    .drain(..)
                    .chain(data.negatives.drain(..))
                    .collect();
                all.extend(new);
                all.sort_by(|a, b| a.f.total_cmp(&b.f));
                all.truncate(train_size);
                data.negatives = all.split_off(positive_size);
                data.positives = all;
                data.best = data.positives[0].clone();
            }
        }
        let report = IterReport {
            best_cost: data.best.f,
            mean_cost,
            metrics: vec![("racos/not_distinct".into(), not_distinct as f64)],
            converged: None,
        };
        self.rng = rng;
        Ok(report)
    }

    fn solution(&self) -> Option<(&[f64], f64)> {
        self.data.as_ref().map(|d| (d.best.x.as_slice(), d.best.f))
    }

    fn save_state(&self) -> Result<serde_json::Value, SearchError> {
        let saved = Saved {
            format: FORMAT.into(),
            rng: RngState::save(&self.rng),
            data: self.data.clone(),
        };
        serde_json::to_value(saved).map_err(|e| SearchError::State(e.to_string()))
    }

    fn load_state(&mut self, state: serde_json::Value) -> Result<(), SearchError> {
        let saved: Saved =
            serde_json::from_value(state).map_err(|e| SearchError::State(e.to_string()))?;
        if saved.format != FORMAT {
            return Err(SearchError::State(format!(
                "expected format {FORMAT}, got {}",
                saved.format
            )));
        }
        if let Some(d) = &saved.data
            && (d.positives.len() != self.positive_size
                || d.negatives.len() != self.train_size - self.positive_size)
        {
            return Err(SearchError::State(
                "racos state: set sizes differ from this optimizer's config".into(),
            ));
        }
        // Every point and both bounds of one dimension, each bound pair ordered:
        // sampling indexes the points by the bounds' coordinates.
        if let Some(d) = &saved.data {
            let n = d.lo.len();
            let points = d.positives.iter().chain(&d.negatives).chain([&d.best]);
            if n == 0
                || d.hi.len() != n
                || d.lo
                    .iter()
                    .zip(&d.hi)
                    .any(|(l, h)| l.is_nan() || h.is_nan() || l > h)
                || points.clone().any(|p| p.x.len() != n)
            {
                return Err(SearchError::State(format!(
                    "racos state: bounds and points do not share one dimension ({n})"
                )));
            }
        }
        self.rng = saved.rng.load()?;
        self.data = saved.data;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_set_matches_zoopt() {
        assert!(auto_set(2).is_err());
        assert_eq!(auto_set(50).ok(), Some((4, 1)));
        assert_eq!(auto_set(100).ok(), Some((6, 1)));
        assert_eq!(auto_set(1000).ok(), Some((12, 2)));
        assert_eq!(auto_set(1001).ok(), Some((22, 2)));
        assert_eq!(default_uncertain_bits(100), 1);
        assert_eq!(default_uncertain_bits(1000), 2);
        assert_eq!(default_uncertain_bits(1001), 3);
    }

    #[test]
    fn classifier_region_holds_the_positive_and_excludes_negatives() {
        let mut rng = Rng::seed_from_u64(1);
        let n = 5;
        let mk = |rng: &mut Rng| Sol {
            x: (0..n).map(|_| uniform(rng, -1.0, 1.0)).collect(),
            f: 0.0,
        };
        let data = Data {
            lo: vec![-1.0; n],
            hi: vec![1.0; n],
            positives: (0..2).map(|_| mk(&mut rng)).collect(),
            negatives: (0..20).map(|_| mk(&mut rng)).collect(),
            best: mk(&mut rng),
            not_distinct: 0,
        };
        for _ in 0..200 {
            let c = Classifier::learn(&mut rng, &data, 1);
            let xp = &data.positives[c.xp].x;
            assert!((0..n).all(|k| c.lo[k] <= xp[k] && xp[k] <= c.hi[k]));
            for neg in &data.negatives {
                assert!((0..n).any(|k| neg.x[k] < c.lo[k] || neg.x[k] > c.hi[k]));
            }
        }
    }

    #[test]
    fn setters_validate() {
        let z = RacosConfig::zoopt;
        assert!(z().with_probability(1.5).is_err());
        assert!(z().with_probability(f64::NAN).is_err());
        assert!(z().with_sizes(2, 2).is_err());
        assert!(z().with_mode(RacosMode::Parallel { batch: 0 }).is_err());
        assert!(z().with_budget_hint(2).check().is_err());
        let e = z().with_sizes(MAX_TRAIN_SIZE + 1, 2).unwrap_err();
        assert!(
            e.to_string().contains("`train_size` must be at most 10000"),
            "{e}"
        );
        let e = z()
            .with_mode(RacosMode::Parallel {
                batch: MAX_BATCH + 1,
            })
            .unwrap_err();
        assert!(e.to_string().contains("mode.parallel.batch"), "{e}");
        assert!(Racos::new(RacosConfig::default(), 0).is_ok());
    }

    #[test]
    fn default_is_the_policy_search_setting_and_tables_are_strict() {
        let d = RacosConfig::default();
        assert_eq!(d.mode, RacosMode::Parallel { batch: 8 });
        assert!(d.include_initial_point);
        assert_eq!(
            RacosConfig {
                mode: RacosMode::Sequential,
                include_initial_point: false,
                ..d.clone()
            },
            RacosConfig::zoopt()
        );
        let c: RacosConfig = serde_json::from_str(r#"{"probability": 0.5}"#).unwrap();
        assert_eq!(
            c,
            RacosConfig {
                probability: 0.5,
                ..d
            }
        );
        let e = serde_json::from_str::<RacosConfig>(r#"{"probablity": 0.5}"#).unwrap_err();
        assert!(e.to_string().contains("probablity"), "{e}");
    }
}
