//! `plant::muscle::millard` against OpenSim 4.6 itself: `tests/opensim/millard_points.py`
//! samples the Millard2012EquilibriumMuscles of Tug_of_War_Millard.osim (both) and of the MoBL
//! forearm (nine: pennate and not, every curve parameter given, a_min 0) at several postures,
//! activations 0..1.2 and fibre lengths around the equilibrium and below the minimum (and, in
//! copies with shortened tendon slack lengths, at the minimum where OpenSim clamps the fibre),
//! their activation derivatives and the fibre lengths `equilibrateMuscles` leaves; with the
//! files' damping (0.1) and with fiber_damping set to 0 (the undamped model). The MoBL muscles are
//! built from `OsimModel::from_file`'s parameters, Tug_of_War's from the file's values (the reader
//! does not import its SliderJoint), and evaluated at OpenSim's l_mt. Measured: fibre velocities
//! within 3.5e-11 l_opt/s (relative above 1 l_opt/s), forces within 5.3e-13 F0, pennation angles
//! and tendon lengths and activation rates identical, equilibrium fibre lengths within 5e-15 m.
//! The residue is the Bézier curves' u(x) Newton solve, which OpenSim starts from a spline and
//! this crate from a table of x(u) (both stop at |x(u) - x| ≤ 100 ε).
//!
//! The rigid tendon (`ignore_tendon_compliance`): MoBL's PECM1 (the file's one rigid tendon) and
//! six elbow and wrist muscles given rigid tendons (in OpenSim and here), damped and undamped,
//! at postures, activations 0..1.2 and coordinate speeds that put the normalised fibre velocity
//! at -1.3..1.3 (OpenSim's l_mt and lengthening speed fed to
//! `MillardMuscle::rigid_tendon_dynamics`), and in copies whose tendon slack lengths put the
//! fibre at and around its minimum length. The test prints a message and returns when ../shared
//! or the venv's `opensim` is absent.
mod common;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use common::opensim_points::{
    at_slack_length, number, run_points_script, state, states_and_slack_lengths, workspace_root,
    Worst,
};
use plant::muscle::millard::{ActiveForceLengthCurveParameters, MillardMuscle, MillardParameters};
use plant::opensim::OsimModel;
use serde_json::Value;

fn opensim_points(model: &Path, posture: &str, muscles: &[&str], undamped: bool) -> Option<Value> {
    run_points(model, posture, muscles, undamped, false)
}

fn run_points(
    model: &Path,
    posture: &str,
    muscles: &[&str],
    undamped: bool,
    rigid: bool,
) -> Option<Value> {
    if !model.exists() {
        eprintln!("SKIPPED: {} is absent", model.display());
        return None;
    }
    let stem = model.file_stem().unwrap().to_string_lossy().to_string();
    // Tests of one model run in parallel (damped, undamped): the file names the variant too.
    let variant = format!(
        "{}{}",
        if undamped { "undamped" } else { "damped" },
        if rigid { "_rigid" } else { "" }
    );
    let mut trailing = vec![posture];
    trailing.extend(muscles);
    trailing.extend(undamped.then_some("--undamped"));
    trailing.extend(rigid.then_some("--rigid"));
    run_points_script(
        "millard_points.py",
        model,
        &format!("millard_points_{stem}_{variant}"),
        &trailing,
    )
}

/// The model's Millard muscles (elastic tendon) as this crate's reader gives them.
fn read_muscles(model_file: &Path) -> HashMap<String, MillardMuscle> {
    let model = OsimModel::from_file(model_file).unwrap();
    model
        .muscles()
        .iter()
        .filter(|m| {
            m.millard
                .as_ref()
                .is_some_and(|p| !p.ignore_tendon_compliance)
        })
        .map(|m| {
            (
                m.name.clone(),
                MillardMuscle::new(m.millard.clone().unwrap()).unwrap(),
            )
        })
        .collect()
}

/// The muscles with the undamped model, as millard_points.py --undamped sets them.
fn undamped(built: &mut HashMap<String, MillardMuscle>) {
    for m in built.values_mut() {
        let mut p = m.parameters().clone();
        p.fiber_damping = 0.0;
        p.minimum_activation = p.minimum_activation.max(0.01);
        *m = MillardMuscle::new(p).unwrap();
        assert!(!m.is_damped());
    }
}

/// The fibre dynamics at every sampled state (the clamp states with their tendon slack
/// lengths); returns how many are clamped.
fn see_states(worst: &mut Worst, points: &Value, built: &HashMap<String, MillardMuscle>) -> usize {
    let mut clamped = 0;
    for (p, slack) in states_and_slack_lengths(points) {
        let name = p["muscle"].as_str().unwrap();
        let m = at_slack_length(&built[name], slack);
        let f0 = m.parameters().max_isometric_force;
        let (a, lm, lmt) = state(p);
        let d = m.fiber_dynamics(a, lm, lmt);
        let at = || {
            format!(
                "{name} a {a} l_m {lm} l_mt {lmt} l_s {}",
                m.parameters().tendon_slack_length
            )
        };
        let v = number(p, "fiber_velocity");
        if v == 0.0 {
            clamped += 1;
        }
        let lopt = m.parameters().optimal_fiber_length;
        worst.see(
            "fibre velocity [l_opt/s] (relative above 1 l_opt/s)",
            (d.fiber_velocity - v).abs() / lopt / (v.abs() / lopt).max(1.0),
            5e-10,
            at,
        );
        worst.see_forces_and_geometry(&d, p, f0, 1e-11, 1e-14, at);
    }
    clamped
}

/// Each muscle's minimum fibre length against OpenSim's.
fn see_minimum_fiber_lengths(
    worst: &mut Worst,
    points: &Value,
    built: &HashMap<String, MillardMuscle>,
) {
    let names = points["muscles"].as_array().unwrap();
    for (i, name) in names.iter().enumerate() {
        let name = name.as_str().unwrap();
        worst.see(
            "minimum fibre length [m]",
            (built[name].minimum_fiber_length()
                - points["minimum_fiber_length"][i].as_f64().unwrap())
            .abs(),
            1e-15,
            || name.to_string(),
        );
    }
}

fn compare(
    model_file: &Path,
    posture: &str,
    muscles: &[&str],
    undamped_model: bool,
    built: impl FnOnce() -> HashMap<String, MillardMuscle>,
) {
    let Some(points) = opensim_points(model_file, posture, muscles, undamped_model) else {
        return;
    };
    let mut built = built();
    if undamped_model {
        undamped(&mut built);
    }
    assert!(!points["muscles"].as_array().unwrap().is_empty());
    assert_eq!(points["failures"].as_u64(), Some(0));
    let mut worst = Worst::default();
    see_minimum_fiber_lengths(&mut worst, &points, &built);
    let clamped = see_states(&mut worst, &points, &built);
    let name = |p: &Value| p["muscle"].as_str().unwrap().to_string();
    let muscle = |p: &Value| &built[p["muscle"].as_str().unwrap()];
    let (rates, equilibria) = worst.see_activation_rates_and_equilibria(
        &points,
        (1e-14, 1e-12),
        name,
        |p, u, a| muscle(p).activation_rate(u, a).0,
        |p, a, lmt| muscle(p).equilibrium_fiber_length(a, lmt).unwrap(),
    );

    eprintln!(
        "{}{}: {} states ({clamped} clamped), {rates} activation rates, {equilibria} equilibria \
         ({} postures where OpenSim's equilibrateMuscles throws) against OpenSim {}:",
        model_file.display(),
        if undamped_model { " (undamped)" } else { "" },
        points["dynamics"].as_array().unwrap().len() + points["clamp"].as_array().unwrap().len(),
        points["equilibrium_failures"],
        points["opensim"]
    );
    worst.check();
    assert!(clamped > 0, "no clamped states sampled");
}

fn shared(file: &str) -> PathBuf {
    workspace_root().join("../shared/models/opensim").join(file)
}

/// Tug_of_War_Millard's two muscles, from the file's properties: this crate's OpenSim reader
/// does not import its SliderJoint. Everything the file leaves out or empty (fiber_damping,
/// minimum_activation, the curves' optional properties, the force-velocity curvinesses) is
/// OpenSim's default.
fn tug_of_war_muscles() -> HashMap<String, MillardMuscle> {
    let mut p = MillardParameters::with_defaults(1000.0, 0.1, 0.2, 0.0);
    p.activation_time_constant = 0.01;
    p.deactivation_time_constant = 0.04;
    p.active_force_length = ActiveForceLengthCurveParameters {
        min_norm_active_fiber_length: 0.4441,
        transition_norm_fiber_length: 0.6259,
        max_norm_active_fiber_length: 1.8123,
        shallow_ascending_slope: 0.8616,
        minimum_value: 0.0,
    };
    p.fiber_force_length.strain_at_one_norm_force = 0.6;
    p.tendon_force_length.strain_at_one_norm_force = 0.049;
    ["RightMuscle", "LeftMuscle"]
        .iter()
        .map(|n| (n.to_string(), MillardMuscle::new(p.clone()).unwrap()))
        .collect()
}

#[test]
fn millard_matches_opensim_on_tug_of_war() {
    compare(
        &shared("Tug_of_War_Millard.osim"),
        "block_tz=-0.05,0,0.03",
        &[],
        false,
        tug_of_war_muscles,
    );
}

/// The classic undamped model (fiber_damping 0): the velocity through f_V⁻¹.
#[test]
fn undamped_millard_matches_opensim_on_tug_of_war() {
    compare(
        &shared("Tug_of_War_Millard.osim"),
        "block_tz=-0.05,0,0.03",
        &[],
        true,
        tug_of_war_muscles,
    );
}

#[test]
fn millard_matches_opensim_on_mobl_forearm_muscles() {
    compare(
        &shared("reference/MOBL_ARMS_41_forearm.osim"),
        "elbow_flexion=0.3,1.0,1.6",
        &[
            "DELT1", "TRIlong", "BIClong", "BRA", "BRD", "ECRL", "FCU", "PT", "SUP",
        ],
        false,
        || read_muscles(&shared("reference/MOBL_ARMS_41_forearm.osim")),
    );
}

#[test]
fn undamped_millard_matches_opensim_on_mobl_forearm_muscles() {
    compare(
        &shared("reference/MOBL_ARMS_41_forearm.osim"),
        "elbow_flexion=0.3,1.6",
        &["DELT1", "BIClong", "BRA", "FCU", "PT"],
        true,
        || read_muscles(&shared("reference/MOBL_ARMS_41_forearm.osim")),
    );
}

/// Rigid-tendon Millard muscles against OpenSim (see the module docs): `muscles` are given rigid
/// tendons in OpenSim (millard_points.py --rigid) and here.
fn compare_rigid(model_file: &Path, posture: &str, muscles: &[&str], undamped: bool) {
    let Some(points) = run_points(model_file, posture, muscles, undamped, true) else {
        return;
    };
    let model = OsimModel::from_file(model_file).unwrap();
    let built: HashMap<String, MillardMuscle> = model
        .muscles()
        .iter()
        .filter(|m| muscles.contains(&m.name.as_str()))
        .map(|m| {
            let mut p = m.millard.clone().unwrap();
            p.ignore_tendon_compliance = true;
            if undamped {
                p.fiber_damping = 0.0;
                p.minimum_activation = p.minimum_activation.max(0.01);
            }
            let muscle = MillardMuscle::new(p).unwrap();
            assert!(muscle.is_rigid_tendon());
            (m.name.clone(), muscle)
        })
        .collect();
    assert_eq!(built.len(), muscles.len());
    assert_eq!(points["failures"].as_u64(), Some(0));
    let mut worst = Worst::default();
    see_minimum_fiber_lengths(&mut worst, &points, &built);
    let sampled = points["rigid"].as_array().unwrap();
    let clamp = points["rigid_clamp"].as_array().unwrap();
    let (mut clamped, mut saturated, mut fast) = (0, 0, 0);
    for p in sampled.iter().chain(clamp) {
        let name = p["muscle"].as_str().unwrap();
        let slack = p.get("tendon_slack_length").map(|s| s.as_f64().unwrap());
        let m = at_slack_length(&built[name], slack);
        let (f0, lopt, vmax) = (
            m.parameters().max_isometric_force,
            m.parameters().optimal_fiber_length,
            m.parameters().max_contraction_velocity,
        );
        let (a, lmt, speed) = (
            number(p, "activation"),
            number(p, "muscle_tendon_length"),
            number(p, "lengthening_speed"),
        );
        let r = m.rigid_tendon_dynamics(a, lmt, speed);
        let d = &r.dynamics;
        let at = || {
            format!(
                "{name} a {a} l_mt {lmt} speed {speed} l_s {}",
                m.parameters().tendon_slack_length
            )
        };
        let v = number(p, "fiber_velocity");
        if v == 0.0 && speed != 0.0 {
            clamped += 1;
        }
        if number(p, "tendon_force") == 0.0 && v != 0.0 {
            saturated += 1;
        }
        if (v / (lopt * vmax)).abs() > 1.0 {
            fast += 1;
        }
        worst.see(
            "fibre length [m]",
            (r.fiber_length - number(p, "fiber_length")).abs(),
            1e-15,
            at,
        );
        worst.see(
            "fibre velocity [l_opt/s] (relative above 1 l_opt/s)",
            (d.fiber_velocity - v).abs() / lopt / (v.abs() / lopt).max(1.0),
            1e-13,
            at,
        );
        worst.see_forces_and_geometry(d, p, f0, 1e-13, 1e-14, at);
    }
    eprintln!(
        "{} rigid tendons{}: {} states ({clamped} clamped or buckled while moving, {saturated} \
         with the damping saturated, {fast} beyond v_max) against OpenSim {}:",
        model_file.display(),
        if undamped { " (undamped)" } else { "" },
        sampled.len() + clamp.len(),
        points["opensim"]
    );
    worst.check();
    assert!(clamped > 0, "no clamped states sampled");
    assert!(fast > 0, "no states beyond v_max sampled");
}

/// PECM1, MoBL's rigid tendon, over the shoulder elevation it spans (unlocked in the state).
#[test]
fn rigid_tendon_millard_matches_opensim_on_mobl_pecm1() {
    compare_rigid(
        &shared("reference/MOBL_ARMS_41_forearm.osim"),
        "shoulder_elv=0.2,0.9,1.6",
        &["PECM1"],
        false,
    );
}

#[test]
fn rigid_tendon_millard_matches_opensim_on_mobl_muscles_made_rigid() {
    compare_rigid(
        &shared("reference/MOBL_ARMS_41_forearm.osim"),
        "elbow_flexion=0.3,1.0,1.6",
        &["BIClong", "BRA", "TRIlong", "ECRL", "FCU", "PT"],
        false,
    );
}

#[test]
fn undamped_rigid_tendon_millard_matches_opensim_on_mobl_muscles() {
    compare_rigid(
        &shared("reference/MOBL_ARMS_41_forearm.osim"),
        "elbow_flexion=0.3,1.6",
        &["BIClong", "FCU", "PT"],
        true,
    );
}
