//! One component in the step loop: its instance, the tables that move its values between the
//! store and its batched fmi2Get/fmi2Set calls, and its doStep timing.
use super::clock::StepClock;
use crate::import::{CallError, FmuInstance};
use crate::input_file::ComponentInputs;
use crate::ssp::Literal;
use crate::system::System;
use std::ops::Range;

/// One component's instance and tables; fields are set by `layout::build`.
pub(super) struct Runtime {
    /// The component's index in the system.
    pub(super) index: usize,
    pub(super) instance: FmuInstance,
    pub(super) fmu_file: String,
    pub(super) real_get_vrs: Vec<u32>,
    pub(super) real_range: Range<usize>,
    pub(super) int_get_vrs: Vec<u32>,
    pub(super) int_range: Range<usize>,
    pub(super) bool_get_vrs: Vec<u32>,
    pub(super) bool_range: Range<usize>,
    pub(super) real_set_vrs: Vec<u32>,
    pub(super) real_set_from: Vec<(usize, f64, f64)>,
    pub(super) real_set_buf: Vec<f64>,
    pub(super) int_set_vrs: Vec<u32>,
    pub(super) int_set_from: Vec<usize>,
    pub(super) int_set_buf: Vec<i32>,
    pub(super) bool_set_vrs: Vec<u32>,
    pub(super) bool_set_from: Vec<usize>,
    pub(super) bool_set_buf: Vec<i32>,
    /// Recorded String outputs and their slots in the string store (never connected).
    pub(super) string_get_vrs: Vec<u32>,
    pub(super) string_range: Range<usize>,
    /// Inputs that follow the input file.
    pub(super) file_inputs: Option<ComponentInputs>,
    /// Ticks of [`StepClock`] spent in fmi2DoStep.
    pub(super) step_ticks: u64,
    /// Set when the FMU answered a doStep with fmi2Discard and asked to end the simulation
    /// (fmi2Terminated): the time it reached.
    pub(super) terminated_at: Option<f64>,
}

impl Runtime {
    /// Sets the connected inputs from the store and the inputs of the input file at `time`
    /// (`after_event`: their values after an event at `time`; see [`crate::input_file`]).
    #[inline]
    pub(super) fn set_inputs(
        &mut self,
        reals: &[f64],
        ints: &[i32],
        time: f64,
        after_event: bool,
    ) -> std::result::Result<(), CallError> {
        if self.file_inputs.is_some() {
            self.set_file_inputs(time, after_event)?;
        }
        for (dst, &(slot, scale, offset)) in self.real_set_buf.iter_mut().zip(&self.real_set_from) {
            *dst = scale * reals[slot] + offset;
        }
        self.instance
            .set_real(&self.real_set_vrs, &self.real_set_buf)?;
        for (dst, &slot) in self.int_set_buf.iter_mut().zip(&self.int_set_from) {
            *dst = ints[slot];
        }
        self.instance
            .set_integer(&self.int_set_vrs, &self.int_set_buf)?;
        for (dst, &slot) in self.bool_set_buf.iter_mut().zip(&self.bool_set_from) {
            *dst = ints[slot];
        }
        self.instance
            .set_boolean(&self.bool_set_vrs, &self.bool_set_buf)
    }

    fn set_file_inputs(
        &mut self,
        time: f64,
        after_event: bool,
    ) -> std::result::Result<(), CallError> {
        let Some(inputs) = &mut self.file_inputs else {
            return Ok(());
        };
        let row = inputs.evaluate(time, after_event);
        self.instance.set_real(&inputs.real_vrs, &inputs.real_buf)?;
        self.instance
            .set_integer(&inputs.int_vrs, &inputs.int_buf)?;
        self.instance
            .set_boolean(&inputs.bool_vrs, &inputs.bool_buf)?;
        for (vr, values) in &inputs.strings {
            self.instance.set_string(*vr, &values[row])?;
        }
        Ok(())
    }

    /// Reads the outputs into the component's own ranges of the store.
    #[inline]
    pub(super) fn get_outputs(
        &mut self,
        reals: &mut [f64],
        ints: &mut [i32],
        strings: &mut [String],
    ) -> std::result::Result<(), CallError> {
        self.instance
            .get_real(&self.real_get_vrs, &mut reals[self.real_range.clone()])?;
        self.instance
            .get_integer(&self.int_get_vrs, &mut ints[self.int_range.clone()])?;
        self.instance
            .get_boolean(&self.bool_get_vrs, &mut ints[self.bool_range.clone()])?;
        for (&vr, slot) in self
            .string_get_vrs
            .iter()
            .zip(&mut strings[self.string_range.clone()])
        {
            *slot = self.instance.get_string(vr)?;
        }
        Ok(())
    }

    /// Reads this component's outputs into exactly its own ranges of the store.
    pub(super) fn get_outputs_into(
        &mut self,
        reals: &mut [f64],
        ints: &mut [i32],
        bools: &mut [i32],
    ) -> std::result::Result<(), CallError> {
        self.instance.get_real(&self.real_get_vrs, reals)?;
        self.instance.get_integer(&self.int_get_vrs, ints)?;
        self.instance.get_boolean(&self.bool_get_vrs, bools)
    }

    #[inline]
    pub(super) fn timed_step(
        &mut self,
        clock: StepClock,
        time: f64,
        step: f64,
    ) -> std::result::Result<(), CallError> {
        let begin = clock.ticks();
        let result = self.instance.do_step(time, step);
        self.step_ticks = self
            .step_ticks
            .wrapping_add(clock.ticks().wrapping_sub(begin));
        match result {
            Err(e) if e.status == fmu_types::fmi2::fmi2Discard => self.discarded(e, time + step),
            other => other,
        }
    }

    /// An fmi2Discard from fmi2DoStep ends the run without an error when the FMU asks to
    /// terminate (as fmpy does); otherwise it is the step's failure.
    #[cold]
    fn discarded(&mut self, error: CallError, step_end: f64) -> std::result::Result<(), CallError> {
        match self.instance.terminated_at(step_end) {
            Some(time) => {
                self.terminated_at = Some(time);
                Ok(())
            }
            None => Err(error),
        }
    }
}

/// A failed call with the context needed for the one-line message.
pub(super) struct Failure {
    pub(super) component: usize,
    pub(super) time: f64,
    pub(super) phase: &'static str,
    pub(super) error: CallError,
}

/// The component that asked to end the simulation, and the time it reached.
pub(super) fn termination(runtimes: &[Runtime]) -> Option<(usize, f64)> {
    runtimes
        .iter()
        .enumerate()
        .find_map(|(i, r)| r.terminated_at.map(|t| (i, t)))
}

pub(super) fn describe_failure(system: &System, runtimes: &[Runtime], f: &Failure) -> String {
    format!(
        "component '{}' ({}) failed at t={} during {}: {}",
        system.components[f.component].name,
        runtimes[f.component].fmu_file,
        f.time,
        f.phase,
        f.error.describe()
    )
}

pub(super) fn set_parameter(
    instance: &mut FmuInstance,
    vr: u32,
    value: &Literal,
) -> std::result::Result<(), CallError> {
    match value {
        Literal::Real(v) => instance.set_real(&[vr], &[*v]),
        Literal::Integer(v) => instance.set_integer(&[vr], &[*v as i32]),
        Literal::Boolean(v) => instance.set_boolean(&[vr], &[*v as i32]),
        Literal::String(v) => instance.set_string(vr, v),
    }
}
