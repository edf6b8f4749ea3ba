//! A musculoskeletal-exoskeletal model of the arm (Ueda et al., section II): a chain of rigid
//! segments on revolute joints, muscles and the exoskeleton's pneumatic actuators as massless
//! wires, and from them the terms of eq. (1), `τ = A f + E p`:
//!
//! - [`ArmModel::muscle_lengths`], [`ArmModel::actuator_lengths`]: wire lengths l(q);
//! - [`ArmModel::moment_arms`] = A(q) and [`ArmModel::actuator_moment_arms`] = E(q),
//!   `n_coordinates × n_wires`, with `a_ij = -∂l_j/∂q_i` (exact derivative, see [`kinematics`]);
//! - [`ArmModel::inverse_dynamics`] = τ0(q, q̇, q̈) (recursive Newton-Euler, see [`dynamics`]);
//! - [`ArmModel::pcsa`], [`ArmModel::max_muscle_forces`] (f_max = ε PCSA),
//!   [`ArmModel::actuator_cross_sections`] (C_j), [`ArmModel::max_actuator_forces`] (p_max).
//!
//! The model format is described in [`model`]; [`ArmModel::default_forearm`] is the shipped
//! right forearm (`plant/models/forearm.toml`).

pub mod dynamics;
pub mod kinematics;
pub mod lemay_crago;
pub mod model;

pub use kinematics::{Pose, WireKinematics};
pub use model::{Actuator, ArmModel, ArmModelError, Muscle, PathPoint, RevoluteJoint, Segment};

/// The exoskeleton's workspace as a grid: `per_axis` evenly spaced values of every coordinate
/// over the inner 90 % of its range (the assisted range stops short of the anatomical limits).
pub fn workspace_grid(model: &ArmModel, per_axis: usize) -> Vec<Vec<f64>> {
    let ranges = model.coordinate_ranges();
    let mut grid = vec![Vec::new()];
    for [lo, hi] in ranges {
        let margin = 0.05 * (hi - lo);
        let values: Vec<f64> = (0..per_axis)
            .map(|i| {
                lo + margin + (hi - lo - 2.0 * margin) * i as f64 / (per_axis - 1).max(1) as f64
            })
            .collect();
        grid = grid
            .into_iter()
            .flat_map(|q| {
                values.iter().map(move |v| {
                    let mut q = q.clone();
                    q.push(*v);
                    q
                })
            })
            .collect();
    }
    grid
}
