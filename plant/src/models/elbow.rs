//! The elbow of the paper: one flexor and one extensor on a hinge joint with gravity, the N = 2
//! case of [`crate::models::single_joint`], with fixed-size arrays and named fields.
//!
//! State and inputs, as in section 2.1:
//!
//! ```text
//! x = [q_f, q_e, α, ω, l_T_f, l_T_e, v_T_f, v_T_e]        u = [u_f, u_e] ∈ [0, 1]²
//! ```
//!
//! Sign conventions: α = 0 is the forearm hanging in line with the vertical upper arm (full
//! extension) and flexion increases α, so flexor excitation raises α and extensor excitation
//! lowers it; gravity (g = -9.81 m/s², Table 2) pulls towards α = 0; v_CE > 0 is shortening; the
//! joint torque M = F_f d_f - F_e d_e of eq. (2) is positive in the flexing direction.
//!
//! The paper's gaps and how they are filled (each documented in its module):
//! - tendon stiffness: k_T = F_max / (0.04 l_T_slack) = 2.5e5 N/m ([`crate::muscle::tendon`]);
//! - passive force curve: Thelen (2003), smoothed ([`crate::muscle::passive`]);
//! - path lengths: a constant origin-to-via-point length so that the fibre is optimal at
//!   α = π/2 ([`crate::muscle::path`]);
//! - range 0 <= α < π: a smooth stiff limit torque ([`crate::models::single_joint::joint`]).

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::error::PlantError;
use crate::integration::simulation::{
    HistoryPolicy, Integrator, IntegratorStatistics, SingleJointSimulation, SingleJointSnapshot,
};
use crate::models::single_joint::joint::{validate_joint, HingeJoint};
use crate::models::single_joint::{SingleJointParameters, SingleJointPlant};
use crate::muscle::path::JointSide;
use crate::muscle::unit::MuscleTendonParameters;

/// Number of states of the elbow.
pub const STATE_DIMENSION: usize = 8;
/// Names of the excitations, for error messages.
pub const INPUT_NAMES: [&str; 2] = ["u_f (flexor excitation)", "u_e (extensor excitation)"];

/// Index of q_f in x.
pub const FLEXOR_ACTIVATION: usize = 0;
/// Index of q_e in x.
pub const EXTENSOR_ACTIVATION: usize = 1;
/// Index of α in x.
pub const ANGLE: usize = 2;
/// Index of ω in x.
pub const ANGULAR_VELOCITY: usize = 3;
/// Index of l_T_f in x.
pub const FLEXOR_TENDON_LENGTH: usize = 4;
/// Index of l_T_e in x.
pub const EXTENSOR_TENDON_LENGTH: usize = 5;
/// Index of v_T_f in x.
pub const FLEXOR_TENDON_VELOCITY: usize = 6;
/// Index of v_T_e in x.
pub const EXTENSOR_TENDON_VELOCITY: usize = 7;

/// All parameters of the elbow, SI units; `Default` is Table 2 plus the documented gap choices.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ElbowParameters {
    /// The flexor (subscript f).
    pub flexor: MuscleTendonParameters,
    /// The extensor (subscript e).
    pub extensor: MuscleTendonParameters,
    /// m, l_com, Θ, g and the range limit.
    pub joint: HingeJoint,
}

impl Default for ElbowParameters {
    fn default() -> Self {
        Self {
            flexor: MuscleTendonParameters::table_2(JointSide::Flexor),
            extensor: MuscleTendonParameters::table_2(JointSide::Extensor),
            joint: HingeJoint::default(),
        }
    }
}

impl ElbowParameters {
    /// Checks every parameter, naming the first bad one (`flexor.tendon.stiffness`, …).
    pub fn validate(&self) -> Result<(), PlantError> {
        self.flexor.validate("flexor")?;
        self.extensor.validate("extensor")?;
        validate_joint(&self.joint, "joint")
    }

    /// The same plant as a two-muscle [`SingleJointParameters`] (flexor first).
    pub fn to_single_joint(&self) -> SingleJointParameters {
        SingleJointParameters {
            muscles: vec![self.flexor, self.extensor],
            joint: self.joint,
        }
    }
}

/// Named outputs of the elbow at one state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ElbowOutputs {
    /// α [rad].
    pub angle: f64,
    /// ω [rad/s].
    pub angular_velocity: f64,
    /// F_f [N], eq. (3).
    pub flexor_force: f64,
    /// F_e [N], eq. (3).
    pub extensor_force: f64,
    /// M = F_f d_f - F_e d_e [N m], eq. (2).
    pub joint_torque: f64,
    /// Range-limit torque [N m].
    pub limit_torque: f64,
    /// m l_com g sin α [N m].
    pub gravity_torque: f64,
    /// v_CE_f [m/s], shortening positive.
    pub flexor_contraction_velocity: f64,
    /// v_CE_e [m/s], shortening positive.
    pub extensor_contraction_velocity: f64,
    /// d_f [m].
    pub flexor_moment_arm: f64,
    /// d_e [m].
    pub extensor_moment_arm: f64,
    /// l_CE_f [m].
    pub flexor_fibre_length: f64,
    /// l_CE_e [m].
    pub extensor_fibre_length: f64,
    /// l_MT_f [m].
    pub flexor_muscle_tendon_length: f64,
    /// l_MT_e [m].
    pub extensor_muscle_tendon_length: f64,
    /// k_T (l_T_f - l_T_slack) + s_T v_T_f [N].
    pub flexor_tendon_force: f64,
    /// k_T (l_T_e - l_T_slack) + s_T v_T_e [N].
    pub extensor_tendon_force: f64,
}

/// The validated elbow model: right-hand side, exact Jacobians, outputs and static states.
#[derive(Debug, Clone, PartialEq)]
pub struct ElbowPlant {
    parameters: ElbowParameters,
    plant: SingleJointPlant,
}

impl ElbowPlant {
    pub fn new(parameters: ElbowParameters) -> Result<Self, PlantError> {
        parameters.validate()?;
        let plant = SingleJointPlant::new(parameters.to_single_joint())?;
        Ok(Self { parameters, plant })
    }

    pub fn parameters(&self) -> &ElbowParameters {
        &self.parameters
    }

    /// The same model as a two-muscle [`SingleJointPlant`].
    pub fn single_joint(&self) -> &SingleJointPlant {
        &self.plant
    }

    /// dx/dt = f(x) + g(x) u.
    pub fn derivatives(&self, x: &[f64; 8], u: [f64; 2], dx: &mut [f64; 8]) {
        self.plant.derivatives(x, &u, dx);
    }

    /// f(x): dx/dt at zero excitation.
    pub fn drift(&self, x: &[f64; 8]) -> [f64; 8] {
        let mut dx = [0.0; 8];
        self.plant.drift(x, &mut dx);
        dx
    }

    /// g(x) = ∂(dx/dt)/∂u (8 x 2), independent of u.
    pub fn input_jacobian(&self, x: &[f64; 8]) -> SMatrix<f64, 8, 2> {
        let mut g = SMatrix::<f64, 8, 2>::zeros();
        g[(FLEXOR_ACTIVATION, 0)] = self
            .parameters
            .flexor
            .activation
            .d_derivative_d_excitation(x[FLEXOR_ACTIVATION]);
        g[(EXTENSOR_ACTIVATION, 1)] = self
            .parameters
            .extensor
            .activation
            .d_derivative_d_excitation(x[EXTENSOR_ACTIVATION]);
        g
    }

    /// The exact J(x, u) v.
    pub fn jacobian_vector_product(
        &self,
        x: &[f64; 8],
        u: [f64; 2],
        v: &[f64; 8],
        out: &mut [f64; 8],
    ) {
        self.plant.jacobian_vector_product(x, &u, v, out);
    }

    /// The exact state Jacobian ∂(dx/dt)/∂x.
    pub fn jacobian(&self, x: &[f64; 8], u: [f64; 2]) -> SMatrix<f64, 8, 8> {
        let mut jac = SMatrix::<f64, 8, 8>::zeros();
        let mut v = [0.0; 8];
        let mut column = [0.0; 8];
        for j in 0..8 {
            v[j] = 1.0;
            self.plant.jacobian_vector_product(x, &u, &v, &mut column);
            jac.set_column(j, &SVector::<f64, 8>::from(column));
            v[j] = 0.0;
        }
        jac
    }

    /// Named outputs at state `x` (they do not depend on the excitations).
    pub fn outputs(&self, x: &[f64; 8]) -> ElbowOutputs {
        let f = self.plant.muscle_outputs(x, 0);
        let e = self.plant.muscle_outputs(x, 1);
        let j = self.plant.joint_outputs(x);
        ElbowOutputs {
            angle: j.angle,
            angular_velocity: j.angular_velocity,
            flexor_force: f.force,
            extensor_force: e.force,
            joint_torque: j.muscle_torque,
            limit_torque: j.limit_torque,
            gravity_torque: j.gravity_torque,
            flexor_contraction_velocity: f.contraction_velocity,
            extensor_contraction_velocity: e.contraction_velocity,
            flexor_moment_arm: f.moment_arm,
            extensor_moment_arm: e.moment_arm,
            flexor_fibre_length: f.fibre_length,
            extensor_fibre_length: e.fibre_length,
            flexor_muscle_tendon_length: f.muscle_tendon_length,
            extensor_muscle_tendon_length: e.muscle_tendon_length,
            flexor_tendon_force: f.tendon_force,
            extensor_tendon_force: e.tendon_force,
        }
    }

    /// Checks that `x` is an admissible state (finite, 0 <= α < π, activations in [0, 1], …).
    pub fn check_state(&self, x: &[f64; 8]) -> Result<(), PlantError> {
        self.plant.check_state(x)
    }

    /// Checks that both excitations are finite and in [0, 1].
    pub fn check_inputs(&self, u: [f64; 2]) -> Result<(), PlantError> {
        self.plant.check_inputs(&u, &INPUT_NAMES)
    }

    /// A motionless state at angle α with the given activations [q_f, q_e] and both tendons in
    /// static balance with their muscles (no initial tendon transient).
    pub fn static_state(&self, angle: f64, activations: [f64; 2]) -> Result<[f64; 8], PlantError> {
        let x = self.plant.static_state(angle, &activations)?;
        Ok(to_array(&x))
    }

    /// [`Self::static_state`] with zero activation: only the passive forces load the tendons.
    pub fn equilibrium_state(&self, angle: f64) -> Result<[f64; 8], PlantError> {
        self.static_state(angle, [0.0, 0.0])
    }

    /// The stable joint angle at zero excitation (gravity, passive forces and the range limit in
    /// balance). With the default parameters gravity outweighs the passive muscles and the
    /// forearm rests on the smooth tail of the extension stop, at α ≈ 0.152 rad.
    pub fn passive_equilibrium_angle(&self) -> Result<f64, PlantError> {
        self.plant.passive_equilibrium_angle()
    }
}

fn to_array(x: &[f64]) -> [f64; 8] {
    let mut a = [0.0; 8];
    a.copy_from_slice(x);
    a
}

/// A serialisable elbow simulation state: time, x, tolerances and step size (see
/// [`crate::integration::simulation`] for why the BDF history is not included and what that
/// means).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ElbowSnapshot {
    /// t [s].
    pub time: f64,
    /// x at `time`.
    pub state: [f64; 8],
    pub rtol: f64,
    pub atol: f64,
    /// The step size the restart begins with [s] (`None`: estimated).
    pub step_size: Option<f64>,
    /// The first step ESDIRK34 learned to start a call with [s] (`None`: the step size).
    #[serde(default)]
    pub first_step: Option<f64>,
}

/// The elbow with its integrator, BDF or ESDIRK34 (see [`Integrator`]); `Send`, no global state.
pub struct ElbowSimulation {
    plant: ElbowPlant,
    simulation: SingleJointSimulation,
}

impl ElbowSimulation {
    /// A simulation from `x0` at `t0` with tolerances `rtol` and `atol` (see
    /// [`crate::integration::simulation`] for the tendon velocities' `atol`), integrated by BDF
    /// until [`Self::set_integrator`] chooses otherwise.
    pub fn new(
        parameters: ElbowParameters,
        x0: [f64; 8],
        t0: f64,
        rtol: f64,
        atol: f64,
    ) -> Result<Self, PlantError> {
        let plant = ElbowPlant::new(parameters)?;
        let mut simulation =
            SingleJointSimulation::new(plant.single_joint().clone(), &x0, t0, rtol, atol)?;
        simulation.set_input_names(INPUT_NAMES.iter().map(|s| s.to_string()).collect())?;
        Ok(Self { plant, simulation })
    }

    pub fn plant(&self) -> &ElbowPlant {
        &self.plant
    }

    /// Integrator work so far.
    pub fn statistics(&self) -> IntegratorStatistics {
        self.simulation.statistics()
    }

    pub fn history_policy(&self) -> HistoryPolicy {
        self.simulation.history_policy()
    }

    /// Chooses how the BDF history crosses communication points (see [`HistoryPolicy`]).
    pub fn set_history_policy(&mut self, policy: HistoryPolicy) {
        self.simulation.set_history_policy(policy)
    }

    pub fn integrator(&self) -> Integrator {
        self.simulation.integrator()
    }

    /// Chooses the implicit method (see [`crate::integration::simulation`] for the trade-off).
    pub fn set_integrator(&mut self, integrator: Integrator) {
        self.simulation.set_integrator(integrator)
    }

    pub fn parameters(&self) -> &ElbowParameters {
        self.plant.parameters()
    }

    /// Integrates to `t_end` with u = [u_f, u_e] held (the FMI doStep).
    pub fn advance_to(&mut self, t_end: f64, u: [f64; 2]) -> Result<(), PlantError> {
        self.simulation.advance_to(t_end, &u)
    }

    /// t [s].
    pub fn time(&self) -> f64 {
        self.simulation.time()
    }

    /// x(t).
    pub fn state(&self) -> [f64; 8] {
        to_array(self.simulation.state())
    }

    /// Named outputs at the current state.
    pub fn outputs(&self) -> ElbowOutputs {
        self.plant.outputs(&self.state())
    }

    /// Moves to state `x` at time `t`; the integrator restarts from there.
    pub fn set_state(&mut self, t: f64, x: [f64; 8]) -> Result<(), PlantError> {
        self.simulation.set_state(t, &x)
    }

    /// (rtol, atol).
    pub fn tolerances(&self) -> (f64, f64) {
        self.simulation.tolerances()
    }

    pub fn set_tolerances(&mut self, rtol: f64, atol: f64) -> Result<(), PlantError> {
        self.simulation.set_tolerances(rtol, atol)
    }

    pub fn snapshot(&self) -> ElbowSnapshot {
        let (rtol, atol) = self.tolerances();
        ElbowSnapshot {
            time: self.time(),
            state: self.state(),
            rtol,
            atol,
            step_size: self.simulation.snapshot().step_size,
            first_step: self.simulation.snapshot().first_step,
        }
    }

    /// Returns to `snapshot`, restarting the integrator: advancing from the same snapshot with
    /// the same inputs is bit-for-bit reproducible.
    pub fn restore(&mut self, snapshot: &ElbowSnapshot) -> Result<(), PlantError> {
        self.simulation.restore(&SingleJointSnapshot {
            time: snapshot.time,
            state: snapshot.state.to_vec(),
            rtol: snapshot.rtol,
            atol: snapshot.atol,
            step_size: snapshot.step_size,
            first_step: snapshot.first_step,
        })
    }
}
