//! Co-simulation stepping of a [`SingleJointPlant`] with diffsol's implicit methods.
//!
//! `advance_to(t_end, u)` integrates from the current time to `t_end` with the excitations held,
//! by the [`Integrator`] chosen: diffsol's variable-order BDF, which a new simulation starts
//! with, or its ESDIRK34 (a one-step, L-stable, stiffly accurate singly diagonally implicit
//! Runge-Kutta method of order 3 with an embedded error estimate), the elbow FMU's default.
//! When the inputs change at every call, BDF's error is erratic in the tolerance: its history
//! straddles the kink that every input change puts in the activations' slope, where its error
//! estimate does not hold. ESDIRK34's error falls steadily with the tolerance, and a one-step
//! method's whole state is (t, x, h), so a snapshot continues bit-identically to the
//! uninterrupted run. The README's benchmark table has the measured steps, errors and costs.
//!
//! **A live ESDIRK34 solver.** The problem and the ESDIRK34 solver that borrows it live
//! together across calls in one self-referential cell (`Solvers`, with the `self_cell` crate),
//! so a call does not build and free a solver. Each call starts the solver as a fresh one would
//! start: `set_state` with (t, x, f(x, u), h), h shortened to end at the call's end, which
//! re-evaluates the Jacobian at (t, x) with the new inputs and resets the Newton convergence
//! rates; diffsol's step-size controller is integral-only by default, so it carries no history
//! either. A restored snapshot builds a fresh solver and still continues bit-identically
//! (`tests/elbow.rs`). The Jacobian is written directly from one evaluation of the muscles
//! (`mechanical_equations`) rather than assembled from 2N + 2 products.
//!
//! **The first step after a jump.** A call starts from the step size the last one reached,
//! which suits a slow motion; a large input change (a switching controller's) starts a fast
//! tendon transient there (time constant m_T / z_T, about 0.1 ms) that overshoots it, and the
//! error test then rejects the first attempt once or twice. A call whose first attempt failed
//! teaches the next calls its accepted first step ([`SingleJointSnapshot::first_step`]); they
//! start with it, shortened to divide the call into whole steps (no sliver of a last step), and
//! grow it by 5 % while it passes, so that it gives way to the carried step again once the
//! inputs change gently: smooth inputs seldom fail a first attempt, and a step learned from one
//! grows past the call's length within a few calls (the README's benchmark table has the
//! measured costs).
//!
//! **Exact activations.** Eq. (4) depends only on q and u, so with u held over a call it has
//! the closed-form solution q(t) = q∞ + (q(t0) - q∞) exp(-k (t - t0))
//! ([`crate::muscle::activation::ActivationDynamics::exact_step`]). The integrators see only the
//! 2N + 2 mechanical states [α, ω, l_T, v_T] and q(t) through that formula: the same equations,
//! but the jump in dq/dt at an input change is not in the integrator's history (the mechanical
//! states see it only in their second derivatives), and q carries no integration error.
//!
//! **BDF history at communication points** is a [`HistoryPolicy`]. The default keeps it across
//! calls, which takes fewer steps than restarting at every input change and is more accurate
//! on the elbow (restarting was the better choice only while q was a BDF state, when the
//! history straddled the jump in dq/dt). BDF also restarts after `set_state`, `restore`, or a
//! failed call. Each call builds a BDF solver from the kept state, so `max_number_timesteps`
//! (set explicitly, [`MAX_STEPS_PER_CALL`]) bounds one call, not the solver's life.
//!
//! **Tolerances.** `atol` is the absolute tolerance of α, ω and l_T; the tendon velocities v_T
//! get `atol *` [`TENDON_VELOCITY_ATOL_FACTOR`]. The fast tendon mode (time constant z_T / s_T
//! = 0.1 ms) is excited by every input change; holding v_T to `atol` as well made BDF resolve
//! that transient with about twice the steps, while the angle error against a tight reference
//! did not improve (`tests/elbow.rs` checks the error against an RK4 reference).
//!
//! **Snapshots:** diffsol 0.19 keeps the BDF difference table private, so it cannot be
//! serialised. A snapshot holds time, state, tolerances and the step size, and `restore`
//! restarts from them. Restoring the same snapshot and advancing with the same inputs is
//! bit-for-bit reproducible. It is also bit-identical to the uninterrupted run with ESDIRK34,
//! and with BDF when that run restarted at the same point, i.e. with `RestartEveryCall`, or with
//! `RestartOnInputChange` when the inputs change at the snapshot's time; otherwise it agrees
//! within the tolerance.

use std::sync::Arc;

use diffsol::ode_solver::OdeSolverStatistics;
use diffsol::{
    BdfState, OdeBuilder, OdeEquations, OdeSolverMethod, OdeSolverState, OdeSolverStopReason, Op,
    Tableau, Vector, VectorCommon,
};
use serde::{Deserialize, Serialize};

use super::mechanical_equations::{CallInputs, MechanicalEquations};
use super::{Mat, Vect};
use crate::error::PlantError;
use crate::models::single_joint::{check_len, SingleJointPlant};

/// The step bound of one `advance_to` call: it only stops a runaway integration with an error
/// instead of hanging the caller (a 1 ms call takes a few steps).
pub const MAX_STEPS_PER_CALL: usize = 200_000;
/// The smallest step before the solver gives up [s].
pub const MIN_STEP: f64 = 1e-14;
/// The step-size change |h_new / h_old - 1| above which the Newton matrix is refactored
/// (diffsol's default is 0.3). Every call ends with a step cut short at the communication
/// point, after which h doubles; the refactoring that triggered was thrown away by the next
/// call, which starts from a fresh Jacobian. diffsol's step factors are 2, 1 or 0.5-0.9, so at
/// 1.0 no single change refactors; the 20-step limit and Newton failures still do. This saves
/// work at the elbow FMU's intended 1 ms control steps; at communication steps of 100 ms it
/// costs more than it saves, and 0.3 is the better choice there.
pub const NEWTON_MATRIX_STEP_CHANGE: f64 = 1.0;
/// The absolute tolerance of the tendon velocities relative to `atol` (see the module docs).
pub const TENDON_VELOCITY_ATOL_FACTOR: f64 = 10.0;

type Lu = super::block_lu::SingleJointLu;
type Equations = MechanicalEquations;
kept_esdirk_solver!(Equations, Lu);

/// The implicit method that integrates the mechanical states.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Integrator {
    /// diffsol's variable-order (1-5) BDF; its history crosses calls as [`HistoryPolicy`] says.
    Bdf,
    /// diffsol's ESDIRK34 (Jørgensen, Kristensen and Thomsen 2018): one-step, so every call
    /// starts from (t, x, f(x, u), h) and the history policy does not apply.
    Esdirk34,
}

/// What happens to the BDF history at a communication point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum HistoryPolicy {
    /// Keep order, step size and difference table across every call, even when the inputs
    /// jump. Fewest steps, but the history then straddles the input discontinuity.
    KeepAcrossCalls,
    /// Keep the history while the inputs are unchanged; when they change, restart at order 1
    /// from (x, f(x, u_new)) with the last step size.
    RestartOnInputChange,
    /// Restart at order 1 with the last step size at every call, so that (t, x, h) is the
    /// whole integrator state and a snapshot continues bit-identically to the uninterrupted run.
    RestartEveryCall,
}

/// Work done by the integrator since the simulation was created, summed over calls.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct IntegratorStatistics {
    /// `advance_to` calls that integrated.
    pub calls: usize,
    /// Accepted steps.
    pub steps: usize,
    /// Steps rejected by the local error test.
    pub error_test_failures: usize,
    /// Newton iterations.
    pub newton_iterations: usize,
    /// LU factorisations of the Newton matrix.
    pub jacobian_setups: usize,
    /// Right-hand side evaluations.
    pub rhs_evaluations: usize,
    /// Jacobian-vector products.
    pub jacobian_vector_products: usize,
    /// Evaluations of the Jacobian matrix (written directly, not from products).
    pub jacobian_evaluations: usize,
}

impl IntegratorStatistics {
    /// Counts one call from the solver's counters `before` and `after` it and the operator's
    /// `op` (which run over the problem's life: their totals are kept).
    pub(crate) fn add_call(
        &mut self,
        after: &OdeSolverStatistics,
        before: &OdeSolverStatistics,
        op: &diffsol::op::OpStatistics,
    ) {
        self.calls += 1;
        self.steps += after.number_of_steps - before.number_of_steps;
        self.error_test_failures +=
            after.number_of_error_test_failures - before.number_of_error_test_failures;
        self.newton_iterations += after.number_of_nonlinear_solver_iterations
            - before.number_of_nonlinear_solver_iterations;
        self.jacobian_setups +=
            after.number_of_linear_solver_setups - before.number_of_linear_solver_setups;
        self.rhs_evaluations = op.number_of_calls;
        self.jacobian_vector_products = op.number_of_jac_muls;
        self.jacobian_evaluations = op.number_of_matrix_evals;
    }
}

/// Everything needed to continue a one-step-restartable simulation later, serialisable: a
/// [`SingleJointSimulation`]'s, and an arm plant's
/// ([`super::arm_simulation::ArmSnapshot`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SingleJointSnapshot {
    /// t [s].
    pub time: f64,
    /// x at `time`.
    pub state: Vec<f64>,
    /// Relative tolerance of the integrator.
    pub rtol: f64,
    /// Absolute tolerance of the integrator, for every state.
    pub atol: f64,
    /// The step size to restart with [s]; `None` estimates it from x and f(x, u).
    pub step_size: Option<f64>,
    /// The first step a one-step integrator learned to start a call with (see the module
    /// docs) [s]; `None`: the carried step size.
    #[serde(default)]
    pub first_step: Option<f64>,
}

impl SingleJointSnapshot {
    /// Checks the time, the tolerances and the step size (the state is the plant's to check).
    pub(crate) fn check(&self) -> Result<(), PlantError> {
        check_tolerances(self.rtol, self.atol)?;
        check_time("snapshot time", self.time)?;
        let valid = |name: &str, h: Option<f64>, least: f64| match h {
            Some(h) if !(h.is_finite() && h > 0.0 && h >= least) => Err(PlantError::InvalidState {
                name: name.into(),
                value: h,
                expected: if least > 0.0 {
                    format!("a step size of at least {least:e} s")
                } else {
                    "a step size > 0 s".into()
                },
            }),
            _ => Ok(()),
        };
        valid("snapshot step_size", self.step_size, 0.0)?;
        valid("snapshot first_step", self.first_step, MIN_STEP)?;
        Ok(())
    }
}

/// A single-joint plant with its integrator (BDF or ESDIRK34) and that integrator's state.
pub struct SingleJointSimulation {
    plant: Arc<SingleJointPlant>,
    /// The problem, and the ESDIRK34 solver (`None` until it is needed or after a restart).
    solvers: Option<Solvers>,
    /// The BDF state to continue from; `None` after a restart request.
    bdf: Option<BdfState<Vect>>,
    /// A correctly shaped BDF state to restart from.
    blank: BdfState<Vect>,
    /// ESDIRK34's Butcher tableau, computed once rather than in every call.
    esdirk34: Tableau<f64>,
    integrator: Integrator,
    time: f64,
    state: Vec<f64>,
    rtol: f64,
    atol: f64,
    input_names: Vec<String>,
    /// The inputs [u, q(t0), t0] of the last call.
    inputs: Arc<CallInputs>,
    /// Whether a call has set `inputs` yet.
    inputs_set: bool,
    /// The mechanical state an integration reached, before it is checked and taken.
    reached: Vec<f64>,
    /// The step size a restart starts from, if known.
    step_size: Option<f64>,
    /// The first step of the next ESDIRK34 call, learned from the calls before (see
    /// [`next_first_step`]) [s]; 0: the carried step size. (Not an `Option`: a `None`'s
    /// undefined payload made the optimised comparisons read undefined bits, which memcheck
    /// reports.)
    first_step: f64,
    policy: HistoryPolicy,
    statistics: IntegratorStatistics,
}

pub(crate) fn check_tolerances(rtol: f64, atol: f64) -> Result<(), PlantError> {
    if !(rtol.is_finite() && rtol > 0.0 && rtol < 1.0) {
        return Err(PlantError::InvalidParameter {
            name: "rtol".into(),
            value: rtol,
            expected: "a relative tolerance in (0, 1)".into(),
        });
    }
    if !(atol.is_finite() && atol > 0.0) {
        return Err(PlantError::InvalidParameter {
            name: "atol".into(),
            value: atol,
            expected: "an absolute tolerance > 0".into(),
        });
    }
    Ok(())
}

fn check_time(name: &str, t: f64) -> Result<(), PlantError> {
    if t.is_finite() {
        Ok(())
    } else {
        Err(PlantError::InvalidState {
            name: name.into(),
            value: t,
            expected: "a finite time in s".into(),
        })
    }
}

/// The error of an end time `t_end` that is not a time at or after `now`.
pub(crate) fn end_before_now(t_end: f64, now: f64) -> PlantError {
    PlantError::InvalidState {
        name: "t_end".into(),
        value: t_end,
        expected: format!("a time >= the current time {now} s"),
    }
}

fn solver_error(time: f64, error: impl std::fmt::Display) -> PlantError {
    PlantError::Solver {
        time,
        message: error.to_string(),
    }
}

impl SingleJointSimulation {
    /// A simulation of `plant` from state `x0` at time `t0`.
    pub fn new(
        plant: SingleJointPlant,
        x0: &[f64],
        t0: f64,
        rtol: f64,
        atol: f64,
    ) -> Result<Self, PlantError> {
        plant.check_state(x0)?;
        check_time("t0", t0)?;
        check_tolerances(rtol, atol)?;
        let n = plant.muscle_count();
        let plant = Arc::new(plant);
        let inputs = Arc::new(CallInputs::new(n));
        // The activations are exact within a call, from [u, q(t0), t0].
        inputs.set(&vec![0.0; n], &x0[..n], t0);
        let problem = build_problem(&plant, &inputs, x0, t0, rtol, atol)?;
        let blank = problem.bdf_state::<Lu>().map_err(|e| solver_error(t0, e))?;
        let input_names = (0..n)
            .map(|i| format!("u[{i}] (excitation of muscle {i})"))
            .collect();
        Ok(Self {
            plant,
            solvers: Some(Solvers::new(problem, |_| None)),
            bdf: None,
            blank,
            esdirk34: Tableau::<f64>::esdirk34(),
            integrator: Integrator::Bdf,
            time: t0,
            state: x0.to_vec(),
            rtol,
            atol,
            input_names,
            inputs,
            inputs_set: false,
            reached: vec![0.0; 2 * n + 2],
            step_size: None,
            first_step: 0.0,
            policy: HistoryPolicy::KeepAcrossCalls,
            statistics: IntegratorStatistics::default(),
        })
    }

    /// Names used for the excitations in error messages (one per muscle).
    pub fn set_input_names(&mut self, names: Vec<String>) -> Result<(), PlantError> {
        check_len("input names", self.plant.muscle_count(), names.len())?;
        self.input_names = names;
        Ok(())
    }

    pub fn statistics(&self) -> IntegratorStatistics {
        self.statistics
    }

    pub fn history_policy(&self) -> HistoryPolicy {
        self.policy
    }

    pub fn integrator(&self) -> Integrator {
        self.integrator
    }

    /// Chooses the method; it takes over at the next call from the current (t, x).
    pub fn set_integrator(&mut self, integrator: Integrator) {
        if integrator != self.integrator {
            self.integrator = integrator;
            self.forget_history();
        }
    }

    /// Chooses how the BDF history crosses communication points (see [`HistoryPolicy`]).
    pub fn set_history_policy(&mut self, policy: HistoryPolicy) {
        self.policy = policy;
    }

    pub fn plant(&self) -> &SingleJointPlant {
        &self.plant
    }

    /// t [s].
    pub fn time(&self) -> f64 {
        self.time
    }

    /// x(t).
    pub fn state(&self) -> &[f64] {
        &self.state
    }

    pub fn tolerances(&self) -> (f64, f64) {
        (self.rtol, self.atol)
    }

    /// Moves the simulation to state `x` at time `t`; the integrator restarts at the next step.
    pub fn set_state(&mut self, t: f64, x: &[f64]) -> Result<(), PlantError> {
        check_time("t", t)?;
        self.plant.check_state(x)?;
        self.time = t;
        self.state.copy_from_slice(x);
        self.forget_history();
        self.step_size = None;
        self.first_step = 0.0;
        Ok(())
    }

    /// New tolerances; they apply from the next step and keep the BDF history.
    pub fn set_tolerances(&mut self, rtol: f64, atol: f64) -> Result<(), PlantError> {
        check_tolerances(rtol, atol)?;
        self.rtol = rtol;
        self.atol = atol;
        // The ESDIRK34 solver copies the tolerances when it is built: build it again.
        let mut problem = self.take_problem();
        problem.rtol = rtol;
        let n = self.plant.muscle_count();
        problem.atol = Vect::from_vec(mechanical_atol(n, atol), Default::default());
        self.solvers = Some(Solvers::new(problem, |_| None));
        Ok(())
    }

    pub fn snapshot(&self) -> SingleJointSnapshot {
        SingleJointSnapshot {
            time: self.time,
            state: self.state.clone(),
            rtol: self.rtol,
            atol: self.atol,
            step_size: self.step_size,
            first_step: (self.first_step > 0.0).then_some(self.first_step),
        }
    }

    /// Returns to `snapshot`; the integrator restarts at the next step (see the module docs).
    pub fn restore(&mut self, snapshot: &SingleJointSnapshot) -> Result<(), PlantError> {
        check_len("snapshot state", self.state.len(), snapshot.state.len())?;
        snapshot.check()?;
        self.plant.check_state(&snapshot.state)?;
        self.set_tolerances(snapshot.rtol, snapshot.atol)?;
        self.set_state(snapshot.time, &snapshot.state)?;
        self.step_size = snapshot.step_size;
        self.first_step = snapshot.first_step.unwrap_or(0.0);
        Ok(())
    }

    /// The problem, with the ESDIRK34 solver that borrowed it dropped.
    fn take_problem(&mut self) -> Problem {
        self.solvers
            .take()
            .expect("the solvers are only taken to be put back")
            .into_owner()
    }

    fn problem(&self) -> &Problem {
        self.solvers
            .as_ref()
            .expect("the solvers are only taken to be put back")
            .borrow_owner()
    }

    /// Both integrators start afresh from (t, x) at the next call.
    fn forget_history(&mut self) {
        self.bdf = None;
        if let Some(solvers) = self.solvers.as_mut() {
            solvers.with_dependent_mut(|_, esdirk| *esdirk = None);
        }
    }

    /// BDF from the kept history (or a restart) to `t_end`; the final state is left in `bdf`.
    fn integrate_bdf(&mut self, t_end: f64, inputs_changed: bool) -> Result<(), PlantError> {
        let keep = match self.policy {
            HistoryPolicy::KeepAcrossCalls => true,
            HistoryPolicy::RestartOnInputChange => !inputs_changed,
            HistoryPolicy::RestartEveryCall => false,
        };
        let start = match self.bdf.take() {
            Some(bdf) if keep => bdf,
            // A restart starts from the blank state: order 1 and no difference table. Writing
            // y, dy, t and h into the old state would keep its order and differences.
            _ => {
                let mut bdf = self.blank.clone();
                let restart = self.restart_point();
                restart.write(self.problem(), bdf.as_mut(), 1, None);
                bdf
            }
        };
        let time = self.time;
        let mut solver = self
            .problem()
            .bdf_solver::<Lu>(start)
            .map_err(|e| solver_error(time, e))?;
        run_to_stop(&mut solver, t_end, time)?;
        let stats = solver.get_statistics().clone();
        self.bdf = Some(solver.into_state());
        self.count(&stats, &OdeSolverStatistics::default());
        Ok(())
    }

    /// ESDIRK34 from (t, x, f(x, u), h) to `t_end`, with the solver kept from the last call or
    /// built afresh. Either way the call starts the same: the state written, the Jacobian
    /// evaluated at (t, x) with the new inputs, and the step-size controller (integral only,
    /// diffsol's default) needing no history, so a restored snapshot continues bit-identically.
    fn integrate_esdirk34(&mut self, t_end: f64) -> Result<(), PlantError> {
        let tableau = self.esdirk34;
        let time = self.time;
        let call = t_end - time;
        let h = self.first_step;
        let start = whole_steps(call, h);
        let learned = if h > 0.0 && h < call && start >= MIN_STEP {
            h
        } else {
            0.0
        };
        let restart = RestartPoint {
            plant: &self.plant,
            time,
            state: &self.state,
            step_size: if learned > 0.0 {
                Some(start)
            } else {
                self.step_size
            },
        };
        let reached = &mut self.reached;
        let solvers = self
            .solvers
            .as_mut()
            .expect("the solvers are only taken to be put back");
        let result = solvers.with_dependent_mut(|problem, esdirk| {
            let solver = kept_solver(problem, esdirk, tableau, time)?;
            let before = solver.get_statistics().clone();
            // `set_state` gives the Newton operator the new step size and re-evaluates the
            // Jacobian at (t, x) with the new inputs, as for a checkpoint.
            let mut start = solver.state_clone();
            restart.write(problem, start.as_mut(), tableau.order(), Some(t_end));
            solver.set_state(start);
            // The step bound counts over the solver's life: bound this call.
            solver.config_mut().maximum_number_timesteps =
                before.number_of_steps + MAX_STEPS_PER_CALL;
            let first = run_to_stop_noting_first(solver, t_end, time)?;
            let state = solver.state();
            reached.copy_from_slice(state.y.inner().as_slice());
            Ok((state.h, solver.get_statistics().clone(), before, first))
        });
        let (h, after, before, first) = result?;
        self.count(&after, &before);
        self.finish_call(t_end, h)?;
        self.first_step = next_first_step(first, learned);
        Ok(())
    }

    /// The point a restart writes into an integrator state.
    fn restart_point(&self) -> RestartPoint<'_> {
        RestartPoint {
            plant: &self.plant,
            time: self.time,
            state: &self.state,
            step_size: self.step_size,
        }
    }

    fn count(&mut self, after: &OdeSolverStatistics, before: &OdeSolverStatistics) {
        let op = self.problem().eqn.rhs().statistics();
        self.statistics.add_call(after, before, &op);
    }

    /// Takes the mechanical state in `reached` and the step size h the integrator reached at
    /// `t_end`.
    fn finish_call(&mut self, t_end: f64, h: f64) -> Result<(), PlantError> {
        let n = self.plant.muscle_count();
        let y = &self.reached;
        if let Some(i) = y.iter().position(|v| !v.is_finite()) {
            return Err(solver_error(
                self.time,
                format!("{} became {}", self.plant.state_name(n + i), y[i]),
            ));
        }
        self.state[n..].copy_from_slice(&self.reached);
        self.step_size = Some(h);
        for i in 0..n {
            self.state[i] = self.inputs.activation_at(&self.plant, t_end, i);
        }
        self.time = t_end;
        Ok(())
    }

    /// Integrates to `t_end` with excitations `u` held. On error the simulation stays at its
    /// time and state before the call and the integrator restarts at the next call.
    pub fn advance_to(&mut self, t_end: f64, u: &[f64]) -> Result<(), PlantError> {
        self.plant.check_inputs(u, &self.input_names)?;
        check_time("t_end", t_end)?;
        if t_end < self.time {
            return Err(end_before_now(t_end, self.time));
        }
        if t_end == self.time {
            return Ok(());
        }
        let n = self.plant.muscle_count();
        let inputs_changed = !self.inputs_set
            || u.iter()
                .enumerate()
                .any(|(i, v)| *v != self.inputs.excitation(i));
        self.inputs.set(u, &self.state[..n], self.time);
        self.inputs_set = true;
        let result = match self.integrator {
            Integrator::Bdf => self.integrate_bdf(t_end, inputs_changed).and_then(|()| {
                let s = self
                    .bdf
                    .as_ref()
                    .expect("BDF just stored its state")
                    .as_ref();
                self.reached.copy_from_slice(s.y.inner().as_slice());
                let h = s.h;
                self.finish_call(t_end, h)
            }),
            Integrator::Esdirk34 => self.integrate_esdirk34(t_end),
        };
        if result.is_err() {
            self.forget_history();
        }
        result
    }
}

/// (t, x, f(x, u), h) for a restart, from the simulation's current point.
struct RestartPoint<'a> {
    plant: &'a SingleJointPlant,
    time: f64,
    state: &'a [f64],
    step_size: Option<f64>,
}

impl RestartPoint<'_> {
    /// Writes the point into `s`, with the carried step size or else a fresh estimate for a
    /// method of `order`, shortened to end at `stop` if given (as the solver would shorten it).
    fn write(
        &self,
        problem: &Problem,
        mut s: diffsol::StateRefMut<'_, Vect>,
        order: usize,
        stop: Option<f64>,
    ) {
        let n = self.plant.muscle_count();
        s.y.inner_mut()
            .as_mut_slice()
            .copy_from_slice(&self.state[n..]);
        let t = self.time;
        problem.eqn.derivatives_and_linearisation(
            &self.state[n..],
            t,
            s.dy.inner_mut().as_mut_slice(),
        );
        *s.t = t;
        match self.step_size {
            Some(h) => *s.h = h,
            None => s.set_step_size(problem.h0, &problem.atol, problem.rtol, &problem.eqn, order),
        }
        if let Some(stop) = stop {
            *s.h = s.h.min(stop - t);
        }
    }
}

/// The problem of the 2N + 2 mechanical states; the right-hand side reads the call's inputs.
fn build_problem(
    plant: &Arc<SingleJointPlant>,
    inputs: &Arc<CallInputs>,
    x0: &[f64],
    t0: f64,
    rtol: f64,
    atol: f64,
) -> Result<Problem, PlantError> {
    let n = plant.muscle_count();
    let equations = MechanicalEquations::new(plant.clone(), inputs.clone(), x0[n..].to_vec());
    let mut problem = OdeBuilder::<Mat>::new()
        .t0(t0)
        .rtol(rtol)
        .atol(mechanical_atol(n, atol))
        .build_from_eqn(equations)
        .map_err(|e| solver_error(t0, e))?;
    problem.ode_options.max_number_timesteps = MAX_STEPS_PER_CALL;
    problem.ode_options.min_timestep = MIN_STEP;
    problem.ode_options.threshold_to_update_jacobian = NEWTON_MATRIX_STEP_CHANGE;
    Ok(problem)
}

/// Steps `solver` until it stops at `t_end` (the stop time clips the last step).
pub(crate) fn run_to_stop<'a, Eqn, S>(
    solver: &mut S,
    t_end: f64,
    time: f64,
) -> Result<(), PlantError>
where
    Eqn: OdeEquations<T = f64, V = Vect> + 'a,
    S: OdeSolverMethod<'a, Eqn>,
{
    run_to_stop_noting_first(solver, t_end, time).map(|_| ())
}

/// The first step of a call: its size (0 for a call that ended in one step), and whether a
/// failed attempt cut it (the error test or Newton's method).
#[derive(Debug, Clone, Copy, Default)]
struct FirstStep {
    size: f64,
    after_failure: bool,
    /// The step size the controller chose after it (shortened to reach the call's end).
    next: f64,
}

/// [`run_to_stop`] for a one-step solver, noting its first step.
fn run_to_stop_noting_first<'a, Eqn, S>(
    solver: &mut S,
    t_end: f64,
    time: f64,
) -> Result<FirstStep, PlantError>
where
    Eqn: OdeEquations<T = f64, V = Vect> + 'a,
    S: OdeSolverMethod<'a, Eqn>,
{
    solver
        .set_stop_time(t_end)
        .map_err(|e| solver_error(time, e))?;
    // The size of the first attempt: a first step shorter than it was cut by a failure (the
    // error test, or Newton's method after its Jacobian refresh).
    let attempted = solver.state().h.min(t_end - time);
    let mut first = FirstStep::default();
    loop {
        match solver.step() {
            Ok(OdeSolverStopReason::TstopReached) => return Ok(first),
            Ok(_) => {}
            Err(e) => return Err(solver_error(time, e)),
        }
        if first.size == 0.0 {
            let size = solver.state().t - time;
            first = FirstStep {
                size,
                // (relative to rounding: t + h - t need not be h exactly)
                after_failure: size < attempted * (1.0 - 1e-9),
                next: solver.state().h,
            };
        }
    }
}

/// How much a learned first step grows after a call whose first attempt it passed, so that it
/// follows the inputs back to gentler changes.
const FIRST_STEP_GROWTH: f64 = 1.05;

/// The first step the next call starts with: the accepted one of a call whose first attempt
/// failed (a large input change starts a fast tendon transient that the carried step, sized for
/// the slow motion before it, overshoots), grown while it passes; forgotten once the controller
/// would at least double it (the inputs changed gently) or it spans a call.
fn next_first_step(first: FirstStep, learned: f64) -> f64 {
    let ended_in_one = first.size == 0.0;
    if !ended_in_one && first.after_failure && first.size >= MIN_STEP {
        first.size
    } else if ended_in_one || learned == 0.0 || first.next >= 2.0 * first.size {
        0.0
    } else {
        learned * FIRST_STEP_GROWTH
    }
}

/// The largest step at most `h` that divides `call` into whole steps, so that no call ends in
/// a sliver of a step.
fn whole_steps(call: f64, h: f64) -> f64 {
    call / (call / h).ceil().max(1.0)
}

/// The absolute tolerances of [α, ω, l_T_1 .. l_T_N, v_T_1 .. v_T_N].
fn mechanical_atol(n: usize, atol: f64) -> Vec<f64> {
    let mut tolerances = vec![atol; 2 * n + 2];
    for v in &mut tolerances[n + 2..] {
        *v = atol * TENDON_VELOCITY_ATOL_FACTOR;
    }
    tolerances
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn simulation_is_send() {
        fn assert_send<T: Send>() {}
        assert_send::<SingleJointSimulation>();
        // What `Solvers` owns, for its `unsafe impl Send`: the problem, and a solver whose
        // only non-`Send` part is its borrow of a problem that is not `Sync`.
        assert_send::<Problem>();
        // Type-checked for every `E`, never called.
        #[allow(dead_code)]
        fn solver_is_send_if_its_problem_is_sync<E>()
        where
            E: diffsol::OdeEquationsImplicit<
                    M = Mat,
                    V = Vect,
                    T = f64,
                    C = diffsol::NalgebraContext,
                > + Send
                + Sync
                + 'static,
        {
            assert_send::<diffsol::Sdirk<'static, E, Lu, Mat>>();
        }
    }
}
