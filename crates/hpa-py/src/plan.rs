//! `hpa.mpc`: the plan workflow (`hpa mpc`) with Python values in and out.

use hpa::app::Field;
use hpa::app::plan::{DEFAULT_DAYS, PlanRequest, PlanResult, plan};
use hpa::app::settings::{Bounds, ScenarioInput};
use hpa::app::start::Start;
use hpa_core::dosing::format_clock;
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert;
use crate::error::Sources;
use crate::interrupt::interruptible;
use crate::patient::PyPatient;
use crate::simulate::frame;
use crate::values::{self, ControllerKw};

/// Recommend doses by MPC in closed loop with the simulated patient (`hpa mpc`).
///
/// `reference`: a level [µg/dL], "sin", "healthy", a CSV file `t_min,cortisol` or (t_min,
/// cortisol) points. The controller: `preset` ("clinical", the default, "recommended" or
/// "paper"), `dose_step_mg`, `max_dose_mg`, `daily_max_mg`, `daily_min_mg`, `dose_times`
/// ("08:00,14:00" or a list), `dose_model` (default the preset's); the clinical design's hard
/// stops `waking` ("09:00-20:00"), `min_doses_per_day`, `largest_first`, `bedtime`,
/// `last_dose_before_bed_h`, `max_daily_change_mg`, `overrides` (stops set beyond the guideline)
/// and, with a posterior, `max_low_risk`; the QP presets' `ts_min`, `horizon`,
/// `control_horizon`, `quantize`, `w_y`, `w_u`. The run: `days` (6), `measure_times`, `noise_sd` [µg/dL], `seed` (noise and
/// posterior draws), `start_regimen` (start from that regimen's periodic steady state),
/// `posterior` (the result of `hpa.fit` or a fit.json path: the schedule is evaluated on 200
/// posterior draws).
///
/// Returns `trajectory` (trajectory.csv's columns: `t_min, crh, acth, cortisol, reference,
/// dose_mg`, numpy arrays, one row per minute), `doses` (one row per dosing opportunity: `day`,
/// `clock`, `t_min`, `dose_mg`, `continuous_mg`, `fallback`), `summary` (summary.json as a dict),
/// `events` (what the run must report) and, with a posterior, `band` (band.csv's columns).
#[pyfunction]
#[pyo3(signature = (patient, reference, *, preset=None, days=DEFAULT_DAYS, ts_min=None, horizon=None, control_horizon=None, quantize=None, dose_step_mg=None, max_dose_mg=None, daily_max_mg=None, daily_min_mg=None, dose_times=None, dose_model=None, w_y=None, w_u=None, waking=None, min_doses_per_day=None, largest_first=None, bedtime=None, last_dose_before_bed_h=None, max_daily_change_mg=None, overrides=None, max_low_risk=None, measure_times=None, noise_sd=None, seed=None, start_regimen=None, posterior=None, as_frame=false))]
#[allow(clippy::too_many_arguments)]
pub fn mpc<'py>(
    py: Python<'py>,
    patient: &Bound<'py, PyPatient>,
    reference: &Bound<'py, PyAny>,
    preset: Option<String>,
    days: u32,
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
    max_low_risk: Option<f64>,
    measure_times: Option<&Bound<'py, PyAny>>,
    noise_sd: Option<f64>,
    seed: Option<u64>,
    start_regimen: Option<&Bound<'py, PyAny>>,
    posterior: Option<&Bound<'py, PyAny>>,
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
            max_low_risk,
        },
    };
    let mut req = PlanRequest::new(
        patient.get().spec.clone(),
        values::reference(reference, &mut src)?,
    );
    req.controller = kw.input()?;
    req.scenario = ScenarioInput {
        measure_times_min: values::clocks(Field::MeasureTimes, measure_times)?,
        noise_sd_ug_dl: noise_sd,
        seed,
    };
    req.days = days;
    if let Some(r) = start_regimen.filter(|r| !r.is_none()) {
        req.start = Start::Regimen(values::regimen(Field::StartRegimen, r)?);
    }
    req.posterior = values::posterior(posterior, &mut src)?;
    let r = interruptible(py, || plan(&req, &Bounds::default()))?.map_err(|e| src.error(e))?;
    result(py, &req, &r, as_frame)
}

/// The plan as Python values.
fn result<'py>(
    py: Python<'py>,
    req: &PlanRequest,
    r: &PlanResult,
    as_frame: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let run = &r.run;
    let out = PyDict::new(py);
    let tr = convert::trajectory(
        py,
        &run.trajectory,
        "reference",
        run.reference_ug_dl.clone(),
    )?;
    out.set_item("trajectory", frame(py, tr, as_frame)?)?;
    let doses = PyDict::new(py);
    let col =
        |f: fn(&hpa_core::DoseDecision) -> f64| run.decisions.iter().map(f).collect::<Vec<_>>();
    doses.set_item(
        "day",
        run.decisions.iter().map(|d| d.day).collect::<Vec<_>>(),
    )?;
    doses.set_item(
        "clock",
        run.decisions
            .iter()
            .map(|d| format_clock(d.clock_min))
            .collect::<Vec<_>>(),
    )?;
    doses.set_item("t_min", col(|d| d.t_min).into_pyarray(py))?;
    doses.set_item("dose_mg", col(|d| d.dose_mg).into_pyarray(py))?;
    doses.set_item("continuous_mg", col(|d| d.continuous_mg).into_pyarray(py))?;
    doses.set_item(
        "fallback",
        run.decisions.iter().map(|d| d.fallback).collect::<Vec<_>>(),
    )?;
    out.set_item("doses", frame(py, doses, as_frame)?)?;
    out.set_item("summary", convert::json(py, &r.summary(req))?)?;
    out.set_item("events", convert::events(py, &run.events)?)?;
    if let Some(ev) = &r.posterior {
        let band = PyDict::new(py);
        band.set_item("t_min", ev.evaluation.t_min.clone().into_pyarray(py))?;
        band.set_item("cortisol_p05", ev.evaluation.p05.clone().into_pyarray(py))?;
        band.set_item("cortisol_p50", ev.evaluation.p50.clone().into_pyarray(py))?;
        band.set_item("cortisol_p95", ev.evaluation.p95.clone().into_pyarray(py))?;
        out.set_item("band", frame(py, band, as_frame)?)?;
    }
    Ok(out)
}
