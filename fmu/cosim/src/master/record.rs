//! Recording: the columns a run records, written as CSV in fmpy's layout and kept in memory
//! when asked.
use super::Settings;
use crate::error::Result;
use crate::model_description::VarType;
use std::io::Write;
use std::path::PathBuf;

/// A recorded column: where its value comes from in the store.
#[derive(Debug, Clone, Copy)]
pub(super) enum Column {
    Real(usize),
    /// A connected Real input: the converted source value.
    Derived(usize, f64, f64),
    Integer(usize),
    Boolean(usize),
    /// A slot of the string store.
    Str(usize),
}

impl Column {
    pub(super) fn var_type(self) -> VarType {
        match self {
            Column::Real(_) | Column::Derived(..) => VarType::Real,
            Column::Integer(_) => VarType::Integer,
            Column::Boolean(_) => VarType::Boolean,
            Column::Str(_) => VarType::String,
        }
    }
}

pub(super) struct Recorder {
    pub(super) columns: Vec<Column>,
    pub(super) names: Vec<String>,
    writer: Option<csv::Writer<std::io::BufWriter<std::fs::File>>>,
    output: Option<PathBuf>,
    pub(super) kept: Option<Vec<Vec<f64>>>,
    /// With `kept`: the values of each String column (its index among the columns).
    pub(super) kept_strings: Vec<(usize, Vec<String>)>,
    pub(super) last_row: Vec<f64>,
    /// Each column's slot in the store when every column is a Real one.
    real_slots: Option<Vec<usize>>,
    field: String,
}

/// The results CSV with fmpy's header: quoted names, bare numbers below.
fn csv_writer(
    path: &std::path::Path,
    names: &[String],
) -> Result<csv::Writer<std::io::BufWriter<std::fs::File>>> {
    let file = std::fs::File::create(path)
        .map_err(|e| crate::err!("{}: cannot create results file: {e}", path.display()))?;
    let mut buffered = std::io::BufWriter::with_capacity(1 << 16, file);
    let header: Vec<String> = std::iter::once("time")
        .chain(names.iter().map(String::as_str))
        .map(|n| format!("\"{}\"", n.replace('"', "\"\"")))
        .collect();
    writeln!(buffered, "{}", header.join(","))
        .map_err(|e| crate::err!("{}: cannot write results: {e}", path.display()))?;
    Ok(csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(buffered))
}

impl Recorder {
    /// A recorder of `columns` for a run of `steps` steps (the kept results are sized for them
    /// at once, so that recording never copies a column to grow it).
    pub(super) fn new(
        columns: Vec<Column>,
        names: Vec<String>,
        settings: &Settings,
        steps: u64,
    ) -> Result<Self> {
        let writer = match &settings.output {
            Some(path) => Some(csv_writer(path, &names)?),
            None => None,
        };
        let kept_strings = match settings.keep_results {
            true => (columns.iter().enumerate())
                .filter(|(_, c)| matches!(c, Column::Str(_)))
                .map(|(i, _)| (i, Vec::new()))
                .collect(),
            false => Vec::new(),
        };
        let real_slots = columns
            .iter()
            .map(|c| match c {
                Column::Real(s) => Some(*s),
                _ => None,
            })
            .collect();
        Ok(Recorder {
            real_slots,
            kept_strings,
            last_row: vec![0.0; columns.len() + 1],
            kept: settings.keep_results.then(|| {
                let rows = usize::try_from(steps).map_or(0, |s| s.saturating_add(1));
                // A very long run grows its columns as it goes instead.
                let rows = rows.min(1 << 20);
                (0..columns.len() + 1)
                    .map(|_| Vec::with_capacity(rows))
                    .collect()
            }),
            columns,
            names,
            writer,
            output: settings.output.clone(),
            field: String::with_capacity(32),
        })
    }

    fn value(&self, c: Column, reals: &[f64], ints: &[i32]) -> f64 {
        match c {
            Column::Real(s) => reals[s],
            Column::Derived(s, scale, offset) => scale * reals[s] + offset,
            Column::Integer(s) | Column::Boolean(s) => ints[s] as f64,
            Column::Str(_) => f64::NAN,
        }
    }

    /// Each column's value as the CSV writes it.
    pub(super) fn texts(&self, reals: &[f64], ints: &[i32], strings: &[String]) -> Vec<String> {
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

    pub(super) fn record(
        &mut self,
        time: f64,
        reals: &[f64],
        ints: &[i32],
        strings: &[String],
    ) -> Result<()> {
        use std::fmt::Write as _;
        self.last_row[0] = time;
        match &self.real_slots {
            // Every column a Real of the store: a gather.
            Some(slots) => {
                for (v, &s) in self.last_row[1..].iter_mut().zip(slots) {
                    *v = reals[s];
                }
            }
            None => {
                for i in 0..self.columns.len() {
                    self.last_row[i + 1] = self.value(self.columns[i], reals, ints);
                }
            }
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
            let output = &self.output;
            let io = |e: csv::Error| cannot_write(output, e);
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

    pub(super) fn finish(&mut self) -> Result<()> {
        if let Some(writer) = &mut self.writer {
            writer.flush().map_err(|e| cannot_write(&self.output, e))?;
        }
        Ok(())
    }
}

/// The error of a results file that cannot be written.
fn cannot_write(output: &Option<PathBuf>, e: impl std::fmt::Display) -> crate::error::Error {
    let file = output.as_ref().map(|p| p.display().to_string());
    crate::err!("{}: cannot write results: {e}", file.unwrap_or_default())
}
