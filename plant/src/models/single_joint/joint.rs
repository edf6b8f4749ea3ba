//! The hinge joint with gravity, eq. (1), and its smooth range limit.
//!
//! ```text
//! dα/dt = ω
//! dω/dt = (M + M_limit(α, ω) + m l_com cos(α - π/2) g) / (Θ + m l_com²)        (1)
//! ```
//!
//! `M` is the muscle torque (2), Θ the moment of inertia about the segment's centre of mass
//! (hence the parallel-axis term). **Sign of g:** as in Table 2, `g` is signed: with the paper's
//! g = -9.81 m/s² the gravity torque m l_com g sin α is negative for 0 < α < π, i.e. gravity
//! pulls the forearm down towards α = 0 (hanging); g = 0 models a horizontal plane.
//!
//! **Range 0 ≤ α < π (gap choice):** the paper only states the range. A smooth, stiff limit
//! torque keeps α inside it without events (so no chattering and a C∞ right-hand side):
//!
//! ```text
//! M_limit = K w [softplus((α_lo - α)/w) - softplus((α - α_hi)/w)]
//!         - D ω [sigmoid((α_lo - α)/w) + sigmoid((α - α_hi)/w)]
//! ```
//!
//! a one-sided spring of stiffness K that engages over a width w beyond α_lo = 0.1 rad and
//! α_hi = π - 0.1 rad, with a damper D gated by the same smooth step. The defaults K = 5000
//! N m/rad and D = 30 N m s/rad (near critical damping, 2√(K (Θ + m l_com²)) = 29.6) hold the
//! largest muscle torque (F_max FV(-∞) d_max ≈ 80 N m) within 0.02 rad of the onset, leaving
//! 0.08 rad before the physical bounds; inside the free range the torque decays like
//! K w exp(-distance / w): 2.3e-3 N m at 10 w = 0.1 rad from an onset, 1.5e-5 N m at 15 w.

use serde::{Deserialize, Serialize};

use crate::error::{check_parameter, FieldName, PlantError};
use crate::smooth::softplus_and_sigmoid;

/// The smooth stiff limit torque that keeps α in its physical range.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RangeLimit {
    /// α_lo [rad]: angle below which the lower (extension) stop engages.
    pub lower_angle: f64,
    /// α_hi [rad]: angle above which the upper (flexion) stop engages.
    pub upper_angle: f64,
    /// K [N m/rad]: stiffness of the stops.
    pub stiffness: f64,
    /// D [N m s/rad]: damping of the stops, gated by their engagement.
    pub damping: f64,
    /// w [rad]: width over which a stop engages.
    pub transition_width: f64,
}

impl Default for RangeLimit {
    fn default() -> Self {
        Self {
            lower_angle: 0.1,
            upper_angle: std::f64::consts::PI - 0.1,
            stiffness: 5000.0,
            damping: 30.0,
            transition_width: 0.01,
        }
    }
}

/// The limit torque and its partial derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitTorque {
    /// M_limit [N m].
    pub torque: f64,
    /// ∂M_limit/∂α [N m/rad].
    pub d_angle: f64,
    /// ∂M_limit/∂ω [N m s/rad].
    pub d_velocity: f64,
}

impl RangeLimit {
    pub fn torque(&self, angle: f64, angular_velocity: f64) -> LimitTorque {
        let w = self.transition_width;
        let x_lo = (self.lower_angle - angle) / w;
        let x_hi = (angle - self.upper_angle) / w;
        let ((p_lo, s_lo), (p_hi, s_hi)) = (stop_engagement(x_lo), stop_engagement(x_hi));
        let gate = s_lo + s_hi;
        // d gate / dα: the lower step falls with α, the upper one rises.
        let d_gate = (-s_lo * (1.0 - s_lo) + s_hi * (1.0 - s_hi)) / w;
        LimitTorque {
            torque: self.stiffness * w * (p_lo - p_hi) - self.damping * angular_velocity * gate,
            d_angle: -self.stiffness * gate - self.damping * angular_velocity * d_gate,
            d_velocity: -self.damping * gate,
        }
    }
}

/// Below this x = (distance into the stop) / w a stop's softplus and sigmoid are e^x < 2e-22
/// of their scale (K w e^x < 1e-20 N m at the defaults), so they are taken as 0: the joint is
/// almost always far from both stops, and every right-hand side then skips two exponentials.
const DISENGAGED: f64 = -50.0;

/// (softplus(x), sigmoid(x)) of one stop, exactly 0 when it is far from engaging.
fn stop_engagement(x: f64) -> (f64, f64) {
    if x < DISENGAGED {
        (0.0, 0.0)
    } else {
        softplus_and_sigmoid(x)
    }
}

/// Parameters of the moving segment and its joint (Table 2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HingeJoint {
    /// m [kg]: mass of the moving segment.
    pub segment_mass: f64,
    /// l_com [m]: distance from the joint axis to the segment's centre of mass.
    pub centre_of_mass_distance: f64,
    /// Θ [kg m²]: moment of inertia about the segment's centre of mass.
    pub inertia_about_centre_of_mass: f64,
    /// g [m/s²]: signed gravitational acceleration of eq. (1); negative pulls towards α = 0.
    pub gravity: f64,
    /// The smooth range limit (gap choice).
    pub limit: RangeLimit,
}

impl Default for HingeJoint {
    /// Table 2: m = 2 kg, l_com = 0.12 m, Θ = 0.015 kg m², g = -9.81 m/s².
    fn default() -> Self {
        Self {
            segment_mass: 2.0,
            centre_of_mass_distance: 0.12,
            inertia_about_centre_of_mass: 0.015,
            gravity: -9.81,
            limit: RangeLimit::default(),
        }
    }
}

impl HingeJoint {
    /// Θ + m l_com² [kg m²]: inertia about the joint axis.
    pub fn inertia_about_axis(&self) -> f64 {
        self.inertia_about_centre_of_mass
            + self.segment_mass * self.centre_of_mass_distance * self.centre_of_mass_distance
    }

    /// m l_com cos(α - π/2) g = m l_com g sin α [N m].
    pub fn gravity_torque(&self, angle: f64) -> f64 {
        self.gravity_torque_from_sin(angle.sin())
    }

    /// [`Self::gravity_torque`] from sin α.
    pub fn gravity_torque_from_sin(&self, sin_angle: f64) -> f64 {
        self.segment_mass * self.centre_of_mass_distance * self.gravity * sin_angle
    }

    /// ∂(gravity torque)/∂α [N m/rad].
    pub fn d_gravity_torque(&self, angle: f64) -> f64 {
        self.d_gravity_torque_from_cos(angle.cos())
    }

    /// [`Self::d_gravity_torque`] from cos α.
    pub fn d_gravity_torque_from_cos(&self, cos_angle: f64) -> f64 {
        self.segment_mass * self.centre_of_mass_distance * self.gravity * cos_angle
    }
}

/// Checks the joint parameters; `prefix` names the joint in errors.
pub(crate) fn validate_joint(j: &HingeJoint, prefix: &str) -> Result<(), PlantError> {
    let n = |field: &'static str| FieldName { prefix, field };
    check_parameter(
        n("segment_mass"),
        j.segment_mass,
        j.segment_mass > 0.0,
        "a mass > 0 kg",
    )?;
    check_parameter(
        n("centre_of_mass_distance"),
        j.centre_of_mass_distance,
        j.centre_of_mass_distance >= 0.0,
        "a distance >= 0 m",
    )?;
    check_parameter(
        n("inertia_about_centre_of_mass"),
        j.inertia_about_centre_of_mass,
        j.inertia_about_centre_of_mass >= 0.0 && j.inertia_about_axis() > 0.0,
        "an inertia >= 0 kg m² with Θ + m l_com² > 0",
    )?;
    check_parameter(
        n("gravity"),
        j.gravity,
        true,
        "a finite acceleration in m/s²",
    )?;
    let l = &j.limit;
    check_parameter(
        n("limit.lower_angle"),
        l.lower_angle,
        l.lower_angle >= 0.0 && l.lower_angle < l.upper_angle,
        "an angle in [0, limit.upper_angle) rad",
    )?;
    check_parameter(
        n("limit.upper_angle"),
        l.upper_angle,
        l.upper_angle < std::f64::consts::PI,
        "an angle below π rad",
    )?;
    check_parameter(
        n("limit.stiffness"),
        l.stiffness,
        l.stiffness > 0.0,
        "a stiffness > 0 N m/rad",
    )?;
    check_parameter(
        n("limit.damping"),
        l.damping,
        l.damping >= 0.0,
        "a damping >= 0 N m s/rad",
    )?;
    check_parameter(
        n("limit.transition_width"),
        l.transition_width,
        l.transition_width > 0.0,
        "a width > 0 rad",
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gravity_pulls_towards_hanging() {
        let j = HingeJoint::default();
        assert!(j.gravity_torque(0.5) < 0.0 && j.gravity_torque(2.5) < 0.0);
        assert!((j.gravity_torque(std::f64::consts::FRAC_PI_2) + 2.0 * 0.12 * 9.81).abs() < 1e-12);
    }

    #[test]
    fn limit_pushes_back_into_range_and_derivatives_are_exact() {
        let l = RangeLimit::default();
        assert!(l.torque(0.05, 0.0).torque > 200.0);
        assert!(l.torque(3.1, 0.0).torque < -200.0);
        assert!(l.torque(1.5, 0.0).torque.abs() < 1e-12);
        assert!(l.torque(0.2, 0.0).torque.abs() < 3e-3);
        assert!(l.torque(0.25, 0.0).torque.abs() < 2e-5);
        for (a, w) in [(0.09, 2.0), (0.1, -1.0), (1.0, 3.0), (3.05, -4.0)] {
            let e = 1e-7;
            let t = l.torque(a, w);
            let da = (l.torque(a + e, w).torque - l.torque(a - e, w).torque) / (2.0 * e);
            let dw = (l.torque(a, w + e).torque - l.torque(a, w - e).torque) / (2.0 * e);
            assert!((da - t.d_angle).abs() < 1e-4 * (1.0 + da.abs()), "{a}");
            assert!((dw - t.d_velocity).abs() < 1e-6 * (1.0 + dw.abs()));
        }
    }
}
