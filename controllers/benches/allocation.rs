//! Benchmark of the three-step muscle force control algorithm (Steps 1-3, one frame each),
//! median and 99th percentile per frame, with the dual Newton fast path (active-set and
//! clarabel fallbacks) and with clarabel alone:
//!
//! - arm26's size (6 muscles, 2 coordinates), on the OpenSim reference frames of the arm26
//!   motion when ../shared is present, with a 4-actuator exoskeleton (two antagonists per
//!   coordinate);
//! - the project's default forearm (`plant::arm::ArmModel::default_forearm()`: 4 coordinates,
//!   18 muscles, its 8 actuators) on a synthetic elbow flexion, A(q), E(q) and τ0 = inverse
//!   dynamics computed per frame (their cost is reported separately);
//! - 50 muscles, 4 coordinates, 8 actuators: the MoBL reference frames when present, and a
//!   synthetic forearm-sized model always.
//!
//! The medians are written to `target/bench/allocation.json` (or to `$ALLOCATION_BENCH_JSON`).
//! OpenSim's own static optimization on the same motions is timed by
//! `tests/bench/allocation_vs_opensim.py`, which runs this bench and prints the ratios.
//!
//! Run: `cargo bench -p controllers --bench allocation`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use controllers::allocation::{
    Actuators, AllocationError, Allocator, AllocatorSettings, Frame, Muscles, SolveMethod,
    SolverChoice,
};
use nalgebra::{DMatrix, DVector};
use plant::arm::ArmModel;

#[path = "../../plant/tests/common/csv.rs"]
mod csv;

/// One frame: A (l x m), E (l x n), τ0 (l).
type FrameData = (DMatrix<f64>, DMatrix<f64>, DVector<f64>);

struct Case {
    /// Key in the JSON file.
    key: &'static str,
    name: String,
    muscles: Muscles,
    actuators: Actuators,
    frames: Vec<FrameData>,
    ratios: DVector<f64>,
    /// Median time (µs) per frame to compute the model terms: A(q), E(q) and τ0 for the
    /// project's forearm, A(q) from the .osim (through `plant::opensim`) for MoBL.
    model_terms_us: Option<f64>,
    /// What `model_terms_us` covers.
    model_terms: &'static str,
}

/// Two antagonistic actuators per coordinate, moment arms ±4 cm.
fn exoskeleton(l: usize) -> DMatrix<f64> {
    let mut e = DMatrix::zeros(l, 2 * l);
    for k in 0..l {
        e[(k, 2 * k)] = 0.04;
        e[(k, 2 * k + 1)] = -0.04;
    }
    e
}

/// A CSV file: header, rows parsed as numbers (NaN where not a number), rows as text.
type Csv = (Vec<String>, Vec<Vec<f64>>, Vec<Vec<String>>);

fn read_csv(path: &Path) -> Option<Csv> {
    let (header, raw) = csv::read_csv(path).ok()?;
    let numbers = raw
        .iter()
        .map(|r| r.iter().map(|s| s.parse().unwrap_or(f64::NAN)).collect())
        .collect();
    Some((header, numbers, raw))
}

/// The reference frames of `prefix` (arm26 or mobl), muscles with bounds 0.01 F0..F0.
fn reference_case(
    key: &'static str,
    dir: &Path,
    prefix: &str,
    controlled: &[&str],
    ratio: f64,
) -> Option<Case> {
    let (mh, _, mrows) = read_csv(&dir.join(format!("{prefix}_muscles.csv")))?;
    let name_col = mh.iter().position(|h| h == "muscle")?;
    let f0_col = mh.iter().position(|h| h == "max_isometric_force")?;
    let names: Vec<String> = mrows.iter().map(|r| r[name_col].clone()).collect();
    let f0 = DVector::from_iterator(
        names.len(),
        mrows.iter().map(|r| r[f0_col].parse().unwrap()),
    );
    let (header, rows, _) = read_csv(&dir.join(format!("{prefix}_static_optimization.csv")))?;
    let col = csv::columns(&header);
    let coords: Vec<String> = header
        .iter()
        .filter_map(|h| h.strip_prefix("tau_").map(str::to_string))
        .collect();
    let (l, m) = (coords.len(), names.len());
    let e = exoskeleton(l);
    let frames = rows
        .iter()
        .map(|r| {
            let a = DMatrix::from_fn(l, m, |i, j| {
                r[col[format!("r_{}_{}", coords[i], names[j]).as_str()]]
            });
            let tau = DVector::from_fn(l, |i, _| r[col[format!("tau_{}", coords[i]).as_str()]]);
            (a, e.clone(), tau)
        })
        .collect();
    let ratios = DVector::from_fn(m, |j, _| {
        if controlled.contains(&names[j].as_str()) {
            ratio
        } else {
            1.0
        }
    });
    Some(Case {
        key,
        name: format!(
            "{prefix} reference frames ({m} muscles, {l} coordinates, {} actuators)",
            2 * l
        ),
        muscles: Muscles::from_max_isometric_force(names, f0, 0.01).ok()?,
        actuators: Actuators::pneumatic(2 * l).ok()?,
        frames,
        ratios,
        model_terms_us: None,
        model_terms: "",
    })
}

/// Median time (µs) per frame for `plant::opensim` to compute the moment arms of `osim` (an
/// OpenSim model) at the postures `q_<coordinate>` of the reference frames `prefix`; `None`
/// when the model or the frames are absent or the model does not load.
fn osim_moment_arm_us(dir: &Path, osim: &Path, prefix: &str) -> Option<f64> {
    let model = plant::opensim::OsimModel::from_file(osim).ok()?;
    let (header, rows, _) = read_csv(&dir.join(format!("{prefix}_static_optimization.csv")))?;
    let names: Vec<String> = model
        .independent_coordinates()
        .iter()
        .map(|c| c.name.clone())
        .collect();
    let posture = model.default_posture();
    let columns: Vec<(usize, usize)> = header
        .iter()
        .enumerate()
        .filter_map(|(col, h)| {
            let name = h.strip_prefix("q_")?;
            Some((names.iter().position(|n| n == name)?, col))
        })
        .collect();
    let postures: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| {
            let mut q = posture.clone();
            for &(i, col) in &columns {
                q[i] = r[col];
            }
            q
        })
        .collect();
    let mut times = Vec::new();
    for _ in 0..3 {
        for q in &postures {
            let start = Instant::now();
            std::hint::black_box(model.moment_arms(q).ok()?);
            times.push(start.elapsed().as_secs_f64() * 1e6);
        }
    }
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    Some(times[times.len() / 2])
}

/// Frames of a synthetic elbow flexion-extension of the project's default forearm:
/// 121 frames at 60 Hz (2 s, as the MoBL motion), the elbow from 10 to 130 degrees and back
/// (q = 70° - 60° cos(πt)), the other coordinates at 0; A(q), E(q) and τ0 = inverse dynamics.
fn forearm_case() -> Case {
    let model = ArmModel::default_forearm();
    let (l, m, n) = (
        model.n_coordinates(),
        model.n_muscles(),
        model.n_actuators(),
    );
    let elbow = model.coordinate_index("elbow_flexion").unwrap();
    let (mid, amp, w) = (70f64.to_radians(), 60f64.to_radians(), std::f64::consts::PI);
    let states: Vec<[Vec<f64>; 3]> = (0..121)
        .map(|k| {
            let t = k as f64 / 60.0;
            let (mut q, mut qd, mut qdd) = (vec![0.0; l], vec![0.0; l], vec![0.0; l]);
            q[elbow] = mid - amp * (w * t).cos();
            qd[elbow] = amp * w * (w * t).sin();
            qdd[elbow] = amp * w * w * (w * t).cos();
            [q, qd, qdd]
        })
        .collect();
    let terms = |[q, qd, qdd]: &[Vec<f64>; 3]| -> FrameData {
        (
            model.moment_arms(q),
            model.actuator_moment_arms(q),
            model.inverse_dynamics(q, qd, qdd),
        )
    };
    let frames: Vec<FrameData> = states.iter().map(terms).collect();
    let mut times: Vec<f64> = (0..5)
        .flat_map(|_| {
            states.iter().map(|s| {
                let start = Instant::now();
                std::hint::black_box(terms(s));
                start.elapsed().as_secs_f64() * 1e6
            })
        })
        .collect();
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let names: Vec<String> = model.muscle_names().iter().map(|s| s.to_string()).collect();
    let ratios = DVector::from_fn(m, |j, _| {
        if ["BIClong", "BRA"].contains(&names[j].as_str()) {
            0.7
        } else {
            1.0
        }
    });
    let max_force = model.max_muscle_forces();
    Case {
        key: "forearm",
        name: format!(
            "default forearm, synthetic elbow flexion ({m} muscles, {l} coordinates, {n} actuators)"
        ),
        muscles: Muscles::with_bounds(names, model.pcsa(), DVector::zeros(m), max_force).unwrap(),
        actuators: Actuators::new(
            model
                .actuator_names()
                .iter()
                .map(|s| s.to_string())
                .collect(),
            model.actuator_cross_sections(),
            model.max_actuator_forces(),
        )
        .unwrap(),
        frames,
        ratios,
        model_terms_us: Some(times[times.len() / 2]),
        model_terms: "A(q), E(q), inverse dynamics",
    }
}

/// A synthetic forearm-sized model: smooth motion over 200 frames.
fn synthetic_case(l: usize, m: usize) -> Case {
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut uniform = |lo: f64, hi: f64| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        lo + (hi - lo) * ((state >> 11) as f64 / (1u64 << 53) as f64)
    };
    let pcsa = DVector::from_fn(m, |_, _| uniform(1e-4, 1e-3));
    let mut base = DMatrix::zeros(l, m);
    for j in 0..m {
        let sign = if (j / l).is_multiple_of(2) { 1.0 } else { -1.0 };
        base[(j % l, j)] = sign * uniform(0.01, 0.04);
        if j % 3 == 0 {
            base[((j + 1) % l, j)] = uniform(-0.02, 0.02);
        }
    }
    let muscles = Muscles::from_pcsa((0..m).map(|j| format!("m{j}")).collect(), pcsa).unwrap();
    let fmax = muscles.max_force().clone();
    let e = exoskeleton(l);
    let frames = (0..200)
        .map(|k| {
            let t = k as f64 / 200.0;
            let a = base.map(|v| v * (1.0 + 0.2 * (std::f64::consts::TAU * t).sin()));
            let f = DVector::from_fn(m, |j, _| {
                fmax[j] * 0.15 * (1.0 + (std::f64::consts::TAU * (t + j as f64 / m as f64)).sin())
            });
            let tau = &a * f;
            (a, e.clone(), tau)
        })
        .collect();
    Case {
        key: "synthetic50",
        name: format!(
            "synthetic ({m} muscles, {l} coordinates, {} actuators)",
            2 * l
        ),
        muscles,
        actuators: Actuators::pneumatic(2 * l).unwrap(),
        frames,
        ratios: DVector::from_fn(m, |j, _| if j % 7 == 0 { 0.7 } else { 1.0 }),
        model_terms_us: None,
        model_terms: "",
    }
}

struct Timing {
    median_us: f64,
    p99_us: f64,
    infeasible: usize,
    fallbacks: usize,
    frames: usize,
}

fn run(case: &Case, solver: SolverChoice, passes: usize) -> Timing {
    let l = case.frames[0].0.nrows();
    let mut alloc = Allocator::new(
        case.muscles.clone(),
        case.actuators.clone(),
        l,
        AllocatorSettings {
            solver,
            ..Default::default()
        },
    )
    .unwrap();
    let mut times = Vec::with_capacity(passes * case.frames.len());
    let (mut infeasible, mut fallbacks) = (0, 0);
    for pass in 0..passes {
        alloc.reset_warm_starts(); // the motion restarts: no warm start across the jump
        for (a, e, tau) in &case.frames {
            let frame = Frame {
                muscle_moment_arms: a,
                actuator_moment_arms: e,
                torque: tau,
            };
            let start = Instant::now();
            let result = alloc.allocate(&frame, &case.ratios);
            let elapsed = start.elapsed().as_secs_f64() * 1e6;
            if pass > 0 {
                times.push(elapsed);
            }
            match result {
                Ok(sol) if pass > 0 => {
                    fallbacks += [&sol.nominal, &sol.actuation, &sol.controlled]
                        .iter()
                        .filter(|s| {
                            !matches!(s.method, SolveMethod::DualNewton | SolveMethod::BoxMinimum)
                        })
                        .count();
                }
                Err(AllocationError::Infeasible { .. }) if pass > 0 => infeasible += 1,
                Err(e) if !matches!(e, AllocationError::Infeasible { .. }) => {
                    panic!("{}: {e}", case.name)
                }
                _ => {}
            }
        }
    }
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let at = |q: f64| times[((times.len() - 1) as f64 * q).round() as usize];
    Timing {
        median_us: at(0.5),
        p99_us: at(0.99),
        infeasible,
        fallbacks,
        frames: times.len(),
    }
}

/// Times `case` with both solvers, prints the figures and returns the case as a JSON object.
fn report(case: &Case, goal_us: f64) -> String {
    println!("{}", case.name);
    let mut solvers = Vec::new();
    for (key, label, solver, passes) in [
        (
            "dual_newton",
            "dual Newton + fallbacks",
            SolverChoice::DualNewtonWithFallback,
            21,
        ),
        ("clarabel", "clarabel only", SolverChoice::ClarabelOnly, 3),
    ] {
        let t = run(case, solver, passes);
        println!(
            "  {label:<32} median {:>8.2} us  p99 {:>8.2} us per frame  ({} frames, {} infeasible, {} programs off the fast path){}",
            t.median_us,
            t.p99_us,
            t.frames,
            t.infeasible,
            t.fallbacks,
            if solver == SolverChoice::DualNewtonWithFallback {
                format!("  goal <= {goal_us} us: {}", if t.median_us <= goal_us { "met" } else { "MISSED" })
            } else {
                String::new()
            }
        );
        solvers.push(format!(
            "\"{key}\": {{\"median_us\": {:.4}, \"p99_us\": {:.4}, \"timed_frames\": {}, \"infeasible\": {}, \"fallback_programs\": {}}}",
            t.median_us, t.p99_us, t.frames, t.infeasible, t.fallbacks
        ));
    }
    if let Some(us) = case.model_terms_us {
        println!("  {:<32} median {us:>8.2} us per frame", case.model_terms);
    }
    let (a, e, _) = &case.frames[0];
    format!(
        "    {{\"key\": \"{}\", \"name\": \"{}\", \"muscles\": {}, \"coordinates\": {}, \"actuators\": {}, \"frames\": {}, \"goal_us\": {goal_us}, \"model_terms_us\": {}, \"model_terms\": \"{}\", {}}}",
        case.key,
        case.name,
        a.ncols(),
        a.nrows(),
        e.ncols(),
        case.frames.len(),
        case.model_terms_us.map_or("null".into(), |us| format!("{us:.4}")),
        case.model_terms,
        solvers.join(", ")
    )
}

/// `$ALLOCATION_BENCH_JSON`, else `bench/allocation.json` in the target directory (the bench
/// executable is `<target>/release/deps/allocation-<hash>`).
fn json_path() -> PathBuf {
    if let Some(p) = std::env::var_os("ALLOCATION_BENCH_JSON") {
        return PathBuf::from(p);
    }
    let target = std::env::current_exe()
        .ok()
        .and_then(|exe| exe.ancestors().nth(3).map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target"));
    target.join("bench/allocation.json")
}

fn main() {
    let dir =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/models/opensim/reference");
    println!("three-step allocation (Steps 1-3) per frame, release build\n");
    let mut cases = Vec::new();
    match reference_case("arm26", &dir, "arm26", &["BRA", "BIClong"], 0.7) {
        Some(mut case) => {
            case.model_terms_us = osim_moment_arm_us(&dir, &dir.join("../arm26.osim"), "arm26");
            case.model_terms = "A(q) from the .osim (plant::opensim)";
            cases.push(report(&case, 50.0))
        }
        None => {
            println!(
                "arm26 reference frames absent ({}): synthetic arm26-sized model",
                dir.display()
            );
            let mut case = synthetic_case(2, 6);
            case.key = "arm26_synthetic";
            cases.push(report(&case, 50.0));
        }
    }
    cases.push(report(&forearm_case(), 500.0));
    match reference_case("mobl", &dir, "mobl", &["BRA", "BRD"], 0.7) {
        Some(mut case) => {
            let osim = dir.join("MOBL_ARMS_41_forearm.osim");
            case.model_terms_us = osim_moment_arm_us(&dir, &osim, "mobl");
            case.model_terms = "A(q) from the .osim (plant::opensim)";
            cases.push(report(&case, 500.0))
        }
        None => println!("MoBL reference frames absent ({}): skipped", dir.display()),
    }
    cases.push(report(&synthetic_case(4, 50), 500.0));
    let path = json_path();
    let json = format!("{{\n  \"cases\": [\n{}\n  ]\n}}\n", cases.join(",\n"));
    match std::fs::create_dir_all(path.parent().unwrap_or(Path::new(".")))
        .and_then(|_| std::fs::write(&path, json))
    {
        Ok(()) => println!("\nmedians written to {}", path.display()),
        Err(e) => println!("\ncannot write {}: {e}", path.display()),
    }
    println!(
        "OpenSim 4.6 static optimization on the same motions: python3 \
         tests/bench/allocation_vs_opensim.py (runs this bench and prints the ratios)."
    );
}
