//! The shared optimizer conformance suite, run on full CMA-ES and sep-CMA.

use maple_cmaes::{CmaEs, CmaEsConfig, CmaMode};
use maple_core::search::Optimizer;
use maple_core::search::functions::TestFunction;
use maple_optimizer_conformance::{Case, SolveTarget, Thresholds, check_all, check_solves};

fn maker(mode: CmaMode) -> impl Fn(&Case) -> Box<dyn Optimizer> {
    move |c: &Case| {
        Box::new(CmaEs::new(CmaEsConfig::default().with_mode(mode), c.seed).expect("valid"))
    }
}

fn contracts() -> Thresholds {
    Thresholds {
        solves: vec![SolveTarget {
            function: TestFunction::Sphere,
            dim: 10,
            budget: 2_000,
            max_value: 1e-3,
            seed: 1,
        }],
        contract_dim: 10,
        contract_budget: 300,
    }
}

fn ackley_100(seed: u64) -> SolveTarget {
    SolveTarget {
        function: TestFunction::Ackley,
        dim: 100,
        budget: 10_000,
        // ZOOpt's RACOS threshold is 0.2; CMA-ES reaches ~1e-4 here (seeds 1, 2).
        max_value: 1e-2,
        seed,
    }
}

#[test]
fn full_cmaes_conforms() {
    check_all(&maker(CmaMode::Full), &contracts());
}

#[test]
fn sep_cmaes_conforms() {
    check_all(&maker(CmaMode::Separable), &contracts());
}

#[test]
fn full_cmaes_solves_ackley_100() {
    for seed in [1, 2] {
        let v = check_solves(&maker(CmaMode::Full), &ackley_100(seed));
        eprintln!("cmaes full ackley-100 seed {seed}: {v}");
    }
}

#[test]
fn sep_cmaes_solves_ackley_100() {
    for seed in [1, 2] {
        let v = check_solves(&maker(CmaMode::Separable), &ackley_100(seed));
        eprintln!("sep-cmaes ackley-100 seed {seed}: {v}");
    }
}

#[test]
fn auto_mode_switches_at_the_threshold() {
    use maple_core::search::{Budget, Executor, functions::FunctionProblem};
    for (dim, sep) in [(100, false), (101, true)] {
        let mut opt = CmaEs::new(CmaEsConfig::default(), 0).expect("valid");
        let mut p = FunctionProblem::new(TestFunction::Sphere, dim);
        Executor::new(Budget::iterations(1))
            .optimize(&mut opt, &mut p)
            .expect("runs");
        assert_eq!(opt.is_separable(), Some(sep));
    }
}
