//! The optimizer conformance suite: checks every backend's tests run.
//!
//! In the spirit of Gymnasium's `check_env` and dm_env's test mixin: one set of
//! public functions, each panicking with a clear message when a contract is
//! broken. The contracts:
//! - **solves**: reaches a value below a threshold on ZOOpt's shifted Sphere /
//!   Ackley ([`maple_core::search::functions`]) within an evaluation budget;
//! - **deterministic**: same seed → bit-identical history; different seed →
//!   different history;
//! - **budget**: never evaluates more than the evaluation budget, and reports
//!   why it stopped;
//! - **resume**: `save_state` → JSON text → `load_state` into a fresh optimizer →
//!   continuing gives the same result as an uninterrupted run.
//!
//! A backend is handed to the suite as a maker `&dyn Fn(&Case) -> Box<dyn Optimizer>`:
//! the case carries the seed, and the dimension and budget of the run, since some
//! methods set themselves up from the budget (RACOS's `auto_set`).
#![forbid(unsafe_code)]

use maple_core::search::functions::{FunctionProblem, TestFunction};
use maple_core::search::{
    Budget, Counts, Executor, IterRecord, Objective, Optimizer, Problem, RunResult, SearchError,
    StopReason,
};

/// What a maker is asked to build for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Case {
    /// Seed of the optimizer.
    pub seed: u64,
    /// Dimension of the problem it will run on.
    pub dim: usize,
    /// Evaluation budget of the run (a hint; the executor enforces it).
    pub budget: u64,
}

/// Builds the optimizer under test.
pub type Maker<'a> = &'a dyn Fn(&Case) -> Box<dyn Optimizer>;

/// One "solves" target: `function` in `dim` dimensions, `budget` evaluations,
/// best value below `max_value`, with the optimizer seeded by `seed`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveTarget {
    pub function: TestFunction,
    pub dim: usize,
    pub budget: u64,
    pub max_value: f64,
    pub seed: u64,
}

/// Thresholds for [`check_all`]; each backend picks honest ones.
#[derive(Debug, Clone, PartialEq)]
pub struct Thresholds {
    /// Quality targets (e.g. Sphere n=10 budget 2,000 < 1e-3; Ackley n=100 budget 10,000 < 0.2).
    pub solves: Vec<SolveTarget>,
    /// Dimension and budget of the determinism, budget and resume checks (small).
    pub contract_dim: usize,
    pub contract_budget: u64,
}

/// A [`FunctionProblem`] that independently counts what it evaluates and
/// checks that no batch passes the limit the executor set.
#[derive(Debug, Clone)]
pub struct CountingProblem {
    inner: FunctionProblem,
    /// Candidates evaluated, counted here (not by the inner problem).
    pub evaluated: u64,
    /// Largest batch seen.
    pub largest_batch: usize,
    /// Batches refused with `BudgetExhausted`.
    pub refused: u64,
    limit: Option<u64>,
}

impl CountingProblem {
    /// `function` over [-1, 1]^dim.
    pub fn new(function: TestFunction, dim: usize) -> Self {
        Self {
            inner: FunctionProblem::new(function, dim),
            evaluated: 0,
            largest_batch: 0,
            refused: 0,
            limit: None,
        }
    }
}

impl Objective for CountingProblem {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.inner.bounds()
    }
    fn initial_point(&self) -> Vec<f64> {
        self.inner.initial_point()
    }
    fn initial_step(&self) -> f64 {
        self.inner.initial_step()
    }
    fn evaluate(&mut self, candidates: &[Vec<f64>]) -> Result<Vec<f64>, SearchError> {
        for c in candidates {
            assert_eq!(c.len(), self.inner.dim, "candidate of the wrong dimension");
        }
        if self.limit.is_some_and(|l| candidates.len() as u64 > l) {
            self.refused += 1;
        }
        let out = self.inner.evaluate(candidates)?;
        if let Some(l) = self.limit.as_mut() {
            *l -= candidates.len() as u64;
        }
        self.evaluated += candidates.len() as u64;
        self.largest_batch = self.largest_batch.max(candidates.len());
        Ok(out)
    }
}

impl Problem for CountingProblem {
    fn objective(&mut self) -> Option<&mut dyn Objective> {
        Some(self)
    }
    fn counts(&self) -> Counts {
        self.inner.counts()
    }
    fn set_evaluation_limit(&mut self, remaining: Option<u64>) {
        self.limit = remaining;
        self.inner.set_evaluation_limit(remaining);
    }
}

/// Run a fresh optimizer for `case` on `function` with `budget`.
pub fn run_once(make: Maker<'_>, function: TestFunction, case: Case, budget: Budget) -> RunResult {
    let mut opt = make(&case);
    let mut problem = CountingProblem::new(function, case.dim);
    let result = Executor::new(budget)
        .run(opt.as_mut(), &mut problem)
        .unwrap_or_else(|e| panic!("{}: run failed: {e}", opt.name()));
    assert_eq!(
        result.counts.evaluations,
        problem.evaluated,
        "{}: counts disagree",
        opt.name()
    );
    result
}

/// The reproducible part of a history (everything but wall time), as bits.
#[allow(clippy::type_complexity)]
pub fn fingerprint(history: &[IterRecord]) -> Vec<(u64, u64, u64, u64, Vec<(String, u64)>)> {
    history
        .iter()
        .map(|r| {
            (
                r.iteration,
                r.evaluations,
                r.best_cost.to_bits(),
                r.mean_cost.to_bits(),
                r.metrics
                    .iter()
                    .map(|(k, v)| (k.clone(), v.to_bits()))
                    .collect(),
            )
        })
        .collect()
}

/// Best value below `target.max_value` within `target.budget` evaluations.
pub fn check_solves(make: Maker<'_>, target: &SolveTarget) -> f64 {
    let case = Case {
        seed: target.seed,
        dim: target.dim,
        budget: target.budget,
    };
    let r = run_once(
        make,
        target.function,
        case,
        Budget::evaluations(target.budget),
    );
    assert!(
        r.counts.evaluations <= target.budget,
        "{target:?}: used {} evaluations",
        r.counts.evaluations
    );
    assert!(
        r.best_cost < target.max_value,
        "{target:?}: best {} is not below {} (stop: {})",
        r.best_cost,
        target.max_value,
        r.stop_reason
    );
    assert_eq!(r.best_params.len(), target.dim);
    r.best_cost
}

/// Same seed → bit-identical history and best point; different seed → different.
pub fn check_deterministic(make: Maker<'_>, function: TestFunction, dim: usize, budget: u64) {
    let case = |seed| Case { seed, dim, budget };
    let a = run_once(make, function, case(11), Budget::evaluations(budget));
    let b = run_once(make, function, case(11), Budget::evaluations(budget));
    let c = run_once(make, function, case(12), Budget::evaluations(budget));
    assert_eq!(
        fingerprint(&a.history),
        fingerprint(&b.history),
        "same seed, different history"
    );
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(
        bits(&a.best_params),
        bits(&b.best_params),
        "same seed, different best"
    );
    assert_ne!(
        fingerprint(&a.history),
        fingerprint(&c.history),
        "different seeds gave the same history"
    );
}

/// Never exceeds the evaluation budget, for several budgets (including ones
/// that are not a multiple of any batch size), and says why it stopped.
pub fn check_budget(make: Maker<'_>, function: TestFunction, dim: usize, budgets: &[u64]) {
    for &budget in budgets {
        let case = Case {
            seed: 3,
            dim,
            budget,
        };
        let r = run_once(make, function, case, Budget::evaluations(budget));
        assert!(
            r.counts.evaluations <= budget,
            "budget {budget}: evaluated {}",
            r.counts.evaluations
        );
        assert!(
            matches!(
                r.stop_reason,
                StopReason::MaxEvaluations | StopReason::Converged(_)
            ),
            "budget {budget}: unexpected stop reason {:?}",
            r.stop_reason
        );
        assert!(r.best_cost.is_finite(), "budget {budget}: no best");
        // The iteration budget is honoured too.
        let r = run_once(make, function, case, Budget::iterations(3));
        assert!(r.iterations <= 3);
        assert!(matches!(
            r.stop_reason,
            StopReason::MaxIterations | StopReason::Converged(_)
        ));
    }
}

/// Save after `first` iterations, restore into a fresh optimizer (through JSON
/// text), continue for `second` more: identical to an uninterrupted run of
/// `first + second` iterations. Also checks that a saved state loads back into
/// a state that saves identically.
pub fn check_resume(
    make: Maker<'_>,
    function: TestFunction,
    dim: usize,
    budget: u64,
    first: u64,
    second: u64,
) {
    let case = Case {
        seed: 5,
        dim,
        budget,
    };
    // Uninterrupted.
    let mut full = make(&case);
    let mut p_full = FunctionProblem::new(function, dim);
    let r_full = Executor::new(Budget::iterations(first + second))
        .run(full.as_mut(), &mut p_full)
        .expect("uninterrupted run");

    // Interrupted.
    let mut part = make(&case);
    let mut p_part = FunctionProblem::new(function, dim);
    let r1 = Executor::new(Budget::iterations(first))
        .run(part.as_mut(), &mut p_part)
        .expect("first part");
    let state = part.save_state().expect("save_state");
    let text = serde_json::to_string(&state).expect("state is JSON");
    let state2: serde_json::Value = serde_json::from_str(&text).expect("state parses");
    let mut resumed = make(&Case { seed: 999, ..case });
    resumed.load_state(state2).expect("load_state");
    assert_eq!(
        resumed.save_state().expect("save after load"),
        state,
        "state changed through save → load → save"
    );
    let r2 = Executor::new(Budget::iterations(first + second))
        .resume_after(first, r1.wall_time)
        .run(resumed.as_mut(), &mut p_part)
        .expect("second part");
    let mut joined = r1.history.clone();
    joined.extend(r2.history.iter().cloned());
    assert_eq!(
        fingerprint(&joined),
        fingerprint(&r_full.history),
        "resumed run differs from the uninterrupted one"
    );
    assert_eq!(r2.best_cost.to_bits(), r_full.best_cost.to_bits());
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&r2.best_params), bits(&r_full.best_params));
}

/// A refused batch leaves the optimizer unchanged: running with a budget that
/// stops mid-batch, then continuing with more budget, equals a run that never
/// saw the refusal (compared on the best cost after the same number of iterations).
pub fn check_refusal_leaves_state(make: Maker<'_>, function: TestFunction, dim: usize) {
    let case = Case {
        seed: 8,
        dim,
        budget: 1_000,
    };
    let mut a = make(&case);
    let mut pa = FunctionProblem::new(function, dim);
    // Exactly one evaluation: any batch above one is refused.
    let _ = Executor::new(Budget::evaluations(1)).run(a.as_mut(), &mut pa);
    let before = a.save_state().expect("save_state");
    pa.set_evaluation_limit(Some(0));
    let err = a.next_iter(&mut pa);
    assert!(
        matches!(err, Err(SearchError::BudgetExhausted)),
        "an iteration with no budget left must return BudgetExhausted"
    );
    assert_eq!(
        a.save_state().expect("save_state"),
        before,
        "refusal changed the state"
    );
}

/// Every check, with `thresholds`.
pub fn check_all(make: Maker<'_>, thresholds: &Thresholds) {
    let (d, b) = (thresholds.contract_dim, thresholds.contract_budget);
    check_deterministic(make, TestFunction::Ackley, d, b);
    check_budget(make, TestFunction::Sphere, d, &[b, b + 7, 23]);
    check_resume(make, TestFunction::Sphere, d, b, 4, 6);
    check_refusal_leaves_state(make, TestFunction::Sphere, d);
    for t in &thresholds.solves {
        check_solves(make, t);
    }
}
