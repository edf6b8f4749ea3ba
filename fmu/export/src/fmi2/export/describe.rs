//! `fmi2rs_describe`: how the packager gets a model library's modelDescription.xml, its
//! documentation and its model identifier, for the model as the files of `resources/`
//! configure it.
use super::{c_str, catch_unwind, panic_message};
use crate::description;
use crate::model::Model;
use std::os::raw::c_char;

/// What `fmi2rs_describe` can write (the modelDescription.xml, the documentation page, the
/// model identifier): [`fmu_types::describe`]. The packager reads them from the built library.
pub use fmu_types::describe::{
    DOCUMENTATION as DESCRIBE_DOCUMENTATION, MODEL_DESCRIPTION as DESCRIBE_MODEL_DESCRIPTION,
    MODEL_IDENTIFIER as DESCRIBE_MODEL_IDENTIFIER,
};

/// Writes the requested text into `buffer` (up to `capacity` bytes) and returns its full length,
/// or minus that length (with the error text in the buffer) if the model cannot be configured or
/// its declaration is invalid. `resources` (nullable) is the folder that configures the model.
pub unsafe fn describe<M: Model>(
    what: i32,
    resources: *const c_char,
    buffer: *mut u8,
    capacity: usize,
) -> isize {
    let resources = c_str(resources).map(std::path::PathBuf::from);
    let result = catch_unwind(|| {
        let (info, declaration, _) = M::configure(resources.as_deref())?;
        match what {
            DESCRIBE_MODEL_DESCRIPTION => description::model_description_of(&info, &declaration),
            DESCRIBE_DOCUMENTATION => Ok(description::documentation_of(&info, &declaration)),
            DESCRIBE_MODEL_IDENTIFIER => Ok(info.model_identifier.into_owned()),
            _ => Err(format!("unknown description kind {what}")),
        }
    });
    let (text, ok) = match result {
        Ok(Ok(t)) => (t, true),
        Ok(Err(e)) => (e, false),
        Err(p) => (panic_message(p.as_ref()), false),
    };
    if !buffer.is_null() {
        let n = text.len().min(capacity);
        std::ptr::copy_nonoverlapping(text.as_ptr(), buffer, n);
    }
    if ok {
        text.len() as isize
    } else {
        -(text.len() as isize)
    }
}
