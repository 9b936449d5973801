//! `POST /api/next`: the controller at the bedside (the application's next workflow, `hpa
//! next`): stepped through the doses the patient took and the cortisol measured, then the doses
//! of the next days, assuming they are followed and nothing more is measured.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::error::ApiError;
use super::limits::SETTINGS_BOUNDS;
use super::recommend::controller_input;
use super::render::PlannedDose;
use super::request::{
    ClockList, DayDose, HPA_VERSION, Measurement, ReferenceJson, ScheduleItem, app_error,
    day_doses, measurements, parameter_table, patient_spec, reference,
};
use super::warnings::is_at;
use crate::app::next::{DEFAULT_DAYS, MAX_HISTORY, NextRequest, NextResult, next as run};
use crate::app::reference::Goal;
use crate::app::settings::ControllerView;
use crate::app::{Field, parse};

/// The request body. `patient`, `reference` and a history (`doses`, `measurements` or `now`)
/// are required.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NextBody {
    pub patient: String,
    #[serde(default)]
    pub params: BTreeMap<String, f64>,
    /// `linear` or `binding`; absent: the preset's.
    pub kinetics: Option<String>,
    /// The patient's CBG [nmol/L] (binding kinetics); absent: the population's.
    pub cbg_nmol_l: Option<f64>,
    pub reference: ReferenceJson,
    pub preset: Option<String>,
    pub dose_step_mg: Option<f64>,
    pub max_dose_mg: Option<f64>,
    pub daily_max_mg: Option<f64>,
    pub daily_min_mg: Option<f64>,
    pub dose_times: Option<ClockList>,
    pub quantize: Option<String>,
    pub horizon: Option<usize>,
    pub control_horizon: Option<usize>,
    pub ts_min: Option<f64>,
    pub dose_model: Option<String>,
    pub w_y: Option<f64>,
    pub w_u: Option<f64>,
    /// Clinical preset: waking hours `"HH:MM-HH:MM"` (09:00-20:00).
    pub waking: Option<String>,
    /// Clinical hard stops (docs/clinical.md); beyond the guideline only with `overrides`.
    pub min_doses_per_day: Option<usize>,
    pub largest_first: Option<bool>,
    /// `"HH:MM"` (23:00).
    pub bedtime: Option<String>,
    pub last_dose_before_bed_h: Option<f64>,
    pub max_daily_change_mg: Option<f64>,
    /// Hard stops loosened explicitly: `["daily-max", …]` or `"daily-max,…"`.
    pub overrides: Option<ClockList>,
    /// Doses taken, day 1 the first day of the history.
    #[serde(default)]
    pub doses: Vec<DayDose>,
    #[serde(default)]
    pub measurements: Vec<Measurement>,
    /// Now as `"DAY,HH:MM"` (default: the last dose or measurement).
    pub now: Option<String>,
    /// Days of recommendations from now (1–30, default 1).
    pub days: Option<u32>,
}

/// The response body.
#[derive(Debug, Clone, Serialize)]
pub struct NextResponse {
    pub hpa_version: &'static str,
    pub patient: String,
    pub parameters: BTreeMap<&'static str, f64>,
    /// The instant the recommendation is made from (the controller's sample now went to).
    pub now: ScheduleItem,
    pub settings: ControllerView,
    pub goal: Goal,
    pub doses: Vec<PlannedDose>,
    pub daily_totals_mg: Vec<f64>,
    /// What the recommendation must report, in words.
    pub notes: Vec<String>,
}

/// The application's request of a body.
pub fn request(body: &NextBody) -> Result<NextRequest, ApiError> {
    let mut req = NextRequest::new(
        patient_spec(
            &body.patient,
            &body.params,
            body.kinetics.as_deref(),
            body.cbg_nmol_l,
        )?,
        reference(&body.reference)?,
    );
    req.controller = controller_input!(body)?;
    req.doses = day_doses(&body.doses)?;
    req.measurements = measurements(&body.measurements, MAX_HISTORY)?;
    req.now_t_min = body
        .now
        .as_deref()
        .map(|t| parse::day_clock(Field::Now, t, MAX_HISTORY))
        .transpose()
        .map_err(app_error)?;
    req.days = body.days.unwrap_or(DEFAULT_DAYS);
    Ok(req)
}

/// Validate, step through the history, answer.
pub fn next(body: &NextBody) -> Result<NextResponse, ApiError> {
    let req = request(body)?;
    let r = run(&req, &SETTINGS_BOUNDS).map_err(app_error)?;
    Ok(response(body, &r))
}

fn response(body: &NextBody, r: &NextResult) -> NextResponse {
    let shown = r.shown();
    let doses: Vec<PlannedDose> = r
        .doses
        .iter()
        .map(|d| PlannedDose {
            item: ScheduleItem::shown(d.t_min, d.dose_mg, shown),
            continuous_mg: d
                .continuous_mg
                .is_finite()
                .then(|| crate::app::numbers::round_sig(d.continuous_mg, 4)),
            fallback: d.fallback,
            qp_status: d.qp_status.name(),
            at_dose_limit: is_at(d.dose_mg, r.settings.max_dose_mg),
        })
        .collect();
    let mut totals: BTreeMap<u32, f64> = BTreeMap::new();
    for d in &r.doses {
        *totals.entry(d.day).or_default() += d.dose_mg;
    }
    NextResponse {
        hpa_version: HPA_VERSION,
        patient: body.patient.clone(),
        parameters: parameter_table(&r.patient),
        now: ScheduleItem::new(r.now_t_min, 0.0),
        settings: ControllerView::from(&r.settings),
        goal: r.goal.clone(),
        doses,
        daily_totals_mg: totals.values().map(|t| shown.value(*t)).collect(),
        notes: r.events.iter().map(|e| e.to_string()).collect(),
    }
}
