//! Static states of a [`SingleJointPlant`]: tendons in balance with their muscles at rest, and
//! the joint angles where the plant rests at zero excitation.

use super::{check_len, SingleJointPlant};
use crate::error::PlantError;
use crate::muscle::unit::MuscleTendonState;

impl SingleJointPlant {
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
            let e = m.evaluate(
                angle,
                MuscleTendonState {
                    angular_velocity: 0.0,
                    activation,
                    tendon_length: length,
                    tendon_velocity: 0.0,
                },
            );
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
