//! The 34 fmi2 functions of a Co-Simulation FMU as generic functions over a [`Model`];
//! [`crate::export_fmu!`] instantiates them as the cdylib's `extern "C"` symbols.
//!
//! Every function checks its pointers, catches panics (a panic crossing `extern "C"` would abort
//! the importer), logs a refusal through the importer's logger and returns its status. An
//! fmi2Error puts the instance into its error phase.
//!
//! # Safety
//! Every `unsafe fn` here takes the arguments of the fmi2 function of the same name and asks of
//! them what FMI 2.0 asks: `c` null or an instance made by this model's fmi2Instantiate and not
//! freed, arrays valid for `n` elements, strings NUL-terminated.
#![allow(clippy::missing_safety_doc)]

use super::logger::Logger;
use crate::description;
use crate::ffi::*;
use crate::instance::{CallResult, Failure, Instance, Status};
use crate::model::Model;
use crate::uri::file_uri_to_path;
use std::ffi::CStr;
use std::os::raw::{c_char, c_void};
use std::panic::{catch_unwind, AssertUnwindSafe};

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".to_string()
    }
}

/// What an fmi2Component points to: the instance and the importer's logger.
pub struct Fmi2Component<M: Model> {
    pub instance: Instance<M>,
    pub logger: Logger,
}

/// The check of fmi2Instantiate's fmuGUID against the model as its resources configure it.
pub fn guid_check(
    guid: &str,
) -> impl FnOnce(&crate::ModelInfo, &crate::Declaration) -> Result<String, String> + '_ {
    move |info, declaration| {
        let own = description::guid(info, declaration)?;
        if guid != own {
            return Err(format!(
                "fmi2Instantiate: GUID '{guid}' does not match this FMU's '{own}' ({}): the modelDescription.xml belongs to another build",
                info.model_identifier
            ));
        }
        Ok(own)
    }
}

/// Runs `f` on the instance behind `c`: null checks, panic catching, logging, error phase.
unsafe fn with_instance<M: Model>(
    c: fmi2Component,
    function: &str,
    f: impl FnOnce(&mut Instance<M>) -> CallResult,
) -> fmi2Status {
    with_component::<M>(c, function, |component| f(&mut component.instance))
}

/// As [`with_instance`], with the logger too.
unsafe fn with_component<M: Model>(
    c: fmi2Component,
    function: &str,
    f: impl FnOnce(&mut Fmi2Component<M>) -> CallResult,
) -> fmi2Status {
    if c.is_null() {
        return fmi2Error;
    }
    let component = c.cast::<Fmi2Component<M>>();
    let result = catch_unwind(AssertUnwindSafe(|| f(&mut *component)));
    let failure = match result {
        Ok(Ok(())) => return fmi2OK,
        Ok(Err(failure)) => failure,
        Err(payload) => Failure::error(format!(
            "{function}: internal error (panic): {}",
            panic_message(payload.as_ref())
        )),
    };
    // Logging and the phase change cannot panic in practice, but stay inside the guard anyway.
    let _ = catch_unwind(AssertUnwindSafe(|| {
        let component = &mut *component;
        component.logger.log(Some(failure.status), &failure.message);
        if failure.status == Status::Error {
            component.instance.enter_error_phase();
        }
    }));
    failure.status.fmi2()
}

unsafe fn slice<'a, T>(ptr: *const T, n: usize, what: &str) -> CallResult<&'a [T]> {
    if n == 0 {
        Ok(&[])
    } else if ptr.is_null() {
        Err(Failure::error(format!(
            "{what} is a null pointer but n = {n}"
        )))
    } else {
        Ok(std::slice::from_raw_parts(ptr, n))
    }
}

unsafe fn slice_mut<'a, T>(ptr: *mut T, n: usize, what: &str) -> CallResult<&'a mut [T]> {
    if n == 0 {
        Ok(&mut [])
    } else if ptr.is_null() {
        Err(Failure::error(format!(
            "{what} is a null pointer but n = {n}"
        )))
    } else {
        Ok(std::slice::from_raw_parts_mut(ptr, n))
    }
}

unsafe fn c_str<'a>(p: fmi2String) -> Option<&'a str> {
    if p.is_null() {
        None
    } else {
        CStr::from_ptr(p).to_str().ok()
    }
}

pub fn get_types_platform() -> *const c_char {
    c"default".as_ptr()
}

pub fn get_version() -> *const c_char {
    c"2.0".as_ptr()
}

/// fmi2Instantiate. Returns null (after logging why, when a logger exists) on failure.
pub unsafe fn instantiate<M: Model>(
    instance_name: fmi2String,
    fmu_type: fmi2Type,
    guid: fmi2String,
    resource_location: fmi2String,
    functions: *const fmi2CallbackFunctions,
    _visible: fmi2Boolean,
    logging_on: fmi2Boolean,
) -> fmi2Component {
    let result = catch_unwind(AssertUnwindSafe(|| {
        let callbacks = if functions.is_null() {
            None
        } else {
            Some(*functions)
        };
        let name = c_str(instance_name).unwrap_or("");
        let logger = Logger::new(callbacks, name, logging_on != fmi2False);
        let fail = |logger: &Logger, message: String| {
            logger.log(Some(Status::Error), &message);
            std::ptr::null_mut()
        };
        if instance_name.is_null() || name.is_empty() {
            return fail(
                &logger,
                "fmi2Instantiate: instanceName must be a non-empty string".into(),
            );
        }
        if fmu_type != fmi2CoSimulation {
            return fail(
                &logger,
                format!(
                    "fmi2Instantiate: {} supports only fmi2CoSimulation, not fmuType {fmu_type}",
                    M::info().model_identifier
                ),
            );
        }
        let Some(guid) = c_str(guid) else {
            return fail(
                &logger,
                "fmi2Instantiate: fmuGUID is null or not UTF-8".into(),
            );
        };
        let resources = match c_str(resource_location) {
            None | Some("") => None,
            Some(uri) => match file_uri_to_path(uri) {
                Ok(path) => Some(path),
                Err(e) => return fail(&logger, format!("fmi2Instantiate: {e}")),
            },
        };
        match Instance::<M>::new(name, resources, guid_check(guid)) {
            Ok(instance) => {
                Box::into_raw(Box::new(Fmi2Component { instance, logger })).cast::<c_void>()
            }
            Err(failure) => {
                let logger = Logger::new(callbacks, name, true);
                fail(&logger, failure.message)
            }
        }
    }));
    result.unwrap_or_else(|payload| {
        let _ = catch_unwind(AssertUnwindSafe(|| {
            let callbacks = (!functions.is_null()).then(|| *functions);
            let name = c_str(instance_name).unwrap_or("");
            Logger::new(callbacks, name, true).log(
                Some(Status::Error),
                &format!(
                    "fmi2Instantiate: internal error (panic): {}",
                    panic_message(payload.as_ref())
                ),
            );
        }));
        std::ptr::null_mut()
    })
}

pub unsafe fn free_instance<M: Model>(c: fmi2Component) {
    if c.is_null() {
        return;
    }
    let _ = catch_unwind(AssertUnwindSafe(|| {
        drop(Box::from_raw(c.cast::<Fmi2Component<M>>()))
    }));
}

pub unsafe fn set_debug_logging<M: Model>(
    c: fmi2Component,
    logging_on: fmi2Boolean,
    n: usize,
    categories: *const fmi2String,
) -> fmi2Status {
    with_component::<M>(c, "fmi2SetDebugLogging", |i| {
        let raw = slice(categories, n, "fmi2SetDebugLogging: categories")?;
        let names = raw
            .iter()
            .map(|&p| {
                c_str(p).map(str::to_string).ok_or_else(|| {
                    Failure::error("fmi2SetDebugLogging: a category is null or not UTF-8")
                })
            })
            .collect::<CallResult<Vec<_>>>()?;
        i.logger.set_debug_logging(logging_on != fmi2False, &names)
    })
}

pub unsafe fn setup_experiment<M: Model>(
    c: fmi2Component,
    tolerance_defined: fmi2Boolean,
    tolerance: f64,
    start_time: f64,
    stop_time_defined: fmi2Boolean,
    stop_time: f64,
) -> fmi2Status {
    with_instance::<M>(c, "fmi2SetupExperiment", |i| {
        i.setup_experiment(
            (tolerance_defined != fmi2False).then_some(tolerance),
            start_time,
            (stop_time_defined != fmi2False).then_some(stop_time),
        )
    })
}

pub unsafe fn enter_initialization_mode<M: Model>(c: fmi2Component) -> fmi2Status {
    with_instance::<M>(c, "fmi2EnterInitializationMode", |i| {
        i.enter_initialization_mode()
    })
}

pub unsafe fn exit_initialization_mode<M: Model>(c: fmi2Component) -> fmi2Status {
    with_instance::<M>(c, "fmi2ExitInitializationMode", |i| {
        i.exit_initialization_mode()
    })
}

pub unsafe fn terminate<M: Model>(c: fmi2Component) -> fmi2Status {
    with_instance::<M>(c, "fmi2Terminate", |i| i.terminate())
}

pub unsafe fn reset<M: Model>(c: fmi2Component) -> fmi2Status {
    with_instance::<M>(c, "fmi2Reset", |i| i.reset())
}

macro_rules! getter {
    ($name:ident, $method:ident, $t:ty, $fname:literal) => {
        pub unsafe fn $name<M: Model>(
            c: fmi2Component,
            vr: *const fmi2ValueReference,
            n: usize,
            value: *mut $t,
        ) -> fmi2Status {
            with_instance::<M>(c, $fname, |i| {
                let vr = slice(vr, n, concat!($fname, ": vr"))?;
                let value = slice_mut(value, n, concat!($fname, ": value"))?;
                i.$method(vr, value)
            })
        }
    };
}
getter!(get_real, get_real, fmi2Real, "fmi2GetReal");
getter!(get_integer, get_integer, fmi2Integer, "fmi2GetInteger");
getter!(get_boolean, get_boolean, fmi2Boolean, "fmi2GetBoolean");
getter!(get_string, get_string, fmi2String, "fmi2GetString");

macro_rules! setter {
    ($name:ident, $method:ident, $t:ty, $fname:literal) => {
        pub unsafe fn $name<M: Model>(
            c: fmi2Component,
            vr: *const fmi2ValueReference,
            n: usize,
            value: *const $t,
        ) -> fmi2Status {
            with_instance::<M>(c, $fname, |i| {
                let vr = slice(vr, n, concat!($fname, ": vr"))?;
                let value = slice(value, n, concat!($fname, ": value"))?;
                i.$method(vr, value)
            })
        }
    };
}
setter!(set_real, set_real, fmi2Real, "fmi2SetReal");
setter!(set_integer, set_integer, fmi2Integer, "fmi2SetInteger");
setter!(set_boolean, set_boolean, fmi2Boolean, "fmi2SetBoolean");

pub unsafe fn set_string<M: Model>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    value: *const fmi2String,
) -> fmi2Status {
    with_instance::<M>(c, "fmi2SetString", |i| {
        let vr = slice(vr, n, "fmi2SetString: vr")?;
        let raw = slice(value, n, "fmi2SetString: value")?;
        let strings = raw
            .iter()
            .map(|&p| {
                if p.is_null() {
                    Err(Failure::error("fmi2SetString: a value is a null pointer"))
                } else {
                    Ok(CStr::from_ptr(p))
                }
            })
            .collect::<CallResult<Vec<_>>>()?;
        i.set_string(vr, &strings)
    })
}

pub unsafe fn get_fmu_state<M: Model>(c: fmi2Component, state: *mut fmi2FMUstate) -> fmi2Status {
    with_instance::<M>(c, "fmi2GetFMUstate", |i| {
        if state.is_null() {
            return Err(Failure::error(
                "fmi2GetFMUstate: FMUstate is a null pointer",
            ));
        }
        *state = i.get_state(*state)?;
        Ok(())
    })
}

pub unsafe fn set_fmu_state<M: Model>(c: fmi2Component, state: fmi2FMUstate) -> fmi2Status {
    with_instance::<M>(c, "fmi2SetFMUstate", |i| i.set_state(state))
}

pub unsafe fn free_fmu_state<M: Model>(c: fmi2Component, state: *mut fmi2FMUstate) -> fmi2Status {
    with_instance::<M>(c, "fmi2FreeFMUstate", |i| {
        if state.is_null() {
            return Ok(());
        }
        i.free_state(*state)?;
        *state = std::ptr::null_mut();
        Ok(())
    })
}

pub unsafe fn serialized_fmu_state_size<M: Model>(
    c: fmi2Component,
    state: fmi2FMUstate,
    size: *mut usize,
) -> fmi2Status {
    with_instance::<M>(c, "fmi2SerializedFMUstateSize", |i| {
        if size.is_null() {
            return Err(Failure::error(
                "fmi2SerializedFMUstateSize: size is a null pointer",
            ));
        }
        *size = i.serialize_state(state)?.len();
        Ok(())
    })
}

pub unsafe fn serialize_fmu_state<M: Model>(
    c: fmi2Component,
    state: fmi2FMUstate,
    bytes: *mut fmi2Byte,
    size: usize,
) -> fmi2Status {
    with_instance::<M>(c, "fmi2SerializeFMUstate", |i| {
        let data = i.serialize_state(state)?;
        if size < data.len() {
            return Err(Failure::error(format!(
                "fmi2SerializeFMUstate: the buffer holds {size} bytes, the state needs {} (ask fmi2SerializedFMUstateSize)",
                data.len()
            )));
        }
        let out = slice_mut(
            bytes.cast::<u8>(),
            data.len(),
            "fmi2SerializeFMUstate: serializedState",
        )?;
        out.copy_from_slice(&data);
        Ok(())
    })
}

pub unsafe fn deserialize_fmu_state<M: Model>(
    c: fmi2Component,
    bytes: *const fmi2Byte,
    size: usize,
    state: *mut fmi2FMUstate,
) -> fmi2Status {
    with_instance::<M>(c, "fmi2DeSerializeFMUstate", |i| {
        if state.is_null() {
            return Err(Failure::error(
                "fmi2DeSerializeFMUstate: FMUstate is a null pointer",
            ));
        }
        let data = slice(
            bytes.cast::<u8>(),
            size,
            "fmi2DeSerializeFMUstate: serializedState",
        )?;
        *state = i.deserialize_state(data, *state)?;
        Ok(())
    })
}

pub unsafe fn unsupported<M: Model>(c: fmi2Component, function: &str, why: &str) -> fmi2Status {
    with_instance::<M>(c, function, |_| {
        Err(Failure::error(format!(
            "{function} is not supported: {why}"
        )))
    })
}

pub unsafe fn do_step<M: Model>(
    c: fmi2Component,
    current_time: f64,
    step: f64,
    _no_set_prior: fmi2Boolean,
) -> fmi2Status {
    with_instance::<M>(c, "fmi2DoStep", |i| i.do_step(current_time, step))
}

pub unsafe fn get_status<M: Model>(
    c: fmi2Component,
    kind: fmi2StatusKind,
    _value: *mut fmi2Status,
) -> fmi2Status {
    with_instance::<M>(c, "fmi2GetStatus", |_| {
        Err(Failure::discard(format!(
            "fmi2GetStatus: status kind {kind} is not available: fmi2DoStep is synchronous and never returns fmi2Pending"
        )))
    })
}

pub unsafe fn get_real_status<M: Model>(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut f64,
) -> fmi2Status {
    with_instance::<M>(c, "fmi2GetRealStatus", |i| {
        if kind != fmi2LastSuccessfulTime {
            return Err(Failure::discard(format!(
                "fmi2GetRealStatus: only fmi2LastSuccessfulTime is available, not status kind {kind}"
            )));
        }
        if value.is_null() {
            return Err(Failure::error("fmi2GetRealStatus: value is a null pointer"));
        }
        *value = i.last_successful_time()?;
        Ok(())
    })
}

pub unsafe fn get_integer_status<M: Model>(
    c: fmi2Component,
    kind: fmi2StatusKind,
    _value: *mut fmi2Integer,
) -> fmi2Status {
    with_instance::<M>(c, "fmi2GetIntegerStatus", |_| {
        Err(Failure::discard(format!(
            "fmi2GetIntegerStatus: no integer status is defined (status kind {kind})"
        )))
    })
}

pub unsafe fn get_boolean_status<M: Model>(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    with_instance::<M>(c, "fmi2GetBooleanStatus", |i| {
        if kind != fmi2Terminated {
            return Err(Failure::discard(format!(
                "fmi2GetBooleanStatus: only fmi2Terminated is available, not status kind {kind}"
            )));
        }
        if value.is_null() {
            return Err(Failure::error(
                "fmi2GetBooleanStatus: value is a null pointer",
            ));
        }
        *value = fmi2Boolean::from(i.terminated_status()?);
        Ok(())
    })
}

pub unsafe fn get_string_status<M: Model>(
    c: fmi2Component,
    kind: fmi2StatusKind,
    _value: *mut fmi2String,
) -> fmi2Status {
    with_instance::<M>(c, "fmi2GetStringStatus", |_| {
        Err(Failure::discard(format!(
            "fmi2GetStringStatus: status kind {kind} is not available: fmi2DoStep never returns fmi2Pending"
        )))
    })
}

mod describe;
mod macros;

pub use describe::*;
