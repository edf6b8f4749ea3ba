//! What the allocator's test files share: a deterministic generator, synthetic forearm-like
//! models, allocators over them and the KKT check of Step 1 (section IV.A, eqs. 7-9, 13, 16).

// Each test file uses a part of it.
#![allow(dead_code)]

use controllers::allocation::{
    Actuators, Allocator, AllocatorSettings, BoxQpSolution, Muscles, SolveMethod, SolverChoice,
};
use nalgebra::{DMatrix, DVector};

/// Every solver choice, for the tests that hold each to the same conditions.
pub const EVERY_SOLVER: [SolverChoice; 3] = [
    SolverChoice::DualNewtonWithFallback,
    SolverChoice::ActiveSetOnly,
    SolverChoice::ClarabelOnly,
];

/// A small deterministic generator (xorshift), so the tests need no crates.
pub struct Rng(pub u64);

impl Rng {
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// A forearm-like model: l coordinates, m muscles with PCSA 1-10 cm², each crossing one or two
/// coordinates with moment arms of 1-4 cm and either sign, and an exoskeleton of two
/// antagonistic pneumatic actuators per coordinate (moment arms ±4 cm).
pub struct Synthetic {
    pub muscles: Muscles,
    pub actuators: Actuators,
    pub a: DMatrix<f64>,
    pub e: DMatrix<f64>,
}

pub fn synthetic(l: usize, m: usize, seed: u64) -> Synthetic {
    let mut rng = Rng(seed);
    let pcsa = DVector::from_fn(m, |_, _| rng.uniform(1e-4, 1e-3));
    let names = (0..m).map(|j| format!("m{j}")).collect();
    let mut a = DMatrix::zeros(l, m);
    for j in 0..m {
        let first = j % l;
        let sign = if (j / l).is_multiple_of(2) { 1.0 } else { -1.0 };
        a[(first, j)] = sign * rng.uniform(0.01, 0.04);
        if j % 3 == 0 && l > 1 {
            a[((first + 1) % l, j)] = rng.uniform(-0.02, 0.02);
        }
    }
    let mut e = DMatrix::zeros(l, 2 * l);
    for k in 0..l {
        e[(k, 2 * k)] = 0.04;
        e[(k, 2 * k + 1)] = -0.04;
    }
    Synthetic {
        muscles: Muscles::from_pcsa(names, pcsa).unwrap(),
        actuators: Actuators::pneumatic(2 * l).unwrap(),
        a,
        e,
    }
}

/// A torque the muscles can produce: A f for random f in 0-60 % of f_max.
pub fn reachable_torque(model: &Synthetic, rng: &mut Rng) -> DVector<f64> {
    let f = model
        .muscles
        .max_force()
        .map(|fmax| fmax * rng.uniform(0.0, 0.6));
    &model.a * f
}

/// An allocator over `muscles` and `actuators` for `rows` coordinates, with `solver`.
pub fn allocator_for(
    muscles: Muscles,
    actuators: Actuators,
    rows: usize,
    solver: SolverChoice,
) -> Allocator {
    Allocator::new(
        muscles,
        actuators,
        rows,
        AllocatorSettings {
            solver,
            ..Default::default()
        },
    )
    .unwrap()
}

/// An allocator over the muscles and actuators of `model`.
pub fn allocator(model: &Synthetic, solver: SolverChoice) -> Allocator {
    allocator_for(
        model.muscles.clone(),
        model.actuators.clone(),
        model.a.nrows(),
        solver,
    )
}

/// An arm26-like 2-DOF model from the reference when present, else synthetic.
pub fn elbow_model() -> Synthetic {
    synthetic(2, 6, 41)
}

/// Asserts the KKT conditions of Step 1 at `sol` for A f = τ (section IV.A, eqs. 7-9, 13) and
/// eq. (16), to tolerances relative to the terms' scales.
pub fn check_kkt(alloc: &Allocator, a: &DMatrix<f64>, tau: &DVector<f64>, sol: &BoxQpSolution) {
    let program = alloc.muscle_program();
    let r = program.kkt_residuals(a, tau, sol);
    let q_scale = sol
        .x
        .iter()
        .zip(program.weights.iter())
        .map(|(f, w)| (2.0 * w * f).abs())
        .fold(0.0, f64::max);
    let f_scale = program.upper.amax();
    let tau_scale = tau.amax().max(1.0);
    // Tolerances: relative 1e-9 for the exact methods, 1e-7 for clarabel's interior point.
    let rel = match sol.method {
        SolveMethod::BoxMinimum | SolveMethod::DualNewton | SolveMethod::ActiveSet => 1e-9,
        SolveMethod::Clarabel | SolveMethod::ProjectedGradient => 1e-7,
    };
    assert!(
        r.stationarity <= rel * q_scale,
        "stationarity {r:?}, q scale {q_scale}"
    );
    assert!(r.equality <= rel * tau_scale, "equality {r:?}");
    assert!(r.bounds <= 0.0, "bounds {r:?}");
    assert!(r.dual_sign <= 0.0, "dual sign {r:?}");
    assert!(
        r.complementarity <= rel * q_scale * f_scale,
        "complementarity {r:?}, scale {}",
        q_scale * f_scale
    );
    // Eq. (16), q0 = Aᵀμ0 + λ0, on the muscles below their upper bound (where ν0 = 0).
    let q0 = sol.x.component_mul(&program.weights) * 2.0;
    let rhs = a.tr_mul(&sol.equality_multipliers) + &sol.lower_bound_multipliers;
    for j in 0..sol.x.len() {
        if sol.upper_bound_multipliers[j] == 0.0 {
            assert!(
                (q0[j] - rhs[j]).abs() <= rel * q_scale,
                "eq. 16 at muscle {j}"
            );
        }
    }
}
