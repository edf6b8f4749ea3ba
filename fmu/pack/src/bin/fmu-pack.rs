//! `fmu-pack --output DIR LIB.so...`: packs built model libraries into FMUs.
use clap::Parser;
use std::path::PathBuf;

/// Packs model libraries built with `export_fmu!` into `DIR/<ModelIdentifier>.fmu`.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    /// Directory the FMUs are written to.
    #[arg(long, default_value = "target/fmu")]
    output: PathBuf,
    /// Extra files for `resources/` of every FMU packed in this call.
    #[arg(long = "resource", value_name = "FILE")]
    resources: Vec<PathBuf>,
    /// The built libraries (`target/release/lib<crate>.so`).
    #[arg(required = true)]
    libraries: Vec<PathBuf>,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let mut resources = Vec::new();
    for path in &args.resources {
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
        match (name, std::fs::read(path)) {
            (Some(name), Ok(bytes)) => resources.push((name, bytes)),
            (_, Err(e)) => {
                eprintln!("fmu-pack: {}: {e}", path.display());
                return std::process::ExitCode::FAILURE;
            }
            (None, _) => {
                eprintln!("fmu-pack: {}: not a file", path.display());
                return std::process::ExitCode::FAILURE;
            }
        }
    }
    for library in &args.libraries {
        match fmu_pack::package(library, &args.output, &resources) {
            Ok(path) => println!("{}", path.display()),
            Err(e) => {
                eprintln!("fmu-pack: {e}");
                return std::process::ExitCode::FAILURE;
            }
        }
    }
    std::process::ExitCode::SUCCESS
}
