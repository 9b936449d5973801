//! Request pieces shared by `/api/simulate` and `/api/recommend`: the patient, days, dose model,
//! clock-timed doses and measurements, with their validation, and the curves sent back.

use std::collections::BTreeMap;

use hpa_core::HpaError;
use hpa_core::dosing::{DoseEvent, DoseModel, Regimen, check_dose_mg, parse_clock};
use hpa_core::model::circadian::DAY_MIN;
use hpa_core::patient::Patient;
use hpa_core::plant::simulate::{Plant, PlantState, Trajectory, simulate};
use serde::{Deserialize, Serialize};

use super::error::ApiError;
pub use super::limits::{
    DEFAULT_DAYS, MAX_DAYS, MAX_LIST_ITEMS, MAX_REGIMEN_ITEMS, MAX_SAMPLE_MIN,
};
use crate::app::numbers::{DoseDisplay, round_sig};
use crate::app::parse;
use crate::app::patient::{PatientSpec, parse_preset};
use crate::io::measurements::{CortisolUnit, check_series_unit, cortisol_value};

/// A patient: preset name plus parameter overrides by the paper's names.
pub fn patient_spec(preset: &str, params: &BTreeMap<String, f64>) -> Result<PatientSpec, ApiError> {
    let preset = parse_preset(preset).map_err(|e| ApiError::from_hpa("patient", &e))?;
    Ok(PatientSpec {
        preset,
        overrides: params.iter().map(|(k, v)| (k.clone(), *v)).collect(),
    })
}

/// A numerical failure (422) on the patient `preset` + `params`, with the changed parameter
/// furthest from its preset named as the likely cause.
pub fn blame_numerical(preset: &str, params: &BTreeMap<String, f64>, e: ApiError) -> ApiError {
    let hint = patient_spec(preset, params)
        .ok()
        .and_then(|s| s.furthest_override());
    match hint {
        Some(h) if e.status == axum::http::StatusCode::UNPROCESSABLE_ENTITY => ApiError {
            error: format!(
                "{}; of the changed parameters, {h} is furthest from its preset",
                e.error
            ),
            ..e
        },
        _ => e,
    }
}

/// The patient of [`patient_spec`].
pub fn build_patient(preset: &str, params: &BTreeMap<String, f64>) -> Result<Patient, ApiError> {
    patient_spec(preset, params)?
        .build()
        .map_err(|e| ApiError::from_hpa("params", &e))
}

pub use crate::io::trace::{HPA_VERSION, parameters as parameter_table};

/// `days`: 1..=14, default 6.
pub fn check_days(days: Option<u32>) -> Result<u32, ApiError> {
    let d = days.unwrap_or(DEFAULT_DAYS);
    parse::days(d, MAX_DAYS).map_err(|e| ApiError::from_hpa("days", &e))?;
    Ok(d)
}

/// `sample_min`: output sampling in (0, 60] minutes, at least 1 (default 1, the CLI's).
pub fn check_sample_min(s: Option<f64>) -> Result<f64, ApiError> {
    let s = s.unwrap_or(1.0);
    if !(s.is_finite() && (1.0..=MAX_SAMPLE_MIN).contains(&s)) {
        return Err(ApiError::field(
            "sample_min",
            format!("sample_min = {s}: expected a number of minutes from 1 to {MAX_SAMPLE_MIN}"),
        ));
    }
    Ok(s)
}

/// `dose_model`: "bolus" (default) or "oral".
pub fn parse_dose_model(s: Option<&str>) -> Result<DoseModel, ApiError> {
    match s {
        None => Ok(DoseModel::Bolus),
        Some(s) => parse::dose_model(s).map_err(|e| ApiError::from_hpa("dose_model", &e)),
    }
}

/// A daily regimen: `"hc20"`, `"hc25"`, `"none"`, `"HH:MM=mg,…"` or a list of
/// `{"clock": "HH:MM", "dose_mg": x}`.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum RegimenSpec {
    Text(String),
    Items(Vec<ClockDose>),
}

/// One dose at a clock time, every day.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClockDose {
    pub clock: String,
    pub dose_mg: f64,
}

fn too_many_regimen_items(field: &str, n: usize) -> ApiError {
    ApiError::field(
        field,
        format!("{n} doses a day: at most {MAX_REGIMEN_ITEMS} are accepted"),
    )
}

/// Parse a regimen named by `field`.
pub fn parse_regimen(field: &str, spec: Option<&RegimenSpec>) -> Result<Regimen, ApiError> {
    match spec {
        None => Ok(Regimen { items: vec![] }),
        Some(RegimenSpec::Text(s)) => {
            let r = parse::regimen(s).map_err(|e| match e {
                HpaError::InvalidSetting { detail, .. } => ApiError::field(field, detail),
                e => ApiError::field(field, e.to_string()),
            })?;
            if r.items.len() > MAX_REGIMEN_ITEMS {
                return Err(too_many_regimen_items(field, r.items.len()));
            }
            Ok(r)
        }
        Some(RegimenSpec::Items(items)) => {
            if items.len() > MAX_REGIMEN_ITEMS {
                return Err(too_many_regimen_items(field, items.len()));
            }
            let mut v = Vec::with_capacity(items.len());
            for (i, it) in items.iter().enumerate() {
                let f = format!("{field}[{i}]");
                let t = parse_clock(&it.clock)
                    .map_err(|e| ApiError::field(format!("{f}.clock"), e.to_string()))?;
                let mg = check_dose_mg(&f, it.dose_mg)
                    .map_err(|e| ApiError::field(format!("{f}.dose_mg"), e.to_string()))?;
                v.push((t, mg));
            }
            v.sort_by(|a, b| a.0.total_cmp(&b.0));
            Ok(Regimen { items: v })
        }
    }
}

/// A one-off dose on a given day (from 1) at a clock time.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DayDose {
    pub day: u32,
    pub clock: String,
    pub dose_mg: f64,
}

/// Minutes from 00:00 of day 1 for `day` (from 1, up to `days`) at `clock`.
fn day_clock(field: &str, day: u32, clock: &str, days: u32) -> Result<f64, ApiError> {
    if day == 0 || day > days {
        return Err(ApiError::field(
            format!("{field}.day"),
            format!("day {day}: expected a day from 1 to {days} (the simulated days)"),
        ));
    }
    let c =
        parse_clock(clock).map_err(|e| ApiError::field(format!("{field}.clock"), e.to_string()))?;
    Ok(f64::from(day - 1) * DAY_MIN + c)
}

/// One-off doses as events.
pub fn parse_doses(doses: &[DayDose], days: u32) -> Result<Vec<DoseEvent>, ApiError> {
    if doses.len() > MAX_LIST_ITEMS {
        return Err(ApiError::field(
            "doses",
            format!(
                "{} doses: at most {MAX_LIST_ITEMS} are accepted",
                doses.len()
            ),
        ));
    }
    doses
        .iter()
        .enumerate()
        .map(|(i, d)| {
            let f = format!("doses[{i}]");
            let t_min = day_clock(&f, d.day, &d.clock, days)?;
            let dose_mg = check_dose_mg(&f, d.dose_mg)
                .map_err(|e| ApiError::field(format!("{f}.dose_mg"), e.to_string()))?;
            Ok(DoseEvent { t_min, dose_mg })
        })
        .collect()
}

/// A measured serum cortisol on a given day (from 1) at a clock time, in µg/dL or nmol/L
/// (exactly one of the two).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Measurement {
    pub day: u32,
    pub clock: String,
    pub cortisol_ug_dl: Option<f64>,
    pub cortisol_nmol_l: Option<f64>,
}

impl Measurement {
    /// The value as written, its unit and the field that holds it.
    fn value(&self, f: &str) -> Result<(f64, CortisolUnit, String), ApiError> {
        match (self.cortisol_ug_dl, self.cortisol_nmol_l) {
            (Some(v), None) => Ok((v, CortisolUnit::UgDl, format!("{f}.cortisol_ug_dl"))),
            (None, Some(v)) => Ok((v, CortisolUnit::NmolL, format!("{f}.cortisol_nmol_l"))),
            _ => Err(ApiError::field(
                f,
                "give exactly one of cortisol_ug_dl and cortisol_nmol_l",
            )),
        }
    }
}

/// Measurements as `(t_min, cortisol µg/dL)`, sorted by time. Each value is checked for its unit
/// as `hpa fit` checks a measurements file (positive, plausible for the unit; a series in
/// nmol/L that never reaches 40 looks like µg/dL).
pub fn parse_measurements(ms: &[Measurement], days: u32) -> Result<Vec<(f64, f64)>, ApiError> {
    if ms.len() > MAX_LIST_ITEMS {
        return Err(ApiError::field(
            "measurements",
            format!(
                "{} measurements: at most {MAX_LIST_ITEMS} are accepted",
                ms.len()
            ),
        ));
    }
    let mut written = Vec::with_capacity(ms.len());
    let mut unit_of_series = None;
    let mut v = ms
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let f = format!("measurements[{i}]");
            let t = day_clock(&f, m.day, &m.clock, days)?;
            let (value, unit, field) = m.value(&f)?;
            if unit_of_series.is_some_and(|u| u != unit) {
                return Err(ApiError::field(
                    field,
                    "every measurement must be in the same unit",
                ));
            }
            unit_of_series = Some(unit);
            let ug_dl = cortisol_value(&field, unit, value)
                .map_err(|e| ApiError::field(&field, e.to_string()))?;
            written.push(value);
            Ok((t, ug_dl))
        })
        .collect::<Result<Vec<_>, _>>()?;
    if let Some(unit) = unit_of_series {
        check_series_unit("measurements", unit, &written)
            .map_err(|e| ApiError::field("measurements", e.to_string()))?;
    }
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(v)
}

/// Initial state: `"equilibrium"` (default) or `[CRH, ACTH, cortisol]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum InitialSpec {
    Named(String),
    State([f64; 3]),
}

/// The initial plant state of `patient`.
pub fn initial_state(
    patient: &Patient,
    spec: Option<&InitialSpec>,
) -> Result<PlantState, ApiError> {
    let given = match spec {
        None => None,
        Some(InitialSpec::Named(s)) if s == "equilibrium" => None,
        Some(InitialSpec::Named(s)) => {
            return Err(ApiError::field(
                "initial",
                format!("`{s}`: expected \"equilibrium\" or [CRH, ACTH, cortisol]"),
            ));
        }
        Some(InitialSpec::State(x)) => Some(*x),
    };
    parse::initial_state(patient, given).map_err(|e| ApiError::from_hpa("params", &e))
}

/// Simulate a patient under `events` from `x0` for `days`, sampled every `sample_min`.
pub fn run_simulation(
    patient: &Patient,
    dose_model: DoseModel,
    x0: PlantState,
    events: &[DoseEvent],
    days: u32,
    sample_min: f64,
) -> Result<Trajectory, ApiError> {
    let plant = Plant::new(patient, dose_model);
    simulate(&plant, x0, events, f64::from(days) * DAY_MIN, sample_min)
        .map_err(|e| ApiError::from_hpa("params", &e))
}

/// Curves as columns, ready for a chart.
#[derive(Debug, Clone, Serialize, Default)]
pub struct Curves {
    pub t_min: Vec<f64>,
    pub crh: Vec<f64>,
    pub acth: Vec<f64>,
    pub cortisol: Vec<f64>,
    pub dose_mg: Vec<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference: Option<Vec<f64>>,
}

impl Curves {
    /// Every `step`-th sample of a trajectory (plus the last); doses in between are added to the
    /// kept sample at or after them, so the dose column still sums to the doses given.
    pub fn from_trajectory(tr: &Trajectory, step: usize, reference: Option<&[f64]>) -> Self {
        let step = step.max(1);
        let n = tr.t_min.len();
        let mut c = Curves {
            reference: reference.map(|_| Vec::new()),
            ..Default::default()
        };
        let mut pending = 0.0;
        for i in 0..n {
            pending += tr.dose_mg[i];
            if i % step == 0 || i + 1 == n {
                c.t_min.push(tr.t_min[i]);
                c.crh.push(round_sig(tr.x[i][0], 5));
                c.acth.push(round_sig(tr.x[i][1], 5));
                c.cortisol.push(round_sig(tr.x[i][2], 5));
                c.dose_mg.push(round_sig(pending, 6));
                pending = 0.0;
                if let (Some(r), Some(out)) = (reference, c.reference.as_mut()) {
                    out.push(r.get(i).map_or(f64::NAN, |v| round_sig(*v, 5)));
                }
            }
        }
        c
    }
}

/// Measured against predicted cortisol.
#[derive(Debug, Clone, Serialize)]
pub struct MeasurementComparison {
    /// What the prediction is: the curve the measurements were compared with.
    pub compared_with: String,
    pub points: Vec<MeasuredPoint>,
    /// Mean of measured minus predicted [µg/dL].
    pub mean_difference_ug_dl: f64,
    /// Root mean square of measured minus predicted [µg/dL].
    pub rmse_ug_dl: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct MeasuredPoint {
    pub day: u32,
    pub clock: String,
    pub t_min: f64,
    pub measured_ug_dl: f64,
    pub predicted_ug_dl: f64,
}

/// Mismatch above which the API warns that the model may not fit the patient [µg/dL].
pub const MISMATCH_WARN_UG_DL: f64 = 3.0;

/// Compare measurements with the trajectory `tr` (named `what`); `None` without measurements.
pub fn compare_measurements(
    measured: &[(f64, f64)],
    tr: &Trajectory,
    what: &str,
) -> Option<MeasurementComparison> {
    if measured.is_empty() {
        return None;
    }
    let points: Vec<MeasuredPoint> = measured
        .iter()
        .map(|&(t, y)| MeasuredPoint {
            day: (t / DAY_MIN).floor() as u32 + 1,
            clock: hpa_core::dosing::format_clock(t),
            t_min: t,
            measured_ug_dl: y,
            predicted_ug_dl: round_sig(tr.cortisol_at(t), 5),
        })
        .collect();
    let n = points.len() as f64;
    let diffs = points.iter().map(|p| p.measured_ug_dl - p.predicted_ug_dl);
    let mean = diffs.clone().sum::<f64>() / n;
    let rmse = (diffs.map(|d| d * d).sum::<f64>() / n).sqrt();
    Some(MeasurementComparison {
        compared_with: what.to_string(),
        points,
        mean_difference_ug_dl: round_sig(mean, 4),
        rmse_ug_dl: round_sig(rmse, 4),
    })
}

/// The warning for a measurement mismatch, if it is large.
pub fn mismatch_warning(c: &MeasurementComparison) -> Option<String> {
    (c.rmse_ug_dl > MISMATCH_WARN_UG_DL).then(|| {
        format!(
            "The measured cortisol differs from the model's prediction ({}) by {} µg/dL RMS \
             (measured minus predicted on average {} µg/dL): the model may not fit this patient; \
             check the measurements, or fit the patient to them (POST /api/fit, \
             `hpa fit`) and plan from the fitted patient.",
            c.compared_with, c.rmse_ug_dl, c.mean_difference_ug_dl
        )
    })
}

/// Sum of doses per day (day 1 first) for `days` days, to 6 significant digits (the schedule's
/// precision; the sum of many small doses would otherwise show as 143.9999999999961).
pub fn daily_totals(events: &[DoseEvent], days: u32) -> Vec<f64> {
    let mut v = vec![0.0; days as usize];
    for e in events {
        let d = (e.t_min / DAY_MIN).floor() as usize;
        if let Some(slot) = v.get_mut(d.min(days as usize - 1)) {
            *slot += e.dose_mg;
        }
    }
    v.into_iter().map(|t| round_sig(t, 6)).collect()
}

/// One dose of a schedule, as a patient takes it.
#[derive(Debug, Clone, Serialize)]
pub struct ScheduleItem {
    /// Day from 1.
    pub day: u32,
    /// Clock time `HH:MM`.
    pub clock: String,
    /// Minutes from 00:00 of day 1.
    pub t_min: f64,
    pub dose_mg: f64,
    /// The dose as whole and half 5/10/20 mg tablets ("1½ × 10 mg"); `null` if no tablets make it.
    pub tablets: Option<String>,
}

impl ScheduleItem {
    /// A dose as given (to 6 significant digits).
    pub fn new(t_min: f64, dose_mg: f64) -> Self {
        Self::with_dose(t_min, round_sig(dose_mg, 6))
    }

    /// A planned dose as `display` shows it (to the dose step's precision).
    pub fn shown(t_min: f64, dose_mg: f64, display: DoseDisplay) -> Self {
        Self::with_dose(t_min, display.value(dose_mg))
    }

    fn with_dose(t_min: f64, dose_mg: f64) -> Self {
        ScheduleItem {
            day: (t_min / DAY_MIN).floor() as u32 + 1,
            clock: hpa_core::dosing::format_clock(t_min),
            t_min,
            dose_mg,
            tablets: super::tablets::format_tablets(dose_mg),
        }
    }
}
