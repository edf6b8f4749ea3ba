//! Helpers shared by the integration tests.
pub mod opensim_points;
