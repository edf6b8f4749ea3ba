//! `plant::muscle::thelen` against OpenSim 4.6 itself: `tests/opensim/thelen_points.py` samples
//! arm26's six Thelen2003Muscles (postures, activations 0.003..1.15, fibre lengths around the
//! equilibrium and below the minimum; at the minimum with slack tendons, where OpenSim clamps the
//! fibre), their activation derivatives and the fibre lengths
//! `equilibrateMuscles` leaves; the muscles here are built from `OsimModel::from_file(arm26)`'s
//! parameters and evaluated at OpenSim's l_mt. Fibre velocities agree to 1e-9 (relative above
//! 1 m/s, absolute below), forces to 1e-9 F0, equilibrium fibre lengths to 1e-8 m. The test
//! prints a message and returns when ../shared or the venv's `opensim` is absent.
use std::path::{Path, PathBuf};
use std::process::Command;

use plant::muscle::thelen::ThelenMuscle;
use plant::opensim::OsimModel;
use serde_json::Value;

fn number(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is not a number in {v}"))
}

/// The largest deviation seen per quantity, with where.
#[derive(Default)]
struct Worst {
    rows: Vec<(&'static str, f64, String)>,
}

impl Worst {
    fn see(&mut self, what: &'static str, error: f64, tolerance: f64, at: impl Fn() -> String) {
        assert!(
            error <= tolerance,
            "{what}: deviation {error:e} > {tolerance:e} at {}",
            at()
        );
        match self.rows.iter_mut().find(|r| r.0 == what) {
            Some(r) if error > r.1 => {
                r.1 = error;
                r.2 = at();
            }
            Some(_) => {}
            None => self.rows.push((what, error, at())),
        }
    }
}

fn opensim_points(root: &Path, arm26: &Path) -> Option<Value> {
    let python = root.join(".venv/bin/python");
    let has_opensim = Command::new(&python)
        .args(["-c", "import opensim"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !has_opensim {
        eprintln!(
            "SKIPPED: {} cannot import opensim (pip install opensim==4.6)",
            python.display()
        );
        return None;
    }
    let out = std::env::temp_dir().join(format!("thelen_points_{}.json", std::process::id()));
    let status = Command::new(&python)
        .arg(root.join("tests/opensim/thelen_points.py"))
        .arg(arm26)
        .arg(&out)
        .status()
        .expect("run thelen_points.py");
    assert!(status.success(), "thelen_points.py failed: {status}");
    let text = std::fs::read_to_string(&out).unwrap();
    std::fs::remove_file(&out).ok();
    Some(serde_json::from_str(&text).unwrap())
}

#[test]
fn thelen_matches_opensim_on_arm26() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let arm26 = root.join("../shared/models/opensim/arm26.osim");
    if !arm26.exists() {
        eprintln!("SKIPPED: {} is absent", arm26.display());
        return;
    }
    let Some(points) = opensim_points(&root, &arm26) else {
        return;
    };
    let model = OsimModel::from_file(&arm26).unwrap();
    let muscles: Vec<ThelenMuscle> = model
        .muscles()
        .iter()
        .map(|m| {
            ThelenMuscle::new(m.thelen.clone().expect("arm26's muscles are Thelen's")).unwrap()
        })
        .collect();
    let names: Vec<&str> = points["muscles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    let ours: Vec<&str> = model.muscles().iter().map(|m| m.name.as_str()).collect();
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

    let dynamics = points["dynamics"].as_array().unwrap();
    let clamp = points["clamp"].as_array().unwrap();
    let mut moving_path = 0;
    let mut clamped = 0;
    for (p, slack) in dynamics.iter().map(|p| (p, None)).chain(
        clamp
            .iter()
            .map(|p| (p, Some(number(p, "tendon_slack_length")))),
    ) {
        let i = p["muscle"].as_u64().unwrap() as usize;
        let modified;
        let m = match slack {
            None => &muscles[i],
            Some(slack) => {
                let mut parameters = muscles[i].parameters().clone();
                parameters.tendon_slack_length = slack;
                modified = ThelenMuscle::new(parameters).unwrap();
                &modified
            }
        };
        if number(p, "lengthening_speed") != 0.0 {
            moving_path += 1;
        }
        if number(p, "fiber_velocity") == 0.0 {
            clamped += 1;
        }
        let f0 = m.parameters().max_isometric_force;
        let (a, lm, lmt) = (
            number(p, "activation"),
            number(p, "fiber_length"),
            number(p, "muscle_tendon_length"),
        );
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
        for (what, ours, key) in [
            ("tendon force [F0]", d.tendon_force, "tendon_force"),
            (
                "active fibre force [F0]",
                d.active_fiber_force,
                "active_fiber_force",
            ),
            (
                "passive fibre force [F0]",
                d.passive_fiber_force,
                "passive_fiber_force",
            ),
        ] {
            worst.see(what, (ours - number(p, key)).abs() / f0, 1e-9, at);
        }
        worst.see(
            "pennation angle [rad]",
            (d.pennation_angle - number(p, "pennation_angle")).abs(),
            1e-12,
            at,
        );
        worst.see(
            "tendon length [m]",
            (d.tendon_length - number(p, "tendon_length")).abs(),
            1e-12,
            at,
        );
    }

    // The grid holds states with the path moving (the fibre velocity does not depend on v_mt)
    // and states where OpenSim clamps the fibre at its minimum length.
    assert!(
        moving_path > 100 && clamped > 100,
        "{moving_path} {clamped}"
    );

    let rates = points["activation"].as_array().unwrap();
    for p in rates {
        let i = p["muscle"].as_u64().unwrap() as usize;
        let (u, a) = (number(p, "excitation"), number(p, "activation"));
        let rate = number(p, "rate");
        let (ours, _) = muscles[i].activation_rate(u, a);
        worst.see(
            "activation rate (relative above 1/s)",
            (ours - rate).abs() / rate.abs().max(1.0),
            1e-12,
            || format!("{} u {u} a {a}", names[i]),
        );
    }

    let equilibria = points["equilibrium"].as_array().unwrap();
    for p in equilibria {
        let i = p["muscle"].as_u64().unwrap() as usize;
        let (a, lmt) = (number(p, "activation"), number(p, "muscle_tendon_length"));
        let ours = muscles[i].equilibrium_fiber_length(a, lmt).unwrap();
        worst.see(
            "equilibrium fibre length [m]",
            (ours - number(p, "fiber_length")).abs(),
            1e-8,
            || format!("{} a {a} l_mt {lmt}", names[i]),
        );
    }

    eprintln!(
        "{} states ({moving_path} with the path moving, {clamped} clamped), {} activation rates, \
         {} equilibria against OpenSim {}:",
        dynamics.len() + clamp.len(),
        rates.len(),
        equilibria.len(),
        points["opensim"]
    );
    for (what, error, at) in &worst.rows {
        eprintln!("  {what}: largest deviation {error:e} ({at})");
    }
}
