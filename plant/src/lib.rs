//! Musculoskeletal plant physics, knowing nothing of FMI: the parts of a muscle-tendon unit, each
//! a small component with its equations in its docs ([`muscle`]); the plants and body models
//! built from them ([`models`]: the elbow, the N-muscle single joint, the arm model, McKibben
//! actuators, OpenSim models); and the stepping of the stiff single-joint plants with diffsol's
//! ESDIRK34 or BDF and their Newton solvers ([`integration`]).
//!
//! Equation numbers in the muscle parts, the single-joint plants and their integration refer to
//! section 2.1 of Fazekas, Szederkényi and Hangos, "Linear and nonlinear control of
//! musculoskeletal systems" (after Csercsik, Fazekas and Hangos 2005); those of the arm model to
//! Ueda et al., section II.
pub mod error;
pub mod integration;
pub mod models;
pub mod muscle;
pub mod smooth;

pub use error::PlantError;

// The module paths from before the role folders, which the other crates use.
pub use integration::{block_lu, dense_lu, simulation};
pub use models::single_joint::joint;
pub use models::{arm, elbow, multibody, opensim, pneumatic, single_joint};
pub use muscle::path as geometry;
pub use muscle::unit as muscle_tendon;
pub use muscle::{activation, contractile, passive, tendon};
