//! Randomized frames of the allocator, solved as the MuscleAllocator FMU solves them: the
//! shipped forearm (`plant/models/forearm.toml`, Steps 1-3 with its 8 actuators) and the
//! OpenSim models arm26 and the MoBL forearm read with the project's OpenSim reader (Step 1,
//! static optimization, bounds 0.01 F0..F0; skipped with a message when ../shared is absent).
//!
//! Each frame: a posture drawn uniformly over the coordinates' ranges, a reachable torque
//! τ = A f with f within the bounds (uniform; some muscles exactly at a bound; τ = 0; or a
//! vertex of the reachable set, where the bounds fix the only admissible forces), force ratios
//! α in [0, 2] (some exactly 0 or 1, some frames all 1). Requirements: no error, every output
//! finite, Step 1 feasible (τ is reachable) and exact on the degenerate frames, and the KKT
//! conditions of every program, computed here from the returned point and multipliers:
//!
//! - a solved program: |G x − b| ≤ TOL τ_s, lb ≤ x ≤ ub, |2 w x − Gᵀμ − λ + ν| ≤ TOL q_s,
//!   λ, ν ≥ 0, λ (x − lb), ν (ub − x) ≤ TOL q_s (ub − lb), with τ_s the largest torque the
//!   variables can produce and q_s the largest term of the stationarity equation;
//! - an unreachable request (Steps 2 and 3 when the actuators or muscles cannot deliver): x
//!   within the bounds is a least-squares point of ‖G x − b‖² + δ Σ w x², checked from x
//!   alone: the gradient 2 δ w x − 2 Gᵀ(b − G x) vanishes on the free variables (≤ TOL of its
//!   scale), is ≥ 0 at lower and ≤ 0 at upper bounds.

use std::path::PathBuf;

use controllers::allocation::{
    Actuators, AllocationError, AllocationStep, Allocator, AllocatorSettings, BoxQp, BoxQpData,
    BoxQpSolution, Frame, Muscles, SolveMethod,
};
use nalgebra::{DMatrix, DVector};
use plant::arm::ArmModel;
use plant::opensim::OsimModel;

/// The tolerance of every relative KKT residual of a solved program.
const TOL: f64 = 1e-8;
/// The tolerance of the least-squares optimality residual of an unreachable request's answer
/// (a problem conditioned like 1/δ, δ = 1e-6 relative).
const TOL_LEAST_SQUARES: f64 = 1e-6;

/// xorshift64.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// What one model's frames produced.
#[derive(Debug, Default)]
struct Stats {
    frames: usize,
    programs: usize,
    infeasible: usize,
    max_kkt: f64,
    max_least_squares: f64,
    by_method: [usize; 5],
    max_degenerate_error: f64,
}

impl Stats {
    fn count(&mut self, method: SolveMethod) {
        let k = match method {
            SolveMethod::BoxMinimum => 4,
            SolveMethod::DualNewton => 0,
            SolveMethod::ActiveSet => 1,
            SolveMethod::Clarabel => 2,
            SolveMethod::ProjectedGradient => 3,
        };
        self.by_method[k] += 1;
    }

    fn print(&self, name: &str) {
        println!(
            "{name}: {} frames, {} programs, 0 errors, {} unreachable (nearest admissible answer); \
             max relative KKT residual {:.2e} (tolerance {TOL:e}), max least-squares optimality \
             residual {:.2e} (tolerance {TOL_LEAST_SQUARES:e}); methods: box minimum {}, dual Newton {}, active set {}, clarabel {}, \
             projected gradient {}; degenerate frames solved within {:.2e} N",
            self.frames,
            self.programs,
            self.infeasible,
            self.max_kkt,
            self.max_least_squares,
            self.by_method[4],
            self.by_method[0],
            self.by_method[1],
            self.by_method[2],
            self.by_method[3],
            self.max_degenerate_error,
        );
    }
}

fn magnitude(data: &BoxQpData, i: usize) -> f64 {
    data.lower[i].abs().max(data.upper[i].abs())
}

fn torque_scale(data: &BoxQpData, g: &DMatrix<f64>, b: &DVector<f64>) -> f64 {
    (0..g.nrows())
        .map(|k| {
            (0..g.ncols())
                .map(|i| (g[(k, i)] * magnitude(data, i)).abs())
                .sum::<f64>()
        })
        .fold(b.amax(), f64::max)
        .max(f64::MIN_POSITIVE)
}

fn assert_finite(what: &str, v: &DVector<f64>) {
    assert!(v.iter().all(|x| x.is_finite()), "{what} not finite: {v}");
}

/// The largest relative KKT residual of a solved program (module documentation).
fn kkt(data: &BoxQpData, g: &DMatrix<f64>, b: &DVector<f64>, s: &BoxQpSolution) -> f64 {
    for (what, v) in [
        ("x", &s.x),
        ("mu", &s.equality_multipliers),
        ("lambda", &s.lower_bound_multipliers),
        ("nu", &s.upper_bound_multipliers),
    ] {
        assert_finite(what, v);
    }
    let gt_mu = g.tr_mul(&s.equality_multipliers);
    let (lam, nu) = (&s.lower_bound_multipliers, &s.upper_bound_multipliers);
    let mut q_scale: f64 = f64::MIN_POSITIVE;
    for i in 0..s.x.len() {
        q_scale = q_scale
            .max(2.0 * data.weights[i] * magnitude(data, i))
            .max(gt_mu[i].abs())
            .max(lam[i].abs())
            .max(nu[i].abs());
    }
    let mut worst = (g * &s.x - b).amax() / torque_scale(data, g, b);
    for i in 0..s.x.len() {
        let width = data.upper[i] - data.lower[i];
        assert!(
            s.x[i] >= data.lower[i] && s.x[i] <= data.upper[i],
            "x[{i}] = {} outside [{}, {}]",
            s.x[i],
            data.lower[i],
            data.upper[i]
        );
        let stationarity = 2.0 * data.weights[i] * s.x[i] - gt_mu[i] - lam[i] + nu[i];
        worst = worst
            .max(stationarity.abs() / q_scale)
            .max(-lam[i] / q_scale)
            .max(-nu[i] / q_scale)
            .max((lam[i] * (s.x[i] - data.lower[i])).abs() / (q_scale * width))
            .max((nu[i] * (data.upper[i] - s.x[i])).abs() / (q_scale * width));
    }
    worst
}

/// The least-squares optimality residual of the answer x to an unreachable request, from x
/// alone (module documentation), relative to the largest term of the gradient.
fn least_squares_optimality(
    data: &BoxQpData,
    g: &DMatrix<f64>,
    b: &DVector<f64>,
    x: &DVector<f64>,
    delta: f64,
) -> f64 {
    assert_finite("least-violating x", x);
    // The gradient 2 δ w x + 2 GᵀG x − 2 Gᵀb, relative to the largest of its three terms.
    let gt_r = g.tr_mul(&(b - g * x)) * 2.0;
    let gt_gx = g.tr_mul(&(g * x)) * 2.0;
    let gt_b = g.tr_mul(b) * 2.0;
    // Floor: the gradient a residual at the feasibility tolerance (1e-9 τ_s) would make.
    let column_norm = g.column_iter().map(|c| c.norm()).fold(0.0, f64::max);
    let mut scale: f64 = 2.0 * column_norm * 1e-9 * torque_scale(data, g, b);
    for i in 0..x.len() {
        scale = scale
            .max(gt_gx[i].abs())
            .max(gt_b[i].abs())
            .max(2.0 * delta * data.weights[i] * x[i].abs());
    }
    let mut worst: f64 = 0.0;
    for i in 0..x.len() {
        assert!(x[i] >= data.lower[i] && x[i] <= data.upper[i]);
        let gradient = 2.0 * delta * data.weights[i] * x[i] - gt_r[i];
        let violation = if x[i] == data.lower[i] {
            (-gradient).max(0.0)
        } else if x[i] == data.upper[i] {
            gradient.max(0.0)
        } else {
            gradient.abs()
        };
        worst = worst.max(violation / scale);
    }
    worst
}

/// Checks one program's outcome and returns the point the next step goes on from (the
/// solution, or the nearest admissible answer as the FMU does).
fn settle(
    stats: &mut Stats,
    data: &BoxQpData,
    g: &DMatrix<f64>,
    b: &DVector<f64>,
    result: Result<BoxQpSolution, AllocationError>,
    context: &dyn Fn() -> String,
) -> (DVector<f64>, bool) {
    stats.programs += 1;
    match result {
        Ok(s) => {
            let r = kkt(data, g, b, &s);
            assert!(
                r <= TOL,
                "KKT residual {r:e} > {TOL:e} ({:?}): {}",
                s.method,
                context()
            );
            stats.max_kkt = stats.max_kkt.max(r);
            stats.count(s.method);
            (s.x, true)
        }
        Err(AllocationError::Infeasible {
            residual,
            least_violating,
            regularisation,
            ..
        }) => {
            assert!(residual.is_finite() && residual > 0.0, "{}", context());
            assert!(
                ((g * &least_violating.x - b).norm() - residual).abs() <= 1e-12 * residual.max(1.0)
            );
            let r = least_squares_optimality(data, g, b, &least_violating.x, regularisation);
            assert!(
                r <= TOL_LEAST_SQUARES,
                "least-squares optimality {r:e} > {TOL_LEAST_SQUARES:e} ({:?}): {}",
                least_violating.method,
                context()
            );
            stats.max_least_squares = stats.max_least_squares.max(r);
            stats.infeasible += 1;
            stats.count(least_violating.method);
            (least_violating.x.clone(), false)
        }
        Err(e) => panic!("error {e}: {}", context()),
    }
}

/// The kinds of frames, by frame number.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    /// f uniform in the box.
    Interior,
    /// f uniform, a third of the muscles exactly at a bound.
    SomeAtBounds,
    /// τ = 0 (reachable when every lower bound is 0).
    Zero,
    /// τ a vertex of the reachable set: f_j = ub_j where (Aᵀd)_j > 0, else lb_j, for a random
    /// direction d; the only admissible forces are f.
    Vertex,
}

fn kind(frame: usize) -> Kind {
    match frame % 10 {
        0 => Kind::Zero,
        1 | 2 => Kind::Vertex,
        3..=5 => Kind::SomeAtBounds,
        _ => Kind::Interior,
    }
}

/// Forces f for a reachable torque of this kind (`None` for τ = 0).
fn forces(rng: &mut Rng, data: &BoxQpData, a: &DMatrix<f64>, kind: Kind) -> DVector<f64> {
    let m = data.len();
    match kind {
        Kind::Zero => DVector::zeros(m),
        Kind::Interior => DVector::from_fn(m, |j, _| rng.uniform(data.lower[j], data.upper[j])),
        Kind::SomeAtBounds => DVector::from_fn(m, |j, _| match (rng.next() * 6.0) as u32 {
            0 => data.lower[j],
            1 => data.upper[j],
            _ => rng.uniform(data.lower[j], data.upper[j]),
        }),
        Kind::Vertex => {
            let d = DVector::from_fn(a.nrows(), |_, _| rng.uniform(-1.0, 1.0));
            let s = a.tr_mul(&d);
            DVector::from_fn(m, |j, _| {
                if s[j] > 0.0 {
                    data.upper[j]
                } else {
                    data.lower[j]
                }
            })
        }
    }
}

fn ratios(rng: &mut Rng, m: usize, frame: usize) -> DVector<f64> {
    if frame % 7 == 3 {
        return DVector::from_element(m, 1.0);
    }
    DVector::from_fn(m, |_, _| match (rng.next() * 10.0) as u32 {
        0 => 0.0,
        1 => 1.0,
        _ => rng.uniform(0.0, 2.0),
    })
}

/// For a zero or vertex torque, the largest |x − f| (N) over the muscles with a moment arm of
/// at least 1 mm about some coordinate (the solution is f; a muscle with a vanishing moment
/// arm is not pinned by the torque, and the KKT tolerance lets it move).
fn degenerate_error(
    kind: Kind,
    a: &DMatrix<f64>,
    x: &DVector<f64>,
    f: &DVector<f64>,
    lower: &DVector<f64>,
) -> f64 {
    let pinned = |j: usize| a.column(j).amax() >= 1e-3;
    match kind {
        // τ = 0: with lb = 0 the optimum is f = 0; with lb > 0 the forces are not fixed.
        Kind::Zero if lower.amax() == 0.0 => x.amax(),
        Kind::Vertex => (0..x.len())
            .filter(|&j| pinned(j))
            .map(|j| (x[j] - f[j]).abs())
            .fold(0.0, f64::max),
        _ => 0.0,
    }
}

#[test]
fn forearm_three_steps_on_random_frames() {
    const FRAMES: usize = 10_000;
    let arm = ArmModel::default_forearm();
    let names = |v: Vec<&str>| v.into_iter().map(String::from).collect::<Vec<_>>();
    let max = arm.max_muscle_forces();
    let muscles = Muscles::with_bounds(
        names(arm.muscle_names()),
        arm.pcsa(),
        DVector::zeros(max.len()),
        max,
    )
    .unwrap();
    let actuators = Actuators::new(
        names(arm.actuator_names()),
        arm.actuator_cross_sections(),
        arm.max_actuator_forces(),
    )
    .unwrap();
    let l = arm.n_coordinates();
    let mut alloc = Allocator::new(muscles, actuators, l, AllocatorSettings::default()).unwrap();
    let muscle_data = alloc.muscle_program().clone();
    let actuator_data = alloc.actuator_program().clone();
    let ranges = arm.coordinate_ranges();
    let mut rng = Rng(0x5eed_0f0e_a4a1);
    let mut stats = Stats::default();
    for frame in 0..FRAMES {
        let q: Vec<f64> = ranges.iter().map(|r| rng.uniform(r[0], r[1])).collect();
        let a = arm.moment_arms(&q);
        let e = arm.actuator_moment_arms(&q);
        let kind = kind(frame);
        let f = forces(&mut rng, &muscle_data, &a, kind);
        let tau = &a * &f;
        let alpha = ratios(&mut rng, f.len(), frame);
        let context = || format!("frame {frame} ({kind:?}), q = {q:?}, tau = {tau}");
        let frame_data = Frame {
            muscle_moment_arms: &a,
            actuator_moment_arms: &e,
            torque: &tau,
        };
        let step1 = alloc.nominal_forces(&a, &tau);
        let (f0, feasible) = settle(&mut stats, &muscle_data, &a, &tau, step1, &context);
        assert!(
            feasible,
            "Step 1 of a reachable torque infeasible: {}",
            context()
        );
        let error = degenerate_error(kind, &a, &f0, &f, &muscle_data.lower);
        assert!(
            error <= 1e-6,
            "degenerate frame off by {error} N: {}",
            context()
        );
        stats.max_degenerate_error = stats.max_degenerate_error.max(error);
        let fd = alloc.desired_forces(&f0, &alpha).unwrap();
        let mut b2 = tau.clone();
        b2.gemv(-1.0, &a, &fd, 1.0);
        let step2 = alloc.actuator_forces(&frame_data, &fd);
        let (p, _) = settle(&mut stats, &actuator_data, &e, &b2, step2, &context);
        let mut b3 = tau.clone();
        b3.gemv(-1.0, &e, &p, 1.0);
        let step3 = alloc.controlled_forces(&frame_data, &p);
        let (f3, _) = settle(&mut stats, &muscle_data, &a, &b3, step3, &context);
        if alpha.iter().all(|&x| x == 1.0) {
            // α = 1: nothing to assist, p = 0 and Step 3 returns Step 1's forces.
            assert!(
                p.amax() <= 1e-9 * 60.0,
                "alpha = 1 but p = {p}: {}",
                context()
            );
            assert!((&f3 - &f0).amax() <= 1e-6, "{}", context());
        }
        stats.frames += 1;
    }
    stats.print("forearm (18 muscles, 8 actuators, Steps 1-3)");
}

fn shared_models() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/models/opensim");
    if dir.is_dir() {
        Some(dir)
    } else {
        println!(
            "SKIPPED: {} is absent (the OpenSim models live in ../shared)",
            dir.display()
        );
        None
    }
}

/// Step 1 (static optimization, as the FMU runs it for an OpenSim model) on `frames` frames,
/// `per_posture` of them at each posture.
fn opensim_static_optimization(path: PathBuf, frames: usize, per_posture: usize, seed: u64) {
    let model = OsimModel::from_file(&path).unwrap();
    let independent = model.independent_coordinates();
    let free: Vec<usize> = (0..independent.len())
        .filter(|&i| !independent[i].locked)
        .collect();
    let ranges: Vec<(f64, f64)> = free.iter().map(|&i| independent[i].range).collect();
    let f0 = DVector::from_iterator(
        model.muscles().len(),
        model.muscles().iter().map(|m| m.max_isometric_force),
    );
    let names = model.muscles().iter().map(|m| m.name.clone()).collect();
    let muscles = Muscles::from_max_isometric_force(names, f0, 0.01).unwrap();
    let data = BoxQpData {
        weights: muscles.cost_weights(),
        lower: muscles.min_force().clone(),
        upper: muscles.max_force().clone(),
    };
    let settings = AllocatorSettings::default();
    let mut qp = BoxQp::new(
        AllocationStep::NominalForces,
        data.clone(),
        free.len(),
        settings.solver,
        settings.dual_newton,
    );
    let mut rng = Rng(seed);
    let mut stats = Stats::default();
    let mut posture = model.default_posture();
    let mut a = DMatrix::zeros(0, 0);
    for frame in 0..frames {
        if frame % per_posture == 0 {
            for (&i, r) in free.iter().zip(&ranges) {
                posture[i] = rng.uniform(r.0, r.1);
            }
            let all = model.moment_arms(&posture).unwrap();
            a = DMatrix::from_fn(free.len(), all.ncols(), |r, c| all[(free[r], c)]);
            assert!(
                a.iter().all(|x| x.is_finite()),
                "moment arms at {posture:?}"
            );
        }
        let kind = kind(frame);
        let f = forces(&mut rng, &data, &a, kind);
        let tau = &a * &f;
        let context = || format!("frame {frame} ({kind:?}), posture {posture:?}, tau = {tau}");
        let result = qp.solve(&a, &tau);
        let (x, feasible) = settle(&mut stats, &data, &a, &tau, result, &context);
        let reachable = kind != Kind::Zero || data.lower.amax() == 0.0;
        assert!(
            feasible || !reachable,
            "a reachable torque infeasible: {}",
            context()
        );
        let error = degenerate_error(kind, &a, &x, &f, &data.lower);
        assert!(
            error <= 1e-6,
            "degenerate frame off by {error} N: {}",
            context()
        );
        stats.max_degenerate_error = stats.max_degenerate_error.max(error);
        // f_d = α f0 is finite (the FMU's fd_ outputs).
        assert_finite("fd", &x.component_mul(&ratios(&mut rng, x.len(), frame)));
        stats.frames += 1;
    }
    stats.print(&format!(
        "{} ({} muscles, {} coordinates, Step 1, {} frames per posture)",
        path.file_name().unwrap().to_string_lossy(),
        data.len(),
        free.len(),
        per_posture
    ));
}

#[test]
fn arm26_static_optimization_on_random_frames() {
    if let Some(dir) = shared_models() {
        opensim_static_optimization(dir.join("arm26.osim"), 10_000, 2, 0xa26);
    }
}

#[test]
fn mobl_forearm_static_optimization_on_random_frames() {
    if let Some(dir) = shared_models() {
        opensim_static_optimization(
            dir.join("reference/MOBL_ARMS_41_forearm.osim"),
            3_000,
            10,
            0x30b1,
        );
    }
}
