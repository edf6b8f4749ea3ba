//! `cosim._native`: the co-simulation master called in-process from Python. The Python package
//! (`python/cosim`) wraps it: `cosim.run` turns its columns into numpy arrays, `cosim.sweep`
//! runs many points on Dask.
//!
//! A run releases the GIL. Systems are loaded once per (file, modification time, thread) and
//! kept, so the points of a sweep that one worker thread runs load their FMUs once; a thread
//! never shares its loaded FMU binaries with another, so FMUs that keep global state are safe.
use cosim::input_file::InputFile;
use cosim::master::{Algorithm, Settings};
use cosim::model_description::VarType;
use cosim::runner::{self, Loaded, Request};
use cosim::system::Override;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyList};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};
use std::thread::ThreadId;
use std::time::SystemTime;

pyo3::create_exception!(
    _native,
    CosimError,
    PyException,
    "A co-simulation that could not run or failed: the message names the file, component, variable and time."
);

type CacheKey = (PathBuf, Option<SystemTime>, ThreadId);

fn cache() -> &'static Mutex<HashMap<CacheKey, Arc<Loaded>>> {
    static CACHE: OnceLock<Mutex<HashMap<CacheKey, Arc<Loaded>>>> = OnceLock::new();
    CACHE.get_or_init(|| Mutex::new(HashMap::new()))
}

/// The loaded system, from this thread's cache when the file has not changed since.
fn loaded(path: &Path, keep: bool) -> cosim::error::Result<Arc<Loaded>> {
    if !keep {
        return Loaded::load(path).map(Arc::new);
    }
    let canonical = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
    let modified = std::fs::metadata(&canonical)
        .and_then(|m| m.modified())
        .ok();
    let key = (canonical, modified, std::thread::current().id());
    if let Some(l) = cache().lock().unwrap_or_else(|p| p.into_inner()).get(&key) {
        return Ok(l.clone());
    }
    let l = Arc::new(Loaded::load(path)?);
    let mut map = cache().lock().unwrap_or_else(|p| p.into_inner());
    // An older version of the same file on this thread is dropped with its temp dirs.
    map.retain(|(p, _, t), _| !(p == &key.0 && t == &key.2));
    map.insert(key, l.clone());
    Ok(l)
}

fn algorithm(name: &str) -> PyResult<Algorithm> {
    match name {
        "jacobi" => Ok(Algorithm::Jacobi),
        "gauss-seidel" | "gauss_seidel" => Ok(Algorithm::GaussSeidel),
        other => Err(CosimError::new_err(format!(
            "algorithm='{other}': expected 'jacobi' or 'gauss-seidel'"
        ))),
    }
}

/// One recorded column: its name, type name and, for a String column, its values (a list of
/// str); the others' values are the row of the numbers block at the column's position among
/// them (None here).
type Column = (String, &'static str, Option<Py<PyAny>>);

/// What `run` returns: the columns, the numbers block, the notes and the timings.
type RunResult = (Vec<Column>, Py<PyAny>, Vec<String>, Timings);

/// Seconds spent: (what, seconds) for each component's fmi2DoStep (timed around the call),
/// then "loop" (the step loop) and "wall" (the whole run, instantiation to the end).
type Timings = Vec<(String, f64)>;

/// Runs a system in-process; returns (columns, numbers, notes, timings): `numbers` holds the
/// non-String columns' values (f64, column after column, "time" first) as one bytearray.
/// See `cosim.run` for the arguments.
#[pyfunction]
#[pyo3(signature = (system, stop_time=None, step=None, algorithm_name="jacobi", start_time=None,
                    params=Vec::new(), record=Vec::new(), input_file=None, threads=0, keep=true))]
#[allow(clippy::too_many_arguments)]
fn run(
    py: Python<'_>,
    system: PathBuf,
    stop_time: Option<f64>,
    step: Option<f64>,
    algorithm_name: &str,
    start_time: Option<f64>,
    params: Vec<(String, String)>,
    record: Vec<String>,
    input_file: Option<PathBuf>,
    threads: usize,
    keep: bool,
) -> PyResult<RunResult> {
    let algorithm = algorithm(algorithm_name)?;
    let outcome = py.detach(move || -> cosim::error::Result<_> {
        let request = Request {
            start_time,
            stop_time,
            step,
            overrides: params
                .into_iter()
                .map(|(name, value)| Override {
                    flag: "params".into(),
                    name,
                    value,
                })
                .collect(),
            settings: Settings {
                algorithm,
                record,
                input_file: match input_file {
                    Some(p) => Some(InputFile::read_kept(&p)?),
                    None => None,
                },
                keep_results: true,
                threads,
                ..Settings::default()
            },
        };
        let system = loaded(&system, keep)?;
        let mut notes = Vec::new();
        let (_, summary) = runner::run(&system, &request, &mut |n| notes.push(n))?;
        Ok((summary, notes))
    });
    let (mut summary, notes) = outcome.map_err(|e| CosimError::new_err(e.0))?;
    let timings: Timings = (summary.components.iter())
        .map(|c| (c.name.clone(), c.do_step.as_secs_f64()))
        .chain([
            ("loop".to_string(), summary.loop_wall.as_secs_f64()),
            ("wall".to_string(), summary.wall.as_secs_f64()),
        ])
        .collect();
    let mut columns: Vec<Column> = Vec::with_capacity(summary.columns.len() + 1);
    let mut strings: HashMap<usize, Vec<String>> = summary.string_results.drain(..).collect();
    let mut numeric: Vec<Vec<f64>> = Vec::with_capacity(summary.results.len());
    let mut results = std::mem::take(&mut summary.results).into_iter();
    numeric.push(results.next().unwrap_or_default());
    columns.push(("time".into(), "Real", None));
    for (i, ((name, kind), values)) in summary
        .columns
        .iter()
        .zip(&summary.column_types)
        .zip(results)
        .enumerate()
    {
        let payload = match kind {
            VarType::String => Some(
                PyList::new(py, strings.remove(&i).unwrap_or_default())?
                    .into_any()
                    .unbind(),
            ),
            _ => {
                numeric.push(values);
                None
            }
        };
        columns.push((name.clone(), kind.name(), payload));
    }
    // Written once, straight into a bytearray that numpy then views without copying.
    let length = numeric.iter().map(|c| 8 * c.len()).sum();
    let numbers = PyByteArray::new_with(py, length, |mut bytes| {
        for column in &numeric {
            let (these, rest) = bytes.split_at_mut(8 * column.len());
            for (chunk, v) in these.chunks_exact_mut(8).zip(column) {
                chunk.copy_from_slice(&v.to_ne_bytes());
            }
            bytes = rest;
        }
        Ok(())
    })?
    .into_any()
    .unbind();
    Ok((columns, numbers, notes, timings))
}

/// Forgets the loaded systems of every thread (their temp dirs are removed).
#[pyfunction]
fn clear_cache() {
    cache().lock().unwrap_or_else(|p| p.into_inner()).clear();
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("CosimError", m.py().get_type::<CosimError>())?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(clear_cache, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
