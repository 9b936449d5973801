//! The compare workflow: candidate daily regimens for one patient side by side, from the same
//! start, each with its metrics against the goal and, when cortisol was measured, the measured
//! values against that regimen's prediction.

use hpa_core::control::reference::Reference;
use hpa_core::control::zone::{ClockWindow, Zone};
use hpa_core::dosing::{DoseModel, Regimen, format_clock};
use hpa_core::metrics::{ClinicalMetrics, Metrics, clinical_metrics, metrics};
use hpa_core::model::circadian::DAY_MIN;
use hpa_core::patient::Patient;
use hpa_core::plant::simulate::{Plant, PlantState, Trajectory, simulate};
use serde::Serialize;

use super::error::{Error, Field, Result};
use super::numbers::round_sig;
use super::parse;
use super::patient::PatientSpec;
use super::reference::{Goal, ReferenceSpec};
use super::settings::Bounds;
use super::start::Start;
use crate::io::measurements::MeasuredCortisol;

/// Longest comparison [days].
pub const MAX_DAYS: u32 = super::simulate::MAX_DAYS;
/// Sampling of the compared trajectories [min].
pub const SAMPLE_MIN: f64 = 1.0;

/// A regimen and the name it is shown under.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedRegimen {
    pub name: String,
    pub regimen: Regimen,
}

impl NamedRegimen {
    /// `hc20`, `hc25` or `HH:MM=mg,…`, named as written.
    pub fn parse(field: Field, index: usize, text: &str) -> Result<Self> {
        let regimen = Regimen::parse(text)
            .map_err(|e| Error::entry(field, index, None, super::error::core_detail(e)))?;
        Ok(NamedRegimen {
            name: text.trim().to_string(),
            regimen,
        })
    }
}

/// What to compare.
#[derive(Debug, Clone, PartialEq)]
pub struct CompareRequest {
    pub patient: PatientSpec,
    pub regimens: Vec<NamedRegimen>,
    pub days: u32,
    /// `None`: the preset's.
    pub dose_model: Option<DoseModel>,
    pub start: Start,
    /// The goal the metrics are computed against.
    pub reference: ReferenceSpec,
    /// Cortisol measured (compared with each candidate's prediction of total cortisol; free
    /// and salivary values as the total at which they read, [`super::history::as_total`]).
    pub measurements: Vec<MeasuredCortisol>,
    /// Waking hours of the clinical measures (09:00–20:00).
    pub waking: ClockWindow,
}

impl CompareRequest {
    /// `regimens` for `patient`: 6 days from the untreated equilibrium, goal 10 µg/dL.
    pub fn new(patient: PatientSpec, regimens: Vec<NamedRegimen>) -> Self {
        CompareRequest {
            patient,
            regimens,
            days: super::simulate::DEFAULT_DAYS,
            dose_model: None,
            start: Start::Untreated,
            reference: ReferenceSpec::default(),
            measurements: vec![],
            waking: ClockWindow::WAKING,
        }
    }
}

/// One candidate's run.
#[derive(Debug, Clone)]
pub struct Candidate {
    pub name: String,
    pub regimen: Regimen,
    pub daily_total_mg: f64,
    /// From day 2 (or day 1 of a one-day run), against the goal.
    pub metrics: Metrics,
    /// The clinical outcome measures against the zone around the goal (from day 2).
    pub clinical: ClinicalMetrics,
    pub trajectory: Trajectory,
    /// The goal on the trajectory's samples [µg/dL].
    pub reference_ug_dl: Vec<f64>,
    pub measured: Option<MeasurementComparison>,
}

/// A comparison.
#[derive(Debug, Clone)]
pub struct CompareResult {
    pub patient: Patient,
    pub dose_model: DoseModel,
    pub goal: Goal,
    pub start: PlantState,
    pub candidates: Vec<Candidate>,
    /// The zone the clinical measures are read against (the goal's, with its waking hours).
    pub zone: Zone,
}

/// Spacing of the zone's daily table in the record [min].
pub const ZONE_STEP_MIN: f64 = 5.0;

/// Run every candidate of `req` within `bounds`.
pub fn compare(req: &CompareRequest, bounds: &Bounds) -> Result<CompareResult> {
    let patient = req.patient.build()?;
    parse::days(req.days, bounds.days(MAX_DAYS))?;
    if req.regimens.is_empty() {
        return Err(Error::setting(
            Field::Regimens,
            "none given: expected at least one regimen",
        ));
    }
    let (reference, goal) = req.reference.build()?;
    let dose_model = req.patient.dose_model(req.dose_model);
    let start = req
        .start
        .plant_state(&patient, dose_model)
        .map_err(|e| req.patient.blame(e))?;
    let measured = super::history::as_total(&req.measurements, &patient)?;
    let candidates = req
        .regimens
        .iter()
        .map(|r| candidate(req, &patient, dose_model, start, &reference, r, &measured))
        .collect::<Result<Vec<_>>>()?;
    Ok(CompareResult {
        patient,
        dose_model,
        goal,
        start,
        candidates,
        zone: Zone::new(reference, req.waking),
    })
}

fn candidate(
    req: &CompareRequest,
    patient: &Patient,
    dose_model: DoseModel,
    start: PlantState,
    reference: &Reference,
    r: &NamedRegimen,
    measured: &[MeasuredCortisol],
) -> Result<Candidate> {
    let tr = simulate(
        &Plant::new(patient, dose_model),
        start,
        &r.regimen.events(req.days),
        f64::from(req.days) * DAY_MIN,
        SAMPLE_MIN,
    )
    .map_err(|e| req.patient.explain(e))?;
    let reference_ug_dl = tr.sample(|t| reference.value(t));
    Ok(Candidate {
        name: r.name.clone(),
        regimen: r.regimen.clone(),
        daily_total_mg: r.regimen.daily_total_mg(),
        metrics: metrics(&tr, &reference_ug_dl),
        clinical: clinical_metrics(&tr, &Zone::new(reference.clone(), req.waking), req.days),
        measured: compare_measurements(measured, &tr, &r.name),
        trajectory: tr,
        reference_ug_dl,
    })
}

impl CompareResult {
    /// The record of a comparison (`hpa compare`'s JSON): what ran and, per candidate, its daily
    /// total, metrics and measurement comparison.
    pub fn record(&self, req: &CompareRequest) -> serde_json::Value {
        let candidates: Vec<_> = self
            .candidates
            .iter()
            .map(|c| {
                serde_json::json!({
                    "name": c.name,
                    "daily_total_mg": c.daily_total_mg,
                    "metrics": metrics_json(&c.metrics),
                    "clinical": super::plan::clinical_json(&c.clinical),
                    "measurements": c.measured,
                })
            })
            .collect();
        serde_json::json!({
            "hpa_version": crate::io::trace::HPA_VERSION,
            "patient": self.patient.preset.name(),
            "parameters": crate::io::trace::parameters(&self.patient),
            "dose_model": self.dose_model.name(),
            "days": req.days,
            "start": req.start.name(),
            "reference": req.reference.label(),
            "goal": self.goal,
            "candidates": candidates,
            "zone": self.zone_json(),
        })
    }

    /// The zone over one day every [`ZONE_STEP_MIN`]: `t_min` (minute of the day), the goal and
    /// the lower and upper band [µg/dL] (the lower band is 0 outside the waking hours).
    pub fn zone_json(&self) -> serde_json::Value {
        zone_json(&self.zone)
    }
}

/// A zone over one day every [`ZONE_STEP_MIN`]: `t_min` (minute of the day), the goal and the
/// lower and upper band [µg/dL] (the lower band is 0 outside the waking hours), and the waking
/// hours.
pub fn zone_json(zone: &Zone) -> serde_json::Value {
    let n = (DAY_MIN / ZONE_STEP_MIN) as usize;
    let t: Vec<f64> = (0..n).map(|i| i as f64 * ZONE_STEP_MIN).collect();
    let bounds: Vec<(f64, f64)> = t.iter().map(|&x| zone.bounds(x)).collect();
    serde_json::json!({
        "t_min": t,
        "goal_ug_dl": t.iter().map(|&x| round_sig(zone.reference.value(x), 5)).collect::<Vec<_>>(),
        "lower_ug_dl": bounds.iter().map(|b| round_sig(b.0, 5)).collect::<Vec<_>>(),
        "upper_ug_dl": bounds.iter().map(|b| round_sig(b.1, 5)).collect::<Vec<_>>(),
        "waking": zone.waking.label(),
    })
}

/// Metrics under the keys of a plan's summary.
pub fn metrics_json(m: &Metrics) -> serde_json::Value {
    serde_json::json!({
        "rmse_ug_dl": m.rmse_ug_dl,
        "mean_cortisol_ug_dl": m.mean_cortisol_ug_dl,
        "min_cortisol_ug_dl": m.min_cortisol_ug_dl,
        "max_cortisol_ug_dl": m.max_cortisol_ug_dl,
        "time_in_range": m.time_in_range,
    })
}

/// Measured against predicted cortisol.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct MeasurementComparison {
    /// What the prediction is: the curve the measurements were compared with.
    pub compared_with: String,
    pub points: Vec<MeasuredPoint>,
    /// Mean of measured minus predicted [µg/dL], to 4 significant digits.
    pub mean_difference_ug_dl: f64,
    /// Root mean square of measured minus predicted [µg/dL], to 4 significant digits.
    pub rmse_ug_dl: f64,
}

/// One measurement and its prediction.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct MeasuredPoint {
    pub day: u32,
    pub clock: String,
    pub t_min: f64,
    pub measured_ug_dl: f64,
    /// To 5 significant digits.
    pub predicted_ug_dl: f64,
}

/// Mismatch above which the model may not fit the patient [µg/dL RMS].
pub const MISMATCH_WARN_UG_DL: f64 = 3.0;

/// Compare `measured` (in time order) with the trajectory `tr` (named `what`); `None` without
/// measurements.
pub fn compare_measurements(
    measured: &[MeasuredCortisol],
    tr: &Trajectory,
    what: &str,
) -> Option<MeasurementComparison> {
    if measured.is_empty() {
        return None;
    }
    let points: Vec<MeasuredPoint> = super::history::by_time(measured)
        .iter()
        .map(|m| MeasuredPoint {
            day: (m.t_min / DAY_MIN).floor() as u32 + 1,
            clock: format_clock(m.t_min),
            t_min: m.t_min,
            measured_ug_dl: m.cortisol_ug_dl,
            predicted_ug_dl: round_sig(tr.cortisol_at(m.t_min), 5),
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
