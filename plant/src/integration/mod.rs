//! Integration of the plants between communication points: [`simulation`] steps a single-joint
//! plant with diffsol's BDF or ESDIRK34; `mechanical_equations` hands diffsol the mechanical ODE
//! (right-hand side, Jacobian-vector product and the Jacobian written directly, with the
//! activations exact within a call); the Newton systems are solved by [`dense_lu`] (small, fixed
//! sizes) or [`block_lu`] (the N-muscle arrowhead pattern, in O(N)). [`arm_simulation`] steps the
//! forward-dynamic arm with ESDIRK34 over `arm_equations` (its Jacobian assembled once per point).

/// `Op` for an operator on nalgebra with as many outputs as states and no parameters:
/// `square_op!(Type, op => context, states[, statistics])`, the expressions reading `op`.
macro_rules! square_op {
    ($name:ty, $op:ident => $context:expr, $states:expr $(, $statistics:expr)?) => {
        impl Op for $name {
            type T = f64;
            type V = Vect;
            type M = Mat;
            type C = NalgebraContext;

            fn context(&self) -> &Self::C {
                let $op = self;
                $context
            }
            fn nstates(&self) -> usize {
                let $op = self;
                $states
            }
            fn nout(&self) -> usize {
                self.nstates()
            }
            fn nparams(&self) -> usize {
                0
            }
            $(
                fn statistics(&self) -> OpStatistics {
                    let $op = self;
                    $statistics
                }
            )?
        }
    };
}

/// `kept_esdirk_solver!(Equations, Lu)`: the types `Problem` and `EsdirkSolver`, and the cell
/// `Solvers` that keeps a problem and the ESDIRK34 solver borrowing it alive across calls (a
/// `self_cell`), for a simulation whose equations are `Equations` and whose Newton systems `Lu`
/// solves.
///
/// The cell is `Send`: it owns the problem and the only solver that borrows it, and no reference
/// to either leaves the cell, so moving the cell to another thread moves every user of the borrow
/// with it. The user vouches that what the equations own is `Send` (plain data, boxes, `Cell`s and
/// `RefCell`s, atomics, `Arc`s of immutable data; no `Rc`) and checks it in a test
/// (`simulation_is_send`).
macro_rules! kept_esdirk_solver {
    ($equations:ty, $lu:ty) => {
        type Problem = diffsol::OdeSolverProblem<$equations>;
        type EsdirkSolver<'a> = diffsol::Sdirk<'a, $equations, $lu, super::Mat>;
        type MaybeEsdirk<'a> = Option<EsdirkSolver<'a>>;

        self_cell::self_cell!(
            /// The problem and the ESDIRK34 solver that borrows it, kept across calls.
            struct Solvers {
                owner: Problem,
                #[not_covariant]
                dependent: MaybeEsdirk,
            }
        );

        // SAFETY: see `kept_esdirk_solver!`: only the borrow inside the cell is vouched for.
        unsafe impl Send for Solvers {}

        /// The solver kept in the cell, built for `problem` first if there is none; an error
        /// names the time the call started at.
        fn kept_solver<'b, 'a>(
            problem: &'a Problem,
            esdirk: &'b mut MaybeEsdirk<'a>,
            tableau: diffsol::Tableau<f64>,
            time: f64,
        ) -> Result<&'b mut EsdirkSolver<'a>, crate::error::PlantError> {
            match esdirk {
                Some(solver) => Ok(solver),
                None => {
                    let state = problem
                        .rk_state(&tableau)
                        .map_err(|e| solver_error(time, e))?;
                    let solver = problem
                        .sdirk_solver::<$lu, _>(state, tableau)
                        .map_err(|e| solver_error(time, e))?;
                    Ok(esdirk.insert(solver))
                }
            }
        }
    };
}

mod arm_equations;
pub mod arm_simulation;
pub mod block_lu;
pub mod dense_lu;
mod mechanical_equations;
pub mod simulation;

/// The matrix and vector types of the integrators.
type Mat = diffsol::NalgebraMat<f64>;
type Vect = diffsol::NalgebraVec<f64>;

/// The shipped forearm and its muscles in equilibrium at activation 0.2, at rest, for the tests.
#[cfg(test)]
pub(crate) fn forearm_at_rest() -> (std::sync::Arc<crate::models::arm_plant::ArmPlant>, Vec<f64>) {
    use crate::models::{arm_plant::ArmPlant, musculoskeletal::Musculoskeletal};
    let plant = std::sync::Arc::new(ArmPlant::new(Musculoskeletal::forearm()).unwrap());
    let (n, m) = (plant.n_coordinates(), plant.n_muscles());
    let q0 = plant.dynamics().default_coordinates();
    let x0 = plant
        .equilibrium_state(&q0, &vec![0.0; n], &vec![0.2; m])
        .unwrap();
    (plant, x0)
}

/// A deterministic sequence of numbers in [-0.5, 0.5) (a 64-bit LCG), for the tests.
#[cfg(test)]
pub(crate) fn test_numbers(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s = s
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}
