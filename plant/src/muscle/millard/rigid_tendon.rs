//! The rigid tendon (`ignore_tendon_compliance = true`).
//!
//! No fibre-length state: the fibre length follows from the path length, its velocity from the
//! path's lengthening speed, and the tendon force is the fibre's along the tendon
//! ([`RigidTendonDynamics`], [`MillardMuscle::rigid_tendon_dynamics`]); `computeFiberEquilibrium`
//! has nothing to solve. The same file, `calcMuscleLengthInfo`, `calcFiberVelocityInfo` and
//! `calcMuscleDynamicsInfo` under `get_ignore_tendon_compliance()`, and in
//! `extendFinalizeFromProperties` the classic model's adjustments guarded by
//! `!get_ignore_tendon_compliance() && !use_fiber_damping` (a rigid tendon takes the damped
//! model's: f_L's minimum 0, f_V's end slopes at most 0, a_min may be 0).

use super::{FiberDynamics, MillardMuscle};
use crate::muscle::opensim_muscle::{clamped_activation, significant_real};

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

impl MillardMuscle {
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
        let (lopt, ls, f0, vmax) = self.scales();
        let (a, da) = clamped_activation(self.minimum_activation, activation);
        // calcMuscleLengthInfo
        let (lce, dlce_dlmt) = self.rigid_tendon_fiber_length(muscle_tendon_length);
        let lce_n = lce / lopt;
        let (cos_phi, sin_phi, dphi) = self.pennation(lce).cos_sin_slope();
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
        let still =
            |tendon_force: f64| FiberDynamics::at_rest((cos_phi, sin_phi), tl, tendon_force);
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
}
