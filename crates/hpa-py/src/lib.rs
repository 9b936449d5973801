//! The Python package `hpa` (this module is `hpa._hpa`): a thin edge over hpa-core and the `hpa`
//! commands, like the CLI. Keyword arguments are the commands' flags (`days=6` is `--days 6`),
//! parsed by the commands' own parser, so values, defaults, checks and error messages are the
//! CLI's; results are numpy arrays and dicts with the keys of the CLI's files. Long calls
//! release the GIL.

mod args;
mod controller;
mod convert;
mod error;
mod fit;
mod patient;
mod run;
mod trial;

use pyo3::prelude::*;

/// The patient presets, as `Patient(preset)` takes them.
#[pyfunction]
fn presets() -> Vec<&'static str> {
    hpa_core::patient::Preset::ALL
        .iter()
        .map(|p| p.name())
        .collect()
}

/// The controller presets, as `mpc(..., preset=...)` and `Controller(..., preset=...)` take them.
#[pyfunction]
fn controller_presets() -> Vec<&'static str> {
    hpa_core::control::ControllerPreset::ALL
        .iter()
        .map(|p| p.name())
        .collect()
}

#[pymodule]
fn _hpa(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(presets, m)?)?;
    m.add_function(wrap_pyfunction!(controller_presets, m)?)?;
    m.add_class::<patient::PyPatient>()?;
    m.add_function(wrap_pyfunction!(run::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(run::mpc, m)?)?;
    m.add_function(wrap_pyfunction!(fit::fit, m)?)?;
    m.add_function(wrap_pyfunction!(trial::trial, m)?)?;
    m.add_class::<controller::PyController>()?;
    m.add_class::<controller::PyPlant>()?;
    Ok(())
}
