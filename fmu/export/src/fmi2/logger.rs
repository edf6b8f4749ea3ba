//! The importer's logger (FMI 2.0 callbacks), called with a "%s" format, and what
//! fmi2SetDebugLogging enabled.
use crate::description::LOG_CATEGORIES;
use crate::ffi::*;
use crate::instance::{CallResult, Failure, Status};
use std::ffi::CString;

/// The importer's logger and what fmi2SetDebugLogging enabled.
pub struct Logger {
    callbacks: Option<fmi2CallbackFunctions>,
    instance_name: CString,
    logging_on: bool,
    enabled: [bool; LOG_CATEGORIES.len()],
}

// The callbacks are plain C function pointers and an opaque environment pointer that the
// importer hands to us for exactly this instance; FMI 2.0 lets the instance be used from
// whichever thread the importer calls it on.
unsafe impl Send for Logger {}

impl Logger {
    pub fn new(
        callbacks: Option<fmi2CallbackFunctions>,
        instance_name: &str,
        logging_on: bool,
    ) -> Self {
        Self {
            callbacks,
            instance_name: to_c_string(instance_name),
            logging_on,
            enabled: [true; LOG_CATEGORIES.len()],
        }
    }

    fn category_for(status: Option<Status>) -> usize {
        match status {
            Some(Status::Warning) => 0,
            Some(Status::Discard) => 1,
            Some(Status::Error) => 2,
            Some(Status::Fatal) => 3,
            None => 4,
        }
    }

    /// Logs through the importer's callback with a "%s" format. Errors and discards are always
    /// reported (the importer needs to know why); the rest only with debug logging on.
    /// `status` None logs an fmi2OK message (the `logAll` category).
    pub fn log(&self, status: Option<Status>, message: &str) {
        let category = Self::category_for(status);
        let always = matches!(
            status,
            Some(Status::Error | Status::Fatal | Status::Discard)
        );
        let status = status.map_or(fmi2OK, Status::fmi2);
        if !always && !(self.logging_on && (self.enabled[category] || self.enabled[4])) {
            return;
        }
        let Some(logger) = self.callbacks.and_then(|c| c.logger) else {
            if always {
                eprintln!(
                    "[{}] {}: {message}",
                    self.instance_name.to_string_lossy(),
                    status_name(status)
                );
            }
            return;
        };
        let env = self
            .callbacks
            .map_or(std::ptr::null_mut(), |c| c.componentEnvironment);
        let category = to_c_string(LOG_CATEGORIES[category].0);
        let message = to_c_string(message);
        // SAFETY: the logger is the importer's variadic callback; "%s" consumes exactly the one
        // NUL-terminated argument we pass, so no format specifier in the message is interpreted.
        unsafe {
            logger(
                env,
                self.instance_name.as_ptr(),
                status,
                category.as_ptr(),
                c"%s".as_ptr(),
                message.as_ptr(),
            );
        }
    }

    pub fn set_debug_logging(&mut self, logging_on: bool, categories: &[String]) -> CallResult {
        let mut enabled = [categories.is_empty(); LOG_CATEGORIES.len()];
        for name in categories {
            let i = LOG_CATEGORIES
                .iter()
                .position(|(n, _)| n == name)
                .ok_or_else(|| {
                    let known: Vec<&str> = LOG_CATEGORIES.iter().map(|c| c.0).collect();
                    Failure::error(format!(
                        "fmi2SetDebugLogging: unknown log category '{name}' (known: {})",
                        known.join(", ")
                    ))
                })?;
            enabled[i] = true;
        }
        self.logging_on = logging_on;
        self.enabled = enabled;
        Ok(())
    }
}

pub(crate) fn to_c_string(s: &str) -> CString {
    CString::new(s.replace('\0', "\\0")).unwrap_or_default()
}
