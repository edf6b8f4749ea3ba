//! An instance of an FMU, called through a thin, status-checked wrapper.
use super::fmu::{Api, Fmu};
use super::logger::{allocate_memory, c_text, cosim_fmi2_logger, free_memory, LogMessage, LogSink};
use crate::error::Result;
use fmu_types::fmi2::*;
use std::ffi::{c_void, CString};
use std::path::Path;
use std::sync::Arc;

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
            let status =
                unsafe { (self.api.$api)(self.component, vrs.as_ptr(), vrs.len(), values.$ptr()) };
            self.check($function, status)
        }
    };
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
pub struct FmuInstance {
    fmu: Arc<Fmu>,
    /// The binary's functions (the `Arc` keeps the library open).
    api: Api,
    component: fmi2Component,
    health: Health,
    pub name: String,
    log: Box<LogSink>,
    _callbacks: Box<fmi2CallbackFunctions>,
}

// SAFETY: an FMI 2.0 instance may be used from any thread as long as calls are not concurrent;
// `&mut self` on every call guarantees that.
unsafe impl Send for FmuInstance {}

impl FmuInstance {
    pub fn new(fmu: Arc<Fmu>, name: &str, logging_on: bool) -> Result<FmuInstance> {
        let api = fmu.api()?;
        let log = Box::new(LogSink::new(name));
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
            (api.instantiate)(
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
        Ok(FmuInstance {
            fmu,
            api,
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
            (self.api.setup_experiment)(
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
        let status = unsafe { (self.api.enter_initialization_mode)(self.component) };
        self.check("fmi2EnterInitializationMode", status)
    }

    pub fn exit_initialization_mode(&mut self) -> std::result::Result<(), CallError> {
        // SAFETY: live instance.
        let status = unsafe { (self.api.exit_initialization_mode)(self.component) };
        self.health = Health::Initialized;
        self.check("fmi2ExitInitializationMode", status)
    }

    #[inline]
    pub fn do_step(&mut self, time: f64, step: f64) -> std::result::Result<(), CallError> {
        // SAFETY: live instance.
        let status = unsafe { (self.api.do_step)(self.component, time, step, fmi2True) };
        self.check("fmi2DoStep", status)
    }

    /// After an fmi2DoStep that returned fmi2Discard: the time the FMU reached, if it asks to
    /// end the simulation there (fmi2GetBooleanStatus(fmi2Terminated) true; the time from
    /// fmi2GetRealStatus(fmi2LastSuccessfulTime), or `fallback` where the FMU cannot tell).
    pub fn terminated_at(&mut self, fallback: f64) -> Option<f64> {
        let get_boolean_status = self.api.get_boolean_status?;
        let mut terminated: fmi2Boolean = fmi2False;
        // SAFETY: live instance, one output value.
        let status = unsafe { get_boolean_status(self.component, fmi2Terminated, &mut terminated) };
        if status != fmi2OK || terminated == fmi2False {
            return None;
        }
        let mut time = fallback;
        if let Some(get_real_status) = self.api.get_real_status {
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
        let status = unsafe { (self.api.get_string)(self.component, &vr, 1, &mut value) };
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
        let status = unsafe { (self.api.set_string)(self.component, &vr, 1, &pointer) };
        self.check("fmi2SetString", status)
    }
}

impl Drop for FmuInstance {
    fn drop(&mut self) {
        // SAFETY: the calls FMI 2.0 allows in each state.
        unsafe {
            match self.health {
                Health::Dead => {}
                Health::Errored | Health::Instantiated => (self.api.free_instance)(self.component),
                Health::Initialized => {
                    (self.api.terminate)(self.component);
                    (self.api.free_instance)(self.component);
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
