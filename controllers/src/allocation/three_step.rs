//! The muscle force control algorithm of section III.B, Steps 1 to 3, for one frame of a
//! motion (joint torque τ0, moment arms A (l x m) of the muscles and E (l x n) of the
//! actuators, eq. (1): τ = A f + E p):
//!
//! - Step 1, eq. (3): f0 = argmin Σ (f_j/PCSA_j)² subject to A f = τ0, 0 ≤ f ≤ f_max (p = 0);
//! - Step 2, eq. (4): f_d = α ∘ f0, and eq. (5): p_d = argmin Σ (p_j/C_j)² subject to
//!   A f_d + E p = τ0, 0 ≤ p ≤ p_max (f = f_d fixed, so the muscle term of (2) is constant);
//! - Step 3, eq. (6): f̂ = argmin Σ (f_j/PCSA_j)² subject to A f + E p_d = τ0, 0 ≤ f ≤ f_max
//!   (p = p_d fixed).
//!
//! Step 4 (driving the hardware) is outside this crate. Remark 2's time-varying α(t) is
//! [`Allocator::allocate_at`] with a [`super::schedule::ForceRatioSchedule`].
//!
//! An [`Allocator`] holds the three programs and their warm starts, so a frame costs only the
//! solves; [`Allocator::warm_starts`] and [`Allocator::set_warm_starts`] save and restore the
//! warm starts, the only state that carries from one frame to the next.

use nalgebra::{DMatrix, DVector};

use super::cost::{crowninshield_cost, Actuators, Muscles};
use super::dual_newton::DualNewtonSettings;
use super::error::{check_finite_entries, check_len, AllocationError, AllocationStep};
use super::qp::{BoxQp, BoxQpData, BoxQpSolution, SolverChoice};
use super::schedule::ForceRatioSchedule;

/// One frame of the motion: the data of eq. (1) at the current posture.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    /// A (l x m, m): a_ij is the moment arm of muscle j about coordinate i.
    pub muscle_moment_arms: &'a DMatrix<f64>,
    /// E (l x n, m): moment arms of the actuators.
    pub actuator_moment_arms: &'a DMatrix<f64>,
    /// τ0 (l, N m): the joint torques of the motion, from inverse dynamics.
    pub torque: &'a DVector<f64>,
}

/// Solver settings of an [`Allocator`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AllocatorSettings {
    /// Dual Newton with the active-set and clarabel fallbacks, the active-set method, or
    /// clarabel only.
    pub solver: SolverChoice,
    /// Limits of the dual Newton method.
    pub dual_newton: DualNewtonSettings,
}

impl Default for AllocatorSettings {
    fn default() -> Self {
        Self {
            solver: SolverChoice::DualNewtonWithFallback,
            dual_newton: DualNewtonSettings::default(),
        }
    }
}

/// The result of Steps 1-3 for one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ThreeStepSolution {
    /// Step 1: f0 (N) with its KKT multipliers μ0 (`equality_multipliers`), λ0
    /// (`lower_bound_multipliers`) and the upper-bound multipliers (section IV.A).
    pub nominal: BoxQpSolution,
    /// α (eq. 4): the requested force ratios.
    pub force_ratios: DVector<f64>,
    /// f_d = α ∘ f0 (N), eq. (4).
    pub desired_forces: DVector<f64>,
    /// Step 2: p_d (N), the actuator driving forces, with multipliers.
    pub actuation: BoxQpSolution,
    /// Step 3: f̂ (N), the muscle forces re-estimated with p = p_d, with multipliers.
    pub controlled: BoxQpSolution,
}

impl ThreeStepSolution {
    /// f0 (N).
    pub fn nominal_forces(&self) -> &DVector<f64> {
        &self.nominal.x
    }

    /// p_d (N).
    pub fn actuator_forces(&self) -> &DVector<f64> {
        &self.actuation.x
    }

    /// f̂ (N).
    pub fn controlled_forces(&self) -> &DVector<f64> {
        &self.controlled.x
    }

    /// f̂_j / f0_j, the ratio Step 3 achieved for muscle j; `None` when f0_j is below
    /// `min_nominal` N (the ratio is then meaningless).
    pub fn achieved_ratio(&self, muscle: usize, min_nominal: f64) -> Option<f64> {
        let f0 = self.nominal.x[muscle];
        (f0 > min_nominal).then(|| self.controlled.x[muscle] / f0)
    }
}

/// The three-step allocator for fixed muscles, actuators and number of coordinates.
#[derive(Debug)]
pub struct Allocator {
    muscles: Muscles,
    actuators: Actuators,
    coordinates: usize,
    nominal: BoxQp,
    actuation: BoxQp,
    controlled: BoxQp,
}

impl Allocator {
    /// An allocator for `coordinates` joint coordinates (l).
    pub fn new(
        muscles: Muscles,
        actuators: Actuators,
        coordinates: usize,
        settings: AllocatorSettings,
    ) -> Result<Self, AllocationError> {
        if coordinates == 0 {
            return Err(AllocationError::DimensionMismatch {
                what: "number of joint coordinates".into(),
                expected: 1,
                found: 0,
            });
        }
        let muscle_data = BoxQpData {
            weights: muscles.cost_weights(),
            lower: muscles.min_force().clone(),
            upper: muscles.max_force().clone(),
        };
        let actuator_data = BoxQpData {
            weights: actuators.cost_weights(),
            lower: DVector::zeros(actuators.len()),
            upper: actuators.max_force().clone(),
        };
        let qp = |step, data| {
            BoxQp::new(
                step,
                data,
                coordinates,
                settings.solver,
                settings.dual_newton,
            )
        };
        Ok(Self {
            nominal: qp(AllocationStep::NominalForces, muscle_data.clone()),
            actuation: qp(AllocationStep::ActuatorForces, actuator_data),
            controlled: qp(AllocationStep::ControlledForces, muscle_data),
            muscles,
            actuators,
            coordinates,
        })
    }

    /// The muscles.
    pub fn muscles(&self) -> &Muscles {
        &self.muscles
    }

    /// The actuators.
    pub fn actuators(&self) -> &Actuators {
        &self.actuators
    }

    /// l, the number of joint coordinates.
    pub fn coordinates(&self) -> usize {
        self.coordinates
    }

    /// The weights and bounds of the muscle programs (Steps 1 and 3).
    pub fn muscle_program(&self) -> &BoxQpData {
        self.nominal.data()
    }

    /// The weights and bounds of the actuator program (Step 2).
    pub fn actuator_program(&self) -> &BoxQpData {
        self.actuation.data()
    }

    /// Replaces the muscles' bounds of Steps 1 and 3 for the frames that follow (the forces
    /// the muscles can reach in this frame); see [`BoxQp::set_bounds`].
    pub fn set_muscle_bounds(
        &mut self,
        lower: &DVector<f64>,
        upper: &DVector<f64>,
    ) -> Result<(), AllocationError> {
        self.nominal.set_bounds(lower, upper)?;
        self.controlled.set_bounds(lower, upper)
    }

    /// Forgets every warm start (after a jump in the motion).
    pub fn reset_warm_starts(&mut self) {
        self.nominal.reset_warm_start();
        self.actuation.reset_warm_start();
        self.controlled.reset_warm_start();
    }

    /// The warm starts of Steps 1, 2 and 3 ([`BoxQp::warm_start`]).
    pub fn warm_starts(&self) -> [Option<DVector<f64>>; 3] {
        [
            self.nominal.warm_start().cloned(),
            self.actuation.warm_start().cloned(),
            self.controlled.warm_start().cloned(),
        ]
    }

    /// Restores warm starts saved by [`Self::warm_starts`].
    pub fn set_warm_starts(
        &mut self,
        warm_starts: [Option<DVector<f64>>; 3],
    ) -> Result<(), AllocationError> {
        let [nominal, actuation, controlled] = warm_starts;
        self.nominal.set_warm_start(nominal)?;
        self.actuation.set_warm_start(actuation)?;
        self.controlled.set_warm_start(controlled)
    }

    /// Checks A (l x m) and its entries.
    pub fn check_muscle_moment_arms(&self, a: &DMatrix<f64>) -> Result<(), AllocationError> {
        check_len(
            "moment-arm matrix A: rows (joint coordinates)",
            self.coordinates,
            a.nrows(),
        )?;
        check_len(
            "moment-arm matrix A: columns (muscles)",
            self.muscles.len(),
            a.ncols(),
        )?;
        check_finite_entries(a.as_slice(), |k| {
            let (i, j) = (k % a.nrows(), k / a.nrows());
            format!(
                "moment arm A[coordinate {i}, muscle {}]",
                self.muscles.names()[j]
            )
        })
    }

    /// Checks E (l x n) and its entries.
    pub fn check_actuator_moment_arms(&self, e: &DMatrix<f64>) -> Result<(), AllocationError> {
        check_len(
            "moment-arm matrix E: rows (joint coordinates)",
            self.coordinates,
            e.nrows(),
        )?;
        check_len(
            "moment-arm matrix E: columns (actuators)",
            self.actuators.len(),
            e.ncols(),
        )?;
        check_finite_entries(e.as_slice(), |k| {
            let (i, j) = (k % e.nrows(), k / e.nrows());
            format!(
                "moment arm E[coordinate {i}, actuator {}]",
                self.actuators.names()[j]
            )
        })
    }

    fn check_torque(&self, tau: &DVector<f64>) -> Result<(), AllocationError> {
        check_len(
            "joint torque tau0 (one per coordinate)",
            self.coordinates,
            tau.len(),
        )?;
        check_finite_entries(tau.as_slice(), |i| format!("joint torque tau0[{i}] (N m)"))
    }

    fn check_frame(&self, frame: &Frame<'_>) -> Result<(), AllocationError> {
        self.check_muscle_moment_arms(frame.muscle_moment_arms)?;
        self.check_actuator_moment_arms(frame.actuator_moment_arms)?;
        self.check_torque(frame.torque)
    }

    /// Step 1, eq. (3): the nominal forces f0 for A f = τ0 with p = 0, and μ0, λ0.
    pub fn nominal_forces(
        &mut self,
        a: &DMatrix<f64>,
        tau0: &DVector<f64>,
    ) -> Result<BoxQpSolution, AllocationError> {
        self.check_muscle_moment_arms(a)?;
        self.check_torque(tau0)?;
        self.nominal.solve(a, tau0)
    }

    /// Eq. (4): f_d = α ∘ f0, with every α_j ≥ 0 and finite.
    pub fn desired_forces(
        &self,
        nominal_forces: &DVector<f64>,
        force_ratios: &DVector<f64>,
    ) -> Result<DVector<f64>, AllocationError> {
        check_len(
            "force ratios alpha (one per muscle)",
            self.muscles.len(),
            force_ratios.len(),
        )?;
        check_len(
            "nominal forces f0 (one per muscle)",
            self.muscles.len(),
            nominal_forces.len(),
        )?;
        for (j, &alpha) in force_ratios.iter().enumerate() {
            if !(alpha.is_finite() && alpha >= 0.0) {
                return Err(AllocationError::InvalidValue {
                    what: format!("force ratio alpha of muscle {}", self.muscles.names()[j]),
                    value: alpha,
                    expected: "a finite ratio >= 0 (eq. 4)".into(),
                });
            }
        }
        Ok(nominal_forces.component_mul(force_ratios))
    }

    /// Step 2, eq. (5): the actuator driving forces p_d for f = f_d:
    /// E p = τ0 − A f_d, 0 ≤ p ≤ p_max.
    pub fn actuator_forces(
        &mut self,
        frame: &Frame<'_>,
        desired_forces: &DVector<f64>,
    ) -> Result<BoxQpSolution, AllocationError> {
        self.check_frame(frame)?;
        check_len(
            "desired forces f_d (one per muscle)",
            self.muscles.len(),
            desired_forces.len(),
        )?;
        check_finite_entries(desired_forces.as_slice(), |j| {
            format!("desired force of muscle {}", self.muscles.names()[j])
        })?;
        let mut rhs = frame.torque.clone();
        rhs.gemv(-1.0, frame.muscle_moment_arms, desired_forces, 1.0);
        self.actuation.solve(frame.actuator_moment_arms, &rhs)
    }

    /// Step 3, eq. (6): the muscle forces re-estimated with p = p_d: A f = τ0 − E p_d,
    /// 0 ≤ f ≤ f_max.
    pub fn controlled_forces(
        &mut self,
        frame: &Frame<'_>,
        actuator_forces: &DVector<f64>,
    ) -> Result<BoxQpSolution, AllocationError> {
        self.check_frame(frame)?;
        check_len(
            "actuator driving forces p_d (one per actuator)",
            self.actuators.len(),
            actuator_forces.len(),
        )?;
        check_finite_entries(actuator_forces.as_slice(), |j| {
            format!("driving force of actuator {}", self.actuators.names()[j])
        })?;
        let mut rhs = frame.torque.clone();
        rhs.gemv(-1.0, frame.actuator_moment_arms, actuator_forces, 1.0);
        self.controlled.solve(frame.muscle_moment_arms, &rhs)
    }

    /// Steps 1-3 for one frame with the force ratios α of eq. (4).
    pub fn allocate(
        &mut self,
        frame: &Frame<'_>,
        force_ratios: &DVector<f64>,
    ) -> Result<ThreeStepSolution, AllocationError> {
        self.check_frame(frame)?;
        let nominal = self.nominal.solve(frame.muscle_moment_arms, frame.torque)?;
        let desired_forces = self.desired_forces(&nominal.x, force_ratios)?;
        let mut rhs = frame.torque.clone();
        rhs.gemv(-1.0, frame.muscle_moment_arms, &desired_forces, 1.0);
        let actuation = self.actuation.solve(frame.actuator_moment_arms, &rhs)?;
        rhs.copy_from(frame.torque);
        rhs.gemv(-1.0, frame.actuator_moment_arms, &actuation.x, 1.0);
        let controlled = self.controlled.solve(frame.muscle_moment_arms, &rhs)?;
        Ok(ThreeStepSolution {
            nominal,
            force_ratios: force_ratios.clone(),
            desired_forces,
            actuation,
            controlled,
        })
    }

    /// Steps 1-3 at time t with the time-varying ratios α(t) of Remark 2.
    pub fn allocate_at(
        &mut self,
        time: f64,
        frame: &Frame<'_>,
        schedule: &dyn ForceRatioSchedule,
    ) -> Result<ThreeStepSolution, AllocationError> {
        let ratios = schedule.ratios_at(time)?;
        self.allocate(frame, &ratios)
    }

    /// Crowninshield's cost (2) of muscle forces f and driving forces p.
    pub fn cost(
        &self,
        forces: &DVector<f64>,
        driving_forces: &DVector<f64>,
    ) -> Result<f64, AllocationError> {
        crowninshield_cost(&self.muscles, forces, &self.actuators, driving_forces)
    }

    /// The three programs, for checking the fast path against clarabel: Step 1, 2, 3.
    pub fn programs_mut(&mut self) -> [&mut BoxQp; 3] {
        [&mut self.nominal, &mut self.actuation, &mut self.controlled]
    }
}
