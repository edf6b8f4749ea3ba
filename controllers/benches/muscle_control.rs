//! Benchmark of one instant of the muscle tracking controller (PD, inverse dynamics, the
//! reachable forces, the three steps, the excitations): the shipped forearm (18 muscles,
//! 8 actuators) on the states of a closed-loop elbow flexion with BRA and BRD x 0.5, median and
//! 99th percentile per call. The whole doStep of MuscleController.fmu, with the plant beside it,
//! is timed from outside by `tests/bench/closed_loop_vs_cmc.py`.
//!
//! Run: `cargo bench -p controllers --bench muscle_control`.

use std::f64::consts::PI;
use std::sync::Arc;
use std::time::Instant;

use controllers::muscle_control::{Measurement, MuscleController, Reference, TrackingGains};
use plant::integration::arm_simulation::ArmSimulation;
use plant::models::arm_plant::ArmPlant;
use plant::models::musculoskeletal::Musculoskeletal;

const GAINS: TrackingGains = TrackingGains {
    position: 100.0,
    velocity: 20.0,
};
const STEP: f64 = 1e-3;
const HORIZON: f64 = 5e-3;

fn reference(t: f64, n: usize) -> [Vec<f64>; 3] {
    let (a, w) = (PI / 2.0, 2.0 * PI / 4.0);
    let (mut q, mut qd, mut qdd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    q[0] = 0.5 * a * (1.0 - (w * t).cos());
    qd[0] = 0.5 * a * w * (w * t).sin();
    qdd[0] = 0.5 * a * w * w * (w * t).cos();
    [q, qd, qdd]
}

fn main() {
    let plant = ArmPlant::new(Musculoskeletal::forearm()).expect("the shipped forearm");
    let (n, m) = (plant.n_coordinates(), plant.n_muscles());
    let ratios: Vec<f64> = plant
        .muscle_names()
        .iter()
        .map(|name| {
            if name == "BRA" || name == "BRD" {
                0.5
            } else {
                1.0
            }
        })
        .collect();
    let mut controller = MuscleController::new(plant.clone()).expect("a controller");
    let body = plant.body().clone();
    let [q, qd, qdd] = reference(0.0, n);
    let guess = plant
        .equilibrium_state(&q, &vec![0.0; n], &vec![0.05; m])
        .unwrap();
    let r = Reference {
        q: &q,
        qd: &qd,
        qdd: &qdd,
    };
    let rest = controller
        .hold(r, Measurement::of_state(&guess, n), &ratios, GAINS)
        .unwrap();
    let x0 = plant
        .equilibrium_state(&q, &vec![0.0; n], rest.excitations.as_slice())
        .unwrap();
    let mut sim = ArmSimulation::new(Arc::new(plant), &x0, 0.0, 1e-6, 1e-6).unwrap();
    // The closed loop's states, then the controller alone on them.
    let mut states = Vec::new();
    for k in 0..2000 {
        let t = k as f64 * STEP;
        let [q, qd, qdd] = reference(t, n);
        let x = sim.state().to_vec();
        let r = Reference {
            q: &q,
            qd: &qd,
            qdd: &qdd,
        };
        let out = controller
            .control(r, Measurement::of_state(&x, n), &ratios, GAINS, HORIZON)
            .unwrap();
        let arm = body.arm().expect("the forearm has an exoskeleton");
        let tau = (arm.actuator_moment_arms(&x[..n]) * &out.actuation)
            .as_slice()
            .to_vec();
        sim.advance_to(t + STEP, out.excitations.as_slice(), &tau)
            .unwrap();
        states.push((t, x));
    }
    let mut times = Vec::with_capacity(states.len());
    for (t, x) in &states {
        let [q, qd, qdd] = reference(*t, n);
        let r = Reference {
            q: &q,
            qd: &qd,
            qdd: &qdd,
        };
        let begin = Instant::now();
        let out = controller
            .control(r, Measurement::of_state(x, n), &ratios, GAINS, HORIZON)
            .unwrap();
        times.push(begin.elapsed().as_secs_f64());
        std::hint::black_box(out);
    }
    times.sort_by(f64::total_cmp);
    let at = |p: f64| times[((times.len() - 1) as f64 * p) as usize] * 1e6;
    println!(
        "muscle controller, forearm (18 muscles, 8 actuators), BRA and BRD x 0.5, horizon {} ms: \
         median {:.1} us, p99 {:.1} us per instant ({} instants)",
        HORIZON * 1e3,
        at(0.5),
        at(0.99),
        times.len()
    );
}
