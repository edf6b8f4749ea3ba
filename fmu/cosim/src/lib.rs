//! cosim: a fixed-step co-simulation master for SSP 1.0 systems of FMI 2.0 Co-Simulation FMUs.
//!
//! How a value travels: `ssp` reads an SSD connection (`A.y -> B.u`, optional
//! `ssc:LinearTransformation`); `system::resolve` turns it into a `Link` between two FMU
//! variables (value references from each modelDescription), checked for causality and type, with
//! a unit conversion or the transformation folded into one `scale * x + offset`; `master::build`
//! gives `A.y` a slot in a flat store that A's batched fmi2GetReal fills after every step, and
//! adds (slot, scale, offset) to B's input table; before B steps, its inputs are gathered from the
//! store through that table into a buffer and set with one batched fmi2SetReal.
#[macro_use]
pub mod error;
pub mod export;
mod graph;
pub mod import;
pub mod input_file;
pub mod master;
pub mod model_description;
pub mod plot;
pub mod runner;
pub mod source;
pub mod ssp;
pub mod sweep;
pub mod system;
pub mod units;
pub mod xml;
