//! `PneumaticActuators.fmu`: the exoskeleton's McKibben actuators (Step 4 of Ueda et al.): for
//! each actuator, the pressure that makes it pull the desired driving force at its current
//! length, first-order pressure dynamics toward it, and the force it delivers.
//! See [`plant::pneumatic`].

use fmu::{
    Boolean, Context, Declaration, DefaultExperiment, Handle, Model, ModelError, ModelInfo, Real,
    Values, VariableId,
};
use plant::arm::ArmModel;
use plant::pneumatic::{McKibben, PneumaticError, PressureDynamics};

/// The handles of one actuator.
struct ActuatorVars {
    name: String,
    /// pd_<a> [N]: desired driving force p_d (Step 2).
    desired_force: Real,
    /// l_<a> [m]: current length.
    length: Real,
    /// C_<a> [m²], alpha0_<a> [rad], L0_<a> [m], P_max_<a> [Pa].
    cross_section_area: Real,
    braid_angle: Real,
    rest_length: Real,
    max_pressure: Real,
    /// P_cmd_<a> [Pa]: Step 4's pressure (saturated).
    command: Real,
    /// P_<a> [Pa]: pressure after the valve and line dynamics.
    pressure: Real,
    /// F_<a> [N]: delivered force at P and l.
    force: Real,
    /// saturated_<a>: the command could not be met and was set to P_max.
    saturated: Boolean,
}

pub struct PneumaticActuators {
    actuators: Vec<ActuatorVars>,
    time_constant: Real,
    start_settled: Boolean,
    all_feasible: Boolean,
}

/// The largest braid angle at which a McKibben actuator still contracts: acos(1/√3) = 54.7°.
const NEUTRAL_BRAID_ANGLE: f64 = 0.955_316_618_124_509_3;

const DOCUMENTATION: &str = "\
Step 4 of Ueda, Ming, Hyodo, Shimada and Oya, 'Individual muscle control using an exoskeleton
robot for muscle function testing': the exoskeleton's pneumatic actuators turn the Step 2
driving forces p_d into pressures (the paper's 'stiffness and equilibrium point of the actuator
are calculated for a given driving-force and the length, which finally gives a desired
pressure'). One McKibben actuator per exoskeleton actuator of plant/models/forearm.toml.

Static force (ideal McKibben: Chou and Hannaford 1996, eq. 4; Tondu and Lopez 2000, eq. 5):
  F(P, eps) = C P [a (1 - eps)^2 - b],  a = 3 / tan^2 alpha0,  b = 1 / sin^2 alpha0,
  eps = (L0 - l) / L0;  the delivered (tension) force is max(F, 0).
Spring form: F = K(P, l) (l - l_eq), l_eq = L0 sqrt(b / a), K = C P a (l + l_eq) / L0^2.
Step 4 command, for the inputs pd (N) and l (m):
  P_cmd = pd / (C [a (l / L0)^2 - b])                   when 0 < P_cmd <= P_max,
  P_cmd = 0                                             when pd = 0,
  P_cmd = P_max and saturated = true                    when l <= l_eq (the actuator cannot
                                                        pull) or the pressure would exceed P_max.
Pressure dynamics (valve and line, first order):  dP/dt = (P_cmd - P) / tau_p, stepped by its
exact solution P(t+h) = P_cmd + (P(t) - P_cmd) exp(-h / tau_p) with the inputs held over the
step. Outputs: P (Pa), F = max(F(P, eps(l)), 0) (N) at the end of the step, P_cmd, saturated_<a>
and feasible (no actuator saturated). Once P has settled, F = pd wherever feasible.

Parameters per actuator, defaults from the model file: C = 1.0e-4 pi m^2, P_max = 0.4 MPa and
p_max = 60 N (Ueda et al.); the braid angle alpha0 = 38.3 deg, from 60 N at 0.4 MPa and the rated
contraction 20 % (source key [McKibben] of the model file; the paper gives no braid angle); L0,
the longest length over the coordinate ranges ([EXO]). tau_p = 0.05 s is an ASSUMPTION: the
paper gives no valve or line data (electromagnetic valves, Fig. 4b); set it for a real device.
start_settled = true starts P at the command for the start inputs (else at 0 Pa, vented).
Parameters are refused by fmi2SetReal outside their ranges: C, L0, P_max > 0, alpha0 in
(0, 54.7 deg), tau_p >= 1e-6 s.
Inputs: pd_ >= 0 (an actuator only pulls), l_ >= 0; their start values are no force and the
model's lengths at q = 0. A length at or below l_eq (0 included, as a master may pass before the
exoskeleton's first output in a cycle) cannot pull: F = 0, and a nonzero pd saturates.";

/// The parameter if positive; its name is formatted only for the error (this runs every step).
fn positive(v: &Values, h: Real, name: impl FnOnce() -> String) -> Result<f64, ModelError> {
    let x = v[h];
    if x > 0.0 && x.is_finite() {
        Ok(x)
    } else {
        Err(ModelError::Error(format!("{} = {x}: expected > 0", name())))
    }
}

impl PneumaticActuators {
    fn mckibben(&self, v: &Values, a: &ActuatorVars) -> Result<McKibben, ModelError> {
        let braid_angle = v[a.braid_angle];
        if !(braid_angle > 0.0 && braid_angle < NEUTRAL_BRAID_ANGLE) {
            return Err(ModelError::Error(format!(
                "alpha0_{} = {braid_angle} rad: a McKibben actuator contracts only for braid angles in (0, {NEUTRAL_BRAID_ANGLE}) rad (54.7 deg)",
                a.name
            )));
        }
        Ok(McKibben {
            cross_section_area: positive(v, a.cross_section_area, || format!("C_{}", a.name))?,
            braid_angle,
            rest_length: positive(v, a.rest_length, || format!("L0_{}", a.name))?,
            max_pressure: positive(v, a.max_pressure, || format!("P_max_{}", a.name))?,
        })
    }

    /// Step 4: the commanded pressure and whether it had to be saturated.
    fn command(act: &McKibben, force: f64, length: f64) -> Result<(f64, bool), ModelError> {
        if force == 0.0 {
            return Ok((0.0, false));
        }
        match act.pressure_for_force(force, length) {
            Ok(p) => Ok((p.min(act.max_pressure), false)),
            Err(PneumaticError::TooShort { .. }) | Err(PneumaticError::PressureTooHigh { .. }) => {
                Ok((act.max_pressure, true))
            }
            Err(e @ PneumaticError::NegativeForce { .. }) => Err(ModelError::Error(e.to_string())),
        }
    }

    /// Sets P_cmd, saturated and F from the inputs and the current pressure.
    fn update(&self, v: &mut Values) -> Result<(), ModelError> {
        let mut feasible = true;
        for a in &self.actuators {
            let act = self.mckibben(v, a)?;
            let (command, saturated) = Self::command(&act, v[a.desired_force], v[a.length])?;
            v[a.command] = command;
            v[a.saturated] = saturated;
            feasible &= !saturated;
            v[a.force] = act.tension(v[a.pressure], v[a.length]);
        }
        v[self.all_feasible] = feasible;
        Ok(())
    }
}

impl Model for PneumaticActuators {
    type Snapshot = ();

    fn info() -> ModelInfo {
        ModelInfo::new(
            "PneumaticActuators",
            "McKibben actuators of the exoskeleton (Ueda et al., Step 4): pressures for desired driving forces, first-order pressure dynamics, delivered forces",
            DOCUMENTATION,
            DefaultExperiment::until(1.0, 1e-3),
        )
    }

    fn declare(d: &mut Declaration) -> Self {
        let model = ArmModel::default_forearm();
        let lengths_at_zero = model.actuator_lengths(&vec![0.0; model.n_coordinates()]);
        let time_constant: Real = d
            .real(
                "tau_p",
                "Time constant of the pressure dynamics (valve and line), all actuators",
            )
            .parameter()
            .unit("s")
            .min(1e-6)
            .start(0.05)
            .into();
        let start_settled: Boolean = d
            .boolean(
                "start_settled",
                "Start each pressure at its command for the start inputs (else at 0 Pa)",
            )
            .parameter()
            .start(false)
            .into();
        let mut actuators = Vec::new();
        for (j, name) in model.actuator_names().iter().enumerate() {
            let mck = model.mckibben(j);
            let desired_force = d.pulling_force_input(
                &format!("pd_{name}"),
                &format!("Desired driving force p_d of {name} (Step 2)"),
            );
            let length: Real = d
                .real(&format!("l_{name}"), &format!("Length of {name}"))
                .input()
                .unit("m")
                .min(0.0)
                .start(lengths_at_zero[j])
                .into();
            // C, L0 and P_max > 0; a braid angle in (0, 54.7 deg), where the actuator contracts.
            let param =
                |d: &mut Declaration, n: &str, what: &str, unit: &str, start: f64| -> Real {
                    let b = d
                        .real(&format!("{n}_{name}"), &format!("{what} of {name}"))
                        .parameter()
                        .unit(unit)
                        .positive();
                    let b = if n == "alpha0" {
                        b.below(NEUTRAL_BRAID_ANGLE)
                    } else {
                        b
                    };
                    b.start(start).into()
                };
            let cross_section_area = param(
                d,
                "C",
                "Cross-section C = pi r0^2",
                "m2",
                mck.cross_section_area,
            );
            let braid_angle = param(
                d,
                "alpha0",
                "Braid angle to the axis at rest length",
                "rad",
                mck.braid_angle,
            );
            let rest_length = param(
                d,
                "L0",
                "Rest length (zero contraction)",
                "m",
                mck.rest_length,
            );
            let max_pressure = param(d, "P_max", "Largest gauge pressure", "Pa", mck.max_pressure);
            let inputs = [desired_force.id(), length.id()];
            let command: Real = d
                .real(
                    &format!("P_cmd_{name}"),
                    &format!("Step 4 pressure command of {name} (P_max when saturated)"),
                )
                .output()
                .unit("Pa")
                .feedthrough(&inputs)
                .into();
            let saturated = d.flag_output(
                &format!("saturated_{name}"),
                &format!("{name} cannot pull p_d at its length within P_max: commanded P_max"),
                &inputs,
            );
            let pressure: Real = d
                .real(
                    &format!("P_{name}"),
                    &format!("Gauge pressure of {name} (first-order lag behind P_cmd)"),
                )
                .output()
                .unit("Pa")
                .into();
            let force: Real = d
                .real(
                    &format!("F_{name}"),
                    &format!("Force {name} delivers at its pressure and length"),
                )
                .output()
                .unit("N")
                .feedthrough(&[length.id()])
                .into();
            actuators.push(ActuatorVars {
                name: name.to_string(),
                desired_force,
                length,
                cross_section_area,
                braid_angle,
                rest_length,
                max_pressure,
                command,
                pressure,
                force,
                saturated,
            });
        }
        let all_inputs: Vec<VariableId> = actuators
            .iter()
            .flat_map(|a| [a.desired_force.id(), a.length.id()])
            .collect();
        let all_feasible = d.flag_output(
            "feasible",
            "No actuator saturated: every pressure command meets its p_d",
            &all_inputs,
        );
        Self {
            actuators,
            time_constant,
            start_settled,
            all_feasible,
        }
    }

    fn initialize(&mut self, v: &mut Values, _: &Context) -> Result<(), ModelError> {
        positive(v, self.time_constant, || "tau_p".into())?;
        for a in &self.actuators {
            v[a.pressure] = 0.0;
        }
        self.update(v)?;
        if v[self.start_settled] {
            for a in &self.actuators {
                v[a.pressure] = v[a.command];
            }
            self.update(v)?;
        }
        Ok(())
    }

    fn do_step(&mut self, v: &mut Values, _t: f64, h: f64, _: &Context) -> Result<(), ModelError> {
        // The command for the inputs held over the step (set before this doStep).
        self.update(v)?;
        let dynamics = PressureDynamics {
            time_constant: positive(v, self.time_constant, || "tau_p".into())?,
        };
        for a in &self.actuators {
            v[a.pressure] = dynamics.exact_step(v[a.pressure], v[a.command], h);
        }
        self.update(v)
    }

    fn update_outputs(&mut self, v: &mut Values) -> Result<(), ModelError> {
        self.update(v)
    }

    fn snapshot(&self) {}

    fn restore(&mut self, _: &Values, _: &()) -> Result<(), ModelError> {
        Ok(())
    }
}

fmu::export_fmu!(PneumaticActuators);
