//! OpenSim 4.6's `Millard2012EquilibriumMuscle` with an elastic tendon and the fibre length as
//! a state, or with a rigid tendon (`ignore_tendon_compliance`, in `rigid_tendon.rs`),
//! reproduced formula for formula. The formulas are taken from opensim-core at the 4.6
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
//! # Partial derivatives
//!
//! Exact: through the Bézier curves' derivatives and, for the damped velocity, the implicit
//! function theorem on g (∂ṽ/∂x = -(∂g/∂x)/(∂g/∂ṽ) at the root). At branch points (curve
//! segments, the linear extensions, the clamps of a and l_m, the fibre clamp) they are those of
//! the branch taken; a clamped variable's partial is 0.
//!
//! The curves, the rigid tendon and the equilibrium are described in their files
//! (`curves.rs`, `rigid_tendon.rs`, `equilibrium.rs`); the parameters are in `parameters.rs`.

// The parameter checks are written `!(x >= bound)` so that NaN fails them, as OpenSim's do.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::opensim_muscle::{
    clamp, clamped_activation, clamped_fiber_length, common_checks, compliant_tendon_force,
    run_checks, significant_real, Check, FirstOrderActivation, FixedWidthPennation, Pennation,
};
pub use crate::muscle::thelen::FiberDynamics;

/// SimTK::Eps.
const EPS: f64 = f64::EPSILON;
/// SimTK::SqrtEps.
const SQRT_EPS: f64 = 1.490_116_119_384_765_6e-8;
/// `MIN_NONZERO_DAMPING_COEFFICIENT` of Millard2012EquilibriumMuscle.cpp.
const MIN_NONZERO_DAMPING: f64 = 0.001;

mod curves;
mod equilibrium;
mod parameters;
mod rigid_tendon;

use curves::Curve;
pub use parameters::{
    ActiveForceLengthCurveParameters, FiberForceLengthCurveParameters,
    ForceVelocityCurveParameters, MillardParameters, TendonForceLengthCurveParameters,
};
pub use rigid_tendon::RigidTendonDynamics;

/// The checks of `extendFinalizeFromProperties` on the muscle's own properties: the common ones,
/// α_max in [0, π/2] and β ≥ 0.
fn check_properties(p: &MillardParameters) -> Result<(), String> {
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
    let common = common_checks!(p);
    run_checks("Millard", common.into_iter().chain(specific))
}

/// The values `extendFinalizeFromProperties` adjusts for the damped or the undamped model.
struct Adjustments {
    /// a_min in use.
    minimum_activation: f64,
    /// f_L's minimum value in use.
    active_minimum_value: f64,
    /// f_V's end slopes in use.
    concentric_slope_at_vmax: f64,
    eccentric_slope_at_vmax: f64,
}

impl Adjustments {
    /// The near-v_max slopes must be at least SqrtEps; the undamped model with an elastic tendon
    /// needs a_min ≥ 0.01, takes f_L's minimum at least 0.1 and raises f_V's end slopes to half
    /// the near ones; otherwise f_L's minimum is 0 and positive end slopes are set to 0. Either
    /// way a_min must end in [0, 1).
    fn new(p: &MillardParameters, damped: bool, rigid: bool) -> Result<Self, String> {
        let significant = significant_real();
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
        Ok(Self {
            minimum_activation,
            active_minimum_value: fal_min,
            concentric_slope_at_vmax: con_at_vmax,
            eccentric_slope_at_vmax: ecc_at_vmax,
        })
    }
}

/// `MuscleFixedWidthPennationModel::extendFinalizeFromProperties`: the constant height and the
/// shortest fibre the model allows.
struct PennationLimits {
    /// h = l_opt sin α_opt.
    height: f64,
    /// sin α_max.
    max_sin_pennation: f64,
    /// The pennation model's minimum fibre length and its projection on the tendon.
    min_fiber_length: f64,
    min_along_tendon: f64,
}

impl PennationLimits {
    fn new(p: &MillardParameters) -> Self {
        let height = p.optimal_fiber_length * p.pennation_angle_at_optimal.sin();
        let max_sin_pennation = p.maximum_pennation_angle.sin();
        let min_fiber_length = if p.maximum_pennation_angle > significant_real() {
            height / max_sin_pennation
        } else {
            p.optimal_fiber_length * 0.01
        };
        Self {
            height,
            max_sin_pennation,
            min_fiber_length,
            min_along_tendon: min_fiber_length * p.maximum_pennation_angle.cos(),
        }
    }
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
        check_properties(p)?;
        let damped = p.fiber_damping >= MIN_NONZERO_DAMPING;
        let damping = if damped { p.fiber_damping } else { 0.0 };
        let rigid = p.ignore_tendon_compliance;
        let adjusted = Adjustments::new(p, damped, rigid)?;
        let fv = &p.force_velocity;
        let fal = &p.active_force_length;
        let force_velocity = Curve::force_velocity(
            fv.max_eccentric_velocity_force_multiplier,
            adjusted.concentric_slope_at_vmax,
            fv.concentric_slope_near_vmax,
            fv.isometric_slope,
            adjusted.eccentric_slope_at_vmax,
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
            adjusted.active_minimum_value,
            fal.shallow_ascending_slope,
            1.0,
        )?;
        let fpe = &p.fiber_force_length;
        let (k_low, k_iso, fpe_curviness) = fpe.stiffnesses_and_curviness()?;
        let fiber_force_length = Curve::fiber_force_length(
            fpe.strain_at_zero_force,
            fpe.strain_at_one_norm_force,
            k_low,
            k_iso,
            fpe_curviness,
        )?;
        let fse = &p.tendon_force_length;
        let (kt, f_toe, fse_curviness) = fse.stiffness_toe_force_and_curviness()?;
        let tendon_force_length =
            Curve::tendon_force_length(fse.strain_at_one_norm_force, kt, f_toe, fse_curviness)?;
        let pennation = PennationLimits::new(p);
        let min_active = fal.min_norm_active_fiber_length * p.optimal_fiber_length;
        let min_fiber_length = significant_real().max(min_active.max(pennation.min_fiber_length));
        Ok(Self {
            damped,
            rigid,
            damping,
            minimum_activation: adjusted.minimum_activation,
            pennated: p.pennation_angle_at_optimal > EPS,
            height: pennation.height,
            max_sin_pennation: pennation.max_sin_pennation,
            pennation_min_fiber_length: pennation.min_fiber_length,
            pennation_min_along_tendon: pennation.min_along_tendon,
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
        self.activation_model().rate(excitation, activation)
    }

    /// The activation dynamics with this muscle's a_min and time constants.
    pub fn activation_model(&self) -> FirstOrderActivation {
        let p = &self.parameters;
        FirstOrderActivation {
            minimum_activation: self.minimum_activation,
            activation_time_constant: p.activation_time_constant,
            deactivation_time_constant: p.deactivation_time_constant,
        }
    }

    /// (l_opt, l_s, F0, v_max): the scales of the normalised fibre length, tendon length, force
    /// and fibre velocity.
    fn scales(&self) -> (f64, f64, f64, f64) {
        let p = &self.parameters;
        (
            p.optimal_fiber_length,
            p.tendon_slack_length,
            p.max_isometric_force,
            p.max_contraction_velocity,
        )
    }

    /// `MuscleFixedWidthPennationModel::calcPennationAngle` with dα/dl (0 where constant).
    fn pennation(&self, fiber_length: f64) -> Pennation {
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
        self.fiber::<true>(activation, fiber_length, muscle_tendon_length)
    }

    /// [`Self::fiber_dynamics`]' values (bit for bit) without its partials (left 0; a rigid
    /// tendon's computed), for an evaluation that needs only the rates and forces: the curves'
    /// slopes are then only evaluated where the damped velocity's Newton iteration needs them.
    pub fn fiber_values(
        &self,
        activation: f64,
        fiber_length: f64,
        muscle_tendon_length: f64,
    ) -> FiberDynamics {
        self.fiber::<false>(activation, fiber_length, muscle_tendon_length)
    }

    /// A curve's value and, where `PARTIALS`, its slope (0 otherwise).
    fn curve<const PARTIALS: bool>(curve: &Curve, x: f64) -> (f64, f64) {
        if PARTIALS {
            curve.eval(x)
        } else {
            (curve.value(x), 0.0)
        }
    }

    /// The fibre at (a, l_m, l_mt), its partials computed where `PARTIALS`.
    pub(crate) fn fiber<const PARTIALS: bool>(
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
        let (lopt, ls, f0, vmax) = self.scales();
        let (a, da) = clamped_activation(self.minimum_activation, activation);
        let (lce, dlce) = clamped_fiber_length(self.min_fiber_length, fiber_length);
        // calcMuscleLengthInfo
        let lce_n = lce / lopt;
        let (cos_phi, sin_phi, dphi) = self.pennation(lce).cos_sin_slope();
        let tl = muscle_tendon_length - lce * cos_phi;
        let tl_n = tl / ls;
        let (fpe, dfpe) = Self::curve::<PARTIALS>(&self.fiber_force_length, lce_n);
        let (fal, dfal) = Self::curve::<PARTIALS>(&self.active_force_length, lce_n);
        // calcFiberVelocityInfo
        let (fse, dfse) = Self::curve::<PARTIALS>(&self.tendon_force_length, tl_n);
        let beta = self.damping;

        // ∂l_t/∂l_m and the tendon force's partials.
        let dtl_dlce = lce * sin_phi * dphi - cos_phi;
        let dfse_dtl = dfse / ls;
        let (d_force_d_fiber_length, d_force_d_mt_length) = if PARTIALS {
            (f0 * dfse_dtl * dtl_dlce * dlce, f0 * dfse_dtl)
        } else {
            (0.0, 0.0)
        };

        // ṽ, f_V and ∂ṽ/∂(â, l_m, l_mt).
        let (dlce_n, fv, dv) = if self.damped {
            match self.damped_velocity(f0, a, fal, fpe, fse, beta, cos_phi) {
                Some((v, fv, _)) if !PARTIALS => (v, fv, [0.0; 3]),
                None if !PARTIALS => (f64::NAN, f64::NAN, [0.0; 3]),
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
            let (v, dinv) = Self::curve::<PARTIALS>(&self.force_velocity_inverse, fv_req);
            if PARTIALS {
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
            } else {
                (v, fv_req, [0.0; 3])
            }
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
                d_force_d_fiber_length,
                d_force_d_mt_length,
                ..FiberDynamics::at_rest((cos_phi, sin_phi), tl, fse * f0)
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
            cos_pennation: cos_phi,
            sin_pennation: sin_phi,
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
        compliant_tendon_force(
            p.max_isometric_force,
            p.tendon_slack_length,
            self.min_fiber_length,
            |l| self.pennation(l),
            |l| self.tendon_force_length.eval(l),
            fiber_length,
            muscle_tendon_length,
        )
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
        let mut v = self.force_velocity_inverse.value(fv0);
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::muscle::opensim_muscle::test_support::check_length_partials;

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
                let phi = m.pennation(lm).angle();
                for &strain in &[-0.01, 0.003, 0.01, 0.02, 0.03, 0.05] {
                    let lmt = lm * phi.cos() + p.tendon_slack_length * (1.0 + strain);
                    points.push((a, lm, lmt));
                }
            }
        }
        points
    }

    /// `fiber_values` is `fiber_dynamics` without the partials, bit for bit, damped and undamped,
    /// clamped or not; a curve's `value` is its `eval`'s.
    #[test]
    fn the_values_are_those_of_the_whole_fibre() {
        for m in [tug(), delt1(0.1), delt1(0.0)] {
            // Below l_min with a slack tendon: the fibre is clamped (no velocity).
            let l = m.minimum_fiber_length();
            let cos = m.pennation(l).cos_sin_slope().0;
            let clamped = (
                0.3,
                0.9 * l,
                l * cos + 0.99 * m.parameters().tendon_slack_length,
            );
            let (a, lm, lmt) = clamped;
            assert_eq!(m.fiber_dynamics(a, lm, lmt).fiber_velocity, 0.0);
            for (a, lm, lmt) in sample_points(&m).into_iter().chain([clamped]) {
                let (whole, only) = (m.fiber_dynamics(a, lm, lmt), m.fiber_values(a, lm, lmt));
                assert_eq!(only.value_bits(), whole.value_bits(), "at {a} {lm} {lmt}");
                assert_eq!(only.partial_bits(), [0.0f64.to_bits(); 5]);
            }
            let curves = [
                &m.active_force_length,
                &m.fiber_force_length,
                &m.tendon_force_length,
                &m.force_velocity,
                &m.force_velocity_inverse,
            ];
            for curve in curves {
                // Across the curve, at its segments' ends and beyond it.
                let ends = curve.segment_ends();
                let (lo, hi) = (ends[0] - 1.0, ends[ends.len() - 1] + 1.0);
                let across = (0..=300).map(|k| lo + (hi - lo) * k as f64 / 300.0);
                for x in across.chain(ends).chain([f64::NAN, f64::INFINITY]) {
                    assert_eq!(
                        curve.value(x).to_bits(),
                        curve.eval(x).0.to_bits(),
                        "at {x}"
                    );
                }
            }
        }
        // A rigid tendon's dynamics, partials included, either way.
        let mut p = MillardParameters::with_defaults(1000.0, 0.1, 0.2, 0.0);
        p.ignore_tendon_compliance = true;
        let rigid = MillardMuscle::new(p).unwrap();
        for (a, lm, lmt) in sample_points(&rigid) {
            let whole = rigid.fiber_dynamics(a, lm, lmt);
            let only = rigid.fiber_values(a, lm, lmt);
            assert_eq!(format!("{only:?}"), format!("{whole:?}"));
        }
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
                check_length_partials(
                    &d,
                    &at,
                    (a, lm, lmt),
                    h_l,
                    (v_scale / p.optimal_fiber_length, f0 / p.tendon_slack_length),
                    &close,
                    &|_, _| true,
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
                        // (g(h) - g(-h)) / 2h of g(e), the dynamics with one argument moved by e.
                        let central = |h: f64, g: &dyn Fn(f64) -> f64| (g(h) - g(-h)) / (2.0 * h);
                        let d_a = central(ha, &|e| f(a + e, lmt, speed).tendon_force);
                        let d_l = central(hl, &|e| f(a, lmt + e, speed).tendon_force);
                        let d_s = central(hs, &|e| f(a, lmt, speed + e).tendon_force);
                        let dv_l = central(hl, &|e| f(a, lmt + e, speed).fiber_velocity);
                        let dv_s = central(hs, &|e| f(a, lmt, speed + e).fiber_velocity);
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
