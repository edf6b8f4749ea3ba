//! The FMI 2.0 Co-Simulation export layer and FMU packaging.
//!
//! A model implements [`Model`]: it declares its variables once in [`Model::declare`] and
//! steps in [`Model::do_step`]; [`export_fmu!`] turns it into a cdylib with all 34 fmi2
//! functions, and [`package`] zips the built library with its generated modelDescription.xml
//! and documentation into an `.fmu`.
pub mod description;
pub mod export;
pub mod ffi;
pub mod instance;
pub mod model;
pub mod package;
pub mod units;
pub mod uri;
pub mod variable;

pub use model::{Context, DefaultExperiment, Model, ModelError, ModelInfo};
pub use variable::{Boolean, Declaration, Handle, Integer, Real, Str, Values};
#[cfg(test)]
mod tests;
