//! The box QP of [`super::qp`] by the dual active-set method of Goldfarb and Idnani (1983),
//! specialised to a diagonal cost and bound constraints:
//!
//! ```text
//!     minimise   Σ w_i x_i²    subject to   G x = b,   lb ≤ x ≤ ub   (bounds may be infinite).
//! ```
//!
//! # Scaling
//!
//! In y_i = s_i x_i, s_i = √(2 w_i), the cost is ½‖y‖² (every column equilibrated). Each row is
//! divided by its norm ρ_k in y, and the rows are then replaced by orthonormal ones: with the SVD
//! diag(1/ρ) G diag(1/s) = U Σ Vᵀ and r the numerical rank, the equalities become A y = c,
//! A = V_rᵀ (A Aᵀ = I), c = Σ_r⁻¹ U_rᵀ diag(1/ρ) b, and b is checked to lie in the range of G
//! (rows that are zero or dependent are consistent or the request is infeasible). Badly scaled
//! rows (a coordinate that the muscles barely reach) and columns thus cost no accuracy.
//!
//! # The method
//!
//! It starts at the unconstrained minimum on the equalities, y = Aᵀc, and adds one violated
//! bound at a time (the most violated in y). Adding bound p with normal n_p = σ e_p (σ = +1 for
//! a lower, −1 for an upper bound) moves along z = n_p − Aᵀα − Σ_{j∈B} β_j σ_j e_j, the part
//! of n_p orthogonal to the active constraints (B: the bounds held so far), with
//! α = σ M_F⁻¹ a_p, β_j = −σ_j a_jᵀα and M_F = Σ_{i free} a_i a_iᵀ. The full step
//! t₁ = −c_p(y)/κ, κ = zᵀn_p = 1 − a_pᵀ M_F⁻¹ a_p, makes the bound active; a partial step
//! t₂ = min π_j/β_j over the held bounds with β_j > 0 drops the bound whose multiplier reaches
//! zero first. When κ = 0 (n_p depends on the active constraints) and no β_j is positive, no
//! point satisfies the constraints: the request is infeasible. Every step keeps the current
//! point optimal for its active set with multipliers π ≥ 0 and raises the dual objective, so
//! the method ends after finitely many steps (in exact arithmetic); an iteration cap bounds it
//! in floating point (`ActiveSetOutcome::Failed`).
//!
//! # Round-off
//!
//! M_F is never formed: α and κ come from the thin QR factorisation A_Fᵀ = Q R of the free
//! columns (M_F = RᵀR, α = R⁻¹q_p, κ = 1 − ‖q_p‖², q_p the row of Q for p), which keeps the
//! condition of R, the square root of M_F's. After every full step the point and multipliers
//! are recomputed from the active set alone (the least-norm y_F with A_F y_F = c − A_B y_B),
//! so the updates' round-off does not accumulate. A dependent bound that is exceeded by round-off
//! only ([`ROUND_OFF_EXCESS`] of its width: a request on the boundary of what the variables can
//! produce, where the bounds leave a single admissible point and the computed torque lies a few
//! ulps outside) is not taken as proof of infeasibility; it is clamped at the end, and the
//! caller ([`super::qp::BoxQp`]) accepts the result only if it passes its KKT check. Tolerances
//! are relative: κ and β below [`DEPENDENCE_TOLERANCE`] count as zero, violations below
//! [`BOUND_TOLERANCE`] of a bound's width as none.

use nalgebra::{DMatrix, DVector};

use super::qp::{BoxQpSolution, SolveMethod};

/// Relative rank threshold of G diag(1/s) (singular values below it count as zero).
pub const RANK_TOLERANCE: f64 = 1e-12;
/// A bound counts as violated when it is exceeded by more than this fraction of its scale.
pub const BOUND_TOLERANCE: f64 = 1e-12;
/// A dependent bound exceeded by at most this fraction of its width is taken as met (see the
/// infeasibility test).
pub const ROUND_OFF_EXCESS: f64 = 1e-10;
/// κ below this: the new bound's normal lies in the span of the active ones.
pub const DEPENDENCE_TOLERANCE: f64 = 1e-10;
/// b is consistent with G when its part outside G's range is below this fraction of its size.
pub const CONSISTENCY_TOLERANCE: f64 = 1e-11;

/// What the active-set method found.
#[derive(Debug, Clone, PartialEq)]
pub enum ActiveSetOutcome {
    /// The solution with its multipliers.
    Solved(BoxQpSolution),
    /// No x within the bounds satisfies G x = b.
    Infeasible,
    /// The iteration cap was reached or a factorisation failed (a numerical breakdown).
    Failed(String),
}

/// Which bound of a variable is held.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Held {
    Free,
    /// Held at its lower bound (σ = +1).
    Lower,
    /// Held at its upper bound (σ = −1).
    Upper,
}

impl Held {
    fn sign(self) -> f64 {
        match self {
            Held::Lower => 1.0,
            Held::Upper => -1.0,
            Held::Free => 0.0,
        }
    }
}

/// Solves min Σ w_i x_i² subject to G x = b, lower ≤ x ≤ upper (entries may be ±∞; every
/// w_i > 0 and finite). `max_iterations` caps the add and drop steps together.
pub fn solve(
    weights: &[f64],
    lower: &[f64],
    upper: &[f64],
    g: &DMatrix<f64>,
    b: &DVector<f64>,
    max_iterations: usize,
) -> ActiveSetOutcome {
    let n = g.ncols();
    if weights.iter().any(|w| !(w.is_finite() && *w > 0.0)) {
        return ActiveSetOutcome::Failed("a weight is not positive and finite".into());
    }
    if (0..n).any(|i| lower[i] > upper[i]) {
        return ActiveSetOutcome::Infeasible;
    }
    let reduced = match Reduced::new(weights, lower, upper, g, b) {
        Ok(r) => r,
        Err(outcome) => return outcome,
    };
    let a = &reduced.a;
    let mut state = State {
        a,
        c: &reduced.c,
        y_lower: &reduced.y_lower,
        y_upper: &reduced.y_upper,
        held: vec![Held::Free; n],
        ignored: vec![false; n],
        multipliers: vec![0.0; n],
        y: a.tr_mul(&reduced.c),
        nu: reduced.c.clone(),
    };
    let mut iterations = 0usize;
    while let Some((p, side)) = state.most_violated() {
        if let Err(outcome) = add_bound(&mut state, p, side, &mut iterations, max_iterations) {
            return outcome;
        }
    }
    if let Some(polished) = state.recomputed(true) {
        state = polished;
    }
    ActiveSetOutcome::Solved(reduced.solution(&state, lower, upper, iterations))
}

/// The problem in y = diag(s) x (s_i = √(2 w_i), so the cost is ‖y‖²/2 up to a constant) with
/// its constraint rows equilibrated and reduced to r orthonormal rows A y = c.
struct Reduced {
    s: Vec<f64>,
    y_lower: Vec<f64>,
    y_upper: Vec<f64>,
    row_norms: Vec<f64>,
    /// U of diag(1/ρ) G diag(1/s) = U Σ Vᵀ, its singular values, the rows kept.
    u: DMatrix<f64>,
    singular_values: DVector<f64>,
    kept: Vec<usize>,
    a: DMatrix<f64>,
    c: DVector<f64>,
}

impl Reduced {
    /// `Err` with the outcome when the request is already known infeasible or the SVD fails.
    // The outcome is returned once per solve: its size does not matter.
    #[allow(clippy::result_large_err)]
    fn new(
        weights: &[f64],
        lower: &[f64],
        upper: &[f64],
        g: &DMatrix<f64>,
        b: &DVector<f64>,
    ) -> Result<Self, ActiveSetOutcome> {
        let (l, n) = g.shape();
        let s: Vec<f64> = weights.iter().map(|w| (2.0 * w).sqrt()).collect();
        let y_lower: Vec<f64> = (0..n).map(|i| s[i] * lower[i]).collect();
        let y_upper: Vec<f64> = (0..n).map(|i| s[i] * upper[i]).collect();

        // Rows equilibrated first (ρ_k = ‖row k of G diag(1/s)‖), so that the rank decision below
        // is about the rows' directions, not their sizes (a coordinate the muscles barely reach).
        let gy = DMatrix::from_fn(l, n, |k, i| g[(k, i)] / s[i]);
        let row_norms: Vec<f64> = (0..l).map(|k| gy.row(k).norm()).collect();
        let torque_scale = (0..l)
            .map(|k| {
                (0..n)
                    .map(|i| (g[(k, i)] * finite_magnitude(lower[i], upper[i])).abs())
                    .sum::<f64>()
            })
            .fold(b.amax(), f64::max)
            .max(f64::MIN_POSITIVE);
        for k in 0..l {
            // A row no variable acts on: only a zero (round-off) request is consistent with it.
            if row_norms[k] == 0.0 && b[k].abs() > CONSISTENCY_TOLERANCE * torque_scale {
                return Err(ActiveSetOutcome::Infeasible);
            }
        }
        let rho = |k: usize| {
            if row_norms[k] > 0.0 {
                row_norms[k]
            } else {
                1.0
            }
        };
        let gy = DMatrix::from_fn(l, n, |k, i| gy[(k, i)] / rho(k));
        let b_scaled = DVector::from_fn(l, |k, _| {
            if row_norms[k] > 0.0 {
                b[k] / rho(k)
            } else {
                0.0
            }
        });
        // Orthonormal rows: diag(1/ρ) G diag(1/s) = U Σ Vᵀ.
        let svd = gy.clone().svd(true, false);
        let Some(u) = svd.u.as_ref() else {
            return Err(ActiveSetOutcome::Failed(
                "the SVD of the constraint rows failed".into(),
            ));
        };
        let sigma_max = svd.singular_values.iter().fold(0.0f64, |m, &x| m.max(x));
        let kept: Vec<usize> = (0..svd.singular_values.len())
            .filter(|&k| svd.singular_values[k] > RANK_TOLERANCE * sigma_max && sigma_max > 0.0)
            .collect();
        let r = kept.len();
        // b's part outside the range of the rows must vanish (relative to the largest scaled
        // request or what a unit row can produce).
        let mut in_range = DVector::zeros(l);
        for &k in &kept {
            let coefficient = u.column(k).dot(&b_scaled);
            in_range.axpy(coefficient, &u.column(k), 1.0);
        }
        let scaled_request = (0..l)
            .map(|k| {
                (0..n)
                    .map(|i| (gy[(k, i)] * s[i] * finite_magnitude(lower[i], upper[i])).abs())
                    .sum::<f64>()
            })
            .fold(b_scaled.amax(), f64::max)
            .max(f64::MIN_POSITIVE);
        let outside = (&b_scaled - &in_range).amax();
        if outside > CONSISTENCY_TOLERANCE * scaled_request && outside > 0.0 {
            return Err(ActiveSetOutcome::Infeasible);
        }
        // A = Σ_r⁻¹ U_rᵀ G diag(1/s) (r x n; = V_rᵀ, computed so that a zero column of G, a
        // muscle that crosses none of the coordinates, stays exactly zero), c (r).
        let a = DMatrix::from_fn(r, n, |row, i| {
            u.column(kept[row]).dot(&gy.column(i)) / svd.singular_values[kept[row]]
        });
        let c = DVector::from_fn(r, |row, _| {
            u.column(kept[row]).dot(&b_scaled) / svd.singular_values[kept[row]]
        });

        Ok(Reduced {
            s,
            y_lower,
            y_upper,
            row_norms,
            u: u.clone(),
            singular_values: svd.singular_values.clone(),
            kept,
            a,
            c,
        })
    }

    /// The row scale ρ_k (1 for a row no variable acts on).
    fn rho(&self, k: usize) -> f64 {
        if self.row_norms[k] > 0.0 {
            self.row_norms[k]
        } else {
            1.0
        }
    }

    /// x and the multipliers of the original problem from the active-set state.
    fn solution(
        &self,
        state: &State,
        lower: &[f64],
        upper: &[f64],
        iterations: usize,
    ) -> BoxQpSolution {
        let (s, kept, u) = (&self.s, &self.kept, &self.u);
        let (l, n) = (u.nrows(), s.len());
        // x and the multipliers of the original problem.
        // Held variables sit exactly at their bounds (y / s could miss them by an ulp).
        let x = DVector::from_fn(n, |i, _| match state.held[i] {
            Held::Lower => lower[i],
            Held::Upper => upper[i],
            Held::Free => (state.y[i] / s[i]).clamp(lower[i], upper[i]),
        });
        // Gᵀμ = Aᵀν scaled back: μ = diag(1/ρ) U_r Σ_r⁻¹ ν.
        let mut mu = DVector::zeros(l);
        for (row, &k) in kept.iter().enumerate() {
            mu.axpy(state.nu[row] / self.singular_values[k], &u.column(k), 1.0);
        }
        for k in 0..l {
            mu[k] = if self.row_norms[k] > 0.0 {
                mu[k] / self.rho(k)
            } else {
                0.0
            };
        }
        let mut lam = DVector::zeros(n);
        let mut upper_multipliers = DVector::zeros(n);
        for i in 0..n {
            match state.held[i] {
                Held::Lower => lam[i] = s[i] * state.multipliers[i],
                Held::Upper => upper_multipliers[i] = s[i] * state.multipliers[i],
                Held::Free => {}
            }
        }
        BoxQpSolution {
            x,
            equality_multipliers: mu,
            lower_bound_multipliers: lam,
            upper_bound_multipliers: upper_multipliers,
            method: SolveMethod::ActiveSet,
            iterations: iterations.min(u32::MAX as usize) as u32,
        }
    }
}

/// Adds bound `p` (held at `side`), dropping held bounds as their multipliers reach zero;
/// `Err` with the outcome when the iteration cap is reached, a factorisation fails or the
/// request proves infeasible.
#[allow(clippy::result_large_err)] // as for Reduced::new
fn add_bound(
    state: &mut State,
    p: usize,
    side: Held,
    iterations: &mut usize,
    max_iterations: usize,
) -> Result<(), ActiveSetOutcome> {
    let a = state.a;
    let n = state.held.len();
    // Add bound p, dropping held bounds as their multipliers reach zero.
    let sign = side.sign();
    let bound = if side == Held::Lower {
        state.y_lower[p]
    } else {
        state.y_upper[p]
    };
    let mut added_multiplier = 0.0;
    loop {
        *iterations += 1;
        if *iterations > max_iterations {
            return Err(ActiveSetOutcome::Failed(format!(
                "no solution after {max_iterations} active-set steps"
            )));
        }
        let Some(factor) = FreeFactor::new(a, &state.held) else {
            return Err(ActiveSetOutcome::Failed(
                "the free columns no longer span the constraint rows".into(),
            ));
        };
        let (alpha, kappa) = factor.direction(p);
        let alpha = alpha * sign;
        let alpha_norm = alpha.norm().max(1.0);
        let violation = sign * (state.y[p] - bound); // < 0 while violated
        let full_step = if kappa > DEPENDENCE_TOLERANCE {
            -violation / kappa
        } else {
            f64::INFINITY
        };
        // β_j for the held bounds and the partial step.
        let mut partial_step = f64::INFINITY;
        let mut drop = None;
        let mut beta = vec![0.0; n];
        for (j, beta_j) in beta.iter_mut().enumerate() {
            if state.held[j] == Held::Free {
                continue;
            }
            *beta_j = -state.held[j].sign() * a.column(j).dot(&alpha);
            // |β_j| ≤ ‖α‖ (unit columns): smaller positive values are round-off.
            if *beta_j > DEPENDENCE_TOLERANCE * alpha_norm {
                let t = state.multipliers[j] / *beta_j;
                if t < partial_step {
                    partial_step = t;
                    drop = Some(j);
                }
            }
        }
        if !full_step.is_finite() && drop.is_none() {
            // A bound that depends on the active ones and is exceeded by round-off only
            // (a request on the boundary of what the variables can produce, where the
            // bounds leave a single admissible point) is left to the final clamp and the
            // caller's KKT check; a real excess proves infeasibility.
            if -violation <= ROUND_OFF_EXCESS * state.width(p) {
                state.ignored[p] = true;
                break;
            }
            return Err(ActiveSetOutcome::Infeasible);
        }
        let t = full_step.min(partial_step);
        if full_step.is_finite() {
            // Primal step along z (z is zero on the held bounds).
            let at_alpha = a.tr_mul(&alpha);
            for i in 0..n {
                if state.held[i] == Held::Free {
                    let z = if i == p { sign } else { 0.0 } - at_alpha[i];
                    state.y[i] += t * z;
                }
            }
        }
        state.nu.axpy(-t, &alpha, 1.0);
        for (j, beta_j) in beta.iter().enumerate() {
            if state.held[j] != Held::Free {
                state.multipliers[j] = (state.multipliers[j] - t * beta_j).max(0.0);
            }
        }
        added_multiplier += t;
        if t == full_step {
            state.held[p] = side;
            state.multipliers[p] = added_multiplier;
            state.y[p] = bound;
            // The point is now optimal for the active set: recompute it from the set so
            // that the updates' round-off does not accumulate into false violations.
            if let Some(exact) = state.recomputed(false) {
                *state = exact;
            }
            break;
        }
        let k = drop.expect("a partial step drops a bound");
        state.held[k] = Held::Free;
        state.multipliers[k] = 0.0;
    }
    Ok(())
}

/// The largest finite magnitude of a variable's bounds (0 when both are infinite).
fn finite_magnitude(lower: f64, upper: f64) -> f64 {
    [lower, upper]
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(0.0, |m, v| m.max(v.abs()))
}

/// The method's state in the scaled variables y.
struct State<'a> {
    a: &'a DMatrix<f64>,
    c: &'a DVector<f64>,
    y_lower: &'a [f64],
    y_upper: &'a [f64],
    held: Vec<Held>,
    /// Bounds exceeded by round-off only that no step can meet (see [`ROUND_OFF_EXCESS`]).
    ignored: Vec<bool>,
    /// π_j ≥ 0 of the held bounds (in y).
    multipliers: Vec<f64>,
    y: DVector<f64>,
    /// Multipliers of A y = c: y = Aᵀν + Σ σ_j π_j e_j.
    nu: DVector<f64>,
}

impl State<'_> {
    /// The width of variable i's box in y (its largest finite bound's magnitude when a bound
    /// is infinite).
    fn width(&self, i: usize) -> f64 {
        let (lo, hi) = (self.y_lower[i], self.y_upper[i]);
        if lo.is_finite() && hi.is_finite() {
            hi - lo
        } else {
            finite_magnitude(lo, hi)
        }
    }

    /// The free bound violated most (in y), with the side violated.
    fn most_violated(&self) -> Option<(usize, Held)> {
        let mut worst = None;
        let mut worst_violation = 0.0;
        for i in 0..self.y.len() {
            if self.held[i] != Held::Free || self.ignored[i] {
                continue;
            }
            let (lo, hi, y) = (self.y_lower[i], self.y_upper[i], self.y[i]);
            let tolerance = BOUND_TOLERANCE * self.width(i).max(y.abs());
            if lo.is_finite() && lo - y > tolerance && lo - y > worst_violation {
                worst_violation = lo - y;
                worst = Some((i, Held::Lower));
            }
            if hi.is_finite() && y - hi > tolerance && y - hi > worst_violation {
                worst_violation = y - hi;
                worst = Some((i, Held::Upper));
            }
        }
        worst
    }

    /// The point and multipliers recomputed from the active set: M_F ν = c − A_B y_B,
    /// y_F = A_Fᵀν, π_j = σ_j (y_j − a_jᵀν); `None` when a multiplier comes out negative
    /// beyond round-off or (with `check_bounds`) a free variable outside its bounds (then the
    /// updated values are kept).
    fn recomputed(&self, check_bounds: bool) -> Option<Self> {
        let n = self.y.len();
        let mut y = DVector::zeros(n);
        let mut rhs = self.c.clone();
        for j in 0..n {
            match self.held[j] {
                Held::Free => {}
                Held::Lower => y[j] = self.y_lower[j],
                Held::Upper => y[j] = self.y_upper[j],
            }
            if self.held[j] != Held::Free {
                rhs.axpy(-y[j], &self.a.column(j), 1.0);
            }
        }
        let factor = FreeFactor::new(self.a, &self.held)?;
        let (y_free, nu) = factor.least_norm(&rhs);
        for (k, &i) in factor.free.iter().enumerate() {
            y[i] = y_free[k];
        }
        let at_nu = self.a.tr_mul(&nu);
        let mut multipliers = vec![0.0; n];
        let scale = self
            .multipliers
            .iter()
            .fold(self.y.amax(), |m, &p| m.max(p.abs()))
            .max(f64::MIN_POSITIVE);
        for i in 0..n {
            match self.held[i] {
                Held::Free => {
                    let (lo, hi) = (self.y_lower[i], self.y_upper[i]);
                    let tolerance = ROUND_OFF_EXCESS * self.width(i).max(y[i].abs());
                    if check_bounds && (y[i] < lo - tolerance || y[i] > hi + tolerance) {
                        return None;
                    }
                }
                held => {
                    let pi = held.sign() * (y[i] - at_nu[i]);
                    if pi < -1e-9 * scale {
                        return None;
                    }
                    multipliers[i] = pi.max(0.0);
                }
            }
        }
        Some(Self {
            a: self.a,
            c: self.c,
            y_lower: self.y_lower,
            y_upper: self.y_upper,
            held: self.held.clone(),
            ignored: self.ignored.clone(),
            multipliers,
            y,
            nu,
        })
    }
}

/// The thin QR factorisation A_Fᵀ = Q R of the free columns (n_F x r), which gives
/// M_F = A_F A_Fᵀ = Rᵀ R without forming it (forming M_F would square its condition).
struct FreeFactor {
    free: Vec<usize>,
    q: DMatrix<f64>,
    r: DMatrix<f64>,
}

impl FreeFactor {
    /// `None` when the free columns do not span the rows (R singular to working precision).
    fn new(a: &DMatrix<f64>, held: &[Held]) -> Option<Self> {
        let rows = a.nrows();
        let free: Vec<usize> = (0..held.len()).filter(|&i| held[i] == Held::Free).collect();
        if free.len() < rows {
            return None;
        }
        if rows == 0 {
            let (q, r) = (DMatrix::zeros(free.len(), 0), DMatrix::zeros(0, 0));
            return Some(Self { free, q, r });
        }
        let at_free = DMatrix::from_fn(free.len(), rows, |k, row| a[(row, free[k])]);
        let qr = at_free.qr();
        let (q, r) = (qr.q(), qr.r());
        let largest = (0..rows).fold(0.0f64, |m, k| m.max(r[(k, k)].abs()));
        let singular = |k: usize| r[(k, k)].abs().is_nan() || r[(k, k)].abs() <= 1e-13 * largest;
        if rows > 0 && (largest == 0.0 || (0..rows).any(singular)) {
            return None;
        }
        Some(Self { free, q, r })
    }

    /// For a free variable p: M_F⁻¹ a_p = R⁻¹ q_p (q_p the row of Q for p; a_p = Rᵀ q_p) and
    /// κ = 1 − a_pᵀ M_F⁻¹ a_p = 1 − ‖q_p‖².
    fn direction(&self, p: usize) -> (DVector<f64>, f64) {
        let k = self.free.iter().position(|&i| i == p).expect("p is free");
        let q_p = self.q.row(k).transpose();
        let kappa = 1.0 - q_p.norm_squared();
        let alpha = self
            .r
            .solve_upper_triangular(&q_p)
            .unwrap_or_else(|| DVector::zeros(q_p.len()));
        (alpha, kappa)
    }

    /// The least-norm y_F with A_F y_F = rhs, y_F = Q R⁻ᵀ rhs, and ν = M_F⁻¹ rhs = R⁻¹ R⁻ᵀ rhs
    /// (so that y_F = A_Fᵀ ν).
    fn least_norm(&self, rhs: &DVector<f64>) -> (DVector<f64>, DVector<f64>) {
        let w = self
            .r
            .tr_solve_upper_triangular(rhs)
            .unwrap_or_else(|| DVector::zeros(rhs.len()));
        let y_free = &self.q * &w;
        let nu = self
            .r
            .solve_upper_triangular(&w)
            .unwrap_or_else(|| DVector::zeros(rhs.len()));
        (y_free, nu)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solved(outcome: ActiveSetOutcome) -> BoxQpSolution {
        match outcome {
            ActiveSetOutcome::Solved(s) => s,
            other => panic!("expected a solution, got {other:?}"),
        }
    }

    #[test]
    fn unconstrained_minimum_when_no_bound_is_violated() {
        // min x1² + x2², x1 + x2 = 2: x = (1, 1), μ = 2.
        let g = DMatrix::from_row_slice(1, 2, &[1.0, 1.0]);
        let s = solved(solve(
            &[1.0, 1.0],
            &[0.0, 0.0],
            &[5.0, 5.0],
            &g,
            &DVector::from_element(1, 2.0),
            100,
        ));
        assert!((s.x[0] - 1.0).abs() < 1e-14 && (s.x[1] - 1.0).abs() < 1e-14);
        assert!((s.equality_multipliers[0] - 2.0).abs() < 1e-13);
    }

    #[test]
    fn an_upper_bound_becomes_active_with_its_multiplier() {
        // min x1² + x2², x1 + x2 = 2, x1 <= 0.5: x = (0.5, 1.5), μ = 3, ν1 = 2.
        let g = DMatrix::from_row_slice(1, 2, &[1.0, 1.0]);
        let s = solved(solve(
            &[1.0, 1.0],
            &[0.0, 0.0],
            &[0.5, 5.0],
            &g,
            &DVector::from_element(1, 2.0),
            100,
        ));
        assert_eq!(s.x[0], 0.5);
        assert!((s.x[1] - 1.5).abs() < 1e-14);
        assert!((s.equality_multipliers[0] - 3.0).abs() < 1e-13);
        assert!((s.upper_bound_multipliers[0] - 2.0).abs() < 1e-13);
        assert_eq!(s.lower_bound_multipliers, DVector::zeros(2));
    }

    #[test]
    fn the_only_feasible_point_is_found_exactly() {
        // x1 - x2 = 0 with x >= 0 and b = 0, and a second row forcing x1 + x2 = 0: x = 0.
        let g = DMatrix::from_row_slice(2, 2, &[1.0, -1.0, 1.0, 1.0]);
        let s = solved(solve(
            &[1.0, 3.0],
            &[0.0, 0.0],
            &[1.0, 1.0],
            &g,
            &DVector::zeros(2),
            100,
        ));
        assert_eq!(s.x, DVector::zeros(2));
    }

    #[test]
    fn a_vertex_of_the_reachable_set_is_solved_exactly() {
        // x1 + x2 = 2 in [0, 1]²: the only admissible point is (1, 1); the unconstrained
        // minimum (1.5, 0.5) of x1² + 3 x2² lies outside.
        let g = DMatrix::from_row_slice(1, 2, &[1.0, 1.0]);
        let s = solved(solve(
            &[1.0, 3.0],
            &[0.0, 0.0],
            &[1.0, 1.0],
            &g,
            &DVector::from_element(1, 2.0),
            100,
        ));
        assert_eq!(s.x[0], 1.0); // held at its bound
        assert!((s.x[1] - 1.0).abs() <= 1e-15, "{}", s.x[1]); // from the equality
                                                              // Stationarity 2 w x = μ + λ − ν holds with ν ≥ 0 on the bound that binds.
        let st0 = 2.0 * s.x[0] - s.equality_multipliers[0] + s.upper_bound_multipliers[0];
        let st1 = 6.0 * s.x[1] - s.equality_multipliers[0] + s.upper_bound_multipliers[1];
        assert!(st0.abs() < 1e-12 && st1.abs() < 1e-12, "{s:?}");
        assert!(s.upper_bound_multipliers.iter().all(|&v| v >= 0.0));
    }

    #[test]
    fn unreachable_and_inconsistent_requests_are_infeasible() {
        let g = DMatrix::from_row_slice(1, 2, &[1.0, 1.0]);
        let outcome = solve(
            &[1.0, 1.0],
            &[0.0, 0.0],
            &[1.0, 1.0],
            &g,
            &DVector::from_element(1, 2.5),
            100,
        );
        assert_eq!(outcome, ActiveSetOutcome::Infeasible);
        // A zero row with a nonzero right-hand side.
        let g = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 0.0]);
        let outcome = solve(
            &[1.0, 1.0],
            &[0.0, 0.0],
            &[1.0, 1.0],
            &g,
            &DVector::from_vec(vec![1.0, 1e-3]),
            100,
        );
        assert_eq!(outcome, ActiveSetOutcome::Infeasible);
    }

    #[test]
    fn dependent_rows_that_agree_are_solved() {
        // The second row is twice the first, b consistent: same as one row.
        let g = DMatrix::from_row_slice(2, 3, &[1.0, 2.0, 3.0, 2.0, 4.0, 6.0]);
        let s = solved(solve(
            &[1.0, 1.0, 1.0],
            &[0.0; 3],
            &[10.0; 3],
            &g,
            &DVector::from_vec(vec![14.0, 28.0]),
            100,
        ));
        assert!((&g * &s.x - DVector::from_vec(vec![14.0, 28.0])).amax() < 1e-12);
        assert!((s.x[0] - 1.0).abs() < 1e-13 && (s.x[2] - 3.0).abs() < 1e-13);
    }
}
