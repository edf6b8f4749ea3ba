//! `ArmPlant.fmu`: the forward-dynamic arm of [`plant::models::arm_plant`] (the shipped
//! forearm by default; a user's model from `resources/` as `cosim export plant` writes it),
//! integrated inside each doStep with diffsol's ESDIRK34.

mod variables;

use std::path::Path;
use std::sync::Arc;

use export_settings::arm::load_plant;
use export_settings::ExportKind;
use fmu::{Context, Declaration, DefaultExperiment, Model, ModelError, ModelInfo, Values};
use plant::integration::arm_simulation::{ArmSimulation, ArmSnapshot};
use plant::models::arm_plant::ArmPlant;
use plant::models::musculoskeletal::Musculoskeletal;

use variables::Variables;

pub const SETTINGS_FILE: &str = ExportKind::Plant.settings_file();

pub struct ArmPlantFmu {
    plant: Arc<ArmPlant>,
    vars: Variables,
    simulation: Option<ArmSimulation>,
    /// The inputs (u, τ_ext) read for a step or the outputs (storage reused).
    inputs: (Vec<f64>, Vec<f64>),
}

const DOCUMENTATION: &str = "\
A musculoskeletal arm that moves under its muscles and external (exoskeleton) torques:

  M(q) qdd + C(q, qd) qd + G(q) = A(q) f_T + tau_ext + tau_limit(q, qd)
  da/dt   = (u - a) / tau(a, u)            (Thelen 2003: tau_act (0.5 + 1.5 a) when u > a,
                                             tau_deact / (0.5 + 1.5 a) otherwise)
  dl_m/dt = v_m(a, l_m, l_mt(q))           (the force-velocity curve inverted at the force
                                             balance f_T = (a f_L f_V + f_PE) F0 cos(phi))
  f_T     = F0 f_SE((l_mt(q) - l_m cos(phi)) / l_s - 1)

States: q_<c>, qd_<c> per free coordinate, a_<m>, l_m_<m> per muscle. Every muscle is OpenSim
4.6's Thelen2003Muscle (plant/src/muscle/thelen/, bit-identical to OpenSim on arm26): for
.osim files with the file's properties; for the project's TOML models with F0 = sigma PCSA, the
file's optimal fibre length, and the tendon slack length that puts the fibre at that length at
the middle of the coordinate ranges. Path lengths and moment arms r = -dl_mt/dq come from the
model's path geometry (OpenSim's wrapping for .osim files); the segment tree's dynamics from its
bodies' masses, centres of mass and inertias (Pin, Weld and Custom joints; coupled coordinates
folded in through their couplers; locked coordinates held). tau_limit: a stiff one-sided spring
and damper beyond each end of a coordinate's range, zero inside it.

The muscles start in equilibrium with their tendons at a0_<m> (as OpenSim's
equilibrateMuscles), from q0_<c>, qd0_<c>. a0_<m> starts at the same value as u_<m>; with
a0_from_u = true every activation starts at its excitation u_<m> as set at initialization (a
controller's excitations that hold the start posture, as MuscleController gives them).
Outputs r_<c>_<m>, f_<m>, v_m_<m>, l_mt_<m>, qdd_<c> and tau_muscle_<c> are computed when read,
at the end of the step with the step's inputs. Inputs outside their ranges (u in [0, 1]) or
NaN are refused by name. A failed step returns fmi2Discard and leaves the state at the start of
the step; fmi2SetFMUstate continues bit-identically (ESDIRK34 restarts every doStep from
(t, x, f, h), f the last doStep's final stage derivative with q̈ made for the new external
torques, and the saved state holds what the restart reads).
Exported with --path-surrogate, the path lengths and moment arms come from a surrogate fitted
once at export to the exact geometry (plant/src/models/path_surrogate/: tensor-product cubic
stencils per muscle over the coordinates it spans), kept in resources/path_surrogate.bin;
with --coarse-grids exact the muscles whose grid the fitting budget makes coarse are computed
on their exact paths instead (MoBL's ECRL, ECRB, FCU and EDCM: about ten times the cost).";

impl ArmPlantFmu {
    fn declare_for(d: &mut Declaration, plant: ArmPlant) -> Self {
        let vars = Variables::declare(d, &plant);
        Self {
            plant: Arc::new(plant),
            vars,
            simulation: None,
            inputs: (Vec::new(), Vec::new()),
        }
    }

    fn new_simulation(
        &self,
        v: &Values,
        x0: Option<&[f64]>,
        t0: f64,
    ) -> Result<ArmSimulation, ModelError> {
        let error = |e: plant::PlantError| ModelError::Error(e.to_string());
        let x0 = match x0 {
            Some(x) => x.to_vec(),
            None => {
                let (q0, qd0, a0) = self.vars.initial_state(v);
                self.plant
                    .equilibrium_state(&q0, &qd0, &a0)
                    .map_err(error)?
            }
        };
        let (rtol, atol) = self.vars.tolerances(v);
        ArmSimulation::new(self.plant.clone(), &x0, t0, rtol, atol).map_err(error)
    }

    fn write_derived(&mut self, v: &mut Values) -> Result<(), ModelError> {
        let Some(s) = &self.simulation else {
            return Ok(());
        };
        let (u, tau) = &mut self.inputs;
        self.vars.inputs_into(v, u, tau);
        s.outputs_with(u, tau, |outputs| self.vars.write_derived(v, outputs))
            .map_err(|e| ModelError::Error(e.to_string()))
    }
}

impl Model for ArmPlantFmu {
    type Snapshot = Option<ArmSnapshot>;

    fn info() -> ModelInfo {
        ModelInfo::new(
            "ArmPlant",
            "Forward-dynamic musculoskeletal arm: segment tree, Thelen muscles with compliant tendons, external torques (diffsol ESDIRK34)",
            DOCUMENTATION,
            DefaultExperiment::until(1.0, 1e-3).with_tolerance(1e-6),
        )
    }

    fn declare(d: &mut Declaration) -> Self {
        let plant = ArmPlant::new(Musculoskeletal::forearm())
            .unwrap_or_else(|e| panic!("the shipped forearm makes no plant: {e}"));
        Self::declare_for(d, plant)
    }

    fn configure(resources: Option<&Path>) -> Result<(ModelInfo, Declaration, Self), String> {
        let (identifier, plant) = load_plant(resources, ExportKind::Plant, "ArmPlant")?;
        let mut info = Self::info();
        if identifier != info.model_identifier {
            info.description = format!("{} for {}", info.description, identifier).into();
            info.model_identifier = identifier.into();
        }
        let mut d = Declaration::new();
        let model = Self::declare_for(&mut d, plant);
        Ok((info, d, model))
    }

    fn initialize(&mut self, v: &mut Values, context: &Context) -> Result<(), ModelError> {
        let simulation = self.new_simulation(v, None, context.start_time)?;
        self.vars.write_states(v, simulation.state());
        self.simulation = Some(simulation);
        self.write_derived(v)
    }

    fn do_step(&mut self, v: &mut Values, t: f64, h: f64, _: &Context) -> Result<(), ModelError> {
        let (u, tau) = &mut self.inputs;
        self.vars.inputs_into(v, u, tau);
        let simulation = self
            .simulation
            .as_mut()
            .ok_or_else(|| ModelError::Error("the plant was not initialized".into()))?;
        // On failure the simulation stays at its last good state: the master may roll back.
        simulation
            .advance_to(t + h, u, tau)
            .map_err(|e| ModelError::Discard(e.to_string()))?;
        self.vars.write_states(v, simulation.state());
        Ok(())
    }

    fn compute_on_demand(&mut self, v: &mut Values) -> Result<(), ModelError> {
        self.write_derived(v)
    }

    fn snapshot(&self) -> Option<ArmSnapshot> {
        self.simulation.as_ref().map(ArmSimulation::snapshot)
    }

    fn restore(&mut self, v: &Values, snapshot: &Option<ArmSnapshot>) -> Result<(), ModelError> {
        self.simulation = match snapshot {
            None => None,
            Some(s) => {
                let saved = &s.integrator;
                let mut simulation = self.new_simulation(v, Some(&saved.state), saved.time)?;
                simulation
                    .restore(s)
                    .map_err(|e| ModelError::Error(e.to_string()))?;
                Some(simulation)
            }
        };
        Ok(())
    }
}

fmu::export_fmu!(ArmPlantFmu);
