//! Integration of the single-joint plants between communication points: [`simulation`] steps a
//! plant with diffsol's BDF or ESDIRK34; `mechanical_equations` hands diffsol the mechanical ODE
//! (right-hand side, Jacobian-vector product and the Jacobian written directly, with the
//! activations exact within a call); the Newton systems are solved by [`dense_lu`] (small, fixed
//! sizes) or [`block_lu`] (the N-muscle arrowhead pattern, in O(N)).
pub mod block_lu;
pub mod dense_lu;
mod mechanical_equations;
pub mod simulation;

/// The matrix and vector types of the integrators.
type Mat = diffsol::NalgebraMat<f64>;
type Vect = diffsol::NalgebraVec<f64>;

/// A deterministic sequence of numbers in [-0.5, 0.5) (a 64-bit LCG), for the solvers' tests.
#[cfg(test)]
fn test_numbers(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s = s
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}
