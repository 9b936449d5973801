//! `hpa.next`: the next workflow (`hpa next`) with Python values in and out.

use hpa::app::next::{DEFAULT_DAYS, MAX_HISTORY, NextRequest, next as run};
use hpa::app::settings::Bounds;
use hpa::app::{Field, parse};
use hpa_core::dosing::format_clock;
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert;
use crate::error::{Sources, app_err};
use crate::interrupt::interruptible;
use crate::patient::PyPatient;
use crate::simulate::frame;
use crate::values::{self, ControllerKw};

/// The next doses from a patient's history (`hpa next`): the controller stepped through the
/// doses taken and the cortisol measured, then asked for the doses of the next `days` days.
///
/// `reference` and the controller keywords as in `mpc`. `doses`: the doses taken, a CSV file
/// (day,time,dose_mg) or (day, "HH:MM", dose_mg) rows, day 1 the first day of the history;
/// `measurements`: a CSV file or (day, "HH:MM", value) rows with `unit` ("ug_dl" or "nmol_l");
/// `now` ("DAY,HH:MM"; default the last dose or measurement); `days` (1).
///
/// Returns `doses` (`day`, `clock`, `t_min`, `dose_mg` as shown, to the dose step's precision),
/// `now_t_min` (the controller's sample now went to) and `events`.
#[pyfunction]
#[pyo3(signature = (patient, reference, *, doses=None, measurements=None, unit=None, now=None, days=DEFAULT_DAYS, preset=None, ts_min=None, horizon=None, control_horizon=None, quantize=None, dose_step_mg=None, max_dose_mg=None, daily_max_mg=None, daily_min_mg=None, dose_times=None, dose_model=None, w_y=None, w_u=None, waking=None, min_doses_per_day=None, largest_first=None, bedtime=None, last_dose_before_bed_h=None, max_daily_change_mg=None, overrides=None, as_frame=false))]
#[allow(clippy::too_many_arguments)]
pub fn next<'py>(
    py: Python<'py>,
    patient: &Bound<'py, PyPatient>,
    reference: &Bound<'py, PyAny>,
    doses: Option<&Bound<'py, PyAny>>,
    measurements: Option<&Bound<'py, PyAny>>,
    unit: Option<&str>,
    now: Option<&str>,
    days: u32,
    preset: Option<String>,
    ts_min: Option<f64>,
    horizon: Option<usize>,
    control_horizon: Option<usize>,
    quantize: Option<String>,
    dose_step_mg: Option<f64>,
    max_dose_mg: Option<f64>,
    daily_max_mg: Option<f64>,
    daily_min_mg: Option<f64>,
    dose_times: Option<Bound<'py, PyAny>>,
    dose_model: Option<String>,
    w_y: Option<f64>,
    w_u: Option<f64>,
    waking: Option<String>,
    min_doses_per_day: Option<usize>,
    largest_first: Option<bool>,
    bedtime: Option<String>,
    last_dose_before_bed_h: Option<f64>,
    max_daily_change_mg: Option<f64>,
    overrides: Option<Bound<'py, PyAny>>,
    as_frame: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let mut src = Sources::default();
    let kw = ControllerKw {
        preset,
        ts_min,
        horizon,
        control_horizon,
        quantize,
        dose_step_mg,
        max_dose_mg,
        daily_max_mg,
        daily_min_mg,
        dose_times,
        dose_model,
        w_y,
        w_u,
        clinical: values::ClinicalKw {
            waking,
            min_doses_per_day,
            largest_first,
            bedtime,
            last_dose_before_bed_h,
            max_daily_change_mg,
            overrides,
            max_low_risk: None,
        },
    };
    let mut req = NextRequest::new(
        patient.get().spec.clone(),
        values::reference(reference, &mut src)?,
    );
    req.controller = kw.input()?;
    req.doses = values::doses(Field::Doses, doses, &mut src)?;
    req.measurements = values::measurements(measurements, unit, MAX_HISTORY, &mut src)?;
    req.now_t_min = now
        .map(|t| parse::day_clock(Field::Now, t, MAX_HISTORY))
        .transpose()
        .map_err(app_err)?;
    req.days = days;
    let r = interruptible(py, || run(&req, &Bounds::default()))?.map_err(|e| src.error(e))?;
    let shown = r.shown();
    let d = PyDict::new(py);
    d.set_item("day", r.doses.iter().map(|x| x.day).collect::<Vec<_>>())?;
    d.set_item(
        "clock",
        r.doses
            .iter()
            .map(|x| format_clock(x.clock_min))
            .collect::<Vec<_>>(),
    )?;
    d.set_item(
        "t_min",
        r.doses
            .iter()
            .map(|x| x.t_min)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    let mg: Vec<f64> = r.doses.iter().map(|x| shown.value(x.dose_mg)).collect();
    d.set_item("dose_mg", mg.into_pyarray(py))?;
    let out = PyDict::new(py);
    out.set_item("doses", frame(py, d, as_frame)?)?;
    out.set_item("now_t_min", r.now_t_min)?;
    out.set_item("events", convert::events(py, &r.events)?)?;
    Ok(out)
}
