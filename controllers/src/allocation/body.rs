//! The allocation on a body model ([`plant::models::musculoskeletal::Musculoskeletal`]): the
//! muscles' bounds and weights from the model, and the solver its actuators call for: static
//! optimization (Step 1 alone) when the model has no exoskeleton actuators, the three steps
//! otherwise. An unreachable step is not an error: its nearest admissible answer is used (the
//! next steps go on from it) and the largest residual is reported.

use nalgebra::{DMatrix, DVector};
use plant::models::musculoskeletal::Musculoskeletal;

use super::{
    Actuators, AllocationError, AllocationStep, Allocator, AllocatorSettings, BoxQp, BoxQpData,
    Frame, Muscles,
};

/// The muscles of an allocation on `model`: the paper's bounds 0..ε PCSA for the project's
/// models, OpenSim's static-optimization bounds `min_force_ratio` F0..F0 for OpenSim models
/// (either way the lower bound is `min_force_ratio` of the upper one).
pub fn body_muscles(
    model: &Musculoskeletal,
    min_force_ratio: f64,
) -> Result<Muscles, AllocationError> {
    let names = model.muscle_names();
    match model.arm() {
        Some(arm) => {
            let max = arm.max_muscle_forces();
            let min = &max * min_force_ratio;
            Muscles::with_bounds(names, arm.pcsa(), min, max)
        }
        None => {
            Muscles::from_max_isometric_force(names, model.max_muscle_forces(), min_force_ratio)
        }
    }
}

/// One frame's answer: nominal f0, desired f_d = α ∘ f0, actuator driving forces p_d and the
/// controlled forces f (f = f0 without actuators), with the largest torque residual [N m] of an
/// unreachable step (0 when every step was feasible).
#[derive(Debug, Clone, PartialEq)]
pub struct BodyAllocation {
    pub nominal: DVector<f64>,
    pub desired: DVector<f64>,
    pub actuation: DVector<f64>,
    pub controlled: DVector<f64>,
    pub residual: f64,
}

/// A [`BodyAllocator`]'s warm starts as plain vectors (serializable): one per program.
pub type SavedWarmStarts = Vec<Option<Vec<f64>>>;

enum Solver {
    StaticOptimization(Box<BoxQp>),
    ThreeStep(Box<Allocator>),
}

/// The allocation of one model's frames, reused frame to frame (its warm starts carry over).
pub struct BodyAllocator {
    solver: Solver,
}

impl BodyAllocator {
    /// Builds the solver for `model`'s muscles and actuators with the given lower force ratio.
    pub fn new(model: &Musculoskeletal, min_force_ratio: f64) -> Result<Self, AllocationError> {
        let muscles = body_muscles(model, min_force_ratio)?;
        let settings = AllocatorSettings::default();
        let l = model.n_coordinates();
        let arm = model.arm().filter(|a| a.n_actuators() > 0);
        let solver = match arm {
            None => {
                let data = BoxQpData {
                    weights: muscles.cost_weights(),
                    lower: muscles.min_force().clone(),
                    upper: muscles.max_force().clone(),
                };
                Solver::StaticOptimization(Box::new(BoxQp::new(
                    AllocationStep::NominalForces,
                    data,
                    l,
                    settings.solver,
                    settings.dual_newton,
                )))
            }
            Some(arm) => {
                let actuators = Actuators::new(
                    model.actuator_names(),
                    arm.actuator_cross_sections(),
                    arm.max_actuator_forces(),
                )?;
                Solver::ThreeStep(Box::new(Allocator::new(muscles, actuators, l, settings)?))
            }
        };
        Ok(Self { solver })
    }

    /// True when the model has actuators and all three steps run.
    pub fn has_actuators(&self) -> bool {
        matches!(self.solver, Solver::ThreeStep(_))
    }

    /// One frame: muscle moment arms `a`, actuator moment arms `e`, joint torque `tau` and the
    /// force ratios α. Errors only for what no answer exists for (mismatched sizes, a solver
    /// that breaks down); an unreachable torque gives its nearest admissible answer.
    pub fn solve(
        &mut self,
        a: &DMatrix<f64>,
        e: &DMatrix<f64>,
        tau: &DVector<f64>,
        ratios: &DVector<f64>,
    ) -> Result<BodyAllocation, AllocationError> {
        self.solve_with_assist(a, e, tau, ratios, None)
    }

    /// [`Self::solve`] with Step 3 against the actuator forces `delivered` [N] (what the
    /// actuators really pull, lagging behind p_d) where given, instead of p_d.
    pub fn solve_with_assist(
        &mut self,
        a: &DMatrix<f64>,
        e: &DMatrix<f64>,
        tau: &DVector<f64>,
        ratios: &DVector<f64>,
        delivered: Option<&DVector<f64>>,
    ) -> Result<BodyAllocation, AllocationError> {
        let mut residual = 0.0f64;
        let mut settle = |r: Result<DVector<f64>, AllocationError>| match r {
            Ok(x) => Ok(x),
            Err(AllocationError::Infeasible {
                residual: res,
                least_violating,
                ..
            }) => {
                residual = residual.max(res);
                Ok(least_violating.x)
            }
            Err(other) => Err(other),
        };
        let (nominal, desired, actuation, controlled) = match &mut self.solver {
            Solver::StaticOptimization(qp) => {
                let f0 = settle(qp.solve(a, tau).map(|s| s.x))?;
                let fd = f0.component_mul(ratios);
                (f0.clone(), fd, DVector::zeros(0), f0)
            }
            Solver::ThreeStep(allocator) => {
                let frame = Frame {
                    muscle_moment_arms: a,
                    actuator_moment_arms: e,
                    torque: tau,
                };
                let f0 = settle(allocator.nominal_forces(a, tau).map(|s| s.x))?;
                let fd = allocator.desired_forces(&f0, ratios)?;
                let p = settle(allocator.actuator_forces(&frame, &fd).map(|s| s.x))?;
                let assist = delivered.unwrap_or(&p);
                let f = settle(allocator.controlled_forces(&frame, assist).map(|s| s.x))?;
                (f0, fd, p, f)
            }
        };
        Ok(BodyAllocation {
            nominal,
            desired,
            actuation,
            controlled,
            residual,
        })
    }

    /// Replaces the muscles' force bounds for the frames that follow (Step 1, and Step 3 with
    /// actuators), as [`BoxQp::set_bounds`] checks them.
    pub fn set_muscle_bounds(
        &mut self,
        lower: &DVector<f64>,
        upper: &DVector<f64>,
    ) -> Result<(), AllocationError> {
        match &mut self.solver {
            Solver::StaticOptimization(qp) => qp.set_bounds(lower, upper),
            Solver::ThreeStep(allocator) => allocator.set_muscle_bounds(lower, upper),
        }
    }

    /// The warm starts of the solver's programs (one for static optimization, three for the
    /// steps) as plain vectors, to save in an FMU state: the only state that carries from frame
    /// to frame.
    pub fn warm_starts(&self) -> SavedWarmStarts {
        let saved = |w: Option<&DVector<f64>>| w.map(|v| v.as_slice().to_vec());
        match &self.solver {
            Solver::StaticOptimization(qp) => vec![saved(qp.warm_start())],
            Solver::ThreeStep(a) => a.warm_starts().iter().map(|w| saved(w.as_ref())).collect(),
        }
    }

    /// Forgets every warm start (the next frame starts cold, as a new allocator's first).
    pub fn reset_warm_starts(&mut self) {
        match &mut self.solver {
            Solver::StaticOptimization(qp) => qp.reset_warm_start(),
            Solver::ThreeStep(a) => a.reset_warm_starts(),
        }
    }

    /// Sets warm starts saved by [`BodyAllocator::warm_starts`]; a different count is an error.
    pub fn set_warm_starts(&mut self, saved: &SavedWarmStarts) -> Result<(), AllocationError> {
        let saved = saved
            .iter()
            .map(|w| w.as_ref().map(|v| DVector::from_column_slice(v)));
        match (&mut self.solver, saved.len()) {
            (Solver::StaticOptimization(qp), 1) => {
                qp.set_warm_start(saved.into_iter().next().flatten())
            }
            (Solver::ThreeStep(a), 3) => {
                let mut it = saved;
                let mut next = || it.next().flatten();
                a.set_warm_starts([next(), next(), next()])
            }
            (solver, found) => Err(AllocationError::DimensionMismatch {
                what: "saved warm starts (one per program of the solver)".into(),
                expected: match solver {
                    Solver::StaticOptimization(_) => 1,
                    Solver::ThreeStep(_) => 3,
                },
                found,
            }),
        }
    }
}
