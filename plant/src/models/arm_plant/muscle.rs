//! The muscle classes the arm plant simulates, behind one set of calls: OpenSim 4.6's
//! `Thelen2003Muscle` ([`crate::muscle::thelen`]) and `Millard2012EquilibriumMuscle`
//! ([`crate::muscle::millard`]), each with a fibre-length state and a compliant tendon.

use crate::muscle::millard::MillardMuscle;
use crate::muscle::thelen::{FiberDynamics, ThelenMuscle};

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

    /// Fibre velocity, tendon force and their partials at (a, l_m, l_mt).
    pub fn fiber_dynamics(
        &self,
        activation: f64,
        fiber_length: f64,
        muscle_tendon_length: f64,
    ) -> FiberDynamics {
        match self {
            ArmMuscle::Thelen(m) => {
                m.fiber_dynamics(activation, fiber_length, muscle_tendon_length)
            }
            ArmMuscle::Millard(m) => {
                m.fiber_dynamics(activation, fiber_length, muscle_tendon_length)
            }
        }
    }

    /// The fibre length in equilibrium with the tendon at (a, l_mt), the path at rest.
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
