//! The settings an exportable model FMU reads from its `resources/` and `cosim export` writes
//! there: one type per model, shared by the model crate and the master so that the file has one
//! definition.
use serde::{Deserialize, Serialize};
use std::path::Path;

/// `resources/allocator.toml` of a MuscleAllocator FMU for a user's model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AllocatorSettings {
    /// The FMU's modelIdentifier (its file name and library name).
    pub model_identifier: String,
    /// The model file in `resources/` (`.toml`: this project's format; `.osim`: OpenSim).
    pub model_file: String,
    /// Coordinates held at their default values (no `q_`/`tau_` variables).
    #[serde(default)]
    pub locked: Vec<String>,
}

impl AllocatorSettings {
    /// The file's name in `resources/`.
    pub const FILE: &'static str = "allocator.toml";

    /// Reads the settings file; errors name the file.
    pub fn read(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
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
        let s = AllocatorSettings {
            model_identifier: "Arm26_Allocator".into(),
            model_file: "model.osim".into(),
            locked: vec!["r_shoulder \"elev\"".into()],
        };
        let back: AllocatorSettings = toml::from_str(&s.to_toml()).unwrap();
        assert_eq!(back, s);
        assert!(toml::from_str::<AllocatorSettings>(
            "model_identifier = \"x\"\nmodel_file = \"m\"\nother = 1"
        )
        .is_err());
    }
}
