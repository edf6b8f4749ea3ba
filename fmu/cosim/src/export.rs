//! `cosim export allocator`, `cosim export plant` and `cosim export controller`: the
//! MuscleAllocator, ArmPlant or MuscleController library packed with a user's model in its
//! `resources/` (the model file and `allocator.toml`, `plant.toml` or `controller.toml`), so that the FMU's variables are that model's coordinates and muscles. The
//! library describes itself from those resources, so the modelDescription.xml and the
//! instance's GUID come from one code path.

use crate::error::Result;
pub use export_settings::ExportKind;
use export_settings::ExportSettings;
use std::path::{Path, PathBuf};

/// The library `make fmus` builds for `kind`, next to cosim.
fn default_library(kind: ExportKind) -> Result<PathBuf> {
    let exe =
        std::env::current_exe().map_err(|e| crate::err!("cannot locate cosim itself: {e}"))?;
    let dir = exe.parent().unwrap_or(Path::new("."));
    Ok(dir.join(kind.library()))
}

/// How `cosim export` builds an FMU beyond its model and output.
#[derive(Debug, Clone, Default)]
pub struct ExportOptions<'a> {
    /// Coordinates held at their defaults.
    pub locked: &'a [String],
    /// The model library [default: the one `make fmus` builds, next to cosim].
    pub library: Option<&'a Path>,
    /// Fit the path surrogate at export and use it (the allocator: OpenSim models only, its
    /// moment arms checked there against the exact paths).
    pub path_surrogate: bool,
    /// The surrogate's muscles on coarse grids: exact or interpolated (`None`: the kind's
    /// default, see [`export_settings::ExportSettings::coarse_grids`]).
    pub coarse_grids: Option<export_settings::CoarseGrids>,
}

/// Writes the `kind` FMU for `model` to `output`; returns its path.
pub fn export(
    kind: ExportKind,
    model: &Path,
    output: &Path,
    options: &ExportOptions,
) -> Result<PathBuf> {
    let (locked, library) = (options.locked, options.library);
    let model_file = match model.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("osim") => "model.osim",
        Some(e) if e.eq_ignore_ascii_case("toml") => "model.toml",
        _ => {
            return Err(crate::err!(
                "{}: expected an OpenSim .osim file or this project's .toml model",
                model.display()
            ))
        }
    };
    if options.path_surrogate && kind == ExportKind::Allocator && model_file == "model.toml" {
        return Err(crate::err!(
            "{}: --path-surrogate for the allocator is for OpenSim models; this project's TOML \
             models have analytic paths, whose exact moment arms A(q) and E(q) cost about what \
             the surrogate does",
            model.display()
        ));
    }
    if options.coarse_grids.is_some() && !options.path_surrogate {
        return Err(crate::err!(
            "--coarse-grids chooses how the path surrogate treats its coarse grids: it needs \
             --path-surrogate"
        ));
    }
    let model_bytes = std::fs::read(model).map_err(|e| crate::err!("{}: {e}", model.display()))?;
    if !output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("fmu"))
    {
        return Err(crate::err!(
            "{}: the output must be an .fmu file",
            output.display()
        ));
    }
    let identifier = output
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or_default()
        .to_string();
    let valid = identifier
        .chars()
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && identifier
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_');
    if !valid {
        return Err(crate::err!(
            "{}: the file stem '{identifier}' becomes the modelIdentifier and must be letters, digits and '_', starting with a letter",
            output.display()
        ));
    }
    let library = match library {
        Some(l) => l.to_path_buf(),
        None => default_library(kind)?,
    };
    if !library.exists() {
        return Err(crate::err!(
            "{}: the {} library is missing (run `make fmus`, or pass --library)",
            library.display(),
            kind.command()
        ));
    }
    let settings = ExportSettings {
        model_identifier: identifier,
        model_file: model_file.to_string(),
        locked: locked.to_vec(),
        path_surrogate: options.path_surrogate,
        coarse_grids: options.coarse_grids,
    };
    let text = format!(
        "# Written by cosim export {} from {}\n{}",
        kind.command(),
        model.display(),
        settings.to_toml()
    );
    let resources = vec![
        (kind.settings_file().to_string(), text.into_bytes()),
        (model_file.to_string(), model_bytes),
    ];
    let out_dir = match output.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    fmu_pack::package(&library, &out_dir, &resources)
        .map_err(|e| crate::err!("{}: {e}", model.display()))
}
