//! OpenSim 4.6's `Millard2012EquilibriumMuscle` with an elastic tendon and the fibre length as
//! a state, or with a rigid tendon (`ignore_tendon_compliance`, below), reproduced formula for
//! formula. The formulas are taken from opensim-core at the 4.6
//! build (commit 85aaf64; these files are unchanged on later `main`):
//! `OpenSim/Actuators/Millard2012EquilibriumMuscle.cpp` (named `Millard::…` below), the curve
//! classes `ActiveForceLengthCurve.cpp`, `ForceVelocityCurve.cpp`, `ForceVelocityInverseCurve.cpp`,
//! `FiberForceLengthCurve.cpp`, `TendonForceLengthCurve.cpp`, the curves' construction in
//! `OpenSim/Common/SmoothSegmentedFunctionFactory.cpp`, their evaluation in
//! `SmoothSegmentedFunction.cpp` and `SegmentedQuinticBezierToolkit.cpp`,
//! `MuscleFirstOrderActivationDynamicModel.cpp` and `MuscleFixedWidthPennationModel.cpp`. After
//! Millard, Uchida, Seth and Delp, "Flexing computational muscle: modeling and simulation of
//! musculotendon dynamics", J. Biomech. Eng. 135 (2013) 021005.
//!
//! The states are the activation a and the fibre length l_m; the input is the excitation u; the
//! path gives l_mt. Normalised: l̃ = l_m/l_opt, l̃_t = l_t/l_s, ṽ = v_m/(l_opt v_max).
//!
//! # Activation (`MuscleFirstOrderActivationDynamicModel::calcDerivative`)
//!
//! As Thelen's: â = clamp(a_min, a, 1), τ = τ_act (0.5 + 1.5 â) if u > â else
//! τ_deact / (0.5 + 1.5 â), da/dt = (u - â)/τ. The excitation is not clamped. Millard's
//! defaults: τ_act = 0.01 s, τ_deact = 0.04 s, a_min = 0.01. With damping (below) a_min may be 0
//! (MoBL_ARMS_41 uses 0); without, OpenSim requires a_min ≥ 0.01.
//!
//! # Pennation (`MuscleFixedWidthPennationModel`) and the minimum fibre length
//!
//! h = l_opt sin α_opt, α = asin(h/l_m) (α_max at or below the pennation model's minimum
//! h/sin α_max), l_t = l_mt - l_m cos α. The muscle's own minimum
//! (`Millard::extendFinalizeFromProperties`) is
//! l_min = max(SignificantReal, l̃_active,min l_opt, h/sin α_max): the fibre length state is used
//! as max(l_m, l_min) (`clampFiberLength`).
//!
//! # Curves (quintic Bézier `SmoothSegmentedFunction`s)
//!
//! Each curve is a chain of quintic Bézier "corners" (`calcQuinticBezierCornerControlPoints`:
//! between two points with given slopes, control points at the fraction c = 0.1 + 0.8 curviness
//! towards the tangents' intersection) and continues linearly outside [x0, x1] with the end
//! slopes. y(x) is evaluated by solving x(u) = x for u by Newton's method to
//! |x(u) - x| ≤ 100 ε (`SegmentedQuinticBezierToolkit::calcU`; OpenSim starts it from a spline of
//! u(x), this module from the linear interpolant of a 65-point table of x(u) per segment, so the
//! two u differ by at most that tolerance over dx/du),
//! then y = y(u), dy/dx = (dy/du)/(dx/du), exact derivatives of the curve as evaluated.
//!
//! - f_L, active force-length (`createFiberActiveForceLengthCurve`): five corners through
//!   l̃_min, the shallow-ascending transition, 1 and l̃_max, minimum value y_low. The damped
//!   model forces y_low = 0, the undamped one y_low ≥ 0.1 (`Millard::extendFinalizeFromProperties`).
//! - f_V, force-velocity (`createFiberForceVelocityCurve`): four corners through (-1, 0),
//!   (-0.9, ·), (0, 1), (0.9, ·), (1, F_ecc,max). The damped model sets the slopes at ±v_max to 0
//!   when they are positive; the undamped one raises them to half the slopes near v_max.
//!   f_V⁻¹ (`createFiberForceVelocityInverseCurve`) is the same control points with x and y swapped,
//!   with end slopes half the near ones.
//! - f_PE, fibre force-length (`createFiberForceLengthCurve`): two corners from 1 + ε_0 (zero
//!   force, zero slope) to 1 + ε_iso (force 1, slope k_iso); when the file leaves the optional
//!   stiffnesses and curviness empty, k_iso = 2/(ε_iso - ε_0), k_low = 0.2, curviness 0.75.
//! - f_T, tendon force-length (`createTendonForceLengthCurve`): two corners from (1, 0) to the
//!   toe end; when the optional properties are empty, k_iso = 1.375/ε_iso, F_toe = 2/3,
//!   curviness 0.5.
//!
//! # Fibre velocity (`Millard::calcFiberVelocityInfo`)
//!
//! With damping β ≥ 0.001 (the default 0.1; smaller values are set to 0): Newton's method on
//!
//! ```text
//! g(ṽ) = F0 (â f_L f_V(ṽ) + f_PE + β ṽ) cos α - F0 f_T = 0      (calcDampedNormFiberVelocity)
//! ```
//!
//! from ṽ₀ = clamp(-1, f_V⁻¹((f_T/max(cos α, 0.01) - f_PE)/(max(â, 0.01) max(f_L, 0.01))), 1),
//! at most 20 steps to |g| ≤ max(1e-10 F0, 100 SignificantReal). g is increasing
//! (g' ≥ F0 β cos α > 0), so it converges; if it does not, OpenSim throws, and
//! [`MillardMuscle::fiber_dynamics`] returns NaN velocity and forces. Without damping:
//! ṽ = f_V⁻¹((f_T/cos α - f_PE)/(â f_L)). Either way v_m = ṽ l_opt v_max, which does not depend
//! on the path's lengthening speed.
//!
//! **Clamp** (`Millard::isFiberStateClamped`): when the state l_m ≤ l_min and v_m ≤ 0, OpenSim
//! sets v_m = 0, f_V = 1 and every fibre force (active, elastic and damping) to 0; the tendon
//! force stays F0 f_T. That is a discontinuity of the right-hand side.
//!
//! # Forces (`Millard::calcMuscleDynamicsInfo`)
//!
//! F_tendon = F0 f_T (what acts on the bones), F_active = F0 (â f_L f_V),
//! F_passive = F0 f_PE + F0 β ṽ (`getPassiveFiberForce`: elastic plus damping).
//!
//! # Equilibrium (`Millard::computeFiberEquilibrium`, `estimateMuscleFiberState`)
//!
//! With the path at rest: ṽ = 0, f_V = 1, and the damped Newton iteration on
//! F0 (â f_L + f_PE) cos α - F0 f_T = 0 over l_m from l_t = 1.01 l_s, at most 200 steps, force
//! tolerance max(1e-8 F0, 10 SignificantReal) — the same iteration as Thelen's, repeated step for
//! step. It ends converged, at l_min (OpenSim warns), or fails.
//!
//! # Rigid tendon (`ignore_tendon_compliance = true`)
//!
//! No fibre-length state: the fibre length follows from the path length, its velocity from the
//! path's lengthening speed, and the tendon force is the fibre's along the tendon
//! ([`RigidTendonDynamics`], [`MillardMuscle::rigid_tendon_dynamics`]); `computeFiberEquilibrium`
//! has nothing to solve. The same file, `calcMuscleLengthInfo`, `calcFiberVelocityInfo` and
//! `calcMuscleDynamicsInfo` under `get_ignore_tendon_compliance()`, and in
//! `extendFinalizeFromProperties` the classic model's adjustments guarded by
//! `!get_ignore_tendon_compliance() && !use_fiber_damping` (a rigid tendon takes the damped
//! model's: f_L's minimum 0, f_V's end slopes at most 0, a_min may be 0).
//!
//! # Partial derivatives
//!
//! Exact: through the Bézier curves' derivatives and, for the damped velocity, the implicit
//! function theorem on g (∂ṽ/∂x = -(∂g/∂x)/(∂g/∂ṽ) at the root). At branch points (curve
//! segments, the linear extensions, the clamps of a and l_m, the fibre clamp) they are those of
//! the branch taken; a clamped variable's partial is 0.

// The parameter checks are written `!(x >= bound)` so that NaN fails them, as OpenSim's do.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::opensim_muscle::{
    clamp, common_checks, run_checks, sign, significant_real, Check, CommonProperties,
    FixedWidthPennation,
};
use serde::{Deserialize, Serialize};

pub use crate::muscle::thelen::FiberDynamics;

/// SimTK::Eps.
const EPS: f64 = f64::EPSILON;
/// SimTK::SqrtEps.
const SQRT_EPS: f64 = 1.490_116_119_384_765_6e-8;
/// `MIN_NONZERO_DAMPING_COEFFICIENT` of Millard2012EquilibriumMuscle.cpp.
const MIN_NONZERO_DAMPING: f64 = 0.001;
/// `UTOL` and `MAXITER` of SmoothSegmentedFunction.cpp.
const UTOL: f64 = f64::EPSILON * 1e2;
const UMAXITER: usize = 20;
/// Intervals of a curve segment's table of x(u), the start of the u(x) solve.
const U_TABLE: usize = 64;

/// `ActiveForceLengthCurve`'s properties (normalised fibre lengths).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActiveForceLengthCurveParameters {
    /// `min_norm_active_fiber_length` (default 0.47 - 0.0259).
    pub min_norm_active_fiber_length: f64,
    /// `transition_norm_fiber_length` (default 0.73).
    pub transition_norm_fiber_length: f64,
    /// `max_norm_active_fiber_length` (default 1.8123).
    pub max_norm_active_fiber_length: f64,
    /// `shallow_ascending_slope` (default 0.8616).
    pub shallow_ascending_slope: f64,
    /// `minimum_value` (default 0.1; the damped model uses 0, the undamped at least 0.1).
    pub minimum_value: f64,
}

impl Default for ActiveForceLengthCurveParameters {
    fn default() -> Self {
        Self {
            min_norm_active_fiber_length: 0.47 - 0.0259,
            transition_norm_fiber_length: 0.73,
            max_norm_active_fiber_length: 1.8123,
            shallow_ascending_slope: 0.8616,
            minimum_value: 0.1,
        }
    }
}

/// `ForceVelocityCurve`'s properties (normalised velocities, force multipliers).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ForceVelocityCurveParameters {
    /// `concentric_slope_at_vmax` (default 0).
    pub concentric_slope_at_vmax: f64,
    /// `concentric_slope_near_vmax` (default 0.25).
    pub concentric_slope_near_vmax: f64,
    /// `isometric_slope` (default 5).
    pub isometric_slope: f64,
    /// `eccentric_slope_at_vmax` (default 0).
    pub eccentric_slope_at_vmax: f64,
    /// `eccentric_slope_near_vmax` (default 0.15).
    pub eccentric_slope_near_vmax: f64,
    /// `max_eccentric_velocity_force_multiplier` (default 1.4).
    pub max_eccentric_velocity_force_multiplier: f64,
    /// `concentric_curviness` (default 0.6).
    pub concentric_curviness: f64,
    /// `eccentric_curviness` (default 0.9).
    pub eccentric_curviness: f64,
}

impl Default for ForceVelocityCurveParameters {
    fn default() -> Self {
        Self {
            concentric_slope_at_vmax: 0.0,
            concentric_slope_near_vmax: 0.25,
            isometric_slope: 5.0,
            eccentric_slope_at_vmax: 0.0,
            eccentric_slope_near_vmax: 0.15,
            max_eccentric_velocity_force_multiplier: 1.4,
            concentric_curviness: 0.6,
            eccentric_curviness: 0.9,
        }
    }
}

/// `FiberForceLengthCurve`'s properties; the three optional ones are all given or all `None`
/// (then OpenSim's fitted values are used).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FiberForceLengthCurveParameters {
    /// `strain_at_zero_force` (default 0).
    pub strain_at_zero_force: f64,
    /// `strain_at_one_norm_force` (default 0.7).
    pub strain_at_one_norm_force: f64,
    /// `stiffness_at_low_force` (optional; fitted 0.2).
    pub stiffness_at_low_force: Option<f64>,
    /// `stiffness_at_one_norm_force` (optional; fitted 2/(ε_iso - ε_0)).
    pub stiffness_at_one_norm_force: Option<f64>,
    /// `curviness` (optional; fitted 0.75).
    pub curviness: Option<f64>,
}

impl Default for FiberForceLengthCurveParameters {
    fn default() -> Self {
        Self {
            strain_at_zero_force: 0.0,
            strain_at_one_norm_force: 0.7,
            stiffness_at_low_force: None,
            stiffness_at_one_norm_force: None,
            curviness: None,
        }
    }
}

/// `TendonForceLengthCurve`'s properties; the three optional ones are all given or all `None`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TendonForceLengthCurveParameters {
    /// `strain_at_one_norm_force` (default 0.049).
    pub strain_at_one_norm_force: f64,
    /// `stiffness_at_one_norm_force` (optional; fitted 1.375/ε_iso).
    pub stiffness_at_one_norm_force: Option<f64>,
    /// `norm_force_at_toe_end` (optional; fitted 2/3).
    pub norm_force_at_toe_end: Option<f64>,
    /// `curviness` (optional; fitted 0.5).
    pub curviness: Option<f64>,
}

impl Default for TendonForceLengthCurveParameters {
    fn default() -> Self {
        Self {
            strain_at_one_norm_force: 0.049,
            stiffness_at_one_norm_force: None,
            norm_force_at_toe_end: None,
            curviness: None,
        }
    }
}

/// The properties of an OpenSim `Millard2012EquilibriumMuscle`, with OpenSim's names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MillardParameters {
    /// F0 [N] (`max_isometric_force`).
    pub max_isometric_force: f64,
    /// l_opt [m] (`optimal_fiber_length`).
    pub optimal_fiber_length: f64,
    /// l_s [m] (`tendon_slack_length`).
    pub tendon_slack_length: f64,
    /// α_opt [rad] (`pennation_angle_at_optimal`).
    pub pennation_angle_at_optimal: f64,
    /// v_max [l_opt/s] (`max_contraction_velocity`; default 10).
    pub max_contraction_velocity: f64,
    /// τ_act [s] (`activation_time_constant`; default 0.01).
    pub activation_time_constant: f64,
    /// τ_deact [s] (`deactivation_time_constant`; default 0.04).
    pub deactivation_time_constant: f64,
    /// a_min (`minimum_activation`; default 0.01).
    pub minimum_activation: f64,
    /// α_max [rad] (`maximum_pennation_angle`; default acos(0.1)).
    pub maximum_pennation_angle: f64,
    /// β (`fiber_damping`; default 0.1; below 0.001 the undamped model).
    pub fiber_damping: f64,
    /// `ignore_tendon_compliance` (default false): with `true` the rigid tendon
    /// ([`MillardMuscle::rigid_tendon_dynamics`]), without a fibre-length state.
    pub ignore_tendon_compliance: bool,
    /// `ActiveForceLengthCurve`.
    pub active_force_length: ActiveForceLengthCurveParameters,
    /// `ForceVelocityCurve`.
    pub force_velocity: ForceVelocityCurveParameters,
    /// `FiberForceLengthCurve`.
    pub fiber_force_length: FiberForceLengthCurveParameters,
    /// `TendonForceLengthCurve`.
    pub tendon_force_length: TendonForceLengthCurveParameters,
}

impl MillardParameters {
    /// OpenSim 4.6's defaults for every property not given
    /// (`Millard2012EquilibriumMuscle::constructProperties`, `Muscle::constructProperties`, the
    /// curves' `constructProperties`).
    pub fn with_defaults(
        max_isometric_force: f64,
        optimal_fiber_length: f64,
        tendon_slack_length: f64,
        pennation_angle_at_optimal: f64,
    ) -> Self {
        Self {
            max_isometric_force,
            optimal_fiber_length,
            tendon_slack_length,
            pennation_angle_at_optimal,
            max_contraction_velocity: 10.0,
            activation_time_constant: 0.010,
            deactivation_time_constant: 0.040,
            minimum_activation: 0.01,
            maximum_pennation_angle: 0.1f64.acos(),
            fiber_damping: 0.1,
            ignore_tendon_compliance: false,
            active_force_length: ActiveForceLengthCurveParameters::default(),
            force_velocity: ForceVelocityCurveParameters::default(),
            fiber_force_length: FiberForceLengthCurveParameters::default(),
            tendon_force_length: TendonForceLengthCurveParameters::default(),
        }
    }
}

/// The control points of one quintic Bézier corner
/// (`SegmentedQuinticBezierToolkit::calcQuinticBezierCornerControlPoints`).
fn corner(
    x0: f64,
    y0: f64,
    dydx0: f64,
    x1: f64,
    y1: f64,
    dydx1: f64,
    curviness: f64,
) -> Result<([f64; 6], [f64; 6]), String> {
    let root_eps = EPS.sqrt();
    let xc = if (dydx0 - dydx1).abs() > root_eps {
        (y1 - y0 - x1 * dydx1 + x0 * dydx0) / (dydx0 - dydx1)
    } else {
        (x1 + x0) / 2.0
    };
    let yc = (xc - x1) * dydx1 + y1;
    let (xcx0, ycy0, xcx1, ycy1) = (xc - x0, yc - y0, xc - x1, yc - y1);
    let (x0x1, y0y1) = (x1 - x0, y1 - y0);
    let a = xcx0 * xcx0 + ycy0 * ycy0;
    let b = xcx1 * xcx1 + ycy1 * ycy1;
    let c = x0x1 * x0x1 + y0y1 * y0y1;
    if !(c > a && c > b) {
        return Err(format!(
            "the corner from ({x0}, {y0}) slope {dydx0} to ({x1}, {y1}) slope {dydx1} is not \
             C shaped"
        ));
    }
    let x0_mid = x0 + curviness * xcx0;
    let y0_mid = y0 + curviness * ycy0;
    let x1_mid = x1 + curviness * xcx1;
    let y1_mid = y1 + curviness * ycy1;
    Ok((
        [x0, x0_mid, x0_mid, x1_mid, x1_mid, x1],
        [y0, y0_mid, y0_mid, y1_mid, y1_mid, y1],
    ))
}

/// `SmoothSegmentedFunctionFactory::scaleCurviness`.
fn scale_curviness(curviness: f64) -> f64 {
    0.1 + 0.8 * curviness
}

/// `SegmentedQuinticBezierToolkit::calcQuinticBezierCurveDerivU`, orders 0 and 1, in OpenSim's
/// operations.
/// The coefficients c_k of Σ p_i B_i,5(u) = Σ c_k u^k:
/// c_k = C(5, k) Σ_{i ≤ k} (-1)^(k-i) C(k, i) p_i.
fn power_coefficients(p: &[f64; 6]) -> [f64; 6] {
    const BINOMIAL: [[f64; 6]; 6] = [
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [1.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        [1.0, 2.0, 1.0, 0.0, 0.0, 0.0],
        [1.0, 3.0, 3.0, 1.0, 0.0, 0.0],
        [1.0, 4.0, 6.0, 4.0, 1.0, 0.0],
        [1.0, 5.0, 10.0, 10.0, 5.0, 1.0],
    ];
    std::array::from_fn(|k| {
        let sum: f64 = (0..=k)
            .map(|i| {
                let sign = if (k - i) % 2 == 0 { 1.0 } else { -1.0 };
                sign * BINOMIAL[k][i] * p[i]
            })
            .sum();
        BINOMIAL[5][k] * sum
    })
}

/// (x(u), dx/du) from power-basis coefficients by Horner's rule.
fn horner(u: f64, c: &[f64; 6]) -> (f64, f64) {
    let (mut value, mut slope) = (c[5], 0.0);
    for &ck in c[..5].iter().rev() {
        slope = slope * u + value;
        value = value * u + ck;
    }
    (value, slope)
}

fn bezier(u: f64, p: &[f64; 6], order: usize) -> f64 {
    let [p0, p1, p2, p3, p4, p5] = *p;
    if order == 0 {
        let u5 = 1.0;
        let u4 = u;
        let u3 = u4 * u;
        let u2 = u3 * u;
        let u1 = u2 * u;
        let u0 = u1 * u;
        let t2 = u1 * 0.5e1;
        let t3 = u2 * 0.10e2;
        let t4 = u3 * 0.10e2;
        let t5 = u4 * 0.5e1;
        let t9 = u0 * 0.5e1;
        let t10 = u1 * 0.20e2;
        let t11 = u2 * 0.30e2;
        let t15 = u0 * 0.10e2;
        p0 * (-u0 + t2 - t3 + t4 - t5 + u5 * 0.1e1)
            + p1 * (t9 - t10 + t11 + u3 * (-0.20e2) + t5)
            + p2 * (-t15 + u1 * 0.30e2 - t11 + t4)
            + p3 * (t15 - t10 + t3)
            + p4 * (-t9 + t2)
            + p5 * u0 * 0.1e1
    } else {
        let t1 = u * u;
        let t2 = t1 * t1;
        let t4 = t1 * u;
        let t5 = t4 * 0.20e2;
        let t6 = t1 * 0.30e2;
        let t7 = u * 0.20e2;
        let t10 = t2 * 0.25e2;
        let t11 = t4 * 0.80e2;
        let t12 = t1 * 0.90e2;
        let t16 = t2 * 0.50e2;
        p0 * (t2 * (-0.5e1) + t5 - t6 + t7 - 0.5e1)
            + p1 * (t10 - t11 + t12 + u * (-0.40e2) + 0.5e1)
            + p2 * (-t16 + t4 * 0.120e3 - t12 + t7)
            + p3 * (t16 - t11 + t6)
            + p4 * (-t10 + t5)
            + p5 * t2 * 0.5e1
    }
}

/// A `SmoothSegmentedFunction`: Bézier sections in x and y, linear beyond [x0, x1].
#[derive(Debug, Clone, PartialEq)]
struct Curve {
    x: Vec<[f64; 6]>,
    y: Vec<[f64; 6]>,
    /// Per segment, x(u) at u = k / U_TABLE: where Newton's method on u starts.
    u_tables: Vec<[f64; U_TABLE + 1]>,
    /// Per segment, x(u)'s coefficients in powers of u, for Newton's iterations.
    x_powers: Vec<[f64; 6]>,
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    dydx0: f64,
    dydx1: f64,
}

impl Curve {
    /// y(x) and dy/dx (`SmoothSegmentedFunction::calcValueAndDerivative`).
    fn eval(&self, x: f64) -> (f64, f64) {
        if x < self.x0 {
            return (self.y0 + self.dydx0 * (x - self.x0), self.dydx0);
        }
        if x > self.x1 {
            return (self.y1 + self.dydx1 * (x - self.x1), self.dydx1);
        }
        if x.is_nan() {
            return (f64::NAN, f64::NAN);
        }
        // calcIndex
        let n = self.x.len();
        let idx = self
            .x
            .iter()
            .position(|p| x >= p[0] && x < p[5])
            .unwrap_or(n - 1);
        let (px, py) = (&self.x[idx], &self.y[idx]);
        let u = Self::solve_u(x, &self.x_powers[idx], &self.u_tables[idx]);
        let dxdu = bezier(u, px, 1);
        let dydu = bezier(u, py, 1);
        (bezier(u, py, 0), dydu / dxdu)
    }

    /// `SegmentedQuinticBezierToolkit::calcU`: x(u) = x by Newton's method to |x(u) - x| ≤ UTOL,
    /// u clamped to [0, 1]; started from the linear interpolant of u(x) in the segment's table of
    /// x(k / U_TABLE) (OpenSim starts from a spline of u(x)).
    /// Its iterations evaluate x(u) and dx/du together from the power-basis coefficients
    /// (Horner), which agree with the Bernstein form to round-off.
    fn solve_u(x: f64, powers: &[f64; 6], table: &[f64; U_TABLE + 1]) -> f64 {
        let (mut lo, mut hi) = (0, U_TABLE);
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if table[mid] < x {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let (x_lo, x_hi) = (table[lo], table[hi]);
        let t = if x_hi > x_lo {
            ((x - x_lo) / (x_hi - x_lo)).clamp(0.0, 1.0)
        } else {
            0.5
        };
        let mut u: f64 = (lo as f64 + t) / U_TABLE as f64;
        let (value, mut df) = horner(u, powers);
        let mut f = value - x;
        let mut iter = 0;
        while f.abs() > UTOL && iter < UMAXITER {
            if df.abs() > 0.0 {
                u = clamp(0.0, u - f / df, 1.0);
                let (value, slope) = horner(u, powers);
                (f, df) = (value - x, slope);
            } else {
                break;
            }
            iter += 1;
        }
        u
    }

    fn from_corners(corners: Vec<([f64; 6], [f64; 6])>, ends: [f64; 6], swap: bool) -> Self {
        let (mut x, mut y): (Vec<_>, Vec<_>) = corners.into_iter().unzip();
        if swap {
            std::mem::swap(&mut x, &mut y);
        }
        let [x0, x1, y0, y1, dydx0, dydx1] = ends;
        let u_tables = x
            .iter()
            .map(|px| std::array::from_fn(|k| bezier(k as f64 / U_TABLE as f64, px, 0)))
            .collect();
        let x_powers = x.iter().map(power_coefficients).collect();
        Self {
            x,
            y,
            u_tables,
            x_powers,
            x0,
            x1,
            y0,
            y1,
            dydx0,
            dydx1,
        }
    }

    /// `createFiberActiveForceLengthCurve(x0, x1, 1, x3, ylow, dydx, curviness 1)`.
    fn active_force_length(
        x0: f64,
        x1: f64,
        x2: f64,
        x3: f64,
        ylow: f64,
        dydx: f64,
        curviness: f64,
    ) -> Result<Self, String> {
        let root_eps = EPS.sqrt();
        if !(x0 >= 0.0 && x1 > x0 + root_eps && x2 > x1 + root_eps && x3 > x2 + root_eps) {
            return Err("ActiveForceLengthCurve: the lengths must increase".into());
        }
        if !(ylow >= 0.0) {
            return Err("ActiveForceLengthCurve: minimum_value must be ≥ 0".into());
        }
        let upper = (1.0 - ylow) / (x2 - x1);
        if !(dydx >= 0.0 && dydx < upper) {
            return Err(format!(
                "ActiveForceLengthCurve: shallow_ascending_slope must be in [0, {upper})"
            ));
        }
        let c = scale_curviness(curviness);
        let x_delta = 0.05 * x2;
        let xs = x2 - x_delta;
        let y0 = 0.0;
        let dydx0 = 0.0;
        let y1 = 1.0 - dydx * (xs - x1);
        let dydx01 = 1.25 * (y1 - y0) / (x1 - x0);
        let x01 = x0 + 0.5 * (x1 - x0);
        let y01 = y0 + 0.5 * (y1 - y0);
        let x1s = x1 + 0.5 * (xs - x1);
        let y1s = y1 + 0.5 * (1.0 - y1);
        let dydx1s = dydx;
        let y2 = 1.0;
        let dydx2 = 0.0;
        let y3 = 0.0;
        let dydx3 = 0.0;
        let x23 = (x2 + x_delta) + 0.5 * (x3 - (x2 + x_delta));
        let y23 = y2 + 0.5 * (y3 - y2);
        let dydx23 = (y3 - y2) / ((x3 - x_delta) - (x2 + x_delta));
        let corners = vec![
            corner(x0, ylow, dydx0, x01, y01, dydx01, c)?,
            corner(x01, y01, dydx01, x1s, y1s, dydx1s, c)?,
            corner(x1s, y1s, dydx1s, x2, y2, dydx2, c)?,
            corner(x2, y2, dydx2, x23, y23, dydx23, c)?,
            corner(x23, y23, dydx23, x3, ylow, dydx3, c)?,
        ];
        Ok(Self::from_corners(
            corners,
            [x0, x3, ylow, ylow, 0.0, 0.0],
            false,
        ))
    }

    /// `createFiberForceVelocityCurve` (inverse = false) and
    /// `createFiberForceVelocityInverseCurve` (inverse = true).
    #[allow(clippy::too_many_arguments)]
    fn force_velocity(
        fmax_e: f64,
        dydx_c: f64,
        dydx_near_c: f64,
        dydx_iso: f64,
        dydx_e: f64,
        dydx_near_e: f64,
        conc_curviness: f64,
        ecc_curviness: f64,
        inverse: bool,
    ) -> Result<Self, String> {
        let low = if inverse { significant_real() } else { 0.0 };
        let ok = fmax_e > 1.0
            && (if inverse {
                dydx_c > low && dydx_c < 1.0
            } else {
                (0.0..1.0).contains(&dydx_c)
            })
            && dydx_near_c > dydx_c
            && (if inverse {
                dydx_near_c < 1.0
            } else {
                dydx_near_c <= 1.0
            })
            && dydx_iso > 1.0
            && (if inverse { dydx_e > low } else { dydx_e >= 0.0 })
            && dydx_e < fmax_e - 1.0
            && dydx_near_e >= dydx_e
            && dydx_near_e < fmax_e - 1.0
            && (0.0..=1.0).contains(&conc_curviness)
            && (0.0..=1.0).contains(&ecc_curviness);
        if !ok {
            return Err(format!(
                "ForceVelocityCurve{}: invalid shape (F_ecc,max {fmax_e}, slopes {dydx_c}, \
                 {dydx_near_c}, {dydx_iso}, {dydx_e}, {dydx_near_e}, curviness \
                 {conc_curviness}, {ecc_curviness})",
                if inverse { " (inverse)" } else { "" }
            ));
        }
        let cc = scale_curviness(conc_curviness);
        let ce = scale_curviness(ecc_curviness);
        let xc = -1.0;
        let yc = 0.0;
        let x_near_c = -0.9;
        let y_near_c = yc + 0.5 * dydx_near_c * (x_near_c - xc) + 0.5 * dydx_c * (x_near_c - xc);
        let x_iso = 0.0;
        let y_iso = 1.0;
        let xe = 1.0;
        let ye = fmax_e;
        let x_near_e = 0.9;
        let y_near_e = ye + 0.5 * dydx_near_e * (x_near_e - xe) + 0.5 * dydx_e * (x_near_e - xe);
        let corners = vec![
            corner(xc, yc, dydx_c, x_near_c, y_near_c, dydx_near_c, cc)?,
            corner(x_near_c, y_near_c, dydx_near_c, x_iso, y_iso, dydx_iso, cc)?,
            corner(x_iso, y_iso, dydx_iso, x_near_e, y_near_e, dydx_near_e, ce)?,
            corner(x_near_e, y_near_e, dydx_near_e, xe, ye, dydx_e, ce)?,
        ];
        Ok(if inverse {
            Self::from_corners(corners, [yc, ye, xc, xe, 1.0 / dydx_c, 1.0 / dydx_e], true)
        } else {
            Self::from_corners(corners, [xc, xe, yc, ye, dydx_c, dydx_e], false)
        })
    }

    /// `createFiberForceLengthCurve`.
    fn fiber_force_length(
        e_zero: f64,
        e_iso: f64,
        k_low: f64,
        k_iso: f64,
        curviness: f64,
    ) -> Result<Self, String> {
        if !(e_iso > e_zero
            && k_iso > 1.0 / (e_iso - e_zero)
            && k_low > 0.0
            && k_low < 1.0 / (e_iso - e_zero)
            && (0.0..=1.0).contains(&curviness))
        {
            return Err(format!(
                "FiberForceLengthCurve: invalid shape (strains {e_zero}, {e_iso}, stiffnesses \
                 {k_low}, {k_iso}, curviness {curviness})"
            ));
        }
        let c = scale_curviness(curviness);
        let x_zero = 1.0 + e_zero;
        let y_zero = 0.0;
        let x_iso = 1.0 + e_iso;
        let y_iso = 1.0;
        let delta_x = (0.1 * (1.0 / k_iso)).min(0.1 * (x_iso - x_zero));
        let x_low = x_zero + delta_x;
        let x_foot = x_zero + 0.5 * (x_low - x_zero);
        let y_foot = 0.0;
        let y_low = y_foot + k_low * (x_low - x_foot);
        let corners = vec![
            corner(x_zero, y_zero, 0.0, x_low, y_low, k_low, c)?,
            corner(x_low, y_low, k_low, x_iso, y_iso, k_iso, c)?,
        ];
        Ok(Self::from_corners(
            corners,
            [x_zero, x_iso, y_zero, y_iso, 0.0, k_iso],
            false,
        ))
    }

    /// `createTendonForceLengthCurve`.
    fn tendon_force_length(
        e_iso: f64,
        k_iso: f64,
        f_toe: f64,
        curviness: f64,
    ) -> Result<Self, String> {
        if !(e_iso > 0.0
            && f_toe > 0.0
            && f_toe < 1.0
            && k_iso > 1.0 / e_iso
            && (0.0..=1.0).contains(&curviness))
        {
            return Err(format!(
                "TendonForceLengthCurve: invalid shape (strain {e_iso}, stiffness {k_iso}, toe \
                 force {f_toe}, curviness {curviness})"
            ));
        }
        let c = scale_curviness(curviness);
        let x0 = 1.0;
        let y0 = 0.0;
        let dydx0 = 0.0;
        let x_iso = 1.0 + e_iso;
        let y_iso = 1.0;
        let dydx_iso = k_iso;
        let y_toe = f_toe;
        let x_toe = (y_toe - 1.0) / k_iso + x_iso;
        let x_foot = 1.0 + (x_toe - 1.0) / 10.0;
        let y_foot = 0.0;
        let y_toe_mid = y_toe * 0.5;
        let x_toe_mid = (y_toe_mid - y_iso) / k_iso + x_iso;
        let dydx_toe_mid = (y_toe_mid - y_foot) / (x_toe_mid - x_foot);
        let x_toe_ctrl = x_foot + 0.5 * (x_toe_mid - x_foot);
        let y_toe_ctrl = y_foot + dydx_toe_mid * (x_toe_ctrl - x_foot);
        let corners = vec![
            corner(x0, y0, dydx0, x_toe_ctrl, y_toe_ctrl, dydx_toe_mid, c)?,
            corner(
                x_toe_ctrl,
                y_toe_ctrl,
                dydx_toe_mid,
                x_toe,
                y_toe,
                dydx_iso,
                c,
            )?,
        ];
        Ok(Self::from_corners(
            corners,
            [x0, x_toe, y0, y_toe, dydx0, dydx_iso],
            false,
        ))
    }
}

/// A rigid-tendon Millard muscle at one (a, l_mt, dl_mt/dt)
/// ([`MillardMuscle::rigid_tendon_dynamics`]).
///
/// OpenSim 4.6's formulation with `ignore_tendon_compliance` (`Millard::calcMuscleLengthInfo`,
/// `calcFiberVelocityInfo`, `calcMuscleDynamicsInfo`; `MuscleFixedWidthPennationModel::
/// calcFiberLength` and `calcFiberVelocity`): no fibre-length state; the fibre spans the path
/// less the slack tendon, l_m = max(√(h² + (l_mt - l_s)²), l_min) (the pennation model's
/// minimum where l_mt - l_s is shorter than its projection); its velocity is the path's
/// lengthening speed along it, v_m = l̇_mt cos α, or 0 while the tendon buckles
/// (l_t = l_mt - l_m cos α < l_s - SignificantReal); f_V = f_V(ṽ) (1 while buckling) with the
/// damped model's curve (OpenSim adjusts the curves for the classic model only with an elastic
/// tendon), F_m = F0 (â f_L f_V + f_PE + β ṽ), set to 0 where negative (the damping force
/// saturates so that the fibre only pulls), and F_tendon = F_m cos α. At the fibre clamp
/// (l_m ≤ l_min shortening, or below) the velocity and every force are 0.
///
/// The tendon force depends on the activation directly and on the lengthening speed, so this
/// carries those partials beside [`FiberDynamics`]' (whose fibre-length partials are 0 and whose
/// ∂/∂l_mt are the total derivatives at fixed speed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidTendonDynamics {
    /// l_m [m] (`getFiberLength`).
    pub fiber_length: f64,
    pub dynamics: FiberDynamics,
    /// ∂F_tendon/∂a [N].
    pub d_force_d_activation: f64,
    /// ∂F_tendon/∂l̇_mt [N s/m].
    pub d_force_d_lengthening_speed: f64,
    /// ∂v_m/∂l̇_mt.
    pub d_velocity_d_lengthening_speed: f64,
}

/// An OpenSim `Millard2012EquilibriumMuscle` (elastic or rigid tendon) with its curves built
/// once.
#[derive(Debug, Clone, PartialEq)]
pub struct MillardMuscle {
    parameters: MillardParameters,
    /// β ≥ 0.001: the damped model (else β = 0 and the inverse force-velocity curve).
    damped: bool,
    /// `ignore_tendon_compliance`: the rigid tendon, no fibre-length state.
    rigid: bool,
    /// β in use (0 for the undamped model).
    damping: f64,
    /// a_min in use.
    minimum_activation: f64,
    /// α_opt > SimTK::Eps.
    pennated: bool,
    /// h = l_opt sin α_opt.
    height: f64,
    /// sin α_max.
    max_sin_pennation: f64,
    /// The pennation model's minimum fibre length and its projection on the tendon.
    pennation_min_fiber_length: f64,
    pennation_min_along_tendon: f64,
    /// The muscle's l_min.
    min_fiber_length: f64,
    active_force_length: Curve,
    force_velocity: Curve,
    force_velocity_inverse: Curve,
    fiber_force_length: Curve,
    tendon_force_length: Curve,
}

impl MillardMuscle {
    /// Checks the parameters as OpenSim's `extendFinalizeFromProperties` (of the muscle, its
    /// curves, pennation and activation models) does, applies the same adjustments for the
    /// damped or undamped model (a rigid tendon always takes the damped model's adjustments,
    /// as OpenSim does), and builds the curves.
    pub fn new(parameters: MillardParameters) -> Result<Self, String> {
        let p = &parameters;
        let significant = significant_real();
        let half_pi = std::f64::consts::FRAC_PI_2;
        let specific: [Check; 2] = [
            (
                "maximum_pennation_angle",
                p.maximum_pennation_angle,
                p.maximum_pennation_angle >= 0.0 && p.maximum_pennation_angle <= half_pi,
                "in [0, π/2] rad",
            ),
            (
                "fiber_damping",
                p.fiber_damping,
                p.fiber_damping >= 0.0,
                "≥ 0",
            ),
        ];
        let common = common_checks(&CommonProperties {
            max_isometric_force: p.max_isometric_force,
            optimal_fiber_length: p.optimal_fiber_length,
            tendon_slack_length: p.tendon_slack_length,
            pennation_angle_at_optimal: p.pennation_angle_at_optimal,
            max_contraction_velocity: p.max_contraction_velocity,
            activation_time_constant: p.activation_time_constant,
            deactivation_time_constant: p.deactivation_time_constant,
        });
        run_checks("Millard", common.into_iter().chain(specific))?;
        let damped = p.fiber_damping >= MIN_NONZERO_DAMPING;
        let damping = if damped { p.fiber_damping } else { 0.0 };
        let fv = &p.force_velocity;
        let fal = &p.active_force_length;
        let mut con_at_vmax = fv.concentric_slope_at_vmax;
        let mut ecc_at_vmax = fv.eccentric_slope_at_vmax;
        if !(fv.concentric_slope_near_vmax >= SQRT_EPS) {
            return Err("ForceVelocityCurve: concentric_slope_near_vmax must be ≥ 1.49e-8".into());
        }
        if !(fv.eccentric_slope_near_vmax >= SQRT_EPS) {
            return Err("ForceVelocityCurve: eccentric_slope_near_vmax must be ≥ 1.49e-8".into());
        }
        let rigid = p.ignore_tendon_compliance;
        // OpenSim applies the classic model's adjustments only with an elastic tendon; a rigid
        // tendon takes the damped model's (whatever its damping).
        let (minimum_activation, fal_min) = if !damped && !rigid {
            if !(p.minimum_activation >= 0.01) {
                return Err(format!(
                    "Millard muscle parameter minimum_activation = {} is invalid: the undamped \
                     model with an elastic tendon needs ≥ 0.01",
                    p.minimum_activation
                ));
            }
            if con_at_vmax < fv.concentric_slope_near_vmax * 0.5 {
                con_at_vmax = fv.concentric_slope_near_vmax * 0.5;
            }
            if ecc_at_vmax < fv.eccentric_slope_near_vmax * 0.5 {
                ecc_at_vmax = fv.eccentric_slope_near_vmax * 0.5;
            }
            (p.minimum_activation, fal.minimum_value.max(0.1))
        } else {
            if con_at_vmax > 0.0 {
                con_at_vmax = 0.0;
            }
            if ecc_at_vmax > 0.0 {
                ecc_at_vmax = 0.0;
            }
            let m = if p.minimum_activation > 0.0 {
                clamp(0.0, p.minimum_activation, 1.0)
            } else {
                p.minimum_activation
            };
            (m, 0.0)
        };
        if !(minimum_activation >= 0.0 && minimum_activation <= 1.0 - significant) {
            return Err(format!(
                "Millard muscle parameter minimum_activation = {minimum_activation} is invalid: \
                 it must be in [0, 1)"
            ));
        }
        let force_velocity = Curve::force_velocity(
            fv.max_eccentric_velocity_force_multiplier,
            con_at_vmax,
            fv.concentric_slope_near_vmax,
            fv.isometric_slope,
            ecc_at_vmax,
            fv.eccentric_slope_near_vmax,
            fv.concentric_curviness,
            fv.eccentric_curviness,
            false,
        )?;
        let force_velocity_inverse = Curve::force_velocity(
            fv.max_eccentric_velocity_force_multiplier,
            fv.concentric_slope_near_vmax * 0.5,
            fv.concentric_slope_near_vmax,
            fv.isometric_slope,
            fv.eccentric_slope_near_vmax * 0.5,
            fv.eccentric_slope_near_vmax,
            fv.concentric_curviness,
            fv.eccentric_curviness,
            true,
        )?;
        let active_force_length = Curve::active_force_length(
            fal.min_norm_active_fiber_length,
            fal.transition_norm_fiber_length,
            1.0,
            fal.max_norm_active_fiber_length,
            fal_min,
            fal.shallow_ascending_slope,
            1.0,
        )?;
        let fpe = &p.fiber_force_length;
        let (k_low, k_iso, fpe_curviness) = match (
            fpe.stiffness_at_low_force,
            fpe.stiffness_at_one_norm_force,
            fpe.curviness,
        ) {
            (Some(l), Some(k), Some(c)) => (l, k, c),
            (None, None, None) => (
                0.2,
                2.0 / (fpe.strain_at_one_norm_force - fpe.strain_at_zero_force),
                0.75,
            ),
            _ => {
                return Err("FiberForceLengthCurve: stiffness_at_low_force, \
                            stiffness_at_one_norm_force and curviness must all be set or all \
                            be empty"
                    .into())
            }
        };
        let fiber_force_length = Curve::fiber_force_length(
            fpe.strain_at_zero_force,
            fpe.strain_at_one_norm_force,
            k_low,
            k_iso,
            fpe_curviness,
        )?;
        let fse = &p.tendon_force_length;
        let (kt, f_toe, fse_curviness) = match (
            fse.stiffness_at_one_norm_force,
            fse.norm_force_at_toe_end,
            fse.curviness,
        ) {
            (Some(k), Some(f), Some(c)) => (k, f, c),
            (None, None, None) => (1.375 / fse.strain_at_one_norm_force, 2.0 / 3.0, 0.5),
            _ => {
                return Err("TendonForceLengthCurve: stiffness_at_one_norm_force, \
                            norm_force_at_toe_end and curviness must all be set or all be empty"
                    .into())
            }
        };
        let tendon_force_length =
            Curve::tendon_force_length(fse.strain_at_one_norm_force, kt, f_toe, fse_curviness)?;

        // MuscleFixedWidthPennationModel::extendFinalizeFromProperties.
        let height = p.optimal_fiber_length * p.pennation_angle_at_optimal.sin();
        let max_sin_pennation = p.maximum_pennation_angle.sin();
        let pennation_min_fiber_length = if p.maximum_pennation_angle > significant {
            height / max_sin_pennation
        } else {
            p.optimal_fiber_length * 0.01
        };
        let pennation_min_along_tendon =
            pennation_min_fiber_length * p.maximum_pennation_angle.cos();
        let min_active = fal.min_norm_active_fiber_length * p.optimal_fiber_length;
        let min_fiber_length = significant.max(min_active.max(pennation_min_fiber_length));
        Ok(Self {
            damped,
            rigid,
            damping,
            minimum_activation,
            pennated: p.pennation_angle_at_optimal > EPS,
            height,
            max_sin_pennation,
            pennation_min_fiber_length,
            pennation_min_along_tendon,
            min_fiber_length,
            active_force_length,
            force_velocity,
            force_velocity_inverse,
            fiber_force_length,
            tendon_force_length,
            parameters,
        })
    }

    /// The parameters the muscle was built from (as given, before OpenSim's adjustments).
    pub fn parameters(&self) -> &MillardParameters {
        &self.parameters
    }

    /// Whether the tendon is rigid (`ignore_tendon_compliance`).
    pub fn is_rigid_tendon(&self) -> bool {
        self.rigid
    }

    /// Whether the damped model is used (`fiber_damping` ≥ 0.001).
    pub fn is_damped(&self) -> bool {
        self.damped
    }

    /// a_min as OpenSim uses it.
    pub fn minimum_activation(&self) -> f64 {
        self.minimum_activation
    }

    /// l_min [m] (`Millard2012EquilibriumMuscle::getMinimumFiberLength`):
    /// max(SignificantReal, l̃_active,min l_opt, h / sin α_max).
    pub fn minimum_fiber_length(&self) -> f64 {
        self.min_fiber_length
    }

    /// The active force-length multiplier f_L(l̃) and its derivative.
    pub fn active_force_length(&self, normalised_length: f64) -> (f64, f64) {
        self.active_force_length.eval(normalised_length)
    }

    /// The force-velocity multiplier f_V(ṽ) and its derivative (with the model's end slopes).
    pub fn force_velocity(&self, normalised_velocity: f64) -> (f64, f64) {
        self.force_velocity.eval(normalised_velocity)
    }

    /// The inverse force-velocity curve f_V⁻¹ and its derivative.
    pub fn force_velocity_inverse(&self, multiplier: f64) -> (f64, f64) {
        self.force_velocity_inverse.eval(multiplier)
    }

    /// The passive fibre force-length multiplier f_PE(l̃) and its derivative.
    pub fn fiber_force_length(&self, normalised_length: f64) -> (f64, f64) {
        self.fiber_force_length.eval(normalised_length)
    }

    /// The tendon force-length multiplier f_T(l̃_t) and its derivative.
    pub fn tendon_force_length(&self, normalised_length: f64) -> (f64, f64) {
        self.tendon_force_length.eval(normalised_length)
    }

    /// da/dt at excitation u and activation a and ∂(da/dt)/∂a
    /// (`MuscleFirstOrderActivationDynamicModel::calcDerivative`); a is clamped to [a_min, 1]
    /// (partial 0 outside), u is not. At u = â OpenSim takes the deactivation branch.
    pub fn activation_rate(&self, excitation: f64, activation: f64) -> (f64, f64) {
        let amin = self.minimum_activation;
        let a = clamp(amin, activation, 1.0);
        let da = if activation < amin || activation > 1.0 {
            0.0
        } else {
            1.0
        };
        let p = &self.parameters;
        let factor = 0.5 + 1.5 * a;
        if excitation > a {
            let tau = p.activation_time_constant * factor;
            let rate = (excitation - a) / tau;
            (rate, (-1.0 / tau - rate * 1.5 / factor) * da)
        } else {
            let tau = p.deactivation_time_constant / factor;
            let rate = (excitation - a) / tau;
            (
                rate,
                (-factor + 1.5 * (excitation - a)) / p.deactivation_time_constant * da,
            )
        }
    }

    /// `MuscleFixedWidthPennationModel::calcPennationAngle` with dα/dl (0 where constant).
    fn pennation(&self, fiber_length: f64) -> (f64, f64) {
        FixedWidthPennation {
            pennated: self.pennated,
            height: self.height,
            max_sin_pennation: self.max_sin_pennation,
            max_pennation_angle: self.parameters.maximum_pennation_angle,
            min_fiber_length: self.pennation_min_fiber_length,
        }
        .angle(fiber_length)
    }

    /// `MuscleFixedWidthPennationModel::calc_DPennationAngle_DfiberLength` (used unguarded by
    /// the equilibrium's partials).
    fn d_pennation(&self, fiber_length: f64) -> f64 {
        let h_over_l = self.height / fiber_length;
        (-h_over_l / fiber_length) / (1.0 - h_over_l * h_over_l).sqrt()
    }

    /// Everything at (a, l_m, l_mt) as OpenSim's `calcMuscleLengthInfo`, `calcFiberVelocityInfo`
    /// and `calcMuscleDynamicsInfo` compute it, with exact partial derivatives. When the damped
    /// velocity's Newton iteration fails (OpenSim throws), the velocity, the fibre forces and the
    /// velocity partials are NaN.
    ///
    /// With a rigid tendon the fibre length is ignored: this is
    /// [`MillardMuscle::rigid_tendon_dynamics`] with the path at rest (lengthening speed 0).
    pub fn fiber_dynamics(
        &self,
        activation: f64,
        fiber_length: f64,
        muscle_tendon_length: f64,
    ) -> FiberDynamics {
        if self.rigid {
            return self
                .rigid_tendon_dynamics(activation, muscle_tendon_length, 0.0)
                .dynamics;
        }
        let p = &self.parameters;
        let (lopt, ls, f0, vmax) = (
            p.optimal_fiber_length,
            p.tendon_slack_length,
            p.max_isometric_force,
            p.max_contraction_velocity,
        );
        let amin = self.minimum_activation;
        let a = clamp(amin, activation, 1.0);
        let da = if activation < amin || activation > 1.0 {
            0.0
        } else {
            1.0
        };
        let lce = fiber_length.max(self.min_fiber_length);
        let dlce = if fiber_length > self.min_fiber_length {
            1.0
        } else {
            0.0
        };
        // calcMuscleLengthInfo
        let lce_n = lce / lopt;
        let (phi, dphi) = self.pennation(lce);
        let (cos_phi, sin_phi) = (phi.cos(), phi.sin());
        let tl = muscle_tendon_length - lce * cos_phi;
        let tl_n = tl / ls;
        let (fpe, dfpe) = self.fiber_force_length.eval(lce_n);
        let (fal, dfal) = self.active_force_length.eval(lce_n);
        // calcFiberVelocityInfo
        let (fse, dfse) = self.tendon_force_length.eval(tl_n);
        let beta = self.damping;

        // ∂l_t/∂l_m and the tendon force's partials.
        let dtl_dlce = lce * sin_phi * dphi - cos_phi;
        let dfse_dtl = dfse / ls;
        let d_force_d_fiber_length = f0 * dfse_dtl * dtl_dlce * dlce;
        let d_force_d_mt_length = f0 * dfse_dtl;

        // ṽ, f_V and ∂ṽ/∂(â, l_m, l_mt).
        let (dlce_n, fv, dv) = if self.damped {
            match self.damped_velocity(f0, a, fal, fpe, fse, beta, cos_phi) {
                Some((v, fv, dfv)) => {
                    // g = F0 (a f_L f_V + f_PE + β ṽ) cos α - F0 f_T
                    let dg_dv = f0 * (a * fal * dfv + beta) * cos_phi;
                    let fm_n = a * fal * fv + fpe + beta * v;
                    let dg_da = f0 * fal * fv * cos_phi;
                    let dg_dlce = f0 * (a * dfal * fv + dfpe) / lopt * cos_phi
                        - f0 * fm_n * sin_phi * dphi
                        - f0 * dfse_dtl * dtl_dlce;
                    let dg_dlmt = -f0 * dfse_dtl;
                    (v, fv, [-dg_da / dg_dv, -dg_dlce / dg_dv, -dg_dlmt / dg_dv])
                }
                None => (f64::NAN, f64::NAN, [f64::NAN; 3]),
            }
        } else {
            // calcUndampedFiberForceVelocityMultiplier and the inverse curve.
            let fv_req = (fse / cos_phi - fpe) / (a * fal);
            let (v, dinv) = self.force_velocity_inverse.eval(fv_req);
            let afl = a * fal;
            let dreq_da = -fv_req / a;
            let dreq_dlce = (dfse_dtl * dtl_dlce / cos_phi
                + fse * sin_phi * dphi / (cos_phi * cos_phi)
                - dfpe / lopt)
                / afl
                - fv_req * dfal / (lopt * fal);
            let dreq_dlmt = dfse_dtl / cos_phi / afl;
            (
                v,
                fv_req,
                [dinv * dreq_da, dinv * dreq_dlce, dinv * dreq_dlmt],
            )
        };
        let velocity = if self.damped {
            dlce_n * lopt * vmax
        } else {
            dlce_n * vmax * lopt
        };
        // isFiberStateClamped on the clamped length (l_m ≤ l_min exactly when the state is).
        let clamped =
            (lce <= self.min_fiber_length && velocity <= 0.0) || lce < self.min_fiber_length;
        let scale = lopt * vmax;
        if clamped {
            return FiberDynamics {
                fiber_velocity: 0.0,
                tendon_force: fse * f0,
                active_fiber_force: 0.0,
                passive_fiber_force: 0.0,
                pennation_angle: phi,
                tendon_length: tl,
                d_velocity_d_activation: 0.0,
                d_velocity_d_fiber_length: 0.0,
                d_velocity_d_mt_length: 0.0,
                d_force_d_fiber_length,
                d_force_d_mt_length,
            };
        }
        let a_fm = f0 * (a * fal * fv);
        let p1_fm = f0 * fpe;
        let p2_fm = f0 * beta * dlce_n;
        FiberDynamics {
            fiber_velocity: velocity,
            tendon_force: fse * f0,
            active_fiber_force: a_fm,
            passive_fiber_force: p1_fm + p2_fm,
            pennation_angle: phi,
            tendon_length: tl,
            d_velocity_d_activation: scale * dv[0] * da,
            d_velocity_d_fiber_length: scale * dv[1] * dlce,
            d_velocity_d_mt_length: scale * dv[2],
            d_force_d_fiber_length,
            d_force_d_mt_length,
        }
    }

    /// The tendon force f_T [N] and ∂f_T/∂l_m at (l_m, l_mt) of a compliant tendon, as
    /// [`Self::fiber_dynamics`] gives them (bit for bit), without the fibre velocity.
    pub fn tendon_force(&self, fiber_length: f64, muscle_tendon_length: f64) -> (f64, f64) {
        let p = &self.parameters;
        let lce = fiber_length.max(self.min_fiber_length);
        let dlce = if fiber_length > self.min_fiber_length {
            1.0
        } else {
            0.0
        };
        let (phi, dphi) = self.pennation(lce);
        let (cos_phi, sin_phi) = (phi.cos(), phi.sin());
        let tl = muscle_tendon_length - lce * cos_phi;
        let (fse, dfse) = self.tendon_force_length.eval(tl / p.tendon_slack_length);
        let dtl_dlce = lce * sin_phi * dphi - cos_phi;
        let dfse_dtl = dfse / p.tendon_slack_length;
        (
            fse * p.max_isometric_force,
            p.max_isometric_force * dfse_dtl * dtl_dlce * dlce,
        )
    }

    /// The rigid tendon's fibre length at path length l_mt with dl_m/dl_mt
    /// (`calcMuscleLengthInfo`: `clampFiberLength(calcFiberLength(l_mt, l_s))`): the fibre
    /// spans l_mt - l_s along the tendon, at constant height h, but no less than the pennation
    /// model's minimum nor l_min.
    pub fn rigid_tendon_fiber_length(&self, muscle_tendon_length: f64) -> (f64, f64) {
        let along = muscle_tendon_length - self.parameters.tendon_slack_length;
        let (length, slope) = if along >= self.pennation_min_along_tendon {
            let l = (self.height * self.height + along * along).sqrt();
            (l, along / l)
        } else {
            (self.pennation_min_fiber_length, 0.0)
        };
        if length > self.min_fiber_length {
            (length, slope)
        } else {
            (self.min_fiber_length, 0.0)
        }
    }

    /// Everything at (a, l_mt, dl_mt/dt) with a rigid tendon, as OpenSim's
    /// `calcMuscleLengthInfo`, `calcFiberVelocityInfo` and `calcMuscleDynamicsInfo` compute it
    /// with `ignore_tendon_compliance` (see [`RigidTendonDynamics`] for the formulation), with
    /// exact partial derivatives (those of the branch taken at the clamps). Meant for a muscle
    /// built with `ignore_tendon_compliance`; for an elastic one it evaluates the same formulas
    /// with that muscle's curves.
    pub fn rigid_tendon_dynamics(
        &self,
        activation: f64,
        muscle_tendon_length: f64,
        lengthening_speed: f64,
    ) -> RigidTendonDynamics {
        let p = &self.parameters;
        let (lopt, ls, f0, vmax) = (
            p.optimal_fiber_length,
            p.tendon_slack_length,
            p.max_isometric_force,
            p.max_contraction_velocity,
        );
        let amin = self.minimum_activation;
        let a = clamp(amin, activation, 1.0);
        let da = if activation < amin || activation > 1.0 {
            0.0
        } else {
            1.0
        };
        // calcMuscleLengthInfo
        let (lce, dlce_dlmt) = self.rigid_tendon_fiber_length(muscle_tendon_length);
        let lce_n = lce / lopt;
        let (phi, dphi) = self.pennation(lce);
        let (cos_phi, sin_phi) = (phi.cos(), phi.sin());
        let dcos_dlmt = -sin_phi * dphi * dlce_dlmt;
        let tl = muscle_tendon_length - lce * cos_phi;
        let (fpe, dfpe) = self.fiber_force_length.eval(lce_n);
        let (fal, dfal) = self.active_force_length.eval(lce_n);
        // calcFiberVelocityInfo: zero velocity while the tendon buckles, else the path's
        // lengthening speed projected on the fibre (calcFiberVelocity with a still tendon).
        let buckling = tl < ls - significant_real();
        let (velocity, dv_dlmt, dv_dspeed) = if buckling {
            (0.0, 0.0, 0.0)
        } else {
            (
                lengthening_speed * cos_phi,
                lengthening_speed * dcos_dlmt,
                cos_phi,
            )
        };
        let scale = lopt * vmax;
        let v_n = velocity / scale;
        let (fv, dfv) = if buckling {
            (1.0, 0.0)
        } else {
            self.force_velocity.eval(v_n)
        };
        let clamped =
            (lce <= self.min_fiber_length && velocity <= 0.0) || lce < self.min_fiber_length;
        let still = |tendon_force: f64| FiberDynamics {
            fiber_velocity: 0.0,
            tendon_force,
            active_fiber_force: 0.0,
            passive_fiber_force: 0.0,
            pennation_angle: phi,
            tendon_length: tl,
            d_velocity_d_activation: 0.0,
            d_velocity_d_fiber_length: 0.0,
            d_velocity_d_mt_length: 0.0,
            d_force_d_fiber_length: 0.0,
            d_force_d_mt_length: 0.0,
        };
        if clamped {
            return RigidTendonDynamics {
                fiber_length: lce,
                dynamics: still(0.0),
                d_force_d_activation: 0.0,
                d_force_d_lengthening_speed: 0.0,
                d_velocity_d_lengthening_speed: 0.0,
            };
        }
        // calcMuscleDynamicsInfo
        let beta = self.damping;
        let a_fm = f0 * (a * fal * fv);
        let p1_fm = f0 * fpe;
        let mut p2_fm = f0 * beta * v_n;
        let fm = a_fm + p1_fm + p2_fm;
        let mut dynamics = FiberDynamics {
            fiber_velocity: velocity,
            active_fiber_force: a_fm,
            d_velocity_d_mt_length: dv_dlmt,
            ..still(0.0)
        };
        if fm < 0.0 {
            // The fibre only pulls: F_m = 0, the damping force saturates.
            p2_fm = -a_fm - p1_fm;
            dynamics.passive_fiber_force = p1_fm + p2_fm;
            return RigidTendonDynamics {
                fiber_length: lce,
                dynamics,
                d_force_d_activation: 0.0,
                d_force_d_lengthening_speed: 0.0,
                d_velocity_d_lengthening_speed: dv_dspeed,
            };
        }
        dynamics.passive_fiber_force = p1_fm + p2_fm;
        dynamics.tendon_force = fm * cos_phi;
        // ∂F_m/∂ṽ and ∂ṽ/∂(l_mt, l̇_mt).
        let dfm_dvn = f0 * (a * fal * dfv + beta);
        let dfm_dlce = f0 * (a * dfal * fv + dfpe) / lopt;
        let dfm_dlmt = dfm_dlce * dlce_dlmt + dfm_dvn * dv_dlmt / scale;
        dynamics.d_force_d_mt_length = dfm_dlmt * cos_phi + fm * dcos_dlmt;
        RigidTendonDynamics {
            fiber_length: lce,
            dynamics,
            d_force_d_activation: f0 * fal * fv * cos_phi * da,
            d_force_d_lengthening_speed: dfm_dvn * dv_dspeed / scale * cos_phi,
            d_velocity_d_lengthening_speed: dv_dspeed,
        }
    }

    /// `calcDampedNormFiberVelocity`: (ṽ, f_V(ṽ), f_V'(ṽ)), or `None` when it does not converge.
    #[allow(clippy::too_many_arguments)]
    fn damped_velocity(
        &self,
        fiso: f64,
        a: f64,
        fal: f64,
        fpe: f64,
        fse: f64,
        beta: f64,
        cos_phi: f64,
    ) -> Option<(f64, f64, f64)> {
        let significant = significant_real();
        let max_iter = 20;
        let mut tol = 1.0e-10 * fiso;
        if tol < significant * 100.0 {
            tol = significant * 100.0;
        }
        let mut err: f64 = 1.0e10;
        let mut iter = 0;
        let fv0 = (fse / cos_phi.max(0.01) - fpe) / (a.max(0.01) * fal.max(0.01));
        let mut v = self.force_velocity_inverse.eval(fv0).0;
        v = v.clamp(-1.0, 1.0);
        let (mut fv, mut dfv) = (fv0, f64::NAN);
        while err.abs() > tol && iter < max_iter {
            let (f, df) = self.force_velocity.eval(v);
            (fv, dfv) = (f, df);
            // calcFiberForce: active + (elastic + damping)
            let fiber_force = fiso * (a * fal * fv) + (fiso * fpe + fiso * beta * v);
            err = fiber_force * cos_phi - fse * fiso;
            let derr = fiso * (a * fal * df + beta) * cos_phi;
            if err.abs() > tol && derr.abs() > significant {
                v += -err / derr;
            }
            iter += 1;
        }
        // Converged, the last evaluation is at the returned ṽ (no step followed it).
        if err.abs() <= tol {
            Some((v, fv, dfv))
        } else {
            None
        }
    }

    /// OpenSim's `computeFiberEquilibrium` with the path at rest
    /// (`Millard2012EquilibriumMuscle::estimateMuscleFiberState` with a static solution): the
    /// fibre length `equilibrateMuscles` leaves, by the same damped Newton iteration step for
    /// step. At the minimum fibre length without convergence that length is returned (OpenSim
    /// warns); other failures are errors, as OpenSim's exception.
    ///
    /// With a rigid tendon there is nothing to solve (OpenSim's `computeFiberEquilibrium`
    /// returns at once): the fibre length is [`MillardMuscle::rigid_tendon_fiber_length`].
    pub fn equilibrium_fiber_length(
        &self,
        activation: f64,
        muscle_tendon_length: f64,
    ) -> Result<f64, String> {
        let p = &self.parameters;
        if !activation.is_finite() || !muscle_tendon_length.is_finite() {
            return Err(format!(
                "cannot equilibrate at activation {activation}, muscle-tendon length \
                 {muscle_tendon_length} m"
            ));
        }
        if self.rigid {
            return Ok(self.rigid_tendon_fiber_length(muscle_tendon_length).0);
        }
        let ma = clamp(self.minimum_activation, activation, 1.0);
        let ml = muscle_tendon_length;
        let (tsl, ofl, fiso) = (
            p.tendon_slack_length,
            p.optimal_fiber_length,
            p.max_isometric_force,
        );
        let beta = self.damping;
        let significant = significant_real();
        let tolerance = (1e-8 * fiso).max(significant * 10.0);
        const MAX_ITERATIONS: usize = 200;
        let lmin = self.min_fiber_length;

        let mut tl = tsl * 1.01;
        // MuscleFixedWidthPennationModel::calcFiberLength, then clampFiberLength.
        let along = ml - tl;
        let mut lce = if along >= self.pennation_min_along_tendon {
            (self.height * self.height + along * along).sqrt()
        } else {
            self.pennation_min_fiber_length
        }
        .max(lmin);
        let (mut phi, mut cosphi, mut sinphi);
        let (mut lce_n, mut tl_n);
        let (mut fal, mut fpe, mut fse);
        let fv = 1.0;
        let dlce_n = 0.0;
        let mut fm;
        let mut ferr;
        let mut d_fmat_dlce;
        let mut d_ft_dlce;

        macro_rules! position {
            () => {
                phi = self.pennation(lce).0;
                cosphi = phi.cos();
                sinphi = phi.sin();
                tl = ml - lce * cosphi;
                lce_n = lce / ofl;
                tl_n = tl / tsl;
            };
        }
        macro_rules! multipliers {
            () => {
                fal = self.active_force_length.eval(lce_n).0;
                fpe = self.fiber_force_length.eval(lce_n).0;
                fse = self.tendon_force_length.eval(tl_n).0;
            };
        }
        macro_rules! fiber_force {
            () => {
                fiso * (ma * fal * fv) + (fiso * fpe + fiso * beta * dlce_n)
            };
        }
        macro_rules! force_error {
            () => {
                fm = fiber_force!();
                ferr = fm * cosphi - fse * fiso;
            };
        }
        macro_rules! partials {
            () => {
                let dfpe = self.fiber_force_length.eval(lce_n).1;
                let dfal = self.active_force_length.eval(lce_n).1;
                let dl = 1.0 / ofl;
                let d_fm_dlce = fiso * (ma * (dfal * dl) * fv + dfpe * dl);
                let dphi = self.d_pennation(lce);
                let dcos = -sinphi * dphi;
                d_fmat_dlce = d_fm_dlce * cosphi + fm * dcos;
                let d_ft_dtl = self.tendon_force_length.eval(tl_n).1 * fiso / tsl;
                let dtl_dlce = lce * sinphi * dphi - cosphi;
                d_ft_dlce = d_ft_dtl * dtl_dlce;
            };
        }

        position!();
        multipliers!();
        // (OpenSim computes the partials here once more before the force error; with the
        // velocity estimate idle they are overwritten unread.)
        force_error!();
        partials!();
        let mut ferr_prev = ferr;
        let mut lce_prev = lce;
        let mut iter = 0;
        while ferr.abs() > tolerance && iter < MAX_ITERATIONS {
            let dferr_dlce = d_fmat_dlce - d_ft_dlce;
            let mut h = 1.0;
            while ferr.abs() >= ferr_prev.abs() {
                let delta = -h * ferr_prev / dferr_dlce;
                if delta.abs() > significant {
                    lce = lce_prev + delta;
                } else {
                    lce = lce_prev - sign(delta) * SQRT_EPS;
                    h = 0.0;
                }
                if lce < lmin {
                    lce = lmin;
                }
                position!();
                multipliers!();
                force_error!();
                if h <= SQRT_EPS {
                    break;
                }
                h *= 0.5;
            }
            ferr_prev = ferr;
            lce_prev = lce;
            partials!();
            iter += 1;
        }
        if ferr.abs() < tolerance {
            Ok(lce.max(lmin))
        } else if lce <= lmin {
            Ok(lmin)
        } else {
            Err(format!(
                "the muscle cannot equilibrate: solution error {} N exceeds the tolerance {} N \
                 after {iter} Newton iterations (activation {ma}, fibre length {lce} m, \
                 muscle-tendon length {ml} m)",
                ferr.abs(),
                tolerance
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Tug_of_War_Millard's muscle (non-pennate; fitted passive and tendon curves, ε_T 0.049).
    fn tug() -> MillardMuscle {
        let mut p = MillardParameters::with_defaults(1000.0, 0.1, 0.2, 0.0);
        p.active_force_length = ActiveForceLengthCurveParameters {
            min_norm_active_fiber_length: 0.4441,
            transition_norm_fiber_length: 0.6259,
            max_norm_active_fiber_length: 1.8123,
            shallow_ascending_slope: 0.8616,
            minimum_value: 0.0,
        };
        p.fiber_force_length.strain_at_one_norm_force = 0.6;
        MillardMuscle::new(p).unwrap()
    }

    /// MoBL's DELT1 (pennate, every curve parameter given, a_min 0).
    fn delt1(damping: f64) -> MillardMuscle {
        let mut p = MillardParameters::with_defaults(1218.9, 0.0976, 0.093, 0.38397244);
        p.minimum_activation = if damping > 0.0 { 0.0 } else { 0.01 };
        p.fiber_damping = damping;
        p.active_force_length = ActiveForceLengthCurveParameters {
            min_norm_active_fiber_length: 0.4327,
            transition_norm_fiber_length: 0.728,
            max_norm_active_fiber_length: 1.595,
            shallow_ascending_slope: 0.4613,
            minimum_value: 0.0,
        };
        p.fiber_force_length = FiberForceLengthCurveParameters {
            strain_at_zero_force: 0.0,
            strain_at_one_norm_force: 0.6405,
            stiffness_at_low_force: Some(0.0751),
            stiffness_at_one_norm_force: Some(6.3163),
            curviness: Some(0.6658),
        };
        p.tendon_force_length = TendonForceLengthCurveParameters {
            strain_at_one_norm_force: 0.033,
            stiffness_at_one_norm_force: Some(37.393),
            norm_force_at_toe_end: Some(0.2255),
            curviness: Some(0.4504),
        };
        MillardMuscle::new(p).unwrap()
    }

    fn close(analytic: f64, numeric: f64, scale: f64, what: &str) {
        let err = (analytic - numeric).abs();
        assert!(
            err <= 1e-5 * scale.max(analytic.abs()),
            "{what}: analytic {analytic}, central difference {numeric}, error {err}"
        );
    }

    #[test]
    fn curves_pass_through_their_defining_points() {
        let m = tug();
        let fal = |x| m.active_force_length(x);
        assert!((fal(1.0).0 - 1.0).abs() < 1e-12 && fal(1.0).1.abs() < 1e-9);
        assert_eq!(fal(0.4441).0, 0.0);
        assert_eq!(fal(1.8123).0, 0.0);
        assert_eq!(fal(0.3), (0.0, 0.0));
        let fv = |x| m.force_velocity(x);
        assert!((fv(0.0).0 - 1.0).abs() < 1e-12);
        assert!((fv(0.0).1 - 5.0).abs() < 1e-9);
        assert!(fv(-1.0).0.abs() < 1e-12);
        assert!((fv(1.0).0 - 1.4).abs() < 1e-12);
        assert_eq!(fv(1.5), (1.4, 0.0));
        // The inverse has the same corners with x and y swapped, but its end slopes (half the
        // near-v_max slopes) move the points at ±0.9: it inverts f_V exactly at (0, 1) only.
        assert!(m.force_velocity_inverse(1.0).0.abs() < 1e-12);
        assert!((m.force_velocity_inverse(1.0).1 - 0.2).abs() < 1e-9);
        for v in [-0.85, -0.5, -0.1, 0.2, 0.6, 0.85] {
            let (f, _) = fv(v);
            let (back, _) = m.force_velocity_inverse(f);
            assert!((back - v).abs() < 0.05, "{v} {back}");
        }
        let fpe = |x| m.fiber_force_length(x);
        assert_eq!(fpe(1.0), (0.0, 0.0));
        assert!((fpe(1.6).0 - 1.0).abs() < 1e-12);
        assert!((fpe(1.6).1 - 2.0 / 0.6).abs() < 1e-9);
        let fse = |x| m.tendon_force_length(x);
        assert_eq!(fse(0.99), (0.0, 0.0));
        assert!((fse(1.049).0 - 1.0).abs() < 1e-12, "{:?}", fse(1.049));
        assert!((fse(1.049).1 - 1.375 / 0.049).abs() < 1e-9);
        // Every curve's derivative is its slope.
        for (name, f, lo, hi) in [
            ("f_L", &fal as &dyn Fn(f64) -> (f64, f64), 0.45, 1.8),
            ("f_V", &fv, -0.99, 0.99),
            ("f_PE", &fpe, 1.001, 1.7),
            ("f_T", &fse, 1.0001, 1.06),
        ] {
            for k in 0..200 {
                let x = lo + (hi - lo) * (k as f64 + 0.5) / 200.0;
                let h = 1e-6;
                let numeric = (f(x + h).0 - f(x - h).0) / (2.0 * h);
                close(f(x).1, numeric, 1.0, &format!("{name}' at {x}"));
            }
        }
    }

    #[test]
    fn defaults_and_adjustments_are_opensims() {
        let p = MillardParameters::with_defaults(1000.0, 0.1, 0.2, 0.0);
        assert_eq!(p.fiber_damping, 0.1);
        assert_eq!(p.minimum_activation, 0.01);
        assert_eq!(p.active_force_length.minimum_value, 0.1);
        let m = MillardMuscle::new(p.clone()).unwrap();
        assert!(m.is_damped());
        // The damped model uses f_L's minimum 0.
        assert_eq!(m.active_force_length(0.2).0, 0.0);
        assert!((m.minimum_fiber_length() - (0.47 - 0.0259) * 0.1).abs() < 1e-16);
        let mut undamped = p;
        undamped.fiber_damping = 0.0005;
        let m = MillardMuscle::new(undamped.clone()).unwrap();
        assert!(!m.is_damped());
        assert_eq!(m.active_force_length(0.2).0, 0.1);
        undamped.minimum_activation = 0.0;
        assert!(MillardMuscle::new(undamped)
            .unwrap_err()
            .contains("minimum_activation"));
        let mut rigid = MillardParameters::with_defaults(1000.0, 0.1, 0.2, 0.0);
        rigid.ignore_tendon_compliance = true;
        rigid.fiber_damping = 0.0;
        rigid.minimum_activation = 0.0;
        // A rigid tendon takes the damped model's adjustments even without damping.
        let m = MillardMuscle::new(rigid).unwrap();
        assert!(m.is_rigid_tendon() && !m.is_damped());
        assert_eq!(m.active_force_length(0.2).0, 0.0);
        assert_eq!(m.minimum_activation(), 0.0);
    }

    fn sample_points(m: &MillardMuscle) -> Vec<(f64, f64, f64)> {
        let p = m.parameters();
        let mut points = Vec::new();
        for &a in &[0.0, 0.02, 0.1, 0.35, 0.8, 1.0] {
            for &lm_n in &[0.5, 0.8, 1.0, 1.15, 1.4] {
                let lm = lm_n * p.optimal_fiber_length;
                let (phi, _) = m.pennation(lm);
                for &strain in &[-0.01, 0.003, 0.01, 0.02, 0.03, 0.05] {
                    let lmt = lm * phi.cos() + p.tendon_slack_length * (1.0 + strain);
                    points.push((a, lm, lmt));
                }
            }
        }
        points
    }

    #[test]
    fn partial_derivatives_match_central_differences() {
        for m in [tug(), delt1(0.1), delt1(0.0)] {
            let p = m.parameters().clone();
            let v_scale = p.max_contraction_velocity * p.optimal_fiber_length;
            let f0 = p.max_isometric_force;
            for (a, lm, lmt) in sample_points(&m) {
                let a = a
                    .max(m.minimum_activation())
                    .max(if m.is_damped() { 0.0 } else { 0.01 });
                let d = m.fiber_dynamics(a, lm, lmt);
                assert!(d.fiber_velocity.is_finite(), "{a} {lm} {lmt}");
                let at = |a: f64, lm: f64, lmt: f64| m.fiber_dynamics(a, lm, lmt);
                let (h_a, h_l) = (1e-6, 1e-8);
                if a > m.minimum_activation() + h_a && a < 1.0 - h_a {
                    let (x, y) = (at(a + h_a, lm, lmt), at(a - h_a, lm, lmt));
                    close(
                        d.d_velocity_d_activation,
                        (x.fiber_velocity - y.fiber_velocity) / (2.0 * h_a),
                        v_scale,
                        &format!("dv/da at {a} {lm} {lmt}"),
                    );
                }
                let (x, y) = (at(a, lm + h_l, lmt), at(a, lm - h_l, lmt));
                close(
                    d.d_velocity_d_fiber_length,
                    (x.fiber_velocity - y.fiber_velocity) / (2.0 * h_l),
                    v_scale / p.optimal_fiber_length,
                    &format!("dv/dl_m at {a} {lm} {lmt}"),
                );
                close(
                    d.d_force_d_fiber_length,
                    (x.tendon_force - y.tendon_force) / (2.0 * h_l),
                    f0 / p.tendon_slack_length,
                    &format!("dF/dl_m at {a} {lm} {lmt}"),
                );
                let (x, y) = (at(a, lm, lmt + h_l), at(a, lm, lmt - h_l));
                close(
                    d.d_velocity_d_mt_length,
                    (x.fiber_velocity - y.fiber_velocity) / (2.0 * h_l),
                    v_scale / p.optimal_fiber_length,
                    &format!("dv/dl_mt at {a} {lm} {lmt}"),
                );
                close(
                    d.d_force_d_mt_length,
                    (x.tendon_force - y.tendon_force) / (2.0 * h_l),
                    f0 / p.tendon_slack_length,
                    &format!("dF/dl_mt at {a} {lm} {lmt}"),
                );
            }
        }
    }

    #[test]
    fn rigid_tendon_partials_match_central_differences() {
        for damping in [0.1, 0.0] {
            let mut p = delt1(damping).parameters().clone();
            p.ignore_tendon_compliance = true;
            let m = MillardMuscle::new(p).unwrap();
            let (ls, lopt, vmax) = (
                m.parameters().tendon_slack_length,
                m.parameters().optimal_fiber_length,
                m.parameters().max_contraction_velocity,
            );
            let mut checked = 0;
            for &a in &[0.05, 0.4, 0.9] {
                for &lm_n in &[0.6, 0.9, 1.1, 1.4] {
                    for &v_n in &[-1.2, -0.4, -0.02, 0.3, 1.1] {
                        let lmt = ls + lm_n * lopt * 0.98;
                        let speed = v_n * lopt * vmax;
                        let r = m.rigid_tendon_dynamics(a, lmt, speed);
                        if r.dynamics.tendon_force == 0.0 {
                            continue;
                        }
                        let f = |a: f64, l: f64, s: f64| m.rigid_tendon_dynamics(a, l, s).dynamics;
                        let (ha, hl, hs) = (1e-6, 1e-7, 1e-6);
                        let d_a = (f(a + ha, lmt, speed).tendon_force
                            - f(a - ha, lmt, speed).tendon_force)
                            / (2.0 * ha);
                        let d_l = (f(a, lmt + hl, speed).tendon_force
                            - f(a, lmt - hl, speed).tendon_force)
                            / (2.0 * hl);
                        let d_s = (f(a, lmt, speed + hs).tendon_force
                            - f(a, lmt, speed - hs).tendon_force)
                            / (2.0 * hs);
                        let dv_l = (f(a, lmt + hl, speed).fiber_velocity
                            - f(a, lmt - hl, speed).fiber_velocity)
                            / (2.0 * hl);
                        let dv_s = (f(a, lmt, speed + hs).fiber_velocity
                            - f(a, lmt, speed - hs).fiber_velocity)
                            / (2.0 * hs);
                        let f0 = m.parameters().max_isometric_force;
                        close(r.d_force_d_activation, d_a, f0, "dF/da");
                        close(r.dynamics.d_force_d_mt_length, d_l, f0 / lopt, "dF/dl_mt");
                        close(
                            r.d_force_d_lengthening_speed,
                            d_s,
                            f0 / (lopt * vmax),
                            "dF/dspeed",
                        );
                        close(r.dynamics.d_velocity_d_mt_length, dv_l, vmax, "dv/dl_mt");
                        close(r.d_velocity_d_lengthening_speed, dv_s, 1.0, "dv/dspeed");
                        assert_eq!(r.dynamics.d_force_d_fiber_length, 0.0);
                        checked += 1;
                    }
                }
            }
            assert!(checked > 30, "{checked}");
        }
    }

    #[test]
    fn clamped_fiber_has_no_velocity_or_fiber_force() {
        let m = tug();
        let lmin = m.minimum_fiber_length();
        let d = m.fiber_dynamics(0.5, 0.9 * lmin, lmin + 0.19);
        assert_eq!(d.fiber_velocity, 0.0);
        assert_eq!(d.active_fiber_force, 0.0);
        assert_eq!(d.passive_fiber_force, 0.0);
        assert_eq!(d.tendon_force, 0.0);
        // A stretched tendon lengthens the fibre from the minimum.
        let d = m.fiber_dynamics(0.01, 0.9 * lmin, lmin + 0.21);
        assert!(d.fiber_velocity > 0.0);
        assert_eq!(d.d_velocity_d_fiber_length, 0.0);
    }

    #[test]
    fn equilibrium_has_zero_fiber_velocity() {
        for m in [tug(), delt1(0.1), delt1(0.0)] {
            let p = m.parameters().clone();
            for &a in &[0.0, 0.01, 0.05, 0.3, 0.7, 1.0] {
                for &stretch in &[0.9, 1.0, 1.1, 1.25] {
                    let lmt = (p.optimal_fiber_length + p.tendon_slack_length) * stretch;
                    let lm = m.equilibrium_fiber_length(a, lmt).unwrap();
                    let d = m.fiber_dynamics(a, lm, lmt);
                    if lm <= m.minimum_fiber_length() {
                        continue;
                    }
                    assert!(
                        d.fiber_velocity.abs()
                            < 1e-6 * p.max_contraction_velocity * p.optimal_fiber_length,
                        "a {a}, l_mt {lmt}: fibre velocity {}",
                        d.fiber_velocity
                    );
                }
            }
        }
    }
}
