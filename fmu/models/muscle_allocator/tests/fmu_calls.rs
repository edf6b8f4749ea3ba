//! MuscleAllocator driven as an importer drives the FMU (through `fmu::instance::Instance`, the
//! layer behind the C functions): random frames at the shipped forearm and at an allocator
//! exported for OpenSim's arm26 (skipped with a message when ../shared is absent) never fail a
//! doStep and give finite outputs; the frames of issue 15 (inputs within 3 % of their start
//! values, back at tau = 0 and alpha = 1 every eighth step) never fail; and after
//! fmi2GetFMUstate / fmi2SetFMUstate, and after serializing into a second instance, the next
//! steps repeat bit for bit (the warm starts are part of the state).

use std::path::{Path, PathBuf};

use fmu::description::guid;
use fmu::export::guid_check;
use fmu::ffi::fmi2ValueReference;
use fmu::instance::Instance;
use fmu::Model;
use muscle_allocator::{ExportSettings, MuscleAllocator, SETTINGS_FILE};

/// xorshift64.
struct Rng(u64);

impl Rng {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// An instance for `resources` (None: the shipped forearm), initialised from 0 s.
fn instance(resources: Option<&Path>) -> Instance<MuscleAllocator> {
    let (info, declaration, _) = MuscleAllocator::configure(resources).unwrap();
    let g = guid(&info, &declaration).unwrap();
    let mut i = Instance::new("t", resources.map(Path::to_path_buf), guid_check(&g)).unwrap();
    i.setup_experiment(None, 0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    i.exit_initialization_mode().unwrap();
    i
}

/// A resources folder for an allocator exported from OpenSim's arm26, or `None` (with a
/// message) when ../shared is absent.
fn arm26_resources() -> Option<PathBuf> {
    let model = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../../shared/models/opensim/arm26.osim");
    if !model.is_file() {
        println!(
            "SKIPPED: {} is absent (the OpenSim models live in ../shared)",
            model.display()
        );
        return None;
    }
    let dir = std::env::temp_dir().join(format!(
        "muscle_allocator_test_{}_{}",
        std::process::id(),
        std::thread::current()
            .name()
            .unwrap_or("t")
            .replace("::", "_")
    ));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(&model, dir.join("arm26.osim")).unwrap();
    let settings = ExportSettings {
        model_identifier: "arm26_Allocator".into(),
        model_file: "arm26.osim".into(),
        locked: vec![],
        path_surrogate: false,
        coarse_grids: None,
    };
    std::fs::write(dir.join(SETTINGS_FILE), settings.to_toml()).unwrap();
    Some(dir)
}

/// Value references and declared ranges of the inputs, by kind.
struct Inputs {
    /// (vr, min, max) of each q_.
    angles: Vec<(fmi2ValueReference, f64, f64)>,
    torques: Vec<fmi2ValueReference>,
    ratios: Vec<fmi2ValueReference>,
    /// r_<coordinate>_<muscle> for each coordinate (rows) and muscle (columns).
    moment_arms: Vec<Vec<fmi2ValueReference>>,
    /// Muscle force bounds f_min..f_max (N).
    force_bounds: Vec<(f64, f64)>,
}

fn inputs(i: &Instance<MuscleAllocator>, force_bounds: Vec<(f64, f64)>) -> Inputs {
    let d = i.declaration();
    let by_prefix = |prefix: &str| -> Vec<&fmu::variable::Variable> {
        d.variables
            .iter()
            .filter(|v| v.name.starts_with(prefix))
            .collect()
    };
    let angles: Vec<_> = by_prefix("q_")
        .iter()
        .map(|v| {
            (
                v.value_reference,
                v.min.unwrap_or(-3.0),
                v.max.unwrap_or(3.0),
            )
        })
        .collect();
    let coordinates: Vec<String> = by_prefix("q_")
        .iter()
        .map(|v| v.name[2..].to_string())
        .collect();
    let muscles: Vec<String> = by_prefix("alpha_")
        .iter()
        .map(|v| v.name[6..].to_string())
        .collect();
    let moment_arms = coordinates
        .iter()
        .map(|c| {
            muscles
                .iter()
                .map(|m| d.by_name(&format!("r_{c}_{m}")).unwrap().value_reference)
                .collect()
        })
        .collect();
    Inputs {
        angles,
        torques: by_prefix("tau_")
            .iter()
            .map(|v| v.value_reference)
            .collect(),
        ratios: by_prefix("alpha_")
            .iter()
            .map(|v| v.value_reference)
            .collect(),
        moment_arms,
        force_bounds,
    }
}

/// The shipped forearm's muscle force bounds (f_min_ratio = 0: 0..sigma PCSA).
fn forearm_bounds() -> Vec<(f64, f64)> {
    let arm = plant::arm::ArmModel::default_forearm();
    arm.max_muscle_forces().iter().map(|&f| (0.0, f)).collect()
}

/// arm26's bounds at the default f_min_ratio 0.01: 0.01 F0..F0.
fn arm26_bounds(resources: &Path) -> Vec<(f64, f64)> {
    let model = plant::opensim::OsimModel::from_file(resources.join("arm26.osim")).unwrap();
    model
        .muscles()
        .iter()
        .map(|m| (0.01 * m.max_isometric_force, m.max_isometric_force))
        .collect()
}

/// Every Real and Boolean value of the instance, as bits.
fn snapshot_bits(i: &Instance<MuscleAllocator>) -> (Vec<u64>, Vec<bool>) {
    let v = i.values();
    (
        v.reals.iter().map(|x| x.to_bits()).collect(),
        v.booleans.clone(),
    )
}

/// Sets one random frame as the issue's user made it: a posture, then tau = R f with R read
/// from the r_ outputs at that posture, f within the force bounds, alpha within `alpha_range`.
/// Returns q and tau.
fn set_random_frame(
    i: &mut Instance<MuscleAllocator>,
    io: &Inputs,
    rng: &mut Rng,
    (alpha_min, alpha_max): (f64, f64),
) -> (Vec<f64>, Vec<f64>) {
    let q: Vec<f64> = io
        .angles
        .iter()
        .map(|&(_, lo, hi)| rng.uniform(lo, hi))
        .collect();
    let vrs: Vec<_> = io.angles.iter().map(|a| a.0).collect();
    i.set_real(&vrs, &q).unwrap();
    let f: Vec<f64> = io
        .force_bounds
        .iter()
        .map(|&(lo, hi)| rng.uniform(lo, hi))
        .collect();
    let mut tau = vec![0.0; io.torques.len()];
    for (k, row) in io.moment_arms.iter().enumerate() {
        let mut r = vec![0.0; row.len()];
        i.get_real(row, &mut r).unwrap();
        tau[k] = r.iter().zip(&f).map(|(a, f)| a * f).sum();
    }
    i.set_real(&io.torques, &tau).unwrap();
    let alpha: Vec<f64> = io
        .ratios
        .iter()
        .map(|_| rng.uniform(alpha_min, alpha_max))
        .collect();
    i.set_real(&io.ratios, &alpha).unwrap();
    (q, tau)
}

/// One random frame (alpha in [0, 2]) and a doStep.
fn random_frame(i: &mut Instance<MuscleAllocator>, io: &Inputs, rng: &mut Rng, t: f64, h: f64) {
    let (q, tau) = set_random_frame(i, io, rng, (0.0, 2.0));
    if let Err(e) = i.do_step(t, h) {
        panic!(
            "doStep at t = {t} failed: {} (q = {q:?}, tau = {tau:?})",
            e.message
        );
    }
    let v = i.values();
    assert!(
        v.reals.iter().all(|x| x.is_finite()),
        "an output is not finite at t = {t}"
    );
}

fn random_frames(resources: Option<&Path>, bounds: Vec<(f64, f64)>, frames: usize, seed: u64) {
    let mut i = instance(resources);
    let io = inputs(&i, bounds);
    let mut rng = Rng(seed);
    let h = 1e-3;
    let mut feasible = 0;
    for k in 0..frames {
        random_frame(&mut i, &io, &mut rng, k as f64 * h, h);
        feasible += usize::from(i.values().booleans.iter().all(|&b| b));
    }
    println!(
        "{frames} doSteps, 0 errors, outputs finite; {feasible} frames feasible in every step"
    );
}

#[test]
fn forearm_random_frames_never_fail() {
    random_frames(None, forearm_bounds(), 3000, 0xf0a1);
}

#[test]
fn arm26_random_frames_never_fail() {
    if let Some(dir) = arm26_resources() {
        random_frames(Some(&dir), arm26_bounds(&dir), 3000, 0xa26);
        std::fs::remove_dir_all(dir).ok();
    }
}

#[test]
fn the_frames_of_issue_15_never_fail() {
    // As reported: elbow 0.1-2 rad, the other coordinates within +-0.6 rad (as far as their
    // declared ranges go: wrist deviation's is -0.52..0.35 rad, and postures outside a range are
    // now refused by fmi2SetReal), f between 1 and 40 N per muscle, alpha between 0.3 and 1.5
    // (167 of 1500 doSteps used to fail).
    let mut i = instance(None);
    let mut io = inputs(&i, vec![(1.0, 40.0); 18]);
    for (k, angle) in io.angles.iter_mut().enumerate() {
        let (lo, hi) = if k == 0 { (0.1, 2.0) } else { (-0.6, 0.6) };
        (angle.1, angle.2) = (angle.1.max(lo), angle.2.min(hi));
    }
    let mut rng = Rng(1500);
    let h = 1e-3;
    for k in 0..1500 {
        set_random_frame(&mut i, &io, &mut rng, (0.3, 1.5));
        if let Err(e) = i.do_step(k as f64 * h, h) {
            panic!("doStep {k} failed: {}", e.message);
        }
        assert!(i.values().reals.iter().all(|x| x.is_finite()));
    }
}

#[test]
fn small_changes_and_returns_to_rest_never_fail() {
    // Issue 15: inputs within 3 % of their start values (here: within 0.03 of them), changing
    // every step, back at tau = 0 and alpha = 1 every eighth step (Step 2 then has b = 0).
    let mut i = instance(None);
    let io = inputs(&i, forearm_bounds());
    let mut rng = Rng(3);
    let h = 1e-3;
    for k in 0..2000 {
        let rest = k % 8 == 7;
        let q: Vec<f64> = io
            .angles
            .iter()
            .map(|&(_, lo, hi)| (if rest { 0.0 } else { rng.uniform(-0.03, 0.03) }).clamp(lo, hi))
            .collect();
        let vrs: Vec<_> = io.angles.iter().map(|a| a.0).collect();
        i.set_real(&vrs, &q).unwrap();
        let tau: Vec<f64> = io
            .torques
            .iter()
            .map(|_| if rest { 0.0 } else { rng.uniform(-0.03, 0.03) })
            .collect();
        i.set_real(&io.torques, &tau).unwrap();
        let alpha: Vec<f64> = io
            .ratios
            .iter()
            .map(|_| if rest { 1.0 } else { rng.uniform(0.97, 1.03) })
            .collect();
        i.set_real(&io.ratios, &alpha).unwrap();
        if let Err(e) = i.do_step(k as f64 * h, h) {
            panic!("doStep {k} failed: {}", e.message);
        }
        if rest {
            // tau = 0, alpha = 1: every force and driving force exactly 0, feasible.
            let v = i.values();
            let feasible = i.declaration().by_name("feasible").unwrap().slot;
            assert!(v.booleans[feasible], "step {k}");
            for var in &i.declaration().variables {
                if ["f0_", "fd_", "f_", "p_"]
                    .iter()
                    .any(|p| var.name.starts_with(p))
                {
                    assert_eq!(v.reals[var.slot], 0.0, "{} at step {k}", var.name);
                }
            }
        }
    }
}

/// Steps with random frames, saves the state (and its bytes), records `n` further steps,
/// restores and reruns them, and deserializes into a second instance and reruns them there:
/// every value must be bit-identical.
fn rollback_is_exact(resources: Option<&Path>, bounds: Vec<(f64, f64)>, seed: u64) {
    let mut i = instance(resources);
    let io = inputs(&i, bounds);
    let h = 1e-3;
    let mut rng = Rng(seed);
    for k in 0..20 {
        random_frame(&mut i, &io, &mut rng, k as f64 * h, h);
    }
    let state = i.get_state(std::ptr::null_mut()).unwrap();
    let bytes = i.serialize_state(state).unwrap();
    let n = 30;
    let run = |i: &mut Instance<MuscleAllocator>| -> Vec<(Vec<u64>, Vec<bool>)> {
        let mut rng = Rng(seed ^ 0xdead_beef);
        (0..n)
            .map(|k| {
                random_frame(i, &io, &mut rng, (20 + k) as f64 * h, h);
                snapshot_bits(i)
            })
            .collect()
    };
    let first = run(&mut i);
    i.set_state(state).unwrap();
    let again = run(&mut i);
    i.free_state(state).unwrap();
    let mut other = instance(resources);
    let restored = other
        .deserialize_state(&bytes, std::ptr::null_mut())
        .unwrap();
    other.set_state(restored).unwrap();
    let elsewhere = run(&mut other);
    let mut max_difference: f64 = 0.0;
    for (k, ((a, b), c)) in first.iter().zip(&again).zip(&elsewhere).enumerate() {
        for (x, y) in a.0.iter().zip(&b.0).chain(a.0.iter().zip(&c.0)) {
            max_difference = max_difference.max((f64::from_bits(*x) - f64::from_bits(*y)).abs());
        }
        assert!(a == b, "step {k} after fmi2SetFMUstate differs");
        assert!(
            a == c,
            "step {k} after deserializing into a second instance differs"
        );
    }
    println!(
        "{n} steps after a restore and after a deserialize: max difference {max_difference:e}"
    );
}

#[test]
fn forearm_rollback_is_bit_exact() {
    rollback_is_exact(None, forearm_bounds(), 11);
}

#[test]
fn arm26_rollback_is_bit_exact() {
    if let Some(dir) = arm26_resources() {
        rollback_is_exact(Some(&dir), arm26_bounds(&dir), 12);
        std::fs::remove_dir_all(dir).ok();
    }
}
