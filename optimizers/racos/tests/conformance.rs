//! The shared optimizer conformance suite, run on every RACOS variant.

use maple_core::search::Optimizer;
use maple_core::search::functions::TestFunction;
use maple_optimizer_conformance::{Case, SolveTarget, Thresholds, check_all, check_solves};
use maple_racos::{Racos, RacosConfig, RacosMode};

fn maker(mode: RacosMode) -> impl Fn(&Case) -> Box<dyn Optimizer> {
    move |c: &Case| {
        let config = RacosConfig::zoopt()
            .with_budget_hint(c.budget)
            .with_mode(mode)
            .expect("valid mode");
        Box::new(Racos::new(config, c.seed).expect("valid config"))
    }
}

fn contracts() -> Thresholds {
    Thresholds {
        solves: vec![SolveTarget {
            function: TestFunction::Sphere,
            dim: 10,
            budget: 2_000,
            max_value: 0.05,
            seed: 1,
        }],
        contract_dim: 10,
        contract_budget: 300,
    }
}

fn ackley_100(seed: u64) -> SolveTarget {
    // ZOOpt's own test: Ackley n=100, budget 10,000, value < 0.2.
    SolveTarget {
        function: TestFunction::Ackley,
        dim: 100,
        budget: 10_000,
        max_value: 0.2,
        seed,
    }
}

#[test]
fn sracos_conforms() {
    let make = maker(RacosMode::Sequential);
    check_all(&make, &contracts());
}

#[test]
fn batch_racos_conforms() {
    let make = maker(RacosMode::Batch);
    check_all(&make, &contracts());
}

#[test]
fn parallel_racos_conforms() {
    let make = maker(RacosMode::Parallel { batch: 8 });
    check_all(&make, &contracts());
}

#[test]
fn sracos_solves_zoopt_ackley_100() {
    let make = maker(RacosMode::Sequential);
    for seed in [77, 1, 2] {
        let v = check_solves(&make, &ackley_100(seed));
        eprintln!("sracos ackley-100 seed {seed}: {v}");
    }
}

#[test]
fn batch_racos_solves_zoopt_ackley_100() {
    let make = maker(RacosMode::Batch);
    for seed in [1, 2, 3] {
        let v = check_solves(&make, &ackley_100(seed));
        eprintln!("racos ackley-100 seed {seed}: {v}");
    }
}

#[test]
fn parallel_racos_solves_ackley_100() {
    let make = maker(RacosMode::Parallel { batch: 8 });
    for seed in [1, 2] {
        let v = check_solves(&make, &ackley_100(seed));
        eprintln!("parallel racos ackley-100 seed {seed}: {v}");
    }
}
