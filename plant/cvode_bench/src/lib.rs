//! The elbow's diffsol BDF ([`plant::elbow::ElbowSimulation`]) against SUNDIALS CVODE on the
//! same right-hand side, driven the way a co-simulation FMU is: 1 ms communication steps,
//! excitations held over each step and changing at every one, one integrator kept alive
//! across all steps.
//!
//! CVODE (BDF, Newton, dense direct solver, exact Jacobian) calls the plant's Rust functions
//! through `extern "C"` callbacks ([`cvode`], a small C shim in `csrc/`). It integrates either
//! formulation of the same ODE:
//!
//! - [`MechanicalElbow`], 6 states: exactly what `ElbowSimulation` hands diffsol, the mechanical
//!   states [α, ω, l_T_f, l_T_e, v_T_f, v_T_e] with the activations q(t) in closed form over
//!   each step ([`plant::simulation`]'s "exact activations"). The like-for-like comparison.
//! - [`FullElbow`], 8 states: the plain x' = f(x, u) of [`ElbowPlant::derivatives`], activations
//!   included, as a generic FMU wrapping would integrate it.
//!
//! Without SUNDIALS (`cfg(no_sundials)`, set by build.rs) only the problem definitions build.

use plant::elbow::{ElbowParameters, ElbowPlant, ElbowSimulation, ANGLE};
use plant::simulation::{Integrator, IntegratorStatistics, TENDON_VELOCITY_ATOL_FACTOR};
use plant::single_joint::{MechanicalLinearisation, SingleJointPlant};

#[cfg(not(no_sundials))]
pub mod cvode;

/// The communication step [s].
pub const STEP: f64 = 1e-3;
/// Communication steps per run (a 2 s movement).
pub const STEPS: usize = 2000;
/// The initial state: the elbow at rest at this angle with zero activation [rad].
pub const START_ANGLE: f64 = 0.5;

#[path = "../../benches/common/excitations.rs"]
mod inputs;

/// The excitations of `plant/benches/elbow.rs` (its generator, `inputs::excitations`, for the
/// flexor and the extensor): alternating bursts at 1 Hz plus a per-step jitter, so the inputs
/// change at every step.
pub fn excitations(steps: usize) -> Vec<[f64; 2]> {
    inputs::excitations(steps, STEP, 2)
        .iter()
        .map(|u| [u[0], u[1]])
        .collect()
}

/// The default elbow and its initial state.
pub fn elbow() -> (ElbowPlant, [f64; 8]) {
    let plant = ElbowPlant::new(ElbowParameters::default()).expect("default elbow");
    let x0 = plant
        .equilibrium_state(START_ANGLE)
        .expect("static state at the start angle");
    (plant, x0)
}

/// The absolute tolerances ElbowSimulation uses for [α, ω, l_T_f, l_T_e, v_T_f, v_T_e].
pub fn mechanical_atol(atol: f64) -> [f64; 6] {
    let v = atol * TENDON_VELOCITY_ATOL_FACTOR;
    [atol, atol, atol, atol, v, v]
}

/// The same for the 8-state x: the activations get `atol`.
pub fn full_atol(atol: f64) -> [f64; 8] {
    let m = mechanical_atol(atol);
    [atol, atol, m[0], m[1], m[2], m[3], m[4], m[5]]
}

/// An ODE y' = f(t, y) with its dense Jacobian, as CVODE's callbacks see it.
pub trait CvodeProblem {
    fn dimension(&self) -> usize;
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]);
    /// ∂f/∂y, column-major (`jac[i + j n]` = ∂f_i/∂y_j), zeroed on entry.
    fn jacobian(&mut self, t: f64, y: &[f64], jac: &mut [f64]);
}

/// The 8-state elbow x' = f(x) + g(x) u with u held ([`ElbowPlant::derivatives`]).
pub struct FullElbow {
    plant: ElbowPlant,
    /// The excitations held over the current step.
    pub inputs: [f64; 2],
    point: MechanicalLinearisation,
}

impl FullElbow {
    pub fn new(plant: ElbowPlant) -> Self {
        Self {
            plant,
            inputs: [0.0; 2],
            point: MechanicalLinearisation::default(),
        }
    }
}

impl CvodeProblem for FullElbow {
    fn dimension(&self) -> usize {
        8
    }

    fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) {
        let x: &[f64; 8] = y.try_into().expect("8 states");
        let dx: &mut [f64; 8] = dy.try_into().expect("8 derivatives");
        self.plant.derivatives(x, self.inputs, dx);
    }

    /// [`ElbowPlant::jacobian`], with the muscles evaluated once for all 8 columns (as the
    /// diffsol side does through its linearisation cache) instead of once per column.
    fn jacobian(&mut self, _t: f64, y: &[f64], jac: &mut [f64]) {
        let sj = self.plant.single_joint();
        sj.linearise_mechanics(|i| y[i], &y[2..], &mut self.point);
        let muscles = &sj.parameters().muscles;
        let mut v = [0.0; 8];
        for (j, column) in jac.chunks_exact_mut(8).enumerate() {
            v[j] = 1.0;
            for i in 0..2 {
                column[i] = muscles[i]
                    .activation
                    .d_derivative_d_activation(self.inputs[i])
                    * v[i];
            }
            sj.mechanical_jacobian_vector_product(&self.point, |i| v[i], &v[2..], &mut column[2..]);
            v[j] = 0.0;
        }
    }
}

/// The 6 mechanical states with the activations exact over the step, as in ElbowSimulation:
/// q_i(t) = exact_step(q_i(t0), u_i, t - t0).
pub struct MechanicalElbow {
    plant: SingleJointPlant,
    /// The excitations held over the current step.
    pub inputs: [f64; 2],
    /// q(t0), the activations at the start of the current step.
    pub start_activations: [f64; 2],
    /// t0, the start of the current step [s].
    pub start_time: f64,
    point: MechanicalLinearisation,
}

impl MechanicalElbow {
    pub fn new(plant: &ElbowPlant) -> Self {
        Self {
            plant: plant.single_joint().clone(),
            inputs: [0.0; 2],
            start_activations: [0.0; 2],
            start_time: 0.0,
            point: MechanicalLinearisation::default(),
        }
    }

    /// q_i(t) within the current step.
    pub fn activation(&self, i: usize, t: f64) -> f64 {
        self.plant.parameters().muscles[i].activation.exact_step(
            self.start_activations[i],
            self.inputs[i],
            t - self.start_time,
        )
    }
}

impl CvodeProblem for MechanicalElbow {
    fn dimension(&self) -> usize {
        6
    }

    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) {
        self.plant
            .mechanical_derivatives(|i| self.activation(i, t), y, dy);
    }

    fn jacobian(&mut self, t: f64, y: &[f64], jac: &mut [f64]) {
        let mut point = std::mem::take(&mut self.point);
        self.plant
            .linearise_mechanics(|i| self.activation(i, t), y, &mut point);
        let mut v = [0.0; 6];
        for (j, column) in jac.chunks_exact_mut(6).enumerate() {
            v[j] = 1.0;
            self.plant
                .mechanical_jacobian_vector_product(&point, |_| 0.0, &v, column);
            v[j] = 0.0;
        }
        self.point = point;
    }
}

/// Work counters of one run, for either solver.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Work {
    pub steps: u64,
    pub rhs_evaluations: u64,
    pub jacobian_evaluations: u64,
    pub linear_solver_setups: u64,
    pub newton_iterations: u64,
    pub error_test_failures: u64,
}

impl From<IntegratorStatistics> for Work {
    /// The plant writes each Jacobian directly (`IntegratorStatistics::jacobian_evaluations`).
    fn from(s: IntegratorStatistics) -> Self {
        Self {
            steps: s.steps as u64,
            rhs_evaluations: s.rhs_evaluations as u64,
            jacobian_evaluations: s.jacobian_evaluations as u64,
            linear_solver_setups: s.jacobian_setups as u64,
            newton_iterations: s.newton_iterations as u64,
            error_test_failures: s.error_test_failures as u64,
        }
    }
}

/// One integrator doing the co-simulation steps.
pub trait Stepper {
    /// Integrates to `t_end` with `inputs` held (one doStep).
    fn advance_to(&mut self, t_end: f64, inputs: [f64; 2]) -> Result<(), String>;
    /// x = [q_f, q_e, α, ω, l_T_f, l_T_e, v_T_f, v_T_e] now.
    fn state(&self) -> [f64; 8];
    fn work(&self) -> Work;
}

/// This project's integrator: ElbowSimulation with BDF and its default history policy.
pub struct DiffsolBdf(pub ElbowSimulation);

impl DiffsolBdf {
    pub fn new(rtol: f64, atol: f64) -> Result<Self, String> {
        Self::with_integrator(Integrator::Bdf, rtol, atol)
    }

    /// ElbowSimulation with another of its integrators (ESDIRK34 is the FMU's default).
    pub fn with_integrator(integrator: Integrator, rtol: f64, atol: f64) -> Result<Self, String> {
        let (plant, x0) = elbow();
        let mut sim = ElbowSimulation::new(plant.parameters().clone(), x0, 0.0, rtol, atol)
            .map_err(|e| e.to_string())?;
        sim.set_integrator(integrator);
        Ok(Self(sim))
    }
}

impl Stepper for DiffsolBdf {
    fn advance_to(&mut self, t_end: f64, inputs: [f64; 2]) -> Result<(), String> {
        self.0.advance_to(t_end, inputs).map_err(|e| e.to_string())
    }

    fn state(&self) -> [f64; 8] {
        self.0.state()
    }

    fn work(&self) -> Work {
        self.0.statistics().into()
    }
}

/// Runs all `inputs` from t = 0, calling `on_step(k, seconds)` with each doStep's wall time;
/// returns α at every communication point.
pub fn run(
    stepper: &mut dyn Stepper,
    inputs: &[[f64; 2]],
    mut on_step: impl FnMut(usize, f64),
) -> Result<Vec<f64>, String> {
    let mut angles = Vec::with_capacity(inputs.len());
    for (k, u) in inputs.iter().enumerate() {
        let start = std::time::Instant::now();
        stepper.advance_to((k + 1) as f64 * STEP, *u)?;
        on_step(k, start.elapsed().as_secs_f64());
        angles.push(stepper.state()[ANGLE]);
    }
    Ok(angles)
}

/// max_k |a_k - b_k|.
pub fn max_difference(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_jacobian_is_the_plants() {
        let (plant, x0) = elbow();
        let mut x = x0;
        x[0] = 0.3;
        x[1] = 0.1;
        x[3] = 0.7;
        x[6] = 1e-3;
        let u = [0.4, 0.2];
        let mut problem = FullElbow::new(plant.clone());
        problem.inputs = u;
        let mut jac = [0.0; 64];
        problem.jacobian(0.0, &x, &mut jac);
        let expected = plant.jacobian(&x, u);
        for j in 0..8 {
            for i in 0..8 {
                let e = expected[(i, j)];
                assert!(
                    (jac[i + 8 * j] - e).abs() <= 1e-12 * (1.0 + e.abs()),
                    "J[{i},{j}] = {} vs {e}",
                    jac[i + 8 * j]
                );
            }
        }
        let mut dx = [0.0; 8];
        problem.rhs(0.0, &x, &mut dx);
        let mut expected = [0.0; 8];
        plant.derivatives(&x, u, &mut expected);
        assert_eq!(dx, expected);
    }

    /// With q(t) exact, the mechanical problem's f and J are the mechanical rows and columns of
    /// the 8-state ones at x = [q(t), y].
    #[test]
    fn mechanical_problem_is_the_full_one_with_exact_activations() {
        let (plant, x0) = elbow();
        let mut problem = MechanicalElbow::new(&plant);
        problem.inputs = [0.5, 0.1];
        problem.start_activations = [0.2, 0.3];
        problem.start_time = 0.010;
        let t = 0.0104;
        let mut x = x0;
        x[3] = -0.4;
        x[7] = -2e-3;
        x[0] = problem.activation(0, t);
        x[1] = problem.activation(1, t);
        let y = &x[2..];
        let mut dy = [0.0; 6];
        problem.rhs(t, y, &mut dy);
        let mut dx = [0.0; 8];
        plant.derivatives(&x, problem.inputs, &mut dx);
        assert_eq!(&dx[2..], &dy[..]);
        let mut jac = [0.0; 36];
        problem.jacobian(t, y, &mut jac);
        let full = plant.jacobian(&x, problem.inputs);
        for j in 0..6 {
            for i in 0..6 {
                let e = full[(i + 2, j + 2)];
                assert!((jac[i + 6 * j] - e).abs() <= 1e-12 * (1.0 + e.abs()));
            }
        }
        // And the closed form solves eq. (4) with the inputs held.
        let h = 1e-7;
        let dq = (problem.activation(0, t + h) - problem.activation(0, t - h)) / (2.0 * h);
        assert!((dq - dx[0]).abs() < 1e-5 * (1.0 + dx[0].abs()));
    }

    #[test]
    fn excitations_change_every_step_and_stay_in_range() {
        let u = excitations(STEPS);
        assert_eq!(u.len(), STEPS);
        assert!(u.windows(2).all(|w| w[0] != w[1]));
        assert!(u.iter().flatten().all(|v| (0.0..=1.0).contains(v)));
    }

    #[cfg(no_sundials)]
    #[test]
    fn cvode_comparison_skipped_without_sundials() {
        eprintln!(
            "skipped: SUNDIALS CVODE not found, install libsundials-dev (apt) to check the \
             CVODE wrapper against diffsol"
        );
    }
}
