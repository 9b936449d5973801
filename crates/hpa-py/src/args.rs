//! Python keyword arguments as the flags of an `hpa` command, parsed by that command's own
//! parser (clap), so that defaults, checks and messages are the CLI's.

use clap::{Args, FromArgMatches};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

/// One flag value as the command line would spell it: text as it is, numbers exactly (Rust's
/// shortest round-trip form), lists and tuples joined by commas, paths as paths.
pub fn flag_value(key: &str, v: &Bound<'_, PyAny>) -> PyResult<String> {
    if v.is_instance_of::<PyBool>() {
        return Err(PyTypeError::new_err(format!(
            "{key}: expected a number, text or list, found a bool"
        )));
    }
    if let Ok(s) = v.cast::<PyString>() {
        return Ok(s.to_str()?.to_string());
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(v.str()?.to_str()?.to_string());
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(format!("{}", v.extract::<f64>()?));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let parts: PyResult<Vec<String>> = v.try_iter()?.map(|x| flag_value(key, &x?)).collect();
        return Ok(parts?.join(","));
    }
    if let Ok(p) = v.extract::<std::path::PathBuf>() {
        return Ok(p.to_string_lossy().into_owned());
    }
    // numpy scalars and anything else that reads as a number.
    if let Ok(x) = v.extract::<f64>() {
        return Ok(format!("{x}"));
    }
    Err(PyTypeError::new_err(format!(
        "{key}: expected a number, text, list or path, found {}",
        v.get_type().name()?
    )))
}

/// `--key=value` for every keyword argument (`dose_step_mg` → `--dose-step-mg`), `None`s left
/// out. `refused` are flags of the command that this call does not take, with the reason.
pub fn flags(
    kwargs: Option<&Bound<'_, PyDict>>,
    refused: &[(&str, &str)],
) -> PyResult<Vec<String>> {
    let mut out = vec![];
    let Some(kwargs) = kwargs else {
        return Ok(out);
    };
    for (k, v) in kwargs.iter() {
        let key: String = k.extract()?;
        if let Some((_, why)) = refused.iter().find(|(r, _)| *r == key) {
            return Err(PyValueError::new_err(format!("{key}: {why}")));
        }
        if v.is_none() {
            continue;
        }
        out.push(format!(
            "--{}={}",
            key.replace('_', "-"),
            flag_value(&key, &v)?
        ));
    }
    Ok(out)
}

/// Parse `argv` (flags only) as the arguments `A` of the command `hpa <command>`. A clap error
/// becomes a `ValueError` with clap's message, without the usage lines.
pub fn parse<A: Args + FromArgMatches>(command: &'static str, argv: Vec<String>) -> PyResult<A> {
    let cmd = A::augment_args(clap::Command::new(command).no_binary_name(true));
    let matches = cmd.try_get_matches_from(argv).map_err(clap_error)?;
    A::from_arg_matches(&matches).map_err(clap_error)
}

fn clap_error(e: clap::Error) -> PyErr {
    let text = e.render().to_string();
    let head: Vec<&str> = text
        .lines()
        .take_while(|l| !l.trim().is_empty())
        .map(str::trim)
        .collect();
    let msg = head.join(" ");
    PyValueError::new_err(msg.strip_prefix("error: ").unwrap_or(&msg).to_string())
}
