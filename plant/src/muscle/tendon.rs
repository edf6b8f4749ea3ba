//! The second-order tendon of eqs. (7)-(8):
//!
//! ```text
//! dl_T/dt = v_T                                                      (7)
//! dv_T/dt = -(k_T (l_T - l_T_slack) + s_T v_T - F) / z_T              (8)
//! ```
//!
//! `F` is the muscle force (3) pulling on the tendon. The spring is linear in both directions, as
//! printed. **Gap choice:** Table 2 leaves k_T blank; the text fixes it by a 4 % tendon strain at
//! the maximal isometric force (after Zajac 1989, the paper's ref. [18]):
//! k_T = F_max / (0.04 l_T_slack) = 1000 / 0.004 = 2.5e5 N/m.

use serde::{Deserialize, Serialize};

/// Tendon strain at the maximal isometric force used to derive k_T from the paper's text.
pub const TENDON_STRAIN_AT_MAX_FORCE: f64 = 0.04;

/// Parameters of the tendon.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Tendon {
    /// l_T_slack [m]: tendon length at zero force.
    pub slack_length: f64,
    /// k_T [N/m]: stiffness (gap: F_max / (0.04 l_T_slack)).
    pub stiffness: f64,
    /// s_T [N s/m]: damping.
    pub damping: f64,
    /// z_T [N s²/m]: inertial coefficient of eq. (8) (a mass, in kg).
    pub inertia: f64,
}

impl Default for Tendon {
    /// Table 2 (l_T_slack = 0.1 m, s_T = 1e4 N s/m, z_T = 1 N s²/m) with k_T from 4 % strain at
    /// F_max = 1000 N.
    fn default() -> Self {
        Self::with_strain_at_max_force(0.1, 1000.0, TENDON_STRAIN_AT_MAX_FORCE, 1e4, 1.0)
    }
}

impl Tendon {
    /// A tendon whose stiffness stretches it by `strain` under `max_force`.
    pub fn with_strain_at_max_force(
        slack_length: f64,
        max_force: f64,
        strain: f64,
        damping: f64,
        inertia: f64,
    ) -> Self {
        Self {
            slack_length,
            stiffness: max_force / (strain * slack_length),
            damping,
            inertia,
        }
    }

    /// The spring-damper force k_T (l_T - l_T_slack) + s_T v_T [N].
    pub fn force(&self, length: f64, velocity: f64) -> f64 {
        self.stiffness * (length - self.slack_length) + self.damping * velocity
    }

    /// dv_T/dt of eq. (8) under muscle force `muscle_force`.
    pub fn acceleration(&self, length: f64, velocity: f64, muscle_force: f64) -> f64 {
        (muscle_force - self.force(length, velocity)) / self.inertia
    }

    /// The length at which the static tendon carries `force`.
    pub fn static_length(&self, force: f64) -> f64 {
        self.slack_length + force / self.stiffness
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_stiffness_gives_four_percent_at_max_force() {
        let t = Tendon::default();
        assert_eq!(t.stiffness, 2.5e5);
        assert!((t.static_length(1000.0) / t.slack_length - 1.04).abs() < 1e-12);
        assert!(t.acceleration(t.static_length(300.0), 0.0, 300.0).abs() < 1e-9);
    }
}
