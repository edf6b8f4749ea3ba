//! A McKibben-type pneumatic artificial muscle: static force from pressure and contraction, the
//! stiffness and equilibrium point that turn a desired force at a given length into a pressure
//! (Step 4 of Ueda et al.), and first-order pressure dynamics.
//!
//! **Static force** (Chou and Hannaford 1996, "Measurement and modeling of McKibben pneumatic
//! artificial muscles", IEEE Trans. Robot. Autom. 12(1), eq. (4); written in contraction by
//! Tondu and Lopez 2000, "Modeling and control of McKibben artificial muscle robot actuators",
//! IEEE Control Syst. Mag. 20(2), eq. (5)). A braid of inextensible threads at initial angle α0
//! to the actuator's axis, initial radius r0 and rest length L0, at gauge pressure P and
//! contraction ε = (L0 - l) / L0, pulls with
//!
//! ```text
//! F(P, ε) = C P [a (1 - ε)² - b],    C = π r0²,  a = 3 / tan² α0,  b = 1 / sin² α0
//! ```
//!
//! `C` is the actuator cross-section of eq. (2) of Ueda et al. (C = 1e-4 π m² for their
//! 20 mm actuators). The force vanishes at the largest contraction ε_max = 1 - 1/(√3 cos α0).
//! The ideal model neglects the rubber's elasticity and the end effects (Tondu and Lopez's
//! correction factor k), and it is linear in P.
//!
//! **Stiffness and equilibrium point.** At a fixed pressure the force is a spring in the length
//! `l = L0 (1 - ε)`:
//!
//! ```text
//! F = K(P, l) (l - l_eq),   l_eq = L0 √(b / a),   K(P, l) = C P a (l + l_eq) / L0²
//! ∂F/∂l = 2 C P a l / L0²   (tangent stiffness)
//! ```
//!
//! so for a desired force F_d at the model's length l (Step 4) the pressure is
//! `P_d = F_d / (C [a (l/L0)² - b])`, refused when l ≤ l_eq (the actuator cannot pull there)
//! or when P_d exceeds the largest pressure.
//!
//! **Pressure dynamics.** The valve and line are a first-order lag, dP/dt = (P_cmd - P) / τ_p,
//! stepped by its exact solution for a command held over the step. τ_p depends on the valves and
//! tubing and is not given in Ueda et al.: the caller supplies it.
//!
//! **The paper's actuators.** Ueda et al. give 20 mm diameter, 0.4 MPa and 60 N at most, but no
//! braid angle. [`McKibben::from_rated_force`] picks α0 so that the force at the largest
//! pressure and a chosen contraction equals the largest force. With zero contraction (the
//! paper's 60 N read as the force at rest length and 0.4 MPa) α0 = 49.3° and ε_max = 11.4 %, a
//! stroke no routing of a 4-DOF forearm device fits. The shipped model
//! (`plant/models/forearm.toml`, source key `[McKibben]`) rates 60 N at 20 % contraction:
//! α0 = 38.3°, ε_max = 26.5 % (standard McKibben actuators contract up to typically 25 %), so
//! 60 N at 0.4 MPa is available over the whole 0-20 % stroke, and the attachment geometry keeps
//! every actuator within it over the workspace.

use std::f64::consts::PI;
use std::fmt;

use serde::{Deserialize, Serialize};

/// Why a pressure could not be found for a desired force.
#[derive(Debug, Clone, PartialEq)]
pub enum PneumaticError {
    /// The desired force is negative: an actuator only pulls.
    NegativeForce { force: f64 },
    /// At this length the actuator is at or past its largest contraction and cannot pull.
    TooShort {
        length: f64,
        equilibrium_length: f64,
    },
    /// The pressure needed exceeds the largest pressure.
    PressureTooHigh { pressure: f64, max_pressure: f64 },
}

impl fmt::Display for PneumaticError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PneumaticError::NegativeForce { force } => {
                write!(
                    f,
                    "desired force {force} N is negative: an actuator only pulls"
                )
            }
            PneumaticError::TooShort {
                length,
                equilibrium_length,
            } => write!(
                f,
                "length {length} m is at or below the zero-force length {equilibrium_length} m: \
                 the actuator cannot pull"
            ),
            PneumaticError::PressureTooHigh {
                pressure,
                max_pressure,
            } => write!(
                f,
                "pressure {pressure} Pa needed exceeds the largest pressure {max_pressure} Pa"
            ),
        }
    }
}

impl std::error::Error for PneumaticError {}

/// The static McKibben model (Chou and Hannaford 1996; Tondu and Lopez 2000).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct McKibben {
    /// C = π r0² [m²]: cross-section at rest.
    pub cross_section_area: f64,
    /// α0 [rad]: braid angle to the actuator's axis at rest length.
    pub braid_angle: f64,
    /// L0 [m]: rest length (zero contraction).
    pub rest_length: f64,
    /// Largest gauge pressure [Pa].
    pub max_pressure: f64,
}

/// The spring an actuator is at one pressure and length: F = K (l - l_eq).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorSpring {
    /// K [N/m]: secant stiffness, F / (l - l_eq).
    pub stiffness: f64,
    /// ∂F/∂l [N/m]: tangent stiffness.
    pub tangent_stiffness: f64,
    /// l_eq [m]: equilibrium point, the length at which the force vanishes.
    pub equilibrium_length: f64,
}

impl McKibben {
    /// Picks α0 so that F(max_pressure, rated_contraction) = max_force:
    /// cos² α0 = (1 + ρ) / (3 (1 - ε)² + ρ) with ρ = F_max / (C P_max).
    pub fn from_rated_force(
        cross_section_area: f64,
        max_pressure: f64,
        max_force: f64,
        rated_contraction: f64,
        rest_length: f64,
    ) -> Self {
        let rho = max_force / (cross_section_area * max_pressure);
        let s = 1.0 - rated_contraction;
        let cos2 = (1.0 + rho) / (3.0 * s * s + rho);
        Self {
            cross_section_area,
            braid_angle: cos2.sqrt().acos(),
            rest_length,
            max_pressure,
        }
    }

    /// a = 3 / tan² α0.
    pub fn a(&self) -> f64 {
        3.0 / self.braid_angle.tan().powi(2)
    }
    /// b = 1 / sin² α0.
    pub fn b(&self) -> f64 {
        1.0 / self.braid_angle.sin().powi(2)
    }
    /// r0 [m]: radius at rest.
    pub fn rest_radius(&self) -> f64 {
        (self.cross_section_area / PI).sqrt()
    }
    /// ε = (L0 - l) / L0.
    pub fn contraction(&self, length: f64) -> f64 {
        (self.rest_length - length) / self.rest_length
    }
    /// ε_max = 1 - √(b/a) = 1 - 1 / (√3 cos α0): the contraction at which the force vanishes.
    pub fn max_contraction(&self) -> f64 {
        1.0 - (self.b() / self.a()).sqrt()
    }
    /// l_eq = L0 √(b/a) [m]: the zero-force length (independent of P in the ideal model).
    pub fn equilibrium_length(&self) -> f64 {
        self.rest_length * (self.b() / self.a()).sqrt()
    }
    /// F(P, ε) = C P [a (1 - ε)² - b] [N]. Negative where the ideal braid would push, which a
    /// real actuator cannot: see [`McKibben::tension`].
    pub fn force(&self, pressure: f64, contraction: f64) -> f64 {
        let s = 1.0 - contraction;
        self.cross_section_area * pressure * (self.a() * s * s - self.b())
    }
    /// max(F, 0) at a length [N]: the tension the actuator transmits.
    pub fn tension(&self, pressure: f64, length: f64) -> f64 {
        self.force(pressure, self.contraction(length)).max(0.0)
    }
    /// The spring at pressure P and length l.
    pub fn spring(&self, pressure: f64, length: f64) -> ActuatorSpring {
        let k = self.cross_section_area * pressure * self.a() / self.rest_length.powi(2);
        let l_eq = self.equilibrium_length();
        ActuatorSpring {
            stiffness: k * (length + l_eq),
            tangent_stiffness: 2.0 * k * length,
            equilibrium_length: l_eq,
        }
    }
    /// Step 4 of Ueda et al.: the pressure that makes the actuator pull `force` at `length`,
    /// P_d = F_d / (C [a (l/L0)² - b]).
    pub fn pressure_for_force(&self, force: f64, length: f64) -> Result<f64, PneumaticError> {
        if force < 0.0 {
            return Err(PneumaticError::NegativeForce { force });
        }
        let s = length / self.rest_length;
        let per_pressure = self.cross_section_area * (self.a() * s * s - self.b());
        if per_pressure <= 0.0 {
            return Err(PneumaticError::TooShort {
                length,
                equilibrium_length: self.equilibrium_length(),
            });
        }
        let pressure = force / per_pressure;
        if pressure > self.max_pressure * (1.0 + 1e-12) {
            return Err(PneumaticError::PressureTooHigh {
                pressure,
                max_pressure: self.max_pressure,
            });
        }
        Ok(pressure)
    }
}

/// First-order pressure dynamics dP/dt = (P_cmd - P) / τ_p.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PressureDynamics {
    /// τ_p [s]: time constant of valve and line (not given in Ueda et al.; set by the caller).
    pub time_constant: f64,
}

impl PressureDynamics {
    /// dP/dt [Pa/s].
    pub fn derivative(&self, pressure: f64, command: f64) -> f64 {
        (command - pressure) / self.time_constant
    }
    /// P(t + h) = P_cmd + (P(t) - P_cmd) exp(-h / τ_p), exact for a command held over the step.
    pub fn exact_step(&self, pressure: f64, command: f64, h: f64) -> f64 {
        command + (pressure - command) * (-h / self.time_constant).exp()
    }
}
