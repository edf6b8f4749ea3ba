//! The box QP of [`super::qp`] solved by clarabel 0.11, built afresh for every frame.
//!
//! clarabel solves min ½ yᵀ P y + qᵀ y subject to M y + s = c, s ∈ K. The box QP goes in
//! scaled variables y_i = x_i / s_i (s_i = max(|lb_i|, |ub_i|), so every y lies in [−1, 1]), with
//! the cost divided by κ = max_i w_i s_i² and each equality row divided by its norm ρ_k:
//!
//! ```text
//!     P = diag(2 w_i s_i² / κ),  q = 0,
//!     M = [ diag(1/ρ) G diag(s) ;  I ;  −I ],   c = [ b/ρ ; ub/s ; −lb/s ],
//!     K = {0}^l × R₊^n × R₊^n.
//! ```
//!
//! clarabel then equilibrates the scaled data itself. Its equilibration is computed when a
//! solver is set up and reused by its data updates, so a solver kept across frames would solve
//! each frame with the scaling of the first one (and its answers would depend on the frames
//! before): the solver is set up for each frame (it is the fallback, not the fast path).
//! clarabel's duals z = (z_eq, z_up, z_lo) satisfy P y + Mᵀ z = 0, which maps back to the
//! multipliers of [`super::qp`] as μ_k = −κ z_eq,k / ρ_k,  ν_i = κ z_up,i / s_i,
//! λ_i = κ z_lo,i / s_i.
//!
//! # Polishing
//!
//! An interior point stops short of the bounds (a muscle at its lower bound comes out a few
//! 1e-7 N above it, an actuator at p = 0 up to 1e-5 N above it when b ≈ 0 and the cost is
//! nearly 0). As OSQP does, the solution is polished: clarabel's active set (a bound is active
//! when its dual exceeds its slack, z_i > s_i) is fixed, the free variables are solved from
//! the equality-constrained problem x_F = D_F G_Fᵀ μ, (G_F D_F G_Fᵀ) μ = b − G_A x_A
//! (D = diag(1/(2w)); the l x l matrix equilibrated before its SVD solve), and the result is kept only if it passes the KKT conditions (free
//! variables inside their bounds, active-bound multipliers ≥ 0, |G x − b| ≤ 1e-10 of the
//! largest torque the variables can produce); otherwise clarabel's own point is returned.
//! The caller ([`super::qp::BoxQp`]) accepts either only if it passes its KKT check, whatever
//! status clarabel stopped with (Solved, AlmostSolved, InsufficientProgress, MaxIterations...).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector};

use super::error::AllocationStep;
use super::qp::{BoxQpData, BoxQpSolution, SolveMethod};

/// clarabel settings: tight tolerances, no presolve (the variables and rows map one to one onto
/// the problem's, which the multipliers and polishing rely on), quiet.
///
/// An interior-point solution stops short of the bounds: with tolerances of 1e-11 a muscle at
/// its lower bound came out up to 3e-5 N above it, with 1e-13 up to 3e-7 N (1e-15 is beyond
/// what clarabel reaches and ends in reduced accuracy); polishing (module documentation)
/// removes the rest. "Almost solved" still has to meet 1e-9.
fn settings() -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .tol_gap_abs(1e-13)
        .tol_gap_rel(1e-13)
        .tol_feas(1e-13)
        .tol_ktratio(1e-9)
        .reduced_tol_gap_abs(1e-9)
        .reduced_tol_gap_rel(1e-9)
        .reduced_tol_feas(1e-9)
        .max_iter(200)
        .build()
        .expect("the clarabel settings are valid")
}

/// A box QP solved by clarabel, with its per-frame buffers.
pub struct ClarabelBoxQp {
    step: AllocationStep,
    rows: usize,
    n: usize,
    /// s_i: column scale (max(|lb_i|, |ub_i|)).
    scale: Vec<f64>,
    /// κ: cost scale.
    cost_scale: f64,
    /// Per-frame buffers: M's values, c, row norms ρ.
    values: Vec<f64>,
    rhs: Vec<f64>,
    row_norms: Vec<f64>,
}

impl std::fmt::Debug for ClarabelBoxQp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClarabelBoxQp")
            .field("step", &self.step)
            .field("rows", &self.rows)
            .field("variables", &self.n)
            .finish()
    }
}

impl ClarabelBoxQp {
    pub(crate) fn new(step: AllocationStep, data: &BoxQpData, rows: usize) -> Self {
        let n = data.len();
        let mut qp = Self {
            step,
            rows,
            n,
            scale: Vec::with_capacity(n),
            cost_scale: 1e-300,
            values: Vec::with_capacity(n * (rows + 2)),
            rhs: Vec::with_capacity(rows + 2 * n),
            row_norms: vec![1.0; rows],
        };
        qp.set_scales(data);
        qp
    }

    /// The column scales and the cost scale from `data`'s bounds and weights (called again when
    /// the bounds change; the storage is kept).
    pub(crate) fn set_scales(&mut self, data: &BoxQpData) {
        self.scale.clear();
        self.scale
            .extend((0..self.n).map(|i| data.upper[i].abs().max(data.lower[i].abs()).max(1e-300)));
        self.cost_scale = (0..self.n)
            .map(|i| data.weights[i] * self.scale[i] * self.scale[i])
            .fold(0.0, f64::max)
            .max(1e-300);
    }

    /// The constraint matrix [G_scaled; I; −I] as CSC with every entry of G stored.
    fn constraint_matrix(&self) -> CscMatrix<f64> {
        let (l, n) = (self.rows, self.n);
        let mut colptr = Vec::with_capacity(n + 1);
        let mut rowval = Vec::with_capacity(self.values.len());
        colptr.push(0);
        for i in 0..n {
            rowval.extend(0..l);
            rowval.push(l + i);
            rowval.push(l + n + i);
            colptr.push(rowval.len());
        }
        CscMatrix::new(l + 2 * n, n, colptr, rowval, self.values.clone())
    }

    fn cones(&self) -> [SupportedConeT<f64>; 2] {
        [
            SupportedConeT::ZeroConeT(self.rows),
            SupportedConeT::NonnegativeConeT(2 * self.n),
        ]
    }

    /// Fills `values` and `rhs` for G x = b, rows divided by their norms.
    fn fill(&mut self, data: &BoxQpData, g: &DMatrix<f64>, b: &DVector<f64>) {
        let (l, n) = (self.rows, self.n);
        for k in 0..l {
            let norm = (0..n)
                .map(|i| (g[(k, i)] * self.scale[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            self.row_norms[k] = if norm > 0.0 { norm } else { 1.0 };
        }
        self.values.clear();
        for i in 0..n {
            for k in 0..l {
                self.values
                    .push(g[(k, i)] * self.scale[i] / self.row_norms[k]);
            }
            self.values.push(1.0);
            self.values.push(-1.0);
        }
        self.rhs.clear();
        self.rhs.extend((0..l).map(|k| b[k] / self.row_norms[k]));
        self.rhs
            .extend((0..n).map(|i| data.upper[i] / self.scale[i]));
        self.rhs
            .extend((0..n).map(|i| -data.lower[i] / self.scale[i]));
    }

    /// Solves G x = b, lb ≤ x ≤ ub with a solver set up for this frame. Returns clarabel's
    /// (polished) point with its multipliers whatever status it stopped with, unless it
    /// certified infeasibility, failed to set up or returned non-finite values (`None`). The
    /// caller checks the KKT conditions.
    pub(crate) fn solve(
        &mut self,
        data: &BoxQpData,
        g: &DMatrix<f64>,
        b: &DVector<f64>,
    ) -> Option<BoxQpSolution> {
        self.fill(data, g, b);
        let (l, n) = (self.rows, self.n);
        let p_diag: Vec<f64> = (0..n)
            .map(|i| 2.0 * data.weights[i] * self.scale[i].powi(2) / self.cost_scale)
            .collect();
        let p = CscMatrix::new(n, n, (0..=n).collect(), (0..n).collect(), p_diag);
        let m = self.constraint_matrix();
        let mut solver =
            DefaultSolver::new(&p, &vec![0.0; n], &m, &self.rhs, &self.cones(), settings()).ok()?;
        solver.solve();
        let sol = &solver.solution;
        if matches!(
            sol.status,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible
        ) || sol.x.iter().chain(sol.z.iter()).any(|v| !v.is_finite())
        {
            return None;
        }
        let x = DVector::from_fn(n, |i, _| {
            (sol.x[i] * self.scale[i]).clamp(data.lower[i], data.upper[i])
        });
        let kappa = self.cost_scale;
        let mu = DVector::from_fn(l, |k, _| -kappa * sol.z[k] / self.row_norms[k]);
        let nu = DVector::from_fn(n, |i, _| kappa * sol.z[l + i] / self.scale[i]);
        let lam = DVector::from_fn(n, |i, _| kappa * sol.z[l + n + i] / self.scale[i]);
        let bound: Vec<Bound> = (0..n)
            .map(|i| {
                if sol.z[l + n + i] > sol.s[l + n + i] {
                    Bound::Lower
                } else if sol.z[l + i] > sol.s[l + i] {
                    Bound::Upper
                } else {
                    Bound::Free
                }
            })
            .collect();
        let raw = BoxQpSolution {
            x,
            equality_multipliers: mu,
            lower_bound_multipliers: lam,
            upper_bound_multipliers: nu,
            method: SolveMethod::Clarabel,
            iterations: sol.iterations,
        };
        Some(polish(data, g, b, &bound, &raw).unwrap_or(raw))
    }
}

/// Where clarabel's solution puts a variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Bound {
    Free,
    Lower,
    Upper,
}

/// The polished solution on clarabel's active set, or `None` when it fails the KKT checks.
fn polish(
    data: &BoxQpData,
    g: &DMatrix<f64>,
    b: &DVector<f64>,
    bound: &[Bound],
    raw: &BoxQpSolution,
) -> Option<BoxQpSolution> {
    let (l, n) = g.shape();
    let mut x = DVector::zeros(n);
    let mut rhs = b.clone();
    let mut h = DMatrix::<f64>::zeros(l, l);
    for i in 0..n {
        match bound[i] {
            Bound::Lower | Bound::Upper => {
                x[i] = if bound[i] == Bound::Lower {
                    data.lower[i]
                } else {
                    data.upper[i]
                };
                for k in 0..l {
                    rhs[k] -= g[(k, i)] * x[i];
                }
            }
            Bound::Free => {
                let d = 0.5 / data.weights[i];
                for r in 0..l {
                    for c in 0..l {
                        h[(r, c)] += g[(r, i)] * d * g[(c, i)];
                    }
                }
            }
        }
    }
    // Solved with H's rows and columns equilibrated (diag(1/√H_kk) H diag(1/√H_kk)), so that a
    // coordinate the free variables barely reach is not lost to the SVD's cut-off.
    let scale: Vec<f64> = (0..l)
        .map(|k| {
            let d = h[(k, k)];
            if d > 0.0 {
                1.0 / d.sqrt()
            } else {
                1.0
            }
        })
        .collect();
    let h_equilibrated = DMatrix::from_fn(l, l, |r, c| scale[r] * h[(r, c)] * scale[c]);
    let rhs_equilibrated = DVector::from_fn(l, |k, _| scale[k] * rhs[k]);
    let h_scale = h_equilibrated.amax();
    let mu = if h_scale > 0.0 {
        let nu = h_equilibrated
            .svd(true, true)
            .solve(&rhs_equilibrated, 1e-14 * h_scale)
            .ok()?;
        DVector::from_fn(l, |k, _| scale[k] * nu[k])
    } else {
        DVector::zeros(l)
    };
    let gt_mu = g.tr_mul(&mu);
    let mut lower = DVector::zeros(n);
    let mut upper = DVector::zeros(n);
    let q_scale = raw
        .x
        .iter()
        .zip(data.weights.iter())
        .map(|(x, w)| (2.0 * w * x).abs())
        .fold(gt_mu.amax(), f64::max)
        .max(f64::MIN_POSITIVE);
    for i in 0..n {
        let gap = 2.0 * data.weights[i] * x[i] - gt_mu[i];
        match bound[i] {
            Bound::Free => {
                x[i] = 0.5 / data.weights[i] * gt_mu[i];
                let slack = 1e-12 * (data.upper[i] - data.lower[i]);
                if x[i] < data.lower[i] - slack || x[i] > data.upper[i] + slack {
                    return None;
                }
                x[i] = x[i].clamp(data.lower[i], data.upper[i]);
            }
            Bound::Lower if gap >= -1e-9 * q_scale => lower[i] = gap.max(0.0),
            Bound::Upper if -gap >= -1e-9 * q_scale => upper[i] = (-gap).max(0.0),
            _ => return None,
        }
    }
    // Torque scale: the largest torque the variables could produce on any row.
    let scale = (0..l)
        .map(|k| {
            (0..n)
                .map(|i| (g[(k, i)] * data.upper[i].abs().max(data.lower[i].abs())).abs())
                .sum::<f64>()
        })
        .fold(b.amax(), f64::max)
        .max(f64::MIN_POSITIVE);
    if (g * &x - b).amax() > 1e-10 * scale {
        return None;
    }
    Some(BoxQpSolution {
        x,
        equality_multipliers: mu,
        lower_bound_multipliers: lower,
        upper_bound_multipliers: upper,
        method: SolveMethod::Clarabel,
        iterations: raw.iterations,
    })
}
