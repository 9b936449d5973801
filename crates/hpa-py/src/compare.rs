//! `hpa.compare`: the compare workflow (`hpa compare`) with Python values in and out.

use hpa::app::compare::{CompareRequest, MAX_DAYS, NamedRegimen, compare as run};
use hpa::app::error::core_detail;
use hpa::app::formulations::{FormulationsRequest, compare_formulations};
use hpa::app::settings::Bounds;
use hpa::app::simulate::DEFAULT_DAYS;
use hpa::app::start::Start;
use hpa::app::{Error, Field, parse};
use hpa_core::formulation::Formulation;
use hpa_core::formulation_plan::PLAN_DAYS;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString};

use crate::convert;
use crate::error::{Sources, app_err};
use crate::interrupt::interruptible;
use crate::patient::PyPatient;
use crate::simulate::frame;
use crate::values;

/// The candidates: a list of regimens (text, named as written, or ("HH:MM", dose_mg) pairs).
fn candidates(v: &Bound<'_, PyAny>) -> PyResult<Vec<NamedRegimen>> {
    let list = v
        .cast::<PyList>()
        .map_err(|_| PyTypeError::new_err("regimens: expected a list of regimens"))?;
    list.iter()
        .enumerate()
        .map(|(i, r)| match r.cast::<PyString>() {
            Ok(s) => NamedRegimen::parse(Field::Regimens, i, &s.to_cow()?).map_err(app_err),
            Err(_) => Ok(NamedRegimen {
                name: format!("regimens[{i}]"),
                regimen: values::regimen(Field::Regimens, &r)?,
            }),
        })
        .collect()
}

/// Candidate daily regimens side by side from the same start (`hpa compare`).
///
/// `regimens`: a list of "hc20", "08:00=10,13:00=5,18:00=5" or ("HH:MM", dose_mg) pairs;
/// `days` (6, metrics from day 2); `dose_model` (default the preset's); `start_regimen` (start
/// every candidate from that regimen's periodic steady state; default untreated); `reference`
/// (the goal of the metrics, 10 µg/dL); `measurements` (a CSV file or (day, "HH:MM", value)
/// rows with `unit`), compared with each candidate's prediction.
///
/// Returns `hpa compare`'s record (`patient`, `parameters`, `dose_model`, `days`, `start`,
/// `reference`, `goal`, `candidates`: per candidate `name`, `daily_total_mg`, `metrics`,
/// `measurements`), each candidate with its `trajectory` (numpy arrays `t_min, crh, acth,
/// cortisol, reference, dose_mg`; a DataFrame with `as_frame=True`).
///
/// Instead of regimens, `formulations` (a list of "ir", "plenadren", "efmody", "pump") plans
/// each formulation for the patient (`hpa compare --formulations`; the goal defaults to the
/// healthy profile, a plan runs 3 days) and returns `patient`, `goal`, `days` and `rows`: the
/// command's table, per formulation `formulation`, `plan`, `daily_mg`, `intakes_per_day`, the
/// clinical measures, `cortisol_0700_ug_dl`, `below_3_at_0700`, `cost`, with its `intakes`
/// ({clock, dose_mg}) and the pump's `rates` ({start, end, mg_per_h}).
#[pyfunction]
#[pyo3(signature = (patient, regimens=None, *, days=DEFAULT_DAYS, dose_model=None, start_regimen=None, reference=None, measurements=None, unit=None, formulations=None, as_frame=false))]
#[allow(clippy::too_many_arguments)]
pub fn compare<'py>(
    py: Python<'py>,
    patient: &Bound<'py, PyPatient>,
    regimens: Option<&Bound<'py, PyAny>>,
    days: u32,
    dose_model: Option<&str>,
    start_regimen: Option<&Bound<'py, PyAny>>,
    reference: Option<&Bound<'py, PyAny>>,
    measurements: Option<&Bound<'py, PyAny>>,
    unit: Option<&str>,
    formulations: Option<Vec<String>>,
    as_frame: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let regimens = regimens.filter(|r| !r.is_none());
    if let Some(list) = formulations {
        let given = [
            ("regimens", regimens.is_some()),
            ("days", days != DEFAULT_DAYS),
            ("dose_model", dose_model.is_some()),
            ("start_regimen", start_regimen.is_some_and(|r| !r.is_none())),
            ("measurements", measurements.is_some_and(|m| !m.is_none())),
            ("unit", unit.is_some()),
            ("as_frame", as_frame),
        ];
        if let Some((k, _)) = given.iter().find(|(_, g)| *g) {
            return Err(PyValueError::new_err(format!(
                "{k}: not taken with formulations (each formulation's plan runs {PLAN_DAYS} days \
                 from the untreated state under its own rules)"
            )));
        }
        return plans(py, patient, &list, reference);
    }
    let Some(regimens) = regimens else {
        return Err(PyTypeError::new_err(
            "regimens: none given; give a list of regimens, or formulations",
        ));
    };
    let mut src = Sources::default();
    let mut req = CompareRequest::new(patient.get().spec.clone(), candidates(regimens)?);
    req.days = days;
    req.dose_model = values::dose_model(dose_model)?;
    if let Some(r) = start_regimen.filter(|r| !r.is_none()) {
        req.start = Start::Regimen(values::regimen(Field::StartRegimen, r)?);
    }
    if let Some(r) = reference.filter(|r| !r.is_none()) {
        req.reference = values::reference(r, &mut src)?;
    }
    parse::days(days, MAX_DAYS).map_err(app_err)?;
    req.measurements = values::measurements(measurements, unit, days, &mut src)?;
    let r = interruptible(py, || run(&req, &Bounds::default()))?.map_err(|e| src.error(e))?;
    let out = convert::json(py, &r.record(&req))?.cast_into::<PyDict>()?;
    let listed = out
        .get_item("candidates")?
        .expect("a record has candidates")
        .cast_into::<PyList>()?;
    for (c, d) in r.candidates.iter().zip(listed.iter()) {
        let tr = convert::trajectory(py, &c.trajectory, "reference", c.reference_ug_dl.clone())?;
        d.set_item("trajectory", frame(py, tr, as_frame)?)?;
    }
    Ok(out)
}

/// `compare(..., formulations=[...])`: each formulation's plan, the command's table.
fn plans<'py>(
    py: Python<'py>,
    patient: &Bound<'py, PyPatient>,
    list: &[String],
    reference: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let mut src = Sources::default();
    let formulations = list
        .iter()
        .enumerate()
        .map(|(i, f)| {
            f.trim()
                .parse::<Formulation>()
                .map_err(|e| Error::entry(Field::Formulations, i, None, core_detail(e)))
        })
        .collect::<hpa::app::Result<Vec<_>>>()
        .map_err(app_err)?;
    let mut req = FormulationsRequest::new(patient.get().spec.clone(), formulations);
    if let Some(r) = reference.filter(|r| !r.is_none()) {
        req.reference = values::reference(r, &mut src)?;
    }
    let r = interruptible(py, || compare_formulations(&req))?.map_err(|e| src.error(e))?;
    convert::json(py, &r.record())?
        .cast_into::<PyDict>()
        .map_err(Into::into)
}
