//! `hpa.simulate`: the simulate workflow with Python values in and out.

use hpa::app::settings::Bounds;
use hpa::app::simulate::{DEFAULT_DAYS, DEFAULT_SAMPLE_MIN, SimulateRequest, simulate as run};
use hpa::app::{Field, parse};
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert;
use crate::error::Sources;
use crate::interrupt::interruptible;
use crate::patient::PyPatient;
use crate::values;

/// Simulate a patient under a regimen (`hpa simulate`).
///
/// `regimen`: "none", "hc20", "hc25", "08:00=12,14:00=4,…" or ("HH:MM", dose_mg) pairs, every
/// day; `doses`: one-off doses besides it, a CSV file (day,time,dose_mg) or (day, "HH:MM",
/// dose_mg) rows; `days` (6); `dose_model` ("bolus" or "oral"; default the preset's: oral for
/// the -hc presets); `initial` ("equilibrium" or [CRH, ACTH, cortisol]); `sample_min` [min] (1);
/// `method` ("dopri5", "dop853", "kvaerno745"); `formulation` ("ir", "plenadren", "efmody" or
/// "pump"; default the dose model's immediate release); `rates`: the pump's daily program, a
/// CSV file (start,end,mg_per_h) or ("HH:MM", "HH:MM", mg_per_h) rows (with "pump").
///
/// Returns the CSV's columns as numpy arrays: `t_min` [min], `crh`, `acth` [pg/mL], `cortisol`
/// [µg/dL], `circadian` (C(t)), `dose_mg` (dose taken at that sample), and for a patient with
/// binding kinetics `cortisol_free` [µg/dL] — or a pandas DataFrame of them with
/// `as_frame=True`.
#[pyfunction]
#[pyo3(signature = (patient, *, regimen=None, doses=None, days=DEFAULT_DAYS, dose_model=None, initial=None, sample_min=DEFAULT_SAMPLE_MIN, method=None, formulation=None, rates=None, as_frame=false))]
#[allow(clippy::too_many_arguments)]
pub fn simulate<'py>(
    py: Python<'py>,
    patient: &Bound<'py, PyPatient>,
    regimen: Option<&Bound<'py, PyAny>>,
    doses: Option<&Bound<'py, PyAny>>,
    days: u32,
    dose_model: Option<&str>,
    initial: Option<&Bound<'py, PyAny>>,
    sample_min: f64,
    method: Option<&str>,
    formulation: Option<&str>,
    rates: Option<&Bound<'py, PyAny>>,
    as_frame: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let mut src = Sources::default();
    let mut req = SimulateRequest::new(patient.get().spec.clone());
    if let Some(r) = regimen.filter(|r| !r.is_none()) {
        req.regimen = values::regimen(Field::Regimen, r)?;
    }
    req.doses = values::doses(Field::Doses, doses, &mut src)?;
    req.days = days;
    req.dose_model = values::dose_model(dose_model)?;
    req.initial = values::initial(initial)?;
    req.sample_min = sample_min;
    if let Some(m) = values::text(method, parse::method)? {
        req.method = m;
    }
    req.formulation = values::text(formulation, parse::formulation)?;
    req.pump = values::rates(rates, &mut src)?;
    let r = interruptible(py, || run(&req, &Bounds::default()))?.map_err(|e| src.error(e))?;
    let tr = &r.trajectory;
    let d = convert::trajectory(py, tr, "circadian", tr.circadian(&r.patient))?;
    if let Some(free) = &r.cortisol_free_ug_dl {
        d.set_item("cortisol_free", free.clone().into_pyarray(py))?;
    }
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
