//! The fixed-step master: initialization, Jacobi or Gauss-Seidel stepping, recording.
//!
//! Values travel through one flat store: each component's outputs that are connected or recorded
//! own a contiguous range of `reals` (or `ints`, for Integer and Boolean), filled by one batched
//! fmi2GetReal/GetInteger/GetBoolean per component; each component's connected inputs are a list
//! of (store slot, scale, offset) gathered into a scratch buffer and set with one batched
//! fmi2SetX. All tables are built before the first step, so the step loop does not allocate.
use crate::error::{Error, Result};
use crate::import::{CallError, Instance};
use crate::input_file::{ComponentInputs, InputFile};
use crate::model_description::{Causality, VarType};
use crate::ssp::Literal;
use crate::system::System;
use std::io::Write;
use std::ops::Range;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Algorithm {
    /// All components step from the outputs of the previous communication point (like libcosim).
    Jacobi,
    /// Components step one after another in connection order, each using the newest outputs.
    GaussSeidel,
}

impl Algorithm {
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Jacobi => "jacobi",
            Algorithm::GaussSeidel => "gauss-seidel",
        }
    }
}

pub struct RunOptions {
    pub start_time: f64,
    pub stop_time: f64,
    pub step_size: f64,
    pub algorithm: Algorithm,
    /// `Component.variable` names (a single FMU's own names); empty records every output.
    pub record: Vec<String>,
    /// Time-varying inputs (see [`crate::input_file`]).
    pub input_file: Option<Arc<InputFile>>,
    pub output: Option<PathBuf>,
    /// Keep recorded values in memory (for plotting).
    pub keep_results: bool,
    /// 0: decide from measured step costs; 1: sequential; N: N threads (Jacobi only).
    pub threads: usize,
    pub fmu_logging: bool,
    pub progress: bool,
}

pub struct ComponentTiming {
    pub name: String,
    pub do_step: Duration,
}

pub struct Summary {
    pub steps: u64,
    pub start_time: f64,
    pub stop_time: f64,
    pub step_size: f64,
    pub algorithm: Algorithm,
    pub threads: usize,
    pub wall: Duration,
    pub loop_wall: Duration,
    pub components: Vec<ComponentTiming>,
    pub columns: Vec<String>,
    /// Each column's type (Enumerations are Integer).
    pub column_types: Vec<VarType>,
    /// Column-major recorded values (only with `keep_results`), time first; NaN for Strings.
    pub results: Vec<Vec<f64>>,
    /// With `keep_results`: each String column's values, by its index in `columns`.
    pub string_results: Vec<(usize, Vec<String>)>,
    /// The last recorded row: time, then each column (NaN for a String column).
    pub last_row: Vec<f64>,
    /// Each column's last value as the CSV writes it (Strings as their text).
    pub last_text: Vec<String>,
    /// A component that ended the simulation early (fmi2Discard with fmi2Terminated), and when.
    pub terminated: Option<(String, f64)>,
}

/// The component that asked to end the simulation, and the time it reached.
fn termination(runtimes: &[Runtime]) -> Option<(usize, f64)> {
    runtimes
        .iter()
        .enumerate()
        .find_map(|(i, r)| r.terminated_at.map(|t| (i, t)))
}

/// A recorded column: where its value comes from in the store.
#[derive(Debug, Clone, Copy)]
enum Column {
    Real(usize),
    /// A connected Real input: the converted source value.
    Derived(usize, f64, f64),
    Integer(usize),
    Boolean(usize),
    /// A slot of the string store.
    Str(usize),
}

impl Column {
    fn var_type(self) -> VarType {
        match self {
            Column::Real(_) | Column::Derived(..) => VarType::Real,
            Column::Integer(_) => VarType::Integer,
            Column::Boolean(_) => VarType::Boolean,
            Column::Str(_) => VarType::String,
        }
    }
}

struct Runtime {
    instance: Instance,
    fmu_file: String,
    real_get_vrs: Vec<u32>,
    real_range: Range<usize>,
    int_get_vrs: Vec<u32>,
    int_range: Range<usize>,
    bool_get_vrs: Vec<u32>,
    bool_range: Range<usize>,
    real_set_vrs: Vec<u32>,
    real_set_from: Vec<(usize, f64, f64)>,
    real_set_buf: Vec<f64>,
    int_set_vrs: Vec<u32>,
    int_set_from: Vec<usize>,
    int_set_buf: Vec<i32>,
    bool_set_vrs: Vec<u32>,
    bool_set_from: Vec<usize>,
    bool_set_buf: Vec<i32>,
    /// Recorded String outputs and their slots in the string store (never connected).
    string_get_vrs: Vec<u32>,
    string_range: Range<usize>,
    /// Inputs that follow the input file.
    file_inputs: Option<ComponentInputs>,
    /// Ticks of [`StepClock`] spent in fmi2DoStep.
    step_ticks: u64,
    /// Set when the FMU answered a doStep with fmi2Discard and asked to end the simulation
    /// (fmi2Terminated): the time it reached.
    terminated_at: Option<f64>,
}

/// The clock for per-component doStep times: read twice per component and step, so it must be
/// cheap. On x86_64 with an invariant TSC (constant rate, not stopped in idle states: the
/// CPU's own guarantee, CPUID 0x80000007 EDX bit 8) it is the time-stamp counter, about a
/// third of the cost of `Instant::now` here; elsewhere it is nanoseconds from an `Instant`.
/// Ticks become time by the rate measured over the step loop against `Instant`
/// ([`StepClock::calibrate`]), so the summary's times are the measured ones, not estimates.
#[derive(Clone, Copy)]
enum StepClock {
    #[cfg(target_arch = "x86_64")]
    Tsc,
    Instant(Instant),
}

impl StepClock {
    fn new() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            // Leaf 0x80000007 is valid when the maximum extended leaf reaches it.
            use std::arch::x86_64::__cpuid;
            let invariant_tsc =
                __cpuid(0x8000_0000).eax >= 0x8000_0007 && __cpuid(0x8000_0007).edx & (1 << 8) != 0;
            if invariant_tsc {
                return StepClock::Tsc;
            }
        }
        StepClock::Instant(Instant::now())
    }

    #[inline(always)]
    fn ticks(self) -> u64 {
        match self {
            // SAFETY: rdtsc has no preconditions on x86_64.
            #[cfg(target_arch = "x86_64")]
            StepClock::Tsc => unsafe { std::arch::x86_64::_rdtsc() },
            StepClock::Instant(base) => base.elapsed().as_nanos() as u64,
        }
    }

    /// Seconds per tick, from `ticks` counted while `Instant` measured `elapsed`.
    fn calibrate(self, ticks: u64, elapsed: Duration) -> f64 {
        match self {
            #[cfg(target_arch = "x86_64")]
            StepClock::Tsc if ticks > 0 => elapsed.as_secs_f64() / ticks as f64,
            _ => 1e-9,
        }
    }
}

impl Runtime {
    /// Sets the connected inputs from the store and the inputs of the input file at `time`
    /// (`after_event`: their values after an event at `time`; see [`crate::input_file`]).
    #[inline]
    fn set_inputs(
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

    #[cold]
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
    fn get_outputs(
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
    fn get_outputs_into(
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
    fn timed_step(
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
            Err(e) if e.status == fmu::ffi::fmi2Discard => self.discarded(e, time + step),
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
struct Failure {
    component: usize,
    time: f64,
    phase: &'static str,
    error: CallError,
}

struct Recorder {
    columns: Vec<Column>,
    names: Vec<String>,
    writer: Option<csv::Writer<std::io::BufWriter<std::fs::File>>>,
    output: Option<PathBuf>,
    kept: Option<Vec<Vec<f64>>>,
    /// With `kept`: the values of each String column (its index among the columns).
    kept_strings: Vec<(usize, Vec<String>)>,
    last_row: Vec<f64>,
    field: String,
}

impl Recorder {
    fn value(&self, c: Column, reals: &[f64], ints: &[i32]) -> f64 {
        match c {
            Column::Real(s) => reals[s],
            Column::Derived(s, scale, offset) => scale * reals[s] + offset,
            Column::Integer(s) | Column::Boolean(s) => ints[s] as f64,
            Column::Str(_) => f64::NAN,
        }
    }

    /// Each column's value as the CSV writes it.
    fn texts(&self, reals: &[f64], ints: &[i32], strings: &[String]) -> Vec<String> {
        self.columns
            .iter()
            .map(|&c| match c {
                Column::Str(s) => strings[s].clone(),
                Column::Boolean(s) => if ints[s] != 0 { "1" } else { "0" }.to_string(),
                Column::Integer(s) => ints[s].to_string(),
                _ => ryu::Buffer::new()
                    .format(self.value(c, reals, ints))
                    .to_string(),
            })
            .collect()
    }

    fn record(&mut self, time: f64, reals: &[f64], ints: &[i32], strings: &[String]) -> Result<()> {
        use std::fmt::Write as _;
        self.last_row[0] = time;
        for i in 0..self.columns.len() {
            self.last_row[i + 1] = self.value(self.columns[i], reals, ints);
        }
        if let Some(kept) = &mut self.kept {
            for (column, &v) in kept.iter_mut().zip(&self.last_row) {
                column.push(v);
            }
            for (i, values) in &mut self.kept_strings {
                if let Column::Str(s) = self.columns[*i] {
                    values.push(strings[s].clone());
                }
            }
        }
        if let Some(writer) = &mut self.writer {
            let io = |e: csv::Error| {
                crate::err!(
                    "{}: cannot write results: {e}",
                    self.output
                        .as_ref()
                        .map(|p| p.display().to_string())
                        .unwrap_or_default()
                )
            };
            // ryu prints the shortest text that parses back to the same f64, like numpy's str.
            let mut number = ryu::Buffer::new();
            writer.write_field(number.format(time)).map_err(io)?;
            for (i, &c) in self.columns.iter().enumerate() {
                match c {
                    // Booleans as 1/0: fmpy's read_csv parses every field as a number.
                    Column::Boolean(s) => writer.write_field(if ints[s] != 0 { "1" } else { "0" }),
                    Column::Integer(s) => {
                        self.field.clear();
                        let _ = write!(self.field, "{}", ints[s]);
                        writer.write_field(&self.field)
                    }
                    Column::Str(s) => writer.write_field(&strings[s]),
                    _ => writer.write_field(number.format(self.last_row[i + 1])),
                }
                .map_err(io)?;
            }
            writer.write_record(None::<&[u8]>).map_err(io)?;
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        if let Some(writer) = &mut self.writer {
            writer.flush().map_err(|e| {
                crate::err!(
                    "{}: cannot write results: {e}",
                    self.output
                        .as_ref()
                        .map(|p| p.display().to_string())
                        .unwrap_or_default()
                )
            })?;
        }
        Ok(())
    }
}

/// The communication points: t_k = t0 + k h, as fmpy computes them, each doStep from t_k to
/// t_(k+1) (so the step passed is t_(k+1) - t_k, which can differ from h in its last bits).
/// A stop time off the grid ends with a shorter last step when every FMU can handle a variable
/// communication step size.
#[derive(Debug, Clone, Copy)]
pub struct Grid {
    t0: f64,
    h: f64,
    stop: f64,
    pub steps: u64,
    /// Whether the last step ends at `stop` rather than on the grid.
    shortened_last: bool,
}

impl Grid {
    /// `fixed_step_fmu` names an FMU that cannot handle a variable step, if any.
    pub fn new(start: f64, stop: f64, step: f64, fixed_step_fmu: Option<&str>) -> Result<Grid> {
        if step.is_nan() || step <= 0.0 || !step.is_finite() {
            bail!("step size {step} must be a positive number");
        }
        if !start.is_finite() || stop.is_nan() || stop <= start || !stop.is_finite() {
            bail!("stop time {stop} must be a finite time after start time {start}");
        }
        let ratio = (stop - start) / step;
        let n = ratio.round();
        if (ratio - n).abs() <= 1e-6 * n.max(1.0) {
            return Ok(Grid {
                t0: start,
                h: step,
                stop,
                steps: n as u64,
                shortened_last: false,
            });
        }
        if let Some(fmu) = fixed_step_fmu {
            bail!(
                "stop time {stop} is not a whole number of steps of {step} from start time {start} ({ratio} steps), and {fmu} cannot shorten its last step (canHandleVariableCommunicationStepSize is false)"
            );
        }
        Ok(Grid {
            t0: start,
            h: step,
            stop,
            steps: ratio.ceil() as u64,
            shortened_last: true,
        })
    }

    /// The communication point k (0 ..= steps).
    #[inline]
    pub fn time(&self, k: u64) -> f64 {
        if self.shortened_last && k == self.steps {
            self.stop
        } else {
            self.t0 + k as f64 * self.h
        }
    }

    /// Step k: its start time and its size.
    #[inline]
    pub fn step(&self, k: u64) -> (f64, f64) {
        let t = self.time(k);
        (t, self.time(k + 1) - t)
    }
}

fn describe_failure(system: &System, runtimes: &[Runtime], f: &Failure) -> String {
    format!(
        "component '{}' ({}) failed at t={} during {}: {}",
        system.components[f.component].name,
        runtimes[f.component].fmu_file,
        f.time,
        f.phase,
        f.error.describe()
    )
}

/// Builds the store layout and the per-component tables, and instantiates every component.
/// What `build` sets up: runtimes, store sizes (reals, ints, strings), recorded columns and
/// names.
type Built = (Vec<Runtime>, [usize; 3], Vec<Column>, Vec<String>);

fn build(system: &System, options: &RunOptions) -> Result<Built> {
    let n = system.components.len();
    // Which variables each component must read after every step.
    let mut real_reads: Vec<Vec<u32>> = vec![Vec::new(); n];
    let mut int_reads: Vec<Vec<u32>> = vec![Vec::new(); n];
    let mut bool_reads: Vec<Vec<u32>> = vec![Vec::new(); n];
    let mut string_reads: Vec<Vec<u32>> = vec![Vec::new(); n];
    let add = |list: &mut Vec<u32>, vr: u32| {
        if !list.contains(&vr) {
            list.push(vr);
        }
    };
    for l in &system.links {
        let c = l.from_component;
        match l.from.var_type {
            VarType::Real => add(&mut real_reads[c], l.from.value_reference),
            VarType::Integer => add(&mut int_reads[c], l.from.value_reference),
            VarType::Boolean => add(&mut bool_reads[c], l.from.value_reference),
            VarType::String => unreachable!("String links are refused in resolve"),
        }
    }
    let mut recorded = Vec::new();
    if options.record.is_empty() {
        for (i, c) in system.components.iter().enumerate() {
            for v in &c.model().variables {
                if v.causality == Causality::Output {
                    recorded.push((i, v.clone()));
                }
            }
        }
    } else {
        for path in &options.record {
            let (i, v) = system
                .find_variable(path)
                .map_err(|e| crate::err!("--record {}", e.0))?;
            recorded.push((i, v));
        }
    }
    let link_into = |i: usize, vr: u32, t: VarType| {
        system
            .links
            .iter()
            .find(|l| l.to_component == i && l.to.value_reference == vr && l.to.var_type == t)
    };
    for (i, v) in &recorded {
        if v.causality == Causality::Input && link_into(*i, v.value_reference, v.var_type).is_some()
        {
            continue; // recorded from its source
        }
        match v.var_type {
            VarType::Real => add(&mut real_reads[*i], v.value_reference),
            VarType::Integer => add(&mut int_reads[*i], v.value_reference),
            VarType::Boolean => add(&mut bool_reads[*i], v.value_reference),
            VarType::String => add(&mut string_reads[*i], v.value_reference),
        }
    }
    // Store layout: contiguous ranges per component.
    let mut real_base = vec![0; n + 1];
    let mut int_base = vec![0; n + 1];
    let mut bool_base = vec![0; n + 1];
    let mut string_base = vec![0; n + 1];
    let mut cursor_real = 0;
    let mut cursor_int = 0;
    let mut cursor_string = 0;
    for i in 0..n {
        string_base[i] = cursor_string;
        cursor_string += string_reads[i].len();
        real_base[i] = cursor_real;
        cursor_real += real_reads[i].len();
        int_base[i] = cursor_int;
        cursor_int += int_reads[i].len();
        bool_base[i] = cursor_int;
        cursor_int += bool_reads[i].len();
    }
    let slot_of = |i: usize, vr: u32, t: VarType| -> usize {
        let (list, base) = match t {
            VarType::Real => (&real_reads[i], real_base[i]),
            VarType::Integer => (&int_reads[i], int_base[i]),
            VarType::Boolean => (&bool_reads[i], bool_base[i]),
            VarType::String => (&string_reads[i], string_base[i]),
        };
        base + list
            .iter()
            .position(|&x| x == vr)
            .expect("slot allocated above")
    };
    let mut columns = Vec::new();
    let mut names = Vec::new();
    for (i, v) in &recorded {
        names.push(system.variable_name(*i, &v.name));
        let column = match (v.causality, link_into(*i, v.value_reference, v.var_type)) {
            (Causality::Input, Some(l)) => {
                let s = slot_of(l.from_component, l.from.value_reference, l.from.var_type);
                match v.var_type {
                    VarType::Real => Column::Derived(s, l.transform.scale, l.transform.offset),
                    VarType::Integer => Column::Integer(s),
                    VarType::Boolean => Column::Boolean(s),
                    VarType::String => unreachable!("String links are refused in resolve"),
                }
            }
            _ => {
                let s = slot_of(*i, v.value_reference, v.var_type);
                match v.var_type {
                    VarType::Real => Column::Real(s),
                    VarType::Integer => Column::Integer(s),
                    VarType::Boolean => Column::Boolean(s),
                    VarType::String => Column::Str(s),
                }
            }
        };
        columns.push(column);
    }

    let mut file_inputs = bind_input_file(system, options)?;
    let mut runtimes = Vec::with_capacity(n);
    for (i, c) in system.components.iter().enumerate() {
        let instance = Instance::new(c.fmu.clone(), &c.name, options.fmu_logging)?;
        let mut rt = Runtime {
            instance,
            fmu_file: c
                .fmu
                .path
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned(),
            real_range: real_base[i]..real_base[i] + real_reads[i].len(),
            real_get_vrs: real_reads[i].clone(),
            int_range: int_base[i]..int_base[i] + int_reads[i].len(),
            int_get_vrs: int_reads[i].clone(),
            bool_range: bool_base[i]..bool_base[i] + bool_reads[i].len(),
            bool_get_vrs: bool_reads[i].clone(),
            real_set_vrs: Vec::new(),
            real_set_from: Vec::new(),
            real_set_buf: Vec::new(),
            int_set_vrs: Vec::new(),
            int_set_from: Vec::new(),
            int_set_buf: Vec::new(),
            bool_set_vrs: Vec::new(),
            bool_set_from: Vec::new(),
            bool_set_buf: Vec::new(),
            string_range: string_base[i]..string_base[i] + string_reads[i].len(),
            string_get_vrs: string_reads[i].clone(),
            file_inputs: file_inputs[i].take(),
            step_ticks: 0,
            terminated_at: None,
        };
        for l in system.links.iter().filter(|l| l.to_component == i) {
            let s = slot_of(l.from_component, l.from.value_reference, l.from.var_type);
            match l.to.var_type {
                VarType::Real => {
                    rt.real_set_vrs.push(l.to.value_reference);
                    rt.real_set_from
                        .push((s, l.transform.scale, l.transform.offset));
                }
                VarType::Integer => {
                    rt.int_set_vrs.push(l.to.value_reference);
                    rt.int_set_from.push(s);
                }
                _ => {
                    rt.bool_set_vrs.push(l.to.value_reference);
                    rt.bool_set_from.push(s);
                }
            }
        }
        rt.real_set_buf = vec![0.0; rt.real_set_vrs.len()];
        rt.int_set_buf = vec![0; rt.int_set_vrs.len()];
        rt.bool_set_buf = vec![0; rt.bool_set_vrs.len()];
        runtimes.push(rt);
    }
    Ok((
        runtimes,
        [cursor_real, cursor_int, cursor_string],
        columns,
        names,
    ))
}

/// Binds each column of the input file to the input it names, per component.
fn bind_input_file(system: &System, options: &RunOptions) -> Result<Vec<Option<ComponentInputs>>> {
    let mut bound: Vec<Option<ComponentInputs>> =
        (0..system.components.len()).map(|_| None).collect();
    let Some(file) = &options.input_file else {
        return Ok(bound);
    };
    for (column, (name, _)) in file.columns.iter().enumerate() {
        let (i, v) = system
            .find_variable(name)
            .map_err(|e| crate::err!("--input-file {}: column {}", file.shown, e.0))?;
        if let Some(l) = system.links.iter().find(|l| {
            l.to_component == i
                && l.to.value_reference == v.value_reference
                && l.to.var_type == v.var_type
        }) {
            bail!(
                "--input-file {}: column '{name}' names an input that connection {} already sets",
                file.shown,
                l.description
            );
        }
        let signal = file.signal(column, i, &v)?;
        bound[i]
            .get_or_insert_with(|| ComponentInputs::new(file.clone()))
            .add(signal);
    }
    Ok(bound)
}

fn set_parameter(
    instance: &mut Instance,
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

/// Splits components into `groups` sets with about equal step cost (longest first).
fn partition(costs: &[Duration], groups: usize) -> Vec<Vec<usize>> {
    let mut order: Vec<usize> = (0..costs.len()).collect();
    order.sort_by(|&a, &b| costs[b].cmp(&costs[a]));
    let mut sets = vec![Vec::new(); groups];
    let mut load = vec![Duration::ZERO; groups];
    for i in order {
        // Ties (e.g. no timings yet) go to the group with fewer components.
        let g = (0..groups)
            .min_by_key(|&g| (load[g], sets[g].len()))
            .unwrap_or(0);
        sets[g].push(i);
        load[g] += costs[i];
    }
    sets.retain(|s| !s.is_empty());
    for s in &mut sets {
        s.sort_unstable();
    }
    sets
}

/// Shared store for the parallel Jacobi loop; phases separated by barriers make access safe.
struct SharedStore {
    reals: *mut f64,
    reals_len: usize,
    ints: *mut i32,
    ints_len: usize,
}
// SAFETY: access is coordinated by barriers (see `run_parallel`).
unsafe impl Sync for SharedStore {}

impl SharedStore {
    /// SAFETY: no thread may write the store while the returned slices live.
    unsafe fn read(&self) -> (&[f64], &[i32]) {
        (
            std::slice::from_raw_parts(self.reals, self.reals_len),
            std::slice::from_raw_parts(self.ints, self.ints_len),
        )
    }
    /// Reads a component's outputs into its own ranges of the store. Each thread makes mutable
    /// slices of only the ranges of the components it owns, which are disjoint, so no two
    /// threads ever hold overlapping references.
    ///
    /// SAFETY: `rt` is owned by the calling thread, its ranges lie within the store (as `build`
    /// lays them out), and no thread reads the store meanwhile (phase 2 of a parallel step).
    unsafe fn write_outputs(&self, rt: &mut Runtime) -> std::result::Result<(), CallError> {
        let (real_range, int_range, bool_range) = (
            rt.real_range.clone(),
            rt.int_range.clone(),
            rt.bool_range.clone(),
        );
        debug_assert!(real_range.end <= self.reals_len);
        debug_assert!(int_range.end <= self.ints_len && bool_range.end <= self.ints_len);
        let reals =
            std::slice::from_raw_parts_mut(self.reals.add(real_range.start), real_range.len());
        let ints = std::slice::from_raw_parts_mut(self.ints.add(int_range.start), int_range.len());
        let bools =
            std::slice::from_raw_parts_mut(self.ints.add(bool_range.start), bool_range.len());
        rt.get_outputs_into(reals, ints, bools)
    }
}

/// Sync cost of one parallel Jacobi step (two barrier crossings), a conservative estimate.
const PARALLEL_SYNC_COST: Duration = Duration::from_micros(20);
const PROBE_STEPS: u64 = 20;

pub fn run(system: &System, options: &RunOptions) -> Result<Summary> {
    let wall_begin = Instant::now();
    let fixed_step_fmu = system
        .components
        .iter()
        .find(|c| !c.model().can_handle_variable_step)
        .map(|c| format!("component '{}'", c.name));
    let grid = Grid::new(
        options.start_time,
        options.stop_time,
        options.step_size,
        fixed_step_fmu.as_deref(),
    )?;
    let steps = grid.steps;
    let (t0, h) = (options.start_time, options.step_size);
    let (mut runtimes, [n_reals, n_ints, n_strings], columns, names) = build(system, options)?;
    let mut reals = vec![0.0f64; n_reals];
    let mut ints = vec![0i32; n_ints];
    let mut strings = vec![String::new(); n_strings];

    let writer = match &options.output {
        None => None,
        Some(path) => {
            let file = std::fs::File::create(path)
                .map_err(|e| crate::err!("{}: cannot create results file: {e}", path.display()))?;
            let mut buffered = std::io::BufWriter::with_capacity(1 << 16, file);
            // fmpy's layout: quoted names in the header, bare numbers below.
            let header: Vec<String> = std::iter::once("time".to_string())
                .chain(names.iter().cloned())
                .map(|n| format!("\"{}\"", n.replace('"', "\"\"")))
                .collect();
            writeln!(buffered, "{}", header.join(","))
                .map_err(|e| crate::err!("{}: cannot write results: {e}", path.display()))?;
            Some(
                csv::WriterBuilder::new()
                    .has_headers(false)
                    .from_writer(buffered),
            )
        }
    };
    let kept_strings = match options.keep_results {
        true => (columns.iter().enumerate())
            .filter(|(_, c)| matches!(c, Column::Str(_)))
            .map(|(i, _)| (i, Vec::new()))
            .collect(),
        false => Vec::new(),
    };
    let column_types = columns.iter().map(|c| c.var_type()).collect();
    let mut recorder = Recorder {
        kept_strings,
        last_row: vec![0.0; columns.len() + 1],
        kept: options
            .keep_results
            .then(|| vec![Vec::new(); columns.len() + 1]),
        columns,
        names,
        writer,
        output: options.output.clone(),
        field: String::with_capacity(32),
    };

    // Initialization: parameters in the instantiated state, then values propagated through
    // the connections once per component (enough for any acyclic chain) in initialization mode.
    let order = &system.gauss_seidel_order;
    let fail = |runtimes: &[Runtime], f: Failure| Error(describe_failure(system, runtimes, &f));
    for (i, rt) in runtimes.iter_mut().enumerate() {
        let stop = Some(options.stop_time);
        if let Err(error) = rt.instance.setup_experiment(t0, stop) {
            let f = Failure {
                component: i,
                time: t0,
                phase: "setup",
                error,
            };
            return Err(fail(&runtimes, f));
        }
        for (v, value, origin) in &system.components[i].parameters {
            if let Err(error) = set_parameter(&mut rt.instance, v.value_reference, value) {
                return Err(crate::err!(
                    "component '{}': setting {}={value} ({origin}) failed: {}",
                    system.components[i].name,
                    v.name,
                    error.describe()
                ));
            }
        }
    }
    macro_rules! try_call {
        ($i:expr, $time:expr, $phase:expr, $call:expr) => {
            if let Err(error) = $call {
                recorder.finish()?;
                let f = Failure {
                    component: $i,
                    time: $time,
                    phase: $phase,
                    error,
                };
                return Err(fail(&runtimes, f));
            }
        };
    }
    for i in 0..runtimes.len() {
        try_call!(
            i,
            t0,
            "initialization",
            runtimes[i].instance.enter_initialization_mode()
        );
    }
    // Outputs first, so that no input is ever set from an output not yet read (in a cycle the
    // first component's inputs would otherwise receive the store's zeros).
    for &i in order {
        try_call!(
            i,
            t0,
            "initialization",
            runtimes[i].get_outputs(&mut reals, &mut ints, &mut strings)
        );
    }
    for _ in 0..runtimes.len() {
        for &i in order {
            try_call!(
                i,
                t0,
                "initialization",
                runtimes[i].set_inputs(&reals, &ints, t0, false)
            );
            try_call!(
                i,
                t0,
                "initialization",
                runtimes[i].get_outputs(&mut reals, &mut ints, &mut strings)
            );
        }
    }
    for i in 0..runtimes.len() {
        try_call!(
            i,
            t0,
            "initialization",
            runtimes[i].instance.exit_initialization_mode()
        );
    }
    for &i in order {
        if options.algorithm == Algorithm::GaussSeidel {
            try_call!(
                i,
                t0,
                "initialization",
                runtimes[i].set_inputs(&reals, &ints, t0, false)
            );
        }
        try_call!(
            i,
            t0,
            "initialization",
            runtimes[i].get_outputs(&mut reals, &mut ints, &mut strings)
        );
    }
    recorder.record(t0, &reals, &ints, &strings)?;

    let progress = indicatif::ProgressBar::with_draw_target(
        Some(steps),
        indicatif::ProgressDrawTarget::hidden(),
    );
    let clock = StepClock::new();
    let loop_begin = Instant::now();
    let loop_begin_ticks = clock.ticks();
    let mut progress_shown = false;
    let mut completed: u64 = 0;
    let available = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let mut threads_used = 1;
    // String outputs are read only by the sequential loops.
    let wants_parallel = options.algorithm == Algorithm::Jacobi
        && runtimes.len() > 1
        && strings.is_empty()
        && (options.threads > 1 || (options.threads == 0 && available > 1));

    // A component that asks to end the run gives the last row at the time it reached.
    macro_rules! after_step {
        ($k:expr) => {
            let end = termination(&runtimes);
            let time = end.map_or_else(|| grid.time($k + 1), |(_, t)| t);
            recorder.record(time, &reals, &ints, &strings)?;
            completed = $k + 1;
            if end.is_some() {
                break;
            }
            if completed & 1023 == 0 && options.progress {
                if !progress_shown && loop_begin.elapsed() > Duration::from_secs(1) {
                    progress.set_draw_target(indicatif::ProgressDrawTarget::stderr());
                    progress_shown = true;
                }
                progress.set_position(completed);
            }
        };
    }

    let sequential_until = if wants_parallel && options.threads == 0 {
        PROBE_STEPS.min(steps)
    } else if wants_parallel {
        0
    } else {
        steps
    };
    for k in 0..sequential_until {
        let (t, dt) = grid.step(k);
        match options.algorithm {
            Algorithm::Jacobi => {
                for i in 0..runtimes.len() {
                    try_call!(
                        i,
                        t,
                        "setting inputs",
                        runtimes[i].set_inputs(&reals, &ints, t, true)
                    );
                }
                for i in 0..runtimes.len() {
                    try_call!(i, t, "fmi2DoStep", runtimes[i].timed_step(clock, t, dt));
                    try_call!(
                        i,
                        t + dt,
                        "reading outputs",
                        runtimes[i].get_outputs(&mut reals, &mut ints, &mut strings)
                    );
                }
            }
            Algorithm::GaussSeidel => {
                for &i in order {
                    try_call!(
                        i,
                        t,
                        "setting inputs",
                        runtimes[i].set_inputs(&reals, &ints, t, true)
                    );
                    try_call!(i, t, "fmi2DoStep", runtimes[i].timed_step(clock, t, dt));
                    try_call!(
                        i,
                        t + dt,
                        "reading outputs",
                        runtimes[i].get_outputs(&mut reals, &mut ints, &mut strings)
                    );
                }
            }
        }
        after_step!(k);
    }

    if completed < steps && termination(&runtimes).is_none() {
        // Parallel Jacobi for the remaining steps, if it pays (or was asked for).
        let threads = if options.threads > 1 {
            options.threads.min(runtimes.len())
        } else {
            available.min(runtimes.len())
        };
        let seconds_per_tick = clock.calibrate(
            clock.ticks().wrapping_sub(loop_begin_ticks),
            loop_begin.elapsed(),
        );
        let costs: Vec<Duration> = runtimes
            .iter()
            .map(|r| {
                Duration::from_secs_f64(r.step_ticks as f64 * seconds_per_tick)
                    / (completed.max(1) as u32)
            })
            .collect();
        let groups = partition(&costs, threads);
        let serial: Duration = costs.iter().sum();
        let parallel_estimate = groups
            .iter()
            .map(|g| g.iter().map(|&i| costs[i]).sum::<Duration>())
            .max()
            .unwrap_or_default()
            + PARALLEL_SYNC_COST;
        let go_parallel = options.threads > 1 || parallel_estimate * 5 < serial * 4;
        let first = completed;
        if go_parallel && groups.len() > 1 {
            threads_used = groups.len();
            let store = SharedStore {
                reals: reals.as_mut_ptr(),
                reals_len: reals.len(),
                ints: ints.as_mut_ptr(),
                ints_len: ints.len(),
            };
            let barrier = StepBarrier::new(groups.len());
            let stop = AtomicBool::new(false);
            let failure: Mutex<Option<Failure>> = Mutex::new(None);
            let mut assigned: Vec<Vec<&mut Runtime>> =
                (0..groups.len()).map(|_| Vec::new()).collect();
            let mut indices: Vec<Vec<usize>> = vec![Vec::new(); groups.len()];
            for (i, rt) in runtimes.iter_mut().enumerate() {
                let g = groups
                    .iter()
                    .position(|g| g.contains(&i))
                    .expect("every component is in a group");
                assigned[g].push(rt);
                indices[g].push(i);
            }
            let mut main_group = assigned.remove(0);
            let main_indices = indices.remove(0);
            // One worker step: inputs from the store, barrier, step and read own outputs, barrier.
            let work = |group: &mut Vec<&mut Runtime>, idx: &[usize], k: u64| -> bool {
                // A panic below must not leave the other threads waiting at a barrier forever.
                let _poison = PoisonOnPanic(&barrier);
                let (t, dt) = grid.step(k);
                // SAFETY: phase 1, every thread only reads the store.
                let (r, n) = unsafe { store.read() };
                let mut failed: Option<Failure> = None;
                for (rt, &i) in group.iter_mut().zip(idx) {
                    if let Err(error) = rt.set_inputs(r, n, t, true) {
                        failed = Some(Failure {
                            component: i,
                            time: t,
                            phase: "setting inputs",
                            error,
                        });
                        break;
                    }
                }
                if !barrier.wait() {
                    return false;
                }
                if failed.is_none() && !stop.load(Ordering::Acquire) {
                    for (rt, &i) in group.iter_mut().zip(idx) {
                        if let Err(error) = rt.timed_step(clock, t, dt) {
                            failed = Some(Failure {
                                component: i,
                                time: t,
                                phase: "fmi2DoStep",
                                error,
                            });
                            break;
                        }
                        // SAFETY: phase 2: each thread writes only the ranges of its own
                        // components and nobody reads until the next barrier.
                        if let Err(error) = unsafe { store.write_outputs(rt) } {
                            failed = Some(Failure {
                                component: i,
                                time: t + dt,
                                phase: "reading outputs",
                                error,
                            });
                            break;
                        }
                        if rt.terminated_at.is_some() {
                            stop.store(true, Ordering::Release);
                        }
                    }
                }
                if let Some(f) = failed {
                    let mut slot = failure.lock().unwrap_or_else(|p| p.into_inner());
                    if slot.is_none() {
                        *slot = Some(f);
                    }
                    stop.store(true, Ordering::Release);
                }
                barrier.wait() && !stop.load(Ordering::Acquire)
            };
            let mut record_error: Option<Error> = None;
            let scoped = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                std::thread::scope(|scope| {
                    for (mut group, idx) in assigned.into_iter().zip(indices) {
                        let work = &work;
                        scope.spawn(move || {
                            for k in first..steps {
                                if !work(&mut group, &idx, k) {
                                    break;
                                }
                            }
                        });
                    }
                    for k in first..steps {
                        if !work(&mut main_group, &main_indices, k) {
                            break;
                        }
                        // SAFETY: between the second barrier and the next step's first barrier
                        // other threads only read the store.
                        let (r, n) = unsafe { store.read() };
                        let result = recorder.record(grid.time(k + 1), r, n, &strings);
                        completed = k + 1;
                        if let Err(e) = result {
                            record_error = Some(e);
                            stop.store(true, Ordering::Release);
                            // Let the others see `stop` at their next barrier pair.
                            if k + 1 < steps {
                                work(&mut main_group, &main_indices, k + 1);
                            }
                            break;
                        }
                        if completed & 1023 == 0 && options.progress {
                            if !progress_shown && loop_begin.elapsed() > Duration::from_secs(1) {
                                progress.set_draw_target(indicatif::ProgressDrawTarget::stderr());
                                progress_shown = true;
                            }
                            progress.set_position(completed);
                        }
                    }
                });
            }));
            if let Err(panic) = scoped {
                recorder.finish()?;
                let what = panic
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| panic.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "a panic".into());
                return Err(Error(format!(
                    "internal error in cosim's parallel stepping after t = {} s ({what}); the \
                     {completed} completed steps are in the results",
                    grid.time(completed)
                )));
            }
            if let Some(e) = record_error {
                return Err(e);
            }
            let failure = failure.into_inner().unwrap_or_else(|p| p.into_inner());
            if let Some(f) = failure {
                recorder.finish()?;
                return Err(fail(&runtimes, f));
            }
            if let Some((_, time)) = termination(&runtimes) {
                // The step that ended was read into the store but not yet recorded.
                recorder.record(time, &reals, &ints, &strings)?;
                completed += 1;
            }
        } else {
            for k in first..steps {
                let (t, dt) = grid.step(k);
                for i in 0..runtimes.len() {
                    try_call!(
                        i,
                        t,
                        "setting inputs",
                        runtimes[i].set_inputs(&reals, &ints, t, true)
                    );
                }
                for i in 0..runtimes.len() {
                    try_call!(i, t, "fmi2DoStep", runtimes[i].timed_step(clock, t, dt));
                    try_call!(
                        i,
                        t + dt,
                        "reading outputs",
                        runtimes[i].get_outputs(&mut reals, &mut ints, &mut strings)
                    );
                }
                after_step!(k);
            }
        }
    }
    let loop_wall = loop_begin.elapsed();
    let seconds_per_tick = clock.calibrate(clock.ticks().wrapping_sub(loop_begin_ticks), loop_wall);
    progress.finish_and_clear();
    recorder.finish()?;
    let components = runtimes
        .iter()
        .map(|r| ComponentTiming {
            name: r.instance.name.clone(),
            do_step: Duration::from_secs_f64(r.step_ticks as f64 * seconds_per_tick),
        })
        .collect();
    let terminated = termination(&runtimes).map(|(i, t)| (system.components[i].name.clone(), t));
    drop(runtimes);
    let last_text = recorder.texts(&reals, &ints, &strings);
    Ok(Summary {
        steps: completed,
        start_time: t0,
        stop_time: terminated.as_ref().map_or(options.stop_time, |&(_, t)| t),
        step_size: h,
        algorithm: options.algorithm,
        threads: threads_used,
        wall: wall_begin.elapsed(),
        loop_wall,
        components,
        columns: recorder.names.clone(),
        column_types,
        results: recorder.kept.take().unwrap_or_default(),
        string_results: std::mem::take(&mut recorder.kept_strings),
        last_row: recorder.last_row.clone(),
        last_text,
        terminated,
    })
}

impl Summary {
    /// Prints the summary to stdout; a closed stdout (e.g. `| head`) is not an error.
    pub fn print(&self, output: Option<&std::path::Path>) {
        let _ = std::io::stdout().write_all(self.text(output).as_bytes());
    }

    pub fn text(&self, output: Option<&std::path::Path>) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        let per_step = self.loop_wall.as_secs_f64() / self.steps.max(1) as f64;
        let _ = writeln!(
            s,
            "{} steps of {} s from {} to {} s ({}, {} thread{}) in {:.3} s wall, {:.3} us per step",
            self.steps,
            self.step_size,
            self.start_time,
            self.stop_time,
            self.algorithm.name(),
            self.threads,
            if self.threads == 1 { "" } else { "s" },
            self.wall.as_secs_f64(),
            per_step * 1e6
        );
        if let Some((component, time)) = &self.terminated {
            let _ = writeln!(
                s,
                "  component '{component}' asked to end the simulation at t={time} (fmi2Discard with fmi2Terminated)"
            );
        }
        let total_fmu: Duration = self.components.iter().map(|c| c.do_step).sum();
        for c in &self.components {
            let _ = writeln!(
                s,
                "  {:<24} doStep {:>10.3} ms  ({:>5.1} % of the step loop)",
                c.name,
                c.do_step.as_secs_f64() * 1e3,
                100.0 * c.do_step.as_secs_f64() / self.loop_wall.as_secs_f64().max(1e-12)
            );
        }
        let overhead = self.loop_wall.saturating_sub(total_fmu);
        let _ = writeln!(
            s,
            "  master (transfer, recording) {:.3} ms, {:.3} us per step",
            overhead.as_secs_f64() * 1e3,
            overhead.as_secs_f64() * 1e6 / self.steps.max(1) as f64
        );
        match output {
            Some(p) => {
                let _ = writeln!(
                    s,
                    "results: {} ({} columns)",
                    p.display(),
                    self.columns.len() + 1
                );
            }
            None => {
                let _ = writeln!(s, "final values at t={}:", self.last_row[0]);
                for (name, v) in self.columns.iter().zip(&self.last_text) {
                    let _ = writeln!(s, "  {name} = {v}");
                }
            }
        }
        s
    }
}

/// A barrier for the parallel Jacobi step that a panicking thread poisons: the threads waiting
/// at it then return `false` instead of waiting forever (std's `Barrier` cannot be poisoned).
struct StepBarrier {
    threads: usize,
    state: Mutex<BarrierState>,
    released: Condvar,
}

struct BarrierState {
    arrived: usize,
    generation: u64,
    poisoned: bool,
}

impl StepBarrier {
    fn new(threads: usize) -> Self {
        Self {
            threads,
            state: Mutex::new(BarrierState {
                arrived: 0,
                generation: 0,
                poisoned: false,
            }),
            released: Condvar::new(),
        }
    }

    /// Blocks until all threads arrived; `false` if the barrier is poisoned.
    fn wait(&self) -> bool {
        let mut state = self.state.lock().unwrap_or_else(|p| p.into_inner());
        if state.poisoned {
            return false;
        }
        let generation = state.generation;
        state.arrived += 1;
        if state.arrived == self.threads {
            state.arrived = 0;
            state.generation += 1;
            self.released.notify_all();
            return true;
        }
        while state.generation == generation && !state.poisoned {
            state = self.released.wait(state).unwrap_or_else(|p| p.into_inner());
        }
        !state.poisoned
    }

    fn poison(&self) {
        let mut state = self.state.lock().unwrap_or_else(|p| p.into_inner());
        state.poisoned = true;
        self.released.notify_all();
    }
}

/// Poisons its barrier when dropped during a panic.
struct PoisonOnPanic<'a>(&'a StepBarrier);

impl Drop for PoisonOnPanic<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.0.poison();
        }
    }
}

#[cfg(test)]
mod grid_tests {
    use super::*;

    #[test]
    fn points_are_fmpys_and_an_off_grid_stop_shortens_the_last_step() {
        let g = Grid::new(0.0, 3.0, 0.1, None).unwrap();
        assert_eq!(g.steps, 30);
        assert_eq!(g.time(30), 30.0 * 0.1);
        let (t, dt) = g.step(2);
        assert_eq!((t, dt), (2.0 * 0.1, 3.0 * 0.1 - 2.0 * 0.1));
        let g = Grid::new(0.0, 1.0, 0.3, None).unwrap();
        assert_eq!(g.steps, 4);
        assert_eq!(g.step(3), (3.0 * 0.3, 1.0 - 3.0 * 0.3));
        let e = Grid::new(0.0, 1.0, 0.3, Some("component 'a'")).unwrap_err();
        assert!(
            e.0.contains("component 'a' cannot shorten its last step"),
            "{e}"
        );
        assert!(Grid::new(0.0, 1.0, 0.0, None).is_err());
        assert!(Grid::new(1.0, 1.0, 0.1, None).is_err());
        assert!(Grid::new(0.0, f64::INFINITY, 0.1, None).is_err());
    }
}

#[cfg(test)]
mod barrier_tests {
    use super::*;

    #[test]
    fn a_panicking_thread_releases_the_others() {
        let barrier = StepBarrier::new(3);
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            std::thread::scope(|scope| {
                for _ in 0..2 {
                    scope.spawn(|| {
                        let mut rounds = 0;
                        while barrier.wait() {
                            rounds += 1;
                        }
                        rounds
                    });
                }
                let _poison = PoisonOnPanic(&barrier);
                assert!(barrier.wait());
                assert!(barrier.wait());
                panic!("a bug in a stepping thread");
            })
        }));
        assert!(
            result.is_err(),
            "the panic reaches the caller instead of a hang"
        );
        assert!(!barrier.wait());
    }
}
