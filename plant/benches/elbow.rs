//! doStep cost of the plants: `advance_to` over 1 ms communication steps with excitations that
//! change every step, for a 2 s movement. Prints medians and writes them, with the inputs and
//! the elbow's trajectory, to `target/bench/elbow_rust.json` for `tests/bench/elbow_scipy.py`.
//!
//! `cargo bench -p plant --bench elbow`

use std::time::Instant;

use plant::elbow::{ElbowParameters, ElbowPlant, ElbowSimulation, ANGLE};
use plant::simulation::{
    HistoryPolicy, Integrator, SingleJointSimulation, TENDON_VELOCITY_ATOL_FACTOR,
};
use plant::single_joint::{SingleJointParameters, SingleJointPlant};

#[path = "common/excitations.rs"]
mod inputs;

const STEP: f64 = 1e-3;
const STEPS: usize = 2000;
fn env_or(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}
fn rtol() -> f64 {
    env_or("PLANT_BENCH_RTOL", 1e-6)
}
fn atol() -> f64 {
    env_or("PLANT_BENCH_ATOL", 1e-8)
}
const REPEATS: usize = 5;

/// The benchmark's 2 s movement for `muscles` muscles (`inputs::excitations`).
fn excitations(muscles: usize) -> Vec<Vec<f64>> {
    inputs::excitations(STEPS, STEP, muscles)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

/// Median per-step time [µs] over all steps of all repeats, and the last run's angle trace.
fn time_elbow(policy: HistoryPolicy, inputs: &[Vec<f64>]) -> (f64, Vec<f64>) {
    time_method(Integrator::Bdf, policy, rtol(), atol(), inputs)
}

fn time_method(
    integrator: Integrator,
    policy: HistoryPolicy,
    rtol: f64,
    atol: f64,
    inputs: &[Vec<f64>],
) -> (f64, Vec<f64>) {
    let plant = ElbowPlant::new(ElbowParameters::default()).unwrap();
    let x0 = plant.equilibrium_state(0.5).unwrap();
    let mut per_step = Vec::with_capacity(STEPS * REPEATS);
    let mut angles = Vec::new();
    // The machine is shared: whole repeats run up to 1.7x slower when a neighbour is busy, so
    // the best repeat's median is printed beside the median over all repeats.
    let mut best_repeat = f64::MAX;
    for _ in 0..REPEATS {
        let mut sim =
            ElbowSimulation::new(ElbowParameters::default(), x0, 0.0, rtol, atol).unwrap();
        sim.set_integrator(integrator);
        sim.set_history_policy(policy);
        angles.clear();
        let first = per_step.len();
        for (k, u) in inputs.iter().enumerate() {
            let start = Instant::now();
            sim.advance_to((k + 1) as f64 * STEP, [u[0], u[1]]).unwrap();
            per_step.push(start.elapsed().as_secs_f64() * 1e6);
            angles.push(sim.state()[ANGLE]);
        }
        best_repeat = best_repeat.min(median(per_step[first..].to_vec()));
    }
    let mut sim = ElbowSimulation::new(ElbowParameters::default(), x0, 0.0, rtol, atol).unwrap();
    sim.set_integrator(integrator);
    sim.set_history_policy(policy);
    for (k, u) in inputs.iter().enumerate() {
        sim.advance_to((k + 1) as f64 * STEP, [u[0], u[1]]).unwrap();
    }
    println!(
        "    best repeat's median {best_repeat:.2} µs; {:?}",
        sim.statistics()
    );
    (median(per_step), angles)
}

fn many_muscles(n: usize) -> SingleJointPlant {
    SingleJointPlant::new(SingleJointParameters::alternating(n, |i, m| {
        // The same total force as the elbow's two muscles, spread over n.
        m.contractile.max_isometric_force = 2000.0 / n as f64;
        m.tendon.stiffness = m.contractile.max_isometric_force / (0.04 * m.tendon.slack_length);
        m.path.insertion_distance = 0.04 + 0.02 * i as f64 / n as f64;
    }))
    .unwrap()
}

fn time_single_joint(n: usize, policy: HistoryPolicy) -> f64 {
    let plant = many_muscles(n);
    let x0 = plant.equilibrium_state(0.5).unwrap();
    let inputs = excitations(n);
    let repeats = if n > 10 { 1 } else { REPEATS };
    let mut per_step = Vec::new();
    for _ in 0..repeats {
        let mut sim = SingleJointSimulation::new(plant.clone(), &x0, 0.0, rtol(), atol()).unwrap();
        sim.set_history_policy(policy);
        for (k, u) in inputs.iter().enumerate() {
            let start = Instant::now();
            sim.advance_to((k + 1) as f64 * STEP, u).unwrap();
            per_step.push(start.elapsed().as_secs_f64() * 1e6);
        }
    }
    median(per_step)
}

fn main() {
    let inputs = excitations(2);
    let policies = [
        ("keep_across_calls", HistoryPolicy::KeepAcrossCalls),
        (
            "restart_on_input_change",
            HistoryPolicy::RestartOnInputChange,
        ),
        ("restart_every_call", HistoryPolicy::RestartEveryCall),
    ];
    let default_policy = ElbowSimulation::new(
        ElbowParameters::default(),
        ElbowPlant::new(ElbowParameters::default())
            .unwrap()
            .equilibrium_state(0.5)
            .unwrap(),
        0.0,
        rtol(),
        atol(),
    )
    .unwrap()
    .history_policy();
    let mut policy_json = Vec::new();
    let mut elbow_median = f64::NAN;
    let mut angles = Vec::new();
    for (name, policy) in policies {
        let (m, a) = time_elbow(policy, &inputs);
        let (lo, hi) = a
            .iter()
            .fold((f64::MAX, f64::MIN), |(l, h), &x| (l.min(x), h.max(x)));
        println!(
            "elbow, {name:24}: median {m:7.2} µs per 1 ms step (α range {lo:.3} .. {hi:.3} rad)"
        );
        policy_json.push(format!("\"{name}\": {m}"));
        if policy == default_policy {
            elbow_median = m;
            angles = a;
        }
    }
    // ElbowPlant.fmu's default: ESDIRK34 at rtol 1e-5, atol 3e-7. The accuracy of both
    // against a tight reference (rtol 1e-11) is printed beside the times: equal accuracy.
    let (reference_median, reference) =
        time_method(Integrator::Esdirk34, default_policy, 1e-11, 1e-13, &inputs);
    let _ = reference_median;
    let error = |a: &[f64]| {
        a.iter()
            .zip(&reference)
            .map(|(x, r)| (x - r).abs())
            .fold(0.0, f64::max)
    };
    let (esdirk_median, esdirk_angles) =
        time_method(Integrator::Esdirk34, default_policy, 1e-5, 3e-7, &inputs);
    println!(
        "elbow, ESDIRK34 (FMU default), rtol 1e-5, atol 3e-7: median {esdirk_median:7.2} µs per 1 ms step, \
         largest angle error {:.2e} rad (BDF at rtol {}, atol {}: {:.2e} rad); BDF/ESDIRK34 time ratio {:.2}",
        error(&esdirk_angles),
        rtol(),
        atol(),
        error(&angles),
        elbow_median / esdirk_median
    );
    let mut n_json = Vec::new();
    for n in [2, 10, 50] {
        let m = time_single_joint(n, default_policy);
        println!(
            "single joint, N = {n:2} ({:3} states): median {m:9.2} µs per step",
            3 * n + 2
        );
        n_json.push(format!("\"{n}\": {m}"));
    }
    let inputs_json: Vec<String> = inputs
        .iter()
        .map(|u| format!("[{}, {}]", u[0], u[1]))
        .collect();
    let angles_json: Vec<String> = angles.iter().map(|a| a.to_string()).collect();
    let x0 = ElbowPlant::new(ElbowParameters::default())
        .unwrap()
        .equilibrium_state(0.5)
        .unwrap();
    let json = format!(
        "{{\n\"step\": {STEP}, \"esdirk34_median_us\": {esdirk_median}, \"rtol\": {}, \"atol\": {}, \"tendon_velocity_atol_factor\": {TENDON_VELOCITY_ATOL_FACTOR},\n\"default_policy\": \"{default_policy:?}\",\n\
         \"elbow_median_us\": {elbow_median},\n\"policies_median_us\": {{{}}},\n\
         \"single_joint_median_us\": {{{}}},\n\"parameters\": {},\n\"x0\": {:?},\n\
         \"inputs\": [{}],\n\"angles\": [{}]\n}}\n",
        rtol(),
        atol(),
        policy_json.join(", "),
        n_json.join(", "),
        serde_json::to_string(&ElbowParameters::default()).unwrap(),
        x0,
        inputs_json.join(", "),
        angles_json.join(", "),
    );
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/bench");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("elbow_rust.json");
    std::fs::write(&path, json).unwrap();
    println!("wrote {}", path.display());
}
