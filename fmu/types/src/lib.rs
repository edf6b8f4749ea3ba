//! What an FMU and its importer share: the C types of the FMI 2.0 API (`fmi2`), the enums of a
//! variable's declaration (causality, variability, initial, type), SI base units, and the
//! `describe` entry point through which the packager asks a model library for its texts.
//! Used by the export layer (`fmu`), the packager (`fmu-pack`) and the master (`cosim`).
pub mod fmi2;

/// FMI 2.0 causality.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    Parameter,
    CalculatedParameter,
    Input,
    Output,
    Local,
    Independent,
}

impl Causality {
    /// The attribute value in modelDescription.xml.
    pub fn name(self) -> &'static str {
        match self {
            Causality::Parameter => "parameter",
            Causality::CalculatedParameter => "calculatedParameter",
            Causality::Input => "input",
            Causality::Output => "output",
            Causality::Local => "local",
            Causality::Independent => "independent",
        }
    }

    /// The causality an attribute value names.
    pub fn parse(text: &str) -> Option<Causality> {
        Some(match text {
            "parameter" => Causality::Parameter,
            "calculatedParameter" => Causality::CalculatedParameter,
            "input" => Causality::Input,
            "output" => Causality::Output,
            "local" => Causality::Local,
            "independent" => Causality::Independent,
            _ => return None,
        })
    }
}

/// FMI 2.0 variability.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variability {
    Constant,
    Fixed,
    Tunable,
    Discrete,
    Continuous,
}

/// FMI 2.0 `initial`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Initial {
    Exact,
    Approx,
    Calculated,
}

/// The four scalar types of FMI 2.0.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VarType {
    Real,
    Integer,
    Boolean,
    String,
}

impl VarType {
    pub fn name(self) -> &'static str {
        match self {
            VarType::Real => "Real",
            VarType::Integer => "Integer",
            VarType::Boolean => "Boolean",
            VarType::String => "String",
        }
    }
}

/// An SI unit: `value_in_SI = factor * value + offset`, the dimension as exponents of kg, m,
/// s, A, K, mol, cd and rad (FMI 2.0 `<BaseUnit>`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaseUnit {
    pub exponents: [i32; 8],
    pub factor: f64,
    pub offset: f64,
}

impl Default for BaseUnit {
    fn default() -> Self {
        BaseUnit {
            exponents: [0; 8],
            factor: 1.0,
            offset: 0.0,
        }
    }
}

/// The base units' attribute names, in the order of [`BaseUnit::exponents`].
pub const BASE_UNIT_NAMES: [&str; 8] = ["kg", "m", "s", "A", "K", "mol", "cd", "rad"];

/// The entry point every model library exports beside the fmi2 functions:
/// `fmi2rs_describe(what, resources, buffer, capacity) -> length`, which writes one of the texts
/// below (configured by the files of `resources`, a folder path or null) and returns its length,
/// or a negative number with an error message in the buffer.
pub mod describe {
    pub const SYMBOL: &[u8] = b"fmi2rs_describe\0";
    pub const MODEL_DESCRIPTION: i32 = 0;
    pub const DOCUMENTATION: i32 = 1;
    pub const MODEL_IDENTIFIER: i32 = 2;
    pub type EntryPoint =
        unsafe extern "C" fn(i32, *const std::os::raw::c_char, *mut u8, usize) -> isize;
}
