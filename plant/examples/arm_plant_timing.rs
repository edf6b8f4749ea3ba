//! Times the stages of an arm plant's run as ArmPlant.fmu makes them: loading the model,
//! building the plant, reading a path surrogate, the equilibrium start and 1000 steps of 1 ms
//! under arm26's smooth test excitations (midpoint samples), with the integrator's counters.
//!
//!     cargo run --release -p plant --example arm_plant_timing -- MODEL [SURROGATE_FILE|-] [RTOL]
//!
//! A surrogate file that does not exist is fitted as ArmPlant.fmu's export fits it and written
//! there. REPEATS=k runs k seconds; OUTPUTS=1 reads the outputs after every step (as a master
//! recording an FMU's outputs does).
use std::sync::Arc;
use std::time::Instant;

use plant::integration::arm_simulation::ArmSimulation;
use plant::models::arm_plant::ArmPlant;
use plant::models::musculoskeletal::Musculoskeletal;
use plant::models::path_surrogate::PathSurrogate;

mod arm26_excitations;
use arm26_excitations::{export_surrogate_settings, Excitations};

fn main() {
    let path = std::env::args().nth(1).expect("model path");
    let surrogate = std::env::args().nth(2).filter(|s| s != "-");
    let rtol: f64 = std::env::args().nth(3).map_or(1e-5, |s| s.parse().unwrap());
    let t = Instant::now();
    let body = Musculoskeletal::load(std::path::Path::new(&path), &[]).unwrap();
    let load = t.elapsed();
    let t = Instant::now();
    let mut plant = ArmPlant::new(body).unwrap();
    let build = t.elapsed();
    if let Some(file) = surrogate
        .as_ref()
        .filter(|f| !std::path::Path::new(f).exists())
    {
        let s = PathSurrogate::fit(plant.body(), &export_surrogate_settings()).unwrap();
        s.write(std::fs::File::create(file).unwrap()).unwrap();
    }
    let t = Instant::now();
    if let Some(file) = &surrogate {
        let file = std::io::BufReader::new(std::fs::File::open(file).unwrap());
        let s = PathSurrogate::read(file).unwrap();
        plant = plant.with_path_surrogate(s).unwrap();
    }
    let read = t.elapsed();
    let plant = Arc::new(plant);
    let excitations = Excitations::arm26(plant.muscle_names());
    let u_at = |t: f64| excitations.at(t);
    let n = plant.n_coordinates();
    let t = Instant::now();
    let q0 = plant.dynamics().default_coordinates();
    let x0 = plant
        .equilibrium_state(&q0, &vec![0.0; n], &u_at(0.0))
        .unwrap();
    let mut sim = ArmSimulation::new(plant.clone(), &x0, 0.0, rtol, rtol).unwrap();
    let start = t.elapsed();
    let tau = vec![0.0; n];
    let t = Instant::now();
    let repeats: usize = std::env::var("REPEATS").map_or(1, |s| s.parse().unwrap());
    // As an FMU whose outputs are all read: the plant's outputs after every step.
    let read_outputs = std::env::var_os("OUTPUTS").is_some();
    for k in 0..1000 * repeats {
        let u = u_at(((k % 1000) as f64 + 0.5) * 1e-3);
        sim.advance_to((k + 1) as f64 * 1e-3, &u, &tau).unwrap();
        if read_outputs {
            std::hint::black_box(sim.outputs(&u, &tau).unwrap());
        }
    }
    let steps = t.elapsed();
    let t = Instant::now();
    for _ in 0..1000 {
        let _ = sim.outputs(&u_at(1.0), &tau).unwrap();
    }
    let outputs = t.elapsed();
    println!(
        "load {load:?} build {build:?} surrogate {read:?} start {start:?} 1000 steps {steps:?} \
         1000 outputs {outputs:?}"
    );
    println!("q(1 s) = {:?}", &sim.state()[..n]);
    println!("{:?}", sim.statistics());
}
