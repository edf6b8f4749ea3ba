//! Time-varying inputs from a CSV file in fmpy's layout: a header of names (quoted or not),
//! the first column the time in seconds (non-decreasing; a time written twice is an event),
//! then one column per input (or tunable parameter) named as `--record` names variables
//! (`u` for a single FMU, `Component.u` in a system).
//!
//! Before each doStep at a communication point t, every signal is applied at t exactly as
//! fmpy's `Input.apply(t, after_event=True)` applies it, and once at the start time in
//! initialization mode as `Input.apply(t0)` (values before an event):
//! - continuous Real inputs (variability continuous) are interpolated linearly between rows,
//!   taking the value after an event at the event's time;
//! - discrete ones (Integer, Enumeration, Boolean, String, and Reals of variability discrete or
//!   tunable) hold the value of the last row at or before t (right-continuous);
//! - before the first row the first values hold, after the last row the last ones.
//!
//! Integer and Boolean cells are numbers (truncated toward zero, as fmpy's conversion to
//! fmi2Integer does) or `true`/`false`; String cells are text. Unlike fmpy, cosim keeps its
//! fixed communication grid: an input event between two communication points takes effect at
//! the next one.
use crate::error::Result;
use crate::model_description::{Causality, ScalarVariable, VarType};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// One column's values, in the type its variable travels as.
#[derive(Debug, Clone)]
pub enum ColumnValues {
    Real(Vec<f64>),
    /// fmi2Integer, fmi2Boolean (0/1) or an Enumeration's value.
    Int(Vec<i32>),
    String(Vec<String>),
}

/// One input driven by the file.
#[derive(Debug, Clone)]
pub struct Signal {
    pub component: usize,
    pub variable: ScalarVariable,
    /// Interpolated (continuous Real) or held.
    pub continuous: bool,
    pub values: ColumnValues,
}

/// The parsed file: the time grid and the columns, as text and, where every cell of a column
/// is a finite number, as numbers (parsed once, however many runs read the file).
#[derive(Debug, Clone)]
pub struct InputFile {
    pub shown: String,
    pub times: Vec<f64>,
    pub columns: Vec<(String, Vec<String>)>,
    /// Per column: its cells as finite numbers, or the row of the first cell that is not one.
    numbers: Vec<std::result::Result<Vec<f64>, usize>>,
}

/// The cells as finite numbers, or the row of the first that is not one.
fn finite_numbers(cells: &[String]) -> std::result::Result<Vec<f64>, usize> {
    cells
        .iter()
        .enumerate()
        .map(|(row, c)| c.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or(row))
        .collect()
}

/// How many parsed files [`InputFile::read_kept`] keeps.
const KEPT_FILES: usize = 8;

/// Python's `math.isclose(a, b)` with its defaults (rel_tol 1e-9), which fmpy uses.
fn isclose(a: f64, b: f64) -> bool {
    a == b || (a.is_finite() && b.is_finite() && (a - b).abs() <= 1e-9 * a.abs().max(b.abs()))
}

impl InputFile {
    pub fn read(path: &Path) -> Result<InputFile> {
        let shown = path.display().to_string();
        let bytes = std::fs::read(path)
            .map_err(|e| crate::err!("--input-file {shown}: cannot read: {e}"))?;
        InputFile::parse(shown, &bytes)
    }

    /// The file's text `bytes`, `shown` as its name in errors.
    fn parse(shown: String, bytes: &[u8]) -> Result<InputFile> {
        // Fields are trimmed where they are used (csv's own trimming rebuilds every record).
        let mut reader = csv::ReaderBuilder::new().from_reader(bytes);
        let header: Vec<String> = reader
            .headers()
            .map_err(|e| crate::err!("--input-file {shown}: cannot read its header: {e}"))?
            .iter()
            .map(|h| h.trim().trim_matches('"').to_string())
            .collect();
        if header.len() < 2 {
            bail!("--input-file {shown}: expected a header `time,<input>,...` with at least one input column");
        }
        let mut times = Vec::new();
        let mut columns: Vec<(String, Vec<String>)> = header[1..]
            .iter()
            .map(|h| (h.clone(), Vec::new()))
            .collect();
        // One record read into again and again: no allocation per row.
        let mut record = csv::StringRecord::new();
        for row in 0.. {
            let line = row + 2;
            let more = reader
                .read_record(&mut record)
                .map_err(|e| crate::err!("--input-file {shown}:{line}: {e}"))?;
            if !more {
                break;
            }
            let time_text = record.get(0).unwrap_or("").trim();
            let time: f64 = time_text.parse().map_err(|_| {
                crate::err!("--input-file {shown}:{line}: time '{time_text}' is not a number")
            })?;
            if !time.is_finite() {
                bail!("--input-file {shown}:{line}: time {time} is not finite");
            }
            if let Some(&previous) = times.last() {
                if time < previous {
                    bail!("--input-file {shown}:{line}: time {time} is before the previous row's {previous}; times must not decrease");
                }
            }
            times.push(time);
            for (i, (_, cells)) in columns.iter_mut().enumerate() {
                cells.push(record.get(i + 1).unwrap_or("").trim().to_string());
            }
        }
        if times.is_empty() {
            bail!("--input-file {shown}: no rows below the header");
        }
        let numbers = columns.iter().map(|(_, c)| finite_numbers(c)).collect();
        Ok(InputFile {
            shown,
            times,
            columns,
            numbers,
        })
    }

    /// [`InputFile::read`], kept for the process: the last few files parsed are returned again
    /// while their bytes are the same (reading and comparing them costs a fraction of parsing),
    /// so that repeated runs (a sweep's points, `cosim.run` in a loop) do not parse the same
    /// file each time.
    pub fn read_kept(path: &Path) -> Result<Arc<InputFile>> {
        type Kept = Vec<(PathBuf, Vec<u8>, Arc<InputFile>)>;
        static KEPT: Mutex<Kept> = Mutex::new(Vec::new());
        let shown = path.display().to_string();
        let bytes = std::fs::read(path)
            .map_err(|e| crate::err!("--input-file {shown}: cannot read: {e}"))?;
        let key = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
        {
            let kept = KEPT.lock().unwrap_or_else(|e| e.into_inner());
            if let Some((_, _, file)) = kept.iter().find(|(k, b, _)| *k == key && *b == bytes) {
                return Ok(file.clone());
            }
        }
        let file = Arc::new(InputFile::parse(shown, &bytes)?);
        let mut kept = KEPT.lock().unwrap_or_else(|e| e.into_inner());
        kept.retain(|(k, _, _)| *k != key);
        kept.push((key, bytes, file.clone()));
        if kept.len() > KEPT_FILES {
            kept.remove(0);
        }
        Ok(file)
    }

    /// Converts a column to the values of `variable`, refusing what it cannot hold.
    pub fn signal(
        &self,
        column: usize,
        component: usize,
        variable: &ScalarVariable,
    ) -> Result<Signal> {
        let (name, cells) = &self.columns[column];
        if variable.causality != Causality::Input && variable.variability != "tunable" {
            bail!(
                "--input-file {}: column '{name}' is {} {}; only inputs and tunable parameters can follow an input file",
                self.shown,
                variable.variability,
                variable.causality.name()
            );
        }
        let bad = |row: usize, expected: &str| {
            crate::err!(
                "--input-file {}:{}: column '{name}': '{}' is not {expected}",
                self.shown,
                row + 2,
                cells[row]
            )
        };
        let values = match variable.var_type {
            VarType::Real => match &self.numbers[column] {
                Ok(values) => ColumnValues::Real(values.clone()),
                Err(row) => return Err(bad(*row, "a finite number")),
            },
            VarType::Integer | VarType::Boolean => ColumnValues::Int(
                cells
                    .iter()
                    .enumerate()
                    .map(|(row, c)| match c.as_str() {
                        "true" | "True" if variable.var_type == VarType::Boolean => Ok(1),
                        "false" | "False" if variable.var_type == VarType::Boolean => Ok(0),
                        _ => c
                            .parse::<f64>()
                            .ok()
                            .filter(|v| v.is_finite() && v.abs() < 2_147_483_648.0)
                            .map(|v| {
                                let v = v.trunc() as i32;
                                if variable.var_type == VarType::Boolean {
                                    (v != 0) as i32
                                } else {
                                    v
                                }
                            })
                            .ok_or_else(|| bad(row, "a number that fits an fmi2Integer")),
                    })
                    .collect::<Result<_>>()?,
            ),
            VarType::String => ColumnValues::String(cells.clone()),
        };
        Ok(Signal {
            component,
            variable: variable.clone(),
            continuous: variable.var_type == VarType::Real && variable.variability == "continuous",
            values,
        })
    }

    /// The row whose held value applies at `time` (fmpy's `Input.interpolate`, discrete).
    pub fn held_row(&self, time: f64, after_event: bool) -> usize {
        let t = &self.times;
        let n = t.len();
        let i0 = t.partition_point(|&x| x < time);
        if n < 2 || i0 == 0 {
            return 0;
        }
        if i0 == n {
            return n - 1;
        }
        let mut i = i0 - 1;
        if after_event {
            while i + 1 < n && (t[i + 1] < time || isclose(time, t[i + 1])) {
                i += 1;
            }
        }
        i
    }

    /// The weights of two rows that give a continuous value at `time` (fmpy's
    /// `Input.interpolate`, continuous): `(i0, w0, i1, w1)` with value `w0 v[i0] + w1 v[i1]`,
    /// or `w0 = 1, w1 = 0` where one row's value is taken as it is.
    pub fn interpolation(&self, time: f64, after_event: bool) -> (usize, f64, usize, f64) {
        let t = &self.times;
        let n = t.len();
        let i0 = t.partition_point(|&x| x < time);
        if n < 2 || i0 == 0 {
            return (0, 1.0, 0, 0.0);
        }
        if i0 == n {
            return (n - 1, 1.0, n - 1, 0.0);
        }
        if isclose(time, t[i0]) && i0 < n - 1 && isclose(t[i0], t[i0 + 1]) {
            let mut i = i0;
            if after_event {
                while i < n - 1 && isclose(t[i], t[i + 1]) {
                    i += 1;
                }
            }
            return (i, 1.0, i, 0.0);
        }
        let (a, b) = (i0 - 1, i0);
        let w0 = (t[b] - time) / (t[b] - t[a]);
        (a, w0, b, 1.0 - w0)
    }
}

/// A component's signals from the file, grouped by how they are set, with their buffers.
#[derive(Debug)]
pub struct ComponentInputs {
    pub file: Arc<InputFile>,
    pub real_vrs: Vec<u32>,
    pub reals: Vec<(bool, Vec<f64>)>,
    pub real_buf: Vec<f64>,
    pub int_vrs: Vec<u32>,
    pub ints: Vec<Vec<i32>>,
    pub int_buf: Vec<i32>,
    pub bool_vrs: Vec<u32>,
    pub bools: Vec<Vec<i32>>,
    pub bool_buf: Vec<i32>,
    pub strings: Vec<(u32, Vec<String>)>,
}

impl ComponentInputs {
    pub fn new(file: Arc<InputFile>) -> Self {
        ComponentInputs {
            file,
            real_vrs: Vec::new(),
            reals: Vec::new(),
            real_buf: Vec::new(),
            int_vrs: Vec::new(),
            ints: Vec::new(),
            int_buf: Vec::new(),
            bool_vrs: Vec::new(),
            bools: Vec::new(),
            bool_buf: Vec::new(),
            strings: Vec::new(),
        }
    }

    pub fn add(&mut self, signal: Signal) {
        let vr = signal.variable.value_reference;
        match (signal.variable.var_type, signal.values) {
            (_, ColumnValues::Real(v)) => {
                self.real_vrs.push(vr);
                self.reals.push((signal.continuous, v));
                self.real_buf.push(0.0);
            }
            (VarType::Boolean, ColumnValues::Int(v)) => {
                self.bool_vrs.push(vr);
                self.bools.push(v);
                self.bool_buf.push(0);
            }
            (_, ColumnValues::Int(v)) => {
                self.int_vrs.push(vr);
                self.ints.push(v);
                self.int_buf.push(0);
            }
            (_, ColumnValues::String(v)) => self.strings.push((vr, v)),
        }
    }

    /// Fills the buffers with the values at `time`; returns the row of held values.
    pub fn evaluate(&mut self, time: f64, after_event: bool) -> usize {
        let file = &self.file;
        let held = file.held_row(time, after_event);
        let (i0, w0, i1, w1) = file.interpolation(time, after_event);
        for (dst, (continuous, v)) in self.real_buf.iter_mut().zip(&self.reals) {
            *dst = if !*continuous {
                v[held]
            } else if w1 == 0.0 {
                v[i0]
            } else {
                w0 * v[i0] + w1 * v[i1]
            };
        }
        for (dst, v) in self.int_buf.iter_mut().zip(&self.ints) {
            *dst = v[held];
        }
        for (dst, v) in self.bool_buf.iter_mut().zip(&self.bools) {
            *dst = v[held];
        }
        held
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(times: &[f64]) -> InputFile {
        InputFile {
            shown: "t.csv".into(),
            times: times.to_vec(),
            columns: Vec::new(),
            numbers: Vec::new(),
        }
    }

    #[test]
    fn held_values_are_right_continuous_after_an_event() {
        let f = file(&[0.0, 0.5, 0.5, 1.0]);
        assert_eq!(f.held_row(0.25, true), 0);
        assert_eq!(f.held_row(0.5, false), 0);
        assert_eq!(f.held_row(0.5, true), 2);
        assert_eq!(f.held_row(2.0, true), 3);
        assert_eq!(f.held_row(-1.0, true), 0);
    }

    #[test]
    fn continuous_values_interpolate_and_jump_at_events() {
        let f = file(&[0.0, 1.0, 1.0, 2.0]);
        assert_eq!(f.interpolation(0.25, true), (0, 0.75, 1, 0.25));
        assert_eq!(f.interpolation(1.0, false), (1, 1.0, 1, 0.0));
        assert_eq!(f.interpolation(1.0, true), (2, 1.0, 2, 0.0));
        assert_eq!(f.interpolation(3.0, true), (3, 1.0, 3, 0.0));
    }

    fn real_input(name: &str) -> ScalarVariable {
        ScalarVariable {
            name: name.into(),
            value_reference: 0,
            var_type: VarType::Real,
            causality: Causality::Input,
            variability: "continuous".into(),
            unit: None,
            start: None,
            initial: None,
            enumeration: None,
            description: None,
            index: 1,
        }
    }

    #[test]
    fn numeric_columns_are_parsed_once_and_a_bad_cell_is_named_by_its_line() {
        let f =
            InputFile::parse("t.csv".into(), b"time,u,v\n0,1.5,2\n1,2.5,x\n2,-0,inf\n").unwrap();
        match f.signal(0, 0, &real_input("u")).unwrap().values {
            ColumnValues::Real(v) => assert_eq!(v, [1.5, 2.5, -0.0]),
            other => panic!("{other:?}"),
        }
        let e = f.signal(1, 0, &real_input("v")).unwrap_err().0;
        assert!(
            e.contains("t.csv:3: column 'v': 'x' is not a finite number"),
            "{e}"
        );
    }

    #[test]
    fn a_kept_file_is_read_again_once_it_changes() {
        let dir = std::env::temp_dir().join(format!("cosim-input-kept-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("inputs.csv");
        std::fs::write(&path, "\"time\", \"u\"\n0.0, 1.5\n1.0, 2.5\n").unwrap();
        let first = InputFile::read_kept(&path).unwrap();
        assert_eq!(first.times, [0.0, 1.0]);
        assert_eq!(
            first.columns,
            [("u".to_string(), vec!["1.5".into(), "2.5".into()])]
        );
        assert!(Arc::ptr_eq(&first, &InputFile::read_kept(&path).unwrap()));
        // A rewrite of another size is a new version of the file, and so is one of the same
        // size at once (within one tick of the file system's clock).
        std::fs::write(&path, "time,u\n0.0,3.5\n").unwrap();
        let second = InputFile::read_kept(&path).unwrap();
        assert_eq!(second.columns[0].1, ["3.5"]);
        std::fs::write(&path, "time,u\n0.0,4.5\n").unwrap();
        assert_eq!(InputFile::read_kept(&path).unwrap().columns[0].1, ["4.5"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
