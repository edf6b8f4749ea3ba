//! Tests of the arm model: exact moment arms against finite differences, E(q) rank over the
//! workspace, moment arms against Lemay and Crago 1996, inverse dynamics against a pendulum and
//! the McKibben actuator model.
use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::DMatrix;
use plant::arm::lemay_crago::{
    model_muscles, ELBOW_FLEXION, ELBOW_RANGE, WRIST_FLEXION, WRIST_RANGE,
};
use plant::arm::{workspace_grid, ArmModel, WireKinematics};
use plant::pneumatic::{McKibben, PneumaticError, PressureDynamics};

fn forearm() -> ArmModel {
    ArmModel::default_forearm()
}

/// One link of 2 kg on a hinge about z (its axis given unnormalised), no muscles.
const PENDULUM: &str = r#"
        name = "pendulum"
        gravity = [0.0, -9.81, 0.0]
        max_muscle_stress = 1.0
        [[segments]]
        name = "ground"
        [[segments]]
        name = "link"
        parent = "ground"
        mass = 2.0
        center_of_mass = [0.0, -0.3, 0.0]
        inertia = [0.01, 0.002, 0.02, 0.0, 0.0, 0.0]
        [segments.joint]
        coordinate = "theta"
        origin = [0.0, 0.0, 0.0]
        axis = [0.0, 0.0, 2.0]
        range = [-3.2, 3.2]
    "#;

#[test]
fn default_model_has_the_four_dof_the_muscles_and_eight_actuators() {
    let m = forearm();
    assert_eq!(
        m.coordinate_names(),
        [
            "elbow_flexion",
            "pronation",
            "wrist_flexion",
            "wrist_deviation"
        ]
    );
    for name in [
        "BIClong", "BICshort", "BRA", "BRD", "TRIlong", "TRIlat", "TRImed", "ANC", "PT", "SUP",
        "PQ", "FCR", "FCU", "ECRL", "ECRB", "ECU", "FDS", "PL",
    ] {
        assert!(m.muscle_index(name).is_some(), "missing muscle {name}");
    }
    assert_eq!(m.n_actuators(), 8);
    for (j, a) in m.actuators.iter().enumerate() {
        assert!((a.cross_section_area - 1e-4 * PI).abs() < 1e-15);
        assert_eq!(a.max_force, 60.0);
        assert_eq!(a.max_pressure, 0.4e6);
        assert_eq!(m.max_actuator_forces()[j], 60.0);
    }
    let fmax = m.max_muscle_forces();
    let pcsa = m.pcsa();
    for j in 0..m.n_muscles() {
        assert!((fmax[j] - 0.7e6 * pcsa[j]).abs() < 1e-9);
        assert!(!m.muscles[j].source.get("pcsa").unwrap().is_empty());
        assert!(!m.muscles[j].source.get("geometry").unwrap().is_empty());
    }
}

fn finite_difference(m: &ArmModel, q: &[f64], actuators: bool) -> nalgebra::DMatrix<f64> {
    let h = 1e-6;
    let n = if actuators {
        m.n_actuators()
    } else {
        m.n_muscles()
    };
    let mut fd = nalgebra::DMatrix::zeros(m.n_coordinates(), n);
    for i in 0..m.n_coordinates() {
        let (mut qp, mut qm) = (q.to_vec(), q.to_vec());
        qp[i] += h;
        qm[i] -= h;
        let (lp, lm) = if actuators {
            (m.actuator_lengths(&qp), m.actuator_lengths(&qm))
        } else {
            (m.muscle_lengths(&qp), m.muscle_lengths(&qm))
        };
        fd.set_row(i, &(-(lp - lm) / (2.0 * h)).transpose());
    }
    fd
}

#[test]
fn moment_arms_are_the_exact_negative_length_derivative() {
    let m = forearm();
    let mut worst: f64 = 0.0;
    for q in workspace_grid(&m, 3) {
        for actuators in [false, true] {
            let exact = if actuators {
                m.actuator_moment_arms(&q)
            } else {
                m.moment_arms(&q)
            };
            let fd = finite_difference(&m, &q, actuators);
            worst = worst.max((exact - fd).abs().max());
        }
    }
    // Central differences with h = 1e-6 rad on lengths ~0.3 m: truncation ~1e-13, rounding ~1e-10.
    assert!(worst < 1e-8, "largest |A - A_fd| = {worst} m");
}

/// The one-pass geometry (one pose in the thread's buffer, every path once) gives what the
/// per-wire calls give, bit for bit, into storage full of NaN, also right after the thread
/// posed a model of another size.
#[test]
fn one_pass_geometry_matches_the_per_wire_kinematics_bit_for_bit() {
    let m = forearm();
    let pendulum = ArmModel::from_toml_str(PENDULUM).unwrap();
    let (n, k) = (m.n_coordinates(), m.n_muscles());
    for (i, q) in workspace_grid(&m, 3).into_iter().enumerate() {
        if i % 2 == 0 {
            // Leaves the thread's pose buffer at the pendulum's size.
            let _ = pendulum.actuator_lengths(&[0.3]);
        }
        let mut lengths = vec![f64::NAN; k];
        let mut arms = DMatrix::from_element(n, k, f64::NAN);
        m.muscle_geometry_into(&q, &mut lengths, &mut arms);
        let (actuator_lengths, actuator_arms) = m.actuator_geometry(&q);
        // Every wire's length and moment arms against its own per-wire kinematics.
        let same = |what: &str,
                    lengths: &[f64],
                    arms: &DMatrix<f64>,
                    wire: &dyn Fn(usize) -> WireKinematics| {
            for (j, length) in lengths.iter().enumerate() {
                let w = wire(j);
                assert_eq!(length.to_bits(), w.length.to_bits(), "{what} {j} at {q:?}");
                for c in 0..n {
                    let expected = -w.length_gradient[c];
                    assert_eq!(
                        arms[(c, j)].to_bits(),
                        expected.to_bits(),
                        "{what} {j}, {c}"
                    );
                }
            }
        };
        same("muscle", &lengths, &arms, &|j| m.muscle_kinematics(&q, j));
        same(
            "actuator",
            actuator_lengths.as_slice(),
            &actuator_arms,
            &|j| m.actuator_kinematics(&q, j),
        );
        assert_eq!(arms, m.moment_arms(&q));
        assert_eq!(nalgebra::DVector::from_vec(lengths), m.muscle_lengths(&q));
    }
}

#[test]
fn moment_arm_sign_convention_flexors_positive() {
    let m = forearm();
    let q = [FRAC_PI_2, 0.0, 0.0, 0.0];
    let a = m.moment_arms(&q);
    let e = m.coordinate_index("elbow_flexion").unwrap();
    let p = m.coordinate_index("pronation").unwrap();
    let w = m.coordinate_index("wrist_flexion").unwrap();
    let d = m.coordinate_index("wrist_deviation").unwrap();
    let arm = |muscle: &str, c: usize| a[(c, m.muscle_index(muscle).unwrap())];
    for flexor in ["BIClong", "BICshort", "BRA", "BRD"] {
        assert!(
            arm(flexor, e) > 0.01,
            "{flexor} elbow moment arm {}",
            arm(flexor, e)
        );
    }
    for extensor in ["TRIlong", "TRIlat", "TRImed", "ANC"] {
        assert!(
            arm(extensor, e) < -0.005,
            "{extensor} elbow moment arm {}",
            arm(extensor, e)
        );
    }
    for pronator in ["PT", "PQ"] {
        assert!(
            arm(pronator, p) > 0.002,
            "{pronator} pronation moment arm {}",
            arm(pronator, p)
        );
    }
    for supinator in ["SUP", "BIClong", "BICshort"] {
        assert!(
            arm(supinator, p) < 0.0,
            "{supinator} pronation moment arm {}",
            arm(supinator, p)
        );
    }
    for flexor in ["FCR", "FCU", "PL", "FDS"] {
        assert!(
            arm(flexor, w) > 0.005,
            "{flexor} wrist flexion moment arm {}",
            arm(flexor, w)
        );
    }
    for extensor in ["ECRL", "ECRB", "ECU"] {
        assert!(
            arm(extensor, w) < -0.003,
            "{extensor} wrist flexion moment arm {}",
            arm(extensor, w)
        );
    }
    for radial in ["ECRL", "FCR"] {
        assert!(
            arm(radial, d) > 0.0,
            "{radial} radial deviation moment arm {}",
            arm(radial, d)
        );
    }
    for ulnar in ["ECU", "FCU"] {
        assert!(
            arm(ulnar, d) < 0.0,
            "{ulnar} radial deviation moment arm {}",
            arm(ulnar, d)
        );
    }
}

/// Largest |r_model - r_LC| [m] per regression over its angle range.
fn lemay_crago_errors(m: &ArmModel) -> Vec<(String, f64, f64)> {
    let e = m.coordinate_index("elbow_flexion").unwrap();
    let w = m.coordinate_index("wrist_flexion").unwrap();
    let mut out = Vec::new();
    for (regs, range, c) in [
        (&ELBOW_FLEXION[..], ELBOW_RANGE, e),
        (&WRIST_FLEXION[..], WRIST_RANGE, w),
    ] {
        for r in regs {
            for name in model_muscles(r.muscle) {
                let j = m.muscle_index(name).unwrap();
                let (mut worst, mut peak) = (0.0f64, 0.0f64);
                for i in 0..=26 {
                    let a = range[0] + (range[1] - range[0]) * i as f64 / 26.0;
                    let mut q = vec![0.0; 4];
                    if c == w {
                        q[e] = FRAC_PI_2;
                    }
                    q[c] = a;
                    let arm = m.moment_arms(&q)[(c, j)];
                    worst = worst.max((arm - r.moment_arm(a)).abs());
                    peak = peak.max(r.moment_arm(a).abs());
                }
                out.push((
                    format!("{} {name}", if c == e { "elbow" } else { "wrist" }),
                    worst,
                    peak,
                ));
            }
        }
    }
    out
}

#[test]
fn moment_arms_follow_lemay_crago() {
    let m = forearm();
    let errors = lemay_crago_errors(&m);
    for (name, worst, peak) in &errors {
        eprintln!(
            "{name}: max |error| {:.2} mm (peak |r_LC| {:.1} mm)",
            worst * 1e3,
            peak * 1e3
        );
    }
    // Straight wires without wrapping cannot follow every fifth-order curve: the fit
    // (plant/examples/fit_forearm_geometry.rs) leaves up to 12 mm (BRD, whose curve peaks at
    // 72 mm; the triceps heads about 9.5 mm: the constant-arm pulley over the trochlea is not
    // a straight wire). Measured values are printed above.
    for (name, worst, _) in &errors {
        let tol = 0.0125;
        assert!(
            *worst < tol,
            "{name}: max |r - r_LC| = {:.2} mm > {:.1} mm",
            worst * 1e3,
            tol * 1e3
        );
    }
}

#[test]
fn exoskeleton_moment_arm_matrix_has_rank_four_over_the_workspace() {
    let m = forearm();
    let mut smallest = f64::INFINITY;
    for q in workspace_grid(&m, 5) {
        let e = m.actuator_moment_arms(&q);
        let sv = e.svd(false, false).singular_values;
        smallest = smallest.min(sv.min());
    }
    eprintln!("smallest singular value of E over 625 postures: {smallest:.4} m");
    assert!(
        smallest > 5e-3,
        "E(q) nearly rank-deficient: sigma_min = {smallest} m"
    );
}

#[test]
fn actuators_stay_between_rest_length_and_largest_contraction_bound() {
    let m = forearm();
    let mut largest = vec![0.0f64; m.n_actuators()];
    for q in workspace_grid(&m, 5) {
        let l = m.actuator_lengths(&q);
        for j in 0..m.n_actuators() {
            let act = m.mckibben(j);
            assert!(
                act.contraction(l[j]) >= -1e-9,
                "{} is longer than its rest length",
                m.actuators[j].name
            );
            largest[j] = largest[j].max(act.contraction(l[j]));
        }
    }
    // Within the rated stroke every actuator pulls p_max at P_max, so Step 4's pressure_for_force
    // finds a pressure for every Step 2 driving force 0..p_max anywhere in the workspace.
    for (j, largest) in largest.iter().enumerate() {
        let a = &m.actuators[j];
        let act = m.mckibben(j);
        eprintln!(
            "{}: contraction 0..{:.1} % over the workspace, rated {:.1} %, epsilon_max {:.1} %",
            a.name,
            100.0 * largest,
            100.0 * a.rated_contraction,
            100.0 * act.max_contraction()
        );
        assert!(
            *largest <= a.rated_contraction,
            "{} contracts {:.1} % over the workspace, past its rated {:.1} %",
            a.name,
            100.0 * largest,
            100.0 * a.rated_contraction
        );
    }
    // And at the most contracted workspace posture of each actuator, p_max needs at most P_max.
    for q in workspace_grid(&m, 5) {
        let l = m.actuator_lengths(&q);
        for j in 0..m.n_actuators() {
            let a = &m.actuators[j];
            let p = m.mckibben(j).pressure_for_force(a.max_force, l[j]);
            assert!(p.is_ok(), "{} at q = {q:?}: {:?}", a.name, p);
        }
    }
}

#[test]
fn inverse_dynamics_of_a_pendulum_matches_the_analytic_solution() {
    let m = ArmModel::from_toml_str(PENDULUM).unwrap();
    for &(q, qd, qdd) in &[
        (0.0, 0.0, 0.0),
        (0.7, 1.3, -2.0),
        (-1.2, -0.4, 3.5),
        (2.5, 5.0, 0.3),
    ] {
        let tau = m.inverse_dynamics(&[q], &[qd], &[qdd])[0];
        // τ = (I_zz + m L²) θ̈ + m g L sin θ (hanging at θ = 0, velocity does not enter).
        let expected = (0.02 + 2.0 * 0.09) * qdd + 2.0 * 9.81 * 0.3 * f64::sin(q);
        assert!(
            (tau - expected).abs() < 1e-12,
            "q = {q}: τ = {tau}, expected {expected}"
        );
    }
}

#[test]
fn forearm_mass_matrix_is_symmetric_positive_definite_and_gravity_torque_analytic() {
    let m = forearm();
    for q in workspace_grid(&m, 3) {
        let mm = m.mass_matrix(&q);
        assert!(
            (&mm - mm.transpose()).abs().max() < 1e-12,
            "M(q) not symmetric at {q:?}"
        );
        assert!(
            mm.clone().cholesky().is_some(),
            "M(q) not positive definite at {q:?}"
        );
    }
    // Elbow alone, with gravity: the forearm and hand as one pendulum about the elbow.
    let q = [0.8, 0.0, 0.0, 0.0];
    let tau = m.inverse_dynamics(&q, &[0.0; 4], &[0.0; 4]);
    let (mf, cf) = (m.segments[1].mass, -m.segments[1].center_of_mass[1]);
    let (mh, ch) = (m.segments[4].mass, 0.2689 - m.segments[4].center_of_mass[1]);
    let expected = 9.80665 * (mf * cf + mh * ch) * f64::sin(0.8);
    assert!(
        (tau[0] - expected).abs() < 1e-10,
        "gravity torque {} vs {expected}",
        tau[0]
    );
}

#[test]
fn model_errors_name_the_element_and_field() {
    let text = forearm_text().replacen("pcsa = 0.000454398", "pcsa = -0.000454398", 1);
    let err = ArmModel::from_toml_str(&text).unwrap_err().to_string();
    assert!(err.contains("muscle BIClong.pcsa"), "{err}");
    let text = forearm_text().replacen("segment = \"radius\"", "segment = \"radious\"", 1);
    let err = ArmModel::from_toml_str(&text).unwrap_err().to_string();
    assert!(
        err.contains("no such segment") && err.contains("radious"),
        "{err}"
    );
    let err = ArmModel::from_file("/nonexistent/forearm.toml")
        .unwrap_err()
        .to_string();
    assert!(err.starts_with("/nonexistent/forearm.toml"), "{err}");
}

fn forearm_text() -> String {
    plant::arm::model::FOREARM_TOML.to_string()
}

#[test]
fn mckibben_force_stiffness_and_pressure_for_force() {
    let c = 1e-4 * PI;
    let act = McKibben::from_rated_force(c, 0.4e6, 60.0, 0.0, 0.3);
    // The rating: 60 N at 0.4 MPa and rest length.
    assert!((act.force(0.4e6, 0.0) - 60.0).abs() < 1e-9);
    assert!(
        (act.braid_angle.to_degrees() - 49.32).abs() < 0.01,
        "{}",
        act.braid_angle.to_degrees()
    );
    // Zero force at ε_max, linear in pressure, decreasing with contraction.
    assert!(act.force(0.3e6, act.max_contraction()).abs() < 1e-9);
    assert!((act.force(0.2e6, 0.05) - 0.5 * act.force(0.4e6, 0.05)).abs() < 1e-9);
    assert!(act.force(0.4e6, 0.05) < act.force(0.4e6, 0.02));
    // Spring form F = K (l - l_eq) and the tangent stiffness against a finite difference.
    let (p, l) = (0.25e6, 0.29);
    let s = act.spring(p, l);
    assert!((s.stiffness * (l - s.equilibrium_length) - act.tension(p, l)).abs() < 1e-9);
    let h = 1e-7;
    let fd = (act.tension(p, l + h) - act.tension(p, l - h)) / (2.0 * h);
    assert!((fd - s.tangent_stiffness).abs() < 1e-3 * s.tangent_stiffness);
    // Step 4: the pressure for a desired force reproduces it.
    let pd = act.pressure_for_force(25.0, l).unwrap();
    assert!((act.tension(pd, l) - 25.0).abs() < 1e-9);
    assert!(matches!(
        act.pressure_for_force(60.0, 0.29),
        Err(PneumaticError::PressureTooHigh { .. })
    ));
    assert!(matches!(
        act.pressure_for_force(1.0, 0.999 * act.equilibrium_length()),
        Err(PneumaticError::TooShort { .. })
    ));
    assert!(matches!(
        act.pressure_for_force(-1.0, l),
        Err(PneumaticError::NegativeForce { .. })
    ));
    // First-order pressure dynamics: the exact step matches the ODE.
    let dyn_ = PressureDynamics {
        time_constant: 0.05,
    };
    let p1 = dyn_.exact_step(0.0, 0.4e6, 0.05);
    assert!((p1 - 0.4e6 * (1.0 - (-1.0f64).exp())).abs() < 1e-6);
    let (mut pe, dt) = (0.0, 1e-6);
    for _ in 0..50_000 {
        pe += dt * dyn_.derivative(pe, 0.4e6);
    }
    assert!((pe - p1).abs() < 1e-3 * 0.4e6);
}
