//! One run of a system as a user asks for it (times, step and recorded variables optional), shared
//! by `cosim run`, `cosim sweep` and the Python package: the experiment's defaults, the input
//! file, and FMUs loaded once for many runs.
use crate::error::Result;
use crate::import::Fmu;
use crate::master::{self, Algorithm, RunOptions, Settings, Summary};
use crate::ssp::{self, SystemStructure};
use crate::system::{self, Override, System};
use std::path::Path;
use std::sync::Arc;

/// What to run: the experiment's times, which a user may leave unset, the values to set
/// before initialization, and how to run.
#[derive(Debug, Clone, Default)]
pub struct Request {
    pub start_time: Option<f64>,
    pub stop_time: Option<f64>,
    pub step: Option<f64>,
    pub overrides: Vec<Override>,
    pub settings: Settings,
}

/// A system read and its FMUs loaded, ready for any number of runs.
pub struct Loaded {
    pub structure: SystemStructure,
    pub fmus: Vec<Arc<Fmu>>,
}

impl Loaded {
    pub fn load(path: &Path) -> Result<Loaded> {
        let structure = ssp::load(path)?;
        let fmus = system::load_fmus(&structure)?;
        Ok(Loaded { structure, fmus })
    }

    pub fn resolve(&self, overrides: &[Override]) -> Result<System> {
        system::resolve_with(&self.structure, overrides, &self.fmus)
    }
}

/// fmpy's default output interval for a run of `duration` seconds (`fmpy.util.auto_interval`).
pub fn auto_interval(duration: f64) -> f64 {
    10f64.powf(duration.log10().round() - 3.0)
}

/// Start, stop and step: the request's, else the SSD's, else the FMUs' DefaultExperiment (a
/// single FMU's start time too), else start 0 and fmpy's default step. `note` hears which
/// defaults were guessed.
pub fn experiment(
    system: &System,
    request: &Request,
    note: &mut dyn FnMut(String),
) -> Result<(f64, f64, f64)> {
    let models = || system.components.iter().map(|c| c.model());
    let single_fmu_start = system
        .single_fmu
        .then(|| models().find_map(|m| m.default_start_time))
        .flatten();
    let start = request
        .start_time
        .or(system.start_time)
        .or(single_fmu_start)
        .unwrap_or(0.0);
    let stop = match request.stop_time.or(system.stop_time) {
        Some(t) => t,
        None => match models()
            .filter_map(|m| m.default_stop_time)
            .reduce(f64::min)
        {
            Some(t) => t,
            None if system.single_fmu => bail!(
                "{}: no stop time: give one (the FMU has no DefaultExperiment stopTime)",
                system.file.display()
            ),
            None => bail!(
                "{}: no stop time: give one or add <ssd:DefaultExperiment stopTime=...>",
                system.file.display()
            ),
        },
    };
    let step = match request.step {
        Some(h) => h,
        None => match models()
            .filter_map(|m| m.default_step_size)
            .reduce(f64::min)
        {
            Some(h) => h,
            None => {
                let h = auto_interval(stop - start);
                note(format!(
                    "no step given and no FMU DefaultExperiment stepSize: stepping {h} s (fmpy's default for {} s)",
                    stop - start
                ));
                h
            }
        },
    };
    Ok((start, stop, step))
}

/// Resolves the request's overrides on `loaded` and runs it; `note` hears warnings and notes.
pub fn run(
    loaded: &Loaded,
    request: &Request,
    note: &mut dyn FnMut(String),
) -> Result<(System, Summary)> {
    let system = loaded.resolve(&request.overrides)?;
    for w in &system.warnings {
        note(format!("warning: {w}"));
    }
    if request.settings.algorithm == Algorithm::GaussSeidel {
        for w in &system.gauss_seidel_cycles {
            note(format!("note: {w}"));
        }
    }
    let (start_time, stop_time, step_size) = experiment(&system, request, note)?;
    let options = RunOptions {
        start_time,
        stop_time,
        step_size,
        settings: request.settings.clone(),
    };
    let summary = master::run(&system, &options)?;
    Ok((system, summary))
}
