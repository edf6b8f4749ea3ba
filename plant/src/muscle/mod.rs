//! The parts of one muscle-tendon unit, each with its equations from section 2.1 of the elbow
//! paper: activation dynamics (4) in [`activation`], the Hill contractile element (3), (5), (6)
//! in [`contractile`], the passive element in [`passive`], the second-order tendon (7)-(8) in
//! [`tendon`], the path over the joint in [`path`], and the unit that puts them in series
//! ([`mod@unit`]), whose force and partial derivatives the plants integrate. [`thelen`] is
//! OpenSim 4.6's `Thelen2003Muscle`, reproduced formula for formula for the OpenSim plants;
//! [`millard`] is its `Millard2012EquilibriumMuscle` (elastic tendon) likewise.
pub mod activation;
pub mod contractile;
pub mod millard;
mod opensim_muscle;
pub use opensim_muscle::{ActivationRate, FirstOrderActivation};
pub mod passive;
pub mod path;
pub mod tendon;
pub mod thelen;
pub mod unit;
