//! The library's errors as Python exceptions, with the CLI's messages.
//!
//! | Rust error | Python exception |
//! | --- | --- |
//! | reading or writing a file ([`std::io::Error`]) | `FileNotFoundError`, `PermissionError`, `IsADirectoryError`, … (`OSError` by errno), message `path: problem` |
//! | bad content or argument ([`MeshError`] other than I/O, [`ModelError::Input`]) | `tssr.InvalidInputError` (a `ValueError`) |
//! | a checkpoint that cannot be used ([`ModelError::Checkpoint`], [`ModelError::Config`]) | `tssr.CheckpointError` |
//! | the device ([`ModelError::Device`]) | `tssr.DeviceError` |
//! | the network's run ([`ModelError::Candle`]), a panic | `tssr.GenerationError` |
//!
//! Every class but the `OSError`s derives from `tssr.Error`; they are defined in Python
//! (`tssr/_errors.py`, for the multiple inheritance) and imported here.

use pyo3::exceptions::{
    PyFileExistsError, PyFileNotFoundError, PyIsADirectoryError, PyNotADirectoryError, PyOSError, PyPermissionError,
};
use pyo3::prelude::*;
use pyo3::PyErr;
use tssr_mesh::{FileError, MeshError};
use tssr_model::ModelError;

pyo3::import_exception!(tssr._errors, InvalidInputError);
pyo3::import_exception!(tssr._errors, CheckpointError);
pyo3::import_exception!(tssr._errors, DeviceError);
pyo3::import_exception!(tssr._errors, GenerationError);

/// An I/O error as the `OSError` subclass Python raises for it, with `message` as its text (the CLI's
/// `path: problem`) and `errno` set. (Not `filename`: Python would then print `[Errno 2] …: path`
/// instead of the message.)
pub fn os_error(message: String, error: &std::io::Error) -> PyErr {
    use std::io::ErrorKind as K;
    let err = match error.kind() {
        K::NotFound => PyFileNotFoundError::new_err(message),
        K::PermissionDenied => PyPermissionError::new_err(message),
        K::AlreadyExists => PyFileExistsError::new_err(message),
        K::IsADirectory => PyIsADirectoryError::new_err(message),
        K::NotADirectory => PyNotADirectoryError::new_err(message),
        _ => PyOSError::new_err(message),
    };
    if let Some(errno) = error.raw_os_error() {
        // Best effort: an extra; the exception and its message stand without it.
        Python::attach(|py| {
            let _ = err.value(py).setattr("errno", errno);
        });
    }
    err
}

/// What is wrong with some content (no file named).
pub fn mesh_error(e: MeshError) -> PyErr {
    match &e {
        MeshError::Io(io) => os_error(e.to_string(), io),
        _ => InvalidInputError::new_err(e.to_string()),
    }
}

/// What is wrong with a file, its name first.
pub fn file_error(e: FileError) -> PyErr {
    match &e.error {
        MeshError::Io(io) => os_error(e.to_string(), io),
        _ => InvalidInputError::new_err(e.to_string()),
    }
}

/// A model error, its message prefixed by `context: ` when given (as the CLI's error chain prints it).
pub fn model_error(e: ModelError, context: Option<&str>) -> PyErr {
    let message = match context {
        Some(c) => format!("{c}: {e}"),
        None => e.to_string(),
    };
    match e {
        ModelError::Mesh(MeshError::Io(io)) | ModelError::File(FileError { error: MeshError::Io(io), .. }) => {
            os_error(message, &io)
        }
        ModelError::Io { error, .. } => os_error(message, &error),
        ModelError::Mesh(_) | ModelError::File(_) | ModelError::Input(_) => InvalidInputError::new_err(message),
        ModelError::Config(_) | ModelError::Checkpoint { .. } => CheckpointError::new_err(message),
        ModelError::Device(_) => DeviceError::new_err(message),
        ModelError::Candle(_) => GenerationError::new_err(message),
    }
}

/// A `tssr.InvalidInputError` (a `ValueError`) with `message`.
pub fn invalid(message: impl Into<String>) -> PyErr {
    InvalidInputError::new_err(message.into())
}

/// The text of a panic's payload.
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".to_string()
    }
}

/// Run `f`, turning a panic into a `tssr.GenerationError` (a bug: the message says so) so that no
/// panic ever reaches Python as pyo3's `PanicException`.
pub fn no_panic<T>(what: &str, f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).unwrap_or_else(|payload| Err(bug(what, payload.as_ref())))
}

/// A panic in `what` (its payload) as the `tssr.GenerationError` that says it is a bug.
pub fn bug(what: &str, payload: &(dyn std::any::Any + Send)) -> PyErr {
    GenerationError::new_err(format!(
        "internal error in {what} (a bug in tssr, please report it): {}",
        panic_message(payload)
    ))
}
