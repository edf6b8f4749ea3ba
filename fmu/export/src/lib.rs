//! The FMI 2.0 Co-Simulation export layer.
//!
//! A model implements [`Model`]: it declares its variables once in [`Model::declare`] and
//! steps in [`Model::do_step`]; [`export_fmu!`] turns it into a cdylib with all 34 fmi2
//! functions and the `describe` entry point through which the packager (`fmu-pack`) gets its
//! modelDescription.xml and documentation.
pub use fmu_types::fmi2 as ffi;
pub mod fmi2;
pub mod harness;
pub mod instance;
pub mod model;
pub mod units;

pub use fmi2::{description, export, uri};
pub mod variable;

pub use model::{Context, DefaultExperiment, Model, ModelError, ModelInfo};
pub use variable::{Boolean, Declaration, Handle, Integer, Real, Str, Values, VariableId};
#[cfg(test)]
mod tests;
