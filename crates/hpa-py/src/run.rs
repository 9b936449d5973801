//! `hpa.simulate` and `hpa.mpc`: the `hpa simulate` and `hpa mpc` commands with Python values
//! in and out.

use hpa::cli::{mpc as mpc_cmd, simulate as sim};
use hpa_core::dosing::{DoseEvent, format_clock};
use numpy::IntoPyArray;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};

use crate::args::{flag_value, flags, parse};
use crate::convert;
use crate::error::py_err;
use crate::patient::PyPatient;

/// Flags of a command that name files it writes or the patient: the Python call takes a
/// `Patient` and returns values instead.
pub const WRITES: [(&str, &str); 5] = [
    (
        "posterior",
        "not taken here: `hpa mpc --posterior fit.json` evaluates a schedule on posterior draws",
    ),
    ("out", "not an argument here: the results are returned"),
    (
        "plot",
        "not an argument here: plot the returned arrays (see examples/python)",
    ),
    ("patient", "pass a Patient as the first argument"),
    (
        "params",
        "pass Patient(preset, params=...) as the first argument",
    ),
];

/// `doses`: a dose file (`day,time,dose_mg`, as `--doses`), or pairs `(t_min, dose_mg)`.
fn doses_arg(doses: Option<&Bound<'_, PyAny>>) -> PyResult<(Vec<String>, Vec<DoseEvent>)> {
    let Some(d) = doses.filter(|d| !d.is_none()) else {
        return Ok((vec![], vec![]));
    };
    if d.is_instance_of::<PyString>() || d.hasattr("__fspath__")? {
        return Ok((vec![format!("--doses={}", flag_value("doses", d)?)], vec![]));
    }
    let pairs: Vec<(f64, f64)> = d.extract().map_err(|_| {
        PyTypeError::new_err(
            "doses: expected a dose file (day,time,dose_mg) or a list of (t_min, dose_mg) pairs",
        )
    })?;
    let events = pairs
        .into_iter()
        .map(|(t_min, dose_mg)| DoseEvent { t_min, dose_mg })
        .collect();
    Ok((vec![], events))
}

/// Simulate a patient under a regimen (`hpa simulate`).
///
/// Flags as keywords: `regimen` ("none", "hc20", "hc25" or "08:00=12,14:00=4,…"), `days` (6),
/// `dose_model` ("bolus" or "oral"), `initial` ("equilibrium" or [CRH, ACTH, cortisol]),
/// `sample_min` (1), `method` ("dopri5", "dop853", "kvaerno745"). `doses` is a dose file or a
/// list of (t_min, dose_mg) pairs besides the regimen.
///
/// Returns the CSV's columns as numpy arrays: `t_min` [min], `crh`, `acth` [pg/mL], `cortisol`
/// [µg/dL], `circadian` (C(t)), `dose_mg` (dose taken at that sample) — or a pandas DataFrame
/// of them with `as_frame=True`.
#[pyfunction]
#[pyo3(signature = (patient, *, doses=None, as_frame=false, **kwargs))]
pub fn simulate<'py>(
    py: Python<'py>,
    patient: &Bound<'py, PyPatient>,
    doses: Option<&Bound<'py, PyAny>>,
    as_frame: bool,
    kwargs: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = &patient.get().inner;
    let (mut argv, extra) = doses_arg(doses)?;
    argv.push(format!("--patient={}", p.preset.name()));
    argv.extend(flags(kwargs, &WRITES)?);
    let a: sim::Args = parse("simulate", argv)?;
    let tr = py
        .detach(|| sim::trajectory(&a, p, &extra))
        .map_err(py_err)?;
    let d = convert::trajectory(py, &tr, "circadian", tr.circadian.clone())?;
    frame(py, d, as_frame)
}

/// `d` itself, or a pandas DataFrame of it.
pub fn frame<'py>(
    py: Python<'py>,
    d: Bound<'py, PyDict>,
    as_frame: bool,
) -> PyResult<Bound<'py, PyAny>> {
    if !as_frame {
        return Ok(d.into_any());
    }
    let pandas = py.import("pandas").map_err(|e| {
        pyo3::exceptions::PyImportError::new_err(format!(
            "as_frame=True needs pandas (pip install pandas): {e}"
        ))
    })?;
    pandas.getattr("DataFrame")?.call1((d,))
}

/// Recommend doses by MPC in closed loop with the simulated patient (`hpa mpc`).
///
/// `reference`: a level [µg/dL], "sin" or a CSV file `t_min,cortisol`. Flags as keywords:
/// `preset` ("recommended" or "paper"), `days`, `ts_min`, `horizon`, `control_horizon`,
/// `quantize`, `dose_step_mg`, `max_dose_mg`, `daily_max_mg`, `dose_times` ("08:00,14:00" or a
/// list), `dose_model`, `measure_times`, `noise_sd` [µg/dL], `seed`, `w_y`, `w_u`.
///
/// Returns `trajectory` (the columns of trajectory.csv: `t_min, crh, acth, cortisol,
/// reference, dose_mg`, numpy arrays, one row per minute), `doses` (one row per dosing
/// opportunity: `day`, `clock`, `t_min`, `dose_mg`, `continuous_mg`, `fallback`, as lists) and
/// `summary` (summary.json as a dict), and `events` (what the run must report).
#[pyfunction]
#[pyo3(signature = (patient, reference=None, *, as_frame=false, **kwargs))]
pub fn mpc<'py>(
    py: Python<'py>,
    patient: &Bound<'py, PyPatient>,
    reference: Option<&Bound<'py, PyAny>>,
    as_frame: bool,
    kwargs: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    let p = &patient.get().inner;
    let params_file = patient.get().params_file.as_ref();
    let a = mpc_args(p, reference, kwargs)?;
    let (r, _) = py.detach(|| mpc_cmd::closed_loop(&a, p)).map_err(py_err)?;
    let out = PyDict::new(py);
    let tr = convert::trajectory(py, &r.trajectory, "reference", r.reference_ug_dl.clone())?;
    out.set_item("trajectory", frame(py, tr, as_frame)?)?;
    let doses = PyDict::new(py);
    let col = |f: fn(&hpa_core::DoseDecision) -> f64| r.decisions.iter().map(f).collect::<Vec<_>>();
    doses.set_item("day", r.decisions.iter().map(|d| d.day).collect::<Vec<_>>())?;
    doses.set_item(
        "clock",
        r.decisions
            .iter()
            .map(|d| format_clock(d.clock_min))
            .collect::<Vec<_>>(),
    )?;
    doses.set_item("t_min", col(|d| d.t_min).into_pyarray(py))?;
    doses.set_item("dose_mg", col(|d| d.dose_mg).into_pyarray(py))?;
    doses.set_item("continuous_mg", col(|d| d.continuous_mg).into_pyarray(py))?;
    doses.set_item(
        "fallback",
        r.decisions.iter().map(|d| d.fallback).collect::<Vec<_>>(),
    )?;
    out.set_item("doses", frame(py, doses, as_frame)?)?;
    let summary = mpc_cmd::summary_json(&r, p, &a.controller.reference, params_file);
    out.set_item("summary", convert::json(py, &summary)?)?;
    out.set_item("events", convert::events(py, &r.events)?)?;
    Ok(out)
}

/// The arguments of `hpa mpc` for `patient`, `reference` (10 µg/dL when `None`) and the
/// keyword flags (nothing is written: no `--out`).
fn mpc_args(
    p: &hpa_core::patient::Patient,
    reference: Option<&Bound<'_, PyAny>>,
    kwargs: Option<&Bound<'_, PyDict>>,
) -> PyResult<mpc_cmd::Args> {
    let reference = match reference.filter(|r| !r.is_none()) {
        Some(r) => flag_value("reference", r)?,
        None => "10".to_string(),
    };
    let mut argv = vec![
        format!("--patient={}", p.preset.name()),
        format!("--reference={reference}"),
    ];
    argv.extend(flags(kwargs, &WRITES)?);
    parse("mpc", argv)
}
