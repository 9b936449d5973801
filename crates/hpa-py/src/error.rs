//! Errors as Python exceptions, with the CLI's message (`hpa: error: <message>` there):
//! `ValueError` for bad input, `OSError` for a file that cannot be read, `RuntimeError` when a
//! numerical method fails.

use hpa_core::HpaError;
use pyo3::PyErr;
use pyo3::exceptions::{PyOSError, PyRuntimeError, PyValueError};

/// An error of the commands (with its context) as a Python exception.
pub fn py_err(e: anyhow::Error) -> PyErr {
    let msg = format!("{e:#}");
    let numerical = e.chain().any(|c| {
        matches!(
            c.downcast_ref::<HpaError>(),
            Some(HpaError::Numerical { .. })
        )
    });
    if numerical {
        PyRuntimeError::new_err(msg)
    } else if e.chain().any(|c| c.is::<std::io::Error>()) {
        PyOSError::new_err(msg)
    } else {
        PyValueError::new_err(msg)
    }
}

/// An error of the science library as a Python exception, a bad setting named by its flag as
/// the command line names it.
pub fn core_err(e: HpaError) -> PyErr {
    py_err(hpa::cli::flags::cli_error(e))
}
