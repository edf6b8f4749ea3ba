//! `plant::muscle::thelen` against OpenSim 4.6 itself: `tests/opensim/thelen_points.py` samples
//! arm26's six Thelen2003Muscles (postures, activations 0.003..1.15, fibre lengths around the
//! equilibrium and below the minimum; at the minimum with slack tendons, where OpenSim clamps the
//! fibre), their activation derivatives and the fibre lengths
//! `equilibrateMuscles` leaves; the muscles here are built from `OsimModel::from_file(arm26)`'s
//! parameters and evaluated at OpenSim's l_mt. Fibre velocities agree to 1e-9 (relative above
//! 1 m/s, absolute below), forces to 1e-9 F0, equilibrium fibre lengths to 1e-8 m. The test
//! prints a message and returns when ../shared or the venv's `opensim` is absent.
mod common;

use common::opensim_points::{
    at_slack_length, number, run_points_script, state, states_and_slack_lengths, workspace_root,
    Worst,
};
use plant::muscle::thelen::ThelenMuscle;
use plant::opensim::OsimModel;
use serde_json::Value;

/// arm26's muscles as this crate's reader gives them, with their names.
fn arm26_muscles(model: &OsimModel) -> (Vec<ThelenMuscle>, Vec<&str>) {
    let muscles = model
        .muscles()
        .iter()
        .map(|m| {
            ThelenMuscle::new(m.thelen.clone().expect("arm26's muscles are Thelen's")).unwrap()
        })
        .collect();
    let names = model.muscles().iter().map(|m| m.name.as_str()).collect();
    (muscles, names)
}

/// The fibre dynamics at every sampled state (the clamp states with their tendon slack
/// lengths); returns how many have the path moving and how many are clamped.
fn see_states(
    worst: &mut Worst,
    points: &Value,
    muscles: &[ThelenMuscle],
    names: &[&str],
) -> (usize, usize) {
    let mut moving_path = 0;
    let mut clamped = 0;
    for (p, slack) in states_and_slack_lengths(points) {
        let i = p["muscle"].as_u64().unwrap() as usize;
        let m = at_slack_length(&muscles[i], slack);
        if number(p, "lengthening_speed") != 0.0 {
            moving_path += 1;
        }
        if number(p, "fiber_velocity") == 0.0 {
            clamped += 1;
        }
        let f0 = m.parameters().max_isometric_force;
        let (a, lm, lmt) = state(p);
        let d = m.fiber_dynamics(a, lm, lmt);
        let at = || {
            format!(
                "{} a {a} l_m {lm} l_mt {lmt} v_mt {} l_s {}",
                names[i],
                number(p, "lengthening_speed"),
                m.parameters().tendon_slack_length
            )
        };
        let v = number(p, "fiber_velocity");
        worst.see(
            "fibre velocity (relative above 1 m/s)",
            (d.fiber_velocity - v).abs() / v.abs().max(1.0),
            1e-9,
            at,
        );
        worst.see_forces_and_geometry(&d, p, f0, 1e-9, 1e-12, at);
    }
    (moving_path, clamped)
}

#[test]
fn thelen_matches_opensim_on_arm26() {
    let arm26 = workspace_root().join("../shared/models/opensim/arm26.osim");
    if !arm26.exists() {
        eprintln!("SKIPPED: {} is absent", arm26.display());
        return;
    }
    let Some(points) = run_points_script("thelen_points.py", &arm26, "thelen_points", &[]) else {
        return;
    };
    let model = OsimModel::from_file(&arm26).unwrap();
    let (muscles, ours) = arm26_muscles(&model);
    let names: Vec<&str> = points["muscles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    assert_eq!(names, ours);
    let mut worst = Worst::default();

    for (i, lmin) in points["minimum_fiber_length"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
    {
        let lmin = lmin.as_f64().unwrap();
        worst.see(
            "minimum fibre length [m]",
            (muscles[i].minimum_fiber_length() - lmin).abs(),
            1e-15,
            || names[i].to_string(),
        );
    }

    let (moving_path, clamped) = see_states(&mut worst, &points, &muscles, &names);
    // The grid holds states with the path moving (the fibre velocity does not depend on v_mt)
    // and states where OpenSim clamps the fibre at its minimum length.
    assert!(
        moving_path > 100 && clamped > 100,
        "{moving_path} {clamped}"
    );

    let muscle = |p: &Value| p["muscle"].as_u64().unwrap() as usize;
    let name = |p: &Value| names[muscle(p)].to_string();
    let (rates, equilibria) = worst.see_activation_rates_and_equilibria(
        &points,
        (1e-12, 1e-8),
        name,
        |p, u, a| muscles[muscle(p)].activation_rate(u, a).0,
        |p, a, lmt| muscles[muscle(p)].equilibrium_fiber_length(a, lmt).unwrap(),
    );

    eprintln!(
        "{} states ({moving_path} with the path moving, {clamped} clamped), {rates} activation \
         rates, {equilibria} equilibria against OpenSim {}:",
        points["dynamics"].as_array().unwrap().len() + points["clamp"].as_array().unwrap().len(),
        points["opensim"]
    );
    worst.check();
}
