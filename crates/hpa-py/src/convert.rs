//! Rust results as Python values: numpy arrays, dicts with the keys of the CLI's files, events.

use hpa_core::control::{DoseDecision, Estimate, Event};
use hpa_core::dosing::format_clock;
use hpa_core::plant::simulate::Trajectory;
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A JSON value (the CLI's `summary.json`, `hpa equilibrium --json`) as Python objects, through
/// `json.loads` of the same text the CLI writes.
pub fn json<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(v).map_err(|e| error::file_err(e.into()))?;
    py.import("json")?.call_method1("loads", (text,))
}

use crate::error;

/// A trajectory as the CLI's CSV columns `t_min, crh, acth, cortisol, <name>, dose_mg`, each a
/// numpy array.
pub fn trajectory<'py>(
    py: Python<'py>,
    tr: &Trajectory,
    name: &str,
    column: Vec<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let hormone = |i: usize| tr.x.iter().map(|x| x[i]).collect::<Vec<f64>>();
    d.set_item("t_min", tr.t_min.clone().into_pyarray(py))?;
    d.set_item("crh", hormone(0).into_pyarray(py))?;
    d.set_item("acth", hormone(1).into_pyarray(py))?;
    d.set_item("cortisol", hormone(2).into_pyarray(py))?;
    d.set_item(name, column.into_pyarray(py))?;
    d.set_item("dose_mg", tr.dose_mg.clone().into_pyarray(py))?;
    Ok(d)
}

/// One dosing decision: day (from 1), clock `HH:MM`, `t_min`, `dose_mg`, the QP's
/// `continuous_mg` (NaN when it failed) and whether the fallback decided.
pub fn decision<'py>(py: Python<'py>, d: &DoseDecision) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("day", d.day)?;
    out.set_item("clock", format_clock(d.clock_min))?;
    out.set_item("t_min", d.t_min)?;
    out.set_item("dose_mg", d.dose_mg)?;
    out.set_item("continuous_mg", d.continuous_mg)?;
    out.set_item("fallback", d.fallback)?;
    out.set_item("qp_status", d.qp_status.name())?;
    out.set_item("qp_iterations", d.qp_iterations)?;
    out.set_item("qp_attempts", d.qp_attempts)?;
    Ok(out)
}

/// The filter's estimate: `t_min`, `cortisol_ug_dl`, `disturbance_ug_dl`.
pub fn estimate<'py>(py: Python<'py>, e: &Estimate) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("t_min", e.t_min)?;
    out.set_item("cortisol_ug_dl", e.cortisol_ug_dl)?;
    out.set_item("disturbance_ug_dl", e.disturbance_ug_dl)?;
    Ok(out)
}

/// An event: `kind`, `message` (the text the CLI prints as a note) and its fields.
pub fn event<'py>(py: Python<'py>, e: &Event) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("message", e.to_string())?;
    match e {
        Event::InfeasibleReference {
            reference_mean_ug_dl,
            highest_ug_dl,
            deliverable_daily_mg,
            daily_max_mg,
            doses_per_day,
            max_dose_mg,
            dose_step_mg,
        } => {
            out.set_item("kind", "infeasible_reference")?;
            out.set_item("reference_mean_ug_dl", reference_mean_ug_dl)?;
            out.set_item("highest_ug_dl", highest_ug_dl)?;
            out.set_item("deliverable_daily_mg", deliverable_daily_mg)?;
            out.set_item("daily_max_mg", daily_max_mg)?;
            out.set_item("doses_per_day", doses_per_day)?;
            out.set_item("max_dose_mg", max_dose_mg)?;
            out.set_item("dose_step_mg", dose_step_mg)?;
        }
        Event::NoDosePossible {
            max_dose_mg,
            daily_max_mg,
        } => {
            out.set_item("kind", "no_dose_possible")?;
            out.set_item("max_dose_mg", max_dose_mg)?;
            out.set_item("daily_max_mg", daily_max_mg)?;
        }
        Event::DailyMinimumUnreachable {
            day,
            daily_min_mg,
            given_mg,
        } => {
            out.set_item("kind", "daily_minimum_unreachable")?;
            out.set_item("day", day)?;
            out.set_item("daily_min_mg", daily_min_mg)?;
            out.set_item("given_mg", given_mg)?;
        }
        Event::NoDoseDays {
            days,
            largest_continuous_mg,
            dose_step_mg,
            quantize,
            ..
        } => {
            out.set_item("kind", "no_dose_days")?;
            out.set_item("quantize", quantize.name())?;
            out.set_item("days", days.clone())?;
            out.set_item("largest_continuous_mg", largest_continuous_mg)?;
            out.set_item("dose_step_mg", dose_step_mg)?;
        }
        Event::OutsideGuideline { days } => {
            out.set_item("kind", "outside_guideline")?;
            out.set_item("days", days.iter().map(|d| d.0).collect::<Vec<_>>())?;
            out.set_item("totals_mg", days.iter().map(|d| d.1).collect::<Vec<_>>())?;
        }
        Event::QpFailed {
            day,
            clock_min,
            error,
            fallback_mg,
        } => {
            out.set_item("kind", "qp_failed")?;
            out.set_item("day", day)?;
            out.set_item("clock", format_clock(*clock_min))?;
            out.set_item("error", error.to_string())?;
            out.set_item("fallback_mg", fallback_mg)?;
        }
        Event::ExactCapped {
            day,
            clock_min,
            max_nodes,
        } => {
            out.set_item("kind", "exact_capped")?;
            out.set_item("day", day)?;
            out.set_item("clock", format_clock(*clock_min))?;
            out.set_item("max_nodes", max_nodes)?;
        }
        // The clinical design's events (their fields come to Python with the application layer).
        Event::HardStopOverridden(_) => out.set_item("kind", "hard_stop_overridden")?,
        Event::DoseTimeAfterBedtimeLimit { .. } => {
            out.set_item("kind", "dose_time_after_bedtime_limit")?
        }
        Event::ClinicalFallback { .. } => out.set_item("kind", "clinical_fallback")?,
        Event::RiskLimitUnreachable { .. } => out.set_item("kind", "risk_limit_unreachable")?,
        Event::PosteriorRisk { .. } => out.set_item("kind", "posterior_risk")?,
        Event::NoDosePlanned { .. } => out.set_item("kind", "no_dose_planned")?,
    }
    Ok(out)
}

/// A list of events as dicts.
pub fn events<'py>(py: Python<'py>, es: &[Event]) -> PyResult<Vec<Bound<'py, PyDict>>> {
    es.iter().map(|e| event(py, e)).collect()
}
