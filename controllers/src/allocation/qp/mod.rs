//! The one quadratic program behind all three steps of the algorithm: a diagonal-weighted
//! box-constrained least-norm problem
//!
//! ```text
//!     minimise   Σ_i w_i x_i²
//!     subject to G x = b,   lb ≤ x ≤ ub.
//! ```
//!
//! Step 1 (eq. 3) and Step 3 (eq. 6) are this problem with x = f, G = A, w_i = 1/PCSA_i²
//! (Crowninshield's cost (2) with r = 2) and b = τ0 or b = τ0 − E p_d; Step 2 (eq. 5) is it
//! with x = p, G = E, w_i = 1/C_i² and b = τ0 − A f_d.
//!
//! # Multipliers and their signs
//!
//! With the Lagrangian L = Σ w_i x_i² − μᵀ(G x − b) − λᵀ(x − lb) − νᵀ(ub − x), a solution
//! satisfies
//!
//! ```text
//!     stationarity     2 w ∘ x = Gᵀ μ + λ − ν          (eq. 13 of the paper, q = Aᵀμ + λ)
//!     primal           G x = b,  lb ≤ x ≤ ub           (eqs. 8, 9)
//!     dual             λ ≥ 0,  ν ≥ 0                   (eq. 9)
//!     complementarity  λ ∘ (x − lb) = 0,  ν ∘ (ub − x) = 0.
//! ```
//!
//! μ is the paper's μ (h_i = τ_i − a_iᵀ f, eq. 7) and λ the paper's λ for the lower bounds
//! g_j = lb_j − f_j ≤ 0 (the paper writes lb = 0); ν belongs to the upper bounds
//! f_j − ub_j ≤ 0 that section IV omits.
//!
//! # Solvers
//!
//! [`BoxQp`] tries, in this order, until one returns a point that passes the KKT check
//! ([`BoxQpData::relative_kkt_residuals`] within [`KKT_ACCEPTANCE`]):
//!
//! 0. the cheapest point of the box, clamp(0, lb, ub), when it already meets G x = b within
//!    the tolerance (zero torque; Step 2 at α = 1, where b is round-off): exact, no solver;
//! 1. the dual Newton method of [`super::dual_newton`], warm-started from the last multipliers
//!    (about 1 µs; it gives up on degenerate, boundary and unreachable frames);
//! 2. the dual active-set method of [`super::active_set`] (Goldfarb-Idnani), exact on the
//!    degenerate and boundary frames (zero torque, a single feasible point, active bounds), with
//!    rows and columns equilibrated, finite termination and an iteration cap; it also
//!    certifies infeasibility;
//! 3. clarabel ([`super::clarabel_qp`]), built afresh for the frame (its equilibration comes
//!    from this frame's data), whose answer is accepted, whatever its status (Solved,
//!    AlmostSolved, InsufficientProgress, MaxIterations, ...), if it passes the KKT check, or,
//!    failing that, the looser [`CLARABEL_ACCEPTANCE`].
//!
//! [`SolverChoice::ClarabelOnly`] starts at clarabel and turns to the active-set method only
//! when clarabel's answer fails the KKT check.
//!
//! # Unreachable requests
//!
//! When no point of the box satisfies G x = b the answer is the nearest admissible one: the x
//! within the bounds that minimises the torque residual ‖G x − b‖, regularised by a tiny
//! multiple of the cost so that it is unique,
//!
//! ```text
//!     minimise ‖G x − b‖² + δ Σ w_i x_i²   subject to   lb ≤ x ≤ ub,
//! ```
//!
//! (δ = [`LEAST_SQUARES_REGULARISATION`] τ_s² / max_i w_i m_i², τ_s the largest torque the
//! variables can produce, m_i = max(|lb_i|, |ub_i|)), solved by the active-set method as
//! min δ Σ w x² + ‖e‖² subject to G x − e = b, or, should that fail, by projected gradient
//! with a fixed iteration budget (which cannot stall). Its multipliers satisfy
//! 2 δ w ∘ x = Gᵀμ + λ − ν with μ = 2 (b − G x) ([`BoxQpData::least_squares_kkt_residuals`]).
//! It comes back as [`AllocationError::Infeasible`]; no frame ends in any other error once its
//! data are finite and of the right sizes.

use nalgebra::{DMatrix, DVector};

use super::active_set::{self, ActiveSetOutcome};
use super::clarabel_qp::ClarabelBoxQp;
use super::dual_newton::{DualNewton, DualNewtonSettings};
use super::error::{check_len, AllocationError, AllocationStep};

mod kkt;
mod nearest;

use kkt::finite;
pub use kkt::{BoxQpData, KktResiduals};

/// A solution is accepted when every relative KKT residual
/// ([`BoxQpData::relative_kkt_residuals`]) is at most this.
pub const KKT_ACCEPTANCE: f64 = 1e-9;

/// A clarabel answer that misses [`KKT_ACCEPTANCE`] is still taken, when no exact method
/// solved the frame, if its relative KKT residuals are at most this (an interior point stops
/// short of the bounds).
pub const CLARABEL_ACCEPTANCE: f64 = 1e-6;

/// δ of the least-squares problem of unreachable requests, relative (module documentation).
/// The regularisation raises the squared residual by O(δ²) only, and a larger δ keeps the
/// problem better conditioned (its dual Hessian has eigenvalues from 1 to about 1/δ).
pub const LEAST_SQUARES_REGULARISATION: f64 = 1e-6;

/// An unreachable request whose least-squares residual is at most this fraction of the torque
/// scale τ_s is also given to clarabel (it may be a boundary request the active-set method
/// misjudged by round-off); the residual of the regularised least-squares answer to a
/// reachable request is O(δ) τ_s.
const NEAR_FEASIBLE: f64 = 1e-4;

/// The answer to an unreachable request is accepted from the active-set method when its
/// relative least-squares KKT residuals ([`BoxQpData::least_squares_kkt_residuals`]) are at
/// most this (the least-squares problem is conditioned like 1/δ, so it is looser than
/// [`KKT_ACCEPTANCE`]).
pub const LEAST_SQUARES_ACCEPTANCE: f64 = 1e-7;

/// Which method solved a program.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolveMethod {
    /// No solver: the cheapest point of the box already meets the torques (zero torque).
    BoxMinimum,
    /// The specialised dual Newton method ([`super::dual_newton`]).
    DualNewton,
    /// The dual active-set method ([`super::active_set`]).
    ActiveSet,
    /// The clarabel interior-point solver.
    Clarabel,
    /// Projected gradient on the least-squares problem of an unreachable request (the last
    /// resort, with a fixed iteration budget).
    ProjectedGradient,
}

/// Which methods a [`BoxQp`] may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolverChoice {
    /// Dual Newton first, then the active-set method, then clarabel (module documentation).
    DualNewtonWithFallback,
    /// The active-set method, then clarabel.
    ActiveSetOnly,
    /// Clarabel first, the active-set method if its answer fails the KKT check (unreachable
    /// requests still get their least-squares answer).
    ClarabelOnly,
}

/// A solution of the box QP with its KKT multipliers (signs as in the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct BoxQpSolution {
    /// x (N): muscle forces f or actuator driving forces p.
    pub x: DVector<f64>,
    /// μ: multipliers of G x = b (N/m² per N m of torque; the paper's μ, eq. 16).
    pub equality_multipliers: DVector<f64>,
    /// λ ≥ 0: multipliers of the lower bounds x ≥ lb (the paper's λ, eq. 16).
    pub lower_bound_multipliers: DVector<f64>,
    /// ν ≥ 0: multipliers of the upper bounds x ≤ ub.
    pub upper_bound_multipliers: DVector<f64>,
    /// Which method produced it.
    pub method: SolveMethod,
    /// Newton, active-set or interior-point iterations.
    pub iterations: u32,
}

/// A reusable solver of one box QP: fixed weights, bounds and sizes; G and b given per solve.
/// Its only state between solves is the warm start of the dual Newton method (the last
/// multipliers μ), which [`Self::warm_start`] and [`Self::set_warm_start`] expose so that a
/// caller can save and restore it (an FMU state) and continue bit for bit.
#[derive(Debug)]
pub struct BoxQp {
    step: AllocationStep,
    data: BoxQpData,
    rows: usize,
    choice: SolverChoice,
    newton: DualNewton,
    clarabel: ClarabelBoxQp,
    warm_start: Option<DVector<f64>>,
}

impl BoxQp {
    /// A solver for `rows` equality rows and the variables of `data`, used as `step` in errors.
    pub fn new(
        step: AllocationStep,
        data: BoxQpData,
        rows: usize,
        choice: SolverChoice,
        newton: DualNewtonSettings,
    ) -> Self {
        let n = data.len();
        Self {
            step,
            newton: DualNewton::new(newton, rows, n),
            clarabel: ClarabelBoxQp::new(step, &data, rows),
            data,
            rows,
            choice,
            warm_start: None,
        }
    }

    /// The weights and bounds.
    pub fn data(&self) -> &BoxQpData {
        &self.data
    }

    fn check_sizes(&self, g: &DMatrix<f64>, b: &DVector<f64>) -> Result<(), AllocationError> {
        check_len("equality rows of G", self.rows, g.nrows())?;
        check_len("variables (columns of G)", self.data.len(), g.ncols())?;
        check_len("right-hand side b", self.rows, b.len())
    }

    /// Solves G x = b with the configured methods (module documentation). G is rows x
    /// variables. An unreachable b is [`AllocationError::Infeasible`] with the nearest
    /// admissible answer.
    pub fn solve(
        &mut self,
        g: &DMatrix<f64>,
        b: &DVector<f64>,
    ) -> Result<BoxQpSolution, AllocationError> {
        self.check_sizes(g, b)?;
        if let Some(solution) = self.box_minimum(g, b) {
            self.warm_start = Some(solution.equality_multipliers.clone());
            return Ok(solution);
        }
        if self.choice == SolverChoice::DualNewtonWithFallback {
            if let Some(solution) = self
                .newton
                .solve(&self.data, g, b, self.warm_start.as_ref())
            {
                if self.data.accepts(g, b, &solution) {
                    self.warm_start = Some(solution.equality_multipliers.clone());
                    return Ok(solution);
                }
            }
        }
        let result = match self.choice {
            SolverChoice::ClarabelOnly => self.clarabel_then_least_squares(g, b, false),
            _ => match self.solve_active_set(g, b) {
                ActiveSetOutcome::Solved(solution) => Ok(solution),
                ActiveSetOutcome::Infeasible => {
                    let nearest = self.nearest_admissible(g, b);
                    match &nearest {
                        // Within O(δ) of feasible: the request may lie on the boundary of what
                        // the variables can produce, where the active-set method's
                        // dependence tests decide by round-off; clarabel gets a say.
                        AllocationError::Infeasible { residual, .. }
                            if *residual <= NEAR_FEASIBLE * self.data.torque_scale(g, b) =>
                        {
                            match self.clarabel.solve(&self.data, g, b) {
                                Some(s) if self.data.accepts(g, b, &s) => Ok(s),
                                _ => Err(nearest),
                            }
                        }
                        _ => Err(nearest),
                    }
                }
                ActiveSetOutcome::Failed(_) => self.clarabel_then_least_squares(g, b, true),
            },
        };
        let result = result.or_else(|e| self.feasible_within_tolerance(g, b, e));
        self.warm_start = result
            .as_ref()
            .ok()
            .map(|solution| solution.equality_multipliers.clone());
        result
    }

    /// The exact answer when the cheapest point of the box, x̄ = clamp(0, lb, ub), already
    /// meets G x̄ = b within the KKT tolerance (zero torque; a Step 2 whose muscles already
    /// produce the torque, α = 1): x̄ with μ = 0, λ = 2 w x̄ where x̄ = lb > 0 and ν = 2 w |x̄|
    /// where x̄ = ub < 0, which satisfy the KKT conditions exactly apart from |G x̄ − b|.
    fn box_minimum(&self, g: &DMatrix<f64>, b: &DVector<f64>) -> Option<BoxQpSolution> {
        let data = &self.data;
        let n = data.len();
        let x = DVector::from_fn(n, |i, _| 0.0f64.clamp(data.lower[i], data.upper[i]));
        if (g * &x - b).amax() > KKT_ACCEPTANCE * data.torque_scale(g, b) {
            return None;
        }
        let lower = DVector::from_fn(n, |i, _| (2.0 * data.weights[i] * x[i]).max(0.0));
        let upper = DVector::from_fn(n, |i, _| (-2.0 * data.weights[i] * x[i]).max(0.0));
        Some(BoxQpSolution {
            x,
            equality_multipliers: DVector::zeros(g.nrows()),
            lower_bound_multipliers: lower,
            upper_bound_multipliers: upper,
            method: SolveMethod::BoxMinimum,
            iterations: 0,
        })
    }

    /// The active-set method alone, accepted only if it passes the KKT check.
    fn solve_active_set(&self, g: &DMatrix<f64>, b: &DVector<f64>) -> ActiveSetOutcome {
        let n = self.data.len();
        let outcome = active_set::solve(
            self.data.weights.as_slice(),
            self.data.lower.as_slice(),
            self.data.upper.as_slice(),
            g,
            b,
            active_set_iterations(n, g.nrows()),
        );
        match outcome {
            ActiveSetOutcome::Solved(s) if !self.data.accepts(g, b, &s) => {
                ActiveSetOutcome::Failed(format!(
                    "KKT check failed: {:?}",
                    self.data.relative_kkt_residuals(g, b, &s)
                ))
            }
            other => other,
        }
    }

    /// Clarabel, accepted if it passes the KKT check; else the active-set method (unless
    /// `active_set_tried`); else clarabel's answer if it passes the looser
    /// [`CLARABEL_ACCEPTANCE`] (an interior point on a badly scaled problem, whose polishing
    /// misjudged the active set); else the nearest admissible answer.
    fn clarabel_then_least_squares(
        &mut self,
        g: &DMatrix<f64>,
        b: &DVector<f64>,
        active_set_tried: bool,
    ) -> Result<BoxQpSolution, AllocationError> {
        let answer = self.clarabel.solve(&self.data, g, b).filter(finite);
        if let Some(solution) = &answer {
            if self.data.accepts(g, b, solution) {
                return Ok(answer.expect("checked above"));
            }
        }
        if !active_set_tried {
            if let ActiveSetOutcome::Solved(solution) = self.solve_active_set(g, b) {
                return Ok(solution);
            }
        }
        match answer {
            Some(solution)
                if self.data.relative_kkt_residuals(g, b, &solution).max()
                    <= CLARABEL_ACCEPTANCE =>
            {
                Ok(solution)
            }
            _ => Err(self.nearest_admissible(g, b)),
        }
    }

    /// Solves with clarabel only (ignores the configured choice); used to check the other
    /// methods. An answer that fails the KKT check or an infeasibility certificate gives the
    /// nearest admissible answer.
    pub fn solve_with_clarabel(
        &mut self,
        g: &DMatrix<f64>,
        b: &DVector<f64>,
    ) -> Result<BoxQpSolution, AllocationError> {
        self.check_sizes(g, b)?;
        self.clarabel_then_least_squares(g, b, false)
    }

    /// Solves with the active-set method only; `None` when it does not solve (infeasible or
    /// failed).
    pub fn solve_with_active_set(
        &mut self,
        g: &DMatrix<f64>,
        b: &DVector<f64>,
    ) -> Option<BoxQpSolution> {
        self.check_sizes(g, b).ok()?;
        match self.solve_active_set(g, b) {
            ActiveSetOutcome::Solved(s) => Some(s),
            _ => None,
        }
    }

    /// Solves with the dual Newton method only; `None` when it does not converge.
    pub fn solve_with_dual_newton(
        &mut self,
        g: &DMatrix<f64>,
        b: &DVector<f64>,
    ) -> Option<BoxQpSolution> {
        if g.nrows() != self.rows || g.ncols() != self.data.len() || b.len() != self.rows {
            return None;
        }
        self.newton
            .solve(&self.data, g, b, self.warm_start.as_ref())
    }

    /// Replaces the bounds for the frames that follow (the weights and the warm start stay):
    /// a frame's reachable forces, as the muscle tracking controller computes them. Bounds
    /// of the wrong length, non-finite or with ub_i <= lb_i are refused and nothing changes.
    pub fn set_bounds(
        &mut self,
        lower: &DVector<f64>,
        upper: &DVector<f64>,
    ) -> Result<(), AllocationError> {
        let n = self.data.len();
        check_len("lower bounds (one per variable)", n, lower.len())?;
        check_len("upper bounds (one per variable)", n, upper.len())?;
        super::error::check_finite_entries(lower.as_slice(), |i| format!("lower bound {i}"))?;
        super::error::check_finite_entries(upper.as_slice(), |i| format!("upper bound {i}"))?;
        if let Some(i) = (0..n).find(|&i| upper[i] <= lower[i]) {
            return Err(AllocationError::InvalidValue {
                what: format!("upper bound {i} of {}", self.step),
                value: upper[i],
                expected: format!("more than its lower bound {}", lower[i]),
            });
        }
        self.data.lower.copy_from(lower);
        self.data.upper.copy_from(upper);
        // clarabel's column scales come from the bounds.
        self.clarabel.set_scales(&self.data);
        Ok(())
    }

    /// Forgets the warm start (e.g. after a jump in the motion).
    pub fn reset_warm_start(&mut self) {
        self.warm_start = None;
    }

    /// The warm start the next solve begins from: the multipliers μ of the last solved frame
    /// (`None` after an unreachable one or a reset). Together with the fixed data it is all
    /// that the next result depends on.
    pub fn warm_start(&self) -> Option<&DVector<f64>> {
        self.warm_start.as_ref()
    }

    /// Sets the warm start (as saved by [`Self::warm_start`]); one of the wrong length or with
    /// a non-finite entry is refused.
    pub fn set_warm_start(
        &mut self,
        warm_start: Option<DVector<f64>>,
    ) -> Result<(), AllocationError> {
        if let Some(mu) = &warm_start {
            check_len("warm start (one multiplier per row)", self.rows, mu.len())?;
            super::error::check_finite_entries(mu.as_slice(), |k| {
                format!("warm-start multiplier {k}")
            })?;
        }
        self.warm_start = warm_start;
        Ok(())
    }

    /// Which step this program is, for error messages.
    pub fn step(&self) -> AllocationStep {
        self.step
    }
}

/// The iteration cap of the active-set method for n variables and l rows: every bound added
/// and dropped several times over.
fn active_set_iterations(n: usize, l: usize) -> usize {
    20 * (n + l) + 100
}
