//! Checks of the elbow plant against independent computations.

use plant::elbow::{
    ElbowParameters, ElbowPlant, ElbowSimulation, ANGLE, FLEXOR_TENDON_LENGTH,
    FLEXOR_TENDON_VELOCITY,
};
use plant::simulation::{HistoryPolicy, Integrator, SingleJointSimulation};
use plant::single_joint::{SingleJointParameters, SingleJointPlant};
use plant::PlantError;

const RTOL: f64 = 1e-6;
const ATOL: f64 = 1e-8;

fn plant() -> ElbowPlant {
    ElbowPlant::new(ElbowParameters::default()).unwrap()
}

/// The default elbow at rest at `angle` (tendons in balance), from t = 0.
fn simulation_at(angle: f64, rtol: f64, atol: f64) -> ElbowSimulation {
    let x0 = plant().equilibrium_state(angle).unwrap();
    ElbowSimulation::new(ElbowParameters::default(), x0, 0.0, rtol, atol).unwrap()
}

/// Advances `sim` over the milliseconds `steps` under [`excitation`]; the state reached.
fn advance(sim: &mut ElbowSimulation, steps: std::ops::Range<usize>) -> [f64; 8] {
    for k in steps {
        sim.advance_to((k + 1) as f64 * 1e-3, excitation(k))
            .unwrap();
    }
    sim.state()
}

/// States across the range: at rest, active and moving, on both stops, tendons off balance.
fn sample_states(p: &ElbowPlant) -> Vec<[f64; 8]> {
    let mut states = Vec::new();
    for (alpha, q, omega) in [
        (0.3, [0.0, 0.0], 0.0),
        (1.2, [0.7, 0.1], 2.5),
        (2.0, [0.2, 0.9], -4.0),
        (0.095, [0.5, 0.5], -1.0),
        (3.05, [1.0, 0.0], 3.0),
    ] {
        let mut x = p.static_state(alpha, q).unwrap();
        x[plant::elbow::ANGULAR_VELOCITY] = omega;
        x[FLEXOR_TENDON_LENGTH] += 2e-4;
        x[FLEXOR_TENDON_VELOCITY] = 0.03;
        x[plant::elbow::EXTENSOR_TENDON_VELOCITY] = -0.02;
        states.push(x);
    }
    states
}

#[test]
fn jacobian_vector_product_matches_central_differences() {
    let p = plant();
    let u = [0.6, 0.3];
    let directions: Vec<[f64; 8]> = (0..8)
        .map(|j| {
            let mut v = [0.0; 8];
            v[j] = 1.0;
            v
        })
        .chain(std::iter::once([
            0.3, -0.2, 0.5, 1.0, 1e-3, -2e-3, 0.1, 0.05,
        ]))
        .collect();
    for x in sample_states(&p) {
        let mut f0 = [0.0; 8];
        p.derivatives(&x, u, &mut f0);
        for v in &directions {
            let mut jv = [0.0; 8];
            p.jacobian_vector_product(&x, u, v, &mut jv);
            let h = 1e-7;
            let (mut xp, mut xm) = (x, x);
            for k in 0..8 {
                xp[k] += h * v[k];
                xm[k] -= h * v[k];
            }
            let (mut fp, mut fm) = ([0.0; 8], [0.0; 8]);
            p.derivatives(&xp, u, &mut fp);
            p.derivatives(&xm, u, &mut fm);
            for k in 0..8 {
                let fd = (fp[k] - fm[k]) / (2.0 * h);
                let scale = 1.0 + jv[k].abs() + f0[k].abs();
                assert!(
                    (fd - jv[k]).abs() < 1e-6 * scale,
                    "row {k} at x = {x:?}, v = {v:?}: JVP {} vs FD {fd}",
                    jv[k]
                );
            }
        }
        let jac = p.jacobian(&x, u);
        let mut jv = [0.0; 8];
        p.jacobian_vector_product(&x, u, &directions[8], &mut jv);
        let dense = jac * nalgebra::SVector::<f64, 8>::from(directions[8]);
        for k in 0..8 {
            assert!((dense[k] - jv[k]).abs() <= 1e-9 * (1.0 + jv[k].abs()));
        }
    }
}

#[test]
fn right_hand_side_is_input_affine_with_exact_input_jacobian() {
    let p = plant();
    for x in sample_states(&p) {
        let f = p.drift(&x);
        let g = p.input_jacobian(&x);
        for u in [[0.0, 1.0], [0.4, 0.8], [1.0, 0.25]] {
            let mut dx = [0.0; 8];
            p.derivatives(&x, u, &mut dx);
            let affine = nalgebra::SVector::<f64, 8>::from(f) + g * nalgebra::Vector2::from(u);
            for k in 0..8 {
                assert!(
                    (dx[k] - affine[k]).abs() <= 1e-9 * (1.0 + dx[k].abs()),
                    "row {k}"
                );
            }
        }
    }
}

#[test]
fn equilibrium_state_starts_tendons_at_rest() {
    let p = plant();
    for alpha in [0.2, 1.0, 1.57, 2.8] {
        let x = p.equilibrium_state(alpha).unwrap();
        let dx = p.drift(&x);
        for k in [4, 5, 6, 7] {
            assert!(
                dx[k].abs() < 1e-7,
                "tendon derivative {k} = {} at α = {alpha}",
                dx[k]
            );
        }
        let o = p.outputs(&x);
        assert!((o.flexor_tendon_force - o.flexor_force).abs() < 1e-7);
        assert!((o.extensor_tendon_force - o.extensor_force).abs() < 1e-7);
    }
}

/// Newton's method on the full 8-state steady-state equations f(x) = 0, with the exact Jacobian:
/// independent of the library's 1-D scan and bisection on the static torque balance.
fn full_steady_state(p: &ElbowPlant, guess: [f64; 8]) -> [f64; 8] {
    let mut x = nalgebra::SVector::<f64, 8>::from(guess);
    for _ in 0..50 {
        let xa: [f64; 8] = x.into();
        let f = nalgebra::SVector::<f64, 8>::from(p.drift(&xa));
        let step = p.jacobian(&xa, [0.0, 0.0]).lu().solve(&f).unwrap();
        x -= step;
        if step.norm() < 1e-14 {
            break;
        }
    }
    x.into()
}

#[test]
fn passive_equilibrium_angle_matches_full_steady_state() {
    // Default: gravity outweighs the passive forces; the arm rests on the extension stop.
    let p = plant();
    let alpha = p.passive_equilibrium_angle().unwrap();
    let guess = p.equilibrium_state(0.5).unwrap();
    let x = full_steady_state(&p, guess);
    assert!((x[ANGLE] - alpha).abs() < 1e-9, "{} vs {alpha}", x[ANGLE]);
    assert!(alpha > 0.1 && alpha < 0.2, "α = {alpha}");

    // Horizontal plane and a longer extensor path: an interior, asymmetric equilibrium set by
    // the passive elements alone.
    let mut params = ElbowParameters::default();
    params.joint.gravity = 0.0;
    params.extensor.path.fixed_length += 0.02;
    let p = ElbowPlant::new(params).unwrap();
    let alpha = p.passive_equilibrium_angle().unwrap();
    assert!(alpha > 0.3 && alpha < 1.5, "α = {alpha}");
    let x = full_steady_state(&p, p.equilibrium_state(1.6).unwrap());
    assert!((x[ANGLE] - alpha).abs() < 1e-9, "{} vs {alpha}", x[ANGLE]);

    // And the dynamics stay there.
    let x0 = p.equilibrium_state(alpha).unwrap();
    let mut sim = ElbowSimulation::new(p.parameters().clone(), x0, 0.0, RTOL, ATOL).unwrap();
    sim.advance_to(0.5, [0.0, 0.0]).unwrap();
    assert!((sim.state()[ANGLE] - alpha).abs() < 1e-7);
}

/// Excitations that change every millisecond: a flexion, a hold with co-contraction, an
/// extension, all within the free range of the joint.
fn excitation(k: usize) -> [f64; 2] {
    let t = k as f64 * 1e-3;
    let wobble = 0.01 * (k as f64 * 0.7).sin();
    if t < 0.15 {
        [0.12 + wobble, 0.02]
    } else if t < 0.3 {
        [0.1 + wobble, 0.08 - wobble]
    } else {
        [0.02, 0.1 + wobble]
    }
}

/// Classical RK4 of dx/dt = `f(x, u, dx)` with a fixed step that divides the 1 ms input period;
/// `inputs(k)` holds over the k-th millisecond. Returns x at every millisecond.
fn rk4(
    f: impl Fn(&[f64], &[f64], &mut [f64]),
    x0: &[f64],
    inputs: impl Fn(usize) -> Vec<f64>,
    steps_per_ms: usize,
    ms: usize,
) -> Vec<Vec<f64>> {
    let h = 1e-3 / steps_per_ms as f64;
    let n = x0.len();
    let mut x = x0.to_vec();
    let mut out = vec![x.clone()];
    let slope = |x: &[f64], u: &[f64]| {
        let mut d = vec![0.0; n];
        f(x, u, &mut d);
        d
    };
    let axpy = |x: &[f64], a: f64, k: &[f64]| -> Vec<f64> {
        x.iter().zip(k).map(|(x, k)| x + a * k).collect()
    };
    for k in 0..ms {
        let u = inputs(k);
        for _ in 0..steps_per_ms {
            let k1 = slope(&x, &u);
            let k2 = slope(&axpy(&x, 0.5 * h, &k1), &u);
            let k3 = slope(&axpy(&x, 0.5 * h, &k2), &u);
            let k4 = slope(&axpy(&x, h, &k3), &u);
            for i in 0..n {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        out.push(x.clone());
    }
    out
}

/// The movement the integrators are checked on: the default elbow from rest at 0.4 rad under
/// [`excitation`] for this many milliseconds.
const REFERENCE_MS: usize = 400;

/// The start of the reference movement and its fine RK4 solution at every millisecond.
fn reference_movement() -> ([f64; 8], Vec<[f64; 8]>) {
    let p = plant();
    let x0 = p.equilibrium_state(0.4).unwrap();
    (x0, rk4_reference(&p, x0, 100, REFERENCE_MS))
}

/// [`rk4`] of the elbow under [`excitation`].
fn rk4_reference(p: &ElbowPlant, x0: [f64; 8], steps_per_ms: usize, ms: usize) -> Vec<[f64; 8]> {
    let f = |x: &[f64], u: &[f64], d: &mut [f64]| {
        let mut dx = [0.0; 8];
        p.derivatives(&x.try_into().unwrap(), [u[0], u[1]], &mut dx);
        d.copy_from_slice(&dx);
    };
    rk4(f, &x0, |k| excitation(k).to_vec(), steps_per_ms, ms)
        .into_iter()
        .map(|x| x.try_into().unwrap())
        .collect()
}

/// `n` muscles alternating flexor and extensor, with F_max and d_dist spread over the units.
fn spread_muscles(
    n: usize,
    max_force: (f64, f64),
    insertion_distance: (f64, f64),
) -> SingleJointParameters {
    SingleJointParameters::alternating(n, |i, m| {
        m.contractile.max_isometric_force = max_force.0 + max_force.1 * i as f64;
        m.path.insertion_distance = insertion_distance.0 + insertion_distance.1 * i as f64;
    })
}

/// Advances `sim` under [`excitation`] over the reference's milliseconds; the largest angle
/// difference from it [rad].
fn largest_angle_error(sim: &mut ElbowSimulation, reference: &[[f64; 8]]) -> f64 {
    let mut worst: f64 = 0.0;
    for (k, expected) in reference.iter().enumerate().skip(1) {
        sim.advance_to(k as f64 * 1e-3, excitation(k - 1)).unwrap();
        worst = worst.max((sim.state()[ANGLE] - expected[ANGLE]).abs());
    }
    worst
}

#[test]
fn bdf_matches_a_fine_rk4_reference() {
    let (x0, reference) = reference_movement();
    // The global error is about 20 rtol rad, so rtol = 1e-7 for a 1e-5 rad bound.
    let mut sim = ElbowSimulation::new(ElbowParameters::default(), x0, 0.0, 1e-7, 1e-9).unwrap();
    let worst = largest_angle_error(&mut sim, &reference);
    let travel = reference.iter().map(|x| x[ANGLE]).fold(0.0, f64::max) - 0.4;
    assert!(
        travel > 0.4,
        "the movement should be large, travel {travel}"
    );
    assert!(worst < 1e-5, "largest angle error {worst} rad");
}

#[test]
fn every_history_policy_matches_the_rk4_reference() {
    // The policies differ in how BDF crosses the input changes: rtol 1e-6, atol 1e-8.
    let (x0, reference) = reference_movement();
    for policy in [
        HistoryPolicy::KeepAcrossCalls,
        HistoryPolicy::RestartOnInputChange,
        HistoryPolicy::RestartEveryCall,
    ] {
        let mut sim =
            ElbowSimulation::new(ElbowParameters::default(), x0, 0.0, RTOL, ATOL).unwrap();
        sim.set_history_policy(policy);
        let worst = largest_angle_error(&mut sim, &reference);
        // Measured: 1.4e-6 rad keeping the history, 6.0e-5 restarting at order 1 at every
        // input change (the restarts cross the fast tendon transients at low order).
        let bound = match policy {
            HistoryPolicy::KeepAcrossCalls => 5e-6,
            _ => 1e-4,
        };
        assert!(worst < bound, "{policy:?}: largest angle error {worst} rad");
    }
}

#[test]
fn activations_follow_the_exact_solution_of_eq_4() {
    let p = plant();
    let mut sim = simulation_at(0.5, RTOL, ATOL);
    let dynamics = [
        p.parameters().flexor.activation,
        p.parameters().extensor.activation,
    ];
    let mut q = [0.0, 0.0];
    for k in 0..100 {
        let u = excitation(k);
        sim.advance_to((k + 1) as f64 * 1e-3, u).unwrap();
        for i in 0..2 {
            q[i] = dynamics[i].exact_step(q[i], u[i], 1e-3);
            assert!((sim.state()[i] - q[i]).abs() < 1e-14, "q[{i}] at step {k}");
        }
    }
}

#[test]
fn result_does_not_depend_on_the_communication_step() {
    let p = plant();
    let x0 = p.equilibrium_state(0.4).unwrap();
    let params = ElbowParameters::default();
    let mut fine = ElbowSimulation::new(params.clone(), x0, 0.0, RTOL, ATOL).unwrap();
    let mut coarse = ElbowSimulation::new(params, x0, 0.0, RTOL, ATOL).unwrap();
    let mut worst: f64 = 0.0;
    for block in 0..40 {
        // Inputs held for 10 ms, so both runs integrate the same piecewise-constant signal.
        let u = excitation(block * 10);
        for k in 0..10 {
            fine.advance_to((block * 10 + k + 1) as f64 * 1e-3, u)
                .unwrap();
        }
        coarse.advance_to((block + 1) as f64 * 1e-2, u).unwrap();
        let (a, b) = (fine.state(), coarse.state());
        worst = worst.max((a[ANGLE] - b[ANGLE]).abs());
    }
    assert!(worst < 1e-5, "1 ms and 10 ms runs differ by {worst} rad");
}

#[test]
fn flexor_flexes_and_extensor_extends() {
    let p = plant();
    let x0 = p.equilibrium_state(1.2).unwrap();
    let run = |u: [f64; 2]| {
        let mut sim =
            ElbowSimulation::new(ElbowParameters::default(), x0, 0.0, RTOL, ATOL).unwrap();
        sim.advance_to(0.1, u).unwrap();
        sim.state()[ANGLE]
    };
    let passive = run([0.0, 0.0]);
    assert!(run([0.5, 0.0]) > 1.2 && run([0.5, 0.0]) > passive);
    assert!(run([0.0, 0.5]) < passive);
}

#[test]
fn stops_keep_the_joint_in_range() {
    let mut sim = simulation_at(1.5, RTOL, ATOL);
    let (mut lo, mut hi) = (f64::MAX, f64::MIN);
    for k in 0..600 {
        let u = if k < 300 { [1.0, 0.0] } else { [0.0, 1.0] };
        sim.advance_to((k + 1) as f64 * 1e-3, u).unwrap();
        lo = lo.min(sim.state()[ANGLE]);
        hi = hi.max(sim.state()[ANGLE]);
    }
    assert!(hi > 2.9 && hi < std::f64::consts::PI, "max α = {hi}");
    assert!(lo < 0.2 && lo > 0.0, "min α = {lo}");
}

#[test]
fn esdirk34_at_its_defaults_matches_the_rk4_reference() {
    // ElbowPlant.fmu's defaults: ESDIRK34 with rtol 1e-5, atol 3e-7 (the accuracy BDF has at
    // rtol 1e-6, atol 1e-8; see the simulation module).
    let (x0, reference) = reference_movement();
    let mut sim = ElbowSimulation::new(ElbowParameters::default(), x0, 0.0, 1e-5, 3e-7).unwrap();
    sim.set_integrator(Integrator::Esdirk34);
    let worst = largest_angle_error(&mut sim, &reference);
    let stats = sim.statistics();
    assert!(worst < 1e-5, "largest angle error {worst} rad");
    // One step per communication interval or a few: the reason it is cheap.
    assert!(stats.steps < 3 * REFERENCE_MS, "{stats:?}");
}

#[test]
fn esdirk34_snapshots_continue_bit_identically() {
    let mut sim = simulation_at(0.5, 1e-5, 3e-7);
    sim.set_integrator(Integrator::Esdirk34);
    advance(&mut sim, 0..50);
    let snap = sim.snapshot();
    let json = serde_json::to_string(&snap).unwrap();
    // Inputs held across the snapshot's time too: a one-step method has no history to lose.
    let uninterrupted = advance(&mut sim, 50..120);
    sim.restore(&serde_json::from_str(&json).unwrap()).unwrap();
    assert_eq!(
        advance(&mut sim, 50..120).map(f64::to_bits),
        uninterrupted.map(f64::to_bits)
    );
}

/// A switching controller's excitations: flexor 0.2/0.4 and extensor 0.1/0.2, alternating
/// every millisecond.
fn jumping(k: usize) -> [f64; 2] {
    if k.is_multiple_of(2) {
        [0.2, 0.1]
    } else {
        [0.4, 0.2]
    }
}

/// ESDIRK34 from rest at 0.5 rad under [`jumping`] excitations for `calls` milliseconds.
fn jumping_run(sim: &mut ElbowSimulation, calls: std::ops::Range<usize>) -> Vec<f64> {
    calls
        .map(|k| {
            sim.advance_to((k + 1) as f64 * 1e-3, jumping(k)).unwrap();
            sim.state()[ANGLE]
        })
        .collect()
}

#[test]
fn jumping_excitations_start_each_call_with_the_learned_first_step() {
    // The carried step overshoots the tendon transient a jump starts, so each call's first
    // attempt failed about twice; the learned first step passes, and is as accurate.
    let calls = 400;
    let mut tight = simulation_at(0.5, 1e-11, 1e-13);
    tight.set_integrator(Integrator::Esdirk34);
    let reference = jumping_run(&mut tight, 0..calls);
    let mut sim = simulation_at(0.5, 1e-5, 3e-7);
    sim.set_integrator(Integrator::Esdirk34);
    let angles = jumping_run(&mut sim, 0..calls);
    let worst = angles
        .iter()
        .zip(&reference)
        .map(|(a, r)| (a - r).abs())
        .fold(0.0, f64::max);
    let stats = sim.statistics();
    assert!(worst < 1.5e-6, "largest angle error {worst} rad");
    assert!(stats.error_test_failures < calls / 2, "{stats:?}");
    assert!(stats.newton_iterations < 20 * calls, "{stats:?}");
    assert!(sim.snapshot().first_step.is_some());
}

#[test]
fn a_learned_first_step_is_restored_bit_identically() {
    let mut sim = simulation_at(0.5, 1e-5, 3e-7);
    sim.set_integrator(Integrator::Esdirk34);
    jumping_run(&mut sim, 0..50);
    let snap = sim.snapshot();
    assert!(snap.first_step.is_some());
    let json = serde_json::to_string(&snap).unwrap();
    let uninterrupted = jumping_run(&mut sim, 50..120);
    let mut fresh = simulation_at(1.0, 1e-5, 3e-7);
    fresh.set_integrator(Integrator::Esdirk34);
    fresh
        .restore(&serde_json::from_str(&json).unwrap())
        .unwrap();
    let restored = jumping_run(&mut fresh, 50..120);
    assert_eq!(
        restored.iter().map(|a| a.to_bits()).collect::<Vec<_>>(),
        uninterrupted
            .iter()
            .map(|a| a.to_bits())
            .collect::<Vec<_>>()
    );
}

#[test]
fn restoring_a_snapshot_is_bit_reproducible() {
    let mut sim = simulation_at(0.5, RTOL, ATOL);
    // Restarting at input changes makes (t, x, h) the whole integrator state at those points.
    sim.set_history_policy(HistoryPolicy::RestartOnInputChange);
    advance(&mut sim, 0..50);
    let snap = sim.snapshot();
    let json = serde_json::to_string(&snap).unwrap();
    let run = |sim: &mut ElbowSimulation| advance(sim, 50..120);
    let uninterrupted = run(&mut sim);
    sim.restore(&snap).unwrap();
    let first = run(&mut sim);
    sim.restore(&serde_json::from_str(&json).unwrap()).unwrap();
    let second = run(&mut sim);
    assert_eq!(first.map(f64::to_bits), second.map(f64::to_bits));
    // The inputs change at the snapshot's time, so the uninterrupted run restarted there too.
    assert_eq!(first.map(f64::to_bits), uninterrupted.map(f64::to_bits));
    // A fresh simulation restored from the snapshot is the same computation.
    let mut fresh =
        ElbowSimulation::new(ElbowParameters::default(), snap.state, 0.0, 1e-3, 1e-3).unwrap();
    fresh.set_history_policy(HistoryPolicy::RestartOnInputChange);
    fresh.restore(&snap).unwrap();
    assert_eq!(run(&mut fresh).map(f64::to_bits), first.map(f64::to_bits));
    // Keeping the history across calls is also reproducible from a snapshot.
    sim.set_history_policy(HistoryPolicy::KeepAcrossCalls);
    sim.restore(&snap).unwrap();
    let kept = run(&mut sim);
    sim.restore(&snap).unwrap();
    assert_eq!(run(&mut sim).map(f64::to_bits), kept.map(f64::to_bits));
}

#[test]
fn bad_inputs_give_named_errors() {
    let p = plant();
    let x0 = p.equilibrium_state(0.5).unwrap();
    let mut sim = ElbowSimulation::new(ElbowParameters::default(), x0, 0.0, RTOL, ATOL).unwrap();
    let message = |e: PlantError| e.to_string();
    let e = message(sim.advance_to(0.001, [1.5, 0.0]).unwrap_err());
    assert!(
        e.contains("u_f") && e.contains("1.5") && e.contains("[0, 1]"),
        "{e}"
    );
    let e = message(sim.advance_to(0.001, [0.0, f64::NAN]).unwrap_err());
    assert!(e.contains("u_e") && e.contains("NaN"), "{e}");
    assert_eq!(sim.time(), 0.0);
    sim.advance_to(0.002, [0.1, 0.1]).unwrap();
    let e = message(sim.advance_to(0.001, [0.1, 0.1]).unwrap_err());
    assert!(e.contains("t_end"), "{e}");

    let mut bad = x0;
    bad[ANGLE] = f64::NAN;
    let e = message(sim.set_state(0.0, bad).unwrap_err());
    assert!(e.contains("joint angle") && e.contains("NaN"), "{e}");
    bad[ANGLE] = 3.5;
    assert!(message(sim.set_state(0.0, bad).unwrap_err()).contains("[0, π)"));

    let mut params = ElbowParameters::default();
    params.joint.segment_mass = -2.0;
    let e = message(params.validate().unwrap_err());
    assert!(e.contains("joint.segment_mass") && e.contains("-2"), "{e}");
    let mut params = ElbowParameters::default();
    params.extensor.tendon.stiffness = f64::NAN;
    assert!(message(ElbowPlant::new(params).unwrap_err()).contains("extensor.tendon.stiffness"));
    let mut params = ElbowParameters::default();
    params.flexor.path.fixed_length = 0.0;
    let e = message(params.validate().unwrap_err());
    assert!(
        e.contains("flexor.path.fixed_length") && e.contains("FL > 0"),
        "{e}"
    );
    let e = message(sim.set_tolerances(0.0, 1e-8).unwrap_err());
    assert!(e.contains("rtol"), "{e}");
}

#[test]
fn many_muscles_integrate_like_a_fine_rk4() {
    // Six muscles: the Newton systems go through the block elimination (block_lu), for both
    // integrators; the result must follow a classical RK4 reference of the same equations.
    let mut parameters = spread_muscles(6, (300.0, 40.0), (0.04, 0.003));
    for m in &mut parameters.muscles {
        m.tendon.stiffness = m.contractile.max_isometric_force / (0.04 * m.tendon.slack_length);
    }
    let p = SingleJointPlant::new(parameters).unwrap();
    let x0 = p.equilibrium_state(0.6).unwrap();
    let inputs = |k: usize| -> Vec<f64> {
        (0..6)
            .map(|i| {
                let flexor = i % 2 == 0;
                let burst = if (k < 120) == flexor { 0.15 } else { 0.02 };
                burst + 0.01 * ((k * (i + 1)) as f64 * 0.3).sin()
            })
            .collect()
    };
    let ms = 250;
    let reference = rk4(|x, u, d| p.derivatives(x, u, d), &x0, inputs, 100, ms);
    let angle = 6; // after the six activations
    let travel = reference
        .iter()
        .map(|x| (x[angle] - 0.6).abs())
        .fold(0.0, f64::max);
    assert!(
        travel > 0.2,
        "the movement should be large, travel {travel}"
    );
    for (integrator, rtol, atol) in [
        (Integrator::Bdf, 1e-7, 1e-9),
        (Integrator::Esdirk34, 1e-5, 3e-7),
    ] {
        let mut sim = SingleJointSimulation::new(p.clone(), &x0, 0.0, rtol, atol).unwrap();
        sim.set_integrator(integrator);
        let mut worst: f64 = 0.0;
        for k in 0..ms {
            sim.advance_to((k + 1) as f64 * 1e-3, &inputs(k)).unwrap();
            worst = worst.max((sim.state()[angle] - reference[k + 1][angle]).abs());
        }
        assert!(
            worst < 1e-5,
            "{integrator:?}: largest angle error {worst} rad"
        );
    }
}

#[test]
fn many_muscles_reuse_the_same_components() {
    // Five flexors and five extensors with spread parameters; the JVP is exact here too.
    let p = SingleJointPlant::new(spread_muscles(10, (200.0, 50.0), (0.03, 0.003))).unwrap();
    let n = p.state_dimension();
    assert_eq!(n, 32);
    let mut x = p
        .static_state(1.1, &[0.3, 0.1, 0.5, 0.0, 0.2, 0.9, 0.4, 0.4, 0.0, 1.0])
        .unwrap();
    x[11] = 1.5;
    let u: Vec<f64> = (0..10).map(|i| i as f64 / 10.0).collect();
    let jac = p.jacobian(&x, &u);
    let h = 1e-7;
    for j in 0..n {
        let (mut xp, mut xm) = (x.clone(), x.clone());
        xp[j] += h;
        xm[j] -= h;
        let (mut fp, mut fm) = (vec![0.0; n], vec![0.0; n]);
        p.derivatives(&xp, &u, &mut fp);
        p.derivatives(&xm, &u, &mut fm);
        for k in 0..n {
            let fd = (fp[k] - fm[k]) / (2.0 * h);
            assert!(
                (fd - jac[(k, j)]).abs() < 1e-6 * (1.0 + fd.abs()),
                "J[{k},{j}]"
            );
        }
    }
}

#[test]
fn simulation_is_send() {
    fn assert_send<T: Send>() {}
    assert_send::<ElbowSimulation>();
}

#[test]
fn a_restart_forgets_the_kept_history() {
    // Constant inputs let BDF keep (and raise the order of) its history; the snapshot is taken
    // there, and the inputs change right after. Restarting the running simulation and
    // restoring the snapshot into a fresh one must then be the same computation.
    for integrator in [Integrator::Bdf, Integrator::Esdirk34] {
        let p = plant();
        let new = |x0, t0| {
            let mut sim =
                ElbowSimulation::new(ElbowParameters::default(), x0, t0, 1e-5, 3e-7).unwrap();
            sim.set_integrator(integrator);
            sim.set_history_policy(HistoryPolicy::RestartOnInputChange);
            sim
        };
        let mut sim = new(p.equilibrium_state(1.5).unwrap(), 0.0);
        for k in 0..30 {
            sim.advance_to((k + 1) as f64 * 1e-3, [0.2, 0.0]).unwrap();
        }
        let snap = sim.snapshot();
        let run = |sim: &mut ElbowSimulation| {
            for k in 30..80 {
                let u = [0.1 + 0.5 * (k % 7) as f64 / 7.0, 0.05 * (k % 3) as f64];
                sim.advance_to((k + 1) as f64 * 1e-3, u).unwrap();
            }
            sim.state()
        };
        let uninterrupted = run(&mut sim);
        let mut fresh = new(snap.state, snap.time);
        fresh.restore(&snap).unwrap();
        assert_eq!(
            run(&mut fresh).map(f64::to_bits),
            uninterrupted.map(f64::to_bits),
            "{integrator:?}"
        );
    }
}

#[test]
fn a_failed_step_keeps_the_state_and_the_next_step_recovers() {
    // Tolerances no step can meet make the solver give up (its step shrinks below the minimum).
    // The call reports a solver error with the time, the simulation stays where it was, and
    // with sane tolerances again the run continues as if the failure had not happened (for
    // ESDIRK34 bit for bit: each call starts from (t, x, h) alone).
    for integrator in [Integrator::Bdf, Integrator::Esdirk34] {
        let new = || {
            let mut sim = simulation_at(1.0, 1e-5, 3e-7);
            sim.set_integrator(integrator);
            sim
        };
        let (mut failing, mut clean) = (new(), new());
        let both = |failing: &mut ElbowSimulation, clean: &mut ElbowSimulation, steps| {
            for k in steps {
                for sim in [&mut *failing, &mut *clean] {
                    advance(sim, k..k + 1);
                }
            }
        };
        both(&mut failing, &mut clean, 0..20);
        let before = failing.state();
        failing.set_tolerances(1e-300, 1e-300).unwrap();
        let error = failing.advance_to(0.021, excitation(20)).unwrap_err();
        assert!(
            matches!(error, PlantError::Solver { time, .. } if time == 0.02),
            "{integrator:?}: {error}"
        );
        assert_eq!(failing.state(), before);
        assert_eq!(failing.time(), 0.02);
        failing.set_tolerances(1e-5, 3e-7).unwrap();
        both(&mut failing, &mut clean, 20..40);
        let gap = (failing.state()[ANGLE] - clean.state()[ANGLE]).abs();
        if integrator == Integrator::Esdirk34 {
            assert_eq!(
                failing.state().map(f64::to_bits),
                clean.state().map(f64::to_bits)
            );
        } else {
            assert!(gap < 1e-5, "{integrator:?}: {gap}");
        }
    }
}
