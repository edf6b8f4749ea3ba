//! OpenSim 4.6's `Thelen2003Muscle`, reproduced formula for formula so that a plant built on it
//! follows OpenSim's forward dynamics to round-off. The formulas are taken from opensim-core at
//! the 4.6 build (commit 85aaf64, identical in these files to later `main`):
//! `OpenSim/Actuators/Thelen2003Muscle.cpp` (named `Thelen2003Muscle::…` below),
//! `OpenSim/Actuators/MuscleFixedWidthPennationModel.cpp`,
//! `OpenSim/Actuators/MuscleFirstOrderActivationDynamicModel.cpp`,
//! `OpenSim/Simulation/Model/ActivationFiberLengthMuscle.cpp` and `Muscle.cpp`. After Thelen,
//! "Adjustment of muscle mechanics model parameters to simulate dynamic contractions in older
//! adults", J. Biomech. Eng. 125 (2003) 70-77, with Millard's changes.
//!
//! The states are the activation a and the fibre length l_m; the input is the excitation u; the
//! path gives the muscle-tendon length l_mt. Normalised quantities: l̃ = l/l_opt for fibres,
//! l̃_t = l_t/l_s for the tendon, ṽ = v/(v_max l_opt) for fibre velocities (v_max in optimal
//! fibre lengths per second).
//!
//! # Activation (`MuscleFirstOrderActivationDynamicModel::calcDerivative`)
//!
//! ```text
//! â    = clamp(a_min, a, 1)                                         (clampActivation)
//! τ    = τ_act (0.5 + 1.5 â)   if u > â
//!      = τ_deact / (0.5 + 1.5 â) otherwise
//! da/dt = (u - â) / τ
//! ```
//!
//! Only the activation is clamped: OpenSim passes the excitation (the control) through
//! unclamped, so u < a_min drives the state a below a_min (at the constant rate of â = a_min) and
//! u > 1 drives it above 1, while every force uses â. `Thelen2003Muscle::extendFinalizeFromProperties`
//! requires a_min ≥ 0.01.
//!
//! # Pennation at constant thickness (`MuscleFixedWidthPennationModel`)
//!
//! ```text
//! h      = l_opt sin(α_opt)                                         (parallelogram height)
//! l_min  = h / sin(α_max)   if α_max > SignificantReal, else 0.01 l_opt
//! l̂_m   = max(l_min, l_m)                                          (clampFiberLength)
//! α      = asin(h / l̂_m)   if α_opt > ε and l̂_m > l_min and h/l̂_m < sin(α_max)
//!        = α_max            if α_opt > ε otherwise
//!        = 0                if α_opt ≤ ε (non-pennate)
//! l_t    = l_mt - l̂_m cos α                                         (calcTendonLength)
//! ```
//!
//! With OpenSim's default α_max = acos(0.1), cos α ≥ 0.1, which is what keeps the fibre velocity
//! below free of the 90° singularity. For a non-pennate muscle h = 0, so l_min = 0.
//!
//! # Curves (`Thelen2003Muscle::calcfal`, `calcfpe`, `calcfse` and their derivatives)
//!
//! ```text
//! f_l(l̃)  = exp(-(l̃ - 1)² / K_active)
//! f_pe(l̃) = (exp(K_passive (l̃ - 1) / ε_m0) - 1) / (exp(K_passive) - 1)   for l̃ > 1, else 0
//! x = l̃_t - 1,  k_toe = 3,  F_toe = 0.33,
//! ε_toe = 99 ε_t0 e³ / (166 e³ - 67),  k_lin = 0.67 / (ε_t0 - ε_toe)
//! f_se(l̃_t) = k_lin (x - ε_toe) + F_toe                      for x > ε_toe
//!           = F_toe / (e^k_toe - 1) (exp(k_toe x / ε_toe) - 1)  for 0 < x ≤ ε_toe, else 0
//! ```
//!
//! (ε_m0 = `FmaxMuscleStrain`, ε_t0 = `FmaxTendonStrain`.) f_se is C¹ at ε_toe and has a slope
//! kink at x = 0; f_pe has a slope kink at l̃ = 1.
//!
//! # Fibre velocity (`Thelen2003Muscle::calcFiberVelocityInfo`, `calcdlceN`)
//!
//! The fibre is in equilibrium with the tendon, so the active force along the fibre is what the
//! tendon leaves after the passive element; the force-velocity curve is inverted for ṽ:
//!
//! ```text
//! F̃    = f_se(l̃_t) / cos α - f_pe(l̃)        (= â f_l f_v, "afalfv")
//! A    = â f_l,  c = 0.25 + 0.75 â
//! ṽ    = c (F̃ - A) / b,  b = A + F̃ / A_f                          for 0 < F̃ ≤ A (shortening)
//!                        b = (2 + 2/A_f)(A F_len - F̃)/(F_len - 1)  for A < F̃ < θ F_len A
//! ```
//!
//! and outside (F̃ ≤ 0 or F̃ ≥ θ F_len A, θ = `fv_linear_extrap_threshold`) ṽ continues linearly
//! from the branch's end point (F̃₀ = 0 or θ F_len A) with the slope there. Then
//! v_m = ṽ v_max l_opt. ṽ depends on F̃/A only, so it is finite for every state (A ≥ a_min
//! f_l > 0). It does not depend on the path's lengthening speed v_mt: only the tendon's
//! velocity does.
//!
//! **Clamp at the minimum fibre length** (`Thelen2003Muscle::isFiberStateClamped`): when the
//! state l_m ≤ l_min and ṽ ≤ 0, OpenSim sets v_m = 0, f_v = 1 and the active (and total) fibre
//! force to 0, while the tendon force stays F0 f_se(l̃_t). This is a switch of the right-hand
//! side (v_m jumps from a negative value to 0), which an integrator sees as a discontinuity.
//!
//! # Forces (`Thelen2003Muscle::calcMuscleDynamicsInfo`)
//!
//! ```text
//! f_v = F̃ / (â f_l)                           (1 when clamped)
//! F_tendon  = F0 f_se(l̃_t)                    (what computeActuation applies to the bones)
//! F_active  = F0 (â f_l f_v)                  (0 when clamped)
//! F_passive = F0 f_pe(l̃)
//! ```
//!
//! # Partial derivatives
//!
//! [`FiberDynamics`] carries exact derivatives of v_m and of the tendon force with respect to a,
//! l_m and l_mt. At OpenSim's branch points (the curves' pieces, the linear extrapolations, the
//! clamps of a and l_m, the pennation limit) they are the derivatives of the branch taken; where
//! a clamp is active (a outside [a_min, 1], l_m ≤ l_min, the fibre clamped) the clamped variable's
//! derivative is 0.
//!
//! The equilibrium fibre length is in `equilibrium.rs`.

mod equilibrium;

use super::opensim_muscle::{
    clamped_activation, clamped_fiber_length, common_checks, compliant_tendon_force, run_checks,
    significant_real, Check, FirstOrderActivation, FixedWidthPennation, Pennation,
};
use serde::{Deserialize, Serialize};

/// SimTK::Eps, the double-precision machine epsilon.
const EPS: f64 = f64::EPSILON;

/// SimTK::SqrtEps = √ε (2⁻²⁶).
const SQRT_EPS: f64 = 1.490_116_119_384_765_6e-8;

/// The properties of an OpenSim `Thelen2003Muscle`, with OpenSim's names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThelenParameters {
    /// F0 [N] (`max_isometric_force`; OpenSim's default 1000).
    pub max_isometric_force: f64,
    /// l_opt [m] (`optimal_fiber_length`; default 0.1).
    pub optimal_fiber_length: f64,
    /// l_s [m] (`tendon_slack_length`; default 0.2).
    pub tendon_slack_length: f64,
    /// α_opt [rad] (`pennation_angle_at_optimal`; default 0), in [0, π/2).
    pub pennation_angle_at_optimal: f64,
    /// v_max [l_opt/s] (`max_contraction_velocity`; default 10).
    pub max_contraction_velocity: f64,
    /// τ_act [s] (`activation_time_constant`; default 0.015).
    pub activation_time_constant: f64,
    /// τ_deact [s] (`deactivation_time_constant`; default 0.050).
    pub deactivation_time_constant: f64,
    /// ε_t0: tendon strain at F0 (`FmaxTendonStrain`; default 0.04).
    pub fmax_tendon_strain: f64,
    /// ε_m0: passive fibre strain at F0 (`FmaxMuscleStrain`; default 0.6).
    pub fmax_muscle_strain: f64,
    /// Shape of the Gaussian active force-length curve (`KshapeActive`; default 0.45).
    pub kshape_active: f64,
    /// Exponential shape of the passive curve (`KshapePassive`; default 5).
    pub kshape_passive: f64,
    /// A_f, force-velocity shape factor (`Af`; default 0.25).
    pub af: f64,
    /// F_len, maximal normalised lengthening force (`Flen`; default 1.4), > 1.
    pub flen: f64,
    /// θ, the fraction of F_len A beyond which f_v is extrapolated linearly
    /// (`fv_linear_extrap_threshold`; default 0.95), > 1/F_len.
    pub fv_linear_extrap_threshold: f64,
    /// a_min, lower bound of the activation (`minimum_activation`; default 0.01), ≥ 0.01.
    pub minimum_activation: f64,
    /// α_max [rad], the largest pennation angle (`maximum_pennation_angle`; default acos(0.1)),
    /// in [0, π/2].
    pub maximum_pennation_angle: f64,
}

impl ThelenParameters {
    /// OpenSim 4.6's defaults for every property not given (`Thelen2003Muscle::constructProperties`
    /// and `Muscle::constructProperties`).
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
            activation_time_constant: 0.015,
            deactivation_time_constant: 0.050,
            fmax_tendon_strain: 0.04,
            fmax_muscle_strain: 0.6,
            kshape_active: 0.45,
            kshape_passive: 5.0,
            af: 0.25,
            flen: 1.4,
            fv_linear_extrap_threshold: 0.95,
            minimum_activation: 0.01,
            maximum_pennation_angle: 0.1f64.acos(),
        }
    }
}

/// Everything at (a, l_m, l_mt) as OpenSim computes it, with its partial derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FiberDynamics {
    /// dl_m/dt [m/s] (`getFiberVelocity`, the fibre-length state's derivative).
    pub fiber_velocity: f64,
    /// [N] (`getTendonForce`, what acts on the bones).
    pub tendon_force: f64,
    /// [N] (`getActiveFiberForce`, along the fibre).
    pub active_fiber_force: f64,
    /// [N] (`getPassiveFiberForce`, along the fibre).
    pub passive_fiber_force: f64,
    /// cos α of the pennation angle α.
    pub cos_pennation: f64,
    /// sin α.
    pub sin_pennation: f64,
    /// l_t [m] (`getTendonLength`).
    pub tendon_length: f64,
    /// ∂v_m/∂a [m/s].
    pub d_velocity_d_activation: f64,
    /// ∂v_m/∂l_m [1/s].
    pub d_velocity_d_fiber_length: f64,
    /// ∂v_m/∂l_mt [1/s].
    pub d_velocity_d_mt_length: f64,
    /// ∂F_tendon/∂l_m [N/m].
    pub d_force_d_fiber_length: f64,
    /// ∂F_tendon/∂l_mt [N/m].
    pub d_force_d_mt_length: f64,
}

impl FiberDynamics {
    /// The values' bits (velocity, forces, pennation, tendon length), which the values-only
    /// evaluations must reproduce.
    #[cfg(test)]
    pub(crate) fn value_bits(&self) -> [u64; 7] {
        [
            self.fiber_velocity,
            self.tendon_force,
            self.active_fiber_force,
            self.passive_fiber_force,
            self.cos_pennation,
            self.sin_pennation,
            self.tendon_length,
        ]
        .map(f64::to_bits)
    }

    /// The partials' bits.
    #[cfg(test)]
    pub(crate) fn partial_bits(&self) -> [u64; 5] {
        [
            self.d_velocity_d_activation,
            self.d_velocity_d_fiber_length,
            self.d_velocity_d_mt_length,
            self.d_force_d_fiber_length,
            self.d_force_d_mt_length,
        ]
        .map(f64::to_bits)
    }

    /// α [rad] (`getPennationAngle`).
    pub fn pennation_angle(&self) -> f64 {
        self.sin_pennation.atan2(self.cos_pennation)
    }

    /// A fibre that does not move (clamped at its minimum length, or behind a buckled rigid
    /// tendon): no velocity, no fibre force and no velocity partials; the pennation (cos α,
    /// sin α), the tendon's length and force as given, and the force partials 0 until set.
    pub(crate) fn at_rest(
        (cos_pennation, sin_pennation): (f64, f64),
        tendon_length: f64,
        tendon_force: f64,
    ) -> Self {
        Self {
            fiber_velocity: 0.0,
            tendon_force,
            active_fiber_force: 0.0,
            passive_fiber_force: 0.0,
            cos_pennation,
            sin_pennation,
            tendon_length,
            d_velocity_d_activation: 0.0,
            d_velocity_d_fiber_length: 0.0,
            d_velocity_d_mt_length: 0.0,
            d_force_d_fiber_length: 0.0,
            d_force_d_mt_length: 0.0,
        }
    }
}

/// An OpenSim `Thelen2003Muscle` with its constants evaluated once.
#[derive(Debug, Clone, PartialEq)]
pub struct ThelenMuscle {
    parameters: ThelenParameters,
    /// α_opt > SimTK::Eps: the pennation model's angle is computed (else 0).
    pennated: bool,
    /// h = l_opt sin(α_opt) [m].
    height: f64,
    /// sin(α_max).
    max_sin_pennation: f64,
    /// l_min [m].
    min_fiber_length: f64,
    /// l_min cos(α_max) [m].
    min_fiber_length_along_tendon: f64,
    /// ε_toe.
    toe_strain: f64,
    /// k_lin.
    linear_stiffness: f64,
    /// F_toe / (e^k_toe - 1).
    toe_scale: f64,
    /// exp(K_passive) - 1.
    passive_denominator: f64,
}

/// k_toe of the tendon curve.
const TOE_SHAPE: f64 = 3.0;
/// F_toe, the normalised tendon force at the end of the toe region.
const TOE_FORCE: f64 = 33.0 / 100.0;

/// ṽ = c h(F̃/A) and its partials (with respect to â, f_l and F̃) on OpenSim's branches.
#[derive(Debug, Clone, Copy)]
struct NormalisedVelocity {
    value: f64,
    d_activation: f64,
    d_active_length: f64,
    d_force: f64,
}

impl ThelenMuscle {
    /// Checks every parameter (finite, and in the range OpenSim's `extendFinalizeFromProperties`
    /// of the muscle, its pennation and activation models accepts); the error message names the
    /// field and value.
    pub fn new(parameters: ThelenParameters) -> Result<Self, String> {
        let p = &parameters;
        let half_pi = std::f64::consts::FRAC_PI_2;
        let significant = significant_real();
        let specific: [Check; 9] = [
            (
                "fmax_tendon_strain",
                p.fmax_tendon_strain,
                p.fmax_tendon_strain > 0.0,
                "> 0",
            ),
            (
                "fmax_muscle_strain",
                p.fmax_muscle_strain,
                p.fmax_muscle_strain > 0.0,
                "> 0",
            ),
            (
                "kshape_active",
                p.kshape_active,
                p.kshape_active > 0.0,
                "> 0",
            ),
            (
                "kshape_passive",
                p.kshape_passive,
                p.kshape_passive > 0.0,
                "> 0",
            ),
            ("af", p.af, p.af > 0.0, "> 0"),
            ("flen", p.flen, p.flen > 1.0, "> 1"),
            (
                "fv_linear_extrap_threshold",
                p.fv_linear_extrap_threshold,
                p.fv_linear_extrap_threshold > 1.0 / p.flen,
                "> 1/flen",
            ),
            (
                "minimum_activation",
                p.minimum_activation,
                p.minimum_activation >= 0.01 && p.minimum_activation <= 1.0 - significant,
                "in [0.01, 1)",
            ),
            (
                "maximum_pennation_angle",
                p.maximum_pennation_angle,
                p.maximum_pennation_angle >= 0.0 && p.maximum_pennation_angle <= half_pi,
                "in [0, π/2] rad",
            ),
        ];
        let common = common_checks!(p);
        run_checks("Thelen", common.into_iter().chain(specific))?;
        // MuscleFixedWidthPennationModel::extendFinalizeFromProperties.
        let height = p.optimal_fiber_length * p.pennation_angle_at_optimal.sin();
        let max_sin_pennation = p.maximum_pennation_angle.sin();
        let min_fiber_length = if p.maximum_pennation_angle > significant {
            height / max_sin_pennation
        } else {
            p.optimal_fiber_length * 0.01
        };
        let min_fiber_length_along_tendon = min_fiber_length * p.maximum_pennation_angle.cos();
        // Thelen2003Muscle::calcfse's constants, in its order of operations.
        let e0 = p.fmax_tendon_strain;
        let t1 = 3.0f64.exp();
        let toe_strain = (99.0 * e0 * t1) / (166.0 * t1 - 67.0);
        let linear_stiffness = (67.0 / 100.0) * 1.0 / (e0 - toe_strain);
        let toe_scale = TOE_FORCE / (TOE_SHAPE.exp() - 1.0);
        let passive_denominator = p.kshape_passive.exp() - 1.0;
        Ok(Self {
            pennated: p.pennation_angle_at_optimal > EPS,
            height,
            max_sin_pennation,
            min_fiber_length,
            min_fiber_length_along_tendon,
            toe_strain,
            linear_stiffness,
            toe_scale,
            passive_denominator,
            parameters,
        })
    }

    /// The parameters the muscle was built from.
    pub fn parameters(&self) -> &ThelenParameters {
        &self.parameters
    }

    /// The smallest fibre length the pennation model allows [m]
    /// (`MuscleFixedWidthPennationModel::getMinimumFiberLength`): h / sin(α_max), which is 0 for
    /// a non-pennate muscle.
    pub fn minimum_fiber_length(&self) -> f64 {
        self.min_fiber_length
    }

    /// The activation's rate da/dt at excitation u and activation a, and its partial derivative
    /// with respect to a (`MuscleFirstOrderActivationDynamicModel::calcDerivative`). The
    /// activation is clamped to [a_min, 1] as OpenSim clamps it (the partial is 0 outside); the
    /// excitation is used as given, as OpenSim does (it does not clamp controls). At u = â the
    /// rate is 0 and continuous, but its partial jumps (OpenSim takes the deactivation branch
    /// there).
    pub fn activation_rate(&self, excitation: f64, activation: f64) -> (f64, f64) {
        self.activation_model().rate(excitation, activation)
    }

    /// The activation dynamics with this muscle's a_min and time constants.
    pub fn activation_model(&self) -> FirstOrderActivation {
        let p = &self.parameters;
        FirstOrderActivation {
            minimum_activation: p.minimum_activation,
            activation_time_constant: p.activation_time_constant,
            deactivation_time_constant: p.deactivation_time_constant,
        }
    }

    /// `MuscleFixedWidthPennationModel::calcPennationAngle` at a clamped fibre length, with
    /// dα/dl (0 where the angle is constant).
    fn pennation(&self, fiber_length: f64) -> Pennation {
        FixedWidthPennation {
            pennated: self.pennated,
            height: self.height,
            max_sin_pennation: self.max_sin_pennation,
            max_pennation_angle: self.parameters.maximum_pennation_angle,
            min_fiber_length: self.min_fiber_length,
        }
        .angle(fiber_length)
    }

    /// `Thelen2003Muscle::calcfal`.
    fn active_force_length(&self, normalised_length: f64) -> f64 {
        let x = (normalised_length - 1.0) * (normalised_length - 1.0);
        (-x / self.parameters.kshape_active).exp()
    }

    /// `Thelen2003Muscle::calcDfalDlceN`, -2 (l̃ - 1)/k_shape f_l, from the value
    /// f_l = [`Self::active_force_length`] at the same l̃ (OpenSim evaluates its exponential
    /// again).
    fn d_active_force_length(&self, normalised_length: f64, value: f64) -> f64 {
        let t1 = normalised_length - 1.0;
        let t2 = 1.0 / self.parameters.kshape_active;
        -2.0 * t1 * t2 * value
    }

    /// `Thelen2003Muscle::calcfpe` and `calcDfpeDlceN` (one exponential for both).
    fn passive_force_length(&self, normalised_length: f64) -> (f64, f64) {
        if normalised_length > 1.0 {
            let p = &self.parameters;
            let e0 = p.fmax_muscle_strain;
            let kpe = p.kshape_passive;
            let e = (kpe * (normalised_length - 1.0) / e0).exp();
            let force = (e - 1.0) / self.passive_denominator;
            let slope = kpe * (1.0 / e0) * e / self.passive_denominator;
            (force, slope)
        } else {
            (0.0, 0.0)
        }
    }

    /// `Thelen2003Muscle::calcfse` and `calcDfseDtlN`.
    fn tendon_force_length(&self, normalised_length: f64) -> (f64, f64) {
        let x = normalised_length - 1.0;
        let e_toe = self.toe_strain;
        if x > e_toe {
            (
                self.linear_stiffness * (x - e_toe) + TOE_FORCE,
                self.linear_stiffness,
            )
        } else if x > 0.0 {
            let e = (TOE_SHAPE * x / e_toe).exp();
            (
                self.toe_scale * (e - 1.0),
                self.toe_scale * (TOE_SHAPE / e_toe) * e,
            )
        } else {
            (0.0, 0.0)
        }
    }

    /// b and db/dF̃ of Thelen (2003) eq. (7) at F̃ on the side `concentric` (`calcdlceN`).
    fn velocity_denominator(&self, afl: f64, fm: f64, concentric: bool) -> (f64, f64) {
        let p = &self.parameters;
        let (af, flen) = (p.af, p.flen);
        if concentric {
            (afl + fm / af, 1.0 / af)
        } else {
            (
                ((2.0 + 2.0 / af) * (afl * flen - fm)) / (flen - 1.0),
                // OpenSim's (2 + 2/A_f) (-1) / (F_len - 1): negation is exact.
                -(2.0 + 2.0 / af) / (flen - 1.0),
            )
        }
    }

    /// `Thelen2003Muscle::calcdlceN` (the value, in OpenSim's operations) with the partials of
    /// the branch taken. ṽ is homogeneous of degree 0 in (A, F̃) = (â f_l, F̃), so
    /// ∂ṽ/∂A = -(∂ṽ/∂F̃) F̃/A; ∂ṽ/∂F̃ is `calcDdlceDaFalFv`.
    fn normalised_velocity(&self, a: f64, fal: f64, fm: f64) -> NormalisedVelocity {
        let p = &self.parameters;
        let afl = a * fal;
        let asymptote = afl * p.flen;
        let threshold = p.fv_linear_extrap_threshold;
        let c = 0.25 + 0.75 * a;
        let (value, d_force, h) = if fm > 0.0 && fm < asymptote * threshold {
            let (b, db) = self.velocity_denominator(afl, fm, fm <= afl);
            let value = c * (fm - afl) / b;
            let d_force = c * 1.0 / b - (c * (fm - afl) / (b * b)) * db;
            (value, d_force, (fm - afl) / b)
        } else {
            let fm0 = if fm <= 0.0 {
                0.0
            } else {
                threshold * asymptote
            };
            let (b, db) = self.velocity_denominator(afl, fm0, fm <= 0.0);
            let value0 = c * (fm0 - afl) / b;
            let slope = c * 1.0 / b - (c * (fm0 - afl) / (b * b)) * db;
            let value = value0 + slope * (fm - fm0);
            let h = (fm0 - afl) / b + (1.0 / b - ((fm0 - afl) / (b * b)) * db) * (fm - fm0);
            (value, slope, h)
        };
        let d_afl = -d_force * fm / afl;
        NormalisedVelocity {
            value,
            d_activation: 0.75 * h + d_afl * fal,
            d_active_length: d_afl * a,
            d_force,
        }
    }

    /// Everything at (a, l_m, l_mt) as OpenSim's `calcMuscleLengthInfo`,
    /// `calcFiberVelocityInfo` and `calcMuscleDynamicsInfo` compute it, with exact partial
    /// derivatives. The fibre velocity does not depend on the path's lengthening speed.
    pub fn fiber_dynamics(
        &self,
        activation: f64,
        fiber_length: f64,
        muscle_tendon_length: f64,
    ) -> FiberDynamics {
        self.fiber::<true>(activation, fiber_length, muscle_tendon_length)
    }

    /// [`Self::fiber_dynamics`]' values (bit for bit) without its partials (left 0), for an
    /// evaluation that needs only the rates and forces (a Newton iterate's right-hand side).
    pub fn fiber_values(
        &self,
        activation: f64,
        fiber_length: f64,
        muscle_tendon_length: f64,
    ) -> FiberDynamics {
        self.fiber::<false>(activation, fiber_length, muscle_tendon_length)
    }

    /// The fibre at (a, l_m, l_mt), its partials computed where `PARTIALS`.
    pub(crate) fn fiber<const PARTIALS: bool>(
        &self,
        activation: f64,
        fiber_length: f64,
        muscle_tendon_length: f64,
    ) -> FiberDynamics {
        let p = &self.parameters;
        let (lopt, ls, f0) = (
            p.optimal_fiber_length,
            p.tendon_slack_length,
            p.max_isometric_force,
        );
        // Clamps of the two states, and the derivatives of the clamped values.
        let (a, da) = clamped_activation(p.minimum_activation, activation);
        let (lce, dlce) = clamped_fiber_length(self.min_fiber_length, fiber_length);
        // calcMuscleLengthInfo
        let lce_n = lce / lopt;
        let (cos_phi, sin_phi, dphi) = self.pennation(lce).cos_sin_slope();
        let tl = muscle_tendon_length - lce * cos_phi;
        let (fpe, dfpe) = self.passive_force_length(lce_n);
        let fal = self.active_force_length(lce_n);
        // calcFiberVelocityInfo
        let (fse, dfse) = self.tendon_force_length(tl / ls);
        let afalfv = (fse / cos_phi) - fpe;
        let fv = afalfv / (a * fal);
        let v = self.normalised_velocity(a, fal, afalfv);
        let clamped = fiber_length <= self.min_fiber_length && v.value <= 0.0;
        let (fiber_velocity, active_fiber_force) = if clamped {
            (0.0, 0.0)
        } else {
            (
                v.value * p.max_contraction_velocity * lopt,
                (a * fal * fv) * f0,
            )
        };
        let mut out = FiberDynamics::at_rest((cos_phi, sin_phi), tl, fse * f0);
        out.fiber_velocity = fiber_velocity;
        out.active_fiber_force = active_fiber_force;
        out.passive_fiber_force = fpe * f0;
        if !PARTIALS {
            return out;
        }
        let dfal = self.d_active_force_length(lce_n, fal);
        let scale = p.max_contraction_velocity * lopt;
        // ∂l_t/∂l̂ = -(cos α - l̂ sin α dα/dl̂), ∂l_t/∂l_mt = 1.
        let dtl_dlce = lce * sin_phi * dphi - cos_phi;
        let dfse_dtl = dfse / ls;
        out.d_force_d_fiber_length = f0 * dfse_dtl * dtl_dlce * dlce;
        out.d_force_d_mt_length = f0 * dfse_dtl;
        if !clamped {
            // ∂F̃/∂l̂ and ∂F̃/∂l_mt.
            let dfm_dlce = dfse_dtl * dtl_dlce / cos_phi
                + fse * sin_phi * dphi / (cos_phi * cos_phi)
                - dfpe / lopt;
            let dfm_dlmt = dfse_dtl / cos_phi;
            let dv_dlce = v.d_active_length * dfal / lopt + v.d_force * dfm_dlce;
            out.d_velocity_d_activation = scale * v.d_activation * da;
            out.d_velocity_d_fiber_length = scale * dv_dlce * dlce;
            out.d_velocity_d_mt_length = scale * v.d_force * dfm_dlmt;
        }
        out
    }

    /// The tendon force f_T [N] and ∂f_T/∂l_m at (l_m, l_mt), as [`Self::fiber_dynamics`]
    /// gives them (bit for bit), without the fibre velocity: the tendon force depends on the
    /// fibre only through its length.
    pub fn tendon_force(&self, fiber_length: f64, muscle_tendon_length: f64) -> (f64, f64) {
        let p = &self.parameters;
        compliant_tendon_force(
            p.max_isometric_force,
            p.tendon_slack_length,
            self.min_fiber_length,
            |l| self.pennation(l),
            |l| self.tendon_force_length(l),
            fiber_length,
            muscle_tendon_length,
        )
    }

    /// `Thelen2003Muscle::calcfvInv`: f_v such that ṽ(â, f_l, â f_l f_v) = ṽ_target, by Newton's
    /// method from f_v = 1 (tolerance `tolerance` on ṽ, at most 100 steps), floored at 0.
    fn inverse_force_velocity(
        &self,
        a: f64,
        fal: f64,
        target: f64,
        tolerance: f64,
    ) -> Result<f64, String> {
        let significant = significant_real();
        let mut ferr: f64 = 1.0;
        let mut iterations = 0;
        let mut afalfv = 1.0 * a * fal;
        while ferr.abs() >= tolerance && iterations < 100 {
            let v = self.normalised_velocity(a, fal, afalfv);
            ferr = v.value - target;
            if v.d_force.abs() > significant {
                afalfv += -ferr / v.d_force;
            }
            iterations += 1;
        }
        if ferr.abs() < tolerance {
            Ok(0.0f64.max(afalfv / (a * fal)))
        } else {
            Err(format!(
                "the solver for the force-velocity multiplier failed to converge \
                 (activation {a}, force-length multiplier {fal})"
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::muscle::opensim_muscle::test_support::check_length_partials;

    /// arm26's TRIlong (pennate, the file's non-default curve constants).
    fn tri_long() -> ThelenMuscle {
        let mut p = ThelenParameters::with_defaults(798.52, 0.134, 0.143, 0.20943951);
        p.fmax_tendon_strain = 0.033;
        p.kshape_active = 0.5;
        p.kshape_passive = 4.0;
        p.af = 0.3;
        p.flen = 1.8;
        p.activation_time_constant = 0.01;
        p.deactivation_time_constant = 0.04;
        ThelenMuscle::new(p).unwrap()
    }

    /// A non-pennate muscle with OpenSim's default constants.
    fn plain() -> ThelenMuscle {
        ThelenMuscle::new(ThelenParameters::with_defaults(624.3, 0.1138, 0.2723, 0.0)).unwrap()
    }

    fn close(analytic: f64, numeric: f64, scale: f64, what: &str) {
        let err = (analytic - numeric).abs();
        assert!(
            err <= 1e-6 * scale.max(analytic.abs()),
            "{what}: analytic {analytic}, central difference {numeric}, error {err}"
        );
    }

    #[test]
    fn defaults_are_opensims() {
        let p = ThelenParameters::with_defaults(1000.0, 0.1, 0.2, 0.0);
        assert_eq!(p.max_contraction_velocity, 10.0);
        assert_eq!(p.activation_time_constant, 0.015);
        assert_eq!(p.deactivation_time_constant, 0.05);
        assert_eq!(p.fmax_tendon_strain, 0.04);
        assert_eq!(p.fmax_muscle_strain, 0.6);
        assert_eq!(p.kshape_active, 0.45);
        assert_eq!(p.kshape_passive, 5.0);
        assert_eq!(p.af, 0.25);
        assert_eq!(p.flen, 1.4);
        assert_eq!(p.fv_linear_extrap_threshold, 0.95);
        assert_eq!(p.minimum_activation, 0.01);
        // OpenSim 4.6 prints acos(0.1) as 1.4706289056333368.
        assert_eq!(p.maximum_pennation_angle, 1.4706289056333368);
        let m = ThelenMuscle::new(p).unwrap();
        assert_eq!(m.minimum_fiber_length(), 0.0);
        let pennate = tri_long();
        let expected = 0.134 * 0.20943951f64.sin() / 0.1f64.acos().sin();
        assert!((pennate.minimum_fiber_length() - expected).abs() < 1e-15);
    }

    #[test]
    fn invalid_parameters_are_named() {
        let mut p = ThelenParameters::with_defaults(1000.0, 0.1, 0.2, 0.0);
        p.flen = 0.9;
        let e = ThelenMuscle::new(p.clone()).unwrap_err();
        assert!(e.contains("flen") && e.contains("0.9"), "{e}");
        p.flen = 1.4;
        p.minimum_activation = 0.001;
        let e = ThelenMuscle::new(p.clone()).unwrap_err();
        assert!(e.contains("minimum_activation"), "{e}");
        p.minimum_activation = 0.01;
        p.optimal_fiber_length = f64::NAN;
        let e = ThelenMuscle::new(p).unwrap_err();
        assert!(
            e.contains("optimal_fiber_length") && e.contains("NaN"),
            "{e}"
        );
    }

    #[test]
    fn tendon_curve_is_continuous_and_c1_at_the_toe() {
        let m = tri_long();
        let x = 1.0 + m.toe_strain;
        let (below, slope_below) = m.tendon_force_length(x - 1e-12);
        let (above, slope_above) = m.tendon_force_length(x + 1e-12);
        assert!((below - TOE_FORCE).abs() < 1e-9 && (above - TOE_FORCE).abs() < 1e-9);
        assert!((slope_below - slope_above).abs() < 1e-6 * slope_above);
        // F0 at the strain FmaxTendonStrain.
        let (f, _) = m.tendon_force_length(1.0 + m.parameters.fmax_tendon_strain);
        assert!((f - 1.0).abs() < 1e-12, "{f}");
    }

    #[test]
    fn activation_rate_and_its_partial() {
        let m = tri_long();
        for &u in &[0.0, 0.005, 0.2, 0.6, 1.0, 1.3] {
            for &a in &[0.003, 0.01, 0.05, 0.3, 0.7, 0.99, 1.0, 1.2] {
                let (rate, d) = m.activation_rate(u, a);
                let p = &m.parameters;
                let ac = a.clamp(p.minimum_activation, 1.0);
                let tau = if u > ac {
                    p.activation_time_constant * (0.5 + 1.5 * ac)
                } else {
                    p.deactivation_time_constant / (0.5 + 1.5 * ac)
                };
                assert_eq!(rate, (u - ac) / tau);
                if a < p.minimum_activation || a > 1.0 {
                    assert_eq!(d, 0.0);
                } else if (u - a).abs() > 1e-3 && a + 1e-6 <= 1.0 && a - 1e-6 >= 0.01 {
                    let step = 1e-6;
                    let numeric = (m.activation_rate(u, a + step).0
                        - m.activation_rate(u, a - step).0)
                        / (2.0 * step);
                    close(d, numeric, 1.0, &format!("d rate / da at u {u}, a {a}"));
                }
            }
        }
    }

    /// The states of the partial-derivative checks: shortening, isometric, lengthening, the
    /// extrapolated regions, slack and stretched tendons.
    fn sample_points(m: &ThelenMuscle) -> Vec<(f64, f64, f64)> {
        let p = &m.parameters;
        let mut points = Vec::new();
        for &a in &[0.01, 0.02, 0.1, 0.35, 0.8, 1.0] {
            for &lm_n in &[0.55, 0.8, 1.0, 1.15, 1.4] {
                let lm = lm_n * p.optimal_fiber_length;
                let phi = m.pennation(lm).angle();
                for &strain in &[0.003, 0.01, 0.02, 0.03, 0.04, 0.06] {
                    let lmt = lm * phi.cos() + p.tendon_slack_length * (1.0 + strain);
                    points.push((a, lm, lmt));
                }
            }
        }
        points
    }

    #[test]
    fn partial_derivatives_match_central_differences() {
        for m in [tri_long(), plain()] {
            let mut regions = [0usize; 4];
            for (a, lm, lmt) in sample_points(&m) {
                let d = m.fiber_dynamics(a, lm, lmt);
                let fm = d.tendon_force / d.cos_pennation - d.passive_fiber_force;
                let afl = m.parameters.max_isometric_force
                    * a.max(0.01)
                    * m.active_force_length(lm / m.parameters.optimal_fiber_length);
                let region = if fm <= 0.0 {
                    0
                } else if fm <= afl {
                    1
                } else if fm < afl * m.parameters.flen * m.parameters.fv_linear_extrap_threshold {
                    2
                } else {
                    3
                };
                regions[region] += 1;
                let h_a = 1e-7;
                let h_l = 1e-8;
                let at = |a: f64, lm: f64, lmt: f64| m.fiber_dynamics(a, lm, lmt);
                // Skip differences that straddle a branch point.
                let same = |x: &FiberDynamics, y: &FiberDynamics| {
                    (x.d_velocity_d_fiber_length - y.d_velocity_d_fiber_length).abs()
                        <= 1e-3 * x.d_velocity_d_fiber_length.abs().max(1.0)
                        && (x.d_force_d_fiber_length - y.d_force_d_fiber_length).abs()
                            <= 1e-3 * x.d_force_d_fiber_length.abs().max(1.0)
                };
                let v_scale =
                    m.parameters.max_contraction_velocity * m.parameters.optimal_fiber_length;
                let f0 = m.parameters.max_isometric_force;
                if a > 0.01 + h_a && a < 1.0 - h_a {
                    let (p, q) = (at(a + h_a, lm, lmt), at(a - h_a, lm, lmt));
                    close(
                        d.d_velocity_d_activation,
                        (p.fiber_velocity - q.fiber_velocity) / (2.0 * h_a),
                        v_scale,
                        &format!("dv/da at {a} {lm} {lmt}"),
                    );
                }
                check_length_partials(
                    &d,
                    &at,
                    (a, lm, lmt),
                    h_l,
                    (
                        v_scale / m.parameters.optimal_fiber_length,
                        f0 / m.parameters.tendon_slack_length,
                    ),
                    &close,
                    &same,
                );
            }
            // Every branch of the force-velocity inverse was visited.
            assert!(regions.iter().all(|&n| n > 0), "regions {regions:?}");
        }
    }

    /// `fiber_values` is `fiber_dynamics` without the partials, bit for bit, on every branch
    /// (the sample points visit each region of the force-velocity inverse) and clamped.
    #[test]
    fn the_values_are_those_of_the_whole_fibre() {
        for m in [tri_long(), plain()] {
            let lmin = m.minimum_fiber_length();
            let ls = m.parameters.tendon_slack_length;
            let clamped = [
                (0.5, 0.9 * lmin, 0.9 * lmin * 0.1 + ls),
                (0.01, 0.9 * lmin, lmin * 0.1 + ls * 1.05),
                (0.0, m.parameters.optimal_fiber_length, 0.1 + ls),
            ];
            for (a, lm, lmt) in sample_points(&m).into_iter().chain(clamped) {
                let (whole, only) = (m.fiber_dynamics(a, lm, lmt), m.fiber_values(a, lm, lmt));
                assert_eq!(only.value_bits(), whole.value_bits(), "at {a} {lm} {lmt}");
                assert_eq!(only.partial_bits(), [0.0f64.to_bits(); 5]);
            }
        }
    }

    #[test]
    fn clamps_zero_the_partials() {
        let m = tri_long();
        let p = m.parameters.clone();
        let lm = p.optimal_fiber_length;
        let lmt = lm * m.pennation(lm).cos + p.tendon_slack_length * 1.02;
        for a in [0.0, 0.005, 1.2] {
            let d = m.fiber_dynamics(a, lm, lmt);
            assert_eq!(d.d_velocity_d_activation, 0.0);
            let clamped = m.fiber_dynamics(a.clamp(0.01, 1.0), lm, lmt);
            assert_eq!(d.fiber_velocity, clamped.fiber_velocity);
        }
        // Below the minimum fibre length with a shortening fibre: v = 0, no active force.
        let lmin = m.minimum_fiber_length();
        let short = m.fiber_dynamics(0.5, 0.9 * lmin, 0.9 * lmin * 0.1 + p.tendon_slack_length);
        assert_eq!(short.fiber_velocity, 0.0);
        assert_eq!(short.active_fiber_force, 0.0);
        let max = p.maximum_pennation_angle;
        assert_eq!(short.cos_pennation, max.cos());
        assert_eq!(short.sin_pennation, max.sin());
        assert!((short.pennation_angle() - max).abs() < 1e-15);
        // Below the minimum with a lengthening fibre (stretched tendon): not clamped, but the
        // fibre-length partials are 0 because the clamped length does not move.
        let long = m.fiber_dynamics(0.01, 0.9 * lmin, lmin * 0.1 + p.tendon_slack_length * 1.05);
        assert!(long.fiber_velocity > 0.0);
        assert_eq!(long.d_velocity_d_fiber_length, 0.0);
        assert_eq!(long.d_force_d_fiber_length, 0.0);
        assert!(long.d_velocity_d_mt_length > 0.0);
    }

    #[test]
    fn equilibrium_has_zero_fiber_velocity() {
        for m in [tri_long(), plain()] {
            let p = m.parameters.clone();
            for &a in &[0.0, 0.01, 0.05, 0.3, 0.7, 1.0] {
                for &stretch in &[0.9, 1.0, 1.1, 1.25] {
                    let lmt = (p.optimal_fiber_length + p.tendon_slack_length) * stretch;
                    let lm = m.equilibrium_fiber_length(a, lmt).unwrap();
                    let d = m.fiber_dynamics(a, lm, lmt);
                    // Force balance to OpenSim's tolerance 1e-8 F0; the velocity to match.
                    let fm = (a.clamp(0.01, 1.0)
                        * m.active_force_length(lm / p.optimal_fiber_length)
                        + d.passive_fiber_force / p.max_isometric_force)
                        * p.max_isometric_force
                        * d.cos_pennation;
                    assert!(
                        (fm - d.tendon_force).abs() < 1e-8 * p.max_isometric_force,
                        "a {a}, l_mt {lmt}: force error {}",
                        fm - d.tendon_force
                    );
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
