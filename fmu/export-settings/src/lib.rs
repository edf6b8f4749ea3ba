//! The settings an exportable model FMU reads from its `resources/` and `cosim export` writes
//! there, shared by the model crates and the master so that the file has one definition: which
//! model file the FMU simulates, under which modelIdentifier, with which coordinates locked.
use serde::{Deserialize, Serialize};
use std::path::Path;

#[cfg(feature = "arm")]
pub mod arm;

/// An exportable FMU kind: its settings file in `resources/` and the library `make fmus` builds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExportKind {
    /// MuscleAllocator: three-step muscle force control (static optimization without actuators).
    Allocator,
    /// ArmPlant: the forward-dynamic arm.
    Plant,
    /// MuscleController: muscle-level tracking control of the forward-dynamic arm.
    Controller,
}

impl ExportKind {
    /// The settings file's name in `resources/`.
    pub const fn settings_file(self) -> &'static str {
        match self {
            ExportKind::Allocator => "allocator.toml",
            ExportKind::Plant => "plant.toml",
            ExportKind::Controller => "controller.toml",
        }
    }

    /// The model library's file name.
    pub const fn library(self) -> &'static str {
        match self {
            ExportKind::Allocator => "libmuscle_allocator.so",
            ExportKind::Plant => "libarm_plant.so",
            ExportKind::Controller => "libmuscle_controller.so",
        }
    }

    /// The subcommand of `cosim export` that writes it.
    pub const fn command(self) -> &'static str {
        match self {
            ExportKind::Allocator => "allocator",
            ExportKind::Plant => "plant",
            ExportKind::Controller => "controller",
        }
    }
}

/// `resources/<kind>.toml` of an FMU for a user's model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExportSettings {
    /// The FMU's modelIdentifier (its file name and library name).
    pub model_identifier: String,
    /// The model file in `resources/` (`.toml`: this project's format; `.osim`: OpenSim).
    pub model_file: String,
    /// Coordinates held at their default values (no variables for them).
    #[serde(default)]
    pub locked: Vec<String>,
    /// ArmPlant, MuscleController and MuscleAllocator (OpenSim models): the muscle paths from a
    /// surrogate fitted once to the exact geometry (`plant::models::path_surrogate`), kept in
    /// `resources/` as [`PATH_SURROGATE_FILE`]; the allocator's is checked at export
    /// (`arm::checked_surrogate`).
    #[serde(default)]
    pub path_surrogate: bool,
    /// With `path_surrogate`: how the muscles whose grid the fitting budget makes coarse
    /// (`arm::COARSE_GRID_LIMIT`) are treated; `None`, the kind's default: on their exact paths
    /// for MuscleAllocator, which evaluates its geometry once a doStep, interpolated for ArmPlant
    /// and MuscleController, which evaluate theirs several times.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coarse_grids: Option<CoarseGrids>,
}

/// How a path surrogate treats the muscles whose grid the fitting budget makes coarse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CoarseGrids {
    /// On their exact paths: as accurate as the exact geometry, at its cost.
    Exact,
    /// Interpolated like the others: as fast, but off near their wrap transitions by about the
    /// slope jump times the coarse spacing, and wherever the exact path jumps.
    Interpolate,
}

/// The fitted path surrogate's file in `resources/` (its own binary format,
/// `PathSurrogate::write`), written when the FMU is packed.
pub const PATH_SURROGATE_FILE: &str = "path_surrogate.bin";

impl ExportSettings {
    /// Reads the settings file; errors name the file.
    pub fn read(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// The settings in `resources` for `kind`, or `None` when the folder has none (the FMU then
    /// simulates its built-in model).
    pub fn find(
        resources: Option<&Path>,
        kind: ExportKind,
    ) -> Result<Option<(Self, std::path::PathBuf)>, String> {
        let Some(path) = resources
            .map(|r| r.join(kind.settings_file()))
            .filter(|p| p.exists())
        else {
            return Ok(None);
        };
        Ok(Some((Self::read(&path)?, path)))
    }

    /// The file's text.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("plain strings and lists always serialize")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_round_trip_through_their_file() {
        let s = ExportSettings {
            model_identifier: "Arm26_Allocator".into(),
            model_file: "model.osim".into(),
            locked: vec!["r_shoulder \"elev\"".into()],
            path_surrogate: true,
            coarse_grids: None,
        };
        let back: ExportSettings = toml::from_str(&s.to_toml()).unwrap();
        assert_eq!(back, s);
        assert!(
            !s.to_toml().contains("coarse_grids"),
            "written only when set"
        );
        for how in [CoarseGrids::Exact, CoarseGrids::Interpolate] {
            let set = ExportSettings {
                coarse_grids: Some(how),
                ..s.clone()
            };
            let back: ExportSettings = toml::from_str(&set.to_toml()).unwrap();
            assert_eq!(back, set);
        }
        assert!(toml::from_str::<ExportSettings>(
            "model_identifier = \"x\"\nmodel_file = \"m\"\nother = 1"
        )
        .is_err());
    }
}
