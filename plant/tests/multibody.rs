//! The rigid-body dynamics `plant::multibody` of the shipped forearm (TOML), arm26 and the MoBL
//! forearm (`../shared/models/opensim/`): forward dynamics inverted by the inverse dynamics,
//! agreement with the arm model's own Newton-Euler, a symmetric positive definite mass matrix,
//! C(q, q̇) consistent with dM/dt (and kinetic energy conserved by passive motion without
//! gravity), and passive motion under gravity against OpenSim 4.6's forward dynamics
//! (`tests/opensim/passive_motion.py`). Tests needing ../shared or OpenSim print a skip message
//! and return when it is absent.
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Mutex;

use nalgebra::{DMatrix, DVector, Vector3};
use plant::arm::ArmModel;
use plant::multibody::{Multibody, MultibodyError};
use plant::opensim::OsimModel;

mod common {
    pub mod opensim_files;
}
use common::opensim_files::shared;

/// The coordinates the project locks in the full MoBL model to leave its forearm: the thorax's
/// six and the shoulder's three (as `MOBL_ARMS_41_forearm.osim` has them locked in the file).
const MOBL_THORAX_AND_SHOULDER: [&str; 9] = [
    "r_x",
    "r_y",
    "r_z",
    "t_x",
    "t_y",
    "t_z",
    "elv_angle",
    "shoulder_elv",
    "shoulder_rot",
];

fn mobl_lock() -> Vec<String> {
    MOBL_THORAX_AND_SHOULDER
        .iter()
        .map(|s| s.to_string())
        .collect()
}

fn forearm() -> Multibody {
    Multibody::from_arm(&ArmModel::default_forearm())
}

/// The OpenSim model at `relative`, read once for all the tests (reading the MoBL models takes
/// seconds in a debug build).
fn osim_model(relative: &'static str) -> Option<&'static OsimModel> {
    static MODELS: Mutex<Vec<(&str, &OsimModel)>> = Mutex::new(Vec::new());
    let mut models = MODELS.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, m)) = models.iter().find(|(r, _)| *r == relative) {
        return Some(m);
    }
    let model: &'static OsimModel =
        Box::leak(Box::new(OsimModel::from_file(shared(relative)?).unwrap()));
    models.push((relative, model));
    Some(model)
}

fn osim(relative: &'static str, lock: &[String]) -> Option<Multibody> {
    Some(Multibody::from_osim(osim_model(relative)?, lock).unwrap())
}

/// Every model the tests have: (name, dynamics).
fn models() -> Vec<(&'static str, Multibody)> {
    let mut models = vec![("forearm.toml", forearm())];
    if let Some(m) = osim("arm26.osim", &[]) {
        models.push(("arm26", m));
    }
    if let Some(m) = osim("MOBL_ARMS_41.osim", &mobl_lock()) {
        models.push(("MoBL (thorax and shoulder locked)", m));
    }
    if let Some(m) = osim("reference/MOBL_ARMS_41_forearm.osim", &[]) {
        models.push(("MoBL forearm", m));
    }
    models
}

/// A small deterministic generator (xorshift64*), uniform in [lo, hi).
struct Random(u64);

impl Random {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let u = (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * u
    }

    /// A posture inside the ranges (within 0.8 rad of the default where a range is wide).
    fn posture(&mut self, body: &Multibody) -> Vec<f64> {
        body.coordinate_ranges()
            .iter()
            .zip(body.default_coordinates())
            .map(|(&(lo, hi), d)| self.uniform(lo.max(d - 0.8), hi.min(d + 0.8)))
            .collect()
    }

    fn vector(&mut self, n: usize, scale: f64) -> Vec<f64> {
        (0..n).map(|_| self.uniform(-scale, scale)).collect()
    }
}

fn inverse(body: &Multibody, q: &[f64], qd: &[f64], qdd: &[f64]) -> Vec<f64> {
    let mut tau = vec![0.0; body.n_coordinates()];
    body.inverse_dynamics(q, qd, qdd, &mut tau);
    tau
}

fn forward(body: &Multibody, q: &[f64], qd: &[f64], tau: &[f64]) -> Vec<f64> {
    let mut qdd = vec![0.0; body.n_coordinates()];
    body.forward_dynamics(q, qd, tau, &mut qdd).unwrap();
    qdd
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

#[test]
fn forward_dynamics_inverted_by_inverse_dynamics_returns_the_torques() {
    let mut random = Random(0x9e37_79b9_7f4a_7c15);
    for (name, body) in models() {
        let n = body.n_coordinates();
        let mut worst: f64 = 0.0;
        for _ in 0..200 {
            let q = random.posture(&body);
            let qd = random.vector(n, 3.0);
            let tau = random.vector(n, 5.0);
            let qdd = forward(&body, &q, &qd, &tau);
            let back = inverse(&body, &q, &qd, &qdd);
            // Relative to the torque scale: the applied torques and the bias C q̇ + G.
            let bias = inverse(&body, &q, &qd, &vec![0.0; n]);
            let scale = max_abs(&tau).max(max_abs(&bias));
            let error = back
                .iter()
                .zip(&tau)
                .map(|(b, t)| (b - t).abs())
                .fold(0.0, f64::max);
            worst = worst.max(error / scale);
        }
        println!("{name}: {n} coordinates, max |ID(FD(τ)) - τ| / scale = {worst:.1e}");
        assert!(worst < 1e-9, "{name}: {worst}");
    }
}

#[test]
fn inverse_dynamics_agrees_with_the_arm_models_newton_euler() {
    let arm = ArmModel::default_forearm();
    let body = forearm();
    assert_eq!(
        body.coordinate_names(),
        arm.coordinate_names()
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
    );
    let mut random = Random(17);
    let (mut worst, mut worst_mass): (f64, f64) = (0.0, 0.0);
    for _ in 0..200 {
        let q = random.posture(&body);
        let qd = random.vector(4, 4.0);
        let qdd = random.vector(4, 30.0);
        let ours = inverse(&body, &q, &qd, &qdd);
        let theirs = arm.inverse_dynamics(&q, &qd, &qdd);
        let scale = theirs.amax().max(1.0);
        for k in 0..4 {
            worst = worst.max((ours[k] - theirs[k]).abs() / scale);
        }
        let m = body.mass_matrix(&q);
        worst_mass = worst_mass.max((m - arm.mass_matrix(&q)).amax());
        let mut posture = Vec::new();
        body.model_posture(&q, &mut posture);
        assert_eq!(posture, q);
    }
    println!(
        "forearm.toml: max |τ - τ_arm| / scale = {worst:.1e}, max |M - M_arm| = {worst_mass:.1e} kg m²"
    );
    assert!(worst < 1e-12, "{worst}");
    assert!(worst_mass < 1e-14, "{worst_mass}");
    assert_eq!(body.posture_index(), [0, 1, 2, 3]);
}

/// The Cholesky factor exists and M equals its transpose.
fn assert_symmetric_positive_definite(name: &str, m: &DMatrix<f64>) {
    let asymmetry = (m - m.transpose()).amax();
    assert!(asymmetry <= 1e-15 * m.amax(), "{name}: {asymmetry}");
    let eigen = m.clone().symmetric_eigen();
    assert!(
        eigen.eigenvalues.min() > 0.0,
        "{name}: {}",
        eigen.eigenvalues
    );
}

#[test]
fn mass_matrix_is_symmetric_positive_definite_and_the_inverse_dynamics_linear_part() {
    let mut random = Random(3);
    for (name, body) in models() {
        let n = body.n_coordinates();
        let mut smallest = f64::INFINITY;
        for _ in 0..50 {
            let q = random.posture(&body);
            let m = body.mass_matrix(&q);
            assert_symmetric_positive_definite(name, &m);
            smallest = smallest.min(m.clone().symmetric_eigen().eigenvalues.min());
            // M's columns are τ(q, 0, e_j) - τ(q, 0, 0).
            let zero = vec![0.0; n];
            let gravity = inverse(&body, &q, &zero, &zero);
            for j in 0..n {
                let mut e = zero.clone();
                e[j] = 1.0;
                let column = inverse(&body, &q, &zero, &e);
                for i in 0..n {
                    let d = column[i] - gravity[i] - m[(i, j)];
                    assert!(d.abs() < 1e-12 * (1.0 + max_abs(&gravity)), "{name}: {d}");
                }
            }
        }
        println!("{name}: smallest eigenvalue of M over 50 postures {smallest:.3e}");
    }
}

#[test]
fn coriolis_is_consistent_with_the_rate_of_the_mass_matrix() {
    // q̇ᵀ (dM/dt - 2 C) q̇ = 0, dM/dt by a central difference along q̇.
    let mut random = Random(11);
    for (name, body) in models() {
        let body = body.with_gravity(Vector3::zeros());
        let n = body.n_coordinates();
        let mut worst: f64 = 0.0;
        for _ in 0..50 {
            let q = random.posture(&body);
            let qd = random.vector(n, 3.0);
            let h = 1e-6;
            let shifted = |s: f64| {
                let q: Vec<f64> = q.iter().zip(&qd).map(|(q, v)| q + s * v).collect();
                body.mass_matrix(&q)
            };
            let m_dot = (shifted(h) - shifted(-h)) / (2.0 * h);
            let v = DVector::from_column_slice(&qd);
            let c_qd = DVector::from_vec(inverse(&body, &q, &qd, &vec![0.0; n]));
            let power = (v.transpose() * &m_dot * &v)[0];
            let residual = power - 2.0 * v.dot(&c_qd);
            worst = worst.max(residual.abs() / (power.abs() + 2.0 * v.dot(&c_qd).abs()));
        }
        println!("{name}: max |q̇ᵀ(dM/dt - 2C)q̇| / scale = {worst:.1e}");
        assert!(worst < 1e-6, "{name}: {worst}");
    }
}

/// One classical Runge-Kutta step of the passive dynamics under `tau = 0`.
fn rk4_step(body: &Multibody, q: &mut [f64], qd: &mut [f64], dt: f64) {
    let n = body.n_coordinates();
    let zero = vec![0.0; n];
    let rate = |q: &[f64], qd: &[f64]| (qd.to_vec(), forward(body, q, qd, &zero));
    let add = |x: &[f64], k: &[f64], s: f64| -> Vec<f64> {
        x.iter().zip(k).map(|(x, k)| x + s * k).collect()
    };
    let (k1q, k1v) = rate(q, qd);
    let (k2q, k2v) = rate(&add(q, &k1q, dt / 2.0), &add(qd, &k1v, dt / 2.0));
    let (k3q, k3v) = rate(&add(q, &k2q, dt / 2.0), &add(qd, &k2v, dt / 2.0));
    let (k4q, k4v) = rate(&add(q, &k3q, dt), &add(qd, &k3v, dt));
    for i in 0..n {
        q[i] += dt / 6.0 * (k1q[i] + 2.0 * k2q[i] + 2.0 * k3q[i] + k4q[i]);
        qd[i] += dt / 6.0 * (k1v[i] + 2.0 * k2v[i] + 2.0 * k3v[i] + k4v[i]);
    }
}

fn kinetic_energy(body: &Multibody, q: &[f64], qd: &[f64]) -> f64 {
    let v = DVector::from_column_slice(qd);
    0.5 * (v.transpose() * body.mass_matrix(q) * &v)[0]
}

/// MoBL's wrist_hand_r1 follows deviation through a three-knot SimmSpline whose second
/// derivative jumps to 0 beyond its end knots, where q̈ jumps; a fixed-step RK4 crosses such a
/// jump at first order (a relative energy error of 6e-6 in one step at 2e-4 s), so the RK4
/// energy check keeps deviation between those knots (checked), and the error-controlled
/// integrator checks a motion that crosses them.
const MOBL_DEVIATION_KNOTS: (f64, f64) = (-0.174533, 0.436332);

#[test]
fn passive_motion_without_gravity_conserves_kinetic_energy() {
    for (name, body) in models() {
        let body = body.with_gravity(Vector3::zeros());
        let n = body.n_coordinates();
        let mobl = name.starts_with("MoBL");
        // Off the ranges' ends, moving every coordinate.
        let (mut q, mut qd): (Vec<f64>, Vec<f64>) = if mobl {
            (vec![1.0, 0.3, 0.13, 0.2], vec![1.5, 1.0, 0.4, -0.6])
        } else {
            let q = body
                .default_coordinates()
                .iter()
                .zip(body.coordinate_ranges())
                .map(|(d, (lo, hi))| (d + 0.3).clamp(*lo, *hi))
                .collect();
            (q, (0..n).map(|k| [2.0, -1.5, 1.0, -0.7][k % 4]).collect())
        };
        let start = kinetic_energy(&body, &q, &qd);
        let (mut drift, mut deviation): (f64, (f64, f64)) = (0.0, (q[n - 1], q[n - 1]));
        let dt = 2e-4;
        for _ in 0..2500 {
            rk4_step(&body, &mut q, &mut qd, dt);
            drift = drift.max((kinetic_energy(&body, &q, &qd) - start).abs() / start);
            if mobl {
                deviation = (deviation.0.min(q[2]), deviation.1.max(q[2]));
            }
        }
        println!(
            "{name}: kinetic energy {start:.4e} J, max relative drift over 0.5 s by RK4 at \
             {dt} s: {drift:.1e}"
        );
        assert!(drift < 1e-10, "{name}: {drift}");
        if mobl {
            println!(
                "{name}: deviation within [{:.3}, {:.3}] rad",
                deviation.0, deviation.1
            );
            assert!(deviation.0 > MOBL_DEVIATION_KNOTS.0 && deviation.1 < MOBL_DEVIATION_KNOTS.1);
            // Faster, across the knot at -0.1745 rad, by Dormand-Prince at 1e-12.
            let mut y = vec![1.0, 0.3, 0.13, 0.2, 2.0, -1.5, 0.5, -0.7];
            let start = kinetic_energy(&body, &y[..4], &y[4..]);
            let (mut t, mut h, mut lowest) = (0.0, 1e-4, f64::INFINITY);
            let mut drift: f64 = 0.0;
            for k in 1..=50 {
                dormand_prince(&body, &mut y, &mut t, 0.01 * k as f64, &mut h, 1e-12);
                drift = drift.max((kinetic_energy(&body, &y[..4], &y[4..]) - start).abs() / start);
                lowest = lowest.min(y[2]);
            }
            println!(
                "{name}: through the knot (deviation down to {lowest:.3} rad) by Dormand-Prince: \
                 max relative drift {drift:.1e}"
            );
            assert!(lowest < MOBL_DEVIATION_KNOTS.0 && drift < 1e-9, "{drift}");
        }
    }
}

#[test]
fn mobl_locked_by_the_caller_is_the_forearm_file() {
    let (Some(full), Some(forearm)) = (
        osim("MOBL_ARMS_41.osim", &mobl_lock()),
        osim("reference/MOBL_ARMS_41_forearm.osim", &[]),
    ) else {
        return;
    };
    let names = ["elbow_flexion", "pro_sup", "deviation", "flexion"];
    assert_eq!(full.coordinate_names(), names);
    assert_eq!(forearm.coordinate_names(), names);
    assert_eq!(full.posture_index(), forearm.posture_index());
    let mut random = Random(5);
    for _ in 0..20 {
        let q = random.posture(&full);
        let qd = random.vector(4, 2.0);
        let qdd = random.vector(4, 10.0);
        let (a, b) = (
            inverse(&full, &q, &qd, &qdd),
            inverse(&forearm, &q, &qd, &qdd),
        );
        for k in 0..4 {
            assert!(
                (a[k] - b[k]).abs() < 1e-12 * (1.0 + max_abs(&b)),
                "{a:?} {b:?}"
            );
        }
    }
}

#[test]
fn mobl_posture_holds_the_locked_coordinates_at_their_defaults() {
    let Some(model) = osim_model("MOBL_ARMS_41.osim") else {
        return;
    };
    let body = Multibody::from_osim(model, &mobl_lock()).unwrap();
    let independent: Vec<String> = model
        .independent_coordinates()
        .iter()
        .map(|c| c.name.clone())
        .collect();
    let q = [1.1, 0.4, 0.1, -0.3];
    let mut posture = Vec::new();
    body.model_posture(&q, &mut posture);
    assert_eq!(posture.len(), independent.len());
    let defaults = model.default_posture();
    for (i, name) in independent.iter().enumerate() {
        match body.posture_index().iter().position(|&k| k == i) {
            Some(free) => {
                assert_eq!(&body.coordinate_names()[free], name);
                assert_eq!(posture[i], q[free]);
            }
            None => assert_eq!(posture[i], defaults[i], "{name}"),
        }
    }
    // The posture is what the model's kinematics take.
    assert_eq!(
        model.moment_arms(&posture).unwrap().nrows(),
        independent.len()
    );
}

#[test]
fn locking_an_unknown_or_dependent_coordinate_is_an_error_naming_it() {
    let Some(model) = osim_model("MOBL_ARMS_41.osim") else {
        return;
    };
    let error = |lock: &str| -> MultibodyError {
        Multibody::from_osim(model, &[lock.to_string()]).unwrap_err()
    };
    let unknown = error("elbow_flex");
    assert!(unknown.message.contains("elbow_flex"), "{unknown}");
    let dependent = error("wrist_hand_r1");
    assert!(
        dependent.message.contains("wrist_hand_r1") && dependent.message.contains("dependent"),
        "{dependent}"
    );
}

#[test]
fn a_coordinate_that_moves_no_mass_is_an_error_not_a_panic() {
    let toml = r#"
name = "massless tip"
gravity = [0.0, -9.81, 0.0]
max_muscle_stress = 1.0
[[segments]]
name = "ground"
[[segments]]
name = "arm"
parent = "ground"
mass = 1.0
center_of_mass = [0.0, -0.2, 0.0]
inertia = [0.01, 0.001, 0.01, 0.0, 0.0, 0.0]
joint = { coordinate = "shoulder", origin = [0.0, 0.0, 0.0], axis = [0.0, 0.0, 1.0], range = [-1.0, 1.0] }
[[segments]]
name = "pointer"
parent = "arm"
joint = { coordinate = "pointer", origin = [0.0, -0.4, 0.0], axis = [0.0, 0.0, 1.0], range = [-1.0, 1.0] }
"#;
    let body = Multibody::from_arm(&ArmModel::from_toml_str(toml).unwrap());
    let mut qdd = [0.0; 2];
    let error = body
        .forward_dynamics(&[0.1, 0.2], &[0.0, 0.0], &[0.0, 0.0], &mut qdd)
        .unwrap_err();
    assert!(error.message.contains("pointer"), "{error}");
    assert!(qdd.iter().all(|x| x.is_nan()));
}

/// `names=values` pairs, comma-separated, as `passive_motion.py` takes a posture.
fn assignments(names: &[String], v: &[f64]) -> String {
    names
        .iter()
        .zip(v)
        .map(|(n, x)| format!("{n}={x:e}"))
        .collect::<Vec<_>>()
        .join(",")
}

/// The JSON result `passive_motion.py` printed (the last line that is a JSON object; its log
/// lines come before); None (with a message) where the Python has no OpenSim.
fn passive_motion_result(output: &Output, python: &Path) -> Option<serde_json::Value> {
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    if stderr.contains("No module named 'opensim'") {
        eprintln!("SKIPPED: OpenSim is not installed in {}", python.display());
        return None;
    }
    assert!(
        output.status.success(),
        "passive_motion.py failed:\n{stderr}"
    );
    let result = stdout
        .lines()
        .rev()
        .find_map(|l| {
            serde_json::from_str::<serde_json::Value>(l)
                .ok()
                .filter(serde_json::Value::is_object)
        })
        .expect("JSON output");
    Some(result)
}

/// Each of `names`' series of values in a `passive_motion.py` result.
fn coordinate_series(result: &serde_json::Value, names: &[String]) -> Vec<Vec<f64>> {
    names
        .iter()
        .map(|n| {
            result["q"][n]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect()
        })
        .collect()
}

/// OpenSim's passive motion of `model` from (q, q̇), coordinates `lock` locked, at `times`:
/// each free coordinate's values; None (with a message) without OpenSim.
fn opensim_passive_motion(
    model: &PathBuf,
    lock: &[String],
    names: &[String],
    q: &[f64],
    qd: &[f64],
    times: &[f64],
) -> Option<Vec<Vec<f64>>> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let python = root.join(".venv/bin/python");
    if !python.exists() {
        eprintln!("SKIPPED: {} is absent", python.display());
        return None;
    }
    let times_arg: Vec<String> = times.iter().map(|t| t.to_string()).collect();
    let output = Command::new(&python)
        .arg(root.join("tests/opensim/passive_motion.py"))
        .arg(model)
        .args(["--lock", &lock.join(",")])
        .args([
            "--q",
            &assignments(names, q),
            "--qd",
            &assignments(names, qd),
        ])
        .args(["--times", &times_arg.join(","), "--accuracy", "1e-10"])
        .output()
        .unwrap();
    let result = passive_motion_result(&output, &python)?;
    println!(
        "OpenSim 4.6 integrated {} s in {:.3} s",
        times.last().unwrap(),
        result["seconds"].as_f64().unwrap()
    );
    Some(coordinate_series(&result, names))
}

/// The passive dynamics `y = [q; q̇]`, `ẏ = [q̇; q̈(τ = 0)]`.
fn passive_rate(body: &Multibody, y: &[f64]) -> Vec<f64> {
    let n = body.n_coordinates();
    let mut rate = y[n..].to_vec();
    rate.extend(forward(body, &y[..n], &y[n..], &vec![0.0; n]));
    rate
}

/// Integrates the passive dynamics from `t` to `t_end` by Dormand and Prince's 5(4) pair with
/// error control (relative and absolute tolerance `tolerance`, step `h` carried over), as
/// OpenSim's error-controlled Runge-Kutta-Merson: step rejection resolves the jumps of q̈ where
/// a coupler's spline passes its end knots (its second derivative jumps to 0 there), which a
/// fixed-step method would cross at first order. Returns the steps taken.
fn dormand_prince(
    body: &Multibody,
    y: &mut Vec<f64>,
    t: &mut f64,
    t_end: f64,
    h: &mut f64,
    tolerance: f64,
) -> usize {
    // The stages' coefficients (the system is autonomous: no stage times needed).
    const A: [&[f64]; 6] = [
        &[0.2],
        &[3.0 / 40.0, 9.0 / 40.0],
        &[44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0],
        &[
            19372.0 / 6561.0,
            -25360.0 / 2187.0,
            64448.0 / 6561.0,
            -212.0 / 729.0,
        ],
        &[
            9017.0 / 3168.0,
            -355.0 / 33.0,
            46732.0 / 5247.0,
            49.0 / 176.0,
            -5103.0 / 18656.0,
        ],
        &[
            35.0 / 384.0,
            0.0,
            500.0 / 1113.0,
            125.0 / 192.0,
            -2187.0 / 6784.0,
            11.0 / 84.0,
        ],
    ];
    // The fifth-order weights minus the embedded fourth-order ones.
    const E: [f64; 7] = [
        71.0 / 57600.0,
        0.0,
        -71.0 / 16695.0,
        71.0 / 1920.0,
        -17253.0 / 339200.0,
        22.0 / 525.0,
        -1.0 / 40.0,
    ];
    let mut steps = 0;
    while *t < t_end {
        let step = h.min(t_end - *t);
        let mut k = vec![passive_rate(body, y)];
        for a in A {
            let stage: Vec<f64> = (0..y.len())
                .map(|i| y[i] + step * a.iter().zip(&k).map(|(a, k)| a * k[i]).sum::<f64>())
                .collect();
            k.push(passive_rate(body, &stage));
        }
        // The last stage was evaluated at the fifth-order solution (first same as last).
        let next: Vec<f64> = (0..y.len())
            .map(|i| y[i] + step * A[5].iter().zip(&k).map(|(a, k)| a * k[i]).sum::<f64>())
            .collect();
        let error = ((0..y.len())
            .map(|i| {
                let e = step * E.iter().zip(&k).map(|(e, k)| e * k[i]).sum::<f64>();
                let scale = tolerance * (1.0 + y[i].abs().max(next[i].abs()));
                (e / scale).powi(2)
            })
            .sum::<f64>()
            / y.len() as f64)
            .sqrt();
        if error <= 1.0 {
            *t += step;
            *y = next;
            steps += 1;
        }
        *h = step * (0.9 * error.max(1e-10).powf(-0.2)).clamp(0.2, 5.0);
    }
    steps
}

/// Ours by Dormand-Prince (tolerance 1e-12) against OpenSim's, at every 0.1 s to 1 s: the largest difference (rad).
fn compare_passive_motion(
    relative: &'static str,
    lock: &[String],
    q0: &[f64],
    qd0: &[f64],
) -> Option<f64> {
    let path = shared(relative)?;
    let body = Multibody::from_osim(osim_model(relative)?, lock).unwrap();
    let times: Vec<f64> = (1..=10).map(|k| 0.1 * k as f64).collect();
    let reference = opensim_passive_motion(&path, lock, body.coordinate_names(), q0, qd0, &times)?;
    let n = body.n_coordinates();
    let mut y: Vec<f64> = q0.iter().chain(qd0).copied().collect();
    let (mut t, mut h, mut steps) = (0.0, 1e-4, 0);
    let mut worst: f64 = 0.0;
    for (sample, &t_end) in times.iter().enumerate() {
        steps += dormand_prince(&body, &mut y, &mut t, t_end, &mut h, 1e-12);
        let q = &y[..n];
        for (k, name) in body.coordinate_names().iter().enumerate() {
            let d = (q[k] - reference[k][sample]).abs();
            worst = worst.max(d);
            if sample == times.len() - 1 {
                println!(
                    "{relative}: {name} at 1 s: ours {:+.9} rad, OpenSim {:+.9} rad ({d:.1e})",
                    q[k], reference[k][sample]
                );
            }
        }
    }
    println!(
        "{relative}: max |q - q_OpenSim| over 0.1..1 s = {worst:.1e} rad ({steps} Dormand-Prince \
         steps)"
    );
    Some(worst)
}

#[test]
fn arm26_passive_motion_matches_opensim() {
    // Shoulder elevation and elbow flexion from a raised, swinging arm.
    let Some(worst) = compare_passive_motion("arm26.osim", &[], &[0.4, 1.2], &[1.5, -2.0]) else {
        return;
    };
    assert!(worst < 1e-6, "{worst}");
}

#[test]
fn mobl_forearm_passive_motion_matches_opensim() {
    // elbow_flexion, pro_sup, deviation, flexion.
    let Some(worst) = compare_passive_motion(
        "reference/MOBL_ARMS_41_forearm.osim",
        &[],
        &[1.2, 0.3, 0.1, 0.2],
        &[-1.0, 2.0, 0.5, -1.5],
    ) else {
        return;
    };
    assert!(worst < 1e-6, "{worst}");
}

/// (q, a velocity, a torque or acceleration)
type Sample = (Vec<f64>, Vec<f64>, Vec<f64>);

/// The cost of one call, for the record: `cargo test --release -p plant --test multibody
/// timing -- --ignored --nocapture`.
#[test]
#[ignore]
fn timing_of_forward_and_inverse_dynamics() {
    for (name, body) in models() {
        let n = body.n_coordinates();
        let mut random = Random(1);
        let states: Vec<Sample> = (0..64)
            .map(|_| {
                let q = random.posture(&body);
                (q, random.vector(n, 2.0), random.vector(n, 5.0))
            })
            .collect();
        let calls = 200_000;
        let time = |f: &mut dyn FnMut(&Sample, &mut [f64])| {
            let mut out = vec![0.0; n];
            let start = std::time::Instant::now();
            for k in 0..calls {
                f(&states[k % states.len()], &mut out);
            }
            start.elapsed().as_secs_f64() / calls as f64 * 1e6
        };
        let forward_us = time(&mut |(q, qd, tau), out| {
            body.forward_dynamics(q, qd, tau, out).unwrap();
        });
        let inverse_us = time(&mut |(q, qd, qdd), out| body.inverse_dynamics(q, qd, qdd, out));
        println!(
            "{name}: {n} coordinates, forward_dynamics {forward_us:.2} us, inverse_dynamics \
             {inverse_us:.2} us per call"
        );
    }
}
