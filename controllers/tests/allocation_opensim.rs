//! Step 1 of the allocator (controllers::allocation) against OpenSim's static optimization
//! and the Crowninshield reference (same moment arms and torques, bounds 0.01 F0..F0; skipped
//! when ../shared is absent).

mod common;
#[path = "../../plant/tests/common/csv.rs"]
mod csv;

use std::path::{Path, PathBuf};

use common::{allocator_for, check_kkt};
use controllers::allocation::{Actuators, Allocator, Muscles, SolverChoice};
use nalgebra::{DMatrix, DVector};

// ---------------------------------------------------------------------------------------------
// OpenSim reference data

fn reference_dir() -> Option<PathBuf> {
    let dir =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/models/opensim/reference");
    if dir.is_dir() {
        Some(dir)
    } else {
        println!(
            "SKIPPED: {} is absent (the OpenSim reference data lives in ../shared)",
            dir.display()
        );
        None
    }
}

/// A CSV file as a header and rows of strings.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    csv::read_csv(path).unwrap_or_else(|e| panic!("{e}"))
}

/// One reference model: muscles (bounds 0.01 F0..F0), coordinates and per-frame A, τ, f.
struct Reference {
    muscle_names: Vec<String>,
    muscles: Muscles,
    frames: Vec<(DMatrix<f64>, DVector<f64>, DVector<f64>)>,
}

fn load_reference(dir: &Path, prefix: &str) -> Reference {
    let (mh, mrows) = read_csv(&dir.join(format!("{prefix}_muscles.csv")));
    let name_col = mh.iter().position(|h| h == "muscle").unwrap();
    let f0_col = mh.iter().position(|h| h == "max_isometric_force").unwrap();
    let muscle_names: Vec<String> = mrows.iter().map(|r| r[name_col].clone()).collect();
    let f0 = DVector::from_iterator(
        mrows.len(),
        mrows.iter().map(|r| r[f0_col].parse::<f64>().unwrap()),
    );
    let muscles = Muscles::from_max_isometric_force(muscle_names.clone(), f0, 0.01).unwrap();

    let (header, rows) = read_csv(&dir.join(format!("{prefix}_static_optimization.csv")));
    let col = csv::columns(&header);
    let coordinates: Vec<String> = header
        .iter()
        .filter_map(|h| h.strip_prefix("tau_").map(str::to_string))
        .collect();
    let (l, m) = (coordinates.len(), muscle_names.len());
    let frames = rows
        .iter()
        .map(|r| {
            let v = |name: &str| -> f64 {
                r[*col
                    .get(name)
                    .unwrap_or_else(|| panic!("column {name} missing"))]
                .parse()
                .unwrap()
            };
            let a = DMatrix::from_fn(l, m, |i, j| {
                v(&format!("r_{}_{}", coordinates[i], muscle_names[j]))
            });
            let tau = DVector::from_fn(l, |i, _| v(&format!("tau_{}", coordinates[i])));
            let f = DVector::from_fn(m, |j, _| v(&format!("f_{}", muscle_names[j])));
            (a, tau, f)
        })
        .collect();
    Reference {
        muscle_names,
        muscles,
        frames,
    }
}

/// An allocator for Step 1 on the reference's muscles (one actuator, unused).
fn reference_allocator(reference: &Reference, solver: SolverChoice) -> Allocator {
    let l = reference.frames[0].0.nrows();
    allocator_for(
        reference.muscles.clone(),
        Actuators::pneumatic(1).unwrap(),
        l,
        solver,
    )
}

/// Step 1 on every reference frame against the reference forces: max |Δf| per muscle.
fn compare_step_one(reference: &Reference, solver: SolverChoice) -> Vec<f64> {
    let m = reference.muscles.len();
    let mut alloc = reference_allocator(reference, solver);
    let mut worst = vec![0.0_f64; m];
    for (a, tau, f_ref) in &reference.frames {
        let f = alloc.nominal_forces(a, tau).unwrap().x;
        for j in 0..m {
            worst[j] = worst[j].max((f[j] - f_ref[j]).abs());
        }
    }
    worst
}

// ---------------------------------------------------------------------------------------------
// OpenSim static optimization (same moment arms and torques, bounds 0.01 F0..F0)

/// OpenSim 4.6's static optimization is an iterative optimiser stopped at its convergence
/// criterion, so its forces are a feasible but not exactly optimal point of the same program.
/// For a feasible f the strong convexity of Σ (f_j/F0_j)² bounds the distance to the optimum
/// f*: Σ ((f_j − f*_j)/F0_j)² ≤ u(f) − u(f*). The test checks, on every frame, that the
/// allocator's forces are feasible, cost no more than OpenSim's, and differ from OpenSim's by
/// no more than that bound; it prints the largest difference per muscle. The exact
/// Crowninshield reference (MoBL, below) is held to 1 N.
#[test]
fn step_one_against_opensim_static_optimization_arm26() {
    let Some(dir) = reference_dir() else { return };
    let reference = load_reference(&dir, "arm26");
    let f0 = reference.muscles.max_force().clone();
    let cost = |f: &DVector<f64>| f.component_div(&f0).norm_squared();
    for solver in [
        SolverChoice::DualNewtonWithFallback,
        SolverChoice::ClarabelOnly,
    ] {
        let worst = compare_step_one(&reference, solver);
        let mut alloc = reference_allocator(&reference, solver);
        let (mut worst_gap, mut frames_over_1n) = (0.0_f64, 0);
        for (k, (a, tau, f_ref)) in reference.frames.iter().enumerate() {
            let sol = alloc.nominal_forces(a, tau).unwrap();
            check_kkt(&alloc, a, tau, &sol);
            let f = &sol.x;
            let gap = cost(f_ref) - cost(f);
            assert!(
                gap >= -1e-12,
                "frame {k}: OpenSim's forces cost less ({gap})"
            );
            worst_gap = worst_gap.max(gap / cost(f_ref));
            let radius = gap.max(0.0).sqrt();
            for j in 0..f.len() {
                let d = (f[j] - f_ref[j]).abs();
                assert!(
                    d <= f0[j] * radius + 1e-6,
                    "frame {k}, {}: |f - f_OpenSim| = {d} N exceeds the bound {} N",
                    reference.muscle_names[j],
                    f0[j] * radius
                );
            }
            if (f - f_ref).amax() > 1.0 {
                frames_over_1n += 1;
            }
        }
        println!(
            "arm26, {solver:?}, {} frames: max |f - f_OpenSim| (N); OpenSim's cost is above \
             the optimum by up to {:.2} %; {frames_over_1n} frames differ by more than 1 N",
            reference.frames.len(),
            100.0 * worst_gap
        );
        for (name, d) in reference.muscle_names.iter().zip(&worst) {
            println!("  {name:>10} {d:.4}");
        }
    }
}

#[test]
fn step_one_matches_crowninshield_reference_mobl() {
    let Some(dir) = reference_dir() else { return };
    let reference = load_reference(&dir, "mobl");
    for solver in [
        SolverChoice::DualNewtonWithFallback,
        SolverChoice::ClarabelOnly,
    ] {
        let worst = compare_step_one(&reference, solver);
        let (j, d) = worst.iter().enumerate().fold(
            (0, 0.0),
            |acc, (j, &d)| if d > acc.1 { (j, d) } else { acc },
        );
        println!(
            "MoBL, {solver:?}, {} frames, {} muscles: max |f - f_ref| = {d:.2e} N ({})",
            reference.frames.len(),
            worst.len(),
            reference.muscle_names[j]
        );
        for (name, d) in reference.muscle_names.iter().zip(&worst) {
            assert!(*d <= 1.0, "{name}: |f - f_ref| = {d} N");
        }
    }
}
