//! What the FMUs of an exported arm model share (feature `arm`): the [`ArmPlant`] of the model
//! in `resources/` with its path surrogate, and the units of its coordinates.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::SystemTime;

use plant::models::arm_plant::ArmPlant;
use plant::models::musculoskeletal::Musculoskeletal;
use plant::models::path_surrogate::{
    PathSurrogate, SplitMix, SurrogateSettings, DEFAULT_LINE_SPACING, DEFAULT_RANDOM_PROBES,
};

use crate::{CoarseGrids, ExportKind, ExportSettings, PATH_SURROGATE_FILE};

/// The plant of the model in `resources/` (as `cosim export` writes it for `kind`), or of the
/// shipped forearm under `default_identifier`, with its modelIdentifier. An exported path
/// surrogate is read on a second thread while the model file is parsed.
///
/// Plants are kept per process ([`KEPT_PLANTS`], the latest): loading the same files again
/// (an importer that instantiates the FMU again from the same extraction, as a master running
/// a system repeatedly or a sweep does) returns the kept plant, which is immutable, without
/// parsing the model or reading the surrogate. The files are told apart by path, size and
/// modification time.
pub fn load_plant(
    resources: Option<&Path>,
    kind: ExportKind,
    default_identifier: &str,
) -> Result<(String, ArmPlant), String> {
    let found = ExportSettings::find(resources, kind)?;
    let key = LoadKey::of(default_identifier, found.as_ref());
    if let Some(kept) = kept_plant(&key) {
        return Ok(kept);
    }
    let loaded = match found {
        None => ArmPlant::new(Musculoskeletal::forearm())
            .map(|plant| (default_identifier.to_string(), plant))
            .map_err(|e| e.to_string())?,
        Some((settings, settings_path)) => read_plant(settings, &settings_path)?,
    };
    keep_plant(key, &loaded);
    Ok(loaded)
}

/// How many loaded plants a process keeps.
pub const KEPT_PLANTS: usize = 8;

/// What a loaded plant came from: the default identifier, and each file's path, size and
/// modification time (none for the shipped forearm).
#[derive(Debug, Clone, PartialEq)]
struct LoadKey {
    identifier: String,
    files: Vec<FileStamp>,
}

/// A file's path, and its size and modification time where it exists.
type FileStamp = (PathBuf, Option<(u64, Option<SystemTime>)>);

impl LoadKey {
    fn of(identifier: &str, found: Option<&(ExportSettings, PathBuf)>) -> Self {
        let files = found.map_or(Vec::new(), |(settings, path)| {
            let mut files = vec![path.clone(), path.with_file_name(&settings.model_file)];
            if settings.path_surrogate {
                files.push(path.with_file_name(PATH_SURROGATE_FILE));
            }
            files
                .into_iter()
                .map(|f| {
                    let stamp = std::fs::metadata(&f)
                        .ok()
                        .map(|m| (m.len(), m.modified().ok()));
                    (f, stamp)
                })
                .collect()
        });
        Self {
            identifier: identifier.into(),
            files,
        }
    }
}

type KeptPlants = Vec<(LoadKey, (String, ArmPlant))>;

fn kept_plants() -> std::sync::MutexGuard<'static, KeptPlants> {
    static KEPT: Mutex<KeptPlants> = Mutex::new(Vec::new());
    KEPT.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn kept_plant(key: &LoadKey) -> Option<(String, ArmPlant)> {
    kept_plants()
        .iter()
        .find(|(k, _)| k == key)
        .map(|(_, loaded)| loaded.clone())
}

fn keep_plant(key: LoadKey, loaded: &(String, ArmPlant)) {
    let mut kept = kept_plants();
    kept.retain(|(k, _)| *k != key);
    if kept.len() >= KEPT_PLANTS {
        kept.remove(0);
    }
    kept.push((key, loaded.clone()));
}

/// The plant `settings` (read from `settings_path`) describe, with its modelIdentifier.
fn read_plant(
    settings: ExportSettings,
    settings_path: &Path,
) -> Result<(String, ArmPlant), String> {
    let named = |e: String| format!("{}: {e}", settings_path.display());
    let model_path = settings_path.with_file_name(&settings.model_file);
    let surrogate_path = settings
        .path_surrogate
        .then(|| settings_path.with_file_name(PATH_SURROGATE_FILE));
    std::thread::scope(|scope| {
        let reading = surrogate_path.as_deref().filter(|p| p.exists()).map(|p| {
            std::thread::Builder::new()
                .spawn_scoped(scope, move || read_surrogate(p))
                .map_err(|_| p)
        });
        let body = Musculoskeletal::load(&model_path, &settings.locked).map_err(named)?;
        let surrogate = match (&surrogate_path, reading) {
            (_, Some(Ok(thread))) => Some(
                thread
                    .join()
                    .map_err(|_| named("reading the path surrogate panicked".into()))??,
            ),
            (_, Some(Err(path))) => Some(read_surrogate(path)?),
            (Some(path), None) => Some(fit_surrogate_with(
                path,
                &body,
                &surrogate_settings(&SURROGATE, &settings),
            )?),
            (None, None) => None,
        };
        let mut plant = ArmPlant::new(body).map_err(|e| named(e.to_string()))?;
        if let Some(surrogate) = surrogate {
            plant = plant
                .with_path_surrogate(surrogate)
                .map_err(|e| named(e.to_string()))?;
        }
        Ok((settings.model_identifier, plant))
    })
}

/// How an exported model's path surrogate is fitted: half the default spacing on grids over
/// several coordinates (MoBL's), and the default 0.0025 rad on a grid over one coordinate,
/// which is all arm26 has: 4 820 postures with the probes, 0.3 s; its run's angle error
/// against OpenSim's tight one 2.7e-6 rad at rtol = atol = 1e-5 (7.8e-6 with 0.01 rad there),
/// OpenSim's own at accuracy 1e-5 8.4e-6.
pub const SURROGATE: SurrogateSettings = SurrogateSettings {
    spacing: 0.01,
    line_spacing: DEFAULT_LINE_SPACING,
    max_samples: 160_000,
    probe_points: 5,
    random_probes: DEFAULT_RANDOM_PROBES,
    threads: 0,
    // A plant evaluates its geometry several times a step: exact paths there would cost more
    // than the surrogate saves.
    exact_beyond: None,
};

/// The surrogate in `path` (its own binary format, [`PathSurrogate::read`]).
pub fn read_surrogate(path: &Path) -> Result<PathSurrogate, String> {
    let named = |e: String| format!("{}: {e}", path.display());
    let file = std::fs::File::open(path).map_err(|e| named(e.to_string()))?;
    PathSurrogate::read(std::io::BufReader::new(file)).map_err(named)
}

/// The surrogate fitted to `body` with `settings` and written to `path` to be packed (where
/// there is none yet: when the packager describes the library for its staged resources), what
/// it put on exact paths printed on stderr (`cosim export` shows it).
pub fn fit_surrogate_with(
    path: &Path,
    body: &Musculoskeletal,
    settings: &SurrogateSettings,
) -> Result<PathSurrogate, String> {
    let named = |e: String| format!("{}: {e}", path.display());
    let surrogate = PathSurrogate::fit(body, settings).map_err(named)?;
    eprintln!(
        "path surrogate ({} postures sampled at fit): {}",
        surrogate.samples(),
        exact_muscles_text(&surrogate, body, settings)
    );
    write_surrogate(path, &surrogate)?;
    Ok(surrogate)
}

/// Writes `surrogate` to `path` in its own binary format.
fn write_surrogate(path: &Path, surrogate: &PathSurrogate) -> Result<(), String> {
    let named = |e: String| format!("{}: {e}", path.display());
    let file = std::fs::File::create(path).map_err(|e| named(e.to_string()))?;
    surrogate
        .write(std::io::BufWriter::new(file))
        .map_err(|e| named(e.to_string()))
}

/// How MuscleAllocator's path surrogate is fitted: the default spacing (0.02 rad, 0.0025 rad on
/// a grid over one coordinate, at most 40 000 postures per grid), and the muscles whose grid
/// that budget widens beyond [`COARSE_GRID_LIMIT`] times the spacing on their exact paths. The
/// allocator needs only the moment arms at the requested posture, and [`check_surrogate`] holds
/// the interpolated ones to [`MOMENT_ARM_TOLERANCE`] where the geometry is smooth. On the MoBL
/// forearm ECRL, ECRB, FCU and EDCM go to their exact paths (their wraps engage segments on
/// both sides of a cut, so each is one function of the four coordinates, whose grid would be
/// 0.15 rad apart) and the fit samples the others' 27 046 postures (4-7 s on 2 cores).
pub const ALLOCATOR_SURROGATE: SurrogateSettings = SurrogateSettings {
    spacing: 0.02,
    line_spacing: DEFAULT_LINE_SPACING,
    max_samples: 40_000,
    probe_points: 5,
    random_probes: DEFAULT_RANDOM_PROBES,
    threads: 0,
    exact_beyond: Some(COARSE_GRID_LIMIT),
};

/// The widening of a grid's spacing beyond which [`ALLOCATOR_SURROGATE`], and any export with
/// `--coarse-grids exact` ([`surrogate_settings`]), leaves its muscles to their exact paths: a
/// grid twice as coarse as aimed at misses a wrap's kink by twice as much (on the MoBL forearm the grids over one and two coordinates are at the spacing aimed at, the
/// one over four at 7.6 times it, where the moment arms were off by up to 124 mm near wrap
/// transitions and 1.8 mm along the forearm motion).
pub const COARSE_GRID_LIMIT: f64 = 2.0;

/// `kind_default` (a kind's fitting settings: [`ALLOCATOR_SURROGATE`], [`SURROGATE`]) with
/// the coarse grids treated as `settings` ask ([`ExportSettings::coarse_grids`]).
pub fn surrogate_settings(
    kind_default: &SurrogateSettings,
    settings: &ExportSettings,
) -> SurrogateSettings {
    let exact_beyond = match settings.coarse_grids {
        None => kind_default.exact_beyond,
        Some(CoarseGrids::Exact) => Some(COARSE_GRID_LIMIT),
        Some(CoarseGrids::Interpolate) => None,
    };
    SurrogateSettings {
        exact_beyond,
        ..kind_default.clone()
    }
}

/// The largest moment-arm error (m) [`check_surrogate`] accepts where the geometry is smooth:
/// 0.05 mm.
pub const MOMENT_ARM_TOLERANCE: f64 = 5e-5;

/// A muscle's geometry counts as smooth at a posture where the third differences of its fitted
/// samples along the stencil's grid lines ([`PathSurrogate::stencil_third_differences`]) stay
/// below these (length, moment arm) (m): about h³ f‴ there, while a wrap that engages, flips
/// sides or fails makes them the slope jump times h or the jump itself. The same bounds as the
/// surrogate's own tests (plant/tests/path_surrogate.rs).
pub const SMOOTH_THIRD_DIFFERENCES: (f64, f64) = (2e-6, 2e-5);

/// Postures [`check_surrogate`] draws at export.
pub const CHECK_POSTURES: usize = 1000;

/// The largest moment-arm error of a surrogate at one (muscle, posture).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WorstMomentArm {
    /// The error (m), the muscle's index, the coordinate's index and the posture.
    pub error: f64,
    pub muscle: usize,
    pub coordinate: usize,
    pub q: Vec<f64>,
}

/// What [`check_surrogate`] found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SurrogateCheck {
    /// Postures drawn, and (muscle, posture) pairs where the geometry is smooth and near a
    /// transition.
    pub postures: usize,
    pub smooth_pairs: usize,
    pub transition_pairs: usize,
    /// The largest moment-arm errors where smooth and near transitions.
    pub smooth: WorstMomentArm,
    pub transition: WorstMomentArm,
    /// The 99th percentile of the largest moment-arm error per smooth pair (m).
    pub smooth_p99: f64,
    /// The muscles the surrogate interpolates (the others are on their exact paths).
    pub interpolated_muscles: usize,
    /// The report's text (what `cosim export` prints and `resources/` keeps).
    pub report: String,
}

/// The least share of (muscle, posture) pairs [`check_surrogate`] must find smooth: a grid so
/// coarse that its third differences exceed [`SMOOTH_THIRD_DIFFERENCES`] almost everywhere
/// would otherwise pass a check that looked at nothing (measured: arm26 99 %, the MoBL forearm's
/// interpolated muscles 92 % at [`ALLOCATOR_SURROGATE`]).
pub const MIN_SMOOTH_SHARE: f64 = 0.25;

impl SurrogateCheck {
    /// The share of (muscle, posture) pairs where the geometry is smooth.
    pub fn smooth_share(&self) -> f64 {
        let all = self.smooth_pairs + self.transition_pairs;
        if all == 0 {
            0.0
        } else {
            self.smooth_pairs as f64 / all as f64
        }
    }

    /// Whether the moment arms are within [`MOMENT_ARM_TOLERANCE`] wherever smooth, with at
    /// least [`MIN_SMOOTH_SHARE`] of the pairs smooth; or whether no muscle is interpolated
    /// (every one on its exact path: nothing to check).
    pub fn passes(&self) -> bool {
        self.interpolated_muscles == 0
            || self.smooth.error <= MOMENT_ARM_TOLERANCE && self.smooth_share() >= MIN_SMOOTH_SHARE
    }
}

/// The check of a surrogate's file, kept beside it in `resources/`.
pub const SURROGATE_CHECK_FILE: &str = "path_surrogate_check.txt";

/// The surrogate's interpolated moment arms against `body`'s exact ones at `postures`
/// postures drawn uniformly (a fixed pseudo-random sequence) over the free coordinates' ranges
/// (where a range is not finite or empty: the default +- 1 rad, as the fit samples), told apart
/// by [`SMOOTH_THIRD_DIFFERENCES`] into pairs where the geometry is smooth and pairs near a wrap
/// transition, where no interpolant of the samples can follow the exact path; `fit`, the
/// settings it was fitted with, for the report. The muscles on their exact paths are not
/// checked (they are the exact paths). Postures where the exact geometry fails are skipped.
///
/// # Panics
/// If `surrogate` was not fitted to `body` (its muscles or coordinates differ).
pub fn check_surrogate(
    surrogate: &PathSurrogate,
    body: &Musculoskeletal,
    fit: &SurrogateSettings,
    postures: usize,
) -> SurrogateCheck {
    let coordinates = body.free_coordinates();
    let ranges: Vec<[f64; 2]> = coordinates
        .iter()
        .map(|c| {
            let [lo, hi] = c.range;
            if lo.is_finite() && hi.is_finite() && hi > lo {
                [lo, hi]
            } else {
                [c.default - 1.0, c.default + 1.0]
            }
        })
        .collect();
    let mut rng = SplitMix(0x00a1_10c8_70c8_ec60);
    let mut check = SurrogateCheck {
        interpolated_muscles: body.n_muscles() - surrogate.exact_muscles().len(),
        ..SurrogateCheck::default()
    };
    let mut smooth_errors = Vec::new();
    for _ in 0..postures {
        let q: Vec<f64> = ranges
            .iter()
            .map(|r| r[0] + (r[1] - r[0]) * rng.uniform())
            .collect();
        let Ok((_, exact)) = body.muscle_geometry(&q) else {
            continue;
        };
        let (_, fitted) = surrogate
            .geometry(body, &q)
            .unwrap_or_else(|e| panic!("the surrogate was not fitted to this body: {e}"));
        check.postures += 1;
        let interpolated =
            (0..exact.ncols()).filter(|m| surrogate.exact_muscles().binary_search(m).is_err());
        for m in interpolated {
            let (coordinate, error) = (0..q.len())
                .map(|k| (k, (exact[(k, m)] - fitted[(k, m)]).abs()))
                .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
            let (third_l, third_a) = surrogate.stencil_third_differences(m, &q);
            let smooth =
                third_l < SMOOTH_THIRD_DIFFERENCES.0 && third_a < SMOOTH_THIRD_DIFFERENCES.1;
            let worst = if smooth {
                check.smooth_pairs += 1;
                smooth_errors.push(error);
                &mut check.smooth
            } else {
                check.transition_pairs += 1;
                &mut check.transition
            };
            if error > worst.error || worst.q.is_empty() {
                *worst = WorstMomentArm {
                    error,
                    muscle: m,
                    coordinate,
                    q: q.clone(),
                };
            }
        }
    }
    smooth_errors.sort_by(f64::total_cmp);
    check.smooth_p99 = smooth_errors
        .get(((smooth_errors.len().max(1) - 1) as f64 * 0.99).round() as usize)
        .copied()
        .unwrap_or(0.0);
    check.report = report(&check, surrogate, body, fit);
    check
}

/// [`SurrogateCheck::report`]'s text.
fn report(
    check: &SurrogateCheck,
    surrogate: &PathSurrogate,
    body: &Musculoskeletal,
    fit: &SurrogateSettings,
) -> String {
    let coordinates = body.free_coordinates();
    let muscles = body.muscle_names();
    let describe = |w: &WorstMomentArm| {
        if w.q.is_empty() {
            "none".to_string()
        } else {
            format!(
                "{:.3} mm ({} about {} at {})",
                w.error * 1e3,
                muscles[w.muscle],
                coordinates[w.coordinate].name,
                posture(&coordinates, &w.q)
            )
        }
    };
    let exact = exact_muscles_text(surrogate, body, fit);
    format!(
        "path surrogate ({} postures sampled at fit) against the exact moment arms at {} \
         postures over the coordinates' ranges: where the geometry is smooth ({} muscle \
         postures, {:.0} % of them; at least {:.0} % needed) the largest error {}, 99th \
         percentile {:.4} mm (limit {:.3} mm); near wrap \
         transitions ({} muscle postures, third differences of the samples at least {:.0e} m \
         (length) or {:.0e} m (moment arm)) the largest {}; {exact}",
        surrogate.samples(),
        check.postures,
        check.smooth_pairs,
        check.smooth_share() * 100.0,
        MIN_SMOOTH_SHARE * 100.0,
        describe(&check.smooth),
        check.smooth_p99 * 1e3,
        MOMENT_ARM_TOLERANCE * 1e3,
        check.transition_pairs,
        SMOOTH_THIRD_DIFFERENCES.0,
        SMOOTH_THIRD_DIFFERENCES.1,
        describe(&check.transition),
    )
}

/// Which muscles a surrogate fitted with `fit` put on their exact paths, in words.
fn exact_muscles_text(
    surrogate: &PathSurrogate,
    body: &Musculoskeletal,
    fit: &SurrogateSettings,
) -> String {
    let muscles = body.muscle_names();
    let exact: Vec<&str> = surrogate
        .exact_muscles()
        .iter()
        .map(|&m| muscles[m].as_str())
        .collect();
    match (fit.exact_beyond, exact.is_empty()) {
        (None, _) => "every muscle interpolated, however coarse its grid".to_string(),
        (Some(limit), true) => format!(
            "every muscle interpolated (no grid more than {limit} times the spacing aimed at)"
        ),
        (Some(limit), false) => format!(
            "on their exact paths (their grid would be more than {limit} times the spacing \
             aimed at): {}",
            exact.join(", ")
        ),
    }
}

/// `name = value` per coordinate.
fn posture(coordinates: &[plant::models::musculoskeletal::FreeCoordinate], q: &[f64]) -> String {
    coordinates
        .iter()
        .zip(q)
        .map(|(c, v)| format!("{} = {v:.4}", c.name))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The path surrogate of an exported model whose settings ask for one (`None` otherwise): read
/// from `resources/` when it is there (an instance), or else fitted with `fit` (the packager
/// describing the library for its staged resources), checked by [`check_surrogate`] and, if
/// it passes, written there with its check ([`SURROGATE_CHECK_FILE`]) to be packed and the
/// check printed on stderr (`cosim export` shows it). A check
/// that fails is an error naming the muscle, coordinate and posture: the FMU is not written.
pub fn checked_surrogate(
    settings_path: &Path,
    settings: &ExportSettings,
    body: &Musculoskeletal,
    fit: &SurrogateSettings,
) -> Result<Option<PathSurrogate>, String> {
    if !settings.path_surrogate {
        return Ok(None);
    }
    let path = settings_path.with_file_name(PATH_SURROGATE_FILE);
    if path.exists() {
        return read_surrogate(&path).map(Some);
    }
    let named = |e: String| format!("{}: {e}", path.display());
    let surrogate = PathSurrogate::fit(body, fit).map_err(named)?;
    let check = check_surrogate(&surrogate, body, fit, CHECK_POSTURES);
    if !check.passes() {
        return Err(format!(
            "the path surrogate does not meet the {:.3} mm moment-arm tolerance where the \
             geometry is smooth, on at least {:.0} % of the muscle postures (export without \
             --path-surrogate for the exact paths): {}",
            MOMENT_ARM_TOLERANCE * 1e3,
            MIN_SMOOTH_SHARE * 100.0,
            check.report
        ));
    }
    // The packager describes the library inside `cosim export`: the user sees the check there.
    eprintln!("{}", check.report);
    write_surrogate(&path, &surrogate)?;
    let report_path = settings_path.with_file_name(SURROGATE_CHECK_FILE);
    std::fs::write(&report_path, format!("{}\n", check.report))
        .map_err(|e| format!("{}: {e}", report_path.display()))?;
    Ok(Some(surrogate))
}

/// The units of a coordinate, its speed, acceleration and generalized force.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CoordinateUnits {
    pub value: &'static str,
    pub speed: &'static str,
    pub acceleration: &'static str,
    pub force: &'static str,
}

pub const ROTATION: CoordinateUnits = CoordinateUnits {
    value: "rad",
    speed: "rad/s",
    acceleration: "rad/s2",
    force: "N.m",
};

pub const TRANSLATION: CoordinateUnits = CoordinateUnits {
    value: "m",
    speed: "m/s",
    acceleration: "m/s2",
    force: "N",
};

/// The units of `plant`'s free coordinate `c`.
pub fn coordinate_units(plant: &ArmPlant, c: usize) -> CoordinateUnits {
    if plant.dynamics().is_translation(c) {
        TRANSLATION
    } else {
        ROTATION
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A second load of the same files returns the kept plant; a changed model file is read
    /// again.
    #[test]
    fn loaded_plants_are_kept_until_their_files_change() {
        let dir = std::env::temp_dir().join(format!("kept-plants-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let model = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../plant/models/forearm.toml"
        );
        std::fs::copy(model, dir.join("model.toml")).unwrap();
        let settings = ExportSettings {
            model_identifier: "Kept_Plant".into(),
            model_file: "model.toml".into(),
            locked: Vec::new(),
            path_surrogate: false,
            coarse_grids: None,
        };
        std::fs::write(
            dir.join(ExportKind::Plant.settings_file()),
            settings.to_toml(),
        )
        .unwrap();
        let load = || load_plant(Some(&dir), ExportKind::Plant, "ArmPlant").unwrap();
        let (identifier, first) = load();
        assert_eq!(identifier, "Kept_Plant");
        let (_, again) = load();
        assert!(std::ptr::eq(first.body(), again.body()), "the kept plant");
        let mut text = std::fs::read_to_string(dir.join("model.toml")).unwrap();
        text.push_str("\n# changed\n");
        std::fs::write(dir.join("model.toml"), text).unwrap();
        let (_, changed) = load();
        assert!(!std::ptr::eq(first.body(), changed.body()), "read again");
        assert_eq!(changed.muscle_names(), first.muscle_names());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn with(coarse_grids: Option<CoarseGrids>) -> ExportSettings {
        ExportSettings {
            model_identifier: "M".into(),
            model_file: "model.osim".into(),
            locked: Vec::new(),
            path_surrogate: true,
            coarse_grids,
        }
    }

    #[test]
    fn each_kind_treats_coarse_grids_as_asked_or_by_its_default() {
        let limit = Some(COARSE_GRID_LIMIT);
        for (default, expected_default) in [(&ALLOCATOR_SURROGATE, limit), (&SURROGATE, None)] {
            let asked = |c| surrogate_settings(default, &with(c));
            assert_eq!(asked(None).exact_beyond, expected_default);
            assert_eq!(asked(Some(CoarseGrids::Exact)).exact_beyond, limit);
            assert_eq!(asked(Some(CoarseGrids::Interpolate)).exact_beyond, None);
            let SurrogateSettings {
                spacing,
                max_samples,
                ..
            } = asked(Some(CoarseGrids::Exact));
            assert_eq!(
                (spacing, max_samples),
                (default.spacing, default.max_samples)
            );
        }
    }
}
