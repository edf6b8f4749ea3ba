//! The callbacks cosim gives an FMU: its logger (a C variadic shim, csrc/logger.c, formats the
//! message and hands it to `cosim_log_message`), and calloc/free for its memory.
use fmu_types::fmi2::*;
use std::collections::VecDeque;
use std::ffi::{c_char, c_void, CStr};
use std::sync::Mutex;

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
    pub fn new(component_name: &str) -> Self {
        LogSink {
            component_name: component_name.to_string(),
            messages: Mutex::new(VecDeque::new()),
        }
    }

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
    pub(super) fn cosim_fmi2_logger(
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

pub(super) unsafe extern "C" fn allocate_memory(count: usize, size: usize) -> *mut c_void {
    calloc(count, size)
}

pub(super) unsafe extern "C" fn free_memory(pointer: *mut c_void) {
    free(pointer)
}

pub(super) fn c_text(text: *const c_char) -> String {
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
