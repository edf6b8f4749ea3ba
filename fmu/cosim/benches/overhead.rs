//! Master overhead benchmark (not a test): for FMUs whose doStep costs microseconds (e.g.
//! ElbowPlant), compares cosim's wall time per macro step with the sum of the FMUs' own doStep
//! times measured by calling them directly in a bare loop.
//!
//! `cargo bench -p cosim --bench overhead -- [--steps N] FMU...`
//! (default: every target/fmu/*.fmu). Each FMU runs as one component with its start inputs, so
//! the direct loop and cosim ask the FMUs for the same work; cosim also reads and records every
//! output to a CSV, as a real run does.
use cosim::import::{Fmu, FmuInstance};
use cosim::master::{self, RunOptions, Settings};
use cosim::{ssp, system};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// A bare loop of doStep calls (and, when `read` is non-empty, one batched fmi2GetReal of those
/// value references after each step, as any master must do to record them).
fn direct_time(fmu: &Path, steps: u64, h: f64, read: &[u32]) -> Duration {
    let fmu = Arc::new(Fmu::load(fmu).unwrap_or_else(|e| panic!("{e}")));
    let mut values = vec![0.0; read.len()];
    let mut instance = FmuInstance::new(fmu, "direct", false).unwrap_or_else(|e| panic!("{e}"));
    let stop = steps as f64 * h;
    instance
        .setup_experiment(0.0, Some(stop))
        .map_err(|e| e.describe())
        .unwrap();
    instance
        .enter_initialization_mode()
        .map_err(|e| e.describe())
        .unwrap();
    instance
        .exit_initialization_mode()
        .map_err(|e| e.describe())
        .unwrap();
    let begin = Instant::now();
    for k in 0..steps {
        instance
            .do_step(k as f64 * h, h)
            .map_err(|e| e.describe())
            .unwrap();
        instance
            .get_real(read, &mut values)
            .map_err(|e| e.describe())
            .unwrap();
    }
    std::hint::black_box(&values);
    begin.elapsed()
}

fn write_ssd(dir: &Path, fmus: &[PathBuf]) -> PathBuf {
    let mut elements = String::new();
    for (i, f) in fmus.iter().enumerate() {
        let absolute = f.canonicalize().unwrap();
        elements.push_str(&format!(
            "      <ssd:Component name=\"m{i}\" source=\"{}\"/>\n",
            absolute.display()
        ));
    }
    let text = format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" version="1.0" name="bench">
  <ssd:System name="bench">
    <ssd:Elements>
{elements}    </ssd:Elements>
  </ssd:System>
</ssd:SystemStructureDescription>
"#
    );
    let path = dir.join("SystemStructure.ssd");
    std::fs::write(&path, text).unwrap();
    path
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn main() {
    let mut steps: u64 = 2000;
    let mut fmus: Vec<PathBuf> = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--steps" => steps = args.next().and_then(|s| s.parse().ok()).expect("--steps N"),
            "--bench" => {} // passed by `cargo bench`
            other => {
                // `cargo bench` runs in fmu/cosim: also try paths relative to the workspace root.
                let root = Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("../..")
                    .join(other);
                let path = if Path::new(other).exists() {
                    PathBuf::from(other)
                } else {
                    root
                };
                if !path.exists() {
                    eprintln!("overhead bench: {other}: no such FMU");
                    std::process::exit(2);
                }
                fmus.push(path)
            }
        }
    }
    if fmus.is_empty() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/fmu");
        if let Ok(entries) = std::fs::read_dir(&dir) {
            fmus = entries
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|e| e == "fmu"))
                .collect();
            fmus.sort();
        }
    }
    if fmus.is_empty() {
        eprintln!("overhead bench: no FMUs given and none in target/fmu (run `make fmus`)");
        return;
    }
    let h = 1e-3;
    let dir = std::env::temp_dir().join(format!("cosim-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    println!("master overhead, {steps} macro steps of 1 ms, median of 3 runs");
    for fmu in &fmus {
        let ssd = write_ssd(&dir, std::slice::from_ref(fmu));
        let structure = ssp::load(&ssd).unwrap_or_else(|e| panic!("{e}"));
        let sys = system::resolve(&structure, &[]).unwrap_or_else(|e| panic!("{e}"));
        let outputs: Vec<cosim::model_description::ScalarVariable> = sys.components[0]
            .model()
            .variables
            .iter()
            .filter(|v| {
                v.causality == cosim::model_description::Causality::Output
                    && v.var_type == cosim::model_description::VarType::Real
            })
            .cloned()
            .collect();
        let name = fmu.file_name().unwrap().to_string_lossy().into_owned();
        let per = |d: Duration| d.as_secs_f64() * 1e6 / steps as f64;
        let direct_step_only = median((0..3).map(|_| direct_time(fmu, steps, h, &[])).collect());
        // Recording one output, then every Real output: the direct loop reads the same values.
        for recorded in [
            outputs.iter().take(1).cloned().collect::<Vec<_>>(),
            outputs.clone(),
        ] {
            let vrs: Vec<u32> = recorded.iter().map(|v| v.value_reference).collect();
            let direct = median((0..3).map(|_| direct_time(fmu, steps, h, &vrs)).collect());
            let options = RunOptions {
                start_time: 0.0,
                stop_time: steps as f64 * h,
                step_size: h,
                settings: Settings {
                    record: recorded.iter().map(|v| format!("m0.{}", v.name)).collect(),
                    output: Some(dir.join("results.csv")),
                    threads: 1,
                    ..Settings::default()
                },
            };
            let cosim = median(
                (0..3)
                    .map(|_| {
                        master::run(&sys, &options)
                            .unwrap_or_else(|e| panic!("{e}"))
                            .loop_wall
                    })
                    .collect(),
            );
            println!(
                "  {name:<18} {:>2} outputs to CSV: doStep {:>8.3} us/step, doStep+GetReal {:>8.3}, cosim {:>8.3}; overhead {:>+6.2} % over doStep+GetReal, {:>+6.2} % over doStep",
                recorded.len(),
                per(direct_step_only),
                per(direct),
                per(cosim),
                100.0 * (cosim.as_secs_f64() / direct.as_secs_f64() - 1.0),
                100.0 * (cosim.as_secs_f64() / direct_step_only.as_secs_f64() - 1.0),
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
