//! The muscle tracking controller in closed loop with the forward-dynamic arm (no FMI): the
//! controller's excitations drive the plant, whose state the controller measures; with an
//! exoskeleton its driving forces act on the plant as the ideal assist torques E(q) p_d.

use std::f64::consts::PI;
use std::path::Path;
use std::sync::Arc;

use controllers::muscle_control::{
    ControlOutput, Measurement, MuscleController, Reference, TrackingGains,
};
use plant::integration::arm_simulation::ArmSimulation;
use plant::models::arm_plant::ArmPlant;
use plant::models::musculoskeletal::Musculoskeletal;

const GAINS: TrackingGains = TrackingGains {
    position: 100.0,
    velocity: 20.0,
};
const STEP: f64 = 1e-3;
const HORIZON: f64 = 5e-3;

/// A raised cosine of coordinate `c`: q0 -> q0 + amplitude -> q0 over `period` (Motion.fmu's).
struct RaisedCosine {
    coordinate: usize,
    start: Vec<f64>,
    amplitude: f64,
    period: f64,
}

impl RaisedCosine {
    fn at(&self, t: f64) -> [Vec<f64>; 3] {
        let w = 2.0 * PI / self.period;
        let n = self.start.len();
        let (mut q, mut qd, mut qdd) = (self.start.clone(), vec![0.0; n], vec![0.0; n]);
        let (a, c) = (self.amplitude, self.coordinate);
        q[c] += 0.5 * a * (1.0 - (w * t).cos());
        qd[c] = 0.5 * a * w * (w * t).sin();
        qdd[c] = 0.5 * a * w * w * (w * t).cos();
        [q, qd, qdd]
    }
}

/// The largest tracking error after 0.2 s, and every instant's controller output.
struct Run {
    max_error_after: f64,
    outputs: Vec<ControlOutput>,
    forces: Vec<Vec<f64>>,
}

fn closed_loop(plant: ArmPlant, motion: &RaisedCosine, duration: f64, ratios: &[f64]) -> Run {
    let (n, m) = (plant.n_coordinates(), plant.n_muscles());
    let mut controller = MuscleController::new(plant.clone()).unwrap();
    let reference = |t: f64| motion.at(t);
    let [q_r, qd_r, qdd_r] = reference(0.0);
    // The activations that hold the start posture (ArmPlant's a0_from_u with the controller's
    // initial excitations).
    let x_guess = plant
        .equilibrium_state(&q_r, &vec![0.0; n], &vec![0.05; m])
        .unwrap();
    let r = Reference {
        q: &q_r,
        qd: &qd_r,
        qdd: &qdd_r,
    };
    let rest = controller
        .hold(r, Measurement::of_state(&x_guess, n), ratios, GAINS)
        .unwrap();
    let x0 = plant
        .equilibrium_state(&q_r, &vec![0.0; n], rest.excitations.as_slice())
        .unwrap();
    let body = plant.body().clone();
    let mut sim = ArmSimulation::new(Arc::new(plant), &x0, 0.0, 1e-6, 1e-6).unwrap();
    let (mut worst, mut outputs, mut forces) = (0.0f64, Vec::new(), Vec::new());
    for k in 0..(duration / STEP).round() as usize {
        let t = k as f64 * STEP;
        let [q_r, qd_r, qdd_r] = reference(t);
        let x = sim.state().to_vec();
        if t >= 0.2 {
            let e = (0..n).map(|i| (x[i] - q_r[i]).abs()).fold(0.0, f64::max);
            worst = worst.max(e);
        }
        let r = Reference {
            q: &q_r,
            qd: &qd_r,
            qdd: &qdd_r,
        };
        let out = controller
            .control(r, Measurement::of_state(&x, n), ratios, GAINS, HORIZON)
            .unwrap();
        let tau_ext = match body.arm().filter(|_| controller.has_actuators()) {
            Some(arm) => (arm.actuator_moment_arms(&x[..n]) * &out.actuation)
                .as_slice()
                .to_vec(),
            None => vec![0.0; n],
        };
        sim.advance_to(t + STEP, out.excitations.as_slice(), &tau_ext)
            .unwrap_or_else(|e| panic!("t = {t}: {e}"));
        let u = out.excitations.as_slice();
        let fibers = sim.outputs(u, &tau_ext).unwrap().fibers;
        forces.push(fibers.iter().map(|f| f.tendon_force).collect());
        outputs.push(out);
    }
    Run {
        max_error_after: worst,
        outputs,
        forces,
    }
}

fn forearm_flexion() -> (ArmPlant, RaisedCosine) {
    let plant = ArmPlant::new(Musculoskeletal::forearm()).unwrap();
    let motion = RaisedCosine {
        coordinate: 0,
        start: vec![0.0; plant.n_coordinates()],
        amplitude: PI / 2.0,
        period: 4.0,
    };
    (plant, motion)
}

fn check_run(run: &Run, what: &str) {
    let feasible = run.outputs.iter().filter(|o| o.feasible).count();
    eprintln!(
        "{what}: max error after 0.2 s {:.3e} rad, feasible at {feasible} of {} instants",
        run.max_error_after,
        run.outputs.len()
    );
    for o in &run.outputs {
        assert!(o.excitations.iter().all(|u| (0.0..=1.0).contains(u)));
    }
    assert!(
        run.max_error_after <= 0.005,
        "{what}: {}",
        run.max_error_after
    );
}

#[test]
fn the_forearm_tracks_the_elbow_flexion_under_its_muscles() {
    let (plant, motion) = forearm_flexion();
    let m = plant.n_muscles();
    let run = closed_loop(plant, &motion, 4.0, &vec![1.0; m]);
    check_run(&run, "forearm");
    // With alpha = 1 the exoskeleton has nothing to do.
    assert!(run.outputs.iter().all(|o| o.actuation.amax() < 1e-6));
}

/// The time-averaged force of `muscle` over the instants where its nominal force is loaded.
fn averaged(run: &Run, muscle: usize, loaded: &[bool]) -> f64 {
    run.forces
        .iter()
        .zip(loaded)
        .filter(|(_, l)| **l)
        .map(|(f, _)| f[muscle])
        .sum()
}

#[test]
fn with_the_exoskeleton_the_brachialis_and_brachioradialis_carry_what_step_3_asks() {
    let (plant, motion) = forearm_flexion();
    let names = plant.muscle_names().to_vec();
    let m = names.len();
    let halved: Vec<f64> = names
        .iter()
        .map(|n| if n == "BRA" || n == "BRD" { 0.5 } else { 1.0 })
        .collect();
    let full = closed_loop(plant.clone(), &motion, 2.0, &vec![1.0; m]);
    let assisted = closed_loop(plant, &motion, 2.0, &halved);
    check_run(&assisted, "forearm, BRA and BRD x 0.5");
    for name in ["BRA", "BRD"] {
        let j = names.iter().position(|n| n == name).unwrap();
        let largest = full.forces.iter().map(|f| f[j]).fold(0.0, f64::max);
        let loaded: Vec<bool> = full.forces.iter().map(|f| f[j] >= 0.05 * largest).collect();
        let ratio = averaged(&assisted, j, &loaded) / averaged(&full, j, &loaded);
        let planned: f64 = assisted
            .outputs
            .iter()
            .zip(&loaded)
            .filter(|(_, l)| **l)
            .map(|(o, _)| o.desired_forces[j])
            .sum::<f64>()
            / full
                .outputs
                .iter()
                .zip(&loaded)
                .filter(|(_, l)| **l)
                .map(|(o, _)| o.desired_forces[j])
                .sum::<f64>();
        eprintln!("{name}: delivered ratio {ratio:.3}, Step 3's {planned:.3}");
        assert!(
            (ratio - planned).abs() <= 0.1,
            "{name}: {ratio} vs {planned}"
        );
        assert!(
            ratio < 0.9,
            "{name}: the exoskeleton took no load ({ratio})"
        );
    }
}

#[test]
fn arm26_tracks_an_elbow_flexion_without_an_exoskeleton() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/models/opensim/arm26.osim");
    if !path.exists() {
        eprintln!(
            "skipped: {} is absent (../shared is not in this checkout)",
            path.display()
        );
        return;
    }
    let plant = ArmPlant::new(Musculoskeletal::load(&path, &[]).unwrap()).unwrap();
    let n = plant.n_coordinates();
    let m = plant.n_muscles();
    let mut start = vec![0.0; n];
    start[1] = 0.3;
    let motion = RaisedCosine {
        coordinate: 1,
        start,
        amplitude: 1.2,
        period: 2.0,
    };
    let run = closed_loop(plant, &motion, 1.0, &vec![1.0; m]);
    check_run(&run, "arm26");
}
