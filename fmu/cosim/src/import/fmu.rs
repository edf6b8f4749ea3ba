//! An FMU: unzipped, its model description parsed, and its binary opened on first use (so that
//! reading and checking a system loads no binary), with the FMI 2.0 functions cosim calls.
use super::archive::{unzip, TempDir};
use crate::error::{Error, Result};
use crate::model_description::{self, ModelDescription};
use fmu_types::fmi2::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Opens an FMU's shared library. On Unix every symbol is bound when it is loaded (RTLD_NOW):
/// with lazy binding the first calls of each function in the step loop went through the
/// dynamic linker, and an FMU with an unresolvable symbol failed mid-run instead of at load.
///
/// # Safety
/// Loading runs the library's initialisers.
unsafe fn open_library(path: &Path) -> std::result::Result<libloading::Library, libloading::Error> {
    #[cfg(unix)]
    {
        use libloading::os::unix::{Library, RTLD_LOCAL, RTLD_NOW};
        // SAFETY: as for the caller.
        unsafe { Library::open(Some(path), RTLD_NOW | RTLD_LOCAL) }.map(Into::into)
    }
    #[cfg(not(unix))]
    {
        // SAFETY: as for the caller.
        unsafe { libloading::Library::new(path) }
    }
}

pub(super) type InstantiateFn = unsafe extern "C" fn(
    fmi2String,
    fmi2Type,
    fmi2String,
    fmi2String,
    *const fmi2CallbackFunctions,
    fmi2Boolean,
    fmi2Boolean,
) -> fmi2Component;
pub(super) type FreeInstanceFn = unsafe extern "C" fn(fmi2Component);
pub(super) type SetupExperimentFn = unsafe extern "C" fn(
    fmi2Component,
    fmi2Boolean,
    fmi2Real,
    fmi2Real,
    fmi2Boolean,
    fmi2Real,
) -> fmi2Status;
pub(super) type ComponentFn = unsafe extern "C" fn(fmi2Component) -> fmi2Status;
pub(super) type GetFn<T> =
    unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *mut T) -> fmi2Status;
pub(super) type SetFn<T> =
    unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *const T) -> fmi2Status;
pub(super) type DoStepFn =
    unsafe extern "C" fn(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean) -> fmi2Status;
pub(super) type StatusFn<T> =
    unsafe extern "C" fn(fmi2Component, fmi2StatusKind, *mut T) -> fmi2Status;

/// The FMI 2.0 functions cosim calls, resolved once from the shared library.
#[derive(Clone, Copy)]
pub(super) struct Api {
    pub(super) instantiate: InstantiateFn,
    pub(super) free_instance: FreeInstanceFn,
    pub(super) setup_experiment: SetupExperimentFn,
    pub(super) enter_initialization_mode: ComponentFn,
    pub(super) exit_initialization_mode: ComponentFn,
    pub(super) terminate: ComponentFn,
    pub(super) get_real: GetFn<fmi2Real>,
    pub(super) get_integer: GetFn<fmi2Integer>,
    pub(super) get_boolean: GetFn<fmi2Boolean>,
    pub(super) get_string: GetFn<fmi2String>,
    pub(super) set_real: SetFn<fmi2Real>,
    pub(super) set_integer: SetFn<fmi2Integer>,
    pub(super) set_boolean: SetFn<fmi2Boolean>,
    pub(super) set_string: SetFn<fmi2String>,
    pub(super) do_step: DoStepFn,
    /// Optional: asked only after an fmi2Discard, whether the FMU wants to end the run.
    pub(super) get_boolean_status: Option<StatusFn<fmi2Boolean>>,
    pub(super) get_real_status: Option<StatusFn<fmi2Real>>,
}

/// The opened binary: the library and the functions taken from it.
struct Binary {
    api: Api,
    _library: libloading::Library,
}

/// An unzipped FMU; instances keep it alive through an `Arc`.
pub struct Fmu {
    pub path: PathBuf,
    pub model_description: ModelDescription,
    // Field order matters: the library is closed before its directory is removed.
    binary: OnceLock<std::result::Result<Binary, Error>>,
    pub dir: TempDir,
}

impl Fmu {
    /// Reads only the model description of an FMU archive (no binary is loaded).
    pub fn read_model_description(path: &Path) -> Result<(ModelDescription, TempDir)> {
        if !path.is_file() {
            bail!("{}: FMU file not found", path.display());
        }
        let dir = unzip(path, "FMU")?;
        let md_path = dir.path.join("modelDescription.xml");
        if !md_path.is_file() {
            bail!(
                "{}: the archive has no modelDescription.xml",
                path.display()
            );
        }
        let md = model_description::parse(&md_path).map_err(|e| {
            Error(e.0.replace(
                &md_path.display().to_string(),
                &format!("{}/modelDescription.xml", path.display()),
            ))
        })?;
        Ok((md, dir))
    }

    /// Unzips the FMU and reads its description; its binary is opened when first needed.
    pub fn open(path: &Path) -> Result<Fmu> {
        let (model_description, dir) = Fmu::read_model_description(path)?;
        Ok(Fmu {
            path: path.to_path_buf(),
            model_description,
            binary: OnceLock::new(),
            dir,
        })
    }

    /// Unzips the FMU and opens its binary now.
    pub fn load(path: &Path) -> Result<Fmu> {
        let fmu = Fmu::open(path)?;
        fmu.api()?;
        Ok(fmu)
    }

    /// The functions of the binary, opened on the first call.
    pub(super) fn api(&self) -> Result<Api> {
        match self.binary.get_or_init(|| self.open_binary()) {
            Ok(binary) => Ok(binary.api),
            Err(e) => Err(e.clone()),
        }
    }

    /// The binary for this platform, `binaries/<platform>/<modelIdentifier>.<extension>`
    /// (`binaries/linux64/<modelIdentifier>.so` here).
    pub fn binary_path(&self) -> PathBuf {
        let id = &self.model_description.model_identifier;
        let file = format!("{id}.{LIBRARY_EXTENSION}");
        (self.dir.path.join("binaries").join(PLATFORM_FOLDER)).join(file)
    }

    /// Whether the binary for this platform is in the FMU (without opening it).
    pub fn check_binary(&self) -> Result<()> {
        let (path, id) = (&self.path, &self.model_description.model_identifier);
        if !self.binary_path().is_file() {
            let mut found: Vec<String> = Vec::new();
            if let Ok(platforms) = std::fs::read_dir(self.dir.path.join("binaries")) {
                for platform in platforms.flatten() {
                    if let Ok(files) = std::fs::read_dir(platform.path()) {
                        for f in files.flatten() {
                            found.push(format!(
                                "binaries/{}/{}",
                                platform.file_name().to_string_lossy(),
                                f.file_name().to_string_lossy()
                            ));
                        }
                    }
                }
            }
            bail!(
                "{}: no binaries/{PLATFORM_FOLDER}/{id}.{LIBRARY_EXTENSION} in the FMU (it has: {})",
                path.display(),
                if found.is_empty() {
                    "no binaries".to_string()
                } else {
                    found.join(", ")
                }
            );
        }
        Ok(())
    }

    fn open_binary(&self) -> Result<Binary> {
        self.check_binary()?;
        let (path, id) = (&self.path, &self.model_description.model_identifier);
        let library_path = self.binary_path();
        // SAFETY: loading an FMU runs its initialisers; that is what importing an FMU means.
        let library = unsafe { open_library(&library_path) }
            .map_err(|e| crate::err!("{}: cannot load {id}.so: {e}", path.display()))?;
        macro_rules! symbol {
            ($name:literal, $ty:ty) => {{
                // SAFETY: $ty is the FMI 2.0 signature of this symbol.
                let s = unsafe { library.get::<$ty>(concat!($name, "\0").as_bytes()) }.map_err(
                    |_| {
                        crate::err!(
                            "{}: {id}.so does not export {} (required by FMI 2.0)",
                            path.display(),
                            $name
                        )
                    },
                )?;
                *s
            }};
        }
        let api = Api {
            instantiate: symbol!("fmi2Instantiate", InstantiateFn),
            free_instance: symbol!("fmi2FreeInstance", FreeInstanceFn),
            setup_experiment: symbol!("fmi2SetupExperiment", SetupExperimentFn),
            enter_initialization_mode: symbol!("fmi2EnterInitializationMode", ComponentFn),
            exit_initialization_mode: symbol!("fmi2ExitInitializationMode", ComponentFn),
            terminate: symbol!("fmi2Terminate", ComponentFn),
            get_real: symbol!("fmi2GetReal", GetFn<fmi2Real>),
            get_integer: symbol!("fmi2GetInteger", GetFn<fmi2Integer>),
            get_boolean: symbol!("fmi2GetBoolean", GetFn<fmi2Boolean>),
            get_string: symbol!("fmi2GetString", GetFn<fmi2String>),
            set_real: symbol!("fmi2SetReal", SetFn<fmi2Real>),
            set_integer: symbol!("fmi2SetInteger", SetFn<fmi2Integer>),
            set_boolean: symbol!("fmi2SetBoolean", SetFn<fmi2Boolean>),
            set_string: symbol!("fmi2SetString", SetFn<fmi2String>),
            do_step: symbol!("fmi2DoStep", DoStepFn),
            // SAFETY: the FMI 2.0 signatures of these symbols.
            get_boolean_status: unsafe {
                library.get::<StatusFn<fmi2Boolean>>(b"fmi2GetBooleanStatus\0")
            }
            .ok()
            .map(|s| *s),
            // SAFETY: as above.
            get_real_status: unsafe { library.get::<StatusFn<fmi2Real>>(b"fmi2GetRealStatus\0") }
                .ok()
                .map(|s| *s),
        };
        Ok(Binary {
            api,
            _library: library,
        })
    }
}
