//! The one error type of the plant crate: every failure names what was wrong, the value seen and
//! what was expected, so a caller (or an FMU log) can act on it without reading the source.

use std::fmt;

/// Why a plant operation was refused or failed.
#[derive(Debug, Clone, PartialEq)]
pub enum PlantError {
    /// A model parameter is outside its admissible range.
    InvalidParameter {
        /// Dotted path of the parameter, e.g. `flexor.tendon.stiffness`.
        name: String,
        value: f64,
        expected: String,
    },
    /// An input (excitation) is outside its admissible range.
    InvalidInput {
        name: String,
        value: f64,
        expected: String,
    },
    /// A state or time value handed to the plant is not admissible.
    InvalidState {
        name: String,
        value: f64,
        expected: String,
    },
    /// A vector has the wrong number of entries.
    DimensionMismatch {
        what: String,
        expected: usize,
        found: usize,
    },
    /// The integrator failed; the simulation stays at `time`, the start of the failed interval.
    Solver { time: f64, message: String },
    /// A static (equilibrium) problem has no unique solution.
    NoEquilibrium { message: String },
    /// A model the plant cannot simulate, with what in it and why (a muscle class, a body).
    UnsupportedModel { message: String },
}

impl fmt::Display for PlantError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PlantError::InvalidParameter {
                name,
                value,
                expected,
            } => write!(f, "invalid parameter {name} = {value}: expected {expected}"),
            PlantError::InvalidInput {
                name,
                value,
                expected,
            } => write!(f, "invalid input {name} = {value}: expected {expected}"),
            PlantError::InvalidState {
                name,
                value,
                expected,
            } => write!(f, "invalid state {name} = {value}: expected {expected}"),
            PlantError::DimensionMismatch {
                what,
                expected,
                found,
            } => write!(f, "{what} has {found} entries, expected {expected}"),
            PlantError::Solver { time, message } => {
                write!(
                    f,
                    "the integrator (ESDIRK34 or BDF) failed after t = {time} s: {message}"
                )
            }
            PlantError::NoEquilibrium { message } => write!(f, "no equilibrium: {message}"),
            PlantError::UnsupportedModel { message } => f.write_str(message),
        }
    }
}

impl std::error::Error for PlantError {}

/// Checks `value` with `ok`, or returns [`PlantError::InvalidParameter`] naming it.
/// `prefix.field`, formatted only when shown: validation names every parameter it checks.
pub(crate) struct FieldName<'a> {
    pub prefix: &'a str,
    pub field: &'static str,
}

impl std::fmt::Display for FieldName<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}", self.prefix, self.field)
    }
}

pub(crate) fn check_parameter(
    name: impl std::fmt::Display,
    value: f64,
    ok: bool,
    expected: &str,
) -> Result<(), PlantError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(PlantError::InvalidParameter {
            name: name.to_string(),
            value,
            expected: expected.to_string(),
        })
    }
}
