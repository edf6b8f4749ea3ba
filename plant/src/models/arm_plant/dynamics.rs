//! The arm plant's right-hand side ẋ = f(x, u, τ_ext) and its Jacobian (see the parent module
//! for the equations and which blocks are exact).

use nalgebra::{DMatrix, DVector};

use super::muscle::DirectPartials;
use super::ArmPlant;
use crate::error::PlantError;
use crate::muscle::thelen::FiberDynamics;

/// The muscles' path lengths l_mt(q) [m] and moment arms A(q) (coordinates x muscles) [m].
#[derive(Debug, Clone, PartialEq)]
pub struct MuscleGeometry {
    pub lengths: DVector<f64>,
    pub moment_arms: DMatrix<f64>,
}

/// Everything the plant computes at one state and input.
#[derive(Debug, Clone)]
pub struct ArmOutputs {
    pub geometry: MuscleGeometry,
    /// ȧ of every muscle, with ∂ȧ/∂a.
    pub activation_rates: Vec<(f64, f64)>,
    /// Fibre velocity, tendon force and their partials of every muscle (the partials 0 where
    /// [`ArmPlant::evaluate_values_into`] skipped them).
    pub fibers: Vec<FiberDynamics>,
    /// l̇_mt = -A(q)ᵀ q̇ [m/s] of every muscle (the moment arms are -∂l_mt/∂q).
    pub lengthening_speeds: Vec<f64>,
    /// What a rigid tendon's force depends on directly (a, l̇_mt), every muscle (zero for
    /// compliant tendons).
    pub direct_partials: Vec<DirectPartials>,
    /// A f_T [N m], per coordinate.
    pub muscle_torques: Vec<f64>,
    /// τ_limit [N m], per coordinate.
    pub limit_torques: Vec<f64>,
    /// q̈ [rad/s²], per coordinate.
    pub accelerations: Vec<f64>,
}

/// `f` on n zeros, on the stack for the coordinates of any arm model (no allocation per
/// evaluation), on the heap beyond.
fn with_scratch<R>(n: usize, f: impl FnOnce(&mut [f64]) -> R) -> R {
    let mut stack = [0.0; 16];
    if n <= stack.len() {
        f(&mut stack[..n])
    } else {
        f(&mut vec![0.0; n])
    }
}

/// A posture where the rigid-body dynamics breaks down (the mass matrix is not positive
/// definite) as the plant's error.
pub(super) fn multibody_error(e: crate::models::multibody::MultibodyError) -> PlantError {
    PlantError::InvalidState {
        name: "q".into(),
        value: f64::NAN,
        expected: e.message,
    }
}

/// A f_T, per coordinate, into `torques`.
fn muscle_torques(geometry: &MuscleGeometry, fibers: &[FiberDynamics], torques: &mut [f64]) {
    torques.fill(0.0);
    let n = torques.len();
    if n == 0 {
        return;
    }
    // A column of the (column-major) moment arms is one muscle's.
    for (arms, fiber) in geometry.moment_arms.as_slice().chunks_exact(n).zip(fibers) {
        for (t, r) in torques.iter_mut().zip(arms) {
            *t += r * fiber.tendon_force;
        }
    }
}

/// The smallest forward-difference step of a ∂q̈/∂q column [rad or m]: the path lengths and
/// moment arms through wrapping carry round-off of about 1e-7 relative (their own derivatives
/// are central differences over 1e-6, the wrap solutions iterative), so a smaller step measures
/// that noise; at 1e-5 the quotient is within about 5e-4 of the derivative.
pub(super) const POSITION_STEP: f64 = 1e-5;
/// The smallest forward-difference step of a ∂q̈/∂q̇ column [rad/s or m/s] (no paths involved).
pub(super) const VELOCITY_STEP: f64 = 1e-7;

impl ArmPlant {
    /// Checks the lengths of x, u and τ_ext.
    pub fn check_sizes(&self, x: &[f64], u: &[f64], tau_ext: &[f64]) -> Result<(), PlantError> {
        let check = |what: &str, len: usize, expected: usize| {
            if len == expected {
                Ok(())
            } else {
                Err(PlantError::DimensionMismatch {
                    what: what.into(),
                    expected,
                    found: len,
                })
            }
        };
        check("the state", x.len(), self.n_states())?;
        check("the excitations", u.len(), self.n_muscles())?;
        check("the external torques", tau_ext.len(), self.n_coordinates())
    }

    /// Every muscle's and the body's quantities at (x, u, τ_ext).
    pub fn evaluate(
        &self,
        x: &[f64],
        u: &[f64],
        tau_ext: &[f64],
    ) -> Result<ArmOutputs, PlantError> {
        let mut out = self.empty_outputs();
        self.evaluate_into(x, u, tau_ext, &mut out)?;
        Ok(out)
    }

    /// Outputs of this plant's shapes, zero, for [`ArmPlant::evaluate_into`] to fill.
    pub fn empty_outputs(&self) -> ArmOutputs {
        let (n, m) = (self.n_coordinates(), self.n_muscles());
        ArmOutputs {
            geometry: MuscleGeometry {
                lengths: DVector::zeros(m),
                moment_arms: DMatrix::zeros(n, m),
            },
            activation_rates: Vec::with_capacity(m),
            fibers: Vec::with_capacity(m),
            lengthening_speeds: Vec::with_capacity(m),
            direct_partials: Vec::with_capacity(m),
            muscle_torques: vec![0.0; n],
            limit_torques: vec![0.0; n],
            accelerations: vec![0.0; n],
        }
    }

    /// [`ArmPlant::evaluate`] into `out`, reusing its storage (no allocation with a path
    /// surrogate that interpolates every muscle, once `out` has this plant's shapes). On error
    /// `out` holds partial results.
    pub fn evaluate_into(
        &self,
        x: &[f64],
        u: &[f64],
        tau_ext: &[f64],
        out: &mut ArmOutputs,
    ) -> Result<(), PlantError> {
        self.evaluate_with::<true>(x, u, tau_ext, out)
    }

    /// [`ArmPlant::evaluate_into`] for the rates and forces only (bit for bit the same): the
    /// muscles' partials, which only a Jacobian reads, are left 0 where skipping them saves
    /// work ([`ArmMuscle::muscle_values`](super::ArmMuscle::muscle_values)).
    pub fn evaluate_values_into(
        &self,
        x: &[f64],
        u: &[f64],
        tau_ext: &[f64],
        out: &mut ArmOutputs,
    ) -> Result<(), PlantError> {
        self.evaluate_with::<false>(x, u, tau_ext, out)
    }

    /// The evaluation, the muscles' partials computed where `PARTIALS`.
    pub(crate) fn evaluate_with<const PARTIALS: bool>(
        &self,
        x: &[f64],
        u: &[f64],
        tau_ext: &[f64],
        out: &mut ArmOutputs,
    ) -> Result<(), PlantError> {
        self.check_sizes(x, u, tau_ext)?;
        let (n, m) = (self.n_coordinates(), self.n_muscles());
        let (q, qd) = (&x[..n], &x[n..2 * n]);
        let (a, l_m) = (&x[2 * n..2 * n + m], &x[2 * n + m..]);
        self.geometry_into(q, &mut out.geometry)?;
        out.activation_rates.clear();
        out.activation_rates
            .extend((0..m).map(|j| self.muscles[j].activation_rate(u[j], a[j])));
        out.lengthening_speeds.clear();
        if n == 0 {
            out.lengthening_speeds.resize(m, 0.0);
        } else {
            let arms = out.geometry.moment_arms.as_slice().chunks_exact(n);
            out.lengthening_speeds
                .extend(arms.map(|arms| -arms.iter().zip(qd).map(|(r, v)| r * v).sum::<f64>()));
        }
        out.fibers.clear();
        out.direct_partials.clear();
        for (j, muscle) in self.muscles.iter().enumerate() {
            let (l_mt, speed) = (out.geometry.lengths[j], out.lengthening_speeds[j]);
            let d = muscle.dynamics::<PARTIALS>(a[j], l_m[j], l_mt, speed);
            out.fibers.push(d.fiber);
            out.direct_partials.push(d.direct);
        }
        out.muscle_torques.resize(n, 0.0);
        muscle_torques(&out.geometry, &out.fibers, &mut out.muscle_torques);
        out.limit_torques.clear();
        out.limit_torques.resize(n, 0.0);
        self.limits.add_torques(q, qd, &mut out.limit_torques);
        out.accelerations.resize(n, 0.0);
        let limits = Some(&out.limit_torques[..]);
        let qdd = &mut out.accelerations;
        self.rigid_accelerations(q, qd, &out.muscle_torques, tau_ext, limits, qdd)
    }

    /// Makes `point`, an evaluation at x (with or without partials, any excitations), the whole
    /// evaluation at x with excitations `u`: the activation rates for `u`, the muscles' dynamics
    /// with their partials (their values bit for bit those already there, so the torques and
    /// accelerations computed from them stand).
    pub(crate) fn complete_partials(&self, x: &[f64], u: &[f64], point: &mut ArmOutputs) {
        self.activation_rates_into(x, u, point);
        let (n, m) = (self.n_coordinates(), self.n_muscles());
        let (a, l_m) = (&x[2 * n..2 * n + m], &x[2 * n + m..]);
        for (j, muscle) in self.muscles.iter().enumerate() {
            let (l_mt, speed) = (point.geometry.lengths[j], point.lengthening_speeds[j]);
            let d = muscle.dynamics::<true>(a[j], l_m[j], l_mt, speed);
            point.fibers[j] = d.fiber;
            point.direct_partials[j] = d.direct;
        }
    }

    /// `qdd` + M(q)⁻¹ (`tau_new` − `tau_old`): accelerations at q made for other external
    /// torques (q̈ is affine in τ_ext, with M(q)⁻¹ as its slope).
    pub(crate) fn add_torque_response(
        &self,
        q: &[f64],
        tau_new: &[f64],
        tau_old: &[f64],
        qdd: &mut [f64],
    ) -> Result<(), PlantError> {
        with_scratch(qdd.len(), |delta| {
            for (d, (new, old)) in delta.iter_mut().zip(tau_new.iter().zip(tau_old)) {
                *d = new - old;
            }
            self.dynamics
                .with_posture(q, |posture| posture.solve_mass_matrix(delta))
                .map_err(multibody_error)?;
            qdd.iter_mut().zip(delta.iter()).for_each(|(a, d)| *a += d);
            Ok(())
        })
    }

    /// The activation rates of `point`, an evaluation at x, made for excitations `u` (the only
    /// part of an evaluation that depends on them).
    pub(crate) fn activation_rates_into(&self, x: &[f64], u: &[f64], point: &mut ArmOutputs) {
        let n = self.n_coordinates();
        let a = &x[2 * n..];
        for (j, (rate, muscle)) in point
            .activation_rates
            .iter_mut()
            .zip(&self.muscles)
            .enumerate()
        {
            *rate = muscle.activation_rate(u[j], a[j]);
        }
    }

    /// q̈ for muscle torques `muscle` and external torques at (q, q̇), with the limits'
    /// torques `limits` at (q, q̇) (computed where `None`).
    fn rigid_accelerations(
        &self,
        q: &[f64],
        qd: &[f64],
        muscle: &[f64],
        tau_ext: &[f64],
        limits: Option<&[f64]>,
        qdd: &mut [f64],
    ) -> Result<(), PlantError> {
        with_scratch(muscle.len(), |tau| {
            for (t, (a, b)) in tau.iter_mut().zip(muscle.iter().zip(tau_ext)) {
                *t = a + b;
            }
            match limits {
                // The same sum as add_torques makes.
                Some(limits) => tau.iter_mut().zip(limits).for_each(|(t, l)| *t += l),
                None => self.limits.add_torques(q, qd, tau),
            }
            (self.dynamics)
                .forward_dynamics(q, qd, tau, qdd)
                .map_err(multibody_error)
        })
    }

    /// ẋ from an evaluation at x.
    pub fn derivatives_from(&self, point: &ArmOutputs, x: &[f64], dx: &mut [f64]) {
        let (n, m) = (self.n_coordinates(), self.n_muscles());
        dx[..n].copy_from_slice(&x[n..2 * n]);
        dx[n..2 * n].copy_from_slice(&point.accelerations);
        for j in 0..m {
            dx[2 * n + j] = point.activation_rates[j].0;
            dx[2 * n + m + j] = point.fibers[j].fiber_velocity;
        }
    }

    /// ẋ = f(x, u, τ_ext).
    pub fn derivatives(
        &self,
        x: &[f64],
        u: &[f64],
        tau_ext: &[f64],
        dx: &mut [f64],
    ) -> Result<(), PlantError> {
        let point = self.evaluate(x, u, tau_ext)?;
        self.derivatives_from(&point, x, dx);
        Ok(())
    }

    /// q̈ at q (geometry recomputed into `geometry`) with the muscle states and q̇ of `x`, the
    /// tendon forces linearised about the evaluation `point` at x in the path lengths and
    /// lengthening speeds (f_T + ∂f_T/∂l_mt Δl_mt + ∂f_T/∂l̇_mt Δl̇_mt, the last for rigid
    /// tendons only: for a forward-difference column the difference from the forces themselves
    /// is of the order of the quotient's own truncation error, and it saves every muscle's fibre
    /// velocity).
    pub(super) fn accelerations_at(
        &self,
        x: &[f64],
        q: &[f64],
        point: &ArmOutputs,
        tau_ext: &[f64],
        geometry: &mut MuscleGeometry,
        qdd: &mut [f64],
    ) -> Result<(), PlantError> {
        let n = self.n_coordinates();
        let qd = &x[n..2 * n];
        self.geometry_into(q, geometry)?;
        let mut torques = [0.0; 16];
        let mut heap;
        let torques: &mut [f64] = if n <= torques.len() {
            &mut torques[..n]
        } else {
            heap = vec![0.0; n];
            &mut heap
        };
        for (j, fiber) in point.fibers.iter().enumerate() {
            let stretch = geometry.lengths[j] - point.geometry.lengths[j];
            let mut force = fiber.tendon_force + fiber.d_force_d_mt_length * stretch;
            let k = point.direct_partials[j].d_force_d_lengthening_speed;
            if k != 0.0 {
                force += k * speed_change(geometry, point, qd, j);
            }
            for (c, t) in torques.iter_mut().enumerate() {
                *t += geometry.moment_arms[(c, j)] * force;
            }
        }
        self.rigid_accelerations(q, qd, torques, tau_ext, None, qdd)
    }
}

/// Δl̇_mt,j = -(A(q') - A(q))_jᵀ q̇: muscle j's lengthening speed at the shifted posture of
/// `geometry` less that at `point`'s, at the same q̇.
pub(super) fn speed_change(
    geometry: &MuscleGeometry,
    point: &ArmOutputs,
    qd: &[f64],
    j: usize,
) -> f64 {
    -(0..qd.len())
        .map(|c| (geometry.moment_arms[(c, j)] - point.geometry.moment_arms[(c, j)]) * qd[c])
        .sum::<f64>()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::musculoskeletal::Musculoskeletal;

    /// A Newton iterate's evaluation gives the whole evaluation's rates and forces, bit for bit.
    #[test]
    fn the_values_only_evaluation_gives_the_same_rates_and_forces() {
        let plant = ArmPlant::new(Musculoskeletal::forearm()).unwrap();
        let (n, m) = (plant.n_coordinates(), plant.n_muscles());
        let q0 = plant.dynamics().default_coordinates();
        let mut x = plant
            .equilibrium_state(&q0, &vec![0.0; n], &vec![0.2; m])
            .unwrap();
        // Off equilibrium: moving, the fibres away from their rest lengths.
        for (i, v) in x.iter_mut().enumerate() {
            *v += 1e-3 * ((i % 5) as f64 - 2.0);
        }
        let u: Vec<f64> = (0..m).map(|j| 0.1 + 0.04 * j as f64).collect();
        let tau = vec![0.3; n];
        let (mut whole, mut values) = (plant.empty_outputs(), plant.empty_outputs());
        plant.evaluate_into(&x, &u, &tau, &mut whole).unwrap();
        plant
            .evaluate_values_into(&x, &u, &tau, &mut values)
            .unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let fibres = |o: &ArmOutputs| {
            o.fibers
                .iter()
                .flat_map(|f| {
                    [
                        f.fiber_velocity,
                        f.tendon_force,
                        f.active_fiber_force,
                        f.passive_fiber_force,
                        f.tendon_length,
                    ]
                })
                .chain(o.activation_rates.iter().flat_map(|&(r, d)| [r, d]))
                .chain(o.lengthening_speeds.iter().copied())
                .chain(o.muscle_torques.iter().copied())
                .chain(o.limit_torques.iter().copied())
                .chain(o.accelerations.iter().copied())
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&fibres(&values)), bits(&fibres(&whole)));
        let (mut dx_whole, mut dx_values) = (vec![0.0; x.len()], vec![0.0; x.len()]);
        plant.derivatives_from(&whole, &x, &mut dx_whole);
        plant.derivatives_from(&values, &x, &mut dx_values);
        assert_eq!(bits(&dx_values), bits(&dx_whole));
        assert!(whole
            .fibers
            .iter()
            .any(|f| f.d_velocity_d_fiber_length != 0.0));
    }
}
