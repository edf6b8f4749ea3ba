//! Section IV: which desired forces the exoskeleton can realise.
//!
//! Step 1's solution f0 satisfies τ0 = A f0 (15) and q0 = Aᵀμ0 + λ0 (16), q0_j = 2 f0_j /
//! PCSA_j² (17, r = 2). Split the muscles into the set U whose nominal force is strictly inside
//! its bounds and the rest (V: at a bound), permuting (16) into (18):
//! [q̃0; q_v] = [Ã_u; Ã_v] μ0 + [0; λ0] (the paper's lower bound is 0, so q_v = 0 there).
//!
//! The theorem: for a free parameter β ∈ R^l (the paper's α in (19); named `multiplier_shift`
//! here to keep it apart from the force ratios α_j of eq. 4) with λ0 − Ã_v β ≥ 0, the forces
//!
//! ```text
//!     f_d = w(q̃0 + Ã_u β)                                  (19)
//! ```
//!
//! (w the inverse of (17): f_j = PCSA_j² q_j / 2 on U, unchanged on V) are Crowninshield-optimal
//! for the torque A f_d, so the device realises them by exerting
//!
//! ```text
//!     τ_a = A f_d − τ0                                      (20)
//! ```
//!
//! Sign: (20) is the change of the muscle torque. With eq. (1), τ0 = A f + E p, the actuators
//! themselves then produce E p_d = τ0 − A f_d = −τ_a; [`assist_torque`] returns τ_a exactly as
//! (20) prints it and [`actuator_torque`] returns E p_d.
//!
//! Bounds: the paper drops f ≤ f_max and uses lb = 0. Here the muscles at their upper bound
//! (multipliers ν0) belong to V as well, and the sign condition of each active bound must
//! survive the shift: λ0_j − a_jᵀβ ≥ 0 at a lower bound,
//! ν0_j + a_jᵀβ ≥ 0 at an upper bound, and on U the new forces must stay inside [lb, ub].
//!
//! [`FeasibleSet::nearest_feasible_ratio`] answers whether requested ratios α are feasible and
//! gives the nearest feasible ones: it minimises Σ_{j∈U} (α_j(β) − α_req,j)² over the β above
//! (a small QP solved by clarabel), optionally also requiring that actuators with moment arms E
//! and 0 ≤ p ≤ p_max can produce E p = −τ_a.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector};

use super::cost::Actuators;
use super::error::{check_finite_entries, check_len, AllocationError, AllocationStep};
use super::qp::{BoxQpData, BoxQpSolution};

/// Ratios closer than this (in the Euclidean norm) to the feasible set count as feasible.
pub const RATIO_FEASIBILITY_TOLERANCE: f64 = 1e-6;

/// The assist torque of eq. (20), τ_a = A f_d − τ0 (N m).
pub fn assist_torque(
    moment_arms: &DMatrix<f64>,
    desired_forces: &DVector<f64>,
    nominal_torque: &DVector<f64>,
) -> Result<DVector<f64>, AllocationError> {
    check_len(
        "desired forces f_d (columns of A)",
        moment_arms.ncols(),
        desired_forces.len(),
    )?;
    check_torque_rows(moment_arms, nominal_torque)?;
    Ok(moment_arms * desired_forces - nominal_torque)
}

/// Checks that τ0 has one entry per row of A.
fn check_torque_rows(
    moment_arms: &DMatrix<f64>,
    nominal_torque: &DVector<f64>,
) -> Result<(), AllocationError> {
    check_len(
        "joint torque tau0 (rows of A)",
        moment_arms.nrows(),
        nominal_torque.len(),
    )
}

/// The torque the actuators must produce under eq. (1), E p_d = τ0 − A f_d = −τ_a (N m).
pub fn actuator_torque(
    moment_arms: &DMatrix<f64>,
    desired_forces: &DVector<f64>,
    nominal_torque: &DVector<f64>,
) -> Result<DVector<f64>, AllocationError> {
    Ok(-assist_torque(moment_arms, desired_forces, nominal_torque)?)
}

/// Where a muscle's nominal force lies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NominalBound {
    /// Strictly inside its bounds: in U, controllable through (19).
    Free,
    /// At its lower bound (f0_j = 0 in the paper): in V, λ0_j ≥ 0.
    Lower,
    /// At its upper bound f_max: in V, ν0_j ≥ 0.
    Upper,
}

/// Whether a desired force vector is in the set (19), and the β that generates it.
#[derive(Debug, Clone, PartialEq)]
pub struct Membership {
    /// True when f_d is in (19) within the tolerance given.
    pub contained: bool,
    /// β: the least-squares multiplier shift for f_d on U.
    pub multiplier_shift: DVector<f64>,
    /// max_j |f_d,j − w(q̃0 + Ã_u β)_j| (N), over all muscles (V muscles must keep f0).
    pub force_mismatch: f64,
    /// The most negative active-bound multiplier after the shift (0 when all are ≥ 0).
    pub multiplier_violation: f64,
    /// The largest bound violation of f_d (N).
    pub bound_violation: f64,
}

/// The answer to "is this α feasible, and what is the nearest feasible α?".
#[derive(Debug, Clone, PartialEq)]
pub struct RatioFeasibility {
    /// True when the requested ratios are within [`RATIO_FEASIBILITY_TOLERANCE`] of the set.
    pub feasible: bool,
    /// ||α_nearest − α_requested||₂.
    pub distance: f64,
    /// The nearest feasible ratios α (muscles in V with f0_j > 0 get 1; those with f0_j = 0
    /// keep the requested value, which changes nothing).
    pub nearest_ratios: DVector<f64>,
    /// f_d = α_nearest ∘ f0 (N), a point of (19).
    pub desired_forces: DVector<f64>,
    /// β of (19).
    pub multiplier_shift: DVector<f64>,
    /// τ_a of (20) for these forces (N m).
    pub assist_torque: DVector<f64>,
    /// Actuator forces p with E p = −τ_a, 0 ≤ p ≤ p_max, when the device was included.
    pub actuator_forces: Option<DVector<f64>>,
}

/// The feasible set (19) around one Step-1 solution.
#[derive(Debug, Clone)]
pub struct FeasibleSet {
    moment_arms: DMatrix<f64>,
    nominal_torque: DVector<f64>,
    nominal_forces: DVector<f64>,
    lower_multipliers: DVector<f64>,
    upper_multipliers: DVector<f64>,
    /// PCSA_j² / 2 = 1/(2 w_j): the slope of w, the inverse of (17).
    half_inverse_weights: DVector<f64>,
    lower: DVector<f64>,
    upper: DVector<f64>,
    classes: Vec<NominalBound>,
}

impl FeasibleSet {
    /// The set around Step 1's solution `nominal` for A (l x m), τ0 and the muscle program
    /// (weights 1/PCSA² and bounds). A muscle counts as at a bound when it is within 1e-7 of
    /// its force range from it.
    pub fn new(
        moment_arms: &DMatrix<f64>,
        nominal_torque: &DVector<f64>,
        program: &BoxQpData,
        nominal: &BoxQpSolution,
    ) -> Result<Self, AllocationError> {
        let m = program.len();
        check_len(
            "moment-arm matrix A: columns (muscles)",
            m,
            moment_arms.ncols(),
        )?;
        check_torque_rows(moment_arms, nominal_torque)?;
        check_len("nominal forces f0", m, nominal.x.len())?;
        check_len(
            "multipliers mu0 (rows of A)",
            moment_arms.nrows(),
            nominal.equality_multipliers.len(),
        )?;
        let classes = (0..m)
            .map(|j| {
                let tol = 1e-7 * (program.upper[j] - program.lower[j]);
                if nominal.x[j] - program.lower[j] <= tol {
                    NominalBound::Lower
                } else if program.upper[j] - nominal.x[j] <= tol {
                    NominalBound::Upper
                } else {
                    NominalBound::Free
                }
            })
            .collect();
        Ok(Self {
            moment_arms: moment_arms.clone(),
            nominal_torque: nominal_torque.clone(),
            nominal_forces: nominal.x.clone(),
            lower_multipliers: nominal.lower_bound_multipliers.clone(),
            upper_multipliers: nominal.upper_bound_multipliers.clone(),
            half_inverse_weights: program.weights.map(|w| 0.5 / w),
            lower: program.lower.clone(),
            upper: program.upper.clone(),
            classes,
        })
    }

    /// Where each muscle's nominal force lies (U = `Free`, V = the others).
    pub fn classes(&self) -> &[NominalBound] {
        &self.classes
    }

    /// Checks that `values` (named `what` in the error) has one entry per muscle; returns
    /// (l, m), the shape of A.
    fn check_per_muscle(
        &self,
        what: &str,
        values: &DVector<f64>,
    ) -> Result<(usize, usize), AllocationError> {
        let (l, m) = self.moment_arms.shape();
        check_len(what, m, values.len())?;
        Ok((l, m))
    }

    fn free(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.classes.len()).filter(|&j| self.classes[j] == NominalBound::Free)
    }

    /// Eq. (19): f_d = w(q̃0 + Ã_u β) on U, f0 on V.
    pub fn desired_forces(
        &self,
        multiplier_shift: &DVector<f64>,
    ) -> Result<DVector<f64>, AllocationError> {
        check_len(
            "multiplier shift beta (one per coordinate)",
            self.moment_arms.nrows(),
            multiplier_shift.len(),
        )?;
        let shift = self.moment_arms.tr_mul(multiplier_shift);
        let mut f = self.nominal_forces.clone();
        for j in self.free() {
            f[j] += self.half_inverse_weights[j] * shift[j];
        }
        Ok(f)
    }

    /// The most negative active-bound multiplier after shifting μ0 by β (0 when none is).
    pub fn multiplier_violation(&self, multiplier_shift: &DVector<f64>) -> f64 {
        let shift = self.moment_arms.tr_mul(multiplier_shift);
        let mut worst: f64 = 0.0;
        for (j, class) in self.classes.iter().enumerate() {
            let shifted = match class {
                NominalBound::Free => continue,
                NominalBound::Lower => self.lower_multipliers[j] - shift[j],
                NominalBound::Upper => self.upper_multipliers[j] + shift[j],
            };
            worst = worst.max(-shifted);
        }
        worst
    }

    /// Whether f_d is in (19) within `force_tolerance` (N) and a multiplier tolerance relative
    /// to the largest nominal multiplier.
    pub fn contains(
        &self,
        desired_forces: &DVector<f64>,
        force_tolerance: f64,
    ) -> Result<Membership, AllocationError> {
        let (l, m) =
            self.check_per_muscle("desired forces f_d (one per muscle)", desired_forces)?;
        check_finite_entries(desired_forces.as_slice(), |j| {
            format!("desired force of muscle {j}")
        })?;
        // β from the least-squares fit of D_U A_Uᵀ β = (f_d − f0)_U.
        let free: Vec<usize> = self.free().collect();
        let design = DMatrix::from_fn(free.len(), l, |r, k| {
            self.half_inverse_weights[free[r]] * self.moment_arms[(k, free[r])]
        });
        let target = DVector::from_fn(free.len(), |r, _| {
            desired_forces[free[r]] - self.nominal_forces[free[r]]
        });
        let multiplier_shift = if free.is_empty() {
            DVector::zeros(l)
        } else {
            design
                .clone()
                .svd(true, true)
                .solve(&target, 1e-12)
                .map_err(|e| AllocationError::InvalidValue {
                    what: format!("least-squares fit of the multiplier shift ({e})"),
                    value: f64::from(free.len() as u32),
                    expected: "a solvable fit".into(),
                })?
        };
        let generated = self.desired_forces(&multiplier_shift)?;
        let force_mismatch = (desired_forces - &generated).amax();
        let multiplier_violation = self.multiplier_violation(&multiplier_shift);
        let bound_violation = (0..m)
            .map(|j| {
                (self.lower[j] - desired_forces[j])
                    .max(desired_forces[j] - self.upper[j])
                    .max(0.0)
            })
            .fold(0.0, f64::max);
        let multiplier_scale = self
            .lower_multipliers
            .amax()
            .max(self.upper_multipliers.amax())
            .max(f64::MIN_POSITIVE);
        Ok(Membership {
            contained: force_mismatch <= force_tolerance
                && bound_violation <= force_tolerance
                && multiplier_violation <= 1e-9 * multiplier_scale,
            multiplier_shift,
            force_mismatch,
            multiplier_violation,
            bound_violation,
        })
    }

    /// Is α feasible, and which feasible α is nearest (module documentation)? With `device`
    /// = (E, actuators), the assist must also be producible: E p = −τ_a, 0 ≤ p ≤ p_max.
    pub fn nearest_feasible_ratio(
        &self,
        requested_ratios: &DVector<f64>,
        device: Option<(&DMatrix<f64>, &Actuators)>,
    ) -> Result<RatioFeasibility, AllocationError> {
        let (l, m) =
            self.check_per_muscle("force ratios alpha (one per muscle)", requested_ratios)?;
        for (j, &a) in requested_ratios.iter().enumerate() {
            if !(a.is_finite() && a >= 0.0) {
                return Err(AllocationError::InvalidValue {
                    what: format!("force ratio alpha of muscle {j}"),
                    value: a,
                    expected: "a finite ratio >= 0 (eq. 4)".into(),
                });
            }
        }
        if let Some((e, actuators)) = device {
            check_len("moment-arm matrix E: rows (coordinates)", l, e.nrows())?;
            check_len(
                "moment-arm matrix E: columns (actuators)",
                actuators.len(),
                e.ncols(),
            )?;
            check_finite_entries(e.as_slice(), |k| {
                format!("moment arm E[coordinate {}, actuator {}]", k % l, k / l)
            })?;
        }
        let free: Vec<usize> = self.free().collect();
        let n_act = device.map_or(0, |(e, _)| e.ncols());

        let mut shift = DVector::zeros(l);
        let mut actuator_forces = device.map(|_| DVector::zeros(n_act));
        if !free.is_empty() {
            let (beta, p) = self.solve_nearest(&free, requested_ratios, device)?;
            shift = beta;
            if let Some(p) = p {
                actuator_forces = Some(p);
            }
        }
        // With U empty nothing can change: β = 0, no assist, p = 0.

        let desired_forces = self.desired_forces(&shift)?;
        let nearest_ratios = DVector::from_fn(m, |j, _| match self.classes[j] {
            NominalBound::Free => desired_forces[j] / self.nominal_forces[j],
            _ if self.nominal_forces[j] > 0.0 => 1.0,
            _ => requested_ratios[j],
        });
        let distance = (&nearest_ratios - requested_ratios).norm();
        let assist = assist_torque(&self.moment_arms, &desired_forces, &self.nominal_torque)?;
        Ok(RatioFeasibility {
            feasible: distance <= RATIO_FEASIBILITY_TOLERANCE,
            distance,
            nearest_ratios,
            desired_forces,
            multiplier_shift: shift,
            assist_torque: assist,
            actuator_forces,
        })
    }

    /// The QP of [`Self::nearest_feasible_ratio`] in variables (γ, π), β = σ γ, p = p_max ∘ π.
    fn solve_nearest(
        &self,
        free: &[usize],
        requested: &DVector<f64>,
        device: Option<(&DMatrix<f64>, &Actuators)>,
    ) -> Result<(DVector<f64>, Option<DVector<f64>>), AllocationError> {
        let l = self.moment_arms.nrows();
        let n_act = device.map_or(0, |(e, _)| e.ncols());
        let nv = l + n_act;
        let a = &self.moment_arms;
        // α_j(β) = 1 + c_jᵀ β on U, c_j = D_j a_j / f0_j.
        let c_raw = DMatrix::from_fn(free.len(), l, |r, k| {
            let j = free[r];
            self.half_inverse_weights[j] * a[(k, j)] / self.nominal_forces[j]
        });
        let sigma = 1.0 / c_raw.amax().max(f64::MIN_POSITIVE);
        let c = &c_raw * sigma;
        let target = DVector::from_fn(free.len(), |r, _| requested[free[r]] - 1.0);

        // Objective ½ xᵀPx + qᵀx with P = 2 CᵀC (+ tiny regularisation), q = −2 Cᵀ target.
        let ctc = c.tr_mul(&c);
        let reg = 1e-10 * (ctc.trace() / l as f64).max(1e-300);
        let mut p_dense = DMatrix::zeros(nv, nv);
        p_dense.view_mut((0, 0), (l, l)).copy_from(&(&ctc * 2.0));
        for k in 0..nv {
            p_dense[(k, k)] += 2.0 * reg;
        }
        let mut q = DVector::zeros(nv);
        q.rows_mut(0, l).copy_from(&(c.tr_mul(&target) * -2.0));

        // Constraint rows, each normalised by its largest coefficient.
        let mut eq_rows: Vec<(DVector<f64>, f64)> = Vec::new();
        let mut ineq_rows: Vec<(DVector<f64>, f64)> = Vec::new();
        let push = |rows: &mut Vec<(DVector<f64>, f64)>, row: DVector<f64>, rhs: f64| {
            let scale = row.amax();
            if scale > 0.0 {
                rows.push((row / scale, rhs / scale));
            }
        };
        for (j, class) in self.classes.iter().enumerate() {
            let mut row = DVector::zeros(nv);
            match class {
                NominalBound::Lower => {
                    // λ0_j − a_jᵀ σ γ ≥ 0
                    for k in 0..l {
                        row[k] = a[(k, j)] * sigma;
                    }
                    push(&mut ineq_rows, row, self.lower_multipliers[j].max(0.0));
                }
                NominalBound::Upper => {
                    // ν0_j + a_jᵀ σ γ ≥ 0
                    for k in 0..l {
                        row[k] = -a[(k, j)] * sigma;
                    }
                    push(&mut ineq_rows, row, self.upper_multipliers[j].max(0.0));
                }
                NominalBound::Free => {
                    // lb_j ≤ f0_j + D_j a_jᵀ σ γ ≤ ub_j
                    for k in 0..l {
                        row[k] = self.half_inverse_weights[j] * a[(k, j)] * sigma;
                    }
                    push(
                        &mut ineq_rows,
                        row.clone(),
                        self.upper[j] - self.nominal_forces[j],
                    );
                    push(&mut ineq_rows, -row, self.nominal_forces[j] - self.lower[j]);
                }
            }
        }
        if let Some((e, actuators)) = device {
            // E p = −τ_a = −A_U D_U A_Uᵀ β  ⇔  K σ γ + E diag(p_max) π = 0.
            let mut k_matrix = DMatrix::<f64>::zeros(l, l);
            for &j in free {
                for r in 0..l {
                    for s in 0..l {
                        k_matrix[(r, s)] += a[(r, j)] * self.half_inverse_weights[j] * a[(s, j)];
                    }
                }
            }
            for r in 0..l {
                let mut row = DVector::zeros(nv);
                for s in 0..l {
                    row[s] = k_matrix[(r, s)] * sigma;
                }
                for i in 0..n_act {
                    row[l + i] = e[(r, i)] * actuators.max_force()[i];
                }
                push(&mut eq_rows, row, 0.0);
            }
            for i in 0..n_act {
                let mut row = DVector::zeros(nv);
                row[l + i] = 1.0;
                push(&mut ineq_rows, row.clone(), 1.0);
                push(&mut ineq_rows, -row, 0.0);
            }
        }
        let rows = eq_rows.len() + ineq_rows.len();
        let mut m_dense = DMatrix::zeros(rows, nv);
        let mut rhs = Vec::with_capacity(rows);
        for (r, (row, b)) in eq_rows.iter().chain(ineq_rows.iter()).enumerate() {
            m_dense.row_mut(r).copy_from(&row.transpose());
            rhs.push(*b);
        }
        let mut cones = Vec::new();
        if !eq_rows.is_empty() {
            cones.push(SupportedConeT::ZeroConeT(eq_rows.len()));
        }
        if !ineq_rows.is_empty() {
            cones.push(SupportedConeT::NonnegativeConeT(ineq_rows.len()));
        }
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(1e-11)
            .tol_gap_rel(1e-11)
            .tol_feas(1e-11)
            .build()
            .expect("the clarabel settings are valid");
        let mut solver = DefaultSolver::new(
            &upper_triangle_csc(&p_dense),
            q.as_slice(),
            &dense_csc(&m_dense),
            &rhs,
            &cones,
            settings,
        )
        .map_err(|e| AllocationError::Solver {
            step: AllocationStep::NearestFeasibleRatio,
            status: format!("setup failed: {e}"),
        })?;
        solver.solve();
        let sol = &solver.solution;
        match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            status => {
                return Err(AllocationError::Solver {
                    step: AllocationStep::NearestFeasibleRatio,
                    status: format!("{status:?}"),
                })
            }
        }
        let beta = DVector::from_fn(l, |k, _| sol.x[k] * sigma);
        let p = device.map(|(_, actuators)| {
            DVector::from_fn(n_act, |i, _| {
                (sol.x[l + i] * actuators.max_force()[i]).clamp(0.0, actuators.max_force()[i])
            })
        });
        Ok((beta, p))
    }
}

/// A dense matrix as CSC (zeros dropped).
fn dense_csc(m: &DMatrix<f64>) -> CscMatrix<f64> {
    columns_csc(m, |_| m.nrows())
}

/// The upper triangle of a square dense matrix as CSC (zeros dropped).
fn upper_triangle_csc(m: &DMatrix<f64>) -> CscMatrix<f64> {
    columns_csc(m, |c| c + 1)
}

/// Rows 0..`rows_of(c)` of each column c of `m` as CSC, of m's shape (zeros dropped).
fn columns_csc(m: &DMatrix<f64>, rows_of: impl Fn(usize) -> usize) -> CscMatrix<f64> {
    let (rows, cols) = m.shape();
    let mut colptr = vec![0];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for c in 0..cols {
        for r in 0..rows_of(c) {
            if m[(r, c)] != 0.0 {
                rowval.push(r);
                nzval.push(m[(r, c)]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}
