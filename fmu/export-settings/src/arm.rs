//! What the FMUs of an exported arm model share (feature `arm`): the [`ArmPlant`] of the model
//! in `resources/` with its path surrogate, and the units of its coordinates.

use std::path::Path;

use plant::models::arm_plant::ArmPlant;
use plant::models::musculoskeletal::Musculoskeletal;
use plant::models::path_surrogate::{PathSurrogate, SurrogateSettings};

use crate::{ExportKind, ExportSettings, PATH_SURROGATE_FILE};

/// The plant of the model in `resources/` (as `cosim export` writes it for `kind`), or of the
/// shipped forearm under `default_identifier`, with its modelIdentifier. An exported path
/// surrogate is read on a second thread while the model file is parsed.
pub fn load_plant(
    resources: Option<&Path>,
    kind: ExportKind,
    default_identifier: &str,
) -> Result<(String, ArmPlant), String> {
    let Some((settings, settings_path)) = ExportSettings::find(resources, kind)? else {
        let plant = ArmPlant::new(Musculoskeletal::forearm()).map_err(|e| e.to_string())?;
        return Ok((default_identifier.into(), plant));
    };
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
            (Some(path), None) => Some(fit_surrogate(path, &body)?),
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

/// How an exported model's path surrogate is fitted: half the default spacing, so that on
/// arm26 the interpolation error (O(h⁴)) stays below the integrator's (4x the postures: about
/// 110 000, 5 s on 2 cores).
pub const SURROGATE: SurrogateSettings = SurrogateSettings {
    spacing: 0.01,
    max_samples: 160_000,
    probe_points: 5,
    threads: 0,
};

/// The surrogate in `path` (its own binary format, [`PathSurrogate::read`]).
pub fn read_surrogate(path: &Path) -> Result<PathSurrogate, String> {
    let named = |e: String| format!("{}: {e}", path.display());
    let file = std::fs::File::open(path).map_err(|e| named(e.to_string()))?;
    PathSurrogate::read(std::io::BufReader::new(file)).map_err(named)
}

/// The surrogate fitted to `body` and written to `path` to be packed (where there is none yet:
/// when the packager describes the library for its staged resources).
pub fn fit_surrogate(path: &Path, body: &Musculoskeletal) -> Result<PathSurrogate, String> {
    let named = |e: String| format!("{}: {e}", path.display());
    let surrogate = PathSurrogate::fit(body, &SURROGATE).map_err(named)?;
    let file = std::fs::File::create(path).map_err(|e| named(e.to_string()))?;
    surrogate
        .write(std::io::BufWriter::new(file))
        .map_err(|e| named(e.to_string()))?;
    Ok(surrogate)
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
