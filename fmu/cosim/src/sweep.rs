//! `cosim sweep`: one run of a system per point of a grid, on local threads. Each thread loads
//! the system's FMUs once (its own copies of their binaries, so FMUs with global state are
//! safe) and takes the next point until none is left. A point that fails is a row with its
//! error; the others run on. The rows are those of the Python package's `cosim.sweep`.
use crate::error::Result;
use crate::runner::{self, Loaded, Request};
use crate::system::Override;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// A point: (name, value as text) pairs, set before initialization.
pub type Point = Vec<(String, String)>;

/// The outcome of one point.
#[derive(Debug, Clone)]
pub struct Row {
    /// Recorded variables and their final values as the CSV writes them, or the error.
    pub outcome: std::result::Result<Vec<(String, String)>, String>,
    /// Seconds the run took, loading aside.
    pub wall_time: f64,
}

/// Reads a grid CSV: a header of names, one point per row.
pub fn read_grid(path: &Path) -> Result<(Vec<String>, Vec<Point>)> {
    let shown = path.display();
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| crate::err!("--grid {shown}: cannot read: {e}"))?;
    let names: Vec<String> = reader
        .headers()
        .map_err(|e| crate::err!("--grid {shown}: cannot read its header: {e}"))?
        .iter()
        .map(|h| h.trim_matches('"').to_string())
        .collect();
    if names.is_empty() {
        bail!("--grid {shown}: empty: expected a header of variable names, then one point per row");
    }
    if names.iter().any(String::is_empty) {
        bail!("--grid {shown}: the header must name a variable in every column");
    }
    let mut points = Vec::new();
    for (row, record) in reader.records().enumerate() {
        let record = record.map_err(|e| crate::err!("--grid {shown}:{}: {e}", row + 2))?;
        points.push(
            names
                .iter()
                .cloned()
                .zip(record.iter().map(str::to_string))
                .collect(),
        );
    }
    if points.is_empty() {
        bail!("--grid {shown}: no points below the header");
    }
    Ok((names, points))
}

fn run_point(loaded: &Loaded, request: &Request, point: &Point) -> Row {
    let begin = Instant::now();
    let mut request = request.clone();
    for (name, value) in point {
        request.overrides.retain(|o| &o.name != name);
        request.overrides.push(Override {
            flag: "--grid".into(),
            name: name.clone(),
            value: value.clone(),
        });
    }
    let outcome = runner::run(loaded, &request, &mut |_| {})
        .map(|(_, summary)| summary.columns.into_iter().zip(summary.last_text).collect())
        .map_err(|e| e.0);
    Row {
        outcome,
        wall_time: begin.elapsed().as_secs_f64(),
    }
}

/// Runs every point on `threads` threads (0: one per core); rows in the points' order.
pub fn sweep(path: &Path, points: &[Point], request: &Request, threads: usize) -> Vec<Row> {
    let threads = match threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    }
    .min(points.len().max(1));
    let next = AtomicUsize::new(0);
    let rows: Mutex<Vec<Option<Row>>> = Mutex::new(vec![None; points.len()]);
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| {
                let loaded = Loaded::load(path);
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(point) = points.get(i) else { break };
                    let row = match &loaded {
                        Ok(l) => run_point(l, request, point),
                        Err(e) => Row {
                            outcome: Err(e.0.clone()),
                            wall_time: f64::NAN,
                        },
                    };
                    rows.lock().unwrap_or_else(|p| p.into_inner())[i] = Some(row);
                }
            });
        }
    });
    rows.into_inner()
        .unwrap_or_else(|p| p.into_inner())
        .into_iter()
        .map(|r| {
            r.unwrap_or(Row {
                outcome: Err("internal error: the point was not run".into()),
                wall_time: f64::NAN,
            })
        })
        .collect()
}

/// Writes the rows as CSV: the grid's names, the recorded variables' final values, `status`
/// ("ok" or the error) and `wall_time` (s).
pub fn write_csv(path: &Path, names: &[String], points: &[Point], rows: &[Row]) -> Result<()> {
    let io = |e: csv::Error| crate::err!("{}: cannot write results: {e}", path.display());
    let mut recorded: Vec<String> = Vec::new();
    for row in rows {
        if let Ok(values) = &row.outcome {
            for (name, _) in values {
                if !recorded.contains(name) && !names.contains(name) {
                    recorded.push(name.clone());
                }
            }
        }
    }
    let mut w = csv::Writer::from_path(path).map_err(io)?;
    let header = names
        .iter()
        .chain(&recorded)
        .map(String::as_str)
        .chain(["status", "wall_time"]);
    w.write_record(header).map_err(io)?;
    for (point, row) in points.iter().zip(rows) {
        let mut fields: Vec<String> = point.iter().map(|(_, v)| v.clone()).collect();
        // A recorded variable that the grid also sets is the grid's column.
        for (i, name) in names.iter().enumerate() {
            if let Ok(values) = &row.outcome {
                if let Some((_, v)) = values.iter().find(|(n, _)| n == name) {
                    fields[i] = v.clone();
                }
            }
        }
        for name in &recorded {
            let value = match &row.outcome {
                Ok(values) => values
                    .iter()
                    .find(|(n, _)| n == name)
                    .map(|(_, v)| v.clone()),
                Err(_) => None,
            };
            fields.push(value.unwrap_or_default());
        }
        fields.push(match &row.outcome {
            Ok(_) => "ok".into(),
            Err(e) => e.clone(),
        });
        fields.push(ryu::Buffer::new().format(row.wall_time).to_string());
        w.write_record(&fields).map_err(io)?;
    }
    w.flush()
        .map_err(|e| crate::err!("{}: cannot write results: {e}", path.display()))
}
