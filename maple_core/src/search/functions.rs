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

/// A test function as a [`Problem`] with the black-box capability, counting evaluations.
#[derive(Debug, Clone)]
pub struct FunctionProblem {
    pub function: TestFunction,
    pub dim: usize,
    counts: Counts,
    limit: Option<u64>,
}

impl FunctionProblem {
    /// `function` over [-1, 1]^dim.
    pub fn new(function: TestFunction, dim: usize) -> Self {
        Self {
            function,
            dim,
            counts: Counts::default(),
            limit: None,
        }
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
        if let Some(l) = self.limit {
            if candidates.len() as u64 > l {
                return Err(SearchError::BudgetExhausted);
            }
            self.limit = Some(l - candidates.len() as u64);
        }
        self.counts.evaluations += candidates.len() as u64;
        Ok(candidates.iter().map(|c| self.function.value(c)).collect())
    }
}

impl Problem for FunctionProblem {
    fn objective(&mut self) -> Option<&mut dyn Objective> {
        Some(self)
    }
    fn counts(&self) -> Counts {
        self.counts
    }
    fn set_evaluation_limit(&mut self, remaining: Option<u64>) {
        self.limit = remaining;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn optimum_is_zero_at_point_two() {
        let x = vec![0.2; 10];
        assert!(TestFunction::Sphere.value(&x).abs() < 1e-15);
        assert!(TestFunction::Ackley.value(&x).abs() < 1e-12);
        assert!(TestFunction::Ackley.value(&[0.0; 10]) > 0.5);
    }

    #[test]
    fn evaluation_limit_refuses_oversized_batches() {
        let mut p = FunctionProblem::new(TestFunction::Sphere, 2);
        p.set_evaluation_limit(Some(3));
        assert!(p.evaluate(&[vec![0.0; 2], vec![0.0; 2]]).is_ok());
        assert!(matches!(
            p.evaluate(&[vec![0.0; 2], vec![0.0; 2]]),
            Err(SearchError::BudgetExhausted)
        ));
        assert_eq!(p.counts().evaluations, 2);
    }
}
