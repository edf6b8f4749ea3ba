//! Musculoskeletal plant physics: muscles, tendons, geometry, joints and actuators, each a small
//! component with its equations in its docs; the stiff plants are integrated with diffsol BDF.
//!
//! Equation numbers refer to section 2.1 of Fazekas, Szederkényi and Hangos, "Linear and
//! nonlinear control of musculoskeletal systems" (after Csercsik, Fazekas and Hangos 2005).
pub mod arm;
pub mod elbow;
pub mod error;
pub mod integration;
pub mod joint;
pub mod muscle;
pub mod opensim;
pub mod pneumatic;
pub mod single_joint;
pub mod smooth;

pub use error::PlantError;

// The module paths from before the role folders, which the other crates use.
pub use integration::{block_lu, dense_lu, simulation};
pub use muscle::path as geometry;
pub use muscle::unit as muscle_tendon;
pub use muscle::{activation, contractile, passive, tendon};
