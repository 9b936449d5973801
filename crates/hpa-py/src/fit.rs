//! `hpa.fit`: the `hpa fit` command with Python values in and out.

use anyhow::Result;
use hpa::cli::fit as fit_cmd;
use hpa::io::measurements::{MeasuredCortisol, parse_measurements_csv, read_measurements_file};
use hpa_core::fit::{FitSettings, fit as fit_map};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};

use crate::args::{flag_value, flags, parse};
use crate::convert;
use crate::error::py_err;
use crate::patient::PyPatient;

/// Flags of `hpa fit` this call does not take.
const REFUSED: [(&str, &str); 4] = [
    ("out", "not an argument here: the results are returned"),
    ("patient", "pass a Patient as the first argument"),
    (
        "params",
        "pass Patient(preset, params=...) as the first argument",
    ),
    (
        "measurements",
        "pass the measurements as the second argument",
    ),
];

/// Where the measurements come from: the file of `--measurements`, or rows given in Python as
/// the text of such a file (checked by the same parser, named `measurements` in messages).
enum Source {
    File,
    Rows(String),
}

/// `measurements` and `unit` as a `--measurements` flag and a [`Source`].
fn source(measurements: &Bound<'_, PyAny>, unit: Option<&str>) -> PyResult<(String, Source)> {
    if measurements.is_instance_of::<PyString>() || measurements.hasattr("__fspath__")? {
        if unit.is_some() {
            return Err(PyValueError::new_err(
                "unit: not taken with a measurements file; its header names the unit \
                 (cortisol_ug_dl or cortisol_nmol_l)",
            ));
        }
        let path = flag_value("measurements", measurements)?;
        return Ok((format!("--measurements={path}"), Source::File));
    }
    let column = match unit {
        Some("ug_dl") => "cortisol_ug_dl",
        Some("nmol_l") => "cortisol_nmol_l",
        Some(u) => {
            return Err(PyValueError::new_err(format!(
                "unit `{u}`: expected \"ug_dl\" or \"nmol_l\""
            )));
        }
        None => {
            return Err(PyValueError::new_err(
                "unit: give unit=\"ug_dl\" or unit=\"nmol_l\" with a list of measurements",
            ));
        }
    };
    let rows: Vec<(i64, String, f64)> = measurements.extract().map_err(|_| {
        PyTypeError::new_err(
            "measurements: expected a CSV file (day,time,cortisol_ug_dl or cortisol_nmol_l) \
             or a list of (day, \"HH:MM\", value) tuples",
        )
    })?;
    let mut text = format!("day,time,{column}\n");
    for (day, time, value) in rows {
        if time.contains([',', '\n', '"']) {
            return Err(PyValueError::new_err(format!(
                "measurements: time `{time}` is not a clock time HH:MM"
            )));
        }
        text.push_str(&format!("{day},{time},{value:?}\n"));
    }
    Ok(("--measurements=measurements".into(), Source::Rows(text)))
}

/// Fit the individual (MAP) patient to measured cortisol after a dose history (`hpa fit`).
///
/// `measurements`: a CSV file `day,time,cortisol_ug_dl` (or `cortisol_nmol_l`), or a list of
/// `(day, "HH:MM", value)` with `unit="ug_dl"` or `unit="nmol_l"` (1 µg/dL = 27.59 nmol/L); in
/// messages about a list, "line N" is its item N − 1 counting from 1 after the header line.
/// Flags as keywords: `regimen` (hc20, hc25, none or "HH:MM=mg,…", every day), `doses` (CSV
/// `day,time,dose_mg`), `days` (history length [days], default the last measured day),
/// `dose_model` ("bolus" or "oral"), `fit` (free parameters, e.g. ["w3", "kappa"]), `assay_cv`
/// (proportional assay error, 0.1 = 10 %), `prior` (TOML file), `initial`, `seed`.
///
/// Returns fit.json as a dict — `parameters` (per name: `estimate`, `se`, `rse_percent`,
/// `ci95`, `prior`), `half_life_min` [min], `correlation`, `objective`, `rmse_ug_dl` [µg/dL],
/// `n_measurements`, `converged`, `warnings`, `residuals` (per measurement: `day`, `time`,
/// `t_min`, `measured_ug_dl`, `predicted_ug_dl`, `population_ug_dl`) — and `patient`, the
/// fitted `Patient`.
#[pyfunction]
#[pyo3(signature = (patient, measurements, *, unit=None, **kwargs))]
pub fn fit<'py>(
    py: Python<'py>,
    patient: &Bound<'py, PyPatient>,
    measurements: &Bound<'py, PyAny>,
    unit: Option<&str>,
    kwargs: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    let p = patient.get();
    let (flag, src) = source(measurements, unit)?;
    let mut argv = vec![
        format!("--patient={}", p.inner.preset.name()),
        flag,
        "--out=.".into(),
    ];
    argv.extend(flags(kwargs, &REFUSED)?);
    let a: fit_cmd::Args = parse("fit", argv)?;
    let base = p.inner.clone();
    let (json, fitted) = py.detach(|| run(&a, base, &src)).map_err(py_err)?;
    let out = convert::json(py, &json)?.cast_into::<PyDict>()?;
    let fitted = PyPatient {
        inner: fitted,
        params_file: None,
    };
    out.set_item("patient", Bound::new(py, fitted)?)?;
    Ok(out)
}

/// The fit of `hpa fit` for the Python patient `base` (instead of `--patient/--params`).
fn run(
    a: &fit_cmd::Args,
    base: hpa_core::patient::Patient,
    src: &Source,
) -> Result<(serde_json::Value, hpa_core::patient::Patient)> {
    let input = match src {
        Source::File => {
            let source = a.measurements.display().to_string();
            fit_cmd::read_input_with(a, base, &source, |days| {
                read_measurements_file(&a.measurements, days)
            })?
        }
        Source::Rows(text) => fit_cmd::read_input_with(a, base, "measurements", |days| {
            parse_measurements_csv(text, "measurements", days)
        })?,
    };
    let r = fit_map(&input.problem, &FitSettings::default())?;
    let measured: &[MeasuredCortisol] = &input.measured;
    Ok((fit_cmd::fit_json(&r, measured), r.patient))
}
