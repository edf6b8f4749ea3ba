//! What a model provides to the export layer.

use crate::variable::{Declaration, Values};
use serde::{de::DeserializeOwned, Serialize};
use std::borrow::Cow;
use std::path::{Path, PathBuf};

/// Static facts about a model that go into modelDescription.xml and the docs.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelInfo {
    /// `modelIdentifier`: the FMU's file name and its shared library's name.
    pub model_identifier: Cow<'static, str>,
    /// One-line description.
    pub description: Cow<'static, str>,
    /// The equations and choices of the model, as plain text (rendered in `<pre>`).
    pub documentation: Cow<'static, str>,
    pub default_experiment: DefaultExperiment,
}

impl ModelInfo {
    pub fn new(
        model_identifier: impl Into<Cow<'static, str>>,
        description: impl Into<Cow<'static, str>>,
        documentation: impl Into<Cow<'static, str>>,
        default_experiment: DefaultExperiment,
    ) -> Self {
        ModelInfo {
            model_identifier: model_identifier.into(),
            description: description.into(),
            documentation: documentation.into(),
            default_experiment,
        }
    }
}

/// `DefaultExperiment` of modelDescription.xml.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DefaultExperiment {
    pub start_time: f64,
    pub stop_time: f64,
    pub step_size: f64,
    pub tolerance: Option<f64>,
}

impl DefaultExperiment {
    /// From 0 s to `stop_time` in steps of `step_size`, no tolerance.
    pub const fn until(stop_time: f64, step_size: f64) -> Self {
        DefaultExperiment {
            start_time: 0.0,
            stop_time,
            step_size,
            tolerance: None,
        }
    }

    /// The same with a tolerance for the model's integrator.
    pub const fn with_tolerance(self, tolerance: f64) -> Self {
        DefaultExperiment {
            tolerance: Some(tolerance),
            ..self
        }
    }
}

/// Why a step or an initialization failed.
#[derive(Debug, Clone, PartialEq)]
pub enum ModelError {
    /// The step could not be completed (for example the integrator did not converge), but the
    /// instance is consistent: returned as fmi2Discard (phase StepFailed); the master may roll
    /// back with fmi2SetFMUstate and retry, for example with a shorter step.
    Discard(String),
    /// The instance cannot go on: returned as fmi2Error.
    Error(String),
}

impl ModelError {
    pub fn message(&self) -> &str {
        match self {
            ModelError::Discard(m) | ModelError::Error(m) => m,
        }
    }
}

impl std::fmt::Display for ModelError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.message())
    }
}

/// What an instance knows about its environment.
#[derive(Debug, Clone, Default)]
pub struct Context {
    pub instance_name: String,
    /// The unzipped FMU's `resources/` directory, when the importer gave one.
    pub resource_directory: Option<PathBuf>,
    /// The tolerance from fmi2SetupExperiment, when defined.
    pub tolerance: Option<f64>,
    pub start_time: f64,
    pub stop_time: Option<f64>,
}

impl Context {
    pub fn resource(&self, name: &str) -> Option<PathBuf> {
        self.resource_directory
            .as_deref()
            .map(|d: &Path| d.join(name))
    }
}

/// A model exported as an FMI 2.0 Co-Simulation FMU by [`crate::export_fmu!`].
///
/// The model's struct holds the handles of its variables (immutable) and whatever internal
/// state it integrates; the values of the variables live in [`Values`], owned by the instance.
pub trait Model: Sized + Send + 'static {
    /// Internal state beyond the variables (integrator history, for example), saved by
    /// fmi2GetFMUstate and serialized by fmi2SerializeFMUstate. `()` for models whose whole state
    /// is in their variables.
    type Snapshot: Clone + Send + Serialize + DeserializeOwned;

    fn info() -> ModelInfo;

    /// Declares the variables and returns the model holding their handles.
    fn declare(declaration: &mut Declaration) -> Self;

    /// The info, declaration and model for an FMU whose `resources/` folder configures it (an
    /// imported musculoskeletal model, say); `None` when there is no folder, as when the packager
    /// describes the library. Fixed models keep the default: [`Model::info`] and
    /// [`Model::declare`]. The GUID is computed from what this returns, so the description an
    /// exporter wrote for a folder must come from the same call on the same folder.
    fn configure(resources: Option<&Path>) -> Result<(ModelInfo, Declaration, Self), String> {
        let _ = resources;
        let mut declaration = Declaration::new();
        let model = Self::declare(&mut declaration);
        Ok((Self::info(), declaration, model))
    }

    /// Computes outputs and calculated parameters from parameters, inputs and start values.
    /// Called in initialization mode before values are read, and when it ends.
    fn initialize(&mut self, values: &mut Values, context: &Context) -> Result<(), ModelError>;

    /// Advances from `time` to `time + step` with the inputs held, then writes the outputs.
    fn do_step(
        &mut self,
        values: &mut Values,
        time: f64,
        step: f64,
        context: &Context,
    ) -> Result<(), ModelError>;

    /// Recomputes outputs that feed through from inputs after an fmi2Set during stepping; an
    /// error is returned by the fmi2Get that asked for the outputs.
    fn update_outputs(&mut self, _values: &mut Values) -> Result<(), ModelError> {
        Ok(())
    }

    /// Writes the outputs declared `on_demand` for the current state. Called at most once per
    /// doStep, by the first fmi2Get after it that reads one of them (also after the state is
    /// saved and restored). `initialize` writes them itself.
    fn compute_on_demand(&mut self, _values: &mut Values) -> Result<(), ModelError> {
        Ok(())
    }

    fn snapshot(&self) -> Self::Snapshot;

    /// Restores a snapshot; `values` already hold the restored variables (parameters among
    /// them), so a model can rebuild what it derives from them. Integrators restart from it.
    fn restore(&mut self, values: &Values, snapshot: &Self::Snapshot) -> Result<(), ModelError>;
}
