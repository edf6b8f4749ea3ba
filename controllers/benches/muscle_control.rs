//! Benchmark of one instant of the muscle tracking controller (PD, inverse dynamics, the
//! reachable forces, the three steps, the excitations), median and 99th percentile per call, on
//! the states of a closed-loop elbow flexion:
//!
//! - the shipped forearm (18 muscles, 8 actuators) with BRA and BRD x 0.5, the exoskeleton's
//!   torques E(q) p_d applied to the plant;
//! - arm26 (6 muscles, no actuators: static optimization) with its paths from a surrogate fitted
//!   here (as `cosim export controller --path-surrogate` does), when ../shared is present.
//!
//! The whole doStep of MuscleController.fmu, with the plant beside it, is timed from outside by
//! `tests/bench/closed_loop_vs_cmc.py`.
//!
//! Run: `cargo bench -p controllers --bench muscle_control` (`REPEAT=k` times each state k times).

use std::f64::consts::PI;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use controllers::muscle_control::{Measurement, MuscleController, Reference, TrackingGains};
use plant::integration::arm_simulation::ArmSimulation;
use plant::models::arm_plant::ArmPlant;
use plant::models::musculoskeletal::Musculoskeletal;
use plant::models::path_surrogate::{
    PathSurrogate, SurrogateSettings, DEFAULT_LINE_SPACING, DEFAULT_RANDOM_PROBES,
};

const GAINS: TrackingGains = TrackingGains {
    position: 100.0,
    velocity: 20.0,
};
const STEP: f64 = 1e-3;
const HORIZON: f64 = 5e-3;
const STEPS: usize = 1000;

/// Coordinate `c` from `start` through `amplitude` and back in `period` s (a raised cosine).
fn reference(t: f64, start: &[f64], c: usize, amplitude: f64, period: f64) -> [Vec<f64>; 3] {
    let w = 2.0 * PI / period;
    let n = start.len();
    let (mut q, mut qd, mut qdd) = (start.to_vec(), vec![0.0; n], vec![0.0; n]);
    q[c] += 0.5 * amplitude * (1.0 - (w * t).cos());
    qd[c] = 0.5 * amplitude * w * (w * t).sin();
    qdd[c] = 0.5 * amplitude * w * w * (w * t).cos();
    [q, qd, qdd]
}

fn bench(name: &str, plant: ArmPlant, motion: impl Fn(f64) -> [Vec<f64>; 3], ratios: &[f64]) {
    let n = plant.n_coordinates();
    let mut controller = MuscleController::new(plant.clone()).expect("a controller");
    let body = plant.body().clone();
    let [q, qd, qdd] = motion(0.0);
    let m = plant.n_muscles();
    let guess = plant.equilibrium_state(&q, &qd, &vec![0.05; m]).unwrap();
    let r = Reference {
        q: &q,
        qd: &qd,
        qdd: &qdd,
    };
    let rest = controller
        .hold(r, Measurement::of_state(&guess, n), ratios, GAINS)
        .unwrap();
    let x0 = plant
        .equilibrium_state(&q, &qd, rest.excitations.as_slice())
        .unwrap();
    let mut sim = ArmSimulation::new(Arc::new(plant), &x0, 0.0, 1e-6, 1e-6).unwrap();
    // The closed loop's states, then the controller alone on them.
    let mut states = Vec::new();
    for k in 0..STEPS {
        let t = k as f64 * STEP;
        let [q, qd, qdd] = motion(t);
        let x = sim.state().to_vec();
        let r = Reference {
            q: &q,
            qd: &qd,
            qdd: &qdd,
        };
        let out = controller
            .control(r, Measurement::of_state(&x, n), ratios, GAINS, HORIZON)
            .unwrap();
        let tau = match body.arm().filter(|_| controller.has_actuators()) {
            Some(arm) => (arm.actuator_moment_arms(&x[..n]) * &out.actuation)
                .as_slice()
                .to_vec(),
            None => vec![0.0; n],
        };
        sim.advance_to(t + STEP, out.excitations.as_slice(), &tau)
            .unwrap();
        states.push((t, x));
    }
    let repeat = std::env::var("REPEAT").map_or(1, |r| r.parse().unwrap_or(1));
    let mut times = Vec::with_capacity(states.len() * repeat);
    for (t, x) in states.iter().cycle().take(states.len() * repeat) {
        let [q, qd, qdd] = motion(*t);
        let r = Reference {
            q: &q,
            qd: &qd,
            qdd: &qdd,
        };
        let begin = Instant::now();
        let out = controller
            .control(r, Measurement::of_state(x, n), ratios, GAINS, HORIZON)
            .unwrap();
        times.push(begin.elapsed().as_secs_f64());
        std::hint::black_box(out);
    }
    times.sort_by(f64::total_cmp);
    let at = |p: f64| times[((times.len() - 1) as f64 * p) as usize] * 1e6;
    println!(
        "muscle controller, {name}, horizon {} ms: median {:.1} us, p99 {:.1} us per instant ({} instants)",
        HORIZON * 1e3,
        at(0.5),
        at(0.99),
        times.len()
    );
}

fn main() {
    let forearm = ArmPlant::new(Musculoskeletal::forearm()).expect("the shipped forearm");
    let n = forearm.n_coordinates();
    let ratios: Vec<f64> = forearm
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
    let start = vec![0.0; n];
    let motion = |t| reference(t, &start, 0, PI / 2.0, 4.0);
    bench(
        "forearm (18 muscles, 8 actuators), BRA and BRD x 0.5",
        forearm,
        motion,
        &ratios,
    );

    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/models/opensim/arm26.osim");
    if !path.exists() {
        println!("arm26: skipped ({} is absent)", path.display());
        return;
    }
    let body = Musculoskeletal::load(&path, &[]).expect("arm26 loads");
    let settings = SurrogateSettings {
        spacing: 0.01,
        line_spacing: DEFAULT_LINE_SPACING,
        max_samples: 160_000,
        probe_points: 5,
        random_probes: DEFAULT_RANDOM_PROBES,
        threads: 0,
        exact_beyond: None,
    };
    let surrogate = PathSurrogate::fit(&body, &settings).expect("arm26's paths fit");
    let arm26 = ArmPlant::new(body)
        .unwrap()
        .with_path_surrogate(surrogate)
        .unwrap();
    let m = arm26.n_muscles();
    let mut start = vec![0.0; arm26.n_coordinates()];
    start[1] = 0.3;
    let motion = |t| reference(t, &start, 1, 1.2, 2.0);
    bench(
        "arm26 (6 muscles, surrogate paths)",
        arm26,
        motion,
        &vec![1.0; m],
    );
}
