//! The OpenSim reader against OpenSim 4.6's own moment arms (`../shared/models/opensim/`):
//! arm26 within 0.5 mm for every frame and muscle, the MoBL forearm within 0.1 mm about its four
//! forearm coordinates (two pairs at a kink of their path, against OpenSim's one-sided values),
//! and wrist.osim's import. Each test prints a skip message and returns
//! when the reference data is absent.
use std::collections::HashMap;
use std::path::{Path, PathBuf};

use plant::opensim::OsimModel;

mod common {
    pub mod csv;
    pub mod opensim_files;
}
use common::csv;
use common::opensim_files::shared;

/// Header and rows of a CSV file of numbers.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let (header, rows) = csv::read_csv(path).unwrap();
    let rows = rows
        .iter()
        .map(|r| r.iter().map(|v| v.parse::<f64>().unwrap()).collect())
        .collect();
    (header, rows)
}

/// Largest |ours - OpenSim's| moment arm over the frames of `csv`, per (coordinate, muscle),
/// for a model whose posture columns are `q_<coordinate>`.
fn compare(
    model: &OsimModel,
    csv: &Path,
    coordinates: &[&str],
) -> Vec<(String, String, f64, usize)> {
    let (header, rows) = read_csv(csv);
    let column = csv::columns(&header);
    let independent: Vec<String> = model
        .independent_coordinates()
        .iter()
        .map(|c| c.name.clone())
        .collect();
    let muscles: Vec<String> = model.muscles().iter().map(|m| m.name.clone()).collect();
    let mut worst: HashMap<(String, String), (f64, usize)> = HashMap::new();
    for (frame, row) in rows.iter().enumerate() {
        let mut q = model.default_posture();
        for (k, name) in independent.iter().enumerate() {
            if let Some(&c) = column.get(format!("q_{name}").as_str()) {
                q[k] = row[c];
            }
        }
        let arms = model.moment_arms(&q).unwrap();
        for coordinate in coordinates {
            let k = independent
                .iter()
                .position(|n| n == coordinate)
                .expect("coordinate");
            for (m, muscle) in muscles.iter().enumerate() {
                let Some(&c) = column.get(format!("r_{coordinate}_{muscle}").as_str()) else {
                    continue;
                };
                let difference = (arms[(k, m)] - row[c]).abs();
                let entry = worst
                    .entry((coordinate.to_string(), muscle.clone()))
                    .or_insert((0.0, 0));
                if difference > entry.0 {
                    *entry = (difference, frame);
                }
            }
        }
    }
    let mut out: Vec<(String, String, f64, usize)> = worst
        .into_iter()
        .map(|((c, m), (d, f))| (c, m, d, f))
        .collect();
    out.sort_by(|a, b| b.2.partial_cmp(&a.2).unwrap());
    out
}

#[test]
fn arm26_moment_arms_match_opensim_within_half_a_millimetre() {
    let (Some(model_file), Some(csv)) = (
        shared("arm26.osim"),
        shared("reference/arm26_static_optimization.csv"),
    ) else {
        return;
    };
    let model = OsimModel::from_file(&model_file).unwrap();
    assert_eq!(model.muscles().len(), 6);
    let worst = compare(&model, &csv, &["r_shoulder_elev", "r_elbow_flex"]);
    for (c, m, d, f) in &worst {
        println!(
            "arm26 {c:>16} {m:>10}: max |dr| = {:.4} mm (frame {f})",
            d * 1e3
        );
    }
    assert_eq!(worst.len(), 12);
    assert!(worst[0].2 < 0.5e-3, "{:?}", worst[0]);
}

#[test]
fn arm26_muscle_parameters_match_opensim() {
    let (Some(model_file), Some(csv)) =
        (shared("arm26.osim"), shared("reference/arm26_muscles.csv"))
    else {
        return;
    };
    let model = OsimModel::from_file(&model_file).unwrap();
    let text = std::fs::read_to_string(csv).unwrap();
    for line in text.lines().skip(1) {
        let v: Vec<&str> = line.split(',').collect();
        let m = model.muscles().iter().find(|m| m.name == v[0]).unwrap();
        assert_eq!(m.max_isometric_force, v[1].parse::<f64>().unwrap());
        assert_eq!(m.optimal_fiber_length, v[2].parse::<f64>().unwrap());
        assert_eq!(m.tendon_slack_length, v[3].parse::<f64>().unwrap());
    }
}

/// MoBL: BIClong and BICshort insert at a MovingPathPoint on the radius whose y location is a
/// PiecewiseLinearFunction of pro_sup with knots -1.57561, 0, 1.57561, and every reference frame
/// has pro_sup = 0 (the motion's 0 degrees; pro_sup is independent and unlocked), so their
/// moment arms about pro_sup jump there (by up to 1.6 mm, with the elbow extended). OpenSim takes
/// the slope of the segment its binary search stops at: the right-hand one at exactly 0, the
/// left-hand one at any q < 0. Its reference value is a one-sided limit (ours at pro_sup = ±1e-5
/// rad matches it within 5e-5 mm): the left one at 116 frames, the right one at frames 0, 1, 2,
/// 5 and 8, BIClong and BICshort always on the same side. The side is the sign of the residual
/// that OpenSim's assembler leaves in pro_sup, not a function of the posture: OpenSim 4.6 itself,
/// at these postures, gives -4.2e-11 rad (left at all frames) after `Coordinate::setValue` with
/// its default assembly; residuals of either sign from 2.8e-11 down to 2e-27 rad after setting
/// all coordinates without assembly and then `Model::assemble` (the reference's sides at frames
/// 0-8, then right, where the reference is left); exactly 0 (right at all frames) without
/// assembly; yet another pattern through AnalyzeTool. None reproduces the reference's sides. This reader, differencing the smooth kinematics across the knot, gives the mean
/// of the two limits, 0.79 mm from either (a left or right rule would be 1.58 mm off at some
/// frames). So those two pairs are compared with OpenSim's one-sided values, whichever is
/// nearer, and ours at the knot is checked to be their mean.
#[test]
fn mobl_forearm_moment_arms_match_opensim_within_a_tenth_of_a_millimetre() {
    let (Some(model_file), Some(csv)) = (
        shared("reference/MOBL_ARMS_41_forearm.osim"),
        shared("reference/mobl_static_optimization.csv"),
    ) else {
        return;
    };
    let model = OsimModel::from_file(&model_file).unwrap();
    assert_eq!(model.muscles().len(), 50);
    assert!(
        model
            .coordinates()
            .iter()
            .filter(|c| c.is_dependent())
            .count()
            >= 13
    );
    let worst = compare(
        &model,
        &csv,
        &["elbow_flexion", "pro_sup", "deviation", "flexion"],
    );
    for (c, m, d, f) in worst.iter().take(25) {
        println!(
            "MoBL {c:>14} {m:>8}: max |dr| = {:.4} mm (frame {f})",
            d * 1e3
        );
    }
    assert_eq!(worst.len(), 200);
    let at_knot = |c: &str, m: &str| c == "pro_sup" && m.starts_with("BIC");
    let smooth: Vec<_> = worst.iter().filter(|w| !at_knot(&w.0, &w.1)).collect();
    assert!(smooth[0].2 < 0.1e-3, "{:?}", smooth[0]);
    assert!(worst[0].2 < 0.8e-3, "{:?}", worst[0]);

    // The pairs at the knot, against OpenSim's one-sided values.
    let (header, rows) = read_csv(&csv);
    let column = |name: &str| header.iter().position(|h| h == name).unwrap();
    let names: Vec<String> = model
        .independent_coordinates()
        .iter()
        .map(|c| c.name.clone())
        .collect();
    let k = names.iter().position(|n| n == "pro_sup").unwrap();
    let muscles: Vec<usize> = ["BIClong", "BICshort"]
        .iter()
        .map(|n| model.muscles().iter().position(|m| &m.name == n).unwrap())
        .collect();
    let (mut largest, mut jump, mut left) = (0.0f64, 0.0f64, 0);
    let mut right_frames = Vec::new();
    for (frame, row) in rows.iter().enumerate() {
        let mut q = model.default_posture();
        for (i, n) in names.iter().enumerate() {
            if let Some(c) = header.iter().position(|h| *h == format!("q_{n}")) {
                q[i] = row[c];
            }
        }
        assert_eq!(q[k], 0.0);
        let arms = |offset: f64| {
            let mut q = q.clone();
            q[k] += offset;
            model.moment_arms(&q).unwrap()
        };
        let (knot, below, above) = (arms(0.0), arms(-1e-5), arms(1e-5));
        for (&m, name) in muscles.iter().zip(["BIClong", "BICshort"]) {
            let reference = row[column(&format!("r_pro_sup_{name}"))];
            let (l, r) = (below[(k, m)], above[(k, m)]);
            assert!((knot[(k, m)] - 0.5 * (l + r)).abs() < 1e-6);
            jump = jump.max((l - r).abs());
            let difference = (reference - l).abs().min((reference - r).abs());
            largest = largest.max(difference);
            if (reference - l).abs() < (reference - r).abs() {
                left += 1;
            } else if !right_frames.contains(&frame) {
                right_frames.push(frame);
            }
        }
    }
    println!(
        "MoBL BIC about pro_sup at the knot: OpenSim's one-sided values within {:.1e} mm; left \
         limit at {} of {} (frame, muscle) pairs, the right one at frames {right_frames:?}",
        largest * 1e3,
        left,
        2 * rows.len()
    );
    assert!(largest < 0.1e-3, "{largest}");
    assert!(jump > 1e-3, "the moment arm jumps at the knot: {jump}");
}

/// Prints a muscle's path (for comparing with OpenSim by hand):
/// `OSIM_DUMP="file.osim;MUSCLE;coord=value,..." cargo test --release -p plant --test opensim dump -- --nocapture`
#[test]
fn dump_path_when_asked() {
    let Ok(spec) = std::env::var("OSIM_DUMP") else {
        return;
    };
    let parts: Vec<&str> = spec.split(';').collect();
    let model = OsimModel::from_file(parts[0]).unwrap();
    let muscle = model
        .muscles()
        .iter()
        .position(|m| m.name == parts[1])
        .unwrap();
    let names: Vec<String> = model
        .independent_coordinates()
        .iter()
        .map(|c| c.name.clone())
        .collect();
    let mut q = model.default_posture();
    for assignment in parts
        .get(2)
        .unwrap_or(&"")
        .split(',')
        .filter(|s| !s.is_empty())
    {
        let (n, v) = assignment.split_once('=').unwrap();
        q[names.iter().position(|x| x == n).unwrap()] = v.parse().unwrap();
    }
    for (name, p) in model.path_in_ground(&q, muscle).unwrap() {
        println!("{name:>24} {:+.6} {:+.6} {:+.6}", p.x, p.y, p.z);
    }
    println!("length {:.6}", model.muscle_lengths(&q).unwrap()[muscle]);
    let arms = model.moment_arms(&q).unwrap();
    for (k, n) in names.iter().enumerate() {
        if arms[(k, muscle)].abs() > 1e-9 {
            println!("r {n} {:+.6}", arms[(k, muscle)]);
        }
    }
}

#[test]
fn wrist_model_imports_and_reports_what_it_leaves_out() {
    let Some(model_file) = shared("wrist.osim") else {
        return;
    };
    let model = OsimModel::from_file(&model_file).unwrap();
    println!(
        "wrist.osim: {} bodies, {} coordinates ({} dependent), {} muscles",
        model.bodies().len(),
        model.coordinates().len(),
        model
            .coordinates()
            .iter()
            .filter(|c| c.is_dependent())
            .count(),
        model.muscles().len()
    );
    print!("not imported:\n{}", model.unsupported());
    assert_eq!(model.muscles().len(), 25);
    assert_eq!(
        model
            .coordinates()
            .iter()
            .filter(|c| c.is_dependent())
            .count(),
        4
    );
    let q = model.default_posture();
    let lengths = model.muscle_lengths(&q).unwrap();
    assert!(lengths.iter().all(|l| l.is_finite() && *l > 0.0));
    let arms = model.moment_arms(&q).unwrap();
    assert!(arms.iter().all(|r| r.is_finite()));
}

#[test]
fn unsupported_joint_is_an_error_naming_it() {
    let text = r#"<OpenSimDocument Version="40000"><Model name="m"><BodySet><objects>
        <Body name="b"><mass>1</mass></Body></objects></BodySet><JointSet><objects>
        <BallJoint name="ball"><socket_parent_frame>/ground</socket_parent_frame>
        <socket_child_frame>/bodyset/b</socket_child_frame></BallJoint></objects></JointSet>
        </Model></OpenSimDocument>"#;
    let error = OsimModel::from_str(text).unwrap_err().to_string();
    assert!(
        error.contains("BallJoint") && error.contains("ball"),
        "{error}"
    );
}

/// Evaluates moment arms over a posture grid for `tests/opensim/compare_moment_arms.py`:
/// `OSIM_GRID="model.osim;postures.csv;out.csv"`. postures.csv has a header of independent
/// coordinate names (others stay at their defaults); out.csv gets `r_<coordinate>_<muscle>`
/// per row.
#[test]
fn evaluate_grid_when_asked() {
    let Ok(spec) = std::env::var("OSIM_GRID") else {
        return;
    };
    let parts: Vec<&str> = spec.split(';').collect();
    let model = OsimModel::from_file(parts[0]).unwrap();
    let (header, rows) = read_csv(&PathBuf::from(parts[1]));
    let names: Vec<String> = model
        .independent_coordinates()
        .iter()
        .map(|c| c.name.clone())
        .collect();
    let muscles: Vec<String> = model.muscles().iter().map(|m| m.name.clone()).collect();
    let mut out = String::new();
    let columns: Vec<String> = names
        .iter()
        .flat_map(|c| muscles.iter().map(move |m| format!("r_{c}_{m}")))
        .collect();
    out.push_str(&columns.join(","));
    out.push('\n');
    for row in rows {
        let mut q = model.default_posture();
        for (h, v) in header.iter().zip(&row) {
            let k = names
                .iter()
                .position(|n| n == h)
                .unwrap_or_else(|| panic!("{h} is not an independent coordinate"));
            q[k] = *v;
        }
        let arms = model.moment_arms(&q).unwrap();
        let values: Vec<String> = (0..names.len())
            .flat_map(|k| (0..muscles.len()).map(move |m| (k, m)))
            .map(|(k, m)| format!("{:.12e}", arms[(k, m)]))
            .collect();
        out.push_str(&values.join(","));
        out.push('\n');
    }
    std::fs::write(parts[2], out).unwrap();
}
