//! Tests of the muscle force allocator (controllers::allocation): KKT conditions of Step 1,
//! the dual Newton fast path against clarabel, infeasible requests, Step 3's controlled ratios,
//! section IV's feasible set and assist torque, time-varying ratios, error messages, and the
//! comparison with OpenSim's static optimization (skipped when ../shared is absent).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use controllers::allocation::feasibility::actuator_torque;
use controllers::allocation::{
    assist_torque, Actuators, AllocationError, AllocationStep, Allocator, AllocatorSettings,
    BoxQpSolution, FeasibleSet, Frame, Muscles, PiecewiseLinearRatios, SolveMethod, SolverChoice,
};
use nalgebra::{DMatrix, DVector};

// ---------------------------------------------------------------------------------------------
// Synthetic models

/// A small deterministic generator (xorshift), so the tests need no crates.
struct Rng(u64);

impl Rng {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// A forearm-like model: l coordinates, m muscles with PCSA 1-10 cm², each crossing one or two
/// coordinates with moment arms of 1-4 cm and either sign, and an exoskeleton of two
/// antagonistic pneumatic actuators per coordinate (moment arms ±4 cm).
struct Synthetic {
    muscles: Muscles,
    actuators: Actuators,
    a: DMatrix<f64>,
    e: DMatrix<f64>,
}

fn synthetic(l: usize, m: usize, seed: u64) -> Synthetic {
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
fn reachable_torque(model: &Synthetic, rng: &mut Rng) -> DVector<f64> {
    let f = model
        .muscles
        .max_force()
        .map(|fmax| fmax * rng.uniform(0.0, 0.6));
    &model.a * f
}

fn allocator(model: &Synthetic, solver: SolverChoice) -> Allocator {
    Allocator::new(
        model.muscles.clone(),
        model.actuators.clone(),
        model.a.nrows(),
        AllocatorSettings {
            solver,
            ..Default::default()
        },
    )
    .unwrap()
}

// ---------------------------------------------------------------------------------------------
// OpenSim reference data

fn reference_dir() -> Option<PathBuf> {
    let dir =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/models/opensim/reference");
    if dir.is_dir() {
        Some(dir)
    } else {
        println!(
            "SKIPPED: {} is absent (the OpenSim reference data lives in ../shared)",
            dir.display()
        );
        None
    }
}

/// A CSV file as a header and rows of strings.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(|s| s.trim().to_string()).collect())
        .collect();
    (header, rows)
}

/// One reference model: muscles (bounds 0.01 F0..F0), coordinates and per-frame A, τ, f.
struct Reference {
    muscle_names: Vec<String>,
    muscles: Muscles,
    frames: Vec<(DMatrix<f64>, DVector<f64>, DVector<f64>)>,
}

fn load_reference(dir: &Path, prefix: &str) -> Reference {
    let (mh, mrows) = read_csv(&dir.join(format!("{prefix}_muscles.csv")));
    let name_col = mh.iter().position(|h| h == "muscle").unwrap();
    let f0_col = mh.iter().position(|h| h == "max_isometric_force").unwrap();
    let muscle_names: Vec<String> = mrows.iter().map(|r| r[name_col].clone()).collect();
    let f0 = DVector::from_iterator(
        mrows.len(),
        mrows.iter().map(|r| r[f0_col].parse::<f64>().unwrap()),
    );
    let muscles = Muscles::from_max_isometric_force(muscle_names.clone(), f0, 0.01).unwrap();

    let (header, rows) = read_csv(&dir.join(format!("{prefix}_static_optimization.csv")));
    let col: HashMap<&str, usize> = header
        .iter()
        .enumerate()
        .map(|(i, h)| (h.as_str(), i))
        .collect();
    let coordinates: Vec<String> = header
        .iter()
        .filter_map(|h| h.strip_prefix("tau_").map(str::to_string))
        .collect();
    let (l, m) = (coordinates.len(), muscle_names.len());
    let frames = rows
        .iter()
        .map(|r| {
            let v = |name: &str| -> f64 {
                r[*col
                    .get(name)
                    .unwrap_or_else(|| panic!("column {name} missing"))]
                .parse()
                .unwrap()
            };
            let a = DMatrix::from_fn(l, m, |i, j| {
                v(&format!("r_{}_{}", coordinates[i], muscle_names[j]))
            });
            let tau = DVector::from_fn(l, |i, _| v(&format!("tau_{}", coordinates[i])));
            let f = DVector::from_fn(m, |j, _| v(&format!("f_{}", muscle_names[j])));
            (a, tau, f)
        })
        .collect();
    Reference {
        muscle_names,
        muscles,
        frames,
    }
}

/// Step 1 on every reference frame against the reference forces: max |Δf| per muscle.
fn compare_step_one(reference: &Reference, solver: SolverChoice) -> Vec<f64> {
    let l = reference.frames[0].0.nrows();
    let m = reference.muscles.len();
    let mut alloc = Allocator::new(
        reference.muscles.clone(),
        Actuators::pneumatic(1).unwrap(),
        l,
        AllocatorSettings {
            solver,
            ..Default::default()
        },
    )
    .unwrap();
    let mut worst = vec![0.0_f64; m];
    for (a, tau, f_ref) in &reference.frames {
        let f = alloc.nominal_forces(a, tau).unwrap().x;
        for j in 0..m {
            worst[j] = worst[j].max((f[j] - f_ref[j]).abs());
        }
    }
    worst
}

// ---------------------------------------------------------------------------------------------
// KKT conditions of Step 1 (section IV.A, eqs. 7-9, 13, 16)

fn check_kkt(alloc: &Allocator, a: &DMatrix<f64>, tau: &DVector<f64>, sol: &BoxQpSolution) {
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

#[test]
fn kkt_conditions_hold_at_step_one() {
    let mut worst = [0.0_f64; 3];
    for (l, m, seed) in [(2, 6, 1), (4, 20, 2), (4, 50, 3)] {
        let model = synthetic(l, m, seed);
        let mut rng = Rng(seed * 77 + 5);
        for (k, solver) in [
            SolverChoice::DualNewtonWithFallback,
            SolverChoice::ActiveSetOnly,
            SolverChoice::ClarabelOnly,
        ]
        .into_iter()
        .enumerate()
        {
            let mut alloc = allocator(&model, solver);
            for _ in 0..20 {
                let tau = reachable_torque(&model, &mut rng);
                let sol = alloc.nominal_forces(&model.a, &tau).unwrap();
                check_kkt(&alloc, &model.a, &tau, &sol);
                let r = alloc.muscle_program().kkt_residuals(&model.a, &tau, &sol);
                worst[k] = worst[k].max(r.stationarity / sol.x.amax().max(1.0));
                // Some muscles sit at their lower bound, with λ0 > 0.
                assert!(sol.lower_bound_multipliers.iter().all(|&v| v >= 0.0));
            }
        }
    }
    println!(
        "max stationarity residual / max force: dual Newton {:.2e}, active set {:.2e}, clarabel {:.2e}",
        worst[0], worst[1], worst[2]
    );
}

#[test]
fn badly_scaled_problems_are_solved_by_every_method() {
    // Muscle sizes over four decades (weights 1/PCSA² over eight), one coordinate that the
    // muscles barely reach (moment arms 1e-6 of the others) and torques of all sizes: every
    // method, on the equilibrated problem, meets the KKT conditions to the same relative
    // tolerance as on a well-scaled one.
    let (l, m) = (4, 20);
    let mut model = synthetic(l, m, 61);
    let mut rng = Rng(62);
    let pcsa = DVector::from_fn(m, |j, _| 1e-6 * 10f64.powf(4.0 * j as f64 / (m - 1) as f64));
    model.muscles = Muscles::from_pcsa((0..m).map(|j| format!("m{j}")).collect(), pcsa).unwrap();
    for j in 0..m {
        model.a[(2, j)] *= 1e-6;
    }
    let mut worst = [0.0f64; 3];
    for (k, solver) in [
        SolverChoice::DualNewtonWithFallback,
        SolverChoice::ActiveSetOnly,
        SolverChoice::ClarabelOnly,
    ]
    .into_iter()
    .enumerate()
    {
        let mut alloc = allocator(&model, solver);
        for frame in 0..40 {
            let size = 10f64.powi(frame % 5 - 3);
            let f = model
                .muscles
                .max_force()
                .map(|fmax| fmax * size.min(1.0) * rng.uniform(0.0, 0.6));
            let tau = &model.a * f;
            let sol = alloc
                .nominal_forces(&model.a, &tau)
                .unwrap_or_else(|e| panic!("{solver:?}, frame {frame}, tau = {tau}: {e}"));
            let r = alloc
                .muscle_program()
                .relative_kkt_residuals(&model.a, &tau, &sol);
            let tolerance = if sol.method == SolveMethod::Clarabel {
                1e-7
            } else {
                1e-9
            };
            assert!(r.max() <= tolerance, "{solver:?}, frame {frame}: {r:?}");
            worst[k] = worst[k].max(r.max());
        }
    }
    println!(
        "badly scaled: max relative KKT residual dual Newton {:.1e}, active set {:.1e}, clarabel {:.1e}",
        worst[0], worst[1], worst[2]
    );
}

#[test]
fn kkt_conditions_hold_with_active_upper_bounds() {
    // A large torque drives the strongest muscles to f_max, so ν0 > 0 somewhere.
    let model = synthetic(2, 6, 11);
    let fmax = model.muscles.max_force();
    let mut f = DVector::zeros(6);
    for j in 0..6 {
        if model.a[(0, j)] > 0.0 {
            f[j] = fmax[j];
        }
    }
    let tau = &model.a * (f * 0.97);
    for solver in [
        SolverChoice::DualNewtonWithFallback,
        SolverChoice::ActiveSetOnly,
        SolverChoice::ClarabelOnly,
    ] {
        let mut alloc = allocator(&model, solver);
        let sol = alloc.nominal_forces(&model.a, &tau).unwrap();
        assert!(
            sol.upper_bound_multipliers.amax() > 0.0,
            "expected a muscle at f_max: {sol:?}"
        );
        check_kkt(&alloc, &model.a, &tau, &sol);
    }
}

// ---------------------------------------------------------------------------------------------
// The fast path against clarabel

#[test]
fn dual_newton_matches_clarabel_to_one_micronewton() {
    let mut worst: f64 = 0.0;
    let mut fallbacks = 0;
    for (l, m, seed) in [(2, 6, 21), (4, 12, 22), (4, 50, 23)] {
        let model = synthetic(l, m, seed);
        let mut rng = Rng(seed);
        let mut fast = allocator(&model, SolverChoice::DualNewtonWithFallback);
        let mut exact = allocator(&model, SolverChoice::ClarabelOnly);
        let ratios = DVector::from_fn(m, |j, _| if j % 4 == 0 { 0.6 } else { 1.0 });
        for _ in 0..25 {
            let tau = reachable_torque(&model, &mut rng);
            let frame = Frame {
                muscle_moment_arms: &model.a,
                actuator_moment_arms: &model.e,
                torque: &tau,
            };
            let (Ok(a), Ok(b)) = (
                fast.allocate(&frame, &ratios),
                exact.allocate(&frame, &ratios),
            ) else {
                continue; // the actuators cannot always deliver (both report it; see below)
            };
            for (step, (x, y)) in [
                (&a.nominal, &b.nominal),
                (&a.actuation, &b.actuation),
                (&a.controlled, &b.controlled),
            ]
            .into_iter()
            .enumerate()
            {
                // Clarabel, or no solver at all where the box's cheapest point already meets
                // the torques (Step 2 with alpha = 1 for most muscles).
                assert!(
                    matches!(y.method, SolveMethod::Clarabel | SolveMethod::BoxMinimum),
                    "{:?}",
                    y.method
                );
                if x.method != SolveMethod::DualNewton {
                    fallbacks += 1;
                }
                let d = (&x.x - &y.x).amax();
                worst = worst.max(d);
                assert!(
                    d <= 1e-6,
                    "Step {}: fast path differs from clarabel by {d} N: {:?} vs {:?}",
                    step + 1,
                    x,
                    y
                );
            }
        }
    }
    println!("max |x_dual_newton - x_clarabel| = {worst:.3e} N ({fallbacks} fallbacks)");
}

// ---------------------------------------------------------------------------------------------
// Unreachable requests

#[test]
fn unreachable_torque_is_infeasible_with_its_residual() {
    // One coordinate, every muscle a flexor: the largest torque is Σ a_j f_max,j and a negative
    // torque cannot be produced at all.
    let muscles = Muscles::from_pcsa(
        vec!["BRA".into(), "BRD".into(), "BIC".into()],
        DVector::from_vec(vec![6e-4, 2e-4, 4e-4]),
    )
    .unwrap();
    let a = DMatrix::from_row_slice(1, 3, &[0.02, 0.05, 0.035]);
    let max_torque = (&a * muscles.max_force())[0];
    for solver in [
        SolverChoice::DualNewtonWithFallback,
        SolverChoice::ClarabelOnly,
    ] {
        let mut alloc = Allocator::new(
            muscles.clone(),
            Actuators::pneumatic(2).unwrap(),
            1,
            AllocatorSettings {
                solver,
                ..Default::default()
            },
        )
        .unwrap();
        for (tau, expected, least) in [
            (
                1.5 * max_torque,
                0.5 * max_torque,
                muscles.max_force().clone(),
            ),
            (-3.0, 3.0, DVector::zeros(3)),
        ] {
            match alloc.nominal_forces(&a, &DVector::from_element(1, tau)) {
                Err(AllocationError::Infeasible {
                    step,
                    residual,
                    least_violating,
                    ..
                }) => {
                    assert_eq!(step, AllocationStep::NominalForces);
                    assert!(residual.is_finite());
                    assert!(
                        (residual - expected).abs() <= 1e-6 * expected,
                        "residual {residual}, expected {expected}"
                    );
                    assert!((&least_violating.x - &least).amax() <= 1e-5 * least.amax().max(1.0));
                    let message = alloc
                        .nominal_forces(&a, &DVector::from_element(1, tau))
                        .unwrap_err();
                    assert!(message.to_string().contains("Step 1"), "{message}");
                }
                other => panic!("expected infeasible, got {other:?}"),
            }
        }
        // After an infeasible frame the next reachable one solves again.
        let ok = alloc
            .nominal_forces(&a, &DVector::from_element(1, 0.3 * max_torque))
            .unwrap();
        assert!(ok.x.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn actuator_limits_make_step_two_infeasible() {
    // Asking a strong flexor to triple its force needs more than 2 x 60 N of extension assist.
    let model = synthetic(2, 6, 31);
    let mut alloc = allocator(&model, SolverChoice::DualNewtonWithFallback);
    let tau = &model.a * model.muscles.max_force().map(|f| 0.3 * f);
    let frame = Frame {
        muscle_moment_arms: &model.a,
        actuator_moment_arms: &model.e,
        torque: &tau,
    };
    let ratios = DVector::from_element(6, 3.0);
    match alloc.allocate(&frame, &ratios) {
        Err(AllocationError::Infeasible {
            step: AllocationStep::ActuatorForces,
            residual,
            least_violating,
            ..
        }) => {
            assert!(residual.is_finite() && residual > 0.0);
            // The least-violating p saturates the bounds and is itself finite.
            assert!(least_violating.x.iter().all(|p| (0.0..=60.0).contains(p)));
            // Its residual is what it claims.
            let f0 = alloc.nominal_forces(&model.a, &tau).unwrap().x;
            let target = &tau - &model.a * f0.component_mul(&ratios);
            let r = (&model.e * &least_violating.x - target).norm();
            assert!((r - residual).abs() <= 1e-6 * residual.max(1.0));
        }
        other => panic!("expected Step 2 infeasible, got {other:?}"),
    }
}

// ---------------------------------------------------------------------------------------------
// Step 3 and section IV

/// An arm26-like 2-DOF model from the reference when present, else synthetic.
fn elbow_model() -> Synthetic {
    synthetic(2, 6, 41)
}

#[test]
fn step_three_lands_near_the_requested_ratio() {
    // The paper's example: two muscles at 0.5, the others unchanged. With l = 2 coordinates
    // only two ratios are free (rank A_u ≤ l), so a raw request is met approximately; the
    // nearest feasible request (section IV) is met exactly.
    let model = elbow_model();
    let mut alloc = allocator(&model, SolverChoice::DualNewtonWithFallback);
    let mut rng = Rng(42);
    // Muscles 0 and 4 both flex coordinate 0 (synergists, like the paper's brachialis and
    // brachioradialis).
    let controlled = [0usize, 4];
    let ratios = DVector::from_fn(6, |j, _| if controlled.contains(&j) { 0.5 } else { 1.0 });
    let mut checked = 0;
    for _ in 0..20 {
        let tau = reachable_torque(&model, &mut rng);
        let frame = Frame {
            muscle_moment_arms: &model.a,
            actuator_moment_arms: &model.e,
            torque: &tau,
        };
        let Ok(raw) = alloc.allocate(&frame, &ratios) else {
            continue;
        };
        let nominal = raw.nominal.clone();
        let set = FeasibleSet::new(&model.a, &tau, alloc.muscle_program(), &nominal).unwrap();
        let answer = set
            .nearest_feasible_ratio(&ratios, Some((&model.e, &model.actuators)))
            .unwrap();
        let exact = alloc.allocate(&frame, &answer.nearest_ratios).unwrap();
        for j in 0..6 {
            if let Some(r) = exact.achieved_ratio(j, 1.0) {
                assert!(
                    (r - answer.nearest_ratios[j]).abs() <= 1e-6,
                    "muscle {j}: Step 3 ratio {r}, nearest feasible {}",
                    answer.nearest_ratios[j]
                );
            }
        }
        for &j in &controlled {
            if let Some(r) = raw.achieved_ratio(j, 1.0) {
                // The raw request moves the controlled muscles towards 0.5.
                assert!(r < 1.0 - 1e-9, "muscle {j} ratio {r}");
                println!(
                    "muscle {j}: requested 0.5, Step 3 gives {r:.3} (nearest feasible {:.3})",
                    answer.nearest_ratios[j]
                );
            }
        }
        checked += 1;
    }
    assert!(checked >= 10, "only {checked} frames were feasible");
}

#[test]
fn feasible_set_and_assist_torque() {
    let model = synthetic(4, 16, 51);
    let mut alloc = allocator(&model, SolverChoice::DualNewtonWithFallback);
    let mut rng = Rng(52);
    let tau = reachable_torque(&model, &mut rng);
    let nominal = alloc.nominal_forces(&model.a, &tau).unwrap();
    let set = FeasibleSet::new(&model.a, &tau, alloc.muscle_program(), &nominal).unwrap();

    // A small β: (19) gives f_d, which is in the set, and Step 3 reproduces it when the
    // actuators exert the assist of (20).
    // β is shrunk until the bound multipliers keep their signs and f_d stays in its bounds.
    let direction = DVector::from_vec(vec![0.05, -0.03, 0.02, -0.04]);
    let mut beta = direction * nominal.equality_multipliers.amax();
    let program = alloc.muscle_program().clone();
    let admissible = |beta: &DVector<f64>| {
        let f = set.desired_forces(beta).unwrap();
        set.multiplier_violation(beta) == 0.0
            && (0..16).all(|j| f[j] >= program.lower[j] && f[j] <= program.upper[j])
    };
    while !admissible(&beta) {
        beta *= 0.5;
    }
    let f_d = set.desired_forces(&beta).unwrap();
    assert!((&f_d - &nominal.x).amax() > 1e-3, "beta shrank to nothing");
    let membership = set.contains(&f_d, 1e-6).unwrap();
    assert!(membership.contained, "{membership:?}");

    let frame = Frame {
        muscle_moment_arms: &model.a,
        actuator_moment_arms: &model.e,
        torque: &tau,
    };
    let p = alloc.actuator_forces(&frame, &f_d).unwrap();
    let tau_a = assist_torque(&model.a, &f_d, &tau).unwrap();
    // Eq. (1): the actuators produce E p_d = τ0 − A f_d = −τ_a.
    assert!((&model.e * &p.x + &tau_a).amax() <= 1e-9 * tau.amax().max(1.0));
    assert_eq!(actuator_torque(&model.a, &f_d, &tau).unwrap(), -&tau_a);
    let controlled = alloc.controlled_forces(&frame, &p.x).unwrap();
    let d = (&controlled.x - &f_d).amax();
    assert!(d <= 1e-6, "Step 3 misses f_d of (19) by {d} N");

    // A vector outside the set: one free muscle changed alone.
    let free = set
        .classes()
        .iter()
        .position(|c| *c == controllers::allocation::feasibility::NominalBound::Free)
        .unwrap();
    let mut outside = nominal.x.clone();
    outside[free] *= 0.5;
    assert!(!set.contains(&outside, 1e-6).unwrap().contained);

    // Feasibility of ratios: the ratios of a point of (19) are feasible (distance ~ 0); a
    // single-muscle request is not, and its nearest feasible ratios are.
    let ratios_in = DVector::from_fn(16, |j, _| {
        if nominal.x[j] > 1e-9 {
            f_d[j] / nominal.x[j]
        } else {
            1.0
        }
    });
    let answer = set.nearest_feasible_ratio(&ratios_in, None).unwrap();
    assert!(answer.feasible, "distance {}", answer.distance);
    let mut single = DVector::from_element(16, 1.0);
    single[free] = 0.5;
    let answer = set.nearest_feasible_ratio(&single, None).unwrap();
    assert!(!answer.feasible && answer.distance > 1e-3);
    assert!(
        set.contains(&answer.desired_forces, 1e-6)
            .unwrap()
            .contained
    );
    let again = set
        .nearest_feasible_ratio(&answer.nearest_ratios, None)
        .unwrap();
    assert!(again.feasible, "distance {}", again.distance);
}

// ---------------------------------------------------------------------------------------------
// Remark 2 and errors

#[test]
fn time_varying_ratios_follow_the_schedule() {
    let model = elbow_model();
    let mut alloc = allocator(&model, SolverChoice::DualNewtonWithFallback);
    let schedule = PiecewiseLinearRatios::new(
        vec![0.0, 1.0],
        vec![DVector::from_element(6, 1.0), DVector::from_element(6, 0.8)],
    )
    .unwrap();
    let mut rng = Rng(61);
    let tau = reachable_torque(&model, &mut rng) * 0.5;
    let frame = Frame {
        muscle_moment_arms: &model.a,
        actuator_moment_arms: &model.e,
        torque: &tau,
    };
    for (t, alpha) in [
        (-1.0, 1.0),
        (0.0, 1.0),
        (0.25, 0.95),
        (0.5, 0.9),
        (1.0, 0.8),
        (3.0, 0.8),
    ] {
        let sol = alloc.allocate_at(t, &frame, &schedule).unwrap();
        assert!((sol.force_ratios[0] - alpha).abs() < 1e-12);
        // Uniform α is always feasible (19 with β = (α − 1) μ0): Step 3 meets it exactly.
        for j in 0..6 {
            if let Some(r) = sol.achieved_ratio(j, 1.0) {
                assert!((r - alpha).abs() <= 1e-6, "t = {t}: muscle {j} ratio {r}");
            }
        }
    }
    // A closure works as a schedule too.
    let sol = alloc
        .allocate_at(0.0, &frame, &|_t: f64| DVector::from_element(6, 0.9))
        .unwrap();
    assert!((sol.force_ratios[3] - 0.9).abs() < 1e-15);
    assert!(PiecewiseLinearRatios::new(vec![1.0, 1.0], vec![DVector::zeros(6); 2]).is_err());
}

#[test]
fn errors_name_what_is_wrong() {
    let model = elbow_model();
    let mut alloc = allocator(&model, SolverChoice::DualNewtonWithFallback);
    let tau = DVector::from_element(2, 1.0);
    let wrong = DMatrix::zeros(3, 6);
    let e = alloc.nominal_forces(&wrong, &tau).unwrap_err();
    assert!(
        matches!(
            e,
            AllocationError::DimensionMismatch {
                expected: 2,
                found: 3,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("moment-arm matrix A"), "{e}");

    let mut nan_tau = tau.clone();
    nan_tau[1] = f64::NAN;
    let e = alloc.nominal_forces(&model.a, &nan_tau).unwrap_err();
    assert!(e.to_string().contains("tau0[1]"), "{e}");

    let mut a = model.a.clone();
    a[(1, 4)] = f64::INFINITY;
    let e = alloc.nominal_forces(&a, &tau).unwrap_err();
    assert!(e.to_string().contains("muscle m4"), "{e}");

    let frame = Frame {
        muscle_moment_arms: &model.a,
        actuator_moment_arms: &model.e,
        torque: &tau,
    };
    let mut ratios = DVector::from_element(6, 1.0);
    ratios[2] = -0.5;
    let e = alloc.allocate(&frame, &ratios).unwrap_err();
    assert!(
        e.to_string().contains("muscle m2") && e.to_string().contains("-0.5"),
        "{e}"
    );

    let e = Muscles::from_pcsa(vec!["BRA".into()], DVector::from_element(1, -1e-4)).unwrap_err();
    assert!(e.to_string().contains("BRA"), "{e}");
    let e = Actuators::new(
        vec!["p1".into(), "p2".into()],
        DVector::from_element(2, 1e-4),
        DVector::from_element(3, 60.0),
    )
    .unwrap_err();
    assert!(
        matches!(e, AllocationError::DimensionMismatch { .. }),
        "{e}"
    );
}

// ---------------------------------------------------------------------------------------------
// OpenSim static optimization (same moment arms and torques, bounds 0.01 F0..F0)

/// OpenSim 4.6's static optimization is an iterative optimiser stopped at its convergence
/// criterion, so its forces are a feasible but not exactly optimal point of the same program.
/// For a feasible f the strong convexity of Σ (f_j/F0_j)² bounds the distance to the optimum
/// f*: Σ ((f_j − f*_j)/F0_j)² ≤ u(f) − u(f*). The test checks, on every frame, that the
/// allocator's forces are feasible, cost no more than OpenSim's, and differ from OpenSim's by
/// no more than that bound; it prints the largest difference per muscle. The exact
/// Crowninshield reference (MoBL, below) is held to 1 N.
#[test]
fn step_one_against_opensim_static_optimization_arm26() {
    let Some(dir) = reference_dir() else { return };
    let reference = load_reference(&dir, "arm26");
    let f0 = reference.muscles.max_force().clone();
    let cost = |f: &DVector<f64>| f.component_div(&f0).norm_squared();
    for solver in [
        SolverChoice::DualNewtonWithFallback,
        SolverChoice::ClarabelOnly,
    ] {
        let worst = compare_step_one(&reference, solver);
        let mut alloc = Allocator::new(
            reference.muscles.clone(),
            Actuators::pneumatic(1).unwrap(),
            2,
            AllocatorSettings {
                solver,
                ..Default::default()
            },
        )
        .unwrap();
        let (mut worst_gap, mut frames_over_1n) = (0.0_f64, 0);
        for (k, (a, tau, f_ref)) in reference.frames.iter().enumerate() {
            let sol = alloc.nominal_forces(a, tau).unwrap();
            check_kkt(&alloc, a, tau, &sol);
            let f = &sol.x;
            let gap = cost(f_ref) - cost(f);
            assert!(
                gap >= -1e-12,
                "frame {k}: OpenSim's forces cost less ({gap})"
            );
            worst_gap = worst_gap.max(gap / cost(f_ref));
            let radius = gap.max(0.0).sqrt();
            for j in 0..f.len() {
                let d = (f[j] - f_ref[j]).abs();
                assert!(
                    d <= f0[j] * radius + 1e-6,
                    "frame {k}, {}: |f - f_OpenSim| = {d} N exceeds the bound {} N",
                    reference.muscle_names[j],
                    f0[j] * radius
                );
            }
            if (f - f_ref).amax() > 1.0 {
                frames_over_1n += 1;
            }
        }
        println!(
            "arm26, {solver:?}, {} frames: max |f - f_OpenSim| (N); OpenSim's cost is above \
             the optimum by up to {:.2} %; {frames_over_1n} frames differ by more than 1 N",
            reference.frames.len(),
            100.0 * worst_gap
        );
        for (name, d) in reference.muscle_names.iter().zip(&worst) {
            println!("  {name:>10} {d:.4}");
        }
    }
}

#[test]
fn step_one_matches_crowninshield_reference_mobl() {
    let Some(dir) = reference_dir() else { return };
    let reference = load_reference(&dir, "mobl");
    for solver in [
        SolverChoice::DualNewtonWithFallback,
        SolverChoice::ClarabelOnly,
    ] {
        let worst = compare_step_one(&reference, solver);
        let (j, d) = worst.iter().enumerate().fold(
            (0, 0.0),
            |acc, (j, &d)| if d > acc.1 { (j, d) } else { acc },
        );
        println!(
            "MoBL, {solver:?}, {} frames, {} muscles: max |f - f_ref| = {d:.2e} N ({})",
            reference.frames.len(),
            worst.len(),
            reference.muscle_names[j]
        );
        for (name, d) in reference.muscle_names.iter().zip(&worst) {
            assert!(*d <= 1.0, "{name}: |f - f_ref| = {d} N");
        }
    }
}
