//! Loading FMI 2.0 Co-Simulation FMUs: unzip (`archive`), parse the model description and open
//! the binary (`fmu`), and call an instance through a thin, status-checked wrapper
//! (`instance`, with the callbacks of `logger`).
mod archive;
mod fmu;
mod instance;
mod logger;

pub use archive::{unzip, TempDir};
pub use fmu::Fmu;
pub use instance::{CallError, FmuInstance};
pub use logger::{LogMessage, LogSink};
