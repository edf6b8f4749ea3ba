//! `MuscleController.fmu`: muscle-level tracking control of the forward-dynamic arm
//! ([`controllers::muscle_control`]) for the shipped forearm with its exoskeleton, or for the
//! model in `resources/` as `cosim export controller` writes it. Its inputs are named as
//! Motion's and ArmPlant's outputs, so an SSP connects them name to name.

mod variables;

use std::path::Path;

use controllers::allocation::SavedWarmStarts;
use controllers::muscle_control::{Measurement, MuscleController, Reference};
use export_settings::arm::load_plant;
use export_settings::ExportKind;
use fmu::{Context, Declaration, DefaultExperiment, Model, ModelError, ModelInfo, Values};
use plant::models::arm_plant::ArmPlant;
use plant::models::musculoskeletal::Musculoskeletal;
use serde::{Deserialize, Serialize};

use variables::Variables;

pub const SETTINGS_FILE: &str = ExportKind::Controller.settings_file();

pub struct MuscleControllerFmu {
    controller: MuscleController,
    vars: Variables,
    /// The last communication step [s]: the horizon is max(T_lookahead, step).
    last_step: f64,
    /// The inputs of the instant being computed (storage kept between instants).
    inputs: variables::Inputs,
}

/// What carries from one instant to the next: the allocation's warm starts and the last step.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ControllerSnapshot {
    warm_starts: SavedWarmStarts,
    last_step: f64,
}

const DOCUMENTATION: &str = "\
Muscle-level tracking control of a forward-dynamic arm (ArmPlant.fmu), in the manner of
OpenSim's computed muscle control (Thelen, Anderson and Delp 2003), with the exoskeleton's share
from the three-step muscle force control of Ueda et al. At each instant t, with horizon
T = min(max(T_lookahead, communication step), 1 s) (a longer step is predicted 1 s ahead,
the longest lookahead; the motion's Taylor extrapolation means nothing beyond):

  qdd_d = qdd_ref + kv (qd_ref - qd) + kp (q_ref - q)           desired accelerations
  tau0  = M(q) qdd_d + C(q, qd) qd + G(q) - tau_limit(q, qd)     inverse dynamics
  [F_j(0), F_j(1)]  the tendon forces muscle j reaches at t + T with its excitation held at 0 or
                    1, from its measured a_j, l_m_j and its path length along the desired motion
                    (the plant's own activation and fibre dynamics, linearly implicit Euler)
  Step 1: f0 = argmin sum (f_j / PCSA_j)^2  s.t.  A(q) f = tau0,  F(0) <= f <= F(1)
  Step 2: fd = alpha o f0;  pd = argmin sum (p_i / C_i)^2  s.t.  E(q) p = tau0 - A fd,
          0 <= p <= p_max
  Step 3: f = argmin sum (f_j / PCSA_j)^2  s.t.  A f = tau0 - E p,  F(0) <= f <= F(1), with
          p = pd, or with assist_measured = true the delivered forces F_<a> (inputs, from
          PneumaticActuators: the muscles then make up for the actuators' pressure lag)
  u_j:    F_j(u_j) = f_j (Illinois regula falsi in [0, 1])

Outputs: u_<m>, fd_<m> (Step 3's f, the force each muscle is asked to deliver at t + T), f0_<m>,
pd_<a> (the driving forces PneumaticActuators.fmu turns into pressures), qdd_d_<c>, tau_<c>,
residual and feasible. Without exoskeleton actuators (OpenSim models) Steps 2 and 3 drop out:
static optimization with the muscles' reachable forces as bounds. An unreachable request is not
an error: the nearest admissible forces and excitations are used and feasible is false.

The outputs feed through from the inputs: computed whenever inputs changed and are read, and in
each doStep from the inputs set before it (for the step that follows, as a Gauss-Seidel master
steps the controller before the plant). At initialization they are instead the excitations
that hold the measured posture at rest: tau0 met by muscles in static equilibrium (activation
= excitation, fibres at rest, within the resting forces of activations 0 and 1), so that a plant
that starts its activations at its excitations (ArmPlant's a0_from_u = true) begins balanced. The allocation's warm starts and the
last step size are the FMU state, so a restored state continues bit for bit. l_m_ >= 0, alpha_ in [0, 100], kp, kv >= 0, T_lookahead in [1e-4, 1] s; NaN is refused by name.";

impl MuscleControllerFmu {
    fn declare_for(d: &mut Declaration, plant: ArmPlant) -> Result<Self, String> {
        let q0: Vec<f64> = plant
            .body()
            .free_coordinates()
            .iter()
            .map(|c| c.default)
            .collect();
        let n = plant.n_coordinates();
        let a0 = vec![variables::START_ACTIVATION; plant.n_muscles()];
        let x0 = plant
            .equilibrium_state(&q0, &vec![0.0; n], &a0)
            .map_err(|e| format!("the muscles' start state: {e}"))?;
        let start_lengths = &x0[2 * n + plant.n_muscles()..];
        let controller = MuscleController::new(plant).map_err(|e| e.to_string())?;
        let vars = Variables::declare(
            d,
            controller.plant(),
            controller.actuator_names(),
            start_lengths,
        );
        Ok(Self {
            controller,
            vars,
            last_step: 0.0,
            inputs: variables::Inputs::default(),
        })
    }

    /// The outputs from the inputs: the tracking law, or at initialization the excitations
    /// that hold the measured posture at rest.
    fn compute(&mut self, v: &mut Values, at_rest: bool) -> Result<(), ModelError> {
        self.vars.inputs_into(v, &mut self.inputs);
        let i = &self.inputs;
        let reference = Reference {
            q: &i.q_ref,
            qd: &i.qd_ref,
            qdd: &i.qdd_ref,
        };
        let measured = Measurement {
            q: &i.q,
            qd: &i.qd,
            activation: &i.activation,
            fiber_length: &i.fiber_length,
            assist: i.assist.as_deref(),
        };
        let gains = self.vars.gains(v);
        let output = if at_rest {
            self.controller.hold(reference, measured, &i.ratios, gains)
        } else {
            let horizon = self
                .vars
                .lookahead(v)
                .max(self.last_step)
                .min(variables::LONGEST_LOOKAHEAD);
            self.controller
                .control(reference, measured, &i.ratios, gains, horizon)
        }
        .map_err(|e| ModelError::Error(e.to_string()))?;
        self.vars.write(v, &output);
        Ok(())
    }
}

impl Model for MuscleControllerFmu {
    type Snapshot = ControllerSnapshot;

    fn info() -> ModelInfo {
        ModelInfo::new(
            "MuscleController",
            "Muscle-level tracking control of the forward-dynamic arm: PD, inverse dynamics, three-step allocation with the exoskeleton, excitations",
            DOCUMENTATION,
            DefaultExperiment::until(4.0, 1e-3),
        )
    }

    fn declare(d: &mut Declaration) -> Self {
        let plant = ArmPlant::new(Musculoskeletal::forearm())
            .unwrap_or_else(|e| panic!("the shipped forearm makes no plant: {e}"));
        Self::declare_for(d, plant)
            .unwrap_or_else(|e| panic!("the shipped forearm makes no controller: {e}"))
    }

    fn configure(resources: Option<&Path>) -> Result<(ModelInfo, Declaration, Self), String> {
        let (identifier, plant) =
            load_plant(resources, ExportKind::Controller, "MuscleController")?;
        let mut info = Self::info();
        if identifier != info.model_identifier {
            info.description = format!("{} for {}", info.description, identifier).into();
            info.model_identifier = identifier.into();
        }
        let mut d = Declaration::new();
        let model = Self::declare_for(&mut d, plant)?;
        Ok((info, d, model))
    }

    fn initialize(&mut self, v: &mut Values, _: &Context) -> Result<(), ModelError> {
        self.controller.reset_warm_starts();
        self.last_step = 0.0;
        self.compute(v, true)
    }

    fn do_step(&mut self, v: &mut Values, _t: f64, h: f64, _: &Context) -> Result<(), ModelError> {
        self.last_step = h;
        self.compute(v, false)
    }

    fn update_outputs(&mut self, v: &mut Values) -> Result<(), ModelError> {
        self.compute(v, false)
    }

    fn snapshot(&self) -> ControllerSnapshot {
        ControllerSnapshot {
            warm_starts: self.controller.warm_starts(),
            last_step: self.last_step,
        }
    }

    fn restore(&mut self, _: &Values, s: &ControllerSnapshot) -> Result<(), ModelError> {
        self.controller
            .set_warm_starts(&s.warm_starts)
            .map_err(|e| ModelError::Error(format!("saved warm start: {e}")))?;
        self.last_step = s.last_step;
        Ok(())
    }
}

fmu::export_fmu!(MuscleControllerFmu);
