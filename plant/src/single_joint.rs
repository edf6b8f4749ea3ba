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
//! ω), which [`crate::integration::simulation`] exploits for many muscles.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::error::{check_parameter, FieldName, PlantError};
use crate::joint::HingeJoint;
use crate::muscle::unit::{
    JointTrig, MuscleTendonCurves, MuscleTendonEvaluation, MuscleTendonParameters,
};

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
}

/// Checks the joint parameters; `prefix` names the joint in errors.
pub(crate) fn validate_joint(j: &HingeJoint, prefix: &str) -> Result<(), PlantError> {
    let n = |field: &'static str| FieldName { prefix, field };
    check_parameter(
        n("segment_mass"),
        j.segment_mass,
        j.segment_mass > 0.0,
        "a mass > 0 kg",
    )?;
    check_parameter(
        n("centre_of_mass_distance"),
        j.centre_of_mass_distance,
        j.centre_of_mass_distance >= 0.0,
        "a distance >= 0 m",
    )?;
    check_parameter(
        n("inertia_about_centre_of_mass"),
        j.inertia_about_centre_of_mass,
        j.inertia_about_centre_of_mass >= 0.0 && j.inertia_about_axis() > 0.0,
        "an inertia >= 0 kg m² with Θ + m l_com² > 0",
    )?;
    check_parameter(
        n("gravity"),
        j.gravity,
        true,
        "a finite acceleration in m/s²",
    )?;
    let l = &j.limit;
    check_parameter(
        n("limit.lower_angle"),
        l.lower_angle,
        l.lower_angle >= 0.0 && l.lower_angle < l.upper_angle,
        "an angle in [0, limit.upper_angle) rad",
    )?;
    check_parameter(
        n("limit.upper_angle"),
        l.upper_angle,
        l.upper_angle < std::f64::consts::PI,
        "an angle below π rad",
    )?;
    check_parameter(
        n("limit.stiffness"),
        l.stiffness,
        l.stiffness > 0.0,
        "a stiffness > 0 N m/rad",
    )?;
    check_parameter(
        n("limit.damping"),
        l.damping,
        l.damping >= 0.0,
        "a damping >= 0 N m s/rad",
    )?;
    check_parameter(
        n("limit.transition_width"),
        l.transition_width,
        l.transition_width > 0.0,
        "a width > 0 rad",
    )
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
            x[n + 1],
            x[muscle],
            x[n + 2 + muscle],
            x[2 * n + 2 + muscle],
        )
    }

    /// dx/dt = f(x) + g(x) u. Slices must have 3N + 2, N and 3N + 2 entries.
    pub fn derivatives(&self, x: &[f64], u: &[f64], dx: &mut [f64]) {
        let n = self.muscle_count();
        for (i, m) in self.parameters.muscles.iter().enumerate() {
            dx[i] = m.activation.derivative(x[i], u[i]);
        }
        self.mechanical_derivatives(|i| x[i], &x[n..], &mut dx[n..]);
    }

    /// d/dt of the mechanical states y = [α, ω, l_T_1 .. l_T_N, v_T_1 .. v_T_N] (x without its
    /// first N entries) with the activations given by `activation(i)`. The activations enter
    /// only through F (3), so [`crate::integration::simulation`] integrates them exactly and hands in q(t).
    pub fn mechanical_derivatives(
        &self,
        activation: impl Fn(usize) -> f64,
        y: &[f64],
        dy: &mut [f64],
    ) {
        let n = self.muscle_count();
        let joint = &self.parameters.joint;
        let (angle, angular_velocity) = (y[0], y[1]);
        let mut torque = 0.0;
        let (sin, cos) = angle.sin_cos();
        let trig = JointTrig { sin, cos };
        for (i, (m, curves)) in self.parameters.muscles.iter().zip(&self.curves).enumerate() {
            let (lt, vt) = (y[2 + i], y[n + 2 + i]);
            let (force, moment_arm) =
                curves.force_and_moment_arm(m, trig, angular_velocity, activation(i), lt, vt);
            dy[2 + i] = vt;
            dy[n + 2 + i] = m.tendon.acceleration(lt, vt, force);
            torque += force * moment_arm;
        }
        let limit = joint.limit.torque(angle, angular_velocity);
        dy[0] = angular_velocity;
        dy[1] = (torque + limit.torque + joint.gravity_torque_from_sin(sin))
            / joint.inertia_about_axis();
    }

    /// f(x): the drift, dx/dt at zero excitation.
    pub fn drift(&self, x: &[f64], dx: &mut [f64]) {
        let zeros = vec![0.0; self.muscle_count()];
        self.derivatives(x, &zeros, dx);
    }

    /// g(x) = ∂(dx/dt)/∂u, (3N + 2) x N; exact, and independent of u (input-affine).
    pub fn input_jacobian(&self, x: &[f64]) -> DMatrix<f64> {
        let n = self.muscle_count();
        let mut g = DMatrix::zeros(self.state_dimension(), n);
        for (i, m) in self.parameters.muscles.iter().enumerate() {
            g[(i, i)] = m.activation.d_derivative_d_excitation(x[i]);
        }
        g
    }

    /// The exact product J(x, u) v of the state Jacobian with `v`. It never branches on `v`, so
    /// diffsol's NaN-propagation sparsity detection sees the structural pattern.
    pub fn jacobian_vector_product(&self, x: &[f64], u: &[f64], v: &[f64], out: &mut [f64]) {
        let n = self.muscle_count();
        let mut point = MechanicalLinearisation::default();
        self.linearise_mechanics(|i| x[i], &x[n..], &mut point);
        for (i, m) in self.parameters.muscles.iter().enumerate() {
            out[i] = m.activation.d_derivative_d_activation(u[i]) * v[i];
        }
        self.mechanical_jacobian_vector_product(&point, |i| v[i], &v[n..], &mut out[n..]);
    }

    /// Evaluates every muscle and the joint at the mechanical state `y` with activations
    /// `activation(i)`, into `point`: what [`Self::mechanical_jacobian_vector_product`] needs,
    /// computed once for all the columns of a Jacobian.
    pub fn linearise_mechanics(
        &self,
        activation: impl Fn(usize) -> f64,
        y: &[f64],
        point: &mut MechanicalLinearisation,
    ) {
        let n = self.muscle_count();
        let joint = &self.parameters.joint;
        let (angle, angular_velocity) = (y[0], y[1]);
        let (sin, cos) = angle.sin_cos();
        let trig = JointTrig { sin, cos };
        point.muscles.clear();
        point.muscles.extend(
            self.parameters
                .muscles
                .iter()
                .zip(&self.curves)
                .enumerate()
                .map(|(i, (m, curves))| {
                    curves.evaluate(
                        m,
                        trig,
                        angular_velocity,
                        activation(i),
                        y[2 + i],
                        y[n + 2 + i],
                    )
                }),
        );
        let limit = joint.limit.torque(angle, angular_velocity);
        point.angular_velocity = angular_velocity;
        point.d_torque_d_angle = limit.d_angle + joint.d_gravity_torque_from_cos(cos);
        point.d_torque_d_velocity = limit.d_velocity;
        point.limit_torque = limit.torque;
        point.gravity_torque = joint.gravity_torque_from_sin(sin);
    }

    /// [`Self::mechanical_derivatives`] at the state `y` that `point` was linearised at, from
    /// the forces and torques already in it: a restart needs both f and the Jacobian there.
    pub fn mechanical_derivatives_from(
        &self,
        point: &MechanicalLinearisation,
        y: &[f64],
        dy: &mut [f64],
    ) {
        let n = self.muscle_count();
        let joint = &self.parameters.joint;
        let mut torque = 0.0;
        for (i, (m, e)) in self
            .parameters
            .muscles
            .iter()
            .zip(&point.muscles)
            .enumerate()
        {
            let (lt, vt) = (y[2 + i], y[n + 2 + i]);
            dy[2 + i] = vt;
            dy[n + 2 + i] = m.tendon.acceleration(lt, vt, e.force);
            torque += e.force * e.moment_arm;
        }
        dy[0] = point.angular_velocity;
        dy[1] = (torque + point.limit_torque + point.gravity_torque) / joint.inertia_about_axis();
    }

    /// The exact product of the mechanical rows of the Jacobian with the direction `dq(i)` of
    /// the activations and `v` of the mechanical states, at `point`. Branch-free in `v`.
    pub fn mechanical_jacobian_vector_product(
        &self,
        point: &MechanicalLinearisation,
        dq: impl Fn(usize) -> f64,
        v: &[f64],
        out: &mut [f64],
    ) {
        let n = self.muscle_count();
        let joint = &self.parameters.joint;
        let (d_angle, d_velocity) = (v[0], v[1]);
        let mut d_torque = 0.0;
        for (i, (m, e)) in self
            .parameters
            .muscles
            .iter()
            .zip(&point.muscles)
            .enumerate()
        {
            let (d_lt, d_vt) = (v[2 + i], v[n + 2 + i]);
            let d_fibre_length = -e.moment_arm * d_angle - d_lt;
            let d_shortening = d_vt
                + e.d_moment_arm * point.angular_velocity * d_angle
                + e.moment_arm * d_velocity;
            let d_force = e.d_force_d_activation * dq(i)
                + e.d_force_d_fibre_length * d_fibre_length
                + e.d_force_d_shortening_velocity * d_shortening;
            out[2 + i] = d_vt;
            out[n + 2 + i] =
                (d_force - m.tendon.stiffness * d_lt - m.tendon.damping * d_vt) / m.tendon.inertia;
            d_torque += d_force * e.moment_arm + e.force * e.d_moment_arm * d_angle;
        }
        out[0] = d_velocity;
        out[1] =
            (d_torque + point.d_torque_d_angle * d_angle + point.d_torque_d_velocity * d_velocity)
                / joint.inertia_about_axis();
    }

    /// The nonzero entries (row, column, value) of the mechanical Jacobian at `point`, the
    /// matrix whose products [`Self::mechanical_jacobian_vector_product`] gives (the activations
    /// held): the joint rows are dense, each tendon row touches α, ω and its own muscle.
    pub fn mechanical_jacobian(
        &self,
        point: &MechanicalLinearisation,
        mut entry: impl FnMut(usize, usize, f64),
    ) {
        let n = self.muscle_count();
        let inverse_inertia = 1.0 / self.parameters.joint.inertia_about_axis();
        let (mut torque_d_angle, mut torque_d_velocity) =
            (point.d_torque_d_angle, point.d_torque_d_velocity);
        entry(0, 1, 1.0);
        for (i, (m, e)) in self
            .parameters
            .muscles
            .iter()
            .zip(&point.muscles)
            .enumerate()
        {
            let (lt, vt) = (2 + i, n + 2 + i);
            // F through the fibre length l_M = l_MT(α) - l_T and the shortening velocity
            // v_T + r(α) ω, as in the product.
            let force_d_angle = -e.d_force_d_fibre_length * e.moment_arm
                + e.d_force_d_shortening_velocity * e.d_moment_arm * point.angular_velocity;
            let force_d_velocity = e.d_force_d_shortening_velocity * e.moment_arm;
            let inverse_mass = 1.0 / m.tendon.inertia;
            entry(lt, vt, 1.0);
            entry(vt, 0, force_d_angle * inverse_mass);
            entry(vt, 1, force_d_velocity * inverse_mass);
            entry(
                vt,
                lt,
                (-e.d_force_d_fibre_length - m.tendon.stiffness) * inverse_mass,
            );
            entry(
                vt,
                vt,
                (e.d_force_d_shortening_velocity - m.tendon.damping) * inverse_mass,
            );
            torque_d_angle += force_d_angle * e.moment_arm + e.force * e.d_moment_arm;
            torque_d_velocity += force_d_velocity * e.moment_arm;
            entry(
                1,
                lt,
                -e.d_force_d_fibre_length * e.moment_arm * inverse_inertia,
            );
            entry(
                1,
                vt,
                e.d_force_d_shortening_velocity * e.moment_arm * inverse_inertia,
            );
        }
        entry(1, 0, torque_d_angle * inverse_inertia);
        entry(1, 1, torque_d_velocity * inverse_inertia);
    }

    /// The full state Jacobian ∂(dx/dt)/∂x, (3N + 2) x (3N + 2), column by column from the
    /// exact JVP.
    pub fn jacobian(&self, x: &[f64], u: &[f64]) -> DMatrix<f64> {
        let dim = self.state_dimension();
        let mut jac = DMatrix::zeros(dim, dim);
        let mut v = vec![0.0; dim];
        let mut column = vec![0.0; dim];
        for j in 0..dim {
            v[j] = 1.0;
            self.jacobian_vector_product(x, u, &v, &mut column);
            jac.column_mut(j).copy_from_slice(&column);
            v[j] = 0.0;
        }
        jac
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

    /// The tendon length l_T at which muscle `muscle` is in static balance at joint angle
    /// `angle` with activation `activation` and no motion: k_T (l_T - l_T_slack) = F(l_MT - l_T,
    /// v_CE = 0, q). Solved by Newton's method from the slack tendon.
    pub fn static_tendon_length(
        &self,
        muscle: usize,
        angle: f64,
        activation: f64,
    ) -> Result<f64, PlantError> {
        let m = &self.parameters.muscles[muscle];
        let tendon = &m.tendon;
        let mut length = tendon.slack_length;
        for _ in 0..100 {
            let e = m.evaluate(angle, 0.0, activation, length, 0.0);
            let residual = tendon.force(length, 0.0) - e.force;
            let slope = tendon.stiffness + e.d_force_d_fibre_length;
            if slope.is_nan() || slope <= 0.0 || !residual.is_finite() {
                break;
            }
            let step = residual / slope;
            length -= step;
            if step.abs() <= 1e-15 * length {
                return Ok(length);
            }
        }
        Err(PlantError::NoEquilibrium {
            message: format!(
                "muscle {muscle}: no static tendon length at α = {angle} rad with activation \
                 {activation} (Newton on k_T (l_T - l_T_slack) = F did not converge)"
            ),
        })
    }

    /// A motionless state at joint angle `angle` with the given activations and every tendon in
    /// static balance with its muscle, so that the tendons start without a transient.
    pub fn static_state(&self, angle: f64, activations: &[f64]) -> Result<Vec<f64>, PlantError> {
        let n = self.muscle_count();
        check_len("activations", n, activations.len())?;
        let mut x = vec![0.0; self.state_dimension()];
        x[..n].copy_from_slice(activations);
        x[n] = angle;
        for i in 0..n {
            x[n + 2 + i] = self.static_tendon_length(i, angle, activations[i])?;
        }
        self.check_state(&x)?;
        Ok(x)
    }

    /// [`Self::static_state`] at zero activation.
    pub fn equilibrium_state(&self, angle: f64) -> Result<Vec<f64>, PlantError> {
        self.static_state(angle, &vec![0.0; self.muscle_count()])
    }

    /// The net joint torque (muscles, limit, gravity) at [`Self::equilibrium_state`]`(angle)`.
    pub fn passive_static_torque(&self, angle: f64) -> Result<f64, PlantError> {
        let x = self.equilibrium_state(angle)?;
        let j = self.joint_outputs(&x);
        Ok(j.muscle_torque + j.limit_torque + j.gravity_torque)
    }

    /// The stable equilibrium angles at zero excitation, ascending: the angles where the
    /// passive static torque crosses zero from positive to negative, found by a scan of
    /// [0, π) and bisection.
    pub fn passive_equilibrium_angles(&self) -> Result<Vec<f64>, PlantError> {
        const SAMPLES: usize = 720;
        let top = std::f64::consts::PI * (1.0 - 1e-12);
        let angle_at = |k: usize| top * k as f64 / SAMPLES as f64;
        let mut roots = Vec::new();
        let mut previous = self.passive_static_torque(0.0)?;
        for k in 1..=SAMPLES {
            let current = self.passive_static_torque(angle_at(k))?;
            if previous > 0.0 && current <= 0.0 {
                let (mut lo, mut hi) = (angle_at(k - 1), angle_at(k));
                while hi - lo > 1e-14 {
                    let mid = 0.5 * (lo + hi);
                    if self.passive_static_torque(mid)? > 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                roots.push(0.5 * (lo + hi));
            }
            previous = current;
        }
        Ok(roots)
    }

    /// The unique stable equilibrium angle at zero excitation, or an error if there is none or
    /// several.
    pub fn passive_equilibrium_angle(&self) -> Result<f64, PlantError> {
        let roots = self.passive_equilibrium_angles()?;
        match roots.as_slice() {
            [angle] => Ok(*angle),
            _ => Err(PlantError::NoEquilibrium {
                message: format!(
                    "expected one stable passive equilibrium angle in [0, π), found {roots:?}"
                ),
            }),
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
