//! What went wrong reading an OpenSim model or asking it about a posture.

use std::fmt;

/// What went wrong reading a model.
#[derive(Debug, Clone, PartialEq)]
pub enum OsimError {
    /// The file could not be read.
    Io { file: String, message: String },
    /// The XML is malformed.
    Xml {
        file: String,
        line: usize,
        message: String,
    },
    /// An element is missing, malformed or refers to something absent.
    Invalid {
        file: String,
        element: String,
        name: String,
        line: usize,
        message: String,
    },
    /// A posture of the wrong size.
    Posture { expected: usize, got: usize },
}

impl fmt::Display for OsimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OsimError::Io { file, message } => write!(f, "{file}: cannot read: {message}"),
            OsimError::Xml {
                file,
                line,
                message,
            } => write!(f, "{file}:{line}: malformed XML: {message}"),
            OsimError::Invalid {
                file,
                element,
                name,
                line,
                message,
            } => write!(f, "{file}:{line}: <{element} name=\"{name}\">: {message}"),
            OsimError::Posture { expected, got } => write!(
                f,
                "posture has {got} values; the model has {expected} independent coordinates"
            ),
        }
    }
}

impl std::error::Error for OsimError {}
