//! The forward-dynamic arm plant: its Jacobian against differences of its right-hand side, the
//! equilibrium it starts from, the muscle torques against the moment arms, and a restored
//! snapshot continuing bit for bit. On the shipped forearm (always) and arm26 (with ../shared).

use std::path::Path;
use std::sync::Arc;

use plant::integration::arm_simulation::ArmSimulation;
use plant::models::arm_plant::ArmPlant;
use plant::models::musculoskeletal::Musculoskeletal;

fn forearm() -> Arc<ArmPlant> {
    Arc::new(ArmPlant::new(Musculoskeletal::forearm()).unwrap())
}

fn arm26() -> Option<Arc<ArmPlant>> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/models/opensim/arm26.osim");
    if !path.exists() {
        eprintln!(
            "skipped: {} is absent (../shared is not in this checkout)",
            path.display()
        );
        return None;
    }
    Some(Arc::new(
        ArmPlant::new(Musculoskeletal::load(&path, &[]).unwrap()).unwrap(),
    ))
}

/// A state off equilibrium: muscles activated, stretched or shortened, the joints moving.
fn test_state(plant: &ArmPlant) -> (Vec<f64>, Vec<f64>) {
    let (n, m) = (plant.n_coordinates(), plant.n_muscles());
    let q0: Vec<f64> = plant
        .body()
        .free_coordinates()
        .iter()
        .map(|c| 0.4 * c.range[0] + 0.6 * c.range[1])
        .collect();
    let a0: Vec<f64> = (0..m).map(|j| 0.1 + 0.5 * (j as f64 / m as f64)).collect();
    let mut x = plant.equilibrium_state(&q0, &vec![0.0; n], &a0).unwrap();
    for c in 0..n {
        x[n + c] = 0.3 * (c as f64 + 1.0) * if c % 2 == 0 { 1.0 } else { -1.0 };
    }
    // Every fibre off its equilibrium, where the force-velocity curve's slope jumps.
    for j in 0..m {
        let sign = if j % 2 == 0 { 1.0 } else { -1.0 };
        x[2 * n + m + j] *= 1.0 + sign * 0.01 * (1.0 + (j % 3) as f64);
    }
    let u: Vec<f64> = (0..m)
        .map(|j| if j % 2 == 0 { 0.8 } else { 0.02 })
        .collect();
    (x, u)
}

fn check_jacobian(plant: &ArmPlant) {
    let (x, u) = test_state(plant);
    let size = plant.n_states();
    let tau: Vec<f64> = (0..plant.n_coordinates()).map(|c| 0.5 - c as f64).collect();
    let point = plant.evaluate(&x, &u, &tau).unwrap();
    let mut jacobian = vec![0.0; size * size];
    plant
        .jacobian(&point, &x, &tau, |r, c, v| jacobian[r * size + c] = v)
        .unwrap();
    let (mut plus, mut minus) = (vec![0.0; size], vec![0.0; size]);
    for c in 0..size {
        // Path lengths through wrapping carry round-off near 1e-7 relative: a coordinate's
        // step must be far above it.
        let h = if c < plant.n_coordinates() {
            1e-4
        } else {
            1e-6 * x[c].abs().max(1e-2)
        };
        let mut shifted = x.clone();
        shifted[c] = x[c] + h;
        plant.derivatives(&shifted, &u, &tau, &mut plus).unwrap();
        shifted[c] = x[c] - h;
        plant.derivatives(&shifted, &u, &tau, &mut minus).unwrap();
        for r in 0..size {
            let difference = (plus[r] - minus[r]) / (2.0 * h);
            let exact = jacobian[r * size + c];
            let scale = difference.abs().max(exact.abs()).max(1.0);
            // The q columns are forward differences themselves (see the plant's docs).
            let n = plant.n_coordinates();
            let tolerance = if c < n { 2e-3 } else { 1e-4 };
            assert!(
                (difference - exact).abs() <= tolerance * scale,
                "d {}/d {}: Jacobian {exact}, differences {difference}",
                plant.state_name(r),
                plant.state_name(c)
            );
        }
    }
}

#[test]
fn the_jacobian_matches_differences_of_the_right_hand_side() {
    check_jacobian(&forearm());
    if let Some(arm26) = arm26() {
        check_jacobian(&arm26);
    }
}

#[test]
fn muscles_start_in_equilibrium_and_their_torque_is_the_moment_arms_times_the_forces() {
    for plant in [Some(forearm()), arm26()].into_iter().flatten() {
        let (n, m) = (plant.n_coordinates(), plant.n_muscles());
        let q0 = plant.dynamics().default_coordinates();
        let x = plant
            .equilibrium_state(&q0, &vec![0.0; n], &vec![0.2; m])
            .unwrap();
        let o = plant.evaluate(&x, &vec![0.2; m], &vec![0.0; n]).unwrap();
        for (j, f) in o.fibers.iter().enumerate() {
            assert!(
                f.fiber_velocity.abs() < 1e-6,
                "{}: {f:?}",
                plant.muscle_names()[j]
            );
        }
        for c in 0..n {
            let expected: f64 = (0..m)
                .map(|j| o.geometry.moment_arms[(c, j)] * o.fibers[j].tendon_force)
                .sum();
            assert!((o.muscle_torques[c] - expected).abs() < 1e-9 * expected.abs().max(1.0));
        }
    }
}

#[test]
fn a_restored_snapshot_continues_bit_for_bit() {
    let plant = forearm();
    let (x0, u) = test_state(&plant);
    let tau = vec![0.0; plant.n_coordinates()];
    let mut sim = ArmSimulation::new(plant.clone(), &x0, 0.0, 1e-6, 1e-6).unwrap();
    for k in 1..=20 {
        sim.advance_to(k as f64 * 1e-3, &u, &tau).unwrap();
    }
    let saved = sim.snapshot();
    let run = |sim: &mut ArmSimulation| -> Vec<u64> {
        let mut bits = Vec::new();
        for k in 21..=40 {
            let u: Vec<f64> = u
                .iter()
                .map(|v| v * (1.0 + 0.01 * (k % 3) as f64))
                .collect();
            sim.advance_to(k as f64 * 1e-3, &u, &tau).unwrap();
            bits.extend(sim.state().iter().map(|v| v.to_bits()));
        }
        bits
    };
    let first = run(&mut sim);
    sim.restore(&saved).unwrap();
    assert_eq!(run(&mut sim), first);
    let mut fresh = ArmSimulation::new(plant.clone(), &x0, 0.0, 1e-6, 1e-6).unwrap();
    fresh.restore(&saved).unwrap();
    assert_eq!(run(&mut fresh), first);
}

#[test]
fn bad_states_and_inputs_are_refused_by_name() {
    let plant = forearm();
    let (n, m) = (plant.n_coordinates(), plant.n_muscles());
    let (x, u) = test_state(&plant);
    let mut bad = x.clone();
    bad[2 * n + 3] = f64::NAN;
    let err = ArmSimulation::new(plant.clone(), &bad, 0.0, 1e-6, 1e-6)
        .err()
        .unwrap();
    assert!(err.to_string().contains("a_BRD"), "{err}");
    let err = plant
        .equilibrium_state(&x[..n], &x[n..2 * n], &vec![1.5; m])
        .unwrap_err();
    assert!(err.to_string().contains("a_BIClong"), "{err}");
    let mut sim = ArmSimulation::new(plant.clone(), &x, 0.0, 1e-6, 1e-6).unwrap();
    let err = sim
        .advance_to(1e-3, &u[..m - 1], &vec![0.0; n])
        .unwrap_err();
    assert!(err.to_string().contains("excitations"), "{err}");
    assert_eq!(sim.state(), &x[..]);
}

#[test]
fn excitations_jumping_every_step_never_fail_the_plant() {
    let plant = forearm();
    let (n, m) = (plant.n_coordinates(), plant.n_muscles());
    let q0 = plant.dynamics().default_coordinates();
    let x0 = plant
        .equilibrium_state(&q0, &vec![0.0; n], &vec![0.05; m])
        .unwrap();
    let mut sim = ArmSimulation::new(plant.clone(), &x0, 0.0, 1e-6, 1e-6).unwrap();
    let mut seed = 12345u64;
    let mut next = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for k in 1..=1000 {
        let u: Vec<f64> = (0..m)
            .map(|_| if next() < 0.5 { 0.0 } else { next() })
            .collect();
        let tau: Vec<f64> = (0..n).map(|_| 4.0 * (next() - 0.5)).collect();
        sim.advance_to(k as f64 * 1e-3, &u, &tau)
            .unwrap_or_else(|e| panic!("step {k}: {e}"));
    }
    assert!(sim.state().iter().all(|v| v.is_finite()));
}
