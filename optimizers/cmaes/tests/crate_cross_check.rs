//! Cross-check of the full mode against the `cmaes` crate (0.2.2), where the
//! crate works: its own loop on a plain closure. Both must solve the sphere
//! to a similar accuracy with the same population and evaluation budget.

use cmaes::{CMAESOptions, DVector};
use maple_cmaes::{CmaEs, CmaEsConfig, CmaMode};
use maple_core::search::functions::{FunctionProblem, TestFunction};
use maple_core::search::{Budget, Executor};

#[test]
fn full_mode_is_as_good_as_the_crate_on_the_sphere() {
    let (dim, budget) = (10, 2_000);
    let mut ours_worst: f64 = 0.0;
    let mut crate_worst: f64 = 0.0;
    for seed in 0..5 {
        let mut opt =
            CmaEs::new(CmaEsConfig::default().with_mode(CmaMode::Full), seed).expect("valid");
        let mut p = FunctionProblem::new(TestFunction::Sphere, dim);
        let ours = Executor::new(Budget::evaluations(budget))
            .optimize(&mut opt, &mut p)
            .expect("runs")
            .best_cost;
        let f = |x: &DVector<f64>| TestFunction::Sphere.value(x.as_slice());
        let mut state = CMAESOptions::new(vec![0.0; dim], 0.5)
            .seed(seed)
            .max_function_evals(budget as usize)
            .build(f)
            .expect("valid crate options");
        let theirs = state
            .run()
            .overall_best
            .map(|b| b.value)
            .expect("the crate ran");
        ours_worst = ours_worst.max(ours);
        crate_worst = crate_worst.max(theirs);
    }
    eprintln!("worst of 5 seeds: ours {ours_worst:e}, crate {crate_worst:e}");
    assert!(ours_worst < 1e-6, "ours {ours_worst}");
    // Within three orders of magnitude of the crate's accuracy.
    assert!(
        ours_worst < crate_worst.max(1e-12) * 1e3,
        "ours {ours_worst} vs crate {crate_worst}"
    );
}
