//! The passive (parallel elastic) element of the Hill muscle, the second term of eq. (3):
//!
//! ```text
//! F_passive = F_max F_PE_max F_PE(l_CE / l_CE_opt)
//! F_PE(λ)   = (exp(k_PE s(λ) / ε₀) - 1) / (exp(k_PE) - 1)
//! s(λ)      = w softplus((λ - 1) / w)
//! ```
//!
//! The paper gives only the ratio F_PE_max = 0.5 and cites van Soest and Bobbert (1993) without
//! the curve. **Gap choice:** the exponential passive curve of Thelen (2003), "Adjustment of
//! muscle mechanics model parameters to simulate dynamic contractions in older adults", J.
//! Biomech. Eng. 125:70-77, eq. (3), with its young-adult constants k_PE = 4 and ε₀ = 0.6:
//! F_PE = 1 at 60 % fibre strain, so the paper's F_PE_max is the passive force at that strain as
//! a fraction of F_max. Thelen's curve is meant for λ ≥ 1 only (it turns slightly negative below
//! and has a slope kink when clamped at λ = 1); here the strain λ - 1 passes through a softplus of
//! width w = 0.01, which makes F_PE smooth, non-negative and within 0.1 % of F_max of Thelen's
//! clamped curve everywhere (the largest difference, at λ = 1, is F_PE = 9e-4).

use serde::{Deserialize, Serialize};

use crate::smooth::softplus_and_sigmoid;

/// Parameters of the passive element.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PassiveElement {
    /// F_PE_max [1]: passive force at strain ε₀ as a fraction of F_max (Table 2: 0.5).
    pub max_force_ratio: f64,
    /// ε₀ [1]: fibre strain at which F_PE = 1 (Thelen 2003: 0.6).
    pub strain_at_unit_force: f64,
    /// k_PE [1]: exponential shape factor (Thelen 2003: 4).
    pub shape_factor: f64,
    /// w [1]: strain width of the softplus that smooths the slack-to-taut transition.
    pub smoothing_strain: f64,
}

impl Default for PassiveElement {
    fn default() -> Self {
        Self {
            max_force_ratio: 0.5,
            strain_at_unit_force: 0.6,
            shape_factor: 4.0,
            smoothing_strain: 0.01,
        }
    }
}

impl PassiveElement {
    /// The curve with its constants evaluated once, for the right-hand side.
    pub fn curve(&self) -> PassiveCurve {
        PassiveCurve {
            rate: self.shape_factor / self.strain_at_unit_force,
            inverse_normaliser: 1.0 / self.shape_factor.exp_m1(),
            smoothing_strain: self.smoothing_strain,
        }
    }

    /// F_PE(λ) [1] at normalised fibre length λ = l_CE / l_CE_opt.
    pub fn normalised_force(&self, normalised_length: f64) -> f64 {
        self.curve().force(normalised_length)
    }

    /// dF_PE/dλ [1].
    pub fn d_normalised_force(&self, normalised_length: f64) -> f64 {
        self.curve().force_and_slope(normalised_length).1
    }
}

/// F_PE with k_PE / ε₀ and 1 / (exp(k_PE) - 1) precomputed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PassiveCurve {
    rate: f64,
    inverse_normaliser: f64,
    smoothing_strain: f64,
}

impl PassiveCurve {
    /// F_PE(λ) [1].
    pub fn force(&self, normalised_length: f64) -> f64 {
        let w = self.smoothing_strain;
        let (softplus, _) = softplus_and_sigmoid((normalised_length - 1.0) / w);
        (self.rate * w * softplus).exp_m1() * self.inverse_normaliser
    }

    /// (F_PE(λ), dF_PE/dλ) [1], from one softplus and one exponential.
    pub fn force_and_slope(&self, normalised_length: f64) -> (f64, f64) {
        let w = self.smoothing_strain;
        let (softplus, sigmoid) = softplus_and_sigmoid((normalised_length - 1.0) / w);
        let grown = (self.rate * w * softplus).exp_m1();
        (
            grown * self.inverse_normaliser,
            self.rate * (grown + 1.0) * sigmoid * self.inverse_normaliser,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn thelen_clamped(l: f64) -> f64 {
        if l <= 1.0 {
            0.0
        } else {
            ((4.0 * (l - 1.0) / 0.6).exp() - 1.0) / (4f64.exp() - 1.0)
        }
    }

    #[test]
    fn follows_thelen_and_is_smooth() {
        let pe = PassiveElement::default();
        for i in 0..=100 {
            let l = 0.5 + i as f64 * 0.012;
            assert!(pe.normalised_force(l) >= 0.0);
            assert!(
                (pe.normalised_force(l) - thelen_clamped(l)).abs() < 1e-3,
                "λ = {l}"
            );
            let e = 1e-7;
            let fd = (pe.normalised_force(l + e) - pe.normalised_force(l - e)) / (2.0 * e);
            assert!((fd - pe.d_normalised_force(l)).abs() < 1e-6);
        }
        assert!((pe.normalised_force(1.6) - 1.0).abs() < 1e-3);
    }
}
