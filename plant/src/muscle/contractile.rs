//! The active (contractile) element of the Hill muscle, eqs. (3), (5) and (6) of the elbow paper:
//!
//! ```text
//! F_active = F_max FL(l_CE) FV(v_CE) q                                        (3, active part)
//! FL(l_CE) = c (l_CE/l_CE_opt)² - 2 c (l_CE/l_CE_opt) + c + 1 = 1 + c (l_CE/l_CE_opt - 1)²   (5)
//! FV(v_CE) = -(3/2) arctan((9/5) v_CE - 9/25) / π + 167/200                  (6)
//! ```
//!
//! Eq. (5) is van Soest and Bobbert's (1993) parabola with its peak FL = 1 at the optimal fibre
//! length; with `c < 0` it is positive for `|l_CE/l_CE_opt - 1| < 1/√(-c)` (0.44 .. 1.56 for
//! c = -3.19). It is used as printed (no clamp at zero): the path geometry is validated so that
//! the fibres cannot leave the positive region within the joint range.
//!
//! Eq. (6) is the paper's smooth fit to Hill's curve, in SI units (v_CE in m/s). Its sign
//! convention follows from its shape: FV(0) = 1 (isometric), FV decreases with v_CE towards
//! 0.085 and rises towards 1.585 for v_CE → -∞, so **v_CE > 0 is shortening** (concentric) and
//! v_CE < 0 lengthening (eccentric), as in Hill's "contraction velocity".

use serde::{Deserialize, Serialize};

/// Scale of eq. (6): 3 / (2π).
const FV_SCALE: f64 = 1.5 / std::f64::consts::PI;
/// Slope inside the arctangent of eq. (6), 9/5 [s/m].
const FV_SLOPE: f64 = 9.0 / 5.0;
/// Offset inside the arctangent of eq. (6), 9/25.
const FV_SHIFT: f64 = 9.0 / 25.0;
/// Additive constant of eq. (6), 167/200.
const FV_OFFSET: f64 = 167.0 / 200.0;

/// Parameters of the contractile element (Table 2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContractileElement {
    /// F_max [N]: maximal isometric force.
    pub max_isometric_force: f64,
    /// l_CE_opt [m]: fibre length at which FL peaks.
    pub optimal_fibre_length: f64,
    /// c [1]: curvature of the force-length parabola (5); must be negative.
    pub force_length_shape: f64,
}

impl Default for ContractileElement {
    /// Table 2: F_max = 1000 N, l_CE_opt = 0.3 m, c = -3.19.
    fn default() -> Self {
        Self {
            max_isometric_force: 1000.0,
            optimal_fibre_length: 0.3,
            force_length_shape: -3.19,
        }
    }
}

impl ContractileElement {
    /// FL(l_CE) of eq. (5) [1].
    pub fn force_length(&self, fibre_length: f64) -> f64 {
        let d = fibre_length / self.optimal_fibre_length - 1.0;
        1.0 + self.force_length_shape * d * d
    }

    /// dFL/dl_CE [1/m].
    pub fn d_force_length(&self, fibre_length: f64) -> f64 {
        let d = fibre_length / self.optimal_fibre_length - 1.0;
        2.0 * self.force_length_shape * d / self.optimal_fibre_length
    }

    /// Half-width of the region where FL > 0, in units of l_CE_opt: 1/√(-c).
    pub fn positive_force_half_width(&self) -> f64 {
        1.0 / (-self.force_length_shape).sqrt()
    }

    /// FV(v_CE) of eq. (6) [1]; `shortening_velocity` > 0 is concentric.
    pub fn force_velocity(shortening_velocity: f64) -> f64 {
        -FV_SCALE * (FV_SLOPE * shortening_velocity - FV_SHIFT).atan() + FV_OFFSET
    }

    /// dFV/dv_CE [s/m].
    pub fn d_force_velocity(shortening_velocity: f64) -> f64 {
        let z = FV_SLOPE * shortening_velocity - FV_SHIFT;
        -FV_SCALE * FV_SLOPE / (1.0 + z * z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curves_have_the_papers_landmarks() {
        let ce = ContractileElement::default();
        assert_eq!(ce.force_length(0.3), 1.0);
        let w = ce.positive_force_half_width();
        assert!(ce.force_length(0.3 * (1.0 + w)).abs() < 1e-12);
        // FV(0) = 1 to the precision of the paper's fitted constants.
        assert!((ContractileElement::force_velocity(0.0) - 1.0).abs() < 1e-3);
        assert!(ContractileElement::force_velocity(1.0) < 1.0);
        assert!(ContractileElement::force_velocity(-1.0) > 1.0);
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let ce = ContractileElement::default();
        let e = 1e-7;
        for l in [0.2, 0.29, 0.31, 0.4] {
            let fd = (ce.force_length(l + e) - ce.force_length(l - e)) / (2.0 * e);
            assert!((fd - ce.d_force_length(l)).abs() < 1e-6);
        }
        for v in [-2.0, -0.1, 0.0, 0.2, 3.0] {
            let fd = (ContractileElement::force_velocity(v + e)
                - ContractileElement::force_velocity(v - e))
                / (2.0 * e);
            assert!((fd - ContractileElement::d_force_velocity(v)).abs() < 1e-7);
        }
    }
}
