//! A single hinge joint driven by N muscle-tendon units, the elbow of the paper generalised.
//!
//! State (3N + 2 entries), in the paper's order for N = 2:
//!
//! ```text
//! x = [q_1 .. q_N, α, ω, l_T_1 .. l_T_N, v_T_1 .. v_T_N]
//! dq_i/dt   = activation (4)                   dα/dt = ω
//! dl_T_i/dt = v_T_i (7)                        dω/dt = joint (1) with M = Σ F_i r_i (2)
//! dv_T_i/dt = tendon (8) under F_i (3)
//! ```
//!
//! The right-hand side is input-affine, dx/dt = f(x) + g(x) u, because only (4) sees the
//! excitations: g(x) has the single entry (1 - (1 - β_i) q_i) / τ_act_i in row q_i, column u_i.
//! The Jacobian is sparse (an arrow: each muscle's states couple only to themselves and to α,
//! ω), which [`crate::integration::block_lu`] exploits for many muscles.
//!
//! Here: the parameters, the state layout and its checks, and the outputs; the right-hand side
//! and its Jacobians are in `dynamics`, the static states and passive equilibria in `statics`,
//! the hinge joint with gravity and its range limit in [`joint`].
mod dynamics;
pub mod joint;
mod statics;

use serde::{Deserialize, Serialize};

use crate::error::PlantError;
use crate::muscle::path::JointSide;
use crate::muscle::unit::{
    MuscleTendonCurves, MuscleTendonEvaluation, MuscleTendonParameters, MuscleTendonState,
};
use joint::{validate_joint, HingeJoint};

/// Tolerance on activation states handed in from outside: the integrator may overshoot [0, 1]
/// by round-off, and a state read back from a simulation must be accepted again.
const ACTIVATION_SLACK: f64 = 1e-6;

/// Parameters of a single-joint plant: its muscles and its joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SingleJointParameters {
    /// The muscle-tendon units, in state order.
    pub muscles: Vec<MuscleTendonParameters>,
    /// The moving segment and its joint.
    pub joint: HingeJoint,
}

impl SingleJointParameters {
    /// Checks every parameter, naming the first bad one (`muscles[i].…`, `joint.…`).
    pub fn validate(&self) -> Result<(), PlantError> {
        if self.muscles.is_empty() {
            return Err(PlantError::DimensionMismatch {
                what: "SingleJointParameters.muscles".into(),
                expected: 1,
                found: 0,
            });
        }
        for (i, m) in self.muscles.iter().enumerate() {
            m.validate(&format!("muscles[{i}]"))?;
        }
        validate_joint(&self.joint, "joint")
    }

    /// `n` of Table 2's muscles, flexors at even positions and extensors at odd ones, on the
    /// default joint, each changed by `adjust(i, muscle)`: an N-muscle plant to try things on.
    pub fn alternating(
        n: usize,
        mut adjust: impl FnMut(usize, &mut MuscleTendonParameters),
    ) -> Self {
        let muscles = (0..n)
            .map(|i| {
                let side = if i % 2 == 0 {
                    JointSide::Flexor
                } else {
                    JointSide::Extensor
                };
                let mut m = MuscleTendonParameters::table_2(side);
                adjust(i, &mut m);
                m
            })
            .collect();
        Self {
            muscles,
            joint: HingeJoint::default(),
        }
    }
}

/// Per-muscle outputs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MuscleOutputs {
    /// q [1].
    pub activation: f64,
    /// F of eq. (3) [N].
    pub force: f64,
    /// k_T (l_T - l_T_slack) + s_T v_T [N]: the tendon's spring-damper force.
    pub tendon_force: f64,
    /// v_CE [m/s], shortening positive.
    pub contraction_velocity: f64,
    /// d [m]: unsigned moment arm, the path's distance to the joint axis.
    pub moment_arm: f64,
    /// r [m]: signed moment arm (flexor positive); F r is this muscle's torque.
    pub signed_moment_arm: f64,
    /// l_CE [m].
    pub fibre_length: f64,
    /// l_MT [m]: muscle-tendon (path) length.
    pub muscle_tendon_length: f64,
}

/// Joint-level outputs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JointOutputs {
    /// α [rad].
    pub angle: f64,
    /// ω [rad/s].
    pub angular_velocity: f64,
    /// M of eq. (2) [N m]: the muscles' torque.
    pub muscle_torque: f64,
    /// M_limit [N m]: the range-limit torque.
    pub limit_torque: f64,
    /// m l_com g sin α [N m].
    pub gravity_torque: f64,
}

/// Every muscle and the joint evaluated at one state: the coefficients of the Jacobian.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MechanicalLinearisation {
    /// Per muscle: F, r, dr/dα and the partial derivatives of F.
    pub muscles: Vec<MuscleTendonEvaluation>,
    /// ω [rad/s].
    pub angular_velocity: f64,
    /// ∂(limit + gravity torque)/∂α [N m/rad].
    pub d_torque_d_angle: f64,
    /// ∂(limit torque)/∂ω [N m s/rad].
    pub d_torque_d_velocity: f64,
    /// M_limit [N m].
    pub limit_torque: f64,
    /// The gravity torque [N m].
    pub gravity_torque: f64,
}

/// A validated single-joint plant: the right-hand side, its exact Jacobians and static states.
#[derive(Debug, Clone, PartialEq)]
pub struct SingleJointPlant {
    parameters: SingleJointParameters,
    /// Per muscle, the curve constants that depend only on the parameters.
    curves: Vec<MuscleTendonCurves>,
}

impl SingleJointPlant {
    pub fn new(parameters: SingleJointParameters) -> Result<Self, PlantError> {
        parameters.validate()?;
        let curves = parameters
            .muscles
            .iter()
            .map(MuscleTendonParameters::passive_curve)
            .collect();
        Ok(Self { parameters, curves })
    }

    pub fn parameters(&self) -> &SingleJointParameters {
        &self.parameters
    }

    /// N.
    pub fn muscle_count(&self) -> usize {
        self.parameters.muscles.len()
    }

    /// 3N + 2.
    pub fn state_dimension(&self) -> usize {
        3 * self.muscle_count() + 2
    }

    /// Index of α in the state; ω follows it.
    pub fn angle_index(&self) -> usize {
        self.muscle_count()
    }

    /// Index of l_T_i in the state.
    pub fn tendon_length_index(&self, muscle: usize) -> usize {
        self.muscle_count() + 2 + muscle
    }

    /// Index of v_T_i in the state.
    pub fn tendon_velocity_index(&self, muscle: usize) -> usize {
        2 * self.muscle_count() + 2 + muscle
    }

    /// A readable name of state entry `index`, for error messages.
    pub fn state_name(&self, index: usize) -> String {
        let n = self.muscle_count();
        match index {
            i if i < n => format!("x[{i}] (activation q of muscle {i})"),
            i if i == n => format!("x[{i}] (joint angle α)"),
            i if i == n + 1 => format!("x[{i}] (angular velocity ω)"),
            i if i < 2 * n + 2 => format!("x[{i}] (tendon length l_T of muscle {})", i - n - 2),
            i => format!("x[{i}] (tendon velocity v_T of muscle {})", i - 2 * n - 2),
        }
    }

    /// Checks that `x` is an admissible state: finite, activations in [0, 1] (up to round-off),
    /// 0 <= α < π, positive tendon lengths.
    pub fn check_state(&self, x: &[f64]) -> Result<(), PlantError> {
        check_len("state", self.state_dimension(), x.len())?;
        let n = self.muscle_count();
        let bad = |i: usize, expected: &str| PlantError::InvalidState {
            name: self.state_name(i),
            value: x[i],
            expected: expected.to_string(),
        };
        for (i, &value) in x.iter().enumerate() {
            if !value.is_finite() {
                return Err(bad(i, "a finite number"));
            }
        }
        for i in 0..n {
            if !(-ACTIVATION_SLACK..=1.0 + ACTIVATION_SLACK).contains(&x[i]) {
                return Err(bad(i, "an activation in [0, 1]"));
            }
            if x[self.tendon_length_index(i)] <= 0.0 {
                return Err(bad(self.tendon_length_index(i), "a tendon length > 0 m"));
            }
        }
        if !(0.0..std::f64::consts::PI).contains(&x[n]) {
            return Err(bad(n, "an angle in [0, π) rad"));
        }
        Ok(())
    }

    /// Checks that every excitation is finite and in [0, 1]; `names` label them in errors.
    pub fn check_inputs<S: AsRef<str>>(&self, u: &[f64], names: &[S]) -> Result<(), PlantError> {
        check_len("excitation vector u", self.muscle_count(), u.len())?;
        for (i, &value) in u.iter().enumerate() {
            if !(0.0..=1.0).contains(&value) {
                let name = names
                    .get(i)
                    .map(|s| s.as_ref().to_string())
                    .unwrap_or_else(|| format!("u[{i}] (excitation of muscle {i})"));
                return Err(PlantError::InvalidInput {
                    name,
                    value,
                    expected: "a finite excitation in [0, 1]".into(),
                });
            }
        }
        Ok(())
    }

    fn evaluate(&self, x: &[f64], muscle: usize) -> MuscleTendonEvaluation {
        let n = self.muscle_count();
        self.parameters.muscles[muscle].evaluate(
            x[n],
            MuscleTendonState {
                angular_velocity: x[n + 1],
                activation: x[muscle],
                tendon_length: x[n + 2 + muscle],
                tendon_velocity: x[2 * n + 2 + muscle],
            },
        )
    }

    /// Per-muscle outputs at state `x`.
    pub fn muscle_outputs(&self, x: &[f64], muscle: usize) -> MuscleOutputs {
        let e = self.evaluate(x, muscle);
        let m = &self.parameters.muscles[muscle];
        MuscleOutputs {
            activation: x[muscle],
            force: e.force,
            tendon_force: m.tendon.force(
                x[self.tendon_length_index(muscle)],
                x[self.tendon_velocity_index(muscle)],
            ),
            contraction_velocity: e.shortening_velocity,
            moment_arm: e.moment_arm.abs(),
            signed_moment_arm: e.moment_arm,
            fibre_length: e.fibre_length,
            muscle_tendon_length: e.path_length,
        }
    }

    /// Joint-level outputs at state `x`.
    pub fn joint_outputs(&self, x: &[f64]) -> JointOutputs {
        let n = self.muscle_count();
        let joint = &self.parameters.joint;
        let muscle_torque = (0..n)
            .map(|i| {
                let e = self.evaluate(x, i);
                e.force * e.moment_arm
            })
            .sum();
        JointOutputs {
            angle: x[n],
            angular_velocity: x[n + 1],
            muscle_torque,
            limit_torque: joint.limit.torque(x[n], x[n + 1]).torque,
            gravity_torque: joint.gravity_torque(x[n]),
        }
    }
}

pub(crate) fn check_len(what: &str, expected: usize, found: usize) -> Result<(), PlantError> {
    if expected == found {
        Ok(())
    } else {
        Err(PlantError::DimensionMismatch {
            what: what.to_string(),
            expected,
            found,
        })
    }
}
