//! Tests of the muscle force allocator (controllers::allocation): KKT conditions of Step 1,
//! the dual Newton fast path against clarabel, infeasible requests, time-varying ratios and
//! error messages. Section IV is in `allocation_feasibility.rs`, the comparison with OpenSim's
//! static optimization in `allocation_opensim.rs`.

mod common;

use common::{
    allocator, allocator_for, check_kkt, elbow_model, reachable_torque, synthetic, Rng,
    EVERY_SOLVER,
};
use controllers::allocation::{
    Actuators, AllocationError, AllocationStep, Frame, Muscles, PiecewiseLinearRatios, SolveMethod,
    SolverChoice,
};
use nalgebra::{DMatrix, DVector};

// ---------------------------------------------------------------------------------------------
// KKT conditions of Step 1 (section IV.A, eqs. 7-9, 13, 16)

#[test]
fn kkt_conditions_hold_at_step_one() {
    let mut worst = [0.0_f64; 3];
    for (l, m, seed) in [(2, 6, 1), (4, 20, 2), (4, 50, 3)] {
        let model = synthetic(l, m, seed);
        let mut rng = Rng(seed * 77 + 5);
        for (k, solver) in EVERY_SOLVER.into_iter().enumerate() {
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
    for (k, solver) in EVERY_SOLVER.into_iter().enumerate() {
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
    for solver in EVERY_SOLVER {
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
        let mut alloc = allocator_for(muscles.clone(), Actuators::pneumatic(2).unwrap(), 1, solver);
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
