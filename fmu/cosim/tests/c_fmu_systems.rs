//! End-to-end runs of the library on the C test FMU (tests/c_fmu), compiled here with gcc.
use cosim::master::{self, Algorithm, RunOptions, Settings};
use cosim::{ssp, system};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

fn c_fmu_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/c_fmu")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cosim-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("resources")).unwrap();
    dir
}

/// Builds the C FMU as `<dir>/resources/<id>.fmu` with input u starting at `u_start`.
fn build_c_fmu(dir: &Path, id: &str, u_start: f64) -> PathBuf {
    let library = dir.join(format!("{id}.so"));
    let status = Command::new("gcc")
        .args(["-shared", "-fPIC", "-O2", "-fvisibility=hidden"])
        .arg(format!("-DU_START={u_start:?}"))
        .arg(format!("-DFMU_GUID=\"{{cosim-test-{id}}}\""))
        .arg("-o")
        .arg(&library)
        .arg(c_fmu_dir().join("integrator.c"))
        .status()
        .expect("gcc is needed to build the C test FMU");
    assert!(status.success(), "gcc failed");
    let description = std::fs::read_to_string(c_fmu_dir().join("modelDescription.xml.in"))
        .unwrap()
        .replace("@MODEL_IDENTIFIER@", id)
        .replace("@GUID@", &format!("{{cosim-test-{id}}}"))
        .replace("@U_UNIT@", "m")
        .replace("@U_START@", &format!("{u_start:?}"))
        .replace("@Y_UNIT@", "m")
        .replace("@Y_DEPENDENCIES@", "");
    let path = dir.join("resources").join(format!("{id}.fmu"));
    let mut zip = zip::ZipWriter::new(std::fs::File::create(&path).unwrap());
    let options = zip::write::SimpleFileOptions::default();
    zip.start_file("modelDescription.xml", options).unwrap();
    zip.write_all(description.as_bytes()).unwrap();
    zip.start_file(format!("binaries/linux64/{id}.so"), options)
        .unwrap();
    zip.write_all(&std::fs::read(&library).unwrap()).unwrap();
    zip.finish().unwrap();
    path
}

const SSD_HEAD: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
  xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
  xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="t">
  <ssd:System name="t">
    <ssd:Elements>
      <ssd:Component name="driver" source="resources/Driver.fmu"/>
      <ssd:Component name="b" source="resources/Plain.fmu">
        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>
          <ssv:ParameterSet version="1.0" name="p"><ssv:Parameters>
            <ssv:Parameter name="fail_time"><ssv:Real value="FAIL_TIME"/></ssv:Parameter>
          </ssv:Parameters></ssv:ParameterSet>
        </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="driver" startConnector="y" endElement="b" endConnector="u"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="1"/>
</ssd:SystemStructureDescription>
"#;

fn two_component_system(name: &str, fail_time: f64) -> PathBuf {
    let dir = scratch(name);
    build_c_fmu(&dir, "Driver", 1.0);
    build_c_fmu(&dir, "Plain", 0.0);
    let ssd = dir.join("SystemStructure.ssd");
    std::fs::write(
        &ssd,
        SSD_HEAD.replace("FAIL_TIME", &format!("{fail_time:?}")),
    )
    .unwrap();
    ssd
}

fn options(algorithm: Algorithm, output: Option<PathBuf>) -> RunOptions {
    RunOptions {
        start_time: 0.0,
        stop_time: 1.0,
        step_size: 0.01,
        settings: Settings {
            algorithm,
            record: vec!["driver.y".into(), "b.y".into()],
            output,
            keep_results: true,
            threads: 1,
            ..Settings::default()
        },
    }
}

#[test]
fn jacobi_and_gauss_seidel_match_the_closed_form() {
    let ssd = two_component_system("closed-form", 1e300);
    let structure = ssp::load(&ssd).unwrap();
    let sys = system::resolve(&structure, &[]).unwrap();
    assert_eq!(sys.gauss_seidel_order, vec![0, 1]);
    let (h, n) = (0.01f64, 100.0f64);
    // driver.y(t) = t; b integrates the driver's output held over each step.
    for (algorithm, expected) in [
        (Algorithm::Jacobi, h * h * n * (n - 1.0) / 2.0),
        (Algorithm::GaussSeidel, h * h * n * (n + 1.0) / 2.0),
    ] {
        let summary = master::run(&sys, &options(algorithm, None)).unwrap();
        assert_eq!(summary.steps, 100);
        let b = summary.results[2].last().copied().unwrap();
        assert!(
            (b - expected).abs() < 1e-12,
            "{algorithm:?}: {b} vs {expected}"
        );
        assert!((summary.results[1][100] - 1.0).abs() < 1e-12);
    }
}

#[test]
fn failing_fmu_names_component_time_status_and_log_and_keeps_rows() {
    let ssd = two_component_system("failure", 0.5);
    let csv = ssd.parent().unwrap().join("r.csv");
    let structure = ssp::load(&ssd).unwrap();
    let sys = system::resolve(&structure, &[]).unwrap();
    let err = master::run(&sys, &options(Algorithm::Jacobi, Some(csv.clone())))
        .err()
        .expect("the run must fail");
    let text = err.to_string();
    for part in [
        "component 'b'",
        "t=0.5",
        "fmi2DoStep returned fmi2Error",
        "failing on purpose in the step from t=0.5",
    ] {
        assert!(text.contains(part), "{part:?} not in {text:?}");
    }
    let rows = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = rows.lines().collect();
    assert_eq!(lines[0], "\"time\",\"driver.y\",\"b.y\"");
    assert_eq!(lines.len(), 1 + 51, "t = 0 .. 0.5 in steps of 0.01");
    assert!(lines[51].starts_with("0.5,"), "{}", lines[51]);
}

#[test]
fn unknown_connector_is_one_line_naming_file_and_connection() {
    let ssd = two_component_system("connector", 1e300);
    let text = std::fs::read_to_string(&ssd)
        .unwrap()
        .replace("endConnector=\"u\"", "endConnector=\"nope\"");
    std::fs::write(&ssd, text).unwrap();
    let structure = ssp::load(&ssd).unwrap();
    let err = system::resolve(&structure, &[]).err().expect("must fail");
    let text = err.to_string();
    assert!(!text.contains('\n'));
    assert!(text.contains("SystemStructure.ssd:17"), "{text}");
    assert!(text.contains("driver.y -> b.nope") && text.contains("has no variable 'nope'"));
}
