//! The muscle classes the arm plant simulates, behind one set of calls: OpenSim 4.6's
//! `Thelen2003Muscle` ([`crate::muscle::thelen`]) and `Millard2012EquilibriumMuscle`
//! ([`crate::muscle::millard`]), each with a fibre-length state and a compliant tendon, and
//! Millard's rigid tendon (`ignore_tendon_compliance`), whose fibre length follows the path.
//!
//! **Rigid tendon in the plant's state.** OpenSim gives a rigid-tendon muscle no fibre-length
//! state. The plant keeps the slot (x = [q, q̇, a, l_m] for every muscle, one layout for the
//! integrator, the FMU's variables and the controllers) with l̇_m = v_m, OpenSim's fibre velocity
//! (l̇_mt cos α, 0 while the tendon buckles or the fibre is clamped), which is the time derivative
//! of the kinematic fibre length l_m(l_mt): started there ([`ArmMuscle::equilibrium_fiber_length`])
//! the slot tracks it to the integrator's tolerance. Nothing reads the slot back: the force is
//! computed from l_mt, l̇_mt and a ([`ArmMuscle::muscle_dynamics`]).

use crate::muscle::millard::MillardMuscle;
use crate::muscle::thelen::{FiberDynamics, ThelenMuscle};
use crate::muscle::ActivationRate;

/// The partials a rigid tendon adds to [`FiberDynamics`]': its tendon force depends on the
/// activation and on the path's lengthening speed directly (all zero for a compliant tendon,
/// whose force depends on them only through the fibre-length state).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DirectPartials {
    /// ∂F_tendon/∂a [N].
    pub d_force_d_activation: f64,
    /// ∂F_tendon/∂l̇_mt [N s/m].
    pub d_force_d_lengthening_speed: f64,
    /// ∂v_m/∂l̇_mt.
    pub d_velocity_d_lengthening_speed: f64,
}

/// A muscle's fibre dynamics with the partials a rigid tendon adds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MuscleDynamics {
    pub fiber: FiberDynamics,
    pub direct: DirectPartials,
}

/// One muscle of the plant.
#[derive(Debug, Clone)]
pub enum ArmMuscle {
    Thelen(ThelenMuscle),
    Millard(Box<MillardMuscle>),
}

impl ArmMuscle {
    /// ȧ and ∂ȧ/∂a at excitation u and activation a.
    pub fn activation_rate(&self, excitation: f64, activation: f64) -> (f64, f64) {
        match self {
            ArmMuscle::Thelen(m) => m.activation_rate(excitation, activation),
            ArmMuscle::Millard(m) => m.activation_rate(excitation, activation),
        }
    }

    /// ȧ with its partials with respect to a and u.
    pub fn activation_rate_partials(&self, excitation: f64, activation: f64) -> ActivationRate {
        match self {
            ArmMuscle::Thelen(m) => m.activation_model().rate_partials(excitation, activation),
            ArmMuscle::Millard(m) => m.activation_model().rate_partials(excitation, activation),
        }
    }

    /// Whether the tendon is rigid (a Millard muscle with `ignore_tendon_compliance`).
    pub fn is_rigid_tendon(&self) -> bool {
        matches!(self, ArmMuscle::Millard(m) if m.is_rigid_tendon())
    }

    /// Fibre velocity, tendon force and their partials at (a, l_m, l_mt, l̇_mt): for a compliant
    /// tendon [`ArmMuscle::fiber_dynamics`] (the speed unused), for a rigid one
    /// [`MillardMuscle::rigid_tendon_dynamics`] (l_m unused).
    pub fn muscle_dynamics(
        &self,
        activation: f64,
        fiber_length: f64,
        muscle_tendon_length: f64,
        lengthening_speed: f64,
    ) -> MuscleDynamics {
        self.dynamics::<true>(
            activation,
            fiber_length,
            muscle_tendon_length,
            lengthening_speed,
        )
    }

    /// [`ArmMuscle::muscle_dynamics`]' rates and forces (bit for bit) where the partials are
    /// not needed: a compliant tendon's are left 0 (a rigid tendon's computed).
    pub fn muscle_values(
        &self,
        activation: f64,
        fiber_length: f64,
        muscle_tendon_length: f64,
        lengthening_speed: f64,
    ) -> MuscleDynamics {
        self.dynamics::<false>(
            activation,
            fiber_length,
            muscle_tendon_length,
            lengthening_speed,
        )
    }

    /// The muscle's dynamics, a compliant tendon's partials computed where `PARTIALS`.
    pub(super) fn dynamics<const PARTIALS: bool>(
        &self,
        activation: f64,
        fiber_length: f64,
        muscle_tendon_length: f64,
        lengthening_speed: f64,
    ) -> MuscleDynamics {
        match self {
            ArmMuscle::Millard(m) if m.is_rigid_tendon() => {
                let r =
                    m.rigid_tendon_dynamics(activation, muscle_tendon_length, lengthening_speed);
                MuscleDynamics {
                    fiber: r.dynamics,
                    direct: DirectPartials {
                        d_force_d_activation: r.d_force_d_activation,
                        d_force_d_lengthening_speed: r.d_force_d_lengthening_speed,
                        d_velocity_d_lengthening_speed: r.d_velocity_d_lengthening_speed,
                    },
                }
            }
            _ => MuscleDynamics {
                fiber: self.fiber::<PARTIALS>(activation, fiber_length, muscle_tendon_length),
                direct: DirectPartials::default(),
            },
        }
    }

    /// Fibre velocity, tendon force and their partials at (a, l_m, l_mt). For a rigid tendon
    /// this is the path at rest (l̇_mt = 0; [`ArmMuscle::muscle_dynamics`] takes the speed).
    pub fn fiber_dynamics(
        &self,
        activation: f64,
        fiber_length: f64,
        muscle_tendon_length: f64,
    ) -> FiberDynamics {
        self.fiber::<true>(activation, fiber_length, muscle_tendon_length)
    }

    /// The fibre, its partials computed where `PARTIALS` (each model's own generic body).
    fn fiber<const PARTIALS: bool>(
        &self,
        activation: f64,
        fiber_length: f64,
        muscle_tendon_length: f64,
    ) -> FiberDynamics {
        let (a, l, lmt) = (activation, fiber_length, muscle_tendon_length);
        match self {
            ArmMuscle::Thelen(m) => m.fiber::<PARTIALS>(a, l, lmt),
            ArmMuscle::Millard(m) => m.fiber::<PARTIALS>(a, l, lmt),
        }
    }

    /// The tendon force f_T [N] and ∂f_T/∂l_m at (l_m, l_mt) of a compliant tendon, as
    /// [`ArmMuscle::fiber_dynamics`] gives them, without the fibre velocity (a rigid tendon's
    /// force needs the activation and the path's speed: [`ArmMuscle::muscle_dynamics`]).
    pub fn tendon_force(&self, fiber_length: f64, muscle_tendon_length: f64) -> (f64, f64) {
        match self {
            ArmMuscle::Thelen(m) => m.tendon_force(fiber_length, muscle_tendon_length),
            ArmMuscle::Millard(m) => m.tendon_force(fiber_length, muscle_tendon_length),
        }
    }

    /// The fibre length in equilibrium with the tendon at (a, l_mt), the path at rest (for a
    /// rigid tendon, the fibre length l_mt gives).
    pub fn equilibrium_fiber_length(
        &self,
        activation: f64,
        muscle_tendon_length: f64,
    ) -> Result<f64, String> {
        match self {
            ArmMuscle::Thelen(m) => m.equilibrium_fiber_length(activation, muscle_tendon_length),
            ArmMuscle::Millard(m) => m.equilibrium_fiber_length(activation, muscle_tendon_length),
        }
    }

    /// The smallest fibre length the pennation model allows [m].
    pub fn minimum_fiber_length(&self) -> f64 {
        match self {
            ArmMuscle::Thelen(m) => m.minimum_fiber_length(),
            ArmMuscle::Millard(m) => m.minimum_fiber_length(),
        }
    }

    /// F0 [N].
    pub fn max_isometric_force(&self) -> f64 {
        match self {
            ArmMuscle::Thelen(m) => m.parameters().max_isometric_force,
            ArmMuscle::Millard(m) => m.parameters().max_isometric_force,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::muscle::millard::{MillardMuscle, MillardParameters};
    use crate::muscle::thelen::{ThelenMuscle, ThelenParameters};

    /// `muscle_values` gives `muscle_dynamics`' rates and forces, bit for bit, for every kind of
    /// muscle; a rigid tendon's whole dynamics.
    #[test]
    fn the_values_are_those_of_the_whole_dynamics() {
        let thelen = ThelenParameters::with_defaults(500.0, 0.1, 0.2, 0.1);
        let millard = |damping: f64, rigid: bool| {
            let mut p = MillardParameters::with_defaults(800.0, 0.1, 0.2, 0.1);
            p.fiber_damping = damping;
            p.ignore_tendon_compliance = rigid;
            ArmMuscle::Millard(Box::new(MillardMuscle::new(p).unwrap()))
        };
        let muscles = [
            ArmMuscle::Thelen(ThelenMuscle::new(thelen).unwrap()),
            millard(0.1, false),
            millard(0.0, false),
            millard(0.0, true),
        ];
        for muscle in &muscles {
            for (a, l_m, strain, speed) in [
                (0.05, 0.09, 0.01, -0.1),
                (0.5, 0.1, 0.03, 0.0),
                (0.9, 0.11, 0.02, 0.2),
            ] {
                let l_mt = l_m * 0.995 + 0.2 * (1.0 + strain);
                let whole = muscle.muscle_dynamics(a, l_m, l_mt, speed);
                let only = muscle.muscle_values(a, l_m, l_mt, speed);
                assert_eq!(only.fiber.value_bits(), whole.fiber.value_bits());
                if muscle.is_rigid_tendon() {
                    assert_eq!(format!("{only:?}"), format!("{whole:?}"));
                } else {
                    assert_eq!(format!("{:?}", only.direct), format!("{:?}", whole.direct));
                }
            }
        }
    }
}
