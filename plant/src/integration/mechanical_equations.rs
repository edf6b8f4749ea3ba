//! The mechanical ODE of a [`SingleJointPlant`] as diffsol equations: the right-hand side of
//! the 2N + 2 states [α, ω, l_T, v_T], its exact Jacobian-vector product, and its Jacobian
//! written directly from one evaluation of the muscles (diffsol's closures would assemble it from
//! 2N + 2 products, each through a generic wrapper).
//!
//! The activations are exact within a call (see [`super::simulation`]), from the call's inputs
//! [u, q(t0), t0], which live in [`CallInputs`] rather than in diffsol's parameters: a solver
//! kept alive across calls borrows the problem, so its parameters cannot be set between calls.

use std::cell::{Cell, RefCell};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use diffsol::op::OpStatistics;
use diffsol::{
    ConstantOp, Matrix, NalgebraContext, NonLinearOp, NonLinearOpJacobian, OdeEquations,
    OdeEquationsRef, Op, UnitCallable, Vector, VectorCommon,
};

use super::{Mat, Vect};
use crate::models::single_joint::{MechanicalLinearisation, SingleJointPlant};

/// The inputs of the current call, [u_1 .. u_N, q_1(t0) .. q_N(t0), t0], shared with the
/// right-hand side. Relaxed atomics make them `Sync` at the cost of a plain load.
pub(crate) struct CallInputs {
    values: Vec<AtomicU64>,
    /// Counts the calls, so a cached linearisation knows the inputs it was made with.
    generation: AtomicU64,
}

impl CallInputs {
    pub(crate) fn new(muscles: usize) -> Self {
        Self {
            values: (0..2 * muscles + 1).map(|_| AtomicU64::new(0)).collect(),
            generation: AtomicU64::new(0),
        }
    }

    /// u_i, for i < N.
    pub(crate) fn excitation(&self, i: usize) -> f64 {
        self.get(i)
    }

    fn get(&self, i: usize) -> f64 {
        f64::from_bits(self.values[i].load(Ordering::Relaxed))
    }

    /// Sets [u, q(t0), t0] for a new call.
    pub(crate) fn set(&self, u: &[f64], q0: &[f64], t0: f64) {
        let n = u.len();
        for (i, v) in u.iter().chain(q0).enumerate() {
            self.values[i].store(v.to_bits(), Ordering::Relaxed);
        }
        self.values[2 * n].store(t0.to_bits(), Ordering::Relaxed);
        self.generation.fetch_add(1, Ordering::Relaxed);
    }

    /// q_i(t), exact for u held since t0.
    pub(crate) fn activation_at(&self, plant: &SingleJointPlant, t: f64, i: usize) -> f64 {
        let n = plant.muscle_count();
        plant.parameters().muscles[i].activation.exact_step(
            self.get(n + i),
            self.get(i),
            t - self.get(2 * n),
        )
    }
}

/// The muscles evaluated at the last point the Jacobian was asked for.
#[derive(Default)]
struct LinearisationCache {
    /// y, t and the inputs' generation of `point`.
    y: Vec<f64>,
    t: f64,
    generation: u64,
    valid: bool,
    point: MechanicalLinearisation,
}

/// Bitwise equality (a NaN key never matches an evaluation it did not produce).
fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

impl LinearisationCache {
    fn update(&mut self, plant: &SingleJointPlant, inputs: &CallInputs, y: &[f64], t: f64) {
        let generation = inputs.generation.load(Ordering::Relaxed);
        if self.valid
            && t.to_bits() == self.t.to_bits()
            && generation == self.generation
            && same_bits(&self.y, y)
        {
            return;
        }
        self.y.clear();
        self.y.extend_from_slice(y);
        self.t = t;
        self.generation = generation;
        self.valid = true;
        plant.linearise_mechanics(|i| inputs.activation_at(plant, t, i), y, &mut self.point);
    }
}

/// dy/dt = f(y, t) of the mechanical states.
pub(crate) struct MechanicalRhs {
    plant: Arc<SingleJointPlant>,
    inputs: Arc<CallInputs>,
    cache: RefCell<LinearisationCache>,
    calls: Cell<usize>,
    jacobian_products: Cell<usize>,
    matrix_evaluations: Cell<usize>,
    context: NalgebraContext,
}

square_op!(
    MechanicalRhs,
    op => &op.context,
    2 * op.plant.muscle_count() + 2,
    OpStatistics {
        number_of_calls: op.calls.get(),
        number_of_jac_muls: op.jacobian_products.get(),
        number_of_matrix_evals: op.matrix_evaluations.get(),
        number_of_jac_adj_muls: 0,
    }
);

impl NonLinearOp for MechanicalRhs {
    fn call_inplace(&self, x: &Vect, t: f64, y: &mut Vect) {
        self.calls.set(self.calls.get() + 1);
        let plant = &*self.plant;
        plant.mechanical_derivatives(
            |i| self.inputs.activation_at(plant, t, i),
            x.inner().as_slice(),
            y.inner_mut().as_mut_slice(),
        );
    }
}

impl NonLinearOpJacobian for MechanicalRhs {
    fn jac_mul_inplace(&self, x: &Vect, t: f64, v: &Vect, y: &mut Vect) {
        self.jacobian_products.set(self.jacobian_products.get() + 1);
        let mut cache = self.cache.borrow_mut();
        cache.update(&self.plant, &self.inputs, x.inner().as_slice(), t);
        self.plant.mechanical_jacobian_vector_product(
            &cache.point,
            |_| 0.0,
            v.inner().as_slice(),
            y.inner_mut().as_mut_slice(),
        );
    }

    fn jacobian_inplace(&self, x: &Vect, t: f64, y: &mut Mat) {
        self.matrix_evaluations
            .set(self.matrix_evaluations.get() + 1);
        let mut cache = self.cache.borrow_mut();
        cache.update(&self.plant, &self.inputs, x.inner().as_slice(), t);
        let matrix = y.inner_mut();
        matrix.fill(0.0);
        self.plant
            .mechanical_jacobian(&cache.point, |row, column, value| {
                matrix[(row, column)] = value
            });
    }
}

/// The initial mechanical state (diffsol asks for one; every call writes its own).
pub(crate) struct MechanicalInit {
    start: Vec<f64>,
    context: NalgebraContext,
}

square_op!(MechanicalInit, op => &op.context, op.start.len());

impl ConstantOp for MechanicalInit {
    fn call_inplace(&self, _t: f64, y: &mut Vect) {
        y.inner_mut().as_mut_slice().copy_from_slice(&self.start);
    }
}

/// The equations diffsol integrates: no mass matrix, roots, outputs or resets.
pub(crate) struct MechanicalEquations {
    rhs: MechanicalRhs,
    init: MechanicalInit,
}

impl MechanicalEquations {
    /// dy/dt at (y, t), by linearising there: the Jacobian asked for next at the same point
    /// (a restart's) then comes from the cache instead of a second evaluation of the muscles.
    pub(crate) fn derivatives_and_linearisation(&self, y: &[f64], t: f64, dy: &mut [f64]) {
        let rhs = &self.rhs;
        let mut cache = rhs.cache.borrow_mut();
        cache.update(&rhs.plant, &rhs.inputs, y, t);
        rhs.plant.mechanical_derivatives_from(&cache.point, y, dy);
    }

    /// The equations of `plant` starting from the mechanical part `start` of a state.
    pub(crate) fn new(
        plant: Arc<SingleJointPlant>,
        inputs: Arc<CallInputs>,
        start: Vec<f64>,
    ) -> Self {
        let context = NalgebraContext::default();
        Self {
            rhs: MechanicalRhs {
                plant,
                inputs,
                cache: RefCell::new(LinearisationCache::default()),
                calls: Cell::new(0),
                jacobian_products: Cell::new(0),
                matrix_evaluations: Cell::new(0),
                context,
            },
            init: MechanicalInit { start, context },
        }
    }
}

square_op!(
    MechanicalEquations,
    op => &op.rhs.context,
    op.rhs.nstates(),
    op.rhs.statistics()
);

impl<'a> OdeEquationsRef<'a> for MechanicalEquations {
    type Mass = UnitCallable<Mat>;
    type Rhs = &'a MechanicalRhs;
    type Root = UnitCallable<Mat>;
    type Init = &'a MechanicalInit;
    type Out = UnitCallable<Mat>;
    type Reset = UnitCallable<Mat>;
}

impl OdeEquations for MechanicalEquations {
    fn rhs(&self) -> &MechanicalRhs {
        &self.rhs
    }
    fn mass(&self) -> Option<UnitCallable<Mat>> {
        None
    }
    fn init(&self) -> &MechanicalInit {
        &self.init
    }
    fn set_params(&mut self, _p: &Vect) {}
    fn get_params(&self, _p: &mut Vect) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::elbow::{ElbowParameters, ElbowPlant};
    use diffsol::MatrixCommon;

    #[test]
    fn derivatives_from_the_linearisation_equal_the_right_hand_side_bit_for_bit() {
        let elbow = ElbowPlant::new(ElbowParameters::default()).unwrap();
        let plant = Arc::new(elbow.single_joint().clone());
        let n = plant.muscle_count();
        for (angle, omega, stretch) in [(0.05f64, -2.0, 0.0), (1.2, 0.7, 0.01), (3.1, 3.0, -0.002)]
        {
            let x = elbow.equilibrium_state(angle.clamp(0.2, 2.9)).unwrap();
            let inputs = Arc::new(CallInputs::new(n));
            inputs.set(&[0.3, 0.1], &x[..n], 0.0);
            let mut y = x[n..].to_vec();
            (y[0], y[1]) = (angle, omega);
            y[2] += stretch;
            let eqn = MechanicalEquations::new(plant.clone(), inputs.clone(), y.clone());
            let (mut from_point, mut direct) = (vec![0.0; y.len()], vec![0.0; y.len()]);
            eqn.derivatives_and_linearisation(&y, 0.003, &mut from_point);
            plant.mechanical_derivatives(
                |i| inputs.activation_at(&plant, 0.003, i),
                &y,
                &mut direct,
            );
            assert_eq!(
                from_point.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                direct.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                "at {y:?}"
            );
        }
    }

    #[test]
    fn the_direct_jacobian_equals_the_products_with_unit_vectors() {
        let elbow = ElbowPlant::new(ElbowParameters::default()).unwrap();
        let plant = Arc::new(elbow.single_joint().clone());
        let n = plant.muscle_count();
        let x = elbow.equilibrium_state(1.2).unwrap();
        let inputs = Arc::new(CallInputs::new(n));
        inputs.set(&[0.3, 0.1], &x[..n], 0.0);
        let mut y = x[n..].to_vec();
        y[1] = 0.7; // a moving joint, so that the velocity terms count
        y[n + 2] += 0.01;
        let eqn = MechanicalEquations::new(plant.clone(), inputs, y.clone());
        let dim = y.len();
        let yv = Vect::from_vec(y, NalgebraContext::default());
        let mut direct = Mat::zeros(dim, dim, NalgebraContext::default());
        eqn.rhs().jacobian_inplace(&yv, 0.004, &mut direct);
        for column in 0..dim {
            let mut e = Vect::zeros(dim, NalgebraContext::default());
            e.inner_mut()[column] = 1.0;
            let mut product = Vect::zeros(dim, NalgebraContext::default());
            eqn.rhs().jac_mul_inplace(&yv, 0.004, &e, &mut product);
            for row in 0..dim {
                let (a, b) = (direct.inner()[(row, column)], product.inner()[row]);
                assert!(
                    (a - b).abs() <= 1e-12 * b.abs().max(1.0),
                    "J[{row}][{column}]: direct {a}, product {b}"
                );
            }
        }
    }
}
