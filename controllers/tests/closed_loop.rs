//! Closed-loop tests of both controllers against the plant's own BDF simulation (no FMI),
//! with the controller sampled every 1 ms and its excitations held over each interval, as in
//! the co-simulation.

use controllers::operating_point::holding_point;
use controllers::output_tracking::{
    lie_derivatives, relative_degree, OutputTrackingController, ReferenceDerivatives,
    TrackingDiscretization, TrackingGains,
};
use controllers::pole_placement::PoleRule;
use controllers::reference::PiecewiseReference;
use controllers::servo::PolePlacementServo;
use controllers::switching::ActiveMuscle;
use plant::elbow::{ElbowParameters, ElbowPlant, ElbowSimulation, ANGLE, ANGULAR_VELOCITY};

#[path = "../../plant/tests/common/lcg.rs"]
mod lcg;
use lcg::Lcg;

const STEP: f64 = 1e-3;

fn plant() -> ElbowPlant {
    ElbowPlant::new(ElbowParameters::default()).unwrap()
}

fn servo_rule() -> PoleRule {
    PoleRule {
        unstable_pole: -5.0,
        slowest_pole: Some(-5.0),
    }
}

/// One closed-loop run: times, angles, references and excitations at the sampling instants.
struct Run {
    time: Vec<f64>,
    angle: Vec<f64>,
    reference: Vec<f64>,
    excitations: Vec<[f64; 2]>,
}

impl Run {
    /// sqrt(∫ e² dt) and sqrt(∫ (u_f² + u_e²) dt), rectangle rule on the 1 ms samples.
    fn norms(&self) -> (f64, f64) {
        let e: f64 = self
            .angle
            .iter()
            .zip(&self.reference)
            .map(|(a, r)| (a - r).powi(2) * STEP)
            .sum();
        let u: f64 = self
            .excitations
            .iter()
            .map(|u| (u[0] * u[0] + u[1] * u[1]) * STEP)
            .sum();
        (e.sqrt(), u.sqrt())
    }

    fn error_at(&self, t: f64) -> f64 {
        let i = self.time.iter().position(|&s| s >= t - 1e-12).unwrap();
        self.angle[i] - self.reference[i]
    }

    /// Time after `start` from which |e| stays below `band` until `end`.
    fn settling_time(&self, start: f64, end: f64, band: f64) -> f64 {
        let mut settled = start;
        for (i, &t) in self.time.iter().enumerate() {
            if t >= start && t < end && (self.angle[i] - self.reference[i]).abs() >= band {
                settled = t + STEP;
            }
        }
        settled - start
    }

    /// Largest excursion past `level` in direction `sign` over [start, end).
    fn overshoot(&self, start: f64, end: f64, level: f64, sign: f64) -> f64 {
        self.time
            .iter()
            .zip(&self.angle)
            .filter(|(t, _)| **t >= start && **t < end)
            .map(|(_, a)| sign * (a - level))
            .fold(0.0, f64::max)
    }

    fn inputs_within_bounds(&self) -> bool {
        self.excitations
            .iter()
            .all(|u| u.iter().all(|v| (0.0..=1.0).contains(v)) && (u[0] == 0.0 || u[1] == 0.0))
    }
}

fn simulate(
    initial_angle: f64,
    duration: f64,
    reference: &dyn Fn(f64) -> ReferenceDerivatives,
    mut controller: impl FnMut(&[f64; 8], &ReferenceDerivatives) -> [f64; 2],
) -> Run {
    let plant = plant();
    let x0 = holding_point(&plant, initial_angle).unwrap().state;
    let mut sim = ElbowSimulation::new(ElbowParameters::default(), x0, 0.0, 1e-6, 1e-8).unwrap();
    let steps = (duration / STEP).round() as usize;
    let mut run = Run {
        time: vec![],
        angle: vec![],
        reference: vec![],
        excitations: vec![],
    };
    for k in 0..steps {
        let t = k as f64 * STEP;
        let x = sim.state();
        let r = reference(t);
        let u = controller(&x, &r);
        run.time.push(t);
        run.angle.push(x[ANGLE]);
        run.reference.push(r.value);
        run.excitations.push(u);
        sim.advance_to(t + STEP, u).unwrap();
    }
    run
}

fn tracking_run(initial_angle: f64, duration: f64, r: &PiecewiseReference) -> Run {
    let ctl = OutputTrackingController::new(
        plant(),
        TrackingGains::default(),
        TrackingDiscretization::SampleAndHold { interval: STEP },
    )
    .unwrap();
    simulate(initial_angle, duration, &|t| r.evaluate(t), |x, rf| {
        ctl.command(x, rf).unwrap().excitations
    })
}

fn servo_run(initial_angle: f64, duration: f64, r: &PiecewiseReference) -> Run {
    let mut servo = PolePlacementServo::new(plant(), servo_rule()).unwrap();
    simulate(initial_angle, duration, &|t| r.evaluate(t), |x, rf| {
        servo.step(x, rf.value, STEP).unwrap().excitations
    })
}

/// States over the operating region: angles across the free range, activations, velocities.
fn operating_region() -> Vec<[f64; 8]> {
    let plant = plant();
    let mut states = vec![];
    for i in 0..12 {
        let angle = 0.15 + i as f64 * (2.85 / 11.0);
        for q in [[0.0, 0.0], [0.3, 0.0], [0.0, 0.7], [1.0, 1.0]] {
            for omega in [-4.0, 0.0, 4.0] {
                let mut x = plant.static_state(angle, q).unwrap();
                x[ANGULAR_VELOCITY] = omega;
                states.push(x);
            }
        }
    }
    states
}

#[test]
fn relative_degree_is_three_over_the_operating_region() {
    let plant = plant();
    for x in operating_region() {
        assert_eq!(
            relative_degree(&plant, &x, ActiveMuscle::Flexor, 1e-9),
            Some(3),
            "{x:?}"
        );
        assert_eq!(
            relative_degree(&plant, &x, ActiveMuscle::Extensor, 1e-9),
            Some(3),
            "{x:?}"
        );
        let d = lie_derivatives(&plant, &x);
        assert!(d.input_gain_2[0] > 0.0 && d.input_gain_2[1] < 0.0, "{d:?}");
        assert_eq!(d.input_gain_0, [0.0, 0.0]);
        assert_eq!(d.input_gain_1, [0.0, 0.0]);
    }
}

/// The exact Lie derivatives agree with central differences of f_ω along f and g (a check of
/// the plant's Jacobian use, not how the controller computes them).
#[test]
fn lie_derivatives_agree_with_central_differences() {
    let plant = plant();
    let f_omega = |x: &[f64; 8]| plant.drift(x)[ANGULAR_VELOCITY];
    for x in operating_region().into_iter().step_by(7) {
        let d = lie_derivatives(&plant, &x);
        let f = plant.drift(&x);
        let g = plant.input_jacobian(&x);
        let along = |v: &[f64; 8]| {
            let norm = v.iter().map(|a| a * a).sum::<f64>().sqrt();
            let eps = 1e-7 / norm.max(1e-300);
            let (mut p, mut m) = (x, x);
            for i in 0..8 {
                p[i] += eps * v[i];
                m[i] -= eps * v[i];
            }
            (f_omega(&p) - f_omega(&m)) / (2.0 * eps)
        };
        let third = along(&f);
        assert!(
            (d.third - third).abs() <= 1e-5 * (third.abs() + 1.0),
            "{} {}",
            d.third,
            third
        );
        for k in 0..2 {
            let column: [f64; 8] = std::array::from_fn(|i| g[(i, k)]);
            let gain = along(&column);
            let exact = d.input_gain_2[k];
            assert!(
                (exact - gain).abs() <= 1e-5 * gain.abs(),
                "{k}: {exact} {gain}"
            );
        }
        assert_eq!(d.first, x[ANGULAR_VELOCITY]);
    }
}

/// With the unclipped continuous law (16), y''' = L_f³h + L_g L_f²h u equals
/// y_R''' - c_2 e'' - c_1 e' - c_0 e (17).
#[test]
fn law_16_imposes_the_error_dynamics() {
    let plant = plant();
    let gains = TrackingGains::default();
    let ctl =
        OutputTrackingController::new(plant.clone(), gains, TrackingDiscretization::Continuous)
            .unwrap();
    for x in operating_region().into_iter().step_by(5) {
        let reference = ReferenceDerivatives {
            value: x[ANGLE] + 1e-6,
            first: 0.3,
            second: -2.0,
            third: 1.0,
        };
        let c = ctl.command(&x, &reference).unwrap();
        let d = c.lie;
        let u = if c.net_excitation >= 0.0 {
            [c.net_excitation, 0.0]
        } else {
            [0.0, -c.net_excitation]
        };
        let jerk = d.third + d.input_gain_2[0] * u[0] + d.input_gain_2[1] * u[1];
        let want = reference.third
            - gains.c2 * (d.second - reference.second)
            - gains.c1 * (d.first - reference.first)
            - gains.c0 * (d.output - reference.value);
        assert!(
            (jerk - want).abs() <= 1e-9 * (want.abs() + d.third.abs() + 1.0),
            "{jerk} {want}"
        );
    }
}

#[test]
fn sample_and_hold_gains_tend_to_the_paper_gains() {
    let g = TrackingGains::default();
    let fine = OutputTrackingController::new(
        plant(),
        g,
        TrackingDiscretization::SampleAndHold { interval: 1e-5 },
    )
    .unwrap()
    .feedback_gains();
    for (k, c) in fine.iter().zip([g.c0, g.c1, g.c2]) {
        // The deviation is O(c_2 h) = 5 %.
        assert!((k / c - 1.0).abs() < 0.06, "{fine:?}");
    }
    let e = OutputTrackingController::new(
        plant(),
        TrackingGains { c0: 6e8, ..g },
        TrackingDiscretization::Continuous,
    )
    .unwrap_err();
    assert!(e.to_string().contains("c0"), "{e}");
}

#[test]
fn servo_design_places_the_rule_poles() {
    let plant = plant();
    for angle in [0.4, 1.0, 1.5, 2.0, 2.6] {
        let d = controllers::servo::ServoDesign::at(&plant, angle, &servo_rule()).unwrap();
        for part in [&d.flexor, &d.extensor] {
            let mut aa = nalgebra::DMatrix::<f64>::zeros(9, 9);
            aa.view_mut((0, 0), (8, 8)).copy_from(&d.state_matrix);
            aa[(8, ANGLE)] = -1.0;
            let g = plant.input_jacobian(&d.operating_point.state);
            let sign = if std::ptr::eq(part, &d.flexor) {
                1.0
            } else {
                -1.0
            };
            let k = if sign > 0.0 { 0 } else { 1 };
            let b =
                nalgebra::DVector::from_fn(9, |i, _| if i < 8 { sign * g[(i, k)] } else { 0.0 });
            let closed = &aa - &b * part.gain.transpose();
            let eig = closed.complex_eigenvalues();
            let slowest = eig.iter().map(|p| p.re).fold(f64::NEG_INFINITY, f64::max);
            assert!(slowest < -4.9 && slowest > -5.1, "α = {angle}: {eig:?}");
            assert!(
                eig.iter().all(|p| p.im.abs() < 1e-2 * p.re.abs()),
                "α = {angle}: {eig:?}"
            );
        }
    }
}

/// Section 3.1, Fig. 2 and Table 1: both controllers track the piecewise constant reference;
/// output tracking settles faster and without overshoot.
#[test]
fn figure_2_piecewise_constant_reference() {
    let r = PiecewiseReference::figure_2();
    let duration = 4.0;
    let tracking = tracking_run(0.5, duration, &r);
    let servo = servo_run(0.5, duration, &r);
    let (te, tu) = tracking.norms();
    let (se, su) = servo.norms();
    for (name, run) in [("tracking", &tracking), ("servo", &servo)] {
        assert!(run.inputs_within_bounds(), "{name}");
        for t_end in [2.249, 3.999] {
            assert!(
                run.error_at(t_end).abs() < 0.01,
                "{name} at {t_end}: {}",
                run.error_at(t_end)
            );
        }
    }
    let settle = |run: &Run| {
        [
            run.settling_time(0.25, 2.25, 0.02),
            run.settling_time(2.25, 4.0, 0.02),
        ]
    };
    let overshoot = |run: &Run| {
        [
            run.overshoot(0.25, 2.25, 1.5, 1.0),
            run.overshoot(2.25, 4.0, 1.0, -1.0),
        ]
    };
    println!(
        "Table 1 (sqrt of the integral over 4 s): tracking error {te:.4} rad s^0.5, input {tu:.4}; \
         servo error {se:.4}, input {su:.4}"
    );
    println!(
        "settling (2 %): tracking {:?} s, servo {:?} s; overshoot: tracking {:?} rad, servo {:?} rad",
        settle(&tracking),
        settle(&servo),
        overshoot(&tracking),
        overshoot(&servo)
    );
    assert!(te < se, "error norms: tracking {te} servo {se}");
    for (t, s) in settle(&tracking).iter().zip(settle(&servo)) {
        assert!(*t < s, "settling: tracking {t} servo {s}");
    }
    for o in overshoot(&tracking) {
        assert!(o < 0.005, "tracking overshoot {o}");
    }
}

/// Section 3.2, Fig. 4: slopes 0, 1, 0, -1, 0 rad/s tracked with overshoot below 0.05 rad.
#[test]
fn figure_4_piecewise_linear_reference() {
    let r = PiecewiseReference::figure_4();
    let run = tracking_run(0.5, 2.5, &r);
    assert!(run.inputs_within_bounds());
    let up = run.overshoot(1.25, 1.5, 1.5, 1.0);
    let down = run.overshoot(2.25, 2.5, 0.75, -1.0);
    let (e, u) = run.norms();
    println!("Fig. 4: overshoot after the rise {up:.4} rad, after the fall {down:.4} rad; error {e:.4}, input {u:.4}");
    assert!(up < 0.05 && down < 0.05, "{up} {down}");
    // During the ramps (after the first 0.15 s of each) the lag stays small.
    for t in [0.6, 1.0, 1.9, 2.2] {
        assert!(run.error_at(t).abs() < 0.02, "t = {t}: {}", run.error_at(t));
    }
}

/// Section 3.2: a 4 rad/s slope is tracked (0.5 to 2.5 rad in 0.5 s, then held).
#[test]
fn four_radians_per_second_slope() {
    let r = PiecewiseReference::linear(0.5, &[0.0, 0.2, 0.7], &[0.0, 4.0, 0.0]).unwrap();
    let run = tracking_run(0.5, 1.5, &r);
    assert!(run.inputs_within_bounds());
    let overshoot = run.overshoot(0.7, 1.5, 2.5, 1.0);
    let lag: Vec<f64> = [0.3, 0.4, 0.5, 0.6, 0.69]
        .iter()
        .map(|t| run.error_at(*t))
        .collect();
    println!("4 rad/s: overshoot {overshoot:.4} rad, error during the ramp {lag:.4?} rad");
    // The error dynamics (17) converge during the ramp: the lag shrinks to a small value.
    assert!(lag[4].abs() < 0.03, "{lag:?}");
    assert!(lag.iter().all(|e| e.abs() < 0.2), "{lag:?}");
    // The overshoot at the corner grows with the slope (about 0.04 rad per rad/s here, as for
    // the 1 rad/s ramps of Fig. 4); the paper notes the same growth for steeper slopes.
    assert!(overshoot < 0.2, "{overshoot}");
    assert!(run.error_at(1.499).abs() < 0.005);
}

/// Closed-loop stability from a set of initial angles, towards a constant reference.
#[test]
fn closed_loop_stability_from_initial_angles() {
    let r = PiecewiseReference::constant(&[0.0], &[1.2]).unwrap();
    for initial in [0.2, 0.7, 1.6, 2.3, 2.9] {
        let tracking = tracking_run(initial, 2.0, &r);
        let servo = servo_run(initial, 4.0, &r);
        for (name, run, end) in [("tracking", &tracking, 1.999), ("servo", &servo, 3.999)] {
            assert!(run.inputs_within_bounds(), "{name} from {initial}");
            let e = run.error_at(end);
            assert!(
                e.abs() < 0.01,
                "{name} from {initial}: error {e} at {end} s"
            );
            assert!(run
                .angle
                .iter()
                .all(|a| *a > 0.0 && *a < std::f64::consts::PI));
        }
    }
}

#[test]
fn bad_measurements_are_refused() {
    let ctl = OutputTrackingController::new(
        plant(),
        TrackingGains::default(),
        TrackingDiscretization::Continuous,
    )
    .unwrap();
    let x = holding_point(&plant(), 1.0).unwrap().state;
    let bad = ReferenceDerivatives {
        value: f64::NAN,
        ..Default::default()
    };
    let e = ctl.command(&x, &bad).unwrap_err().to_string();
    assert!(e.contains("alpha_ref") && e.contains("NaN"), "{e}");
    let mut servo = PolePlacementServo::new(plant(), servo_rule()).unwrap();
    assert!(servo.step(&x, 1.0, 0.0).is_err());
    assert!(servo.step(&x, f64::INFINITY, 1e-3).is_err());
    assert!(PolePlacementServo::new(plant(), PoleRule::paper(1.0)).is_err());
}

/// The largest lag behind a 4 rad/s ramp from rest at 0.5 rad over its first radian, under
/// excitations `u(k)` held over 1 ms steps from the holding state.
fn ramp_lag(excitations: impl Fn(usize) -> [f64; 2]) -> f64 {
    let x0 = holding_point(&plant(), 0.5).unwrap().state;
    let mut sim = ElbowSimulation::new(ElbowParameters::default(), x0, 0.0, 1e-8, 1e-10).unwrap();
    let mut worst = 0.0f64;
    for k in 0..250 {
        let t = (k + 1) as f64 * STEP;
        sim.advance_to(t, excitations(k)).unwrap();
        worst = worst.max(0.5 + 4.0 * t - sim.state()[ANGLE]);
    }
    worst
}

/// What a 4 rad/s ramp over 1 rad allows: from rest, no admissible excitation keeps the angle
/// within 0.05 rad of the ramp. With the flexor fully excited and the extensor off from the
/// ramp's start (the largest flexing torque the muscles can build at every instant: their
/// forces rise monotonically with activation, activation as fast as the activation dynamics
/// allow) the angle still falls behind by the bound printed here while the arm accelerates to
/// 4 rad/s; random admissible excitation sequences lag at least as much.
#[test]
fn no_admissible_excitation_tracks_a_4_rad_per_s_ramp_within_0_05_rad() {
    let fastest = ramp_lag(|_| [1.0, 0.0]);
    let r = PiecewiseReference::linear(0.5, &[0.0, 0.2, 0.7], &[0.0, 4.0, 0.0]).unwrap();
    let tracking = tracking_run(0.5, 0.45, &r);
    let lag = (200..450)
        .map(|k| tracking.reference[k] - tracking.angle[k])
        .fold(0.0, f64::max);
    println!(
        "4 rad/s ramp from rest, its first radian: the fastest excitation lags by {fastest:.4} \
         rad, output tracking by {lag:.4} rad"
    );
    let mut lcg = Lcg(12345);
    let mut random = || lcg.next_f64();
    for _ in 0..40 {
        let levels: Vec<[f64; 2]> = (0..250).map(|_| [random(), 0.2 * random()]).collect();
        let lag = ramp_lag(|k| levels[k]);
        assert!(lag >= fastest - 1e-9, "{lag} < {fastest}");
    }
    assert!(fastest > 0.05, "{fastest}");
    // With a triple pole of the error dynamics (17) at -150 rad/s instead of the paper's gains
    // (whose slowest pole is near -5 rad/s), output tracking lags by the bound itself.
    let p = 150.0;
    let fast = TrackingGains {
        c0: p * p * p,
        c1: 3.0 * p * p,
        c2: 3.0 * p,
    };
    let ctl = OutputTrackingController::new(
        plant(),
        fast,
        TrackingDiscretization::SampleAndHold { interval: STEP },
    )
    .unwrap();
    let run = simulate(0.5, 0.9, &|t| r.evaluate(t), |x, rf| {
        ctl.command(x, rf).unwrap().excitations
    });
    assert!(run.inputs_within_bounds());
    let worst = (200..900)
        .map(|k| (run.reference[k] - run.angle[k]).abs())
        .fold(0.0, f64::max);
    println!("with a triple pole at -150 rad/s: largest error {worst:.4} rad");
    assert!(
        worst <= fastest + 0.002,
        "{worst} against the bound {fastest}"
    );
}
