//! The muscle force allocator of Ueda, Ding, Matsugashita, Oya and Ogasawara (muscle force
//! control with a power-assisting device on a musculoskeletal-exoskeletal integrated human
//! model, sections III and IV), over plain matrices so that it does not depend on any one arm
//! model: τ = A f + E p (eq. 1).
//!
//! - [`cost`]: Crowninshield's cost (2) with r = 2, the muscles (PCSA, f_max = ε PCSA) and the
//!   pneumatic actuators (C, p_max);
//! - [`three_step`]: Step 1 (3) nominal forces, Step 2 (4)-(5) actuator driving forces for
//!   f_d = α f0, Step 3 (6) re-estimation, per frame, through a reusable [`Allocator`];
//! - [`body`]: the allocation on a body model (TOML or OpenSim), with the solver its
//!   actuators call for;
//! - [`schedule`]: time-varying α(t) (Remark 2);
//! - [`feasibility`]: section IV, the feasible set (19), the assist torque (20), whether a
//!   requested α is feasible and the nearest feasible one;
//! - [`qp`]: the diagonal-weighted box QP behind all three steps, with its KKT multipliers
//!   (μ0 and λ0 of eq. 16 for Step 1), its KKT check and the order of its solvers;
//! - [`dual_newton`]: the specialised fast solver; [`active_set`]: the exact dual active-set
//!   method it falls back to (degenerate and boundary frames, infeasibility certificates, the
//!   nearest admissible answer); [`clarabel_qp`]: the interior-point solver after that.
//!
//! An unreachable torque is reported as [`AllocationError::Infeasible`] with the nearest
//! admissible answer (the least-squares torque residual within the bounds) and its residual;
//! no result contains NaN.

pub mod active_set;
pub mod body;
pub mod clarabel_qp;
pub mod cost;
pub mod dual_newton;
pub mod error;
pub mod feasibility;
pub mod qp;
pub mod schedule;
pub mod three_step;

pub use body::{body_muscles, BodyAllocation, BodyAllocator, SavedWarmStarts};
pub use cost::{crowninshield_cost, Actuators, Muscles};
pub use error::{AllocationError, AllocationStep};
pub use feasibility::{assist_torque, FeasibleSet, RatioFeasibility};
pub use qp::{
    BoxQp, BoxQpData, BoxQpSolution, KktResiduals, SolveMethod, SolverChoice, KKT_ACCEPTANCE,
};
pub use schedule::{ConstantRatios, ForceRatioSchedule, PiecewiseLinearRatios};
pub use three_step::{Allocator, AllocatorSettings, Frame, ThreeStepSolution};
