//! `cosim`: run, inspect and check SSP systems of FMI 2.0 Co-Simulation FMUs.
use clap::{Parser, Subcommand};
use cosim::error::Result;
use cosim::import::Fmu;
use cosim::input_file::InputFile;
use cosim::master::{Algorithm, Settings};
use cosim::runner::{self, Loaded, Request};
use cosim::system::Override;
use cosim::{ssp, system};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "cosim",
    version,
    about = "Co-simulation master for SSP 1.0 systems of FMI 2.0 Co-Simulation FMUs"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// What `cosim run` and `cosim sweep` share: the system, the experiment, what to record and
/// what to set.
#[derive(clap::Args)]
struct ExperimentArgs {
    /// The system: an .ssp archive, an .ssd file next to its FMUs, or a single .fmu.
    system: PathBuf,
    /// End of the simulation in seconds [default: the SSD's or FMUs' DefaultExperiment].
    #[arg(long, value_name = "T")]
    stop_time: Option<f64>,
    /// Start of the simulation in seconds [default: the SSD's (or the single FMU's)
    /// DefaultExperiment, else 0].
    #[arg(long, value_name = "T")]
    start_time: Option<f64>,
    /// Communication step size in seconds [default: the smallest FMU DefaultExperiment
    /// stepSize, else fmpy's rule: 10^(round(log10(stop - start)) - 3)].
    #[arg(long, value_name = "H")]
    step: Option<f64>,
    /// How components are stepped within a communication step.
    #[arg(long, value_enum, default_value = "jacobi")]
    algorithm: Algorithm,
    /// Variables to record, as Component.variable (a single FMU: its variable names)
    /// [default: every output].
    #[arg(long, value_name = "VAR", num_args = 1..)]
    record: Vec<String>,
    /// Set a variable before initialization: NAME=VALUE, NAME as --record names it; any type
    /// (Real, Integer, Boolean true/false/1/0, String, Enumeration by value or item name).
    /// Parameters, inputs and variables whose start is exact or approx. Repeatable.
    #[arg(long, value_name = "NAME=VALUE")]
    start_value: Vec<String>,
    /// The same as --start-value, for a system's Component.variable.
    #[arg(long, value_name = "Component.var=VALUE")]
    param: Vec<String>,
    /// Time-varying inputs: a CSV in fmpy's layout (`time` then one column per input, named as
    /// --record names variables); continuous Real inputs interpolated linearly, discrete ones
    /// held (see the README).
    #[arg(long, value_name = "FILE.csv")]
    input_file: Option<PathBuf>,
}

impl ExperimentArgs {
    /// The request these arguments make, with `settings` for how to run.
    fn request(&self, settings: Settings) -> Result<Request> {
        Ok(Request {
            start_time: self.start_time,
            stop_time: self.stop_time,
            step: self.step,
            overrides: parse_overrides(&self.param, &self.start_value)?,
            settings: Settings {
                algorithm: self.algorithm,
                record: self.record.clone(),
                input_file: match &self.input_file {
                    Some(p) => Some(InputFile::read_kept(p)?),
                    None => None,
                },
                ..settings
            },
        })
    }
}

/// `cosim run`'s arguments.
#[derive(clap::Args)]
struct RunArgs {
    #[command(flatten)]
    experiment: ExperimentArgs,
    /// Results CSV: `time` then one column per recorded variable, as fmpy writes it.
    #[arg(long, short, value_name = "FILE")]
    output: Option<PathBuf>,
    /// PNG plot of the recorded variables.
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    /// Threads for Jacobi: 0 decides from measured doStep costs, 1 is sequential.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Pass loggingOn=true to the FMUs.
    #[arg(long)]
    fmu_logging: bool,
    /// Print no summary and no progress bar.
    #[arg(long, short)]
    quiet: bool,
}

/// `cosim sweep`'s arguments.
#[derive(clap::Args)]
struct SweepArgs {
    #[command(flatten)]
    experiment: ExperimentArgs,
    /// The points: a CSV whose header names variables (as --start-value names them), one
    /// point per row; every point is one run, the grid's values over --start-value's.
    #[arg(long, value_name = "FILE.csv")]
    grid: PathBuf,
    /// The results: the grid's columns, each recorded variable's final value, `status` ("ok"
    /// or the error) and `wall_time` (s), one row per point.
    #[arg(long, short, value_name = "FILE.csv")]
    output: PathBuf,
    /// Threads, each running one point at a time: 0 is one per core.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Print no summary.
    #[arg(long, short)]
    quiet: bool,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a system (or a single FMU) with a fixed communication step and write the
    /// results.
    Run(Box<RunArgs>),
    /// Run a system once per point of a grid of parameters, on local threads.
    Sweep(Box<SweepArgs>),
    /// Show an FMU's variables, or a system's components, connections and parameters.
    Inspect {
        /// An .fmu, .ssp or .ssd file.
        file: PathBuf,
    },
    /// Check a system's (or a single FMU's) connections, types, causality, units and parameters
    /// from the FMUs' descriptions, and that each FMU has a binary for this platform; no binary
    /// is loaded and nothing runs.
    Check {
        /// The system: an .ssp archive, an .ssd file or a single .fmu.
        system: PathBuf,
    },
    /// Write an FMU of this project's for a model of your own.
    Export {
        #[command(subcommand)]
        what: ExportCommand,
    },
}

#[derive(Subcommand)]
enum ExportCommand {
    /// A MuscleAllocator FMU (three-step muscle force control; static optimization when the model
    /// has no actuators) for an OpenSim .osim model or a model in this project's TOML format.
    Allocator(ExportArgs),
    /// An ArmPlant FMU (forward dynamics of the segment tree moved by Thelen muscles with
    /// compliant tendons and external torques) for an OpenSim .osim model or a model in this
    /// project's TOML format.
    Plant(ExportArgs),
    /// A MuscleController FMU (muscle-level tracking control of the forward-dynamic arm: PD,
    /// inverse dynamics, the three-step allocation, excitations) for the same models, with
    /// inputs named as the plant's outputs.
    Controller(ExportArgs),
}

#[derive(clap::Args)]
struct ExportArgs {
    /// The model: MODEL.osim (OpenSim 4) or MODEL.toml (this project's format).
    #[arg(long, value_name = "MODEL")]
    model: PathBuf,
    /// The FMU to write; its file stem is the modelIdentifier (letters, digits, '_').
    #[arg(long, short, value_name = "FILE.fmu")]
    output: PathBuf,
    /// Coordinates to hold at their default values (no variables for them).
    #[arg(long, value_name = "COORD", num_args = 1..)]
    lock: Vec<String>,
    /// The built model library [default: libmuscle_allocator.so, libarm_plant.so or
    /// libmuscle_controller.so next to cosim].
    #[arg(long, value_name = "LIB.so")]
    library: Option<PathBuf>,
    /// Muscle paths from a surrogate fitted once at export to the exact geometry (interpolated
    /// lengths and moment arms: much faster for OpenSim models with wrapping). The allocator
    /// (OpenSim models only) checks its moment arms at export against the exact paths and
    /// refuses a surrogate off by more than 0.05 mm where the geometry is smooth; muscles whose
    /// grid the fitting budget makes coarse it evaluates on their exact paths (by default; see
    /// --coarse-grids).
    #[arg(long)]
    path_surrogate: bool,
    /// With --path-surrogate: the muscles whose grid the fitting budget makes coarse (MoBL's
    /// ECRL, ECRB, FCU and EDCM) on their exact paths, or interpolated (faster, but off near
    /// their wrap transitions) [default: exact for the allocator, which evaluates its paths once
    /// a doStep; interpolate for the plant and the controller, which evaluate theirs several
    /// times a step].
    #[arg(long, value_enum, value_name = "HOW", requires = "path_surrogate")]
    coarse_grids: Option<CoarseGridsArg>,
}

fn parse_overrides(param: &[String], start_value: &[String]) -> Result<Vec<Override>> {
    let flagged = (param.iter().map(|p| ("--param", p)))
        .chain(start_value.iter().map(|p| ("--start-value", p)));
    flagged
        .map(|(flag, p)| match p.split_once('=') {
            Some((name, value)) if !name.is_empty() => Ok(Override {
                flag: flag.to_string(),
                name: name.to_string(),
                value: value.to_string(),
            }),
            _ => Err(cosim::err!("{flag} {p}: expected NAME=VALUE")),
        })
        .collect()
}

fn run(args: RunArgs) -> Result<()> {
    let path = args.experiment.system.as_path();
    let loaded = Loaded::load(path)?;
    let request = args.experiment.request(Settings {
        output: args.output.clone(),
        keep_results: args.plot.is_some(),
        threads: args.threads,
        fmu_logging: args.fmu_logging,
        progress: !args.quiet,
        ..Settings::default()
    })?;
    let quiet = args.quiet;
    let (_, summary) = runner::run(&loaded, &request, &mut |note| {
        if !quiet || note.starts_with("warning") {
            eprintln!("cosim: {note}");
        }
    })?;
    if let Some(plot_path) = &args.plot {
        let title = format!(
            "{} ({})",
            path.file_name().unwrap_or_default().to_string_lossy(),
            args.experiment.algorithm.name()
        );
        cosim::plot::plot(plot_path, &title, &summary.columns, &summary.results)?;
    }
    if !quiet {
        summary.print(args.output.as_deref());
        if let Some(p) = &args.plot {
            let _ = writeln!(std::io::stdout(), "plot: {}", p.display());
        }
    }
    Ok(())
}

fn sweep(args: SweepArgs) -> Result<()> {
    let (names, points) = cosim::sweep::read_grid(&args.grid)?;
    let request = args.experiment.request(Settings {
        threads: 1,
        ..Settings::default()
    })?;
    // The system is loaded once here, so that a system that cannot run fails in one line.
    let system = &args.experiment.system;
    drop(Loaded::load(system)?);
    let begin = std::time::Instant::now();
    let rows = cosim::sweep::sweep(system, &points, &request, args.threads);
    cosim::sweep::write_csv(&args.output, &names, &points, &rows)?;
    if !args.quiet {
        let failed = rows.iter().filter(|r| r.outcome.is_err()).count();
        println!(
            "{} points in {:.3} s wall ({} failed); results: {}",
            rows.len(),
            begin.elapsed().as_secs_f64(),
            failed,
            args.output.display()
        );
    }
    Ok(())
}

fn inspect_fmu(path: &Path) -> Result<()> {
    let (md, _dir) = Fmu::read_model_description(path)?;
    println!("FMU {}", path.display());
    println!("  model name        {}", md.model_name);
    println!("  model identifier  {}", md.model_identifier);
    println!("  guid              {}", md.guid);
    if let Some(h) = md.default_step_size {
        println!("  default step size {h}");
    }
    if let (Some(a), Some(b)) = (md.default_start_time, md.default_stop_time) {
        println!("  default experiment {a} .. {b} s");
    }
    println!(
        "  {:<28} {:<20} {:<12} {:<10} {:>6} start",
        "variable", "causality", "type", "unit", "vr"
    );
    for v in &md.variables {
        println!(
            "  {:<28} {:<20} {:<12} {:<10} {:>6} {}",
            v.name,
            v.causality.name(),
            if v.is_enumeration() {
                "Enumeration"
            } else {
                v.var_type.name()
            },
            v.unit.as_deref().unwrap_or("-"),
            v.value_reference,
            v.start.as_deref().unwrap_or("-")
        );
    }
    Ok(())
}

fn inspect_system(path: &Path) -> Result<()> {
    let s = ssp::load(path)?;
    println!("system '{}' ({})", s.name, path.display());
    if s.start_time.is_some() || s.stop_time.is_some() {
        println!(
            "  default experiment {} .. {} s",
            s.start_time.map(|t| t.to_string()).unwrap_or("-".into()),
            s.stop_time.map(|t| t.to_string()).unwrap_or("-".into())
        );
    }
    println!("components:");
    for c in &s.components {
        println!("  {:<20} {}", c.name, c.source);
        for k in &c.connectors {
            println!(
                "    connector {:<20} {:<10} {}{}",
                k.name,
                k.kind,
                k.var_type.map(|t| t.name()).unwrap_or("-"),
                k.unit
                    .as_deref()
                    .map(|u| format!(" [{u}]"))
                    .unwrap_or_default()
            );
        }
    }
    println!("connections:");
    for c in &s.connections {
        let transform = match c.transformation {
            Some(t) => format!("  (x {} + {})", t.scale, t.offset),
            None => String::new(),
        };
        println!("  {}{transform}", c.describe());
    }
    println!("parameters:");
    for c in &s.components {
        for p in &c.parameters {
            println!(
                "  {}.{} = {}{}   ({})",
                c.name,
                p.name,
                p.value,
                p.unit
                    .as_deref()
                    .map(|u| format!(" {u}"))
                    .unwrap_or_default(),
                p.origin
            );
        }
    }
    Ok(())
}

fn check(path: &Path) -> Result<()> {
    let structure = ssp::load(path)?;
    let system = system::resolve(&structure, &[])?;
    for c in &system.components {
        c.fmu
            .check_binary()
            .map_err(|e| cosim::err!("component '{}': {}", c.name, e.0))?;
    }
    for w in &system.warnings {
        println!("warning: {w}");
    }
    for w in system
        .unconnected_inputs
        .iter()
        .chain(&system.gauss_seidel_cycles)
    {
        println!("note: {w}");
    }
    for l in &system.links {
        if l.transform != cosim::units::Linear::IDENTITY {
            println!(
                "note: {} converts: target = {} * source + {}",
                l.description, l.transform.scale, l.transform.offset
            );
        }
    }
    let order: Vec<&str> = system
        .gauss_seidel_order
        .iter()
        .map(|&i| system.components[i].name.as_str())
        .collect();
    println!(
        "ok: {} components, {} connections checked; Gauss-Seidel order {}",
        system.components.len(),
        system.links.len(),
        order.join(", ")
    );
    Ok(())
}

fn main() -> ExitCode {
    // A closed pipe (`cosim inspect X.fmu | head`) ends the process quietly, as for other tools,
    // instead of a panic in println!.
    // SAFETY: resetting a signal disposition to its default at start-up, before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => run(*args),
        Command::Sweep(args) => sweep(*args),
        Command::Inspect { file } => match cosim::source::detect(&file) {
            Ok(cosim::source::Kind::Fmu) => inspect_fmu(&file),
            Ok(_) => inspect_system(&file),
            Err(e) => Err(e),
        },
        Command::Check { system } => check(&system),
        Command::Export { what } => {
            let (kind, a) = match what {
                ExportCommand::Allocator(a) => (cosim::export::ExportKind::Allocator, a),
                ExportCommand::Plant(a) => (cosim::export::ExportKind::Plant, a),
                ExportCommand::Controller(a) => (cosim::export::ExportKind::Controller, a),
            };
            let options = cosim::export::ExportOptions {
                locked: &a.lock,
                library: a.library.as_deref(),
                path_surrogate: a.path_surrogate,
                coarse_grids: a.coarse_grids.map(CoarseGridsArg::settings),
            };
            cosim::export::export(kind, &a.model, &a.output, &options)
                .map(|path| println!("{}", path.display()))
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cosim: error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// `--coarse-grids`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum CoarseGridsArg {
    Exact,
    Interpolate,
}

impl CoarseGridsArg {
    fn settings(self) -> export_settings::CoarseGrids {
        match self {
            Self::Exact => export_settings::CoarseGrids::Exact,
            Self::Interpolate => export_settings::CoarseGrids::Interpolate,
        }
    }
}
