//! One FMU instance: the FMI 2.0 Co-Simulation state machine, checked reads and writes of
//! variables, logging through the importer, and saved, serialized and restored states.
//!
//! Every method returns `Err(Failure)` for a call the standard does not allow; the export
//! wrapper logs the failure's message and returns its status. An fmi2Error puts the instance
//! into the error phase, where only reads, fmi2SetFMUstate, fmi2Reset and fmi2FreeInstance are
//! allowed (FMI 2.0, section 2.1.3).

#![allow(non_upper_case_globals)] // the fmi2 status names of the C API, used in patterns

use crate::description::{self, LOG_CATEGORIES};
use crate::ffi::*;
use crate::model::{Context, Model, ModelError};
use crate::variable::{Declaration, SetPhase, Values, VarType, Variable};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::ffi::{CStr, CString};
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

/// A refused or failed call: the status to return and the message to log.
#[derive(Debug, Clone, PartialEq)]
pub struct Failure {
    pub status: fmi2Status,
    pub message: String,
}

impl Failure {
    pub fn error(message: impl Into<String>) -> Self {
        Self {
            status: fmi2Error,
            message: message.into(),
        }
    }
    pub fn discard(message: impl Into<String>) -> Self {
        Self {
            status: fmi2Discard,
            message: message.into(),
        }
    }
}

pub type CallResult<T = ()> = Result<T, Failure>;

/// The importer's logger and what fmi2SetDebugLogging enabled.
pub struct Logger {
    callbacks: Option<fmi2CallbackFunctions>,
    instance_name: CString,
    logging_on: bool,
    enabled: [bool; LOG_CATEGORIES.len()],
}

// The callbacks are plain C function pointers and an opaque environment pointer that the
// importer hands to us for exactly this instance; FMI 2.0 lets the instance be used from
// whichever thread the importer calls it on.
unsafe impl Send for Logger {}

impl Logger {
    pub fn new(
        callbacks: Option<fmi2CallbackFunctions>,
        instance_name: &str,
        logging_on: bool,
    ) -> Self {
        Self {
            callbacks,
            instance_name: to_c_string(instance_name),
            logging_on,
            enabled: [true; LOG_CATEGORIES.len()],
        }
    }

    fn category_for(status: fmi2Status) -> usize {
        match status {
            fmi2Warning => 0,
            fmi2Discard => 1,
            fmi2Error => 2,
            fmi2Fatal => 3,
            _ => 4,
        }
    }

    /// Logs through the importer's callback with a "%s" format. Errors and discards are always
    /// reported (the importer needs to know why); the rest only with debug logging on.
    pub fn log(&self, status: fmi2Status, message: &str) {
        let category = Self::category_for(status);
        let always = matches!(status, fmi2Error | fmi2Fatal | fmi2Discard);
        if !always && !(self.logging_on && (self.enabled[category] || self.enabled[4])) {
            return;
        }
        let Some(logger) = self.callbacks.and_then(|c| c.logger) else {
            if always {
                eprintln!(
                    "[{}] {}: {message}",
                    self.instance_name.to_string_lossy(),
                    status_name(status)
                );
            }
            return;
        };
        let env = self
            .callbacks
            .map_or(std::ptr::null_mut(), |c| c.componentEnvironment);
        let category = to_c_string(LOG_CATEGORIES[category].0);
        let message = to_c_string(message);
        // SAFETY: the logger is the importer's variadic callback; "%s" consumes exactly the one
        // NUL-terminated argument we pass, so no format specifier in the message is interpreted.
        unsafe {
            logger(
                env,
                self.instance_name.as_ptr(),
                status,
                category.as_ptr(),
                c"%s".as_ptr(),
                message.as_ptr(),
            );
        }
    }

    pub fn set_debug_logging(&mut self, logging_on: bool, categories: &[String]) -> CallResult {
        let mut enabled = [categories.is_empty(); LOG_CATEGORIES.len()];
        for name in categories {
            let i = LOG_CATEGORIES
                .iter()
                .position(|(n, _)| n == name)
                .ok_or_else(|| {
                    let known: Vec<&str> = LOG_CATEGORIES.iter().map(|c| c.0).collect();
                    Failure::error(format!(
                        "fmi2SetDebugLogging: unknown log category '{name}' (known: {})",
                        known.join(", ")
                    ))
                })?;
            enabled[i] = true;
        }
        self.logging_on = logging_on;
        self.enabled = enabled;
        Ok(())
    }
}

fn to_c_string(s: &str) -> CString {
    CString::new(s.replace('\0', "\\0")).unwrap_or_default()
}

/// What fmi2GetFMUstate saves and fmi2SerializeFMUstate writes.
#[derive(Clone, Serialize, Deserialize)]
pub struct SavedState<S> {
    phase: Phase,
    time: f64,
    initialized: bool,
    start_time: f64,
    stop_time: Option<f64>,
    tolerance: Option<f64>,
    values: Values,
    /// Outputs still to follow inputs set before the save, and on-demand outputs still to be
    /// computed: the restored instance computes them when read, from the restored model.
    dirty: bool,
    on_demand_stale: bool,
    model: S,
}

const STATE_MAGIC: &[u8; 8] = b"MSKFMUST";
const STATE_FORMAT_VERSION: u32 = 2;
const STATE_HEADER_LEN: usize = 8 + 4 + 8 + 8;

fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        hash ^= u64::from(*b);
        hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
    }
    hash
}

/// What the hot fmi2GetReal/fmi2SetReal path needs of a variable, by value reference, packed
/// so that a call does not walk the full declarations. Anything the fast path cannot accept
/// falls through to the checks that name the variable in the error.
#[derive(Debug, Clone, Copy)]
struct RealAccess {
    /// Position in `Values::reals`, or `None` for a variable of another type.
    slot: Option<usize>,
    /// Settable between steps (an input or a tunable parameter).
    settable_while_stepping: bool,
    min: f64,
    max: f64,
}

impl RealAccess {
    fn of(v: &Variable) -> Self {
        Self {
            slot: (v.var_type == VarType::Real).then_some(v.slot),
            settable_while_stepping: v.settable_in(SetPhase::Stepping),
            min: v.min.unwrap_or(f64::NEG_INFINITY),
            max: v.max.unwrap_or(f64::INFINITY),
        }
    }
}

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
    pub logger: Logger,
    /// Strings returned by the last fmi2GetString, alive until the next call.
    string_results: Vec<CString>,
    /// FMU states this instance handed out and has not freed (address of the box).
    live_states: HashSet<usize>,
}

impl<M: Model> Instance<M> {
    /// fmi2Instantiate after the C arguments are checked.
    pub fn new(
        instance_name: &str,
        guid: &str,
        resource_directory: Option<PathBuf>,
        logger: Logger,
    ) -> CallResult<Self> {
        let (info, declaration, model) = M::configure(resource_directory.as_deref())
            .map_err(|e| Failure::error(format!("fmi2Instantiate: {e}")))?;
        let own_guid = description::guid(&info, &declaration).map_err(Failure::error)?;
        if guid != own_guid {
            return Err(Failure::error(format!(
                "fmi2Instantiate: GUID '{guid}' does not match this FMU's '{own_guid}' ({}): the modelDescription.xml belongs to another build",
                info.model_identifier
            )));
        }
        let start_values = declaration.start_values();
        let has_on_demand = declaration.variables.iter().any(|v| v.on_demand);
        let real_access = declaration.variables.iter().map(RealAccess::of).collect();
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
            logger,
            string_results: Vec::new(),
            live_states: HashSet::new(),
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

    fn run_initialize(&mut self, function: &str) -> CallResult {
        self.model
            .initialize(&mut self.values, &self.context)
            .map_err(|e| Failure::error(format!("{function}: initialization failed: {e}")))?;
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

    fn variable(
        &self,
        function: &str,
        vr: fmi2ValueReference,
        ty: VarType,
    ) -> CallResult<&Variable> {
        let v = self.declaration.by_value_reference(vr).ok_or_else(|| {
            Failure::error(format!(
                "{function}: unknown value reference {vr} (this FMU has value references 0 to {})",
                self.declaration.variables.len().saturating_sub(1)
            ))
        })?;
        if v.var_type != ty {
            return Err(Failure::error(format!(
                "{function}: value reference {vr} is '{}', of type {}, not {}",
                v.name,
                v.var_type.name(),
                ty.name()
            )));
        }
        Ok(v)
    }

    fn before_get(&mut self, function: &str) -> CallResult {
        self.expect_phase(
            function,
            &[
                Phase::InitializationMode,
                Phase::StepComplete,
                Phase::StepFailed,
                Phase::Terminated,
                Phase::Error,
            ],
        )?;
        if self.dirty {
            match self.phase {
                Phase::InitializationMode => self.run_initialize(function)?,
                Phase::StepComplete => {
                    self.model.update_outputs(&mut self.values).map_err(|e| {
                        Failure::error(format!(
                            "{function}: the outputs cannot follow the new inputs: {e}"
                        ))
                    })?;
                    self.dirty = false;
                }
                _ => {}
            }
        }
        Ok(())
    }

    fn set_phase(&self, function: &str) -> CallResult<SetPhase> {
        match self.phase {
            Phase::Instantiated => Ok(SetPhase::Instantiated),
            Phase::InitializationMode => Ok(SetPhase::Initialization),
            Phase::StepComplete => Ok(SetPhase::Stepping),
            _ => Err(Failure::error(format!(
                "{function} is not allowed in phase {:?} (allowed in: Instantiated, InitializationMode, StepComplete)",
                self.phase
            ))),
        }
    }

    fn check_settable(&self, function: &str, phase: SetPhase, v: &Variable) -> CallResult {
        if v.settable_in(phase) {
            Ok(())
        } else {
            Err(Failure::error(format!(
                "{function}: '{}' (a {}) cannot be set in phase {:?}",
                v.name,
                v.kind_phrase(),
                self.phase
            )))
        }
    }

    /// `shown` formats the value as the caller received it, only for the message: the check
    /// itself is on the hot path of every fmi2SetReal/SetInteger and must not format or allocate.
    #[inline]
    fn check_range(
        function: &str,
        v: &Variable,
        x: f64,
        shown: impl FnOnce() -> String,
    ) -> CallResult {
        if v.min.is_some_and(|lo| x < lo) || v.max.is_some_and(|hi| x > hi) {
            return Err(Failure::error(format!(
                "{function}: '{}' = {} is outside its range {}",
                v.name,
                shown(),
                range_text(v.min, v.max),
            )));
        }
        Ok(())
    }

    /// Computes the on-demand outputs if they are stale and `vrs` reads one.
    fn refresh_on_demand(&mut self, function: &str, vrs: &[fmi2ValueReference]) -> CallResult {
        if !self.on_demand_stale {
            return Ok(());
        }
        let needed = vrs.iter().any(|vr| {
            self.declaration
                .by_value_reference(*vr)
                .is_some_and(|v| v.on_demand)
        });
        if needed {
            self.model
                .compute_on_demand(&mut self.values)
                .map_err(|e| Failure::error(format!("{function}: {e}")))?;
            self.on_demand_stale = false;
        }
        Ok(())
    }

    pub fn get_real(&mut self, vrs: &[fmi2ValueReference], out: &mut [f64]) -> CallResult {
        self.before_get("fmi2GetReal")?;
        self.refresh_on_demand("fmi2GetReal", vrs)?;
        for (vr, o) in vrs.iter().zip(out.iter_mut()) {
            let slot = match self.real_access.get(*vr as usize).and_then(|a| a.slot) {
                Some(slot) => slot,
                None => self.variable("fmi2GetReal", *vr, VarType::Real)?.slot,
            };
            *o = self.values.reals[slot];
        }
        Ok(())
    }

    pub fn get_integer(&mut self, vrs: &[fmi2ValueReference], out: &mut [i32]) -> CallResult {
        self.before_get("fmi2GetInteger")?;
        self.refresh_on_demand("fmi2GetInteger", vrs)?;
        for (vr, o) in vrs.iter().zip(out.iter_mut()) {
            let slot = self.variable("fmi2GetInteger", *vr, VarType::Integer)?.slot;
            *o = self.values.integers[slot];
        }
        Ok(())
    }

    pub fn get_boolean(
        &mut self,
        vrs: &[fmi2ValueReference],
        out: &mut [fmi2Boolean],
    ) -> CallResult {
        self.before_get("fmi2GetBoolean")?;
        self.refresh_on_demand("fmi2GetBoolean", vrs)?;
        for (vr, o) in vrs.iter().zip(out.iter_mut()) {
            let slot = self.variable("fmi2GetBoolean", *vr, VarType::Boolean)?.slot;
            *o = fmi2Boolean::from(self.values.booleans[slot]);
        }
        Ok(())
    }

    /// Returns pointers valid until the next fmi2GetString on this instance.
    pub fn get_string(&mut self, vrs: &[fmi2ValueReference], out: &mut [fmi2String]) -> CallResult {
        self.before_get("fmi2GetString")?;
        self.refresh_on_demand("fmi2GetString", vrs)?;
        let mut results = Vec::with_capacity(vrs.len());
        for vr in vrs {
            let slot = self.variable("fmi2GetString", *vr, VarType::String)?.slot;
            results.push(to_c_string(&self.values.strings[slot]));
        }
        for (o, s) in out.iter_mut().zip(&results) {
            *o = s.as_ptr();
        }
        self.string_results = results;
        Ok(())
    }

    /// All values are checked before any is written: a refused call changes nothing.
    pub fn set_real(&mut self, vrs: &[fmi2ValueReference], values: &[f64]) -> CallResult {
        const F: &str = "fmi2SetReal";
        let phase = self.set_phase(F)?;
        // Between steps, values that pass the packed checks are written at once; the full
        // checks below run only to name what is wrong (or in the setup phases).
        if phase == SetPhase::Stepping {
            let access = &self.real_access;
            let accepted = vrs.iter().zip(values).all(|(vr, &x)| {
                access.get(*vr as usize).is_some_and(|a| {
                    a.slot.is_some() && a.settable_while_stepping && x >= a.min && x <= a.max
                }) && x.is_finite()
            });
            if accepted {
                for (vr, &x) in vrs.iter().zip(values) {
                    if let Some(slot) = access[*vr as usize].slot {
                        self.values.reals[slot] = x;
                    }
                }
                self.dirty = true;
                return Ok(());
            }
        }
        for (vr, &x) in vrs.iter().zip(values) {
            let v = self.variable(F, *vr, VarType::Real)?;
            self.check_settable(F, phase, v)?;
            if !x.is_finite() {
                return Err(Failure::error(format!(
                    "{F}: '{}' = {x} is not a finite number",
                    v.name
                )));
            }
            Self::check_range(F, v, x, || x.to_string())?;
        }
        for (vr, &x) in vrs.iter().zip(values) {
            let slot = self.declaration.variables[*vr as usize].slot;
            self.values.reals[slot] = x;
        }
        self.dirty = true;
        Ok(())
    }

    pub fn set_integer(&mut self, vrs: &[fmi2ValueReference], values: &[i32]) -> CallResult {
        const F: &str = "fmi2SetInteger";
        let phase = self.set_phase(F)?;
        for (vr, &x) in vrs.iter().zip(values) {
            let v = self.variable(F, *vr, VarType::Integer)?;
            self.check_settable(F, phase, v)?;
            Self::check_range(F, v, f64::from(x), || x.to_string())?;
        }
        for (vr, &x) in vrs.iter().zip(values) {
            let slot = self.declaration.variables[*vr as usize].slot;
            self.values.integers[slot] = x;
        }
        self.dirty = true;
        Ok(())
    }

    pub fn set_boolean(
        &mut self,
        vrs: &[fmi2ValueReference],
        values: &[fmi2Boolean],
    ) -> CallResult {
        const F: &str = "fmi2SetBoolean";
        let phase = self.set_phase(F)?;
        for vr in vrs {
            let v = self.variable(F, *vr, VarType::Boolean)?;
            self.check_settable(F, phase, v)?;
        }
        for (vr, &x) in vrs.iter().zip(values) {
            let slot = self.declaration.variables[*vr as usize].slot;
            self.values.booleans[slot] = x != fmi2False;
        }
        self.dirty = true;
        Ok(())
    }

    pub fn set_string(&mut self, vrs: &[fmi2ValueReference], values: &[&CStr]) -> CallResult {
        const F: &str = "fmi2SetString";
        let phase = self.set_phase(F)?;
        let mut decoded = Vec::with_capacity(values.len());
        for (vr, s) in vrs.iter().zip(values) {
            let v = self.variable(F, *vr, VarType::String)?;
            self.check_settable(F, phase, v)?;
            decoded
                .push(s.to_str().map_err(|_| {
                    Failure::error(format!("{F}: '{}' is not valid UTF-8", v.name))
                })?);
        }
        for (vr, s) in vrs.iter().zip(decoded) {
            let slot = self.declaration.variables[*vr as usize].slot;
            self.values.strings[slot] = s.to_string();
        }
        self.dirty = true;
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
        let slack = 1e-9 * self.time.abs().max(step).max(1.0);
        if (current_time - self.time).abs() > slack {
            return Err(Failure::error(format!(
                "{F}: currentCommunicationPoint {current_time} is not the FMU's time {}",
                self.time
            )));
        }
        let end = current_time + step;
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
                self.time = end;
                self.dirty = false;
                self.on_demand_stale = self.has_on_demand;
                Ok(())
            }
            Err(ModelError::Discard(m)) => {
                self.phase = Phase::StepFailed;
                Err(Failure::discard(format!(
                    "{F}: the step from {current_time} to {end} was discarded: {m}"
                )))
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

    fn save(&self) -> SavedState<M::Snapshot> {
        SavedState {
            phase: self.phase,
            time: self.time,
            initialized: self.initialized,
            start_time: self.context.start_time,
            stop_time: self.context.stop_time,
            tolerance: self.context.tolerance,
            values: self.values.clone(),
            dirty: self.dirty,
            on_demand_stale: self.on_demand_stale,
            model: self.model.snapshot(),
        }
    }

    /// fmi2GetFMUstate: a new state, or `existing` overwritten when it is one of ours.
    pub fn get_state(&mut self, existing: fmi2FMUstate) -> CallResult<fmi2FMUstate> {
        const F: &str = "fmi2GetFMUstate";
        self.expect_phase(
            F,
            &[
                Phase::Instantiated,
                Phase::InitializationMode,
                Phase::StepComplete,
                Phase::StepFailed,
                Phase::Terminated,
            ],
        )?;
        let saved = self.save();
        if existing.is_null() {
            let ptr = Box::into_raw(Box::new(saved));
            self.live_states.insert(ptr as usize);
            return Ok(ptr.cast());
        }
        let slot = self.own_state(F, existing)?;
        *slot = saved;
        Ok(existing)
    }

    fn own_state(
        &mut self,
        function: &str,
        state: fmi2FMUstate,
    ) -> CallResult<&mut SavedState<M::Snapshot>> {
        if state.is_null() || !self.live_states.contains(&(state as usize)) {
            return Err(Failure::error(format!(
                "{function}: {state:p} is not an FMU state of this instance (made by its fmi2GetFMUstate or fmi2DeSerializeFMUstate and not yet freed)"
            )));
        }
        // SAFETY: the address is one we made with Box::into_raw and have not freed.
        Ok(unsafe { &mut *state.cast::<SavedState<M::Snapshot>>() })
    }

    fn restore(&mut self, saved: &SavedState<M::Snapshot>) -> CallResult {
        self.phase = saved.phase;
        self.time = saved.time;
        self.initialized = saved.initialized;
        self.context.start_time = saved.start_time;
        self.context.stop_time = saved.stop_time;
        self.context.tolerance = saved.tolerance;
        self.values.clone_from(&saved.values);
        self.dirty = saved.dirty;
        self.on_demand_stale = saved.on_demand_stale;
        self.model.restore(&self.values, &saved.model).map_err(|e| {
            Failure::error(format!(
                "fmi2SetFMUstate: the model cannot restore the state: {e}"
            ))
        })
    }

    pub fn set_state(&mut self, state: fmi2FMUstate) -> CallResult {
        let saved = self.own_state("fmi2SetFMUstate", state)?.clone();
        self.restore(&saved)
    }

    pub fn free_state(&mut self, state: fmi2FMUstate) -> CallResult {
        if state.is_null() {
            return Ok(());
        }
        self.own_state("fmi2FreeFMUstate", state)?;
        self.live_states.remove(&(state as usize));
        // SAFETY: made by Box::into_raw in get_state or deserialize_state, removed from the set.
        drop(unsafe { Box::from_raw(state.cast::<SavedState<M::Snapshot>>()) });
        Ok(())
    }

    /// The bytes of fmi2SerializeFMUstate: magic, format version, GUID hash, payload length,
    /// payload (bincode) and an FNV-1a checksum over all that precedes it.
    pub fn serialize_state(&mut self, state: fmi2FMUstate) -> CallResult<Vec<u8>> {
        let guid_hash = fnv1a64(self.guid.as_bytes());
        let saved = self.own_state("fmi2SerializeFMUstate", state)?;
        let payload = bincode::serialize(saved)
            .map_err(|e| Failure::error(format!("fmi2SerializeFMUstate: {e}")))?;
        let mut bytes = Vec::with_capacity(STATE_HEADER_LEN + payload.len() + 8);
        bytes.extend_from_slice(STATE_MAGIC);
        bytes.extend_from_slice(&STATE_FORMAT_VERSION.to_le_bytes());
        bytes.extend_from_slice(&guid_hash.to_le_bytes());
        bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&payload);
        let checksum = fnv1a64(&bytes);
        bytes.extend_from_slice(&checksum.to_le_bytes());
        Ok(bytes)
    }

    pub fn deserialize_state(
        &mut self,
        bytes: &[u8],
        existing: fmi2FMUstate,
    ) -> CallResult<fmi2FMUstate> {
        const F: &str = "fmi2DeSerializeFMUstate";
        let bad = |why: &str| {
            Failure::error(format!(
                "{F}: the {} bytes are not a state of this FMU: {why}",
                bytes.len()
            ))
        };
        if bytes.len() < STATE_HEADER_LEN + 8 {
            return Err(bad("too short for the header"));
        }
        if &bytes[..8] != STATE_MAGIC {
            return Err(bad("wrong magic number"));
        }
        let u32_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap_or_default());
        let u64_at = |i: usize| u64::from_le_bytes(bytes[i..i + 8].try_into().unwrap_or_default());
        if u32_at(8) != STATE_FORMAT_VERSION {
            return Err(bad("unknown format version"));
        }
        if u64_at(12) != fnv1a64(self.guid.as_bytes()) {
            return Err(bad("it was saved by another FMU (GUID differs)"));
        }
        let payload_len = u64_at(20);
        if payload_len != (bytes.len() - STATE_HEADER_LEN - 8) as u64 {
            return Err(bad("truncated or extended (length field does not match)"));
        }
        let body_end = bytes.len() - 8;
        if u64_at(body_end) != fnv1a64(&bytes[..body_end]) {
            return Err(bad("corrupted (checksum does not match)"));
        }
        use bincode::Options;
        let saved: SavedState<M::Snapshot> = bincode::options()
            .with_fixint_encoding()
            .with_limit(payload_len)
            .deserialize(&bytes[STATE_HEADER_LEN..body_end])
            .map_err(|e| bad(&format!("undecodable payload ({e})")))?;
        let expected = self.declaration.start_values();
        if saved.values.reals.len() != expected.reals.len()
            || saved.values.integers.len() != expected.integers.len()
            || saved.values.booleans.len() != expected.booleans.len()
            || saved.values.strings.len() != expected.strings.len()
        {
            return Err(bad("its variables do not match this FMU's"));
        }
        if !saved.time.is_finite() || !saved.start_time.is_finite() {
            return Err(bad("its time is not a finite number"));
        }
        for v in &self.declaration.variables {
            if v.var_type != VarType::Real {
                continue;
            }
            let x = saved.values.reals[v.slot];
            let outside = v.min.is_some_and(|lo| x < lo) || v.max.is_some_and(|hi| x > hi);
            if !x.is_finite() || outside {
                return Err(bad(&format!(
                    "'{}' = {x} is not a finite value in its range",
                    v.name
                )));
            }
        }
        if existing.is_null() {
            let ptr = Box::into_raw(Box::new(saved));
            self.live_states.insert(ptr as usize);
            Ok(ptr.cast())
        } else {
            *self.own_state(F, existing)? = saved;
            Ok(existing)
        }
    }
}

impl<M: Model> Drop for Instance<M> {
    fn drop(&mut self) {
        for &address in &self.live_states {
            // SAFETY: every address in the set came from Box::into_raw of this type.
            drop(unsafe { Box::from_raw(address as *mut SavedState<M::Snapshot>) });
        }
    }
}

/// A declared range as a person reads it: `[lo, hi]`, with the exclusive bounds that
/// [`crate::variable::VariableBuilder::positive`] and `negative` declare shown as `(0` and `0)`.
fn range_text(min: Option<f64>, max: Option<f64>) -> String {
    let lower = match min {
        None => "(-inf".to_string(),
        Some(lo) if lo == crate::variable::POSITIVE_MIN => "(0".to_string(),
        Some(lo) => format!("[{lo}"),
    };
    let upper = match max {
        None => "inf)".to_string(),
        Some(hi) if hi == -crate::variable::POSITIVE_MIN => "0)".to_string(),
        Some(hi) => format!("{hi}]"),
    };
    format!("{lower}, {upper}")
}
