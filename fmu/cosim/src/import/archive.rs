//! Zip archives (FMUs and SSPs) extracted into temporary directories of their own.
use crate::error::Result;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A directory under the system temp dir, removed with its content on drop.
#[derive(Debug)]
pub struct TempDir {
    pub path: PathBuf,
}

impl TempDir {
    pub fn new(label: &str) -> Result<TempDir> {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let unique = format!(
            "cosim-{}-{}-{}-{}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.subsec_nanos())
                .unwrap_or(0),
            label
                .chars()
                .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
                .collect::<String>()
        );
        let path = std::env::temp_dir().join(unique);
        std::fs::create_dir_all(&path)
            .map_err(|e| crate::err!("cannot create temp dir {}: {e}", path.display()))?;
        Ok(TempDir { path })
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

/// Extracts a zip archive (an FMU or an SSP) into a new temp dir.
pub fn unzip(archive: &Path, what: &str) -> Result<TempDir> {
    let file = std::fs::File::open(archive)
        .map_err(|e| crate::err!("{}: cannot open {what}: {e}", archive.display()))?;
    let mut zip = zip::ZipArchive::new(std::io::BufReader::new(file)).map_err(|e| {
        crate::err!(
            "{}: not a valid {what} (zip archive): {e}",
            archive.display()
        )
    })?;
    let label = archive
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let dir = TempDir::new(&label)?;
    zip.extract(&dir.path)
        .map_err(|e| crate::err!("{}: cannot extract {what}: {e}", archive.display()))?;
    Ok(dir)
}
