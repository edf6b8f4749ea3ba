//! The arm plant's Jacobian ∂f/∂x in two parts (see the parent module for its blocks):
//!
//! - the **posture part** ([`JacobianPosture`]): what the forward differences of the rigid
//!   dynamics and of the paths give (∂q̈/∂q, ∂q̈/∂q̇ at fixed forces, ∂l_mt/∂q and, for rigid
//!   tendons, ∂l̇_mt/∂q) and M(q)⁻¹ A(q): 2n evaluations of the rigid part and n of the paths;
//! - the **muscle part**: every muscle's own partials at the evaluation (∂ȧ/∂a, ∂l̇_m/∂(a, l_m,
//!   l_mt, l̇_mt), ∂f_T/∂(a, l_m, l_mt, l̇_mt)), which scale the posture part's columns.
//!
//! [`ArmPlant::jacobian`] makes both at one evaluation. [`ArmPlant::jacobian_from_posture`]
//! combines a posture part taken at an earlier, nearby state with the muscle part of the
//! current evaluation: the muscles' partials, which carry the stiff fibre and activation
//! dynamics and change fastest, are exact there, and ∂q̈/∂q is corrected to first order for the
//! change of the tendons' stiffnesses since (its difference quotient linearised the forces in
//! the path lengths and speeds with them). The rest of it (the forces' moment about the moving
//! posture, M(q)'s change) and the other posture entries are those of the earlier state.

use super::dynamics::{speed_change, ArmOutputs, MuscleGeometry, POSITION_STEP, VELOCITY_STEP};
use super::ArmPlant;
use crate::error::PlantError;
use crate::models::multibody::Posture;

/// The posture part of the Jacobian at one evaluation (see the module docs); its storage is
/// reused by the next one. Matrices are column-major.
#[derive(Debug, Clone, Default)]
pub struct JacobianPosture {
    /// ∂q̈/∂q (n x n) by forward differences, the forces linearised in l_mt and l̇_mt.
    accelerations_by_position: Vec<f64>,
    /// ∂f_T,j/∂l_mt and ∂f_T,j/∂l̇_mt the differences linearised the forces with.
    stiffnesses: Vec<[f64; 2]>,
    /// ∂l_mt,j/∂q_c (m x n) by forward differences.
    length_slopes: Vec<f64>,
    /// ∂l̇_mt,j/∂q_c at fixed q̇ (m x n) by forward differences of the moment arms.
    speed_slopes: Vec<f64>,
    /// ∂q̈/∂q̇ (n x n) at fixed forces, by forward differences.
    accelerations_by_speed: Vec<f64>,
    /// M(q)⁻¹ A(q) (n x m).
    inverse_times_arms: Vec<f64>,
    /// A(q) (n x m).
    arms: Vec<f64>,
    /// The paths at a shifted posture (scratch).
    shifted_geometry: Option<MuscleGeometry>,
}

impl JacobianPosture {
    fn prepare(&mut self, n: usize, m: usize) {
        self.accelerations_by_position.resize(n * n, 0.0);
        self.stiffnesses.resize(m, [0.0; 2]);
        self.length_slopes.resize(m * n, 0.0);
        self.speed_slopes.resize(m * n, 0.0);
        self.accelerations_by_speed.resize(n * n, 0.0);
        self.inverse_times_arms.resize(n * m, 0.0);
        self.arms.resize(n * m, 0.0);
    }
}

impl ArmPlant {
    /// The Jacobian ∂f/∂x at the evaluation `point` of x, entry by entry through `set(row,
    /// column, value)` (entries not set are zero).
    pub fn jacobian(
        &self,
        point: &ArmOutputs,
        x: &[f64],
        tau_ext: &[f64],
        set: impl FnMut(usize, usize, f64),
    ) -> Result<(), PlantError> {
        let mut posture = JacobianPosture::default();
        self.jacobian_posture_into(point, x, tau_ext, &mut posture)?;
        self.jacobian_from_posture(point, &posture, set);
        Ok(())
    }

    /// The posture part of the Jacobian at the evaluation `point` of x into `posture`.
    pub fn jacobian_posture_into(
        &self,
        point: &ArmOutputs,
        x: &[f64],
        tau_ext: &[f64],
        posture: &mut JacobianPosture,
    ) -> Result<(), PlantError> {
        let (n, m) = (self.n_coordinates(), self.n_muscles());
        posture.prepare(n, m);
        let (q, qd) = (&x[..n], &x[n..2 * n]);
        for (k, (fiber, direct)) in posture
            .stiffnesses
            .iter_mut()
            .zip(point.fibers.iter().zip(&point.direct_partials))
        {
            *k = [
                fiber.d_force_d_mt_length,
                direct.d_force_d_lengthening_speed,
            ];
        }
        let mut buffers = [0.0; 32];
        let mut heap;
        let buffers: &mut [f64] = if 2 * n <= buffers.len() {
            &mut buffers[..2 * n]
        } else {
            heap = vec![0.0; 2 * n];
            &mut heap
        };
        let (shifted, qdd) = buffers.split_at_mut(n);
        let geometry = posture
            .shifted_geometry
            .get_or_insert_with(|| point.geometry.clone());
        for c in 0..n {
            let h = POSITION_STEP * q[c].abs().max(1.0);
            shifted.copy_from_slice(q);
            shifted[c] += h;
            self.accelerations_at(x, shifted, point, tau_ext, geometry, qdd)?;
            for (r, (a, a0)) in qdd.iter().zip(&point.accelerations).enumerate() {
                posture.accelerations_by_position[c * n + r] = (a - a0) / h;
            }
            for j in 0..m {
                let slope = (geometry.lengths[j] - point.geometry.lengths[j]) / h;
                posture.length_slopes[c * m + j] = slope;
                posture.speed_slopes[c * m + j] = speed_change(geometry, point, qd, j) / h;
            }
        }
        posture
            .arms
            .copy_from_slice(point.geometry.moment_arms.as_slice());
        let JacobianPosture {
            inverse_times_arms,
            accelerations_by_speed,
            arms,
            ..
        } = posture;
        self.dynamics
            .with_posture(q, |body| {
                inverse_times_arms.copy_from_slice(arms);
                // Without free coordinates (all locked) there is nothing to solve.
                if n > 0 {
                    for column in inverse_times_arms.chunks_exact_mut(n) {
                        body.solve_mass_matrix(column);
                    }
                }
                self.speed_differences(body, point, x, tau_ext, accelerations_by_speed);
            })
            .map_err(super::dynamics::multibody_error)
    }

    /// ∂q̈/∂q̇ at fixed forces at `point` into `out` (n x n), differenced at q's `body`.
    fn speed_differences(
        &self,
        body: &mut Posture<'_>,
        point: &ArmOutputs,
        x: &[f64],
        tau_ext: &[f64],
        out: &mut [f64],
    ) {
        let n = self.n_coordinates();
        let (q, qd) = (&x[..n], &x[n..2 * n]);
        let mut buffers = [0.0; 48];
        let mut heap;
        let buffers: &mut [f64] = if 3 * n <= buffers.len() {
            &mut buffers[..3 * n]
        } else {
            heap = vec![0.0; 3 * n];
            &mut heap
        };
        let (shifted, rest) = buffers.split_at_mut(n);
        let (tau, qdd) = rest.split_at_mut(n);
        for c in 0..n {
            let h = VELOCITY_STEP * qd[c].abs().max(1.0);
            shifted.copy_from_slice(qd);
            shifted[c] += h;
            for (t, (a, b)) in tau.iter_mut().zip(point.muscle_torques.iter().zip(tau_ext)) {
                *t = a + b;
            }
            self.limits.add_torques(q, shifted, tau);
            body.accelerations(shifted, tau, qdd);
            for (r, (a, a0)) in qdd.iter().zip(&point.accelerations).enumerate() {
                out[c * n + r] = (a - a0) / h;
            }
        }
    }

    /// The Jacobian at the evaluation `point` from `posture`, the posture part taken at the
    /// same or a nearby state, through `set` as [`ArmPlant::jacobian`] (see the module docs).
    pub fn jacobian_from_posture(
        &self,
        point: &ArmOutputs,
        posture: &JacobianPosture,
        mut set: impl FnMut(usize, usize, f64),
    ) {
        let (n, m) = (self.n_coordinates(), self.n_muscles());
        let (p, fibre) = (2 * n, |j: usize| 2 * n + m + j);
        let inverse_arms = |r: usize, j: usize| posture.inverse_times_arms[j * n + r];
        for c in 0..n {
            set(c, n + c, 1.0);
        }
        for c in 0..n {
            for r in 0..n {
                // The tendons' stiffnesses now, where the differences linearised with others.
                let correction: f64 = (0..m)
                    .map(|j| {
                        let [k, k_speed] = posture.stiffnesses[j];
                        let d = &point.direct_partials[j];
                        inverse_arms(r, j)
                            * ((point.fibers[j].d_force_d_mt_length - k)
                                * posture.length_slopes[c * m + j]
                                + (d.d_force_d_lengthening_speed - k_speed)
                                    * posture.speed_slopes[c * m + j])
                    })
                    .sum();
                set(
                    n + r,
                    c,
                    posture.accelerations_by_position[c * n + r] + correction,
                );
                // ∂q̈/∂q̇: the rigid part, and a rigid tendon's force through l̇_mt = -Aᵀ q̇.
                let direct: f64 = point
                    .direct_partials
                    .iter()
                    .enumerate()
                    .filter(|(_, d)| d.d_force_d_lengthening_speed != 0.0)
                    .map(|(j, d)| {
                        -inverse_arms(r, j)
                            * d.d_force_d_lengthening_speed
                            * posture.arms[j * n + c]
                    })
                    .sum();
                set(
                    n + r,
                    n + c,
                    posture.accelerations_by_speed[c * n + r] + direct,
                );
            }
            for (j, (fiber, d)) in point.fibers.iter().zip(&point.direct_partials).enumerate() {
                let mut value = fiber.d_velocity_d_mt_length * posture.length_slopes[c * m + j];
                if d.d_velocity_d_lengthening_speed != 0.0 {
                    value += d.d_velocity_d_lengthening_speed * posture.speed_slopes[c * m + j];
                    set(
                        fibre(j),
                        n + c,
                        -d.d_velocity_d_lengthening_speed * posture.arms[j * n + c],
                    );
                }
                set(fibre(j), c, value);
            }
        }
        for (j, (fiber, direct)) in point.fibers.iter().zip(&point.direct_partials).enumerate() {
            for r in 0..n {
                set(
                    n + r,
                    fibre(j),
                    inverse_arms(r, j) * fiber.d_force_d_fiber_length,
                );
                if direct.d_force_d_activation != 0.0 {
                    set(
                        n + r,
                        p + j,
                        inverse_arms(r, j) * direct.d_force_d_activation,
                    );
                }
            }
            set(p + j, p + j, point.activation_rates[j].1);
            set(fibre(j), p + j, fiber.d_velocity_d_activation);
            set(fibre(j), fibre(j), fiber.d_velocity_d_fiber_length);
        }
    }
}
