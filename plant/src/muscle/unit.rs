//! One muscle-tendon unit: activation (4), Hill muscle (3), (5), (6) with its passive element,
//! second-order tendon (7)-(8) and its path over the joint.
//!
//! The fibre and tendon are in series along the path, so with the joint state (α, ω):
//!
//! ```text
//! l_CE = l_MT(α) - l_T
//! v_CE = v_T - (dl_MT/dα) ω = v_T + r(α) ω        (shortening positive, see [`super::contractile`])
//! F    = F_max (FL(l_CE) FV(v_CE) q + F_PE_max F_PE(l_CE / l_CE_opt))        (3)
//! ```
//!
//! The muscle force `F` pulls on the tendon (8) and, as in eq. (2), acts on the joint with the
//! moment arm r.

use serde::{Deserialize, Serialize};

use super::activation::ActivationDynamics;
use super::contractile::ContractileElement;
use super::passive::{PassiveCurve, PassiveElement};
use super::path::{JointSide, MusclePath, PathKinematics};
use super::tendon::Tendon;
use crate::error::{check_parameter, FieldName, PlantError};

/// All parameters of one muscle-tendon unit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MuscleTendonParameters {
    /// τ_act, β of eq. (4).
    pub activation: ActivationDynamics,
    /// F_max, l_CE_opt, c of eqs. (3), (5).
    pub contractile: ContractileElement,
    /// F_PE_max and the passive curve.
    pub passive: PassiveElement,
    /// l_T_slack, k_T, s_T, z_T of eq. (8).
    pub tendon: Tendon,
    /// d_prox, d_dist and the fixed path length.
    pub path: MusclePath,
}

impl MuscleTendonParameters {
    /// Table 2's muscle on the given side, with the documented gap choices.
    pub fn table_2(side: JointSide) -> Self {
        let contractile = ContractileElement::default();
        let tendon = Tendon::default();
        Self {
            activation: ActivationDynamics::default(),
            contractile,
            passive: PassiveElement::default(),
            tendon,
            path: MusclePath::with_optimal_length_at_right_angle(
                side,
                contractile.optimal_fibre_length,
                tendon.slack_length,
            ),
        }
    }

    /// Checks every field; `prefix` names the muscle in the error (e.g. `flexor`).
    pub fn validate(&self, prefix: &str) -> Result<(), PlantError> {
        // Named lazily: the name is only formatted for an error.
        let n = |field: &'static str| FieldName { prefix, field };
        let a = &self.activation;
        check_parameter(
            n("activation.activation_time_constant"),
            a.activation_time_constant,
            a.activation_time_constant > 0.0,
            "a time constant > 0 s",
        )?;
        check_parameter(
            n("activation.deactivation_ratio"),
            a.deactivation_ratio,
            a.deactivation_ratio > 0.0,
            "a ratio > 0",
        )?;
        let c = &self.contractile;
        check_parameter(
            n("contractile.max_isometric_force"),
            c.max_isometric_force,
            c.max_isometric_force > 0.0,
            "a force > 0 N",
        )?;
        check_parameter(
            n("contractile.optimal_fibre_length"),
            c.optimal_fibre_length,
            c.optimal_fibre_length > 0.0,
            "a length > 0 m",
        )?;
        check_parameter(
            n("contractile.force_length_shape"),
            c.force_length_shape,
            c.force_length_shape < 0.0,
            "a negative curvature (FL peaks at the optimal length)",
        )?;
        let p = &self.passive;
        check_parameter(
            n("passive.max_force_ratio"),
            p.max_force_ratio,
            p.max_force_ratio >= 0.0,
            "a ratio >= 0",
        )?;
        check_parameter(
            n("passive.strain_at_unit_force"),
            p.strain_at_unit_force,
            p.strain_at_unit_force > 0.0,
            "a strain > 0",
        )?;
        check_parameter(
            n("passive.shape_factor"),
            p.shape_factor,
            p.shape_factor > 0.0,
            "a shape factor > 0",
        )?;
        check_parameter(
            n("passive.smoothing_strain"),
            p.smoothing_strain,
            p.smoothing_strain > 0.0,
            "a strain width > 0",
        )?;
        let t = &self.tendon;
        check_parameter(
            n("tendon.slack_length"),
            t.slack_length,
            t.slack_length > 0.0,
            "a length > 0 m",
        )?;
        check_parameter(
            n("tendon.stiffness"),
            t.stiffness,
            t.stiffness > 0.0,
            "a stiffness > 0 N/m",
        )?;
        check_parameter(
            n("tendon.damping"),
            t.damping,
            t.damping >= 0.0,
            "a damping >= 0 N s/m",
        )?;
        check_parameter(
            n("tendon.inertia"),
            t.inertia,
            t.inertia > 0.0,
            "an inertial coefficient > 0 N s²/m",
        )?;
        let g = &self.path;
        check_parameter(
            n("path.origin_distance"),
            g.origin_distance,
            g.origin_distance > 0.0,
            "a distance > 0 m",
        )?;
        check_parameter(
            n("path.insertion_distance"),
            g.insertion_distance,
            g.insertion_distance > 0.0 && g.insertion_distance != g.origin_distance,
            "a distance > 0 m, different from path.origin_distance (else the path \
             passes through the joint axis)",
        )?;
        check_parameter(
            n("path.fixed_length"),
            g.fixed_length,
            g.fixed_length >= 0.0,
            "a length >= 0 m",
        )?;
        // The slack-tendon fibre length is monotone in α, so its extremes sit at α = 0 and π.
        let half_width = c.positive_force_half_width();
        for alpha in [0.0, std::f64::consts::PI] {
            let fibre = g.kinematics(alpha).length - t.slack_length;
            let stretch = fibre / c.optimal_fibre_length - 1.0;
            check_parameter(
                n("path.fixed_length"),
                g.fixed_length,
                stretch.abs() < half_width,
                &format!(
                    "a path whose slack-tendon fibre length stays where FL > 0, i.e. within \
                     (1 ± {half_width:.3}) l_CE_opt over 0 <= α <= π (at α = {alpha:.3} it is \
                     {:.3} l_CE_opt)",
                    1.0 + stretch
                ),
            )?;
        }
        Ok(())
    }

    /// F of eq. (3) and the signed moment arm r at joint angle α.
    pub fn force_and_moment_arm(&self, angle: f64, state: MuscleTendonState) -> (f64, f64) {
        self.passive_curve()
            .force_and_moment_arm(self, JointTrig::of(angle), state)
    }

    /// Kinematics, force and its partials at joint angle α.
    pub fn evaluate(&self, angle: f64, state: MuscleTendonState) -> MuscleTendonEvaluation {
        self.passive_curve()
            .evaluate(self, JointTrig::of(angle), state)
    }

    /// This unit's passive curve with its constants evaluated.
    pub fn passive_curve(&self) -> MuscleTendonCurves {
        MuscleTendonCurves {
            passive: self.passive.curve(),
        }
    }
}

/// What one unit's force depends on besides the joint angle (which enters as [`JointTrig`]):
/// the joint's angular velocity, the unit's activation and its tendon's length and velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MuscleTendonState {
    /// ω [rad/s].
    pub angular_velocity: f64,
    /// q [1].
    pub activation: f64,
    /// l_T [m].
    pub tendon_length: f64,
    /// v_T [m/s].
    pub tendon_velocity: f64,
}

/// sin α and cos α of the joint angle, shared by every muscle of the joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointTrig {
    pub sin: f64,
    pub cos: f64,
}

impl JointTrig {
    /// sin α and cos α of `angle`.
    pub fn of(angle: f64) -> Self {
        let (sin, cos) = angle.sin_cos();
        Self { sin, cos }
    }
}

/// Where the fibre is along the path at one joint state: what both the force and its partials
/// start from.
struct FibreState {
    path: PathKinematics,
    /// l_CE = l_MT(α) - l_T [m].
    fibre_length: f64,
    /// v_CE = v_T + r(α) ω [m/s].
    shortening_velocity: f64,
    /// FL(l_CE) [1].
    force_length: f64,
    /// FV(v_CE) [1].
    force_velocity: f64,
    /// l_CE / l_CE_opt [1].
    normalised_length: f64,
}

impl FibreState {
    fn new(unit: &MuscleTendonParameters, trig: JointTrig, state: &MuscleTendonState) -> Self {
        let path = unit.path.kinematics_from_trig(trig.sin, trig.cos);
        let fibre_length = path.length - state.tendon_length;
        let shortening_velocity = state.tendon_velocity + path.moment_arm * state.angular_velocity;
        let ce = &unit.contractile;
        Self {
            path,
            fibre_length,
            shortening_velocity,
            force_length: ce.force_length(fibre_length),
            force_velocity: ContractileElement::force_velocity(shortening_velocity),
            normalised_length: fibre_length / ce.optimal_fibre_length,
        }
    }
}

/// The constants of a unit's curves that depend only on its parameters, evaluated once (a
/// plant keeps one per muscle), and the hot evaluations that use them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MuscleTendonCurves {
    passive: PassiveCurve,
}

impl MuscleTendonCurves {
    /// F of eq. (3) and the signed moment arm r: what the right-hand side needs, without the
    /// partials of [`Self::evaluate`].
    pub fn force_and_moment_arm(
        &self,
        unit: &MuscleTendonParameters,
        trig: JointTrig,
        state: MuscleTendonState,
    ) -> (f64, f64) {
        let fibre = FibreState::new(unit, trig, &state);
        let activation = state.activation;
        let (fl, fv) = (fibre.force_length, fibre.force_velocity);
        let passive = self.passive.force(fibre.normalised_length);
        let force = unit.contractile.max_isometric_force
            * (fl * fv * activation + unit.passive.max_force_ratio * passive);
        (force, fibre.path.moment_arm)
    }

    /// Kinematics, force and its partials.
    pub fn evaluate(
        &self,
        unit: &MuscleTendonParameters,
        trig: JointTrig,
        state: MuscleTendonState,
    ) -> MuscleTendonEvaluation {
        let FibreState {
            path,
            fibre_length,
            shortening_velocity,
            force_length: fl,
            force_velocity: fv,
            normalised_length,
        } = FibreState::new(unit, trig, &state);
        let activation = state.activation;
        let ce = &unit.contractile;
        let f_max = ce.max_isometric_force;
        let passive_ratio = unit.passive.max_force_ratio;
        let (passive, passive_slope) = self.passive.force_and_slope(normalised_length);
        let force = f_max * (fl * fv * activation + passive_ratio * passive);
        MuscleTendonEvaluation {
            path_length: path.length,
            moment_arm: path.moment_arm,
            d_moment_arm: path.d_moment_arm,
            fibre_length,
            shortening_velocity,
            force,
            d_force_d_activation: f_max * fl * fv,
            d_force_d_fibre_length: f_max
                * (ce.d_force_length(fibre_length) * fv * activation
                    + passive_ratio * passive_slope / ce.optimal_fibre_length),
            d_force_d_shortening_velocity: f_max
                * fl
                * ContractileElement::d_force_velocity(shortening_velocity)
                * activation,
        }
    }
}

/// Kinematics, force and force partials of one unit at one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MuscleTendonEvaluation {
    /// l_MT [m].
    pub path_length: f64,
    /// r = -dl_MT/dα [m], flexor positive.
    pub moment_arm: f64,
    /// dr/dα [m/rad].
    pub d_moment_arm: f64,
    /// l_CE [m].
    pub fibre_length: f64,
    /// v_CE [m/s], shortening positive.
    pub shortening_velocity: f64,
    /// F of eq. (3) [N].
    pub force: f64,
    /// ∂F/∂q [N].
    pub d_force_d_activation: f64,
    /// ∂F/∂l_CE [N/m].
    pub d_force_d_fibre_length: f64,
    /// ∂F/∂v_CE [N s/m].
    pub d_force_d_shortening_velocity: f64,
}
