//! Unreachable requests ([parent module](super)): the nearest admissible answer, from the
//! active-set method on the least-squares problem or, failing that, projected gradient, and the
//! recovery of a boundary request that comes out unreachable by round-off.

use nalgebra::{DMatrix, DVector};

use crate::allocation::active_set::{self, ActiveSetOutcome};
use crate::allocation::error::AllocationError;

use super::kkt::finite;
use super::{
    active_set_iterations, BoxQp, BoxQpData, BoxQpSolution, SolveMethod, LEAST_SQUARES_ACCEPTANCE,
};

impl BoxQp {
    /// A request that lies on the boundary of what the variables can produce may come out
    /// unreachable by round-off (a residual of 1e-15 of the torques). Then the least-squares
    /// answer, with its multipliers divided by δ, is a KKT point of the original problem
    /// (2 δ w x = Gᵀμ + λ − ν becomes 2 w x = Gᵀ(μ/δ) + (λ − ν)/δ): it is returned as the
    /// solution if it passes the KKT check.
    pub(super) fn feasible_within_tolerance(
        &self,
        g: &DMatrix<f64>,
        b: &DVector<f64>,
        error: AllocationError,
    ) -> Result<BoxQpSolution, AllocationError> {
        let AllocationError::Infeasible {
            least_violating,
            regularisation,
            ..
        } = &error
        else {
            return Err(error);
        };
        let rescaled = BoxQpSolution {
            x: least_violating.x.clone(),
            equality_multipliers: &least_violating.equality_multipliers / *regularisation,
            lower_bound_multipliers: &least_violating.lower_bound_multipliers / *regularisation,
            upper_bound_multipliers: &least_violating.upper_bound_multipliers / *regularisation,
            method: least_violating.method,
            iterations: least_violating.iterations,
        };
        if self.data.accepts(g, b, &rescaled) {
            Ok(rescaled)
        } else {
            Err(error)
        }
    }

    /// The nearest admissible answer to an unreachable request (module documentation).
    pub(super) fn nearest_admissible(&self, g: &DMatrix<f64>, b: &DVector<f64>) -> AllocationError {
        let (l, n) = g.shape();
        let delta = self.data.least_squares_regularisation(g, b);
        // min δ Σ w x² + Σ e², [G −I] (x, e) = b, e free.
        let mut weights: Vec<f64> = self.data.weights.iter().map(|w| delta * w).collect();
        weights.extend(std::iter::repeat_n(1.0, l));
        let mut lower: Vec<f64> = self.data.lower.iter().copied().collect();
        lower.extend(std::iter::repeat_n(f64::NEG_INFINITY, l));
        let mut upper: Vec<f64> = self.data.upper.iter().copied().collect();
        upper.extend(std::iter::repeat_n(f64::INFINITY, l));
        let relaxed = DMatrix::from_fn(l, n + l, |k, i| {
            if i < n {
                g[(k, i)]
            } else if i - n == k {
                -1.0
            } else {
                0.0
            }
        });
        let outcome = active_set::solve(
            &weights,
            &lower,
            &upper,
            &relaxed,
            b,
            active_set_iterations(n + l, l),
        );
        let least_squares_residual = |solution: &BoxQpSolution| {
            self.data
                .least_squares_kkt_residuals(g, b, solution, delta)
                .max()
        };
        let from_active_set = match outcome {
            ActiveSetOutcome::Solved(s) => {
                let x = s.x.rows(0, n).into_owned();
                let solution = BoxQpSolution {
                    equality_multipliers: (b - g * &x) * 2.0,
                    x,
                    lower_bound_multipliers: s.lower_bound_multipliers.rows(0, n).into_owned(),
                    upper_bound_multipliers: s.upper_bound_multipliers.rows(0, n).into_owned(),
                    method: SolveMethod::ActiveSet,
                    iterations: s.iterations,
                };
                finite(&solution).then_some(solution)
            }
            _ => None,
        };
        // The active-set answer unless it misses the acceptance and projected gradient does
        // better.
        let solution = match from_active_set {
            Some(s) if least_squares_residual(&s) <= LEAST_SQUARES_ACCEPTANCE => s,
            candidate => {
                let fallback = bounded_least_squares(&self.data, g, b, delta);
                match candidate {
                    Some(s) if least_squares_residual(&s) <= least_squares_residual(&fallback) => s,
                    _ => fallback,
                }
            }
        };
        AllocationError::Infeasible {
            step: self.step,
            residual: (g * &solution.x - b).norm(),
            least_violating: Box::new(solution),
            regularisation: delta,
        }
    }
}

/// The last resort for an unreachable request: accelerated projected gradient (FISTA with
/// adaptive restart) on ‖G x − b‖² + δ Σ w x² over the box, from the box's centre, with step
/// 1/L (L = 2 ‖G‖_F² + 2 δ max w bounds the gradient's Lipschitz constant) and at most 20 000
/// iterations, so it cannot stall. The multipliers are those the gradient implies at the end.
fn bounded_least_squares(
    data: &BoxQpData,
    g: &DMatrix<f64>,
    b: &DVector<f64>,
    delta: f64,
) -> BoxQpSolution {
    let n = g.ncols();
    let lipschitz =
        (2.0 * g.norm_squared() + 2.0 * delta * data.weights.amax()).max(f64::MIN_POSITIVE);
    let project = |x: &mut DVector<f64>| {
        for i in 0..n {
            x[i] = x[i].clamp(data.lower[i], data.upper[i]);
        }
    };
    let gradient = |x: &DVector<f64>| -> DVector<f64> {
        let mut grad = g.tr_mul(&(g * x - b)) * 2.0;
        for i in 0..n {
            grad[i] += 2.0 * delta * data.weights[i] * x[i];
        }
        grad
    };
    let mut x = DVector::from_fn(n, |i, _| 0.5 * (data.lower[i] + data.upper[i]));
    project(&mut x);
    let mut extrapolated = x.clone();
    let mut momentum: f64 = 1.0;
    let mut iterations = 0;
    for _ in 0..20_000 {
        iterations += 1;
        let mut next = &extrapolated - gradient(&extrapolated) / lipschitz;
        project(&mut next);
        let step = &next - &x;
        let change = step.amax();
        // Restart when the step turns against the gradient at the extrapolated point.
        let restart = (&extrapolated - &next).dot(&step) > 0.0;
        let next_momentum = if restart {
            1.0
        } else {
            0.5 * (1.0 + (1.0 + 4.0 * momentum * momentum).sqrt())
        };
        extrapolated = if restart {
            next.clone()
        } else {
            &next + step * ((momentum - 1.0) / next_momentum)
        };
        momentum = next_momentum;
        x = next;
        if change <= 1e-15 * (1.0 + x.amax()) {
            break;
        }
    }
    let grad = gradient(&x);
    let mut lower = DVector::zeros(n);
    let mut upper = DVector::zeros(n);
    for i in 0..n {
        if x[i] <= data.lower[i] {
            lower[i] = grad[i].max(0.0);
        } else if x[i] >= data.upper[i] {
            upper[i] = (-grad[i]).max(0.0);
        }
    }
    BoxQpSolution {
        equality_multipliers: (b - g * &x) * 2.0,
        x,
        lower_bound_multipliers: lower,
        upper_bound_multipliers: upper,
        method: SolveMethod::ProjectedGradient,
        iterations,
    }
}
