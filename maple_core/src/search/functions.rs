//! Test functions for the optimizer conformance suite and `maple bench optimizers`.
//!
//! As in ZOOpt's tests: minimisation over [-1, 1]^n with the optimum shifted to
//! 0.2 in every coordinate.

use super::{Counts, Objective, Problem, SearchError};

/// Which test function.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TestFunction {
    /// Σ(xᵢ−0.2)².
    Sphere,
    /// −20·exp(−0.2·√(mean((xᵢ−0.2)²))) − exp(mean(cos 2π(xᵢ−0.2))) + 20 + e.
    Ackley,
}

impl TestFunction {
    /// Parse `sphere` or `ackley`.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "sphere" => Some(Self::Sphere),
            "ackley" => Some(Self::Ackley),
            _ => None,
        }
    }

    /// The value at `x`.
    pub fn value(self, x: &[f64]) -> f64 {
        let n = x.len() as f64;
        match self {
            Self::Sphere => x.iter().map(|v| (v - 0.2).powi(2)).sum(),
            Self::Ackley => {
                let sq = x.iter().map(|v| (v - 0.2).powi(2)).sum::<f64>() / n;
                let cs = x
                    .iter()
                    .map(|v| (2.0 * std::f64::consts::PI * (v - 0.2)).cos())
                    .sum::<f64>()
                    / n;
                -20.0 * (-0.2 * sq.sqrt()).exp() - cs.exp() + 20.0 + std::f64::consts::E
            }
        }
    }
}

/// A test function as a [`Problem`] with the black-box capability (the
/// executor's guard counts its evaluations and enforces the budget).
#[derive(Debug, Clone)]
pub struct FunctionProblem {
    pub function: TestFunction,
    pub dim: usize,
}

impl FunctionProblem {
    /// `function` over [-1, 1]^dim.
    pub fn new(function: TestFunction, dim: usize) -> Self {
        Self { function, dim }
    }
}

impl Objective for FunctionProblem {
    fn dim(&self) -> usize {
        self.dim
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (vec![-1.0; self.dim], vec![1.0; self.dim])
    }
    fn initial_point(&self) -> Vec<f64> {
        vec![0.0; self.dim]
    }
    fn initial_step(&self) -> f64 {
        0.5
    }
    fn evaluate(&mut self, candidates: &[Vec<f64>]) -> Result<Vec<f64>, SearchError> {
        Ok(candidates.iter().map(|c| self.function.value(c)).collect())
    }
}

impl Problem for FunctionProblem {
    fn objective(&mut self) -> Option<&mut dyn Objective> {
        Some(self)
    }
    fn objective_ref(&self) -> Option<&dyn Objective> {
        Some(self)
    }
    fn counts(&self) -> Counts {
        Counts::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::search::{Budget, Executor, IterReport, Optimizer, StopReason};

    #[test]
    fn optimum_is_zero_at_point_two() {
        let x = vec![0.2; 10];
        assert!(TestFunction::Sphere.value(&x).abs() < 1e-15);
        assert!(TestFunction::Ackley.value(&x).abs() < 1e-12);
        assert!(TestFunction::Ackley.value(&[0.0; 10]) > 0.5);
    }

    /// Asks for batches of a fixed size at the origin; counts its `init` calls.
    struct Fixed {
        batch: usize,
        inits: u32,
        best: Option<(Vec<f64>, f64)>,
        candidate: Vec<f64>,
    }

    impl Optimizer for Fixed {
        fn name(&self) -> &'static str {
            "fixed"
        }
        fn init(&mut self, problem: &mut dyn Problem) -> Result<(), SearchError> {
            self.inits += 1;
            let obj = problem.objective().expect("objective");
            if self.candidate.is_empty() {
                self.candidate = vec![0.0; obj.dim()];
            }
            Ok(())
        }
        fn next_iter(&mut self, problem: &mut dyn Problem) -> Result<IterReport, SearchError> {
            let obj = problem.objective().expect("objective");
            let costs = obj.evaluate(&vec![self.candidate.clone(); self.batch])?;
            self.best = Some((self.candidate.clone(), costs[0]));
            Ok(IterReport {
                best_cost: costs[0],
                mean_cost: costs[0],
                ..IterReport::default()
            })
        }
        fn solution(&self) -> Option<(&[f64], f64)> {
            self.best.as_ref().map(|(x, f)| (x.as_slice(), *f))
        }
        fn save_state(&self) -> Result<serde_json::Value, SearchError> {
            Ok(serde_json::Value::Null)
        }
        fn load_state(&mut self, _: serde_json::Value) -> Result<(), SearchError> {
            Ok(())
        }
    }

    fn fixed(batch: usize, candidate: Vec<f64>) -> Fixed {
        Fixed {
            batch,
            inits: 0,
            best: None,
            candidate,
        }
    }

    #[test]
    fn the_guard_refuses_a_batch_past_the_evaluation_budget_and_counts_the_rest() {
        let mut opt = fixed(2, Vec::new());
        let mut p = FunctionProblem::new(TestFunction::Sphere, 2);
        let r = Executor::new(Budget::evaluations(3))
            .optimize(&mut opt, &mut p)
            .unwrap();
        assert_eq!(r.counts.evaluations, 2);
        assert_eq!(r.stop_reason, StopReason::MaxEvaluations);
        assert_eq!(opt.inits, 1);
    }

    #[test]
    fn the_guard_refuses_candidates_of_the_wrong_length_or_not_finite() {
        let mut p = FunctionProblem::new(TestFunction::Sphere, 2);
        let e = Executor::new(Budget::iterations(1))
            .optimize(&mut fixed(1, vec![0.0; 3]), &mut p)
            .unwrap_err();
        assert!(e.to_string().contains("3 values"), "{e}");
        let e = Executor::new(Budget::iterations(1))
            .optimize(&mut fixed(1, vec![0.0, f64::NAN]), &mut p)
            .unwrap_err();
        assert!(e.to_string().contains("non-finite"), "{e}");
    }

    #[test]
    fn init_runs_on_a_fresh_search_and_not_on_resume() {
        let mut opt = fixed(1, Vec::new());
        let mut p = FunctionProblem::new(TestFunction::Sphere, 2);
        let first = Executor::new(Budget::iterations(2))
            .optimize(&mut opt, &mut p)
            .unwrap();
        let rest = Executor::new(Budget::iterations(4))
            .resume(first.history.clone())
            .optimize(&mut opt, &mut p)
            .unwrap();
        assert_eq!(opt.inits, 1);
        assert_eq!(rest.iterations, 4);
        assert_eq!(rest.history.len(), 4);
        assert_eq!(rest.counts.evaluations, 4);
    }

    struct FailingObserver(u32);
    impl crate::search::Observer for FailingObserver {
        fn observe(
            &mut self,
            _: &crate::search::IterRecord,
            _: &dyn Optimizer,
            _: &dyn Problem,
        ) -> Result<(), SearchError> {
            self.0 += 1;
            Err(SearchError::Observer("disk full".into()))
        }
    }

    #[test]
    fn an_observer_error_stops_the_search_at_once() {
        let mut obs = FailingObserver(0);
        let mut p = FunctionProblem::new(TestFunction::Sphere, 2);
        let e = Executor::new(Budget::iterations(5))
            .observe(&mut obs)
            .optimize(&mut fixed(1, Vec::new()), &mut p)
            .unwrap_err();
        assert!(e.to_string().contains("disk full"), "{e}");
        assert_eq!(obs.0, 1);
    }
}
