//! The OpenSim models and reference data of `../shared/models/opensim/`, which integration
//! tests skip without.
use std::path::PathBuf;

/// `relative` below `../shared/models/opensim/`, or None (with a skip message) when absent.
pub fn shared(relative: &str) -> Option<PathBuf> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/models/opensim")
        .join(relative);
    if path.exists() {
        Some(path)
    } else {
        eprintln!("SKIPPED: {} is absent", path.display());
        None
    }
}
