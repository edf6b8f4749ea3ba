//! Accuracy against work for the elbow's integrators: BDF and ESDIRK34 over a grid of
//! tolerances, on the benchmark's 2 s movement (1 ms steps, excitations changing every step).
//! Prints, per (integrator, rtol, atol): the median doStep time, steps, Newton iterations and
//! Jacobian setups per communication step, and the largest angle error against an rtol 1e-11
//! reference. The defaults of `ElbowPlant.fmu` were chosen from this table.
//!
//! `cargo run --release -p plant --example tol_sweep [-- RTOL,ATOL ...]`

use std::time::Instant;

use plant::elbow::{ElbowParameters, ElbowPlant, ElbowSimulation, ANGLE};
use plant::simulation::{Integrator, IntegratorStatistics};

#[path = "../benches/common/excitations.rs"]
mod inputs;

const STEP: f64 = 1e-3;
const STEPS: usize = 2000;
const REPEATS: usize = 3;

/// The inputs of `benches/elbow.rs` (`inputs::excitations` of the flexor and the extensor).
fn excitations() -> Vec<[f64; 2]> {
    inputs::excitations(STEPS, STEP, 2)
        .iter()
        .map(|u| [u[0], u[1]])
        .collect()
}

/// Angles, the best median step time over the repeats [µs], and the integrator's work.
fn run(
    integrator: Integrator,
    rtol: f64,
    atol: f64,
    inputs: &[[f64; 2]],
    repeats: usize,
) -> (Vec<f64>, f64, IntegratorStatistics) {
    let x0 = ElbowPlant::new(ElbowParameters::default())
        .unwrap()
        .equilibrium_state(0.5)
        .unwrap();
    let mut best = f64::MAX;
    let mut angles = Vec::new();
    let mut stats = IntegratorStatistics::default();
    for _ in 0..repeats {
        let mut sim =
            ElbowSimulation::new(ElbowParameters::default(), x0, 0.0, rtol, atol).unwrap();
        sim.set_integrator(integrator);
        angles.clear();
        let mut per_step = Vec::with_capacity(inputs.len());
        for (k, u) in inputs.iter().enumerate() {
            let start = Instant::now();
            sim.advance_to((k + 1) as f64 * STEP, *u).unwrap();
            per_step.push(start.elapsed().as_secs_f64() * 1e6);
            angles.push(sim.state()[ANGLE]);
        }
        per_step.sort_by(f64::total_cmp);
        best = best.min(per_step[per_step.len() / 2]);
        stats = sim.statistics();
    }
    (angles, best, stats)
}

fn main() {
    let inputs = excitations();
    let tolerances: Vec<(f64, f64)> = match std::env::args().skip(1).collect::<Vec<_>>() {
        args if args.is_empty() => vec![
            (1e-6, 1e-8),
            (1e-5, 1e-7),
            (1e-5, 3e-7),
            (1e-5, 1e-8),
            (1e-4, 1e-6),
            (1e-4, 1e-7),
        ],
        args => args
            .iter()
            .map(|a| {
                let v: Vec<f64> = a
                    .split(',')
                    .map(|x| x.parse().expect("RTOL,ATOL"))
                    .collect();
                (v[0], v[1])
            })
            .collect(),
    };
    let (reference, _, _) = run(Integrator::Esdirk34, 1e-11, 1e-13, &inputs, 1);
    let per_step = |n: usize| n as f64 / STEPS as f64;
    println!("integrator  rtol    atol    median[us] steps newton setups  max|angle error| [rad]");
    for integrator in [Integrator::Bdf, Integrator::Esdirk34] {
        for &(rtol, atol) in &tolerances {
            let (angles, median, s) = run(integrator, rtol, atol, &inputs, REPEATS);
            let error = angles
                .iter()
                .zip(&reference)
                .map(|(a, r)| (a - r).abs())
                .fold(0.0, f64::max);
            println!(
                "{:<10}  {rtol:<6.0e}  {atol:<6.0e}  {median:9.2}  {:5.2} {:6.2} {:6.2}  {error:.2e}",
                format!("{integrator:?}"),
                per_step(s.steps),
                per_step(s.newton_iterations),
                per_step(s.jacobian_setups),
            );
        }
    }
}
