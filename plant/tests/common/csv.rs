//! The reference tables of `../shared/models/opensim/reference/` (CSV files OpenSim's scripts
//! wrote) for tests and benchmarks, without a crate. Shared by this crate's tests and the
//! controllers' tests and benchmark (`#[path]`).
use std::collections::HashMap;
use std::path::Path;

/// A CSV file's header and its non-empty rows, every cell trimmed; an error naming the file
/// when it cannot be read or has no header.
pub fn read_csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<String>>), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let cells = |line: &str| -> Vec<String> { line.split(',').map(|s| s.trim().into()).collect() };
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header = lines
        .next()
        .ok_or_else(|| format!("{}: no header", path.display()))?;
    Ok((cells(header), lines.map(cells).collect()))
}

/// The column of each header name.
pub fn columns(header: &[String]) -> HashMap<&str, usize> {
    header
        .iter()
        .enumerate()
        .map(|(i, h)| (h.as_str(), i))
        .collect()
}
