//! `hpa.fit`: the fit workflow (`hpa fit`) with Python values in and out.

use hpa::app::Field;
use hpa::app::fit::{DEFAULT_ASSAY_CV, DEFAULT_SEED, FitRequest, MAX_DAYS, fit as run};
use hpa::app::settings::Bounds;
use numpy::IntoPyArray;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};

use crate::convert;
use crate::error::Sources;
use crate::interrupt::interruptible;
use crate::patient::PyPatient;
use crate::values;

/// `fit`: `"w3,kappa"` or a list of names.
fn free_names(v: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Vec<String>>> {
    let Some(v) = v.filter(|v| !v.is_none()) else {
        return Ok(None);
    };
    if let Ok(s) = v.cast::<PyString>() {
        let text = s.to_cow()?;
        return Ok(Some(
            text.split(',').map(|n| n.trim().to_string()).collect(),
        ));
    }
    v.extract().map(Some).map_err(|_| {
        PyTypeError::new_err("fit: expected parameter names, e.g. [\"w3\", \"kappa\"]")
    })
}

/// Fit the individual (MAP) patient to measured cortisol after a dose history (`hpa fit`).
///
/// `measurements`: a CSV file `day,time,cortisol_ug_dl` (or `cortisol_nmol_l`), or (day,
/// "HH:MM", value) rows with `unit="ug_dl"` or `unit="nmol_l"` (1 µg/dL = 27.59 nmol/L).
/// `regimen` (every day of the history), `doses` (one-off doses: a CSV file or (day, "HH:MM",
/// dose_mg) rows), `days` (history length, default the last measured day), `dose_model`
/// (default the preset's: oral for the -hc presets), `fit` (free parameters, e.g. ["w3",
/// "kappa"]), `assay_cv` (proportional assay error, 0.1 = 10 %), `prior` ({name: {median, cv,
/// lower, upper}} or a TOML file), `initial`, `seed` (of the band's draws), `curves` (also the
/// figure's curves and 90 % band: 200 simulations).
///
/// Returns fit.json as a dict — `parameters` (per name: `estimate`, `se`, `rse_percent`,
/// `ci95`, `prior`), `half_life_min` [min], `correlation`, `objective`, `rmse_ug_dl` [µg/dL],
/// `n_measurements`, `converged`, `warnings`, `residuals` — with `params` (the fitted values,
/// as patient.toml holds them), `dose_model`, `days`, `patient` (the fitted `Patient`) and, with
/// `curves=True`, `curves` (`t_min`, `fitted_ug_dl`, `population_ug_dl`, `p05_ug_dl`,
/// `p95_ug_dl`, numpy arrays).
#[pyfunction]
#[pyo3(signature = (patient, measurements, *, unit=None, regimen=None, doses=None, days=None, dose_model=None, fit=None, assay_cv=DEFAULT_ASSAY_CV, prior=None, initial=None, seed=DEFAULT_SEED, curves=false))]
#[allow(clippy::too_many_arguments)]
pub fn fit<'py>(
    py: Python<'py>,
    patient: &Bound<'py, PyPatient>,
    measurements: &Bound<'py, PyAny>,
    unit: Option<&str>,
    regimen: Option<&Bound<'py, PyAny>>,
    doses: Option<&Bound<'py, PyAny>>,
    days: Option<u32>,
    dose_model: Option<&str>,
    fit: Option<&Bound<'py, PyAny>>,
    assay_cv: f64,
    prior: Option<&Bound<'py, PyAny>>,
    initial: Option<&Bound<'py, PyAny>>,
    seed: u64,
    curves: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let mut src = Sources::default();
    let measured = values::measurements(Some(measurements), unit, MAX_DAYS, &mut src)?;
    let mut req = FitRequest::new(patient.get().spec.clone(), measured);
    req.regimen = regimen
        .filter(|r| !r.is_none())
        .map(|r| values::regimen(Field::Regimen, r))
        .transpose()?;
    req.doses = values::doses(Field::Doses, doses, &mut src)?;
    req.days = days;
    req.dose_model = values::dose_model(dose_model)?;
    req.fit = free_names(fit)?;
    req.assay_cv = assay_cv;
    req.prior = values::prior(prior, &mut src)?;
    req.initial = values::initial(initial)?;
    req.seed = seed;
    req.curves = curves;
    let r = interruptible(py, || run(&req, &Bounds::default()))?.map_err(|e| src.error(e))?;
    let out = convert::json(py, &r.json())?.cast_into::<PyDict>()?;
    let params = PyDict::new(py);
    for (name, value, _) in r.fitted_params() {
        params.set_item(name, value)?;
    }
    out.set_item("params", params)?;
    out.set_item("dose_model", r.problem.dose_model.name())?;
    out.set_item("days", r.days)?;
    if let Some(c) = &r.curves {
        let d = PyDict::new(py);
        d.set_item("t_min", c.t_min.clone().into_pyarray(py))?;
        d.set_item("fitted_ug_dl", c.fitted.clone().into_pyarray(py))?;
        d.set_item("population_ug_dl", c.population.clone().into_pyarray(py))?;
        d.set_item("p05_ug_dl", c.p05.clone().into_pyarray(py))?;
        d.set_item("p95_ug_dl", c.p95.clone().into_pyarray(py))?;
        out.set_item("curves", d)?;
    }
    out.set_item("patient", Bound::new(py, PyPatient::of(r.fitted_spec())?)?)?;
    Ok(out)
}
