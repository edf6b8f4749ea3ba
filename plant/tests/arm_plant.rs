//! The forward-dynamic arm plant: its Jacobian against differences of its right-hand side, the
//! equilibrium it starts from, the muscle torques against the moment arms, and a restored
//! snapshot continuing bit for bit. On the shipped forearm (always) and arm26 (with ../shared).
//! With ../shared, the MoBL forearm: its Jacobian with rigid-tendon Millard muscles (its PECM1
//! and, in a copy of the file, elbow and wrist muscles made rigid), the lengthening speed against
//! the path's, and 1 s under smooth excitations on a path surrogate (a coarse fit, a few seconds;
//! `cosim export plant --path-surrogate`'s default fit takes about 40 s, measured in
//! tests/bench/arm_plant_vs_opensim.py instead).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use plant::integration::arm_simulation::ArmSimulation;
use plant::models::arm_plant::{ArmMuscle, ArmPlant};
use plant::models::musculoskeletal::Musculoskeletal;
use plant::models::path_surrogate::{PathSurrogate, SurrogateSettings};

mod common {
    pub mod lcg;
}
use common::lcg::Lcg;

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

/// A Jacobian from the posture part of another state: the muscles' own partials exactly as
/// the whole Jacobian's (bit for bit); where only the muscle states differ (the same
/// posture), the rest within 5 % (the forces' moment about the moving posture is the other
/// state's).
#[test]
fn a_jacobian_from_another_state_s_posture_part_keeps_the_muscles_partials_exact() {
    use plant::models::arm_plant::JacobianPosture;
    let plant = forearm();
    let (n, m, size) = (plant.n_coordinates(), plant.n_muscles(), plant.n_states());
    let (x, u) = test_state(&plant);
    let tau = vec![0.0; n];
    let jacobian_at = |state: &[f64], posture: Option<&[f64]>| -> Vec<f64> {
        let point = plant.evaluate(state, &u, &tau).unwrap();
        let mut out = vec![0.0; size * size];
        let mut set = |r: usize, c: usize, v: f64| out[r * size + c] = v;
        match posture {
            None => plant.jacobian(&point, state, &tau, set).unwrap(),
            Some(other) => {
                let mut part = JacobianPosture::default();
                let earlier = plant.evaluate(other, &u, &tau).unwrap();
                plant
                    .jacobian_posture_into(&earlier, other, &tau, &mut part)
                    .unwrap();
                plant.jacobian_from_posture(&point, &part, &mut set);
            }
        }
        out
    };
    let muscle = |i: usize| i >= 2 * n;
    // The muscle states changed as over a few milliseconds.
    let mut tensed = x.clone();
    for j in 0..m {
        tensed[2 * n + j] *= 1.05;
        tensed[2 * n + m + j] *= 1.001;
    }
    let mut moved = tensed.clone();
    for c in 0..n {
        moved[c] += 0.005;
        moved[n + c] += 0.2;
    }
    for (state, same_posture) in [(&tensed, true), (&moved, false)] {
        let (whole, reused) = (jacobian_at(state, None), jacobian_at(state, Some(&x)));
        for r in 0..size {
            for c in 0..size {
                let (a, b) = (whole[r * size + c], reused[r * size + c]);
                let name = || format!("d {}/d {}", plant.state_name(r), plant.state_name(c));
                if muscle(r) && muscle(c) {
                    assert_eq!(a.to_bits(), b.to_bits(), "{}: {a} vs {b}", name());
                } else if same_posture {
                    let scale = a.abs().max(b.abs()).max(1.0);
                    assert!((a - b).abs() <= 5e-2 * scale, "{}: {a} vs {b}", name());
                }
            }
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

/// Restored into the same simulation, a new one, one made with other tolerances, and through
/// serde, a snapshot continues bit for bit.
#[test]
fn a_restored_snapshot_continues_bit_for_bit() {
    let plant = forearm();
    let (x0, u) = test_state(&plant);
    let tau = vec![0.0; plant.n_coordinates()];
    let excitations = |k: usize| -> Vec<f64> {
        u.iter()
            .map(|v| v * (1.0 + 0.01 * (k % 3) as f64))
            .collect()
    };
    for saved_at in [20, 22] {
        let mut sim = ArmSimulation::new(plant.clone(), &x0, 0.0, 1e-6, 1e-6).unwrap();
        for k in 1..=saved_at {
            sim.advance_to(k as f64 * 1e-3, &excitations(k), &tau)
                .unwrap();
        }
        let saved = sim.snapshot();
        let run = |sim: &mut ArmSimulation| -> Vec<u64> {
            let mut bits = Vec::new();
            for k in saved_at + 1..=saved_at + 20 {
                sim.advance_to(k as f64 * 1e-3, &excitations(k), &tau)
                    .unwrap();
                bits.extend(sim.state().iter().map(|v| v.to_bits()));
            }
            bits
        };
        let first = run(&mut sim);
        sim.restore(&saved).unwrap();
        assert_eq!(run(&mut sim), first, "restored in place at step {saved_at}");
        let mut fresh = ArmSimulation::new(plant.clone(), &x0, 0.0, 1e-6, 1e-6).unwrap();
        fresh.restore(&saved).unwrap();
        assert_eq!(
            run(&mut fresh),
            first,
            "restored in a new one at {saved_at}"
        );
        let text = serde_json::to_string(&saved).unwrap();
        let mut other = ArmSimulation::new(plant.clone(), &x0, 0.0, 1e-4, 1e-4).unwrap();
        other
            .restore(&serde_json::from_str(&text).unwrap())
            .unwrap();
        assert_eq!(
            run(&mut other),
            first,
            "through serde, other tolerances, {saved_at}"
        );
    }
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
    let mut random = Lcg(12345);
    let mut next = || random.next_f64();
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

fn mobl_file() -> Option<PathBuf> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/models/opensim/reference/MOBL_ARMS_41_forearm.osim");
    if path.exists() {
        Some(path)
    } else {
        eprintln!(
            "skipped: {} is absent (../shared is not in this checkout)",
            path.display()
        );
        None
    }
}

/// Elbow and wrist muscles of the MoBL forearm made rigid in the copy of the file.
const MADE_RIGID: [&str; 6] = ["BIClong", "BRA", "TRIlong", "ECRL", "FCU", "PT"];

/// The MoBL forearm with `MADE_RIGID`'s tendons rigid as well as PECM1's (the file's only
/// rigid tendon, spanning the locked shoulder only), from a copy of the file.
fn mobl_with_rigid_tendons() -> Option<Arc<ArmPlant>> {
    let path = mobl_file()?;
    let text = std::fs::read_to_string(&path).unwrap();
    let mut edited = String::with_capacity(text.len());
    let mut rest = text.as_str();
    let mut made = 0;
    while let Some(start) = rest.find("<Millard2012EquilibriumMuscle name=\"") {
        let (head, tail) = rest.split_at(start);
        edited.push_str(head);
        let end = tail.find("</Millard2012EquilibriumMuscle>").unwrap();
        let (block, after) = tail.split_at(end);
        let name = block.split('"').nth(1).unwrap();
        if MADE_RIGID.contains(&name) {
            let flag = "<ignore_tendon_compliance>false</ignore_tendon_compliance>";
            assert!(block.contains(flag), "{name}");
            edited.push_str(&block.replace(
                flag,
                "<ignore_tendon_compliance>true</ignore_tendon_compliance>",
            ));
            made += 1;
        } else {
            edited.push_str(block);
        }
        rest = after;
    }
    edited.push_str(rest);
    assert_eq!(made, MADE_RIGID.len());
    let dir = std::env::temp_dir().join(format!("arm_plant_rigid_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let copy = dir.join("MOBL_rigid.osim");
    std::fs::write(&copy, edited).unwrap();
    // The file names its geometry folder relatively; the plant needs no meshes.
    let body = Musculoskeletal::load(&copy, &[]).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    let plant = ArmPlant::new(body).unwrap();
    Some(Arc::new(plant))
}

#[test]
fn the_jacobian_with_rigid_tendons_matches_differences_of_the_right_hand_side() {
    let Some(plant) = mobl_with_rigid_tendons() else {
        return;
    };
    let rigid: Vec<&str> = plant
        .muscles()
        .iter()
        .zip(plant.muscle_names())
        .filter(|(m, _)| m.is_rigid_tendon())
        .map(|(_, n)| n.as_str())
        .collect();
    assert_eq!(rigid.len(), MADE_RIGID.len() + 1, "{rigid:?}");
    assert!(rigid.contains(&"PECM1"));
    // The test state moves every joint: the rigid tendons' forces depend on q̇.
    let (x, u) = test_state(&plant);
    let n = plant.n_coordinates();
    let point = plant.evaluate(&x, &u, &vec![0.0; n]).unwrap();
    let names = plant.muscle_names();
    let moving = (0..plant.n_muscles())
        .filter(|&j| {
            MADE_RIGID.contains(&names[j].as_str())
                && point.direct_partials[j].d_force_d_lengthening_speed != 0.0
                && point.lengthening_speeds[j].abs() > 1e-3
        })
        .count();
    assert!(
        moving >= 3,
        "{moving} rigid tendons lengthening with a force"
    );
    check_jacobian(&plant);
}

/// l̇_mt = -Aᵀ q̇ against the path lengths' central differences along q̇.
#[test]
fn lengthening_speeds_are_the_paths_rate_of_change() {
    let Some(path) = mobl_file() else {
        return;
    };
    let plant = ArmPlant::new(Musculoskeletal::load(&path, &[]).unwrap()).unwrap();
    let (x, u) = test_state(&plant);
    let n = plant.n_coordinates();
    let point = plant.evaluate(&x, &u, &vec![0.0; n]).unwrap();
    let h = 1e-4;
    let along = |s: f64| -> Vec<f64> {
        let q: Vec<f64> = (0..n).map(|c| x[c] + s * x[n + c]).collect();
        plant.geometry(&q).unwrap().lengths.as_slice().to_vec()
    };
    let (plus, minus) = (along(h), along(-h));
    let mut agreeing = 0;
    for (j, name) in plant.muscle_names().iter().enumerate() {
        let difference = (plus[j] - minus[j]) / (2.0 * h);
        let ours = point.lengthening_speeds[j];
        let error = (ours - difference).abs();
        if error <= 1e-6 * difference.abs().max(1e-3) {
            agreeing += 1;
        }
        // Where a path wraps, the virtual-work moment arm (OpenSim's, whose lengthening speed
        // sums the path points' velocities along the path the same way) differs from the
        // length's derivative: by up to 23 % of it, or 7e-4 m/s, at this state (FPL, FCU).
        assert!(
            error <= 0.25 * difference.abs().max(1e-2),
            "{name}: -Aᵀq̇ = {ours} m/s against dl/dt = {difference} m/s"
        );
    }
    // The 15 shoulder muscles do not move, and 14 forearm paths agree to round-off here.
    eprintln!("{agreeing} of {} muscles agree to 1e-6", plant.n_muscles());
    assert!(agreeing >= 25, "{agreeing} muscles agree to 1e-6");
}

/// The MoBL forearm (PECM1's rigid tendon, 49 elastic ones) for 1 s at 1 ms steps under smooth
/// excitations, its paths from a coarse surrogate fit: every state stays finite and the
/// rigid-tendon muscles' fibre slots track the fibre length their paths give.
#[test]
fn mobl_forearm_with_its_rigid_tendon_runs_1_s_on_a_path_surrogate() {
    let Some(path) = mobl_file() else {
        return;
    };
    let body = Musculoskeletal::load(&path, &[]).unwrap();
    let settings = SurrogateSettings {
        spacing: 0.1,
        line_spacing: 0.1,
        max_samples: 2000,
        random_probes: 200,
        ..SurrogateSettings::default()
    };
    let start = Instant::now();
    let surrogate = PathSurrogate::fit(&body, &settings).unwrap();
    let fit = start.elapsed().as_secs_f64();
    let plant = Arc::new(
        ArmPlant::new(body)
            .unwrap()
            .with_path_surrogate(surrogate)
            .unwrap(),
    );
    let (n, m) = (plant.n_coordinates(), plant.n_muscles());
    let rigid: Vec<usize> = (0..m)
        .filter(|&j| plant.muscles()[j].is_rigid_tendon())
        .collect();
    assert_eq!(rigid.len(), 1);
    let q0 = plant.dynamics().default_coordinates();
    let excitation = |j: usize, t: f64| {
        0.05 + 0.1 * (1.0 + (std::f64::consts::TAU * (1.0 + 0.1 * j as f64) * t).sin())
    };
    let u0: Vec<f64> = (0..m).map(|j| excitation(j, 0.0)).collect();
    let x0 = plant.equilibrium_state(&q0, &vec![0.0; n], &u0).unwrap();
    let mut sim = ArmSimulation::new(plant.clone(), &x0, 0.0, 1e-6, 1e-6).unwrap();
    let tau = vec![0.0; n];
    let start = Instant::now();
    let cpu_start = thread_cpu_seconds();
    for k in 1..=1000 {
        let t = (k - 1) as f64 * 1e-3;
        let u: Vec<f64> = (0..m).map(|j| excitation(j, t)).collect();
        sim.advance_to(k as f64 * 1e-3, &u, &tau)
            .unwrap_or_else(|e| panic!("step {k}: {e}"));
    }
    let run = start.elapsed().as_secs_f64();
    let cpu = thread_cpu_seconds().map(|end| end - cpu_start.unwrap_or(end));
    let x = sim.state();
    assert!(x.iter().all(|v| v.is_finite()));
    let geometry = plant.geometry(&x[..n]).unwrap();
    for &j in &rigid {
        let ArmMuscle::Millard(muscle) = &plant.muscles()[j] else {
            panic!("a rigid tendon is a Millard muscle");
        };
        let kinematic = muscle.rigid_tendon_fiber_length(geometry.lengths[j]).0;
        assert!(
            (x[2 * n + m + j] - kinematic).abs() <= 1e-6,
            "{}: slot {} against {kinematic}",
            plant.muscle_names()[j],
            x[2 * n + m + j]
        );
    }
    let moved: f64 = (0..n).map(|c| (x[c] - q0[c]).abs()).fold(0.0, f64::max);
    eprintln!(
        "MoBL forearm ({n} coordinates, {m} muscles, {} rigid), coarse surrogate fitted in \
         {fit:.1} s: 1 s at 1 ms steps in {run:.3} s ({:.0} us per step, debug builds slower; \
         this thread's CPU time {:.3} s), largest angle change {moved:.3} rad, {:?}",
        rigid.len(),
        run * 1e3,
        cpu.unwrap_or(f64::NAN),
        sim.statistics()
    );
}

/// This thread's CPU time (user and system) [s] from /proc (Linux; 10 ms resolution), which a
/// loaded machine inflates less than the wall time.
fn thread_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// The tendon force alone (what the controller's prediction ends on) is fiber_dynamics' tendon
/// force and its fibre-length partial, bit for bit, for Thelen and Millard muscles, from
/// slack tendons through the toe region to stretched ones and below the minimum fibre length.
#[test]
fn tendon_force_alone_matches_the_full_evaluation() {
    use plant::muscle::millard::{MillardMuscle, MillardParameters};
    use plant::muscle::thelen::{ThelenMuscle, ThelenParameters};
    let (f0, lopt, ls, alpha) = (600.0, 0.1, 0.2, 0.3);
    let muscles = [
        ArmMuscle::Thelen(
            ThelenMuscle::new(ThelenParameters::with_defaults(f0, lopt, ls, alpha)).unwrap(),
        ),
        ArmMuscle::Millard(Box::new(
            MillardMuscle::new(MillardParameters::with_defaults(f0, lopt, ls, alpha)).unwrap(),
        )),
    ];
    for muscle in &muscles {
        let mut compared = 0;
        for i in 0..=40 {
            let fiber = 0.002 + 0.2 * i as f64 / 40.0;
            for k in 0..=40 {
                let path = 0.15 + 0.25 * k as f64 / 40.0;
                let full = muscle.fiber_dynamics(0.4, fiber, path);
                let (force, slope) = muscle.tendon_force(fiber, path);
                assert_eq!(
                    force.to_bits(),
                    full.tendon_force.to_bits(),
                    "{fiber} {path}"
                );
                assert_eq!(slope.to_bits(), full.d_force_d_fiber_length.to_bits());
                compared += usize::from(force > 0.0);
            }
        }
        assert!(compared > 100, "the grid stretches the tendon");
    }
}

/// ∂ȧ/∂u of `activation_rate_partials` (1/τ of u's branch) against a difference of the rate on
/// that branch, and its rate and ∂ȧ/∂a equal to `activation_rate`'s, for both muscle classes.
#[test]
fn the_activation_rate_s_excitation_partial_is_the_branch_s_inverse_time_constant() {
    use plant::muscle::millard::{MillardMuscle, MillardParameters};
    use plant::muscle::thelen::{ThelenMuscle, ThelenParameters};
    let muscles = [
        ArmMuscle::Thelen(
            ThelenMuscle::new(ThelenParameters::with_defaults(600.0, 0.1, 0.2, 0.3)).unwrap(),
        ),
        ArmMuscle::Millard(Box::new(
            MillardMuscle::new(MillardParameters::with_defaults(600.0, 0.1, 0.2, 0.3)).unwrap(),
        )),
    ];
    for muscle in &muscles {
        for (u, a) in [(0.6, 0.2), (0.1, 0.5), (0.9, 0.95), (0.0, 0.3)] {
            let r = muscle.activation_rate_partials(u, a);
            assert_eq!((r.rate, r.d_activation), muscle.activation_rate(u, a));
            let h = if u > a { 1e-7 } else { -1e-7 };
            let difference = (muscle.activation_rate(u + h, a).0 - r.rate) / h;
            assert!(
                (r.d_excitation - difference).abs() <= 1e-6 * difference.abs(),
                "{u} {a}"
            );
        }
    }
}
