//! Packs a built model library into `<ModelIdentifier>.fmu`: modelDescription.xml,
//! `binaries/<platform>/<ModelIdentifier>.<extension>` (`binaries/linux64/X.so` here),
//! `resources/` and `documentation/index.html`.

use fmu_types::describe::{
    DOCUMENTATION as DESCRIBE_DOCUMENTATION, MODEL_DESCRIPTION as DESCRIBE_MODEL_DESCRIPTION,
    MODEL_IDENTIFIER as DESCRIBE_MODEL_IDENTIFIER,
};
use fmu_types::fmi2::{LIBRARY_EXTENSION, PLATFORM_FOLDER};
use std::io::Write;
use std::path::{Path, PathBuf};

type Describe = fmu_types::describe::EntryPoint;

/// The texts a model library describes itself with.
#[derive(Debug, Clone)]
pub struct Description {
    pub model_identifier: String,
    pub model_description: String,
    pub documentation: String,
}

/// Loads the library and asks it for its description, configured by the files of
/// `resources` (a folder) when given.
pub fn describe_library(library: &Path, resources: Option<&Path>) -> Result<Description, String> {
    // SAFETY: loading runs the library's initialisers; our model libraries have none beyond
    // Rust's standard runtime.
    // An absolute path, so that dlopen does not search the library path instead.
    let absolute =
        std::fs::canonicalize(library).map_err(|e| format!("{}: {e}", library.display()))?;
    let lib = unsafe { libloading::Library::new(&absolute) }
        .map_err(|e| format!("{}: cannot load: {e}", library.display()))?;
    let describe: libloading::Symbol<Describe> = unsafe { lib.get(fmu_types::describe::SYMBOL) }
        .map_err(|_| {
            format!(
                "{}: not a model library of this project (no fmi2rs_describe symbol; was it built with export_fmu!?)",
                library.display()
            )
        })?;
    let resources = resources
        .map(|p| std::ffi::CString::new(p.as_os_str().as_encoded_bytes()))
        .transpose()
        .map_err(|_| "the resources path contains a NUL byte".to_string())?;
    let resources_ptr = resources.as_ref().map_or(std::ptr::null(), |c| c.as_ptr());
    let text = |what: i32| -> Result<String, String> {
        // SAFETY: fmi2rs_describe writes at most `capacity` bytes and returns the full length.
        let n = unsafe { describe(what, resources_ptr, std::ptr::null_mut(), 0) };
        let len = n.unsigned_abs();
        let mut buf = vec![0u8; len];
        unsafe { describe(what, resources_ptr, buf.as_mut_ptr(), len) };
        let s = String::from_utf8(buf).map_err(|e| format!("{}: {e}", library.display()))?;
        if n < 0 {
            Err(format!("{}: {s}", library.display()))
        } else {
            Ok(s)
        }
    };
    Ok(Description {
        model_identifier: text(DESCRIBE_MODEL_IDENTIFIER)?,
        model_description: text(DESCRIBE_MODEL_DESCRIPTION)?,
        documentation: text(DESCRIBE_DOCUMENTATION)?,
    })
}

/// The files of the staged resources folder after the library described itself, by name.
fn staged_files(dir: &Path) -> Result<Vec<(String, Vec<u8>)>, String> {
    let mut files = Vec::new();
    let entries = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    for entry in entries {
        let path = entry.map_err(|e| format!("{}: {e}", dir.display()))?.path();
        if path.is_file() {
            let name = path
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned();
            let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
            files.push((name, bytes));
        }
    }
    files.sort();
    Ok(files)
}

/// Writes `<output_dir>/<ModelIdentifier>.fmu` from a built library, with extra resource files
/// (name inside `resources/`, contents). A library that writes files of its own into the staged
/// folder while it describes itself (data it derives once from the others, such as ArmPlant's
/// path surrogate) gets them packed too. Returns the FMU's path.
pub fn package(
    library: &Path,
    output_dir: &Path,
    resources: &[(String, Vec<u8>)],
) -> Result<PathBuf, String> {
    // A model configured by its resources describes itself from them: stage them in a folder.
    let staged = if resources.is_empty() {
        None
    } else {
        let dir = std::env::temp_dir().join(format!(
            "fmu-pack-{}-{}",
            std::process::id(),
            library
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        ));
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        for (name, bytes) in resources {
            std::fs::write(dir.join(name), bytes)
                .map_err(|e| format!("{}: {e}", dir.join(name).display()))?;
        }
        Some(dir)
    };
    let description = describe_library(library, staged.as_deref());
    let mut resources = resources.to_vec();
    if let Some(dir) = &staged {
        if description.is_ok() {
            resources = staged_files(dir)?;
        }
        let _ = std::fs::remove_dir_all(dir);
    }
    let description = description?;
    let id = &description.model_identifier;
    let binary = std::fs::read(library).map_err(|e| format!("{}: {e}", library.display()))?;
    std::fs::create_dir_all(output_dir).map_err(|e| format!("{}: {e}", output_dir.display()))?;
    let path = output_dir.join(format!("{id}.fmu"));
    // Write next to the target and rename, so a failed run never leaves a partial FMU.
    let partial = output_dir.join(format!(".{id}.fmu.partial"));
    let write = || -> Result<(), Box<dyn std::error::Error>> {
        let file = std::fs::File::create(&partial)?;
        let mut zip = zip::ZipWriter::new(file);
        let deflated = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated);
        let executable = deflated
            .compression_method(zip::CompressionMethod::Stored)
            .unix_permissions(0o755);
        zip.start_file("modelDescription.xml", deflated)?;
        zip.write_all(description.model_description.as_bytes())?;
        let (platform, extension) = (PLATFORM_FOLDER, LIBRARY_EXTENSION);
        zip.add_directory("binaries/", deflated)?;
        zip.add_directory(format!("binaries/{platform}/"), deflated)?;
        zip.start_file(format!("binaries/{platform}/{id}.{extension}"), executable)?;
        zip.write_all(&binary)?;
        zip.add_directory("resources/", deflated)?;
        // Binary resources (a fitted path surrogate's samples) are stored: an importer then
        // extracts them by copying instead of inflating megabytes at every load.
        let stored = deflated.compression_method(zip::CompressionMethod::Stored);
        for (name, bytes) in &resources {
            let options = if name.ends_with(".bin") {
                stored
            } else {
                deflated
            };
            zip.start_file(format!("resources/{name}"), options)?;
            zip.write_all(bytes)?;
        }
        zip.add_directory("documentation/", deflated)?;
        zip.start_file("documentation/index.html", deflated)?;
        zip.write_all(description.documentation.as_bytes())?;
        zip.finish()?;
        Ok(())
    };
    write().map_err(|e| {
        let _ = std::fs::remove_file(&partial);
        format!("{}: {e}", path.display())
    })?;
    std::fs::rename(&partial, &path).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(path)
}
