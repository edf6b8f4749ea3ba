//! The fixed data of a box QP (weights and bounds) and the KKT check of a solution: absolute and
//! relative residuals, for the QP itself and for the least-squares problem of an unreachable
//! request (signs and problems as in the [parent module](super)).

use nalgebra::{DMatrix, DVector};

use super::{BoxQpSolution, KKT_ACCEPTANCE, LEAST_SQUARES_REGULARISATION};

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

/// Whether every entry of `s` (point and multipliers) is finite.
pub(super) fn finite(s: &BoxQpSolution) -> bool {
    s.x.iter()
        .chain(s.equality_multipliers.iter())
        .chain(s.lower_bound_multipliers.iter())
        .chain(s.upper_bound_multipliers.iter())
        .all(|v| v.is_finite())
}
