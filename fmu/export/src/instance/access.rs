//! Reads and writes of variables: the phase and causality checks, ranges, outputs that follow
//! their inputs lazily and on-demand outputs, with a packed per-reference table for the hot
//! fmi2GetReal/fmi2SetReal path.
use super::{CallResult, Failure, Instance, Phase};
use crate::ffi::*;
use crate::model::Model;
use crate::variable::{SetPhase, VarType, Variable};
use std::ffi::{CStr, CString};

/// What the hot fmi2GetReal/fmi2SetReal path needs of a variable, by value reference, packed
/// so that a call does not walk the full declarations. Anything the fast path cannot accept
/// falls through to the checks that name the variable in the error.
#[derive(Debug, Clone, Copy)]
pub(super) struct RealAccess {
    /// Position in `Values::reals`, or `None` for a variable of another type.
    slot: Option<usize>,
    /// Settable between steps (an input or a tunable parameter).
    settable_while_stepping: bool,
    min: f64,
    max: f64,
}

impl RealAccess {
    pub(super) fn of(v: &Variable) -> Self {
        Self {
            slot: (v.var_type == VarType::Real).then_some(v.slot),
            settable_while_stepping: v.settable_in(SetPhase::Stepping),
            min: v.min.unwrap_or(f64::NEG_INFINITY),
            max: v.max.unwrap_or(f64::INFINITY),
        }
    }
}

impl<M: Model> Instance<M> {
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
                    self.check_results(function)?;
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
            self.check_results(function)?;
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
}

/// A declared range as a person reads it: `[lo, hi]`, with the exclusive bounds that
/// [`crate::variable::VariableBuilder::positive`] and `negative` declare shown as `(0` and `0)`.
pub(super) fn range_text(min: Option<f64>, max: Option<f64>) -> String {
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

/// A C string of `s` (a NUL inside becomes the text `\0`).
fn to_c_string(s: &str) -> CString {
    CString::new(s.replace('\0', "\\0")).unwrap_or_default()
}
