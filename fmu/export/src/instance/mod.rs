//! One FMU instance: the FMI 2.0 Co-Simulation state machine, checked reads and writes of
//! variables, logging through the importer, and saved, serialized and restored states.
//!
//! Every method returns `Err(Failure)` for a call the standard does not allow; the export
//! wrapper logs the failure's message and returns its status. An fmi2Error puts the instance
//! into the error phase, where only reads, fmi2SetFMUstate, fmi2Reset and fmi2FreeInstance are
//! allowed (FMI 2.0, section 2.1.3).

#![allow(non_upper_case_globals)] // the fmi2 status names of the C API, used in patterns

use crate::ffi::*;
use crate::model::{Context, Model, ModelError, ModelInfo};
use crate::variable::{Causality, Declaration, Values, VarType};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::ffi::CString;
use std::path::PathBuf;

/// The phases of the FMI 2.0 Co-Simulation state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Phase {
    Instantiated,
    InitializationMode,
    StepComplete,
    StepFailed,
    Terminated,
    Error,
}

/// How a call went wrong, whatever the FMI version: a front-end returns it as its own status
/// code (fmi2Discard, fmi2Error, ...).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    Warning,
    /// The step could not be taken; the instance is consistent and may be rolled back.
    Discard,
    /// The call failed; the instance enters its error phase.
    Error,
    Fatal,
}

impl Status {
    /// The FMI 2.0 status code.
    pub fn fmi2(self) -> fmi2Status {
        match self {
            Status::Warning => fmi2Warning,
            Status::Discard => fmi2Discard,
            Status::Error => fmi2Error,
            Status::Fatal => fmi2Fatal,
        }
    }
}

/// A refused or failed call: the status to return and the message to log.
#[derive(Debug, Clone, PartialEq)]
pub struct Failure {
    pub status: Status,
    pub message: String,
}

impl Failure {
    pub fn error(message: impl Into<String>) -> Self {
        Self {
            status: Status::Error,
            message: message.into(),
        }
    }
    pub fn discard(message: impl Into<String>) -> Self {
        Self {
            status: Status::Discard,
            message: message.into(),
        }
    }
}

pub type CallResult<T = ()> = Result<T, Failure>;

mod access;
mod saved_state;

use access::RealAccess;
pub use saved_state::SavedState;

/// One instance of model `M`.
pub struct Instance<M: Model> {
    declaration: Declaration,
    guid: String,
    model: M,
    values: Values,
    start_values: Values,
    phase: Phase,
    context: Context,
    time: f64,
    initialized: bool,
    /// Inputs or parameters changed since outputs were last computed.
    dirty: bool,
    /// The on-demand outputs are not yet computed for the current state.
    on_demand_stale: bool,
    /// Whether any variable is computed on demand.
    has_on_demand: bool,
    /// By value reference.
    real_access: Vec<RealAccess>,
    /// Strings returned by the last fmi2GetString, alive until the next call.
    string_results: Vec<CString>,
    /// FMU states this instance handed out and has not freed (address of the box).
    live_states: HashSet<usize>,
    /// Computed Real variables (not inputs or parameters) that declare a min or max.
    ranged_results: Vec<usize>,
}
impl<M: Model> Instance<M> {
    /// A new instance, configured by the files of `resource_directory`. `accept` is the
    /// front-end's check of the importer's token (FMI 2.0's GUID) against the configured model;
    /// it returns the token that saved states carry.
    pub fn new(
        instance_name: &str,
        resource_directory: Option<PathBuf>,
        accept: impl FnOnce(&ModelInfo, &Declaration) -> Result<String, String>,
    ) -> CallResult<Self> {
        let (info, declaration, model) = M::configure(resource_directory.as_deref())
            .map_err(|e| Failure::error(format!("fmi2Instantiate: {e}")))?;
        let own_guid = accept(&info, &declaration).map_err(Failure::error)?;
        let start_values = declaration.start_values();
        let has_on_demand = declaration.variables.iter().any(|v| v.on_demand);
        let real_access = declaration.variables.iter().map(RealAccess::of).collect();
        let ranged_results = declaration
            .variables
            .iter()
            .enumerate()
            .filter(|(_, v)| {
                v.var_type == VarType::Real
                    && (v.min.is_some() || v.max.is_some())
                    && !matches!(v.causality, Causality::Input | Causality::Parameter)
            })
            .map(|(i, _)| i)
            .collect();
        Ok(Self {
            values: start_values.clone(),
            start_values,
            declaration,
            guid: own_guid,
            model,
            phase: Phase::Instantiated,
            context: Context {
                instance_name: instance_name.to_string(),
                resource_directory,
                ..Context::default()
            },
            time: 0.0,
            initialized: false,
            dirty: true,
            on_demand_stale: false,
            has_on_demand,
            real_access,
            string_results: Vec::new(),
            live_states: HashSet::new(),
            ranged_results,
        })
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }
    pub fn time(&self) -> f64 {
        self.time
    }
    pub fn values(&self) -> &Values {
        &self.values
    }
    pub fn declaration(&self) -> &Declaration {
        &self.declaration
    }

    /// Called by the export wrapper for every fmi2Error the instance returns.
    pub fn enter_error_phase(&mut self) {
        self.phase = Phase::Error;
    }

    fn expect_phase(&self, function: &str, allowed: &[Phase]) -> CallResult {
        if allowed.contains(&self.phase) {
            Ok(())
        } else {
            Err(Failure::error(format!(
                "{function} is not allowed in phase {:?} (allowed in: {})",
                self.phase,
                allowed
                    .iter()
                    .map(|p| format!("{p:?}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            )))
        }
    }

    pub fn setup_experiment(
        &mut self,
        tolerance: Option<f64>,
        start_time: f64,
        stop_time: Option<f64>,
    ) -> CallResult {
        self.expect_phase("fmi2SetupExperiment", &[Phase::Instantiated])?;
        if !start_time.is_finite() {
            return Err(Failure::error(format!(
                "fmi2SetupExperiment: startTime {start_time} is not finite"
            )));
        }
        if let Some(stop) = stop_time {
            if !(stop.is_finite() && stop >= start_time) {
                return Err(Failure::error(format!(
                    "fmi2SetupExperiment: stopTime {stop} must be finite and not before startTime {start_time}"
                )));
            }
        }
        if let Some(tol) = tolerance {
            if !(tol.is_finite() && tol > 0.0) {
                return Err(Failure::error(format!(
                    "fmi2SetupExperiment: tolerance {tol} must be a positive number"
                )));
            }
        }
        self.context.tolerance = tolerance;
        self.context.start_time = start_time;
        self.context.stop_time = stop_time;
        self.time = start_time;
        Ok(())
    }

    pub fn enter_initialization_mode(&mut self) -> CallResult {
        self.expect_phase("fmi2EnterInitializationMode", &[Phase::Instantiated])?;
        self.time = self.context.start_time;
        self.phase = Phase::InitializationMode;
        self.dirty = true;
        Ok(())
    }

    /// What the model computed: every Real finite, and the computed ones within their declared
    /// range. That is the test fmi2DeSerializeFMUstate applies, so every state this instance
    /// saves can be restored from its bytes; and a NaN or an infinity fails the call that
    /// computed it, by name, instead of reaching the importer as a value.
    fn check_results(&self, function: &str) -> CallResult {
        if all_finite(&self.values.reals) && self.ranged_results.is_empty() {
            return Ok(());
        }
        for v in &self.declaration.variables {
            let x = match v.var_type {
                VarType::Real => self.values.reals[v.slot],
                _ => continue,
            };
            if !x.is_finite() {
                return Err(Failure::error(format!(
                    "{function}: the model computed '{}' = {x} (a {}), not a finite number",
                    v.name,
                    v.kind_phrase()
                )));
            }
        }
        for &i in &self.ranged_results {
            let v = &self.declaration.variables[i];
            let x = self.values.reals[v.slot];
            if v.min.is_some_and(|lo| x < lo) || v.max.is_some_and(|hi| x > hi) {
                return Err(Failure::error(format!(
                    "{function}: the model computed '{}' = {x}, outside its declared range {}",
                    v.name,
                    access::range_text(v.min, v.max)
                )));
            }
        }
        Ok(())
    }

    fn run_initialize(&mut self, function: &str) -> CallResult {
        self.model
            .initialize(&mut self.values, &self.context)
            .map_err(|e| Failure::error(format!("{function}: initialization failed: {e}")))?;
        self.check_results(function)?;
        self.dirty = false;
        self.on_demand_stale = false;
        Ok(())
    }

    pub fn exit_initialization_mode(&mut self) -> CallResult {
        self.expect_phase("fmi2ExitInitializationMode", &[Phase::InitializationMode])?;
        self.run_initialize("fmi2ExitInitializationMode")?;
        self.initialized = true;
        self.phase = Phase::StepComplete;
        Ok(())
    }

    pub fn terminate(&mut self) -> CallResult {
        self.expect_phase("fmi2Terminate", &[Phase::StepComplete, Phase::StepFailed])?;
        self.phase = Phase::Terminated;
        Ok(())
    }

    /// fmi2Reset: back to instantiated with the start values; saved states stay valid.
    pub fn reset(&mut self) -> CallResult {
        let (_, _, model) = M::configure(self.context.resource_directory.as_deref())
            .map_err(|e| Failure::error(format!("fmi2Reset: {e}")))?;
        self.model = model;
        self.values.clone_from(&self.start_values);
        let name = std::mem::take(&mut self.context.instance_name);
        let resources = self.context.resource_directory.take();
        self.context = Context {
            instance_name: name,
            resource_directory: resources,
            ..Context::default()
        };
        self.time = 0.0;
        self.initialized = false;
        self.dirty = true;
        self.on_demand_stale = false;
        self.phase = Phase::Instantiated;
        Ok(())
    }

    pub fn do_step(&mut self, current_time: f64, step: f64) -> CallResult {
        const F: &str = "fmi2DoStep";
        self.expect_phase(F, &[Phase::StepComplete])?;
        if !current_time.is_finite() || !step.is_finite() || step <= 0.0 {
            return Err(Failure::error(format!(
                "{F}: currentCommunicationPoint {current_time} and communicationStepSize {step} must be finite, the step positive"
            )));
        }
        // Round-off of a master's t_k = t_0 + k h, relative to the time (not to the step: a
        // huge step must not make any currentCommunicationPoint acceptable).
        let slack = 1e-9 * self.time.abs().max(1.0);
        if (current_time - self.time).abs() > slack {
            return Err(Failure::error(format!(
                "{F}: currentCommunicationPoint {current_time} is not the FMU's time {}",
                self.time
            )));
        }
        let end = current_time + step;
        if !end.is_finite() {
            return Err(Failure::error(format!(
                "{F}: the step of {step} from {current_time} ends at {end}, not a finite time"
            )));
        }
        if let Some(stop) = self.context.stop_time {
            if end > stop + slack {
                return Err(Failure::error(format!(
                    "{F}: the step to {end} goes past the stopTime {stop} of fmi2SetupExperiment"
                )));
            }
        }
        match self
            .model
            .do_step(&mut self.values, current_time, step, &self.context)
        {
            Ok(()) => {
                self.check_results(F)?;
                self.time = end;
                self.dirty = false;
                self.on_demand_stale = self.has_on_demand;
                Ok(())
            }
            Err(ModelError::Discard(m)) => {
                let message =
                    format!("{F}: the step from {current_time} to {end} was discarded: {m}");
                // A discarded step may be rolled back from here, and its state saved: its
                // values must pass the same test.
                self.check_results(F)
                    .map_err(|f| Failure::error(format!("{message}; {}", f.message)))?;
                self.phase = Phase::StepFailed;
                Err(Failure::discard(message))
            }
            Err(ModelError::Error(m)) => Err(Failure::error(format!(
                "{F}: the step from {current_time} to {end} failed: {m}"
            ))),
        }
    }

    pub fn last_successful_time(&self) -> CallResult<f64> {
        self.expect_phase(
            "fmi2GetRealStatus(fmi2LastSuccessfulTime)",
            &[Phase::StepComplete, Phase::StepFailed, Phase::Terminated],
        )?;
        Ok(self.time)
    }

    pub fn terminated_status(&self) -> CallResult<bool> {
        self.expect_phase(
            "fmi2GetBooleanStatus(fmi2Terminated)",
            &[Phase::StepComplete, Phase::StepFailed, Phase::Terminated],
        )?;
        Ok(false)
    }
}

/// Whether every value is finite: x * 0 is 0 for a finite x and NaN for NaN and the
/// infinities; four running sums without an early exit let the compiler vectorise the loop.
fn all_finite(xs: &[f64]) -> bool {
    let mut sums = [0.0f64; 4];
    let mut chunks = xs.chunks_exact(4);
    for c in &mut chunks {
        for k in 0..4 {
            sums[k] += c[k] * 0.0;
        }
    }
    let rest: f64 = chunks.remainder().iter().map(|x| x * 0.0).sum();
    sums[0] + sums[1] + sums[2] + sums[3] + rest == 0.0
}

impl<M: Model> Drop for Instance<M> {
    fn drop(&mut self) {
        for &address in &self.live_states {
            // SAFETY: every address in the set came from Box::into_raw of this type.
            drop(unsafe { Box::from_raw(address as *mut SavedState<M::Snapshot>) });
        }
    }
}
