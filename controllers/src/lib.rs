//! Elbow controllers (Fazekas, Szederkényi and Hangos, "Linear and nonlinear control of
//! musculoskeletal systems", sections 2.2 and 2.3), for the plant of [`plant::elbow`]:
//!
//! - [`servo`]: the pole-placement servo, linearised at the current reference angle, with the
//!   integral-augmented model (11) and state feedback (12);
//! - [`output_tracking`]: asymptotic output tracking by input-output linearisation with
//!   relative degree 3 and the feedback law (16), with exact Lie derivatives;
//! - [`switching`]: the SISO split into an active-flexor and an active-extensor part, and how
//!   the excitations stay in [0, 1];
//! - [`reference`]: the piecewise constant and piecewise linear references of Figs. 2 and 4;
//! - [`pole_placement`], [`operating_point`]: the linear design tools they use;
//! - [`allocation`]: the three-step muscle force allocation of the exoskeleton paper;
//! - [`muscle_control`]: muscle-level tracking control of the forward-dynamic arm (computed
//!   muscle control with the exoskeleton's share from the three steps).
pub mod allocation;
pub mod error;
pub mod muscle_control;
pub mod operating_point;
pub mod output_tracking;
pub mod pole_placement;
pub mod reference;
pub mod servo;
pub mod switching;

pub use error::ControllerError;
