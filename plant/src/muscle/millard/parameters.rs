//! The properties of an OpenSim `Millard2012EquilibriumMuscle` and of its curves, with OpenSim's
//! names and defaults.

use serde::{Deserialize, Serialize};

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

impl FiberForceLengthCurveParameters {
    /// (k_low, k_iso, curviness): as given, or when all three are empty OpenSim's fitted
    /// (0.2, 2/(ε_iso - ε_0), 0.75).
    pub(super) fn stiffnesses_and_curviness(&self) -> Result<(f64, f64, f64), String> {
        match (
            self.stiffness_at_low_force,
            self.stiffness_at_one_norm_force,
            self.curviness,
        ) {
            (Some(l), Some(k), Some(c)) => Ok((l, k, c)),
            (None, None, None) => Ok((
                0.2,
                2.0 / (self.strain_at_one_norm_force - self.strain_at_zero_force),
                0.75,
            )),
            _ => Err("FiberForceLengthCurve: stiffness_at_low_force, \
                      stiffness_at_one_norm_force and curviness must all be set or all \
                      be empty"
                .into()),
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

impl TendonForceLengthCurveParameters {
    /// (k_iso, F_toe, curviness): as given, or when all three are empty OpenSim's fitted
    /// (1.375/ε_iso, 2/3, 0.5).
    pub(super) fn stiffness_toe_force_and_curviness(&self) -> Result<(f64, f64, f64), String> {
        match (
            self.stiffness_at_one_norm_force,
            self.norm_force_at_toe_end,
            self.curviness,
        ) {
            (Some(k), Some(f), Some(c)) => Ok((k, f, c)),
            (None, None, None) => Ok((1.375 / self.strain_at_one_norm_force, 2.0 / 3.0, 0.5)),
            _ => Err("TendonForceLengthCurve: stiffness_at_one_norm_force, \
                      norm_force_at_toe_end and curviness must all be set or all be empty"
                .into()),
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
    /// ([`MillardMuscle::rigid_tendon_dynamics`](super::MillardMuscle::rigid_tendon_dynamics)),
    /// without a fibre-length state.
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
