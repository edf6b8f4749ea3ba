//! The arm plant's ODE as diffsol equations: the right-hand side of x = [q, q̇, a, l_m] and its
//! Jacobian, assembled once per linearisation point and cached, so the products diffsol asks
//! for at that point are matrix-vector products.
//!
//! A call's Jacobian reuses the posture part ([`JacobianPosture`]: the forward differences of
//! the rigid dynamics and of the paths, about four fifths of a whole Jacobian's cost) of an
//! earlier call while the posture stays within [`POSTURE_SHIFT`] (and
//! [`TRANSLATION_SHIFT`]) of where it was taken, the speeds within [`SPEED_SHIFT`] (and
//! [`TRANSLATION_SPEED_SHIFT`]), for at most [`POSTURE_REUSES`] calls; the muscles' partials,
//! which carry the stiff fibre and activation dynamics, are always the call's own
//! ([`ArmPlant::jacobian_from_posture`]). Newton's iterations converge to the same tolerance
//! with either; a second Jacobian in one call (an iteration that failed to converge) is made
//! whole. Where the posture part was taken ([`JacobianOrigin`]) is part of a snapshot, so a
//! restored simulation takes the same one again. The evaluations reuse
//! their storage ([`ArmPlant::evaluate_into`]); the Newton systems are solved by
//! eliminating the muscles (`arm_lu`).
//!
//! The inputs held over a call (excitations u and external torques τ_ext) live in
//! [`HeldInputs`], shared with the right-hand side: a solver kept alive across calls borrows the
//! problem, so its parameters cannot be set between calls. An evaluation that fails (a posture
//! where the paths or the mass matrix break down) returns NaN, which makes the step fail, and
//! keeps its error for the simulation to report.

use std::cell::{Cell, RefCell};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use diffsol::op::OpStatistics;
use diffsol::{
    ConstantOp, Matrix, NalgebraContext, NonLinearOp, NonLinearOpJacobian, OdeEquations,
    OdeEquationsRef, Op, UnitCallable, Vector, VectorCommon,
};

use super::arm_simulation::CarriedStart;
use super::{Mat, Vect};
use crate::error::PlantError;
use crate::models::arm_plant::{ArmOutputs, ArmPlant, JacobianPosture};

/// [u_1 .. u_m, τ_ext,1 .. τ_ext,n] of the current call. Relaxed atomics make them `Sync`.
pub(crate) struct HeldInputs {
    values: Vec<AtomicU64>,
    muscles: usize,
    /// The time from which an evaluation computes the muscles' partials (the bits of an f64):
    /// the last stage of a call's last step, whose Newton iterates leave the evaluation the next
    /// call's Jacobian is taken at ([`ArmEquations::start_carried`]).
    partials_from: AtomicU64,
    /// Counts the calls, so a cached Jacobian knows the inputs it was made with.
    generation: AtomicU64,
}

impl HeldInputs {
    pub(crate) fn new(muscles: usize, coordinates: usize) -> Self {
        Self {
            values: (0..muscles + coordinates)
                .map(|_| AtomicU64::new(0))
                .collect(),
            muscles,
            partials_from: AtomicU64::new(f64::INFINITY.to_bits()),
            generation: AtomicU64::new(0),
        }
    }

    /// Evaluations at t >= `time` compute the muscles' partials.
    pub(crate) fn set_partials_from(&self, time: f64) {
        self.partials_from.store(time.to_bits(), Ordering::Relaxed);
    }

    fn partials_at(&self, t: f64) -> bool {
        t >= f64::from_bits(self.partials_from.load(Ordering::Relaxed))
    }

    pub(crate) fn set(&self, u: &[f64], tau_ext: &[f64]) {
        for (slot, v) in self.values.iter().zip(u.iter().chain(tau_ext)) {
            slot.store(v.to_bits(), Ordering::Relaxed);
        }
        self.generation.fetch_add(1, Ordering::Relaxed);
    }

    /// [u, τ_ext] into `buffer` (its storage reused); returns the split point.
    fn read_into(&self, buffer: &mut Vec<f64>) -> usize {
        buffer.clear();
        buffer.extend(
            self.values
                .iter()
                .map(|v| f64::from_bits(v.load(Ordering::Relaxed))),
        );
        self.muscles
    }
}

/// How far a rotational coordinate may move from where the posture part of the Jacobian was
/// taken before a call takes it anew [rad]. Newton's iterations stop at a tolerance, so how
/// stale the Jacobian is shows in the digits the tolerance leaves: arm26's exported plant at
/// rtol = atol = 1e-5 under the benchmark's excitations has a largest angle error against
/// OpenSim's tight run of 2.66e-6 rad with surrogate paths and 4.10e-6 with exact ones at
/// 0.01 and 0.02 rad, 2.74e-6 and 3.31e-6 at 0.005, and 7.77e-6 and 9.22e-6 at 0.04 (OpenSim's
/// own at accuracy 1e-5: 8.43e-6); 0.01 takes 3 % fewer instructions per step than 0.005.
/// (Measured with every call starting from a fresh evaluation; with the carried start of
/// [`ArmEquations::start_carried`] the errors at 0.01 are 3.52e-6 and 4.96e-6.)
pub(crate) const POSTURE_SHIFT: f64 = 0.01;
/// The same for a translational coordinate [m].
pub(crate) const TRANSLATION_SHIFT: f64 = 5e-4;
/// How far a rotational coordinate's speed may change [rad/s].
pub(crate) const SPEED_SHIFT: f64 = 1.0;
/// The same for a translational coordinate's speed [m/s].
pub(crate) const TRANSLATION_SPEED_SHIFT: f64 = 0.1;
/// The most calls that reuse one posture part.
pub(crate) const POSTURE_REUSES: u32 = 20;

/// Where the posture part of the Jacobian was taken (the state and the external torques: it
/// does not depend on the excitations), and the calls that have reused it since.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JacobianOrigin {
    pub state: Vec<f64>,
    pub tau_ext: Vec<f64>,
    pub reuses: u32,
}

/// The Jacobian at the last point it was asked for.
#[derive(Default)]
struct JacobianCache {
    y: Vec<f64>,
    generation: u64,
    valid: bool,
    /// Whether it was taken at a stand-in's point for `y` ([`StandIn`]): a fresh start at y
    /// in the same generation (a retry) takes its own.
    from_stand_in: bool,
    /// Column-major n_states x n_states (nalgebra's order).
    matrix: Vec<f64>,
    /// The posture part of the last Jacobian made whole, where it was taken.
    posture: JacobianPosture,
    origin: Option<JacobianOrigin>,
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// The plant's last evaluation: a Newton iterate's (rates and forces only, except at a call's
/// end, [`HeldInputs::set_partials_from`]) or a whole one (a step's start, or the Jacobian's
/// own), which the Jacobian asked for next at the same point reuses when it is whole; its
/// storage is reused by the next evaluation.
struct EvaluationCache {
    y: Vec<f64>,
    generation: u64,
    /// Whether `point` is the evaluation at (y, generation).
    valid: bool,
    /// Whether `point` has the muscles' partials (a Jacobian's evaluation), not only the rates
    /// and forces (a Newton iterate's).
    partials: bool,
    point: ArmOutputs,
    /// The held inputs [u, τ_ext] of the evaluation, read with it (the accelerations excepted
    /// while `stale_accelerations`).
    inputs: Vec<f64>,
    /// Whether `point`'s accelerations are for other external torques than `inputs` holds (a
    /// carried point kept for a call with other torques): a posture part taken there
    /// re-evaluates it first.
    stale_accelerations: bool,
}

impl EvaluationCache {
    fn new(plant: &ArmPlant) -> Self {
        Self {
            y: Vec::new(),
            generation: 0,
            valid: false,
            partials: false,
            point: plant.empty_outputs(),
            inputs: Vec::new(),
            stale_accelerations: false,
        }
    }

    /// Whether `point` is the whole evaluation (partials included) at (y, generation).
    fn is_whole_at(&self, y: &[f64], generation: u64) -> bool {
        self.valid && self.partials && self.generation == generation && same_bits(&self.y, y)
    }

    /// The evaluation at `y` with the held inputs into `point`: the whole one where
    /// `PARTIALS`, else the rates and forces only (a Newton iterate's).
    fn evaluate<const PARTIALS: bool>(
        &mut self,
        plant: &ArmPlant,
        inputs: &HeldInputs,
        y: &[f64],
    ) -> Result<(), PlantError> {
        let split = inputs.read_into(&mut self.inputs);
        let (u, tau) = self.inputs.split_at(split);
        self.valid = false;
        plant.evaluate_with::<PARTIALS>(y, u, tau, &mut self.point)?;
        self.keep(inputs, y, PARTIALS);
        Ok(())
    }

    /// The whole evaluation at `y` with external torques `tau_ext` and any excitations (zero:
    /// only the activation rates depend on them), kept with those inputs.
    fn evaluate_with_torques(
        &mut self,
        plant: &ArmPlant,
        y: &[f64],
        tau_ext: &[f64],
    ) -> Result<(), PlantError> {
        self.valid = false;
        self.inputs.clear();
        self.inputs.resize(plant.n_muscles(), 0.0);
        self.inputs.extend_from_slice(tau_ext);
        let (u, tau) = self.inputs.split_at(plant.n_muscles());
        plant.evaluate_with::<true>(y, u, tau, &mut self.point)?;
        self.y.clear();
        self.y.extend_from_slice(y);
        self.partials = true;
        self.stale_accelerations = false;
        self.valid = true;
        Ok(())
    }

    /// Marks `point` as the evaluation at `y` with the inputs of this generation (already in
    /// `inputs`).
    fn keep(&mut self, inputs: &HeldInputs, y: &[f64], partials: bool) {
        self.stale_accelerations = false;
        self.y.clear();
        self.y.extend_from_slice(y);
        self.generation = inputs.generation.load(Ordering::Relaxed);
        self.valid = true;
        self.partials = partials;
    }
}

/// A call's start from a carried derivative ([`ArmEquations::start_carried`]): the Jacobian
/// asked for at `state` in generation `generation` is taken at `point`, the last evaluation's
/// state, where `active`.
#[derive(Default)]
struct StandIn {
    active: bool,
    generation: u64,
    state: Vec<f64>,
    point: Vec<f64>,
}

/// dx/dt = f(x) with the call's inputs.
pub(crate) struct ArmRhs {
    plant: Arc<ArmPlant>,
    inputs: Arc<HeldInputs>,
    cache: RefCell<JacobianCache>,
    /// Per coordinate: how far it and its speed may move while the posture part is reused.
    posture_shifts: Vec<(f64, f64)>,
    last: RefCell<EvaluationCache>,
    stand_in: RefCell<StandIn>,
    /// The first error of an evaluation since the last `take_error`.
    error: RefCell<Option<PlantError>>,
    calls: Cell<usize>,
    jacobian_products: Cell<usize>,
    matrix_evaluations: Cell<usize>,
    context: NalgebraContext,
}

square_op!(
    ArmRhs,
    op => &op.context,
    op.plant.n_states(),
    OpStatistics {
        number_of_calls: op.calls.get(),
        number_of_jac_muls: op.jacobian_products.get(),
        number_of_matrix_evals: op.matrix_evaluations.get(),
        number_of_jac_adj_muls: 0,
    }
);

impl ArmRhs {
    /// ẋ at x into `out` from the evaluation there (whole where `PARTIALS`), kept for a
    /// Jacobian at x; on error `out` is NaN and the error kept.
    fn rate<const PARTIALS: bool>(&self, x: &[f64], out: &mut [f64]) {
        self.calls.set(self.calls.get() + 1);
        let mut last = self.last.borrow_mut();
        match last.evaluate::<PARTIALS>(&self.plant, &self.inputs, x) {
            Ok(()) => self.plant.derivatives_from(&last.point, x, out),
            Err(e) => {
                out.fill(f64::NAN);
                self.keep_error(e);
            }
        }
    }

    fn keep_error(&self, e: PlantError) {
        self.error.borrow_mut().get_or_insert(e);
    }

    /// Whether the posture part taken at `origin` may serve the Jacobian at `y`.
    fn posture_holds(&self, origin: &JacobianOrigin, y: &[f64]) -> bool {
        let n = self.posture_shifts.len();
        let moved = |i: usize, limit: f64| (y[i] - origin.state[i]).abs() > limit;
        origin.reuses < POSTURE_REUSES
            && self
                .posture_shifts
                .iter()
                .enumerate()
                .all(|(c, &(position, speed))| !moved(c, position) && !moved(n + c, speed))
    }

    fn update_jacobian(&self, y: &[f64]) {
        let generation = self.inputs.generation.load(Ordering::Relaxed);
        let stand_in = self.stand_in.borrow();
        let standing_in =
            stand_in.active && stand_in.generation == generation && same_bits(&stand_in.state, y);
        let mut cache = self.cache.borrow_mut();
        let cache = &mut *cache;
        if cache.valid
            && cache.generation == generation
            && same_bits(&cache.y, y)
            && cache.from_stand_in == standing_in
        {
            return;
        }
        // A call's first Jacobian may reuse the posture part; a second one in the same call
        // (a Newton iteration that failed to converge) is made whole.
        let first_of_call = cache.generation != generation;
        let n = self.plant.n_states();
        cache.y.clear();
        cache.y.extend_from_slice(y);
        cache.generation = generation;
        cache.valid = true;
        cache.from_stand_in = standing_in;
        cache.matrix.clear();
        cache.matrix.resize(n * n, 0.0);
        let y = if standing_in { &stand_in.point[..] } else { y };
        let mut last = self.last.borrow_mut();
        let last = &mut *last;
        let mut result = Ok(());
        if !last.is_whole_at(y, generation) {
            result = last.evaluate::<true>(&self.plant, &self.inputs, y);
        }
        let reuse = (cache.origin.as_ref())
            .is_some_and(|origin| first_of_call && self.posture_holds(origin, y));
        if result.is_ok() && !reuse && last.stale_accelerations {
            // The posture part's differences start from q̈ at y with the held torques.
            result = last.evaluate::<true>(&self.plant, &self.inputs, y);
        }
        let tau = &last.inputs[self.plant.n_muscles()..];
        let result = result.and_then(|()| {
            match cache.origin.as_mut() {
                Some(origin) if reuse => {
                    origin.reuses += 1;
                }
                _ => {
                    // The old origin's storage, dropped if the posture part fails.
                    let mut origin = cache.origin.take().unwrap_or(JacobianOrigin {
                        state: Vec::new(),
                        tau_ext: Vec::new(),
                        reuses: 0,
                    });
                    self.plant
                        .jacobian_posture_into(&last.point, y, tau, &mut cache.posture)?;
                    origin.state.clear();
                    origin.state.extend_from_slice(y);
                    origin.tau_ext.clear();
                    origin.tau_ext.extend_from_slice(tau);
                    origin.reuses = 0;
                    cache.origin = Some(origin);
                }
            }
            let matrix = &mut cache.matrix;
            self.plant
                .jacobian_from_posture(&last.point, &cache.posture, |r, c, v| {
                    matrix[c * n + r] = v
                });
            Ok(())
        });
        if let Err(e) = result {
            cache.matrix.fill(f64::NAN);
            self.keep_error(e);
        }
    }
}

impl NonLinearOp for ArmRhs {
    fn call_inplace(&self, x: &Vect, t: f64, y: &mut Vect) {
        // A Newton iterate's evaluation: the rates and forces, and the partials only at the
        // call's end, which the next call's Jacobian reads.
        let (x, y) = (x.inner().as_slice(), y.inner_mut().as_mut_slice());
        if self.inputs.partials_at(t) {
            self.rate::<true>(x, y);
        } else {
            self.rate::<false>(x, y);
        }
    }
}

impl NonLinearOpJacobian for ArmRhs {
    fn jac_mul_inplace(&self, x: &Vect, _t: f64, v: &Vect, y: &mut Vect) {
        self.jacobian_products.set(self.jacobian_products.get() + 1);
        self.update_jacobian(x.inner().as_slice());
        let cache = self.cache.borrow();
        let n = self.plant.n_states();
        let (v, y) = (v.inner().as_slice(), y.inner_mut().as_mut_slice());
        y.fill(0.0);
        for (column, &vc) in cache.matrix.chunks_exact(n).zip(v) {
            for (out, a) in y.iter_mut().zip(column) {
                *out += a * vc;
            }
        }
    }

    fn jacobian_inplace(&self, x: &Vect, _t: f64, y: &mut Mat) {
        self.matrix_evaluations
            .set(self.matrix_evaluations.get() + 1);
        self.update_jacobian(x.inner().as_slice());
        let cache = self.cache.borrow();
        y.inner_mut().copy_from_slice(&cache.matrix);
    }
}

/// The initial state (diffsol asks for one; every call writes its own).
pub(crate) struct ArmInit {
    start: Vec<f64>,
    context: NalgebraContext,
}

square_op!(ArmInit, op => &op.context, op.start.len());

impl ConstantOp for ArmInit {
    fn call_inplace(&self, _t: f64, y: &mut Vect) {
        y.inner_mut().as_mut_slice().copy_from_slice(&self.start);
    }
}

/// The equations diffsol integrates: no mass matrix, roots, outputs or resets.
pub(crate) struct ArmEquations {
    rhs: ArmRhs,
    init: ArmInit,
}

impl ArmEquations {
    pub(crate) fn new(plant: Arc<ArmPlant>, inputs: Arc<HeldInputs>, start: Vec<f64>) -> Self {
        let context = NalgebraContext::default();
        let posture_shifts = (0..plant.n_coordinates())
            .map(|c| {
                if plant.dynamics().is_translation(c) {
                    (TRANSLATION_SHIFT, TRANSLATION_SPEED_SHIFT)
                } else {
                    (POSTURE_SHIFT, SPEED_SHIFT)
                }
            })
            .collect();
        Self {
            rhs: ArmRhs {
                last: RefCell::new(EvaluationCache::new(&plant)),
                stand_in: RefCell::new(StandIn::default()),
                plant,
                inputs,
                cache: RefCell::new(JacobianCache::default()),
                posture_shifts,
                error: RefCell::new(None),
                calls: Cell::new(0),
                jacobian_products: Cell::new(0),
                matrix_evaluations: Cell::new(0),
                context,
            },
            init: ArmInit { start, context },
        }
    }

    /// ẋ into `dx` from `point`, an evaluation at x with the current inputs, which becomes the
    /// evaluation the right-hand side keeps (as if it had made it at x); `point` gets the
    /// storage of the one it kept before (exchanged, not copied).
    pub(crate) fn start_from(&self, x: &[f64], point: &mut ArmOutputs, dx: &mut [f64]) {
        self.rhs.stand_in.borrow_mut().active = false;
        self.rhs.plant.derivatives_from(point, x, dx);
        let mut last = self.rhs.last.borrow_mut();
        std::mem::swap(&mut last.point, point);
        // The inputs it was made with, which the Jacobian at x reads (τ_ext).
        self.rhs.inputs.read_into(&mut last.inputs);
        last.keep(&self.rhs.inputs, x, true);
    }

    /// ẋ into `dx` from the whole evaluation at x with the held inputs, kept for the Jacobian
    /// that the step's start asks for next; on error `dx` is NaN and the error kept.
    pub(crate) fn start_at(&self, x: &[f64], dx: &mut [f64]) {
        self.rhs.stand_in.borrow_mut().active = false;
        self.rhs.rate::<true>(x, dx);
    }

    /// ẋ into `dx` from `carried` ([`CarriedStart`]: the last call's final stage derivative,
    /// with its external torques) with the activation rates made for the held excitations at x
    /// and, where the held external torques differ from the carried ones by Δτ, q̈ + M(q)⁻¹ Δτ;
    /// the Jacobian diffsol asks for at x next is taken at the carried point, the last
    /// evaluation's state, whose evaluation (re-made with the carried torques if another
    /// replaced it, as after a failed call or a refused restore) gets the partials and the activation rates for the held
    /// excitations (its q̈, for the carried torques, is re-made with the held ones if a posture
    /// part is taken there). On error `dx` is NaN and the error kept.
    pub(crate) fn start_carried(&self, x: &[f64], carried: &CarriedStart, dx: &mut [f64]) {
        let rhs = &self.rhs;
        let (plant, inputs) = (&rhs.plant, &rhs.inputs);
        let generation = inputs.generation.load(Ordering::Relaxed);
        let mut last = rhs.last.borrow_mut();
        let last = &mut *last;
        let (n, m) = (plant.n_coordinates(), plant.n_muscles());
        let same_torques = last.inputs.len() == m + carried.tau_ext.len()
            && same_bits(&last.inputs[m..], &carried.tau_ext);
        let mut result = Ok(());
        let reusable = last.valid && !last.stale_accelerations && same_torques;
        if !(reusable && same_bits(&last.y, &carried.point)) {
            rhs.calls.set(rhs.calls.get() + 1);
            result = last.evaluate_with_torques(plant, &carried.point, &carried.tau_ext);
        }
        let split = inputs.read_into(&mut last.inputs);
        dx.copy_from_slice(&carried.derivative);
        // External torques other than the carried ones: q̈ at x made for them. The point's
        // accelerations, which only a posture part taken there reads, are re-made if it is.
        let (_, tau) = last.inputs.split_at(split);
        let torques_changed = !same_bits(tau, &carried.tau_ext);
        if result.is_ok() && torques_changed {
            let qdd = &mut dx[n..2 * n];
            result = plant.add_torque_response(&x[..n], tau, &carried.tau_ext, qdd);
        }
        if let Err(e) = result {
            last.valid = false;
            dx.fill(f64::NAN);
            rhs.keep_error(e);
            return;
        }
        let u = &last.inputs[..split];
        // The muscles' values are the same bits with or without partials, and so is the point.
        if last.partials {
            plant.activation_rates_into(&carried.point, u, &mut last.point);
        } else {
            plant.complete_partials(&carried.point, u, &mut last.point);
        }
        last.keep(inputs, &carried.point, true);
        last.stale_accelerations = torques_changed;
        let u = &last.inputs[..split];
        for (j, muscle) in plant.muscles().iter().enumerate() {
            dx[2 * n + j] = muscle.activation_rate(u[j], x[2 * n + j]).0;
        }
        let mut stand_in = rhs.stand_in.borrow_mut();
        stand_in.active = true;
        stand_in.generation = generation;
        stand_in.state.clear();
        stand_in.state.extend_from_slice(x);
        stand_in.point.clear();
        stand_in.point.extend_from_slice(&carried.point);
    }

    /// Evaluates at x with external torques `tau_ext` (whole, any excitations), as the last
    /// evaluation: the carried point of a restored snapshot, which its next call's start then
    /// makes for its excitations.
    pub(crate) fn evaluate_at(&self, x: &[f64], tau_ext: &[f64]) -> Result<(), PlantError> {
        let mut last = self.rhs.last.borrow_mut();
        last.evaluate_with_torques(&self.rhs.plant, x, tau_ext)
    }

    /// The state of the last evaluation into `point`, if it holds one.
    pub(crate) fn last_point_into(&self, point: &mut Vec<f64>) -> bool {
        let last = self.rhs.last.borrow();
        point.clear();
        point.extend_from_slice(&last.y);
        last.valid
    }

    /// Where the posture part of the Jacobian the next call may reuse was taken.
    pub(crate) fn jacobian_origin(&self) -> Option<JacobianOrigin> {
        self.rhs.cache.borrow().origin.clone()
    }

    /// Takes the posture part at `origin` again (or none), as the run that saved it had it;
    /// on error the kept one stays.
    pub(crate) fn restore_jacobian_origin(
        &self,
        origin: Option<&JacobianOrigin>,
    ) -> Result<(), PlantError> {
        let mut posture = JacobianPosture::default();
        if let Some(origin) = origin {
            let plant = &self.rhs.plant;
            // Only the activation rates depend on the excitations, and the posture part does
            // not read them.
            let excitations = vec![0.0; plant.n_muscles()];
            let point = plant.evaluate(&origin.state, &excitations, &origin.tau_ext)?;
            plant.jacobian_posture_into(&point, &origin.state, &origin.tau_ext, &mut posture)?;
        }
        let mut cache = self.rhs.cache.borrow_mut();
        cache.valid = false;
        cache.posture = posture;
        cache.origin = origin.cloned();
        Ok(())
    }

    /// The first evaluation error since the last call, if any.
    pub(crate) fn take_error(&self) -> Option<PlantError> {
        self.rhs.error.borrow_mut().take()
    }
}

square_op!(
    ArmEquations,
    op => &op.rhs.context,
    op.rhs.nstates(),
    op.rhs.statistics()
);

impl<'a> OdeEquationsRef<'a> for ArmEquations {
    type Mass = UnitCallable<Mat>;
    type Rhs = &'a ArmRhs;
    type Root = UnitCallable<Mat>;
    type Init = &'a ArmInit;
    type Out = UnitCallable<Mat>;
    type Reset = UnitCallable<Mat>;
}

impl OdeEquations for ArmEquations {
    fn rhs(&self) -> &ArmRhs {
        &self.rhs
    }
    fn mass(&self) -> Option<UnitCallable<Mat>> {
        None
    }
    fn init(&self) -> &ArmInit {
        &self.init
    }
    fn set_params(&mut self, _p: &Vect) {}
    fn get_params(&self, _p: &mut Vect) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use diffsol::MatrixCommon;

    fn jacobian_at(equations: &ArmEquations, x: &[f64]) -> Vec<f64> {
        let n = x.len();
        let mut matrix = Mat::zeros(n, n, NalgebraContext::default());
        let state = Vect::from_vec(x.to_vec(), NalgebraContext::default());
        equations.rhs().jacobian_inplace(&state, 0.0, &mut matrix);
        matrix.inner().as_slice().to_vec()
    }

    /// A call that starts from a carried derivative takes its Jacobian at the carried point; a
    /// fresh start at the same state in the same call (the retry after a failed attempt) takes
    /// its own at the state, not the stand-in's.
    #[test]
    fn a_fresh_start_after_a_carried_one_takes_its_own_jacobian() {
        let (plant, x) = crate::integration::forearm_at_rest();
        let (n, m) = (plant.n_coordinates(), plant.n_muscles());
        // A nearby point, as a Newton iterate of the last stage is.
        let mut point = x.clone();
        point[0] += 1e-3;
        point[2 * n] += 1e-3;
        let (u, tau) = (vec![0.3; m], vec![0.0; n]);
        let inputs = Arc::new(HeldInputs::new(m, n));
        inputs.set(&u, &tau);
        let carried = CarriedStart {
            derivative: vec![0.0; x.len()],
            point: point.clone(),
            tau_ext: tau.clone(),
        };
        let equations = ArmEquations::new(plant.clone(), inputs.clone(), x.clone());
        equations.evaluate_at(&point, &tau).unwrap();
        let mut dx = vec![0.0; x.len()];
        equations.start_carried(&x, &carried, &mut dx);
        let at_point = jacobian_at(&equations, &x);
        equations.start_at(&x, &mut dx);
        let at_state = jacobian_at(&equations, &x);
        // The same Jacobians from equations that never stood in.
        let fresh = |y: &[f64]| {
            let other = ArmEquations::new(plant.clone(), inputs.clone(), x.clone());
            other.start_at(y, &mut vec![0.0; x.len()]);
            jacobian_at(&other, y)
        };
        assert_eq!(at_state, fresh(&x));
        assert_ne!(at_point, at_state);
        assert!(equations.take_error().is_none());
    }
}
