//! The Python package `hpa` (this module is `hpa._hpa`): an edge over the application layer of
//! the `hpa` crate (`hpa::app`), like the command line and the web API. Each function builds a
//! workflow's request from its keywords (named as the web API's JSON fields and the CLI's flags
//! with underscores), so defaults and checks are the application layer's; errors name the
//! keyword (`days=0: …`, `doses[2]: …`). Results are numpy arrays and dicts with the keys of the
//! CLI's files. Long calls release the GIL and stop on Ctrl-C (`interrupt`).

mod compare;
mod controller;
mod convert;
mod error;
mod fit;
mod interrupt;
mod next;
mod patient;
mod plan;
mod simulate;
mod trial;
mod values;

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
    m.add_function(wrap_pyfunction!(simulate::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(plan::mpc, m)?)?;
    m.add_function(wrap_pyfunction!(next::next, m)?)?;
    m.add_function(wrap_pyfunction!(fit::fit, m)?)?;
    m.add_function(wrap_pyfunction!(compare::compare, m)?)?;
    m.add_function(wrap_pyfunction!(trial::trial, m)?)?;
    m.add_class::<controller::PyController>()?;
    m.add_class::<controller::PyPlant>()?;
    Ok(())
}
