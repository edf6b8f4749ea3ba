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

/// The largest violations of the KKT conditions at a point with multipliers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KktResiduals {
    /// max_i |2 w_i x_i − (Gᵀμ)_i − λ_i + ν_i|.
    pub stationarity: f64,
    /// max_k |(G x − b)_k|.
    pub equality: f64,
    /// max_i of the bound violations max(lb_i − x_i, x_i − ub_i, 0).
    pub bounds: f64,
    /// max_i of max(−λ_i, −ν_i, 0).
    pub dual_sign: f64,
    /// max_i of max(λ_i |x_i − lb_i|, ν_i |ub_i − x_i|).
    pub complementarity: f64,
}

impl KktResiduals {
    /// The largest of the five.
    pub fn max(&self) -> f64 {
        self.stationarity
            .max(self.equality)
            .max(self.bounds)
            .max(self.dual_sign)
            .max(self.complementarity)
    }
}

/// The fixed part of a box QP: weights and bounds (the matrix G and vector b change per frame).
#[derive(Debug, Clone, PartialEq)]
pub struct BoxQpData {
    /// w_i > 0.
    pub weights: DVector<f64>,
    /// lb_i.
    pub lower: DVector<f64>,
    /// ub_i > lb_i.
    pub upper: DVector<f64>,
}

impl BoxQpData {
    /// Number of variables.
    pub fn len(&self) -> usize {
        self.weights.len()
    }

    /// True when there are no variables.
    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }

    /// m_i = max(|lb_i|, |ub_i|): the largest magnitude variable i can take.
    fn magnitude(&self, i: usize) -> f64 {
        self.lower[i].abs().max(self.upper[i].abs())
    }

    /// τ_s: the largest |b_k| and the largest torque the variables can produce on any row,
    /// max_k Σ_i |G_ki| m_i (the scale of the equality residuals).
    pub fn torque_scale(&self, g: &DMatrix<f64>, b: &DVector<f64>) -> f64 {
        (0..g.nrows())
            .map(|k| {
                (0..g.ncols())
                    .map(|i| (g[(k, i)] * self.magnitude(i)).abs())
                    .sum::<f64>()
            })
            .fold(b.amax(), f64::max)
            .max(f64::MIN_POSITIVE)
    }

    /// The KKT residuals of `solution` for G x = b (module documentation).
    pub fn kkt_residuals(
        &self,
        g: &DMatrix<f64>,
        b: &DVector<f64>,
        solution: &BoxQpSolution,
    ) -> KktResiduals {
        let x = &solution.x;
        let lam = &solution.lower_bound_multipliers;
        let nu = &solution.upper_bound_multipliers;
        let gt_mu = g.tr_mul(&solution.equality_multipliers);
        let mut r = KktResiduals {
            stationarity: 0.0,
            equality: (g * x - b).amax(),
            bounds: 0.0,
            dual_sign: 0.0,
            complementarity: 0.0,
        };
        for i in 0..x.len() {
            let st = 2.0 * self.weights[i] * x[i] - gt_mu[i] - lam[i] + nu[i];
            r.stationarity = r.stationarity.max(st.abs());
            r.bounds = r.bounds.max(self.lower[i] - x[i]).max(x[i] - self.upper[i]);
            r.dual_sign = r.dual_sign.max(-lam[i]).max(-nu[i]);
            r.complementarity = r
                .complementarity
                .max((lam[i] * (x[i] - self.lower[i])).abs())
                .max((nu[i] * (self.upper[i] - x[i])).abs());
        }
        r
    }

    /// The KKT residuals made relative: the equality residual to τ_s ([`Self::torque_scale`]),
    /// stationarity and dual signs to the largest term of the stationarity equation,
    /// q_s = max_i max(2 w_i m_i, |(Gᵀμ)_i|, λ_i, ν_i), a bound violation to the bound's width
    /// and complementarity to q_s times the width. Each is dimensionless; round-off makes them
    /// about 1e-15 for an exact solution.
    pub fn relative_kkt_residuals(
        &self,
        g: &DMatrix<f64>,
        b: &DVector<f64>,
        solution: &BoxQpSolution,
    ) -> KktResiduals {
        self.relative_residuals(g, b, solution, 1.0, None)
    }

    /// For the answer to an unreachable request (module documentation): the relative KKT
    /// residuals of min ‖G x − b‖² + δ Σ w x² over the bounds, with `regularisation` = δ. The
    /// `equality` field is then |μ − 2 (b − G x)| relative to the largest |2 (b − G x)_k| and
    /// τ_s; stationarity uses the weights δ w.
    pub fn least_squares_kkt_residuals(
        &self,
        g: &DMatrix<f64>,
        b: &DVector<f64>,
        solution: &BoxQpSolution,
        regularisation: f64,
    ) -> KktResiduals {
        let residual = b - g * &solution.x;
        self.relative_residuals(g, b, solution, regularisation, Some(residual * 2.0))
    }

    fn relative_residuals(
        &self,
        g: &DMatrix<f64>,
        b: &DVector<f64>,
        solution: &BoxQpSolution,
        cost_factor: f64,
        least_squares_multipliers: Option<DVector<f64>>,
    ) -> KktResiduals {
        let x = &solution.x;
        let (lam, nu) = (
            &solution.lower_bound_multipliers,
            &solution.upper_bound_multipliers,
        );
        let gt_mu = g.tr_mul(&solution.equality_multipliers);
        let mut q_scale: f64 = f64::MIN_POSITIVE;
        for i in 0..x.len() {
            q_scale = q_scale
                .max(2.0 * cost_factor * self.weights[i] * self.magnitude(i))
                .max(gt_mu[i].abs())
                .max(lam[i].abs())
                .max(nu[i].abs());
        }
        let tau_scale = self.torque_scale(g, b);
        let equality = match &least_squares_multipliers {
            None => (g * x - b).amax() / tau_scale,
            Some(expected) => {
                (&solution.equality_multipliers - expected).amax() / expected.amax().max(tau_scale)
            }
        };
        let mut r = KktResiduals {
            stationarity: 0.0,
            equality,
            bounds: 0.0,
            dual_sign: 0.0,
            complementarity: 0.0,
        };
        for i in 0..x.len() {
            let width = (self.upper[i] - self.lower[i]).max(f64::MIN_POSITIVE);
            let st = 2.0 * cost_factor * self.weights[i] * x[i] - gt_mu[i] - lam[i] + nu[i];
            r.stationarity = r.stationarity.max(st.abs() / q_scale);
            r.bounds = r
                .bounds
                .max((self.lower[i] - x[i]) / width)
                .max((x[i] - self.upper[i]) / width);
            r.dual_sign = r.dual_sign.max(-lam[i] / q_scale).max(-nu[i] / q_scale);
            r.complementarity = r
                .complementarity
                .max((lam[i] * (x[i] - self.lower[i])).abs() / (q_scale * width))
                .max((nu[i] * (self.upper[i] - x[i])).abs() / (q_scale * width));
        }
        r
    }

    /// δ of the least-squares problem for this G and b (module documentation).
    pub fn least_squares_regularisation(&self, g: &DMatrix<f64>, b: &DVector<f64>) -> f64 {
        let cost_scale = (0..self.len())
            .map(|i| self.weights[i] * self.magnitude(i).powi(2))
            .fold(0.0, f64::max)
            .max(f64::MIN_POSITIVE);
        LEAST_SQUARES_REGULARISATION * self.torque_scale(g, b).powi(2) / cost_scale
    }

    /// Whether `solution` passes the KKT check of [`BoxQp`] (and is finite).
    pub fn accepts(&self, g: &DMatrix<f64>, b: &DVector<f64>, solution: &BoxQpSolution) -> bool {
        finite(solution) && self.relative_kkt_residuals(g, b, solution).max() <= KKT_ACCEPTANCE
    }
}

fn finite(s: &BoxQpSolution) -> bool {
    s.x.iter()
        .chain(s.equality_multipliers.iter())
        .chain(s.lower_bound_multipliers.iter())
        .chain(s.upper_bound_multipliers.iter())
        .all(|v| v.is_finite())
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

    /// A request that lies on the boundary of what the variables can produce may come out
    /// unreachable by round-off (a residual of 1e-15 of the torques). Then the least-squares
    /// answer, with its multipliers divided by δ, is a KKT point of the original problem
    /// (2 δ w x = Gᵀμ + λ − ν becomes 2 w x = Gᵀ(μ/δ) + (λ − ν)/δ): it is returned as the
    /// solution if it passes the KKT check.
    fn feasible_within_tolerance(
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
    fn nearest_admissible(&self, g: &DMatrix<f64>, b: &DVector<f64>) -> AllocationError {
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
        self.clarabel = ClarabelBoxQp::new(self.step, &self.data, self.rows);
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
