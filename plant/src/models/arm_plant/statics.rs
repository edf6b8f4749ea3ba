//! The arm plant's initial state: the posture and speeds given, each muscle's fibre in
//! equilibrium with its tendon at its initial activation (as OpenSim's `equilibrateMuscles`).

use super::ArmPlant;
use crate::error::PlantError;

impl ArmPlant {
    /// x0 = [q0, q̇0, a0, l_m0] with l_m0 the equilibrium fibre lengths at (a0, l_mt(q0)).
    /// Errors name the coordinate or muscle whose value is not admissible.
    pub fn equilibrium_state(
        &self,
        q0: &[f64],
        qd0: &[f64],
        a0: &[f64],
    ) -> Result<Vec<f64>, PlantError> {
        let (n, m) = (self.n_coordinates(), self.n_muscles());
        for (what, v, len) in [("q0", q0, n), ("qd0", qd0, n), ("a0", a0, m)] {
            if v.len() != len {
                return Err(PlantError::DimensionMismatch {
                    what: what.into(),
                    expected: len,
                    found: v.len(),
                });
            }
        }
        for (i, &v) in q0.iter().chain(qd0).enumerate() {
            if !v.is_finite() {
                return Err(PlantError::InvalidState {
                    name: self.state_name(i),
                    value: v,
                    expected: "a finite value".into(),
                });
            }
        }
        for (j, &a) in a0.iter().enumerate() {
            if !(0.0..=1.0).contains(&a) {
                return Err(PlantError::InvalidState {
                    name: self.state_name(2 * n + j),
                    value: a,
                    expected: "an activation in [0, 1]".into(),
                });
            }
        }
        let geometry = self.geometry(q0)?;
        let mut x = Vec::with_capacity(self.n_states());
        x.extend_from_slice(q0);
        x.extend_from_slice(qd0);
        x.extend_from_slice(a0);
        for (j, muscle) in self.muscles.iter().enumerate() {
            let length = muscle
                .equilibrium_fiber_length(a0[j], geometry.lengths[j])
                .map_err(|e| PlantError::NoEquilibrium {
                    message: format!(
                        "muscle {} at l_mt = {} m, activation {}: {e}",
                        self.muscle_names[j], geometry.lengths[j], a0[j]
                    ),
                })?;
            x.push(length);
        }
        Ok(x)
    }
}
