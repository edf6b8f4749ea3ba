//! Runs an arm plant for 1 s at 1 ms steps under arm26's smooth test excitations (midpoint
//! samples of tests/opensim/forward_reference.py's sines), printing CSV; the time and the
//! integrator's counters go to stderr.
//!
//!     cargo run --release -p plant --example arm_plant_run -- MODEL [RTOL] [surrogate]
use std::sync::Arc;

use plant::integration::arm_simulation::ArmSimulation;
use plant::models::arm_plant::ArmPlant;
use plant::models::musculoskeletal::Musculoskeletal;

mod arm26_excitations;
use arm26_excitations::{export_surrogate_settings, Excitations};

fn main() {
    let path = std::env::args().nth(1).expect("model path");
    let rtol: f64 = std::env::args().nth(2).map_or(1e-6, |s| s.parse().unwrap());
    let body = Musculoskeletal::load(std::path::Path::new(&path), &[]).unwrap();
    let mut plant = ArmPlant::new(body.clone()).unwrap();
    if std::env::args().nth(3).as_deref() == Some("surrogate") {
        let settings = export_surrogate_settings();
        let surrogate =
            plant::models::path_surrogate::PathSurrogate::fit(&body, &settings).unwrap();
        plant = plant.with_path_surrogate(surrogate).unwrap();
    }
    let plant = Arc::new(plant);
    let excitations = Excitations::arm26(plant.muscle_names());
    let u_at = |t: f64| excitations.at(t);
    let (n, m) = (plant.n_coordinates(), plant.n_muscles());
    let q0 = plant.dynamics().default_coordinates();
    let x0 = plant
        .equilibrium_state(&q0, &vec![0.0; n], &u_at(0.0))
        .unwrap();
    let mut sim = ArmSimulation::new(plant.clone(), &x0, 0.0, rtol, rtol).unwrap();
    let tau = vec![0.0; n];
    let names: Vec<String> = (0..plant.n_states()).map(|i| plant.state_name(i)).collect();
    let forces: Vec<String> = plant
        .muscle_names()
        .iter()
        .map(|m| format!("f_{m}"))
        .collect();
    println!("time,{},{}", names.join(","), forces.join(","));
    let start = std::time::Instant::now();
    let print = |sim: &ArmSimulation, u: &[f64]| {
        let o = sim.outputs(u, &tau).unwrap();
        let f: Vec<String> = o
            .fibers
            .iter()
            .map(|f| f.tendon_force.to_string())
            .collect();
        let x: Vec<String> = sim.state().iter().map(|v| v.to_string()).collect();
        println!("{},{},{}", sim.time(), x.join(","), f.join(","));
    };
    print(&sim, &u_at(0.0));
    for k in 0..1000 {
        let u = u_at((k as f64 + 0.5) * 1e-3);
        sim.advance_to((k + 1) as f64 * 1e-3, &u, &tau).unwrap();
        print(&sim, &u);
    }
    let _ = m;
    eprintln!("{:?} {:?}", start.elapsed(), sim.statistics());
}
