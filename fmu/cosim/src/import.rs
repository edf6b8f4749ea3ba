//! Loading FMI 2.0 Co-Simulation FMUs: unzip, parse the model description, dlopen the binary,
//! and call it through a thin, status-checked wrapper.
use crate::error::{Error, Result};
use crate::model_description::{self, ModelDescription};
use fmu::ffi::*;
use std::collections::VecDeque;
use std::ffi::{c_char, c_void, CStr, CString};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// One batched fmi2Get*/fmi2Set* call. The length check keeps the safe signature sound: the FMU
/// reads or writes `vrs.len()` values.
macro_rules! transfer {
    ($name:ident, $api:ident, $function:literal, $t:ty, $values:ty, $ptr:ident) => {
        #[inline]
        pub fn $name(
            &mut self,
            vrs: &[u32],
            values: $values,
        ) -> std::result::Result<(), CallError> {
            assert_eq!(
                vrs.len(),
                values.len(),
                "{}: value references and values differ in length",
                $function
            );
            if vrs.is_empty() {
                return Ok(());
            }
            // SAFETY: both slices have vrs.len() elements (checked above).
            let status = unsafe {
                (self.fmu.api.$api)(self.component, vrs.as_ptr(), vrs.len(), values.$ptr())
            };
            self.check($function, status)
        }
    };
}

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

type InstantiateFn = unsafe extern "C" fn(
    fmi2String,
    fmi2Type,
    fmi2String,
    fmi2String,
    *const fmi2CallbackFunctions,
    fmi2Boolean,
    fmi2Boolean,
) -> fmi2Component;
type FreeInstanceFn = unsafe extern "C" fn(fmi2Component);
type SetupExperimentFn = unsafe extern "C" fn(
    fmi2Component,
    fmi2Boolean,
    fmi2Real,
    fmi2Real,
    fmi2Boolean,
    fmi2Real,
) -> fmi2Status;
type ComponentFn = unsafe extern "C" fn(fmi2Component) -> fmi2Status;
type GetFn<T> =
    unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *mut T) -> fmi2Status;
type SetFn<T> =
    unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *const T) -> fmi2Status;
type DoStepFn = unsafe extern "C" fn(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean) -> fmi2Status;
type StatusFn<T> = unsafe extern "C" fn(fmi2Component, fmi2StatusKind, *mut T) -> fmi2Status;

/// The FMI 2.0 functions cosim calls, resolved once from the shared library.
#[derive(Clone, Copy)]
struct Api {
    instantiate: InstantiateFn,
    free_instance: FreeInstanceFn,
    setup_experiment: SetupExperimentFn,
    enter_initialization_mode: ComponentFn,
    exit_initialization_mode: ComponentFn,
    terminate: ComponentFn,
    get_real: GetFn<fmi2Real>,
    get_integer: GetFn<fmi2Integer>,
    get_boolean: GetFn<fmi2Boolean>,
    get_string: GetFn<fmi2String>,
    set_real: SetFn<fmi2Real>,
    set_integer: SetFn<fmi2Integer>,
    set_boolean: SetFn<fmi2Boolean>,
    set_string: SetFn<fmi2String>,
    do_step: DoStepFn,
    /// Optional: asked only after an fmi2Discard, whether the FMU wants to end the run.
    get_boolean_status: Option<StatusFn<fmi2Boolean>>,
    get_real_status: Option<StatusFn<fmi2Real>>,
}

/// An unzipped FMU with its binary loaded; instances keep it alive through an `Arc`.
pub struct Fmu {
    pub path: PathBuf,
    pub model_description: ModelDescription,
    api: Api,
    // Field order matters: the library is closed before its directory is removed.
    _library: libloading::Library,
    pub dir: TempDir,
}

fn file_uri(path: &Path) -> String {
    let mut uri = String::from("file://");
    for byte in path.to_string_lossy().bytes() {
        if byte.is_ascii_alphanumeric() || b"/-._~".contains(&byte) {
            uri.push(byte as char);
        } else {
            uri.push_str(&format!("%{byte:02X}"));
        }
    }
    uri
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

    pub fn load(path: &Path) -> Result<Fmu> {
        let (model_description, dir) = Fmu::read_model_description(path)?;
        let id = &model_description.model_identifier;
        let library_path = dir
            .path
            .join("binaries")
            .join("linux64")
            .join(format!("{id}.so"));
        if !library_path.is_file() {
            let mut found: Vec<String> = Vec::new();
            if let Ok(platforms) = std::fs::read_dir(dir.path.join("binaries")) {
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
                "{}: no binaries/linux64/{id}.so in the FMU (it has: {})",
                path.display(),
                if found.is_empty() {
                    "no binaries".to_string()
                } else {
                    found.join(", ")
                }
            );
        }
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
        Ok(Fmu {
            path: path.to_path_buf(),
            model_description,
            api,
            _library: library,
            dir,
        })
    }
}

/// One message an FMU logged.
#[derive(Debug, Clone)]
pub struct LogMessage {
    pub status: fmi2Status,
    pub category: String,
    pub message: String,
}

/// Where an instance's logger callback writes; its address is the componentEnvironment.
pub struct LogSink {
    pub component_name: String,
    messages: Mutex<VecDeque<LogMessage>>,
}

const KEPT_LOG_MESSAGES: usize = 32;

impl LogSink {
    fn push(&self, message: LogMessage) {
        if message.status == fmi2Warning {
            eprintln!(
                "cosim: warning: component '{}' logged [{}] {}",
                self.component_name, message.category, message.message
            );
        }
        let mut messages = self.messages.lock().unwrap_or_else(|p| p.into_inner());
        if messages.len() == KEPT_LOG_MESSAGES {
            messages.pop_front();
        }
        messages.push_back(message);
    }

    /// The messages logged so far, oldest first, and forgets them.
    pub fn take(&self) -> Vec<LogMessage> {
        let mut messages = self.messages.lock().unwrap_or_else(|p| p.into_inner());
        messages.drain(..).collect()
    }
}

extern "C" {
    // csrc/logger.c: formats the printf-style message and calls cosim_log_message.
    fn cosim_fmi2_logger(
        environment: fmi2ComponentEnvironment,
        instance_name: fmi2String,
        status: fmi2Status,
        category: fmi2String,
        message: fmi2String,
        ...
    );
    fn calloc(count: usize, size: usize) -> *mut c_void;
    fn free(pointer: *mut c_void);
}

unsafe extern "C" fn allocate_memory(count: usize, size: usize) -> *mut c_void {
    calloc(count, size)
}

unsafe extern "C" fn free_memory(pointer: *mut c_void) {
    free(pointer)
}

fn c_text(text: *const c_char) -> String {
    if text.is_null() {
        String::new()
    } else {
        // SAFETY: FMUs pass NUL-terminated strings.
        unsafe { CStr::from_ptr(text) }
            .to_string_lossy()
            .into_owned()
    }
}

/// Called by csrc/logger.c with the formatted message.
#[no_mangle]
pub extern "C" fn cosim_log_message(
    environment: *mut c_void,
    instance_name: *const c_char,
    status: fmi2Status,
    category: *const c_char,
    message: *const c_char,
) {
    // A panic must not unwind into the FMU's C code.
    let _ = std::panic::catch_unwind(|| {
        let message = LogMessage {
            status,
            category: c_text(category),
            message: c_text(message),
        };
        if environment.is_null() {
            eprintln!(
                "cosim: FMU instance '{}' logged [{}] {}",
                c_text(instance_name),
                message.category,
                message.message
            );
        } else {
            // SAFETY: cosim passes a LogSink that outlives the instance as componentEnvironment.
            let sink = unsafe { &*(environment as *const LogSink) };
            sink.push(message);
        }
    });
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Health {
    Instantiated,
    Initialized,
    /// After fmi2Error only fmi2FreeInstance may be called.
    Errored,
    /// After fmi2Fatal nothing may be called.
    Dead,
}

/// A failed FMI call: which function, the status, and what the FMU logged.
#[derive(Debug, Clone)]
pub struct CallError {
    pub function: &'static str,
    pub status: fmi2Status,
    pub log: Vec<LogMessage>,
}

impl CallError {
    pub fn describe(&self) -> String {
        let mut text = format!("{} returned {}", self.function, status_name(self.status));
        let logged: Vec<String> = self
            .log
            .iter()
            .filter(|m| !m.message.is_empty())
            .map(|m| m.message.trim().to_string())
            .collect();
        if logged.is_empty() {
            text.push_str(" (the FMU logged nothing)");
        } else {
            text.push_str(&format!("; the FMU logged: {}", logged.join(" | ")));
        }
        text
    }
}

/// An instance of an FMU. Calls on one instance are never made from two threads at once.
pub struct Instance {
    fmu: Arc<Fmu>,
    component: fmi2Component,
    health: Health,
    pub name: String,
    log: Box<LogSink>,
    _callbacks: Box<fmi2CallbackFunctions>,
}

// SAFETY: an FMI 2.0 instance may be used from any thread as long as calls are not concurrent;
// `&mut self` on every call guarantees that.
unsafe impl Send for Instance {}

impl Instance {
    pub fn new(fmu: Arc<Fmu>, name: &str, logging_on: bool) -> Result<Instance> {
        let log = Box::new(LogSink {
            component_name: name.to_string(),
            messages: Mutex::new(VecDeque::new()),
        });
        let callbacks = Box::new(fmi2CallbackFunctions {
            logger: Some(cosim_fmi2_logger),
            allocateMemory: Some(allocate_memory),
            freeMemory: Some(free_memory),
            stepFinished: None,
            componentEnvironment: &*log as *const LogSink as *mut c_void,
        });
        let c_name = CString::new(name)
            .map_err(|_| crate::err!("component name '{name}' contains a NUL byte"))?;
        let guid = CString::new(fmu.model_description.guid.as_str())
            .map_err(|_| crate::err!("{}: guid contains a NUL byte", fmu.path.display()))?;
        let resources = CString::new(file_uri(&fmu.dir.path.join("resources")))
            .map_err(|_| crate::err!("temp path contains a NUL byte"))?;
        // SAFETY: valid NUL-terminated strings; the callbacks box outlives the instance.
        let component = unsafe {
            (fmu.api.instantiate)(
                c_name.as_ptr(),
                fmi2CoSimulation,
                guid.as_ptr(),
                resources.as_ptr(),
                &*callbacks,
                fmi2False,
                if logging_on { fmi2True } else { fmi2False },
            )
        };
        if component.is_null() {
            let logged: Vec<String> = log.take().into_iter().map(|m| m.message).collect();
            bail!(
                "component '{name}' ({}): fmi2Instantiate failed{}",
                fmu.path.display(),
                if logged.is_empty() {
                    String::new()
                } else {
                    format!("; the FMU logged: {}", logged.join(" | "))
                }
            );
        }
        Ok(Instance {
            fmu,
            component,
            health: Health::Instantiated,
            name: name.to_string(),
            log,
            _callbacks: callbacks,
        })
    }

    pub fn fmu(&self) -> &Fmu {
        &self.fmu
    }

    /// Messages the FMU logged since the last call, oldest first.
    pub fn take_log(&self) -> Vec<LogMessage> {
        self.log.take()
    }

    #[inline]
    fn check(
        &mut self,
        function: &'static str,
        status: fmi2Status,
    ) -> std::result::Result<(), CallError> {
        if status == fmi2OK || status == fmi2Warning {
            return Ok(());
        }
        if status == fmi2Fatal {
            self.health = Health::Dead;
        } else if status == fmi2Error {
            self.health = Health::Errored;
        }
        Err(CallError {
            function,
            status,
            log: self.log.take(),
        })
    }

    pub fn setup_experiment(
        &mut self,
        start: f64,
        stop: Option<f64>,
    ) -> std::result::Result<(), CallError> {
        // SAFETY: live instance (see `check`).
        let status = unsafe {
            (self.fmu.api.setup_experiment)(
                self.component,
                fmi2False,
                0.0,
                start,
                if stop.is_some() { fmi2True } else { fmi2False },
                stop.unwrap_or(0.0),
            )
        };
        self.check("fmi2SetupExperiment", status)
    }

    pub fn enter_initialization_mode(&mut self) -> std::result::Result<(), CallError> {
        // SAFETY: live instance.
        let status = unsafe { (self.fmu.api.enter_initialization_mode)(self.component) };
        self.check("fmi2EnterInitializationMode", status)
    }

    pub fn exit_initialization_mode(&mut self) -> std::result::Result<(), CallError> {
        // SAFETY: live instance.
        let status = unsafe { (self.fmu.api.exit_initialization_mode)(self.component) };
        self.health = Health::Initialized;
        self.check("fmi2ExitInitializationMode", status)
    }

    #[inline]
    pub fn do_step(&mut self, time: f64, step: f64) -> std::result::Result<(), CallError> {
        // SAFETY: live instance.
        let status = unsafe { (self.fmu.api.do_step)(self.component, time, step, fmi2True) };
        self.check("fmi2DoStep", status)
    }

    /// After an fmi2DoStep that returned fmi2Discard: the time the FMU reached, if it asks to
    /// end the simulation there (fmi2GetBooleanStatus(fmi2Terminated) true; the time from
    /// fmi2GetRealStatus(fmi2LastSuccessfulTime), or `fallback` where the FMU cannot tell).
    pub fn terminated_at(&mut self, fallback: f64) -> Option<f64> {
        let get_boolean_status = self.fmu.api.get_boolean_status?;
        let mut terminated: fmi2Boolean = fmi2False;
        // SAFETY: live instance, one output value.
        let status = unsafe { get_boolean_status(self.component, fmi2Terminated, &mut terminated) };
        if status != fmi2OK || terminated == fmi2False {
            return None;
        }
        let mut time = fallback;
        if let Some(get_real_status) = self.fmu.api.get_real_status {
            let mut reached = 0.0;
            // SAFETY: live instance, one output value.
            let status =
                unsafe { get_real_status(self.component, fmi2LastSuccessfulTime, &mut reached) };
            if status == fmi2OK && reached.is_finite() {
                time = reached;
            }
        }
        Some(time)
    }

    transfer!(
        get_real,
        get_real,
        "fmi2GetReal",
        f64,
        &mut [f64],
        as_mut_ptr
    );
    transfer!(set_real, set_real, "fmi2SetReal", f64, &[f64], as_ptr);
    transfer!(
        get_integer,
        get_integer,
        "fmi2GetInteger",
        i32,
        &mut [i32],
        as_mut_ptr
    );
    transfer!(
        set_integer,
        set_integer,
        "fmi2SetInteger",
        i32,
        &[i32],
        as_ptr
    );
    transfer!(
        get_boolean,
        get_boolean,
        "fmi2GetBoolean",
        i32,
        &mut [i32],
        as_mut_ptr
    );
    transfer!(
        set_boolean,
        set_boolean,
        "fmi2SetBoolean",
        i32,
        &[i32],
        as_ptr
    );

    pub fn get_string(&mut self, vr: u32) -> std::result::Result<String, CallError> {
        let mut value: fmi2String = std::ptr::null();
        // SAFETY: one value reference, one output slot.
        let status = unsafe { (self.fmu.api.get_string)(self.component, &vr, 1, &mut value) };
        self.check("fmi2GetString", status)?;
        Ok(c_text(value))
    }

    pub fn set_string(&mut self, vr: u32, value: &str) -> std::result::Result<(), CallError> {
        let text = CString::new(value).map_err(|_| CallError {
            function: "fmi2SetString",
            status: fmi2Error,
            log: vec![LogMessage {
                status: fmi2Error,
                category: "cosim".into(),
                message: "string value contains a NUL byte".into(),
            }],
        })?;
        let pointer = text.as_ptr();
        // SAFETY: one value reference, one NUL-terminated string.
        let status = unsafe { (self.fmu.api.set_string)(self.component, &vr, 1, &pointer) };
        self.check("fmi2SetString", status)
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        // SAFETY: the calls FMI 2.0 allows in each state.
        unsafe {
            match self.health {
                Health::Dead => {}
                Health::Errored | Health::Instantiated => {
                    (self.fmu.api.free_instance)(self.component)
                }
                Health::Initialized => {
                    (self.fmu.api.terminate)(self.component);
                    (self.fmu.api.free_instance)(self.component);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resource_uri_is_percent_encoded() {
        assert_eq!(
            file_uri(Path::new("/tmp/a b/resources")),
            "file:///tmp/a%20b/resources"
        );
    }
}
