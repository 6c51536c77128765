//! The library's errors as Python exceptions.
//!
//! Bad input of any kind (a SPEC, NaN positions, no agents, a wrong shape, an inverted world,
//! a scenario key) is a `ValueError` carrying the library's one-line message, the same text
//! the CLI prints; a missing adapter is `NoAdapterError` (a `RuntimeError`), a GPU failure
//! `GpuError` (a `RuntimeError`), a file problem `OSError`, an output directory locked by
//! another run `RuntimeError`.

use pyo3::exceptions::{PyKeyboardInterrupt, PyOSError, PyRuntimeError, PyValueError};
use pyo3::{create_exception, PyErr};
use swarmcover::Error;

create_exception!(
    swarmcover,
    NoAdapterError,
    PyRuntimeError,
    "No GPU adapter was found although backend=\"gpu\" asked for one."
);
create_exception!(
    swarmcover,
    GpuError,
    PyRuntimeError,
    "The GPU device could not be opened, was lost, or hit a limit."
);

/// The Python exception for a library error.
pub fn to_py(e: Error) -> PyErr {
    let msg = e.to_string();
    // A batched world's error is raised as its own kind, with the world in the message.
    let mut e = e;
    while let Error::InWorld { source, .. } = e {
        e = *source;
    }
    match e {
        Error::NoAdapter { .. } => NoAdapterError::new_err(msg),
        Error::Device { .. } | Error::Gpu(_) | Error::LimitExceeded { .. } => {
            GpuError::new_err(msg)
        }
        Error::Io { .. } => PyOSError::new_err(msg),
        // Not bad input: another run holds the directory right now.
        Error::OutputLocked { .. } | Error::SweepFailed { .. } => PyRuntimeError::new_err(msg),
        Error::Interrupted { .. } | Error::Stopped { .. } | Error::SweepStopped { .. } => {
            PyKeyboardInterrupt::new_err(msg)
        }
        _ => PyValueError::new_err(msg),
    }
}

/// Shorthand: `result.map_err(to_py)`.
pub trait IntoPy<T> {
    /// The value, or the error as a Python exception.
    fn py_err(self) -> pyo3::PyResult<T>;
}

impl<T> IntoPy<T> for swarmcover::Result<T> {
    fn py_err(self) -> pyo3::PyResult<T> {
        self.map_err(to_py)
    }
}

/// A `ValueError` with `msg`.
pub fn value_error(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}
