//! The optimizer conformance suite: checks every backend's tests run.
//!
//! In the spirit of Gymnasium's `check_env` and dm_env's test mixin: one set of
//! public functions, each panicking with a clear message when a contract is
//! broken. The contracts:
//! - **solves**: reaches a value below a threshold on ZOOpt's shifted Sphere /
//!   Ackley ([`maple_core::search::functions`]) within an evaluation budget;
//! - **deterministic**: same seed → bit-identical history; different seed →
//!   different history;
//! - **budget**: stops within the evaluation budget (which the executor's
//!   guard enforces), and reports why it stopped;
//! - **resume**: `save_state` → JSON text → `load_state` into a fresh optimizer →
//!   continuing gives the same result as an uninterrupted run.
//!
//! A backend is handed to the suite as a maker `&dyn Fn(&Case) -> Box<dyn Optimizer>`:
//! the case carries the seed, and the dimension and budget of the run, since some
//! methods set themselves up from the budget (RACOS's `auto_set`).
#![forbid(unsafe_code)]

use maple_core::search::functions::{FunctionProblem, TestFunction};
use maple_core::search::{Budget, Executor, IterRecord, Optimizer, SearchResult, StopReason};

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

/// Run a fresh optimizer for `case` on `function` with `budget`. The
/// executor's guard enforces the budget and counts the evaluations; the
/// checks below hold the optimizer to what the guard saw.
pub fn run_once(
    make: Maker<'_>,
    function: TestFunction,
    case: Case,
    budget: Budget,
) -> SearchResult {
    let mut opt = make(&case);
    let mut problem = FunctionProblem::new(function, case.dim);
    let result = Executor::new(budget)
        .optimize(opt.as_mut(), &mut problem)
        .unwrap_or_else(|e| panic!("{}: search failed: {e}", opt.name()));
    assert_eq!(
        result.history.last().map_or(0, |r| r.evaluations),
        result.counts.evaluations,
        "{}: the last record and the result disagree on evaluations",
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
        .optimize(full.as_mut(), &mut p_full)
        .expect("uninterrupted run");

    // Interrupted.
    let mut part = make(&case);
    let mut p_part = FunctionProblem::new(function, dim);
    let r1 = Executor::new(Budget::iterations(first))
        .optimize(part.as_mut(), &mut p_part)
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
        .resume(r1.history.clone())
        .optimize(resumed.as_mut(), &mut p_part)
        .expect("second part");
    assert_eq!(
        fingerprint(&r2.history),
        fingerprint(&r_full.history),
        "resumed run differs from the uninterrupted one"
    );
    assert_eq!(r2.best_cost.to_bits(), r_full.best_cost.to_bits());
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&r2.best_params), bits(&r_full.best_params));
}

/// A refused batch leaves the optimizer unchanged: a search whose budget
/// (one evaluation) refuses the first batch ends with the state `init` left.
pub fn check_refusal_leaves_state(make: Maker<'_>, function: TestFunction, dim: usize) {
    let case = Case {
        seed: 8,
        dim,
        budget: 1_000,
    };
    let mut refused = make(&case);
    let mut p = FunctionProblem::new(function, dim);
    let r = Executor::new(Budget::evaluations(1))
        .optimize(refused.as_mut(), &mut p)
        .expect("a refused batch ends the search cleanly");
    let mut fresh = make(&case);
    fresh
        .init(&mut FunctionProblem::new(function, dim))
        .expect("init");
    if r.counts.evaluations == 0 {
        assert_eq!(r.stop_reason, StopReason::MaxEvaluations);
        assert_eq!(
            refused.save_state().expect("save_state"),
            fresh.save_state().expect("save_state"),
            "refusal changed the state"
        );
    }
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
