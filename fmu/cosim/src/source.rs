//! What a file given to `cosim` is, told from its content rather than its name: an FMI 2.0
//! Co-Simulation FMU, an SSP archive or an SSD. Anything else (another kind of file, an FMI 3.0
//! FMU, a Model Exchange-only FMU, a bare modelDescription.xml) is refused with one line that
//! says what the file is and what cosim accepts.
use crate::error::Result;
use crate::xml;
use std::io::Read;
use std::path::Path;

/// What cosim runs, named in every refusal.
pub const ACCEPTED: &str =
    "cosim accepts FMI 2.0 Co-Simulation FMUs (.fmu) and SSP 1.0 systems of them (.ssp, .ssd)";

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// An FMI 2.0 FMU with Co-Simulation.
    Fmu,
    /// A zip archive with SystemStructure.ssd at its root.
    Ssp,
    /// An SSD file (XML whose root is SystemStructureDescription).
    Ssd,
}

const ZIP_MAGIC: [&[u8]; 2] = [b"PK\x03\x04", b"PK\x05\x06"];

/// Tells what `path` is; refuses what cosim cannot run.
pub fn detect(path: &Path) -> Result<Kind> {
    let shown = path.display();
    if path.is_dir() {
        bail!("{shown}: a directory, not a file; {ACCEPTED}");
    }
    let mut head = [0u8; 4];
    let n = std::fs::File::open(path)
        .and_then(|mut f| f.read(&mut head))
        .map_err(|e| crate::err!("{shown}: cannot read: {e}"))?;
    if ZIP_MAGIC.iter().any(|m| head[..n] == **m) {
        return detect_archive(path);
    }
    let text = match std::fs::read(path).map(String::from_utf8) {
        Ok(Ok(text)) => text,
        Ok(Err(_)) => bail!("{shown}: neither a zip archive nor XML text; {ACCEPTED}"),
        Err(e) => bail!("{shown}: cannot read: {e}"),
    };
    let root = match xml::parse(&text, path) {
        Ok(root) => root,
        Err(_) if !text.trim_start().starts_with('<') => {
            bail!("{shown}: a text file that is not XML; {ACCEPTED}")
        }
        Err(e) => bail!("{e} ({ACCEPTED})"),
    };
    match root.name.as_str() {
        "SystemStructureDescription" => Ok(Kind::Ssd),
        "fmiModelDescription" => {
            bail!("{shown}: a modelDescription.xml, not an FMU: pass the .fmu archive; {ACCEPTED}")
        }
        other => bail!("{shown}: an XML file whose root is <{other}>; {ACCEPTED}"),
    }
}

fn detect_archive(path: &Path) -> Result<Kind> {
    let shown = path.display();
    let file = std::fs::File::open(path).map_err(|e| crate::err!("{shown}: cannot read: {e}"))?;
    let mut zip = zip::ZipArchive::new(std::io::BufReader::new(file))
        .map_err(|e| crate::err!("{shown}: a damaged zip archive ({e}); {ACCEPTED}"))?;
    if zip.index_for_name("SystemStructure.ssd").is_some() {
        return Ok(Kind::Ssp);
    }
    let Some(index) = zip.index_for_name("modelDescription.xml") else {
        bail!(
            "{shown}: a zip archive with neither modelDescription.xml (an FMU) nor SystemStructure.ssd (an SSP) at its root; {ACCEPTED}"
        );
    };
    let mut text = String::new();
    zip.by_index(index)
        .map_err(|e| crate::err!("{shown}: cannot read its modelDescription.xml: {e}"))?
        .read_to_string(&mut text)
        .map_err(|e| crate::err!("{shown}: its modelDescription.xml is not UTF-8 text: {e}"))?;
    let root = xml::parse(&text, &path.join("modelDescription.xml"))?;
    let version = root.attr("fmiVersion").unwrap_or("");
    if !version.starts_with("2.") {
        bail!("{shown}: an FMI {version} FMU; {ACCEPTED}");
    }
    if root.child("CoSimulation").is_none() {
        let what = if root.child("ModelExchange").is_some() {
            "an FMI 2.0 Model Exchange FMU without Co-Simulation"
        } else {
            "an FMI 2.0 FMU with neither Co-Simulation nor Model Exchange"
        };
        bail!("{shown}: {what}; {ACCEPTED}");
    }
    Ok(Kind::Fmu)
}
