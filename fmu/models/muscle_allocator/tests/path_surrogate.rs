//! MuscleAllocator with `path_surrogate` in its settings: refused for a model in this project's
//! TOML format (its paths are analytic) with a message that names the settings file and the
//! flag; for an OpenSim model (arm26, skipped with a message when ../shared is absent) fitted
//! and checked when the packager describes the library (the surrogate and its check written
//! into the staged resources), read back at instantiation without a second fit, and a second
//! check of the surrogate read back within the tolerance where the geometry is smooth; a
//! surrogate so coarse that the check finds no smooth postures is refused, its files not
//! written.

use std::path::{Path, PathBuf};

use export_settings::arm::{
    check_surrogate, checked_surrogate, read_surrogate, ALLOCATOR_SURROGATE, MOMENT_ARM_TOLERANCE,
    SURROGATE_CHECK_FILE,
};
use export_settings::PATH_SURROGATE_FILE;
use fmu::Model;
use muscle_allocator::{ExportSettings, MuscleAllocator, SETTINGS_FILE};
use plant::models::musculoskeletal::Musculoskeletal;
use plant::models::path_surrogate::SurrogateSettings;

fn staged(name: &str, model: &Path, model_file: &str, surrogate: bool) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("allocator_surrogate_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(model, dir.join(model_file)).unwrap();
    let settings = ExportSettings {
        model_identifier: format!("{name}_Allocator"),
        model_file: model_file.into(),
        locked: Vec::new(),
        path_surrogate: surrogate,
        coarse_grids: None,
    };
    std::fs::write(dir.join(SETTINGS_FILE), settings.to_toml()).unwrap();
    dir
}

/// OpenSim's arm26 from ../shared, or `None` with a message when it is absent.
fn arm26_model() -> Option<PathBuf> {
    let arm26 =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../../shared/models/opensim/arm26.osim");
    if !arm26.exists() {
        println!(
            "skipped: {} is absent (../shared is not in this checkout)",
            arm26.display()
        );
        return None;
    }
    Some(arm26)
}

#[test]
fn a_toml_model_refuses_the_surrogate_by_name() {
    let forearm = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../plant/models/forearm.toml");
    let dir = staged("toml", &forearm, "model.toml", true);
    let Err(e) = MuscleAllocator::configure(Some(&dir)) else {
        panic!("a TOML model with path_surrogate was accepted");
    };
    assert!(
        e.contains(SETTINGS_FILE) && e.contains("path_surrogate is for OpenSim models"),
        "{e}"
    );
    assert!(!dir.join(PATH_SURROGATE_FILE).exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn arm26_fits_checks_and_reads_back_its_surrogate() {
    let Some(arm26) = arm26_model() else { return };
    let dir = staged("arm26", &arm26, "model.osim", true);
    // The packager's describe: fits, checks, writes the surrogate and its check.
    MuscleAllocator::configure(Some(&dir)).unwrap();
    let report = std::fs::read_to_string(dir.join(SURROGATE_CHECK_FILE)).unwrap();
    println!("{report}");
    assert!(report.contains("where the geometry is smooth"));
    let surrogate = read_surrogate(&dir.join(PATH_SURROGATE_FILE)).unwrap();
    let body = Musculoskeletal::load(&dir.join("model.osim"), &[]).unwrap();
    let check = check_surrogate(&surrogate, &body, &ALLOCATOR_SURROGATE, 200);
    assert!(check.smooth_pairs > 0 && check.passes(), "{}", check.report);
    assert!(check.smooth.error <= MOMENT_ARM_TOLERANCE);
    // An instance reads the file (no second fit): the same surrogate.
    let modified = std::fs::metadata(dir.join(PATH_SURROGATE_FILE))
        .unwrap()
        .modified()
        .unwrap();
    MuscleAllocator::configure(Some(&dir)).unwrap();
    assert_eq!(
        std::fs::metadata(dir.join(PATH_SURROGATE_FILE))
            .unwrap()
            .modified()
            .unwrap(),
        modified
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_surrogate_too_coarse_for_the_check_is_refused() {
    let Some(arm26) = arm26_model() else { return };
    let dir = staged("arm26_coarse", &arm26, "model.osim", true);
    let settings = ExportSettings::read(&dir.join(SETTINGS_FILE)).unwrap();
    let body = Musculoskeletal::load(&dir.join("model.osim"), &[]).unwrap();
    let coarse = SurrogateSettings {
        spacing: 0.6,
        line_spacing: 0.6,
        max_samples: 25,
        probe_points: 5,
        random_probes: 0,
        threads: 0,
        exact_beyond: None,
    };
    let Err(e) = checked_surrogate(&dir.join(SETTINGS_FILE), &settings, &body, &coarse) else {
        panic!("a surrogate of arm26 on grids of 9 and 5 points passed the check");
    };
    println!("{e}");
    assert!(
        e.contains("does not meet the 0.050 mm moment-arm tolerance"),
        "{e}"
    );
    assert!(!dir.join(PATH_SURROGATE_FILE).exists());
    assert!(!dir.join(SURROGATE_CHECK_FILE).exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_surrogate_with_every_muscle_on_its_exact_path_passes_its_check() {
    let Some(arm26) = arm26_model() else { return };
    let dir = staged("arm26_exact", &arm26, "model.osim", true);
    let settings = ExportSettings::read(&dir.join(SETTINGS_FILE)).unwrap();
    let body = Musculoskeletal::load(&dir.join("model.osim"), &[]).unwrap();
    // A budget of 5 postures widens every grid of arm26's (each over one coordinate).
    let fit = SurrogateSettings {
        max_samples: 5,
        random_probes: 0,
        exact_beyond: Some(1.0),
        ..ALLOCATOR_SURROGATE
    };
    let surrogate = checked_surrogate(&dir.join(SETTINGS_FILE), &settings, &body, &fit)
        .unwrap()
        .unwrap();
    assert_eq!(surrogate.exact_muscles().len(), body.muscle_names().len());
    let report = std::fs::read_to_string(dir.join(SURROGATE_CHECK_FILE)).unwrap();
    println!("{report}");
    assert!(
        report.contains("where the geometry is smooth (0 muscle postures"),
        "{report}"
    );
    assert!(
        report.trim_end().ends_with(&body.muscle_names().join(", ")),
        "{report}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
