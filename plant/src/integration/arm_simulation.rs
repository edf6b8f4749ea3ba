//! Co-simulation stepping of an [`ArmPlant`] with diffsol's ESDIRK34 (one-step, L-stable,
//! stiffly accurate, order 3 with an embedded error estimate), the solver kept alive across
//! calls beside the problem it borrows (a `self_cell`, as [`super::simulation`] does).
//!
//! `advance_to(t_end, u, τ_ext)` integrates with the inputs held. Every call starts the solver as
//! a fresh one starts, from (t, x, ẋ, h) with h shortened to end at the call's end. After a
//! call that succeeded, ẋ is the derivative of its last stage, with the activation rates made
//! for the new excitations and, where the external torques changed by Δτ, q̈ + M(q)⁻¹ Δτ (q̈
//! is affine in τ_ext), and the call's Jacobian is taken at the last evaluation, a Newton
//! iterate of that stage, so that the call evaluates nothing before its iterations (but the
//! point again with the new torques where it takes a posture part of the Jacobian there;
//! [`CarriedStart`]). Where nothing is carried (the first call, a restored snapshot without
//! it, the retry of a failed attempt, a call whose end left no evaluation) a call starts from
//! ẋ = f(x, u), a whole evaluation at x (the one [`ArmSimulation::outputs`] made, where it is
//! at x with these torques). The whole integrator
//! state is (t, x, h) and the carried start: a snapshot continues bit-identically to the run that
//! was never interrupted. Step limits are explicit: at most [`MAX_STEPS_PER_CALL`] steps per call,
//! none shorter than [`MIN_STEP`]. The absolute tolerance `atol` applies to q, q̇ and l_m in
//! their units and to the activations; the relative one to all.
//!
//! A call whose integration fails is tried once more from a fresh solver and step-size estimate.
//! On error (the integrator gives up twice, or an evaluation fails: a posture where a path or the
//! mass matrix breaks down, a state that is not finite) the simulation stays at its time and
//! state before the call.

use std::cell::RefCell;
use std::sync::Arc;

use diffsol::{
    OdeBuilder, OdeEquations, OdeSolverMethod, OdeSolverState, Op, Tableau, Vector, VectorCommon,
};

use serde::{Deserialize, Serialize};

pub use super::arm_equations::JacobianOrigin;
use super::arm_equations::{ArmEquations, HeldInputs};
use super::simulation::{
    check_tolerances, end_before_now, run_to_stop, IntegratorStatistics, SingleJointSnapshot,
};
use super::Mat;
use crate::error::PlantError;
use crate::models::arm_plant::{ArmOutputs, ArmPlant};

/// The step bound of one `advance_to` call (a runaway integration ends in an error).
pub const MAX_STEPS_PER_CALL: usize = 100_000;
/// The smallest step before the solver gives up [s].
pub const MIN_STEP: f64 = 1e-12;
/// The evaluations within this fraction of a call's length from its end compute the muscles'
/// partials, for the next call's Jacobian: the last stage of the last step (ESDIRK34's other
/// stages sit at least 0.128 of a step before its end; a last step shorter than 1e-5 of the
/// call brings them in too). Where rounding puts the last stage outside the window (t above
/// about 1e4 call lengths), the next call computes the partials itself, bit for bit the same.
const PARTIALS_WINDOW: f64 = 1e-6;

// Declared here so that the arm's files stay together (`arm_lu.rs` beside this one).
#[path = "arm_lu.rs"]
mod arm_lu;

/// The Newton systems solved through the muscles' elimination ([`arm_lu`]).
type Lu = arm_lu::ArmLu;
kept_esdirk_solver!(ArmEquations, Lu);

/// What an arm simulation's state is saved as: the integrator's time, state, tolerances and
/// step size (as for the single-joint plants), where the posture part of the Jacobian the
/// next call may reuse was taken (see [`super::arm_equations`]), and what the next call starts
/// from ([`CarriedStart`]; none before the first call, and none read from a self-describing
/// format such as JSON that predates it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmSnapshot {
    pub integrator: SingleJointSnapshot,
    pub jacobian_origin: Option<JacobianOrigin>,
    #[serde(default)]
    pub carried: Option<CarriedStart>,
}

/// What a call leaves the next one to start from: the derivative of the solver's last stage
/// (ẋ at the state it reached, to Newton's tolerance: what diffsol's next step within one call
/// starts from) and the state of the right-hand side's last evaluation (a Newton iterate of that
/// stage, within Newton's tolerance of the state reached, or that state itself where diffsol
/// refreshed its Jacobian after the last step), where the next call's Jacobian is taken, both
/// with the external torques of the call, for which a next call with other torques makes q̈
/// again.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CarriedStart {
    pub derivative: Vec<f64>,
    pub point: Vec<f64>,
    pub tau_ext: Vec<f64>,
}

/// How a call's solver starts.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Start {
    /// From the carried derivative and point ([`CarriedStart`]).
    Carried,
    /// From the evaluation kept by [`ArmSimulation::outputs`] at the state.
    Kept,
    /// From a whole evaluation at the state.
    Fresh,
}

/// An arm plant's state over time.
pub struct ArmSimulation {
    plant: Arc<ArmPlant>,
    inputs: Arc<HeldInputs>,
    solvers: Option<Solvers>,
    esdirk34: Tableau<f64>,
    time: f64,
    state: Vec<f64>,
    reached: Vec<f64>,
    rtol: f64,
    atol: f64,
    step_size: Option<f64>,
    statistics: IntegratorStatistics,
    /// What the next call starts from, with the external torques it holds for.
    carried: Option<CarriedStart>,
    /// The call's end as it is reached, the storage of the next `carried`.
    arriving: CarriedStart,
    /// The last evaluation [`ArmSimulation::outputs`] made, which the next call starts from
    /// where it is at the same state and external torques and nothing is carried.
    kept: RefCell<KeptEvaluation>,
}

/// An evaluation at `state` with external torques `tau_ext` (any excitations: only the
/// activation rates depend on them) where `valid`; its storage is reused by the next one.
struct KeptEvaluation {
    valid: bool,
    state: Vec<f64>,
    tau_ext: Vec<f64>,
    point: ArmOutputs,
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

fn solver_error(time: f64, error: impl std::fmt::Display) -> PlantError {
    PlantError::Solver {
        time,
        message: error.to_string(),
    }
}

impl ArmSimulation {
    /// A simulation of `plant` from state `x0` at time `t0`.
    pub fn new(
        plant: Arc<ArmPlant>,
        x0: &[f64],
        t0: f64,
        rtol: f64,
        atol: f64,
    ) -> Result<Self, PlantError> {
        check_tolerances(rtol, atol)?;
        Self::check_state(&plant, x0)?;
        if !t0.is_finite() {
            return Err(PlantError::InvalidState {
                name: "t0".into(),
                value: t0,
                expected: "a finite time".into(),
            });
        }
        let inputs = Arc::new(HeldInputs::new(plant.n_muscles(), plant.n_coordinates()));
        let problem = build_problem(&plant, &inputs, x0, t0, rtol, atol)?;
        Ok(Self {
            solvers: Some(Solvers::new(problem, |_| None)),
            esdirk34: Tableau::<f64>::esdirk34(),
            time: t0,
            state: x0.to_vec(),
            reached: x0.to_vec(),
            rtol,
            atol,
            step_size: None,
            statistics: IntegratorStatistics::default(),
            carried: None,
            arriving: CarriedStart::default(),
            kept: RefCell::new(KeptEvaluation {
                valid: false,
                state: Vec::new(),
                tau_ext: Vec::new(),
                point: plant.empty_outputs(),
            }),
            plant,
            inputs,
        })
    }

    fn check_state(plant: &ArmPlant, x: &[f64]) -> Result<(), PlantError> {
        if x.len() != plant.n_states() {
            return Err(PlantError::DimensionMismatch {
                what: "the arm plant's state".into(),
                expected: plant.n_states(),
                found: x.len(),
            });
        }
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(PlantError::InvalidState {
                name: plant.state_name(i),
                value: x[i],
                expected: "a finite value".into(),
            });
        }
        Ok(())
    }

    pub fn plant(&self) -> &ArmPlant {
        &self.plant
    }

    pub fn time(&self) -> f64 {
        self.time
    }

    /// x = [q, q̇, a, l_m].
    pub fn state(&self) -> &[f64] {
        &self.state
    }

    pub fn statistics(&self) -> IntegratorStatistics {
        self.statistics
    }

    /// Everything the plant computes at the current state with inputs (u, τ_ext).
    ///
    /// The evaluation is kept: the next [`ArmSimulation::advance_to`] from this state with the
    /// same external torques, where nothing is carried (the first call), starts from it (its
    /// activation rates recomputed for the call's excitations), which is the evaluation it
    /// would make, bit for bit.
    pub fn outputs(&self, u: &[f64], tau_ext: &[f64]) -> Result<ArmOutputs, PlantError> {
        self.outputs_with(u, tau_ext, ArmOutputs::clone)
    }

    /// [`ArmSimulation::outputs`] given to `read` in the kept evaluation's storage (nothing
    /// allocated once it has the plant's shapes).
    pub fn outputs_with<R>(
        &self,
        u: &[f64],
        tau_ext: &[f64],
        read: impl FnOnce(&ArmOutputs) -> R,
    ) -> Result<R, PlantError> {
        let mut kept = self.kept.borrow_mut();
        kept.valid = false;
        self.plant
            .evaluate_into(&self.state, u, tau_ext, &mut kept.point)?;
        kept.state.clone_from(&self.state);
        kept.tau_ext.clear();
        kept.tau_ext.extend_from_slice(tau_ext);
        kept.valid = true;
        Ok(read(&kept.point))
    }

    /// Whether the kept evaluation is at the current state with `tau_ext`; if so, its
    /// activation rates are made for `u`.
    fn kept_is_at(&mut self, u: &[f64], tau_ext: &[f64]) -> bool {
        let kept = self.kept.get_mut();
        if !(kept.valid && same_bits(&kept.state, &self.state) && same_bits(&kept.tau_ext, tau_ext))
        {
            return false;
        }
        let (n, m) = (self.plant.n_coordinates(), self.plant.n_muscles());
        let activations = &self.state[2 * n..2 * n + m];
        for (j, (rate, muscle)) in kept
            .point
            .activation_rates
            .iter_mut()
            .zip(self.plant.muscles())
            .enumerate()
        {
            *rate = muscle.activation_rate(u[j], activations[j]);
        }
        true
    }

    pub fn snapshot(&self) -> ArmSnapshot {
        ArmSnapshot {
            integrator: SingleJointSnapshot {
                time: self.time,
                state: self.state.clone(),
                rtol: self.rtol,
                atol: self.atol,
                step_size: self.step_size,
                // The arm plant starts every call from the carried step.
                first_step: None,
            },
            jacobian_origin: self.equations().jacobian_origin(),
            carried: self.carried.clone(),
        }
    }

    fn equations(&self) -> &ArmEquations {
        &self
            .solvers
            .as_ref()
            .expect("the solvers are kept")
            .borrow_owner()
            .eqn
    }

    /// Returns to `snapshot`; the next call starts from it as from any other point.
    pub fn restore(&mut self, snapshot: &ArmSnapshot) -> Result<(), PlantError> {
        let saved = &snapshot.integrator;
        Self::check_state(&self.plant, &saved.state)?;
        saved.check()?;
        if let Some(origin) = &snapshot.jacobian_origin {
            Self::check_state(&self.plant, &origin.state)?;
            self.check_torques("jacobian_origin", &origin.tau_ext)?;
        }
        if let Some(carried) = &snapshot.carried {
            Self::check_state(&self.plant, &carried.derivative)?;
            Self::check_state(&self.plant, &carried.point)?;
            self.check_torques("carried", &carried.tau_ext)?;
        }
        // Other tolerances need a new problem; it replaces the kept one only once the
        // posture part is restored in it.
        let rebuilt = if (saved.rtol, saved.atol) != (self.rtol, self.atol) {
            let problem = build_problem(
                &self.plant,
                &self.inputs,
                &saved.state,
                saved.time,
                saved.rtol,
                saved.atol,
            )?;
            Some(Solvers::new(problem, |_| None))
        } else {
            None
        };
        let equations = rebuilt
            .as_ref()
            .map_or_else(|| self.equations(), |s| &s.borrow_owner().eqn);
        // The carried point first: its evaluation only replaces a cache, so a refused snapshot
        // leaves the posture part as it was.
        if let Some(carried) = &snapshot.carried {
            equations.evaluate_at(&carried.point, &carried.tau_ext)?;
        }
        equations.restore_jacobian_origin(snapshot.jacobian_origin.as_ref())?;
        if let Some(solvers) = rebuilt {
            self.solvers = Some(solvers);
            (self.rtol, self.atol) = (saved.rtol, saved.atol);
        }
        self.time = saved.time;
        self.state.clone_from(&saved.state);
        self.step_size = saved.step_size;
        self.carried.clone_from(&snapshot.carried);
        self.kept.get_mut().valid = false;
        Ok(())
    }

    /// Checks that a snapshot's external torques `tau_ext` (of its part `what`) are finite and
    /// one per coordinate.
    fn check_torques(&self, what: &str, tau_ext: &[f64]) -> Result<(), PlantError> {
        if tau_ext.len() != self.plant.n_coordinates() {
            return Err(PlantError::DimensionMismatch {
                what: format!("snapshot {what} tau_ext"),
                expected: self.plant.n_coordinates(),
                found: tau_ext.len(),
            });
        }
        match tau_ext.iter().position(|v| !v.is_finite()) {
            Some(c) => Err(PlantError::InvalidState {
                name: format!("snapshot {what} tau_ext[{c}]"),
                value: tau_ext[c],
                expected: "a finite torque".into(),
            }),
            None => Ok(()),
        }
    }

    /// Integrates to `t_end` with excitations `u` and external torques `tau_ext` held.
    pub fn advance_to(&mut self, t_end: f64, u: &[f64], tau_ext: &[f64]) -> Result<(), PlantError> {
        self.plant.check_sizes(&self.state, u, tau_ext)?;
        if !(t_end.is_finite() && t_end >= self.time) {
            return Err(end_before_now(t_end, self.time));
        }
        if t_end == self.time {
            return Ok(());
        }
        self.inputs.set(u, tau_ext);
        // The last stage of the call's last step (c = 1) evaluates at t_end up to rounding.
        (self.inputs).set_partials_from(t_end - PARTIALS_WINDOW * (t_end - self.time));
        let start = if self.carried.is_some() {
            Start::Carried
        } else if self.kept_is_at(u, tau_ext) {
            Start::Kept
        } else {
            Start::Fresh
        };
        let mut result = self.integrate(t_end, start);
        if result.is_err() {
            // Once more from a fresh solver and a fresh step-size estimate: a step size carried
            // into a sudden change (a stop engaging, an input jump) can starve the first try.
            self.forget_solver();
            let kept = self.step_size.take();
            result = self.integrate(t_end, Start::Fresh);
            if result.is_err() {
                self.step_size = kept;
            }
        }
        let error = self
            .solvers
            .as_ref()
            .and_then(|s| s.borrow_owner().eqn.take_error());
        match (result, error) {
            (Ok(h), None) => self.finish_call(t_end, h, tau_ext),
            (Ok(_), Some(e)) | (Err(_), Some(e)) => {
                self.forget_solver();
                Err(solver_error(self.time, e))
            }
            (Err(e), None) => {
                self.forget_solver();
                Err(e)
            }
        }
    }

    fn forget_solver(&mut self) {
        if let Some(solvers) = self.solvers.as_mut() {
            solvers.with_dependent_mut(|_, esdirk| *esdirk = None);
        }
    }

    /// ESDIRK34 from (t, x, ẋ, h) to `t_end`, ẋ made as `start` says (f(x, u), or the carried
    /// derivative); returns the step size it reached, with where it ended in `arriving`.
    fn integrate(&mut self, t_end: f64, start: Start) -> Result<f64, PlantError> {
        let kept = self.kept.get_mut();
        let tableau = self.esdirk34;
        let (time, state, step_size) = (self.time, &self.state, self.step_size);
        let (reached, arriving, carried) = (&mut self.reached, &mut self.arriving, &self.carried);
        let solvers = self.solvers.as_mut().expect("the solvers are kept");
        let (h, after, before) = solvers.with_dependent_mut(|problem, esdirk| {
            let solver = kept_solver(problem, esdirk, tableau, time)?;
            let before = solver.get_statistics().clone();
            let mut initial = solver.state_clone();
            {
                let mut s = initial.as_mut();
                s.y.inner_mut().as_mut_slice().copy_from_slice(state);
                let dy = s.dy.inner_mut().as_mut_slice();
                match (start, carried) {
                    (Start::Carried, Some(carried)) => {
                        problem.eqn.start_carried(state, carried, dy);
                    }
                    (Start::Kept, _) => {
                        kept.valid = false;
                        problem.eqn.start_from(state, &mut kept.point, dy);
                    }
                    _ => problem.eqn.start_at(state, dy),
                }
                *s.t = time;
                match step_size {
                    Some(h) => *s.h = h,
                    None => s.set_step_size(
                        problem.h0,
                        &problem.atol,
                        problem.rtol,
                        &problem.eqn,
                        tableau.order(),
                    ),
                }
                *s.h = s.h.min(t_end - time);
            }
            solver.set_state(initial);
            solver.config_mut().maximum_number_timesteps =
                before.number_of_steps + MAX_STEPS_PER_CALL;
            run_to_stop(solver, t_end, time)?;
            let s = solver.state();
            reached.copy_from_slice(s.y.inner().as_slice());
            arriving.derivative.clear();
            arriving
                .derivative
                .extend_from_slice(s.dy.inner().as_slice());
            Ok((s.h, solver.get_statistics().clone(), before))
        })?;
        let op = solvers.borrow_owner().eqn.rhs().statistics();
        self.statistics.add_call(&after, &before, &op);
        Ok(h)
    }

    fn finish_call(&mut self, t_end: f64, h: f64, tau_ext: &[f64]) -> Result<(), PlantError> {
        if let Some(i) = self.reached.iter().position(|v| !v.is_finite()) {
            self.forget_solver();
            return Err(solver_error(
                self.time,
                format!("{} became {}", self.plant.state_name(i), self.reached[i]),
            ));
        }
        self.state.copy_from_slice(&self.reached);
        self.step_size = Some(h);
        self.time = t_end;
        let arriving = &mut self.arriving;
        let evaluated = (self.solvers.as_ref())
            .is_some_and(|s| s.borrow_owner().eqn.last_point_into(&mut arriving.point));
        let finite = arriving.derivative.iter().all(|v| v.is_finite());
        if evaluated && finite {
            arriving.tau_ext.clear();
            arriving.tau_ext.extend_from_slice(tau_ext);
            let carried = self.carried.get_or_insert_with(CarriedStart::default);
            std::mem::swap(carried, arriving);
        } else {
            self.carried = None;
        }
        Ok(())
    }
}

fn build_problem(
    plant: &Arc<ArmPlant>,
    inputs: &Arc<HeldInputs>,
    x0: &[f64],
    t0: f64,
    rtol: f64,
    atol: f64,
) -> Result<Problem, PlantError> {
    let equations = ArmEquations::new(plant.clone(), inputs.clone(), x0.to_vec());
    let mut problem = OdeBuilder::<Mat>::new()
        .t0(t0)
        .rtol(rtol)
        .atol(vec![atol; x0.len()])
        .build_from_eqn(equations)
        .map_err(|e| solver_error(t0, e))?;
    problem.ode_options.max_number_timesteps = MAX_STEPS_PER_CALL;
    problem.ode_options.min_timestep = MIN_STEP;
    // Every call sets the solver's state, which factors a fresh Newton matrix, so the one a
    // step-size change would factor after a call's last step is never used; within a call, a
    // Newton iteration that fails to converge refactors it.
    problem.ode_options.threshold_to_update_jacobian = f64::INFINITY;
    Ok(problem)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integration::forearm_at_rest;

    /// Excitations of `m` muscles at call k, changing every call.
    fn excitations(m: usize, k: usize) -> Vec<f64> {
        (0..m)
            .map(|j| 0.3 + 0.25 * (0.02 * k as f64 + j as f64).sin())
            .collect()
    }

    /// A call starts from what the last one carried and evaluates nothing before its Newton
    /// iterations (counted: the Jacobian's own evaluations are not), with the external torques
    /// held from call to call and with torques that change every call (q̈ then made for the
    /// change). Both stay within the tolerances of a tight run.
    #[test]
    fn calls_start_from_the_carried_derivative() {
        let (plant, x0) = forearm_at_rest();
        let (n, m) = (plant.n_coordinates(), plant.n_muscles());
        let calls = 60;
        let run = |tolerance: f64, changing: bool| {
            let mut sim =
                ArmSimulation::new(plant.clone(), &x0, 0.0, tolerance, tolerance).unwrap();
            for k in 0..calls {
                let scale = if changing { 0.05 * k as f64 } else { 0.0 };
                let tau: Vec<f64> = (0..n).map(|c| scale * (c as f64 + 1.0)).collect();
                sim.advance_to((k + 1) as f64 * 1e-3, &excitations(m, k), &tau)
                    .unwrap();
            }
            let s = sim.statistics();
            (
                s.rhs_evaluations - s.newton_iterations,
                sim.state().to_vec(),
            )
        };
        let (held, held_state) = run(1e-6, false);
        let (changing, changing_state) = run(1e-6, true);
        assert!(
            held < calls / 10,
            "{held} evaluations besides the iterations"
        );
        assert!(
            changing < calls / 10,
            "{changing} evaluations besides the iterations"
        );
        for (state, tight) in [
            (held_state, run(1e-10, false).1),
            (changing_state, run(1e-10, true).1),
        ] {
            let q_error = (0..n)
                .map(|c| (state[c] - tight[c]).abs())
                .fold(0.0, f64::max);
            assert!(q_error < 1e-6, "angle error {q_error:e}");
        }
    }

    /// With external torques that change every call (each start then carried with q̈ made for
    /// the change, and the posture part re-taken within the run), a snapshot restored in place
    /// or through serde into a new simulation continues bit for bit.
    #[test]
    fn a_restore_continues_bit_for_bit_with_torques_changing_every_call() {
        let (plant, x0) = forearm_at_rest();
        let (n, m) = (plant.n_coordinates(), plant.n_muscles());
        let tau_at = |k: usize| -> Vec<f64> {
            (0..n)
                .map(|c| 0.4 * (0.7 * k as f64 + c as f64).sin())
                .collect()
        };
        let step = |sim: &mut ArmSimulation, k: usize| {
            sim.advance_to((k + 1) as f64 * 1e-3, &excitations(m, k), &tau_at(k))
                .unwrap();
            sim.state().iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        };
        let mut sim = ArmSimulation::new(plant.clone(), &x0, 0.0, 1e-6, 1e-6).unwrap();
        for k in 0..17 {
            step(&mut sim, k);
        }
        let saved = sim.snapshot();
        assert!(saved.carried.is_some());
        let first: Vec<_> = (17..60).map(|k| step(&mut sim, k)).collect();
        sim.restore(&saved).unwrap();
        let again: Vec<_> = (17..60).map(|k| step(&mut sim, k)).collect();
        assert_eq!(again, first, "restored in place");
        let text = serde_json::to_string(&saved).unwrap();
        let mut other = ArmSimulation::new(plant.clone(), &x0, 0.0, 1e-6, 1e-6).unwrap();
        other
            .restore(&serde_json::from_str(&text).unwrap())
            .unwrap();
        let other_run: Vec<_> = (17..60).map(|k| step(&mut other, k)).collect();
        assert_eq!(other_run, first, "restored through serde");
    }

    /// The kept evaluation of `outputs` changes nothing: runs that read the outputs after every
    /// step, or read them and then restore an earlier state, agree bit for bit with one that
    /// never reads them.
    #[test]
    fn reading_outputs_changes_no_bit() {
        let (plant, x0) = forearm_at_rest();
        let (n, m) = (plant.n_coordinates(), plant.n_muscles());
        let u_at = |k: usize| excitations(m, k);
        let tau = vec![0.0; n];
        let run = |read: bool, detour: bool| {
            let mut sim = ArmSimulation::new(plant.clone(), &x0, 0.0, 1e-6, 1e-6).unwrap();
            for k in 0..40 {
                let u = u_at(k);
                if detour && k == 20 {
                    let back = sim.snapshot();
                    sim.advance_to((k + 1) as f64 * 1e-3, &u_at(99), &tau)
                        .unwrap();
                    sim.outputs(&u, &tau).unwrap();
                    sim.restore(&back).unwrap();
                }
                sim.advance_to((k + 1) as f64 * 1e-3, &u, &tau).unwrap();
                if read {
                    sim.outputs(&u, &tau).unwrap();
                }
            }
            sim.state().iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        };
        let plain = run(false, false);
        assert_eq!(run(true, false), plain);
        assert_eq!(run(true, true), plain);
        assert_eq!(run(false, true), plain);
    }

    /// Outputs read with the next call's inputs (an importer that sets its inputs, reads an
    /// output, then steps; the first call starts from that evaluation, the later ones from what
    /// the last one carried): with external torques changing every call, the run is bit for bit
    /// the one that never read them.
    #[test]
    fn outputs_read_with_the_next_inputs_change_no_bit() {
        let (plant, x0) = forearm_at_rest();
        let (n, m) = (plant.n_coordinates(), plant.n_muscles());
        let u_at = |k: usize| excitations(m, k);
        let tau_at = |k: usize| -> Vec<f64> {
            (0..n)
                .map(|c| 0.5 * (0.3 * k as f64 + c as f64).cos())
                .collect()
        };
        let run = |read: bool| {
            let mut sim = ArmSimulation::new(plant.clone(), &x0, 0.0, 1e-6, 1e-6).unwrap();
            for k in 0..40 {
                let (u, tau) = (u_at(k), tau_at(k));
                if read {
                    sim.outputs(&u, &tau).unwrap();
                }
                sim.advance_to((k + 1) as f64 * 1e-3, &u, &tau).unwrap();
            }
            let origin = sim.snapshot().jacobian_origin.map(|o| {
                (o.state.iter().chain(&o.tau_ext))
                    .map(|v| v.to_bits())
                    .collect::<Vec<_>>()
            });
            let state = sim.state().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            (state, origin)
        };
        assert_eq!(run(true), run(false));
    }

    /// A snapshot taken while calls reuse a posture part of the Jacobian carries where it was
    /// taken: a simulation restored from it (in place, or a new one through serde) reuses the
    /// same one, calls the same posture parts after it and continues bit for bit; one restored
    /// without it takes a posture part of its own.
    #[test]
    fn a_restored_simulation_reuses_the_saved_posture_part() {
        let (plant, x0) = forearm_at_rest();
        let (n, m) = (plant.n_coordinates(), plant.n_muscles());
        let u_at = |k: usize| -> Vec<f64> {
            (0..m)
                .map(|j| 0.2 + 0.05 * (0.01 * k as f64 + j as f64).sin())
                .collect()
        };
        let tau = vec![0.0; n];
        let start = || ArmSimulation::new(plant.clone(), &x0, 0.0, 1e-6, 1e-6).unwrap();
        let reuses = |sim: &ArmSimulation| sim.snapshot().jacobian_origin.map(|o| o.reuses);
        // A call after which the next one reuses the posture part once more.
        let mut sim = start();
        let mut counts = Vec::new();
        for i in 1..=60 {
            sim.advance_to(i as f64 * 1e-3, &u_at(i), &tau).unwrap();
            counts.push(reuses(&sim));
        }
        let k = 1
            + (0..59)
                .find(|&i| {
                    counts[i].is_some_and(|r| r >= 1) && counts[i + 1] == counts[i].map(|r| r + 1)
                })
                .expect("no call reused a posture part twice");
        let mut sim = start();
        for i in 1..=k {
            sim.advance_to(i as f64 * 1e-3, &u_at(i), &tau).unwrap();
        }
        let saved = sim.snapshot();
        // Each call's state and the posture part it leaves for the next.
        let run = |sim: &mut ArmSimulation| -> Vec<(Vec<u64>, Option<JacobianOrigin>)> {
            (k + 1..=k + 40)
                .map(|i| {
                    sim.advance_to(i as f64 * 1e-3, &u_at(i), &tau).unwrap();
                    let bits = sim.state().iter().map(|v| v.to_bits()).collect();
                    (bits, sim.snapshot().jacobian_origin)
                })
                .collect()
        };
        let first = run(&mut sim);
        // The first call after the snapshot reuses the saved posture part, later ones take
        // new ones.
        assert_eq!(first[0].1.as_ref().map(|o| o.reuses), counts[k]);
        assert!(counts[k].is_some_and(|r| r >= 2));
        assert!(first
            .iter()
            .any(|(_, o)| o.as_ref().is_some_and(|o| o.reuses == 0)));
        sim.restore(&saved).unwrap();
        assert_eq!(run(&mut sim), first, "restored in place");
        let text = serde_json::to_string(&saved).unwrap();
        let mut other = ArmSimulation::new(plant.clone(), &x0, 0.0, 1e-4, 1e-4).unwrap();
        other
            .restore(&serde_json::from_str(&text).unwrap())
            .unwrap();
        assert_eq!(run(&mut other), first, "restored through serde");
        let forgotten = ArmSnapshot {
            jacobian_origin: None,
            ..saved.clone()
        };
        let mut forged = forgotten.clone();
        forged.jacobian_origin = first[0].1.clone().map(|mut o| {
            o.tau_ext[0] = f64::NAN;
            o
        });
        assert!(
            other.restore(&forged).is_err(),
            "a non-finite origin is refused"
        );
        let carried = saved.carried.clone().expect("calls carry their end");
        for (what, forge) in [
            (
                "a non-finite derivative",
                (|c: &mut CarriedStart| c.derivative[0] = f64::NAN) as fn(&mut CarriedStart),
            ),
            ("a point of another length", |c| c.point.truncate(3)),
            ("torques of another length", |c| c.tau_ext.push(0.0)),
            ("infinite torques", |c| c.tau_ext[0] = f64::INFINITY),
        ] {
            let mut bad = carried.clone();
            forge(&mut bad);
            let forged = ArmSnapshot {
                carried: Some(bad),
                ..saved.clone()
            };
            assert!(other.restore(&forged).is_err(), "{what} is refused");
        }
        other.restore(&forgotten).unwrap();
        let own = run(&mut other);
        assert_eq!(own[0].1.as_ref().map(|o| o.reuses), Some(0));
        assert_ne!(own[0].1, first[0].1);
    }

    #[test]
    fn simulation_is_send() {
        fn assert_send<T: Send>() {}
        assert_send::<ArmSimulation>();
        // What `Solvers` owns, for its `unsafe impl Send` (see `kept_esdirk_solver!`).
        assert_send::<Problem>();
    }
}
