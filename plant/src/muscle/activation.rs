//! First-order muscle activation dynamics, eq. (4) of Fazekas, Szederkényi and Hangos,
//! "Linear and nonlinear control of musculoskeletal systems" (after Winters 1990):
//!
//! ```text
//! dq/dt = -(1/τ_act) (β + (1 - β) u) q + u / τ_act
//! ```
//!
//! `q` is the activation, `u` the neural excitation in [0, 1], `τ_act` the activation time
//! constant (fully excited muscle) and `τ_deact = τ_act / β` the deactivation time constant.
//! With `u` held constant the equation is linear in `q`, so a step has the exact solution
//! `q(t + h) = q∞ + (q(t) - q∞) exp(-k h)` with `k = (β + (1 - β) u) / τ_act` and
//! `q∞ = u / (β + (1 - β) u)`.

use serde::{Deserialize, Serialize};

/// Parameters of the activation dynamics (4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ActivationDynamics {
    /// τ_act [s]: time constant of activation when the muscle is fully excited (u = 1).
    pub activation_time_constant: f64,
    /// β [1]: ratio τ_act / τ_deact, so that the deactivation time constant is τ_act / β.
    pub deactivation_ratio: f64,
}

impl Default for ActivationDynamics {
    /// Table 2 of the elbow paper: τ_act = 0.012 s, β = 0.5.
    fn default() -> Self {
        Self {
            activation_time_constant: 0.012,
            deactivation_ratio: 0.5,
        }
    }
}

impl ActivationDynamics {
    /// The rate `k(u) = (β + (1 - β) u) / τ_act` [1/s] at which `q` approaches `q∞(u)`.
    pub fn rate(&self, excitation: f64) -> f64 {
        (self.deactivation_ratio + (1.0 - self.deactivation_ratio) * excitation)
            / self.activation_time_constant
    }

    /// dq/dt of eq. (4).
    pub fn derivative(&self, activation: f64, excitation: f64) -> f64 {
        -self.rate(excitation) * activation + excitation / self.activation_time_constant
    }

    /// ∂(dq/dt)/∂q, the activation's own Jacobian entry.
    pub fn d_derivative_d_activation(&self, excitation: f64) -> f64 {
        -self.rate(excitation)
    }

    /// ∂(dq/dt)/∂u, the input Jacobian entry.
    pub fn d_derivative_d_excitation(&self, activation: f64) -> f64 {
        (1.0 - (1.0 - self.deactivation_ratio) * activation) / self.activation_time_constant
    }

    /// The activation the muscle settles to under a constant excitation.
    pub fn steady_state(&self, excitation: f64) -> f64 {
        excitation / (self.deactivation_ratio + (1.0 - self.deactivation_ratio) * excitation)
    }

    /// The exact activation after `h` seconds of constant excitation.
    pub fn exact_step(&self, activation: f64, excitation: f64, h: f64) -> f64 {
        let target = self.steady_state(excitation);
        target + (activation - target) * (-self.rate(excitation) * h).exp()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_step_solves_the_ode() {
        let a = ActivationDynamics::default();
        let (q0, u, h) = (0.1, 0.7, 0.013);
        // Reference by many small RK4 steps.
        let n = 20_000;
        let dt = h / n as f64;
        let mut q = q0;
        for _ in 0..n {
            let k1 = a.derivative(q, u);
            let k2 = a.derivative(q + 0.5 * dt * k1, u);
            let k3 = a.derivative(q + 0.5 * dt * k2, u);
            let k4 = a.derivative(q + dt * k3, u);
            q += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        }
        assert!((a.exact_step(q0, u, h) - q).abs() < 1e-12);
    }

    #[test]
    fn steady_state_is_a_fixed_point() {
        let a = ActivationDynamics::default();
        for u in [0.0, 0.2, 0.5, 1.0] {
            assert!(a.derivative(a.steady_state(u), u).abs() < 1e-12);
        }
        assert_eq!(a.steady_state(1.0), 1.0);
        assert_eq!(a.steady_state(0.0), 0.0);
    }

    #[test]
    fn jacobian_entries_match_finite_differences() {
        let a = ActivationDynamics::default();
        let (q, u, e) = (0.3, 0.4, 1e-7);
        let dq = (a.derivative(q + e, u) - a.derivative(q - e, u)) / (2.0 * e);
        let du = (a.derivative(q, u + e) - a.derivative(q, u - e)) / (2.0 * e);
        assert!((dq - a.d_derivative_d_activation(u)).abs() < 1e-5);
        assert!((du - a.d_derivative_d_excitation(q)).abs() < 1e-5);
    }
}
