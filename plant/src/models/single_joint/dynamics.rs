//! The right-hand side of a [`SingleJointPlant`], its input Jacobian g(x), and its exact state
//! Jacobian: as products J v (never branching on v), from a [`MechanicalLinearisation`] made
//! once for all the columns, and as the nonzero entries of the mechanical block.
//!
//! The mechanical states are y = [α, ω, l_T_1 .. l_T_N, v_T_1 .. v_T_N], x without its first N
//! entries; the activations enter only through the muscle forces (3), so the integrators hand
//! them in as q(t) (see [`crate::integration::simulation`]).

use nalgebra::DMatrix;

use super::{MechanicalLinearisation, SingleJointPlant};
use crate::muscle::unit::{
    JointTrig, MuscleTendonEvaluation, MuscleTendonParameters, MuscleTendonState,
};

impl SingleJointPlant {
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
            let state = MuscleTendonState {
                angular_velocity,
                activation: activation(i),
                tendon_length: lt,
                tendon_velocity: vt,
            };
            let (force, moment_arm) = curves.force_and_moment_arm(m, trig, state);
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
                    let state = MuscleTendonState {
                        angular_velocity,
                        activation: activation(i),
                        tendon_length: y[2 + i],
                        tendon_velocity: y[n + 2 + i],
                    };
                    curves.evaluate(m, trig, state)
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
        for (i, m, e) in self.muscles_at(point) {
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
        for (i, m, e) in self.muscles_at(point) {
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
        for (i, m, e) in self.muscles_at(point) {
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

    /// Each muscle's index, parameters and evaluation at `point`.
    fn muscles_at<'a>(
        &'a self,
        point: &'a MechanicalLinearisation,
    ) -> impl Iterator<
        Item = (
            usize,
            &'a MuscleTendonParameters,
            &'a MuscleTendonEvaluation,
        ),
    > {
        self.parameters
            .muscles
            .iter()
            .zip(&point.muscles)
            .enumerate()
            .map(|(i, (m, e))| (i, m, e))
    }
}
