//! The next workflow (`hpa next`, `/api/next`, `hpa.next`): the controller at the bedside,
//! stepped through the doses a patient took and the cortisol measured, then asked for the doses
//! of the next days, assuming they are followed and nothing more is measured.

use hpa_core::closed_loop::MAX_DAYS as MAX_HISTORY_DAYS;
use hpa_core::control::{ControllerSettings, DoseDecision, Event, Measurement, next_doses};
use hpa_core::dosing::Regimen;
use hpa_core::patient::Patient;

use super::error::{Error, Field, Result};
use super::history::{DayDose, as_total, dose_events};
use super::numbers::DoseDisplay;
use super::parse;
use super::patient::PatientSpec;
use super::plan::dose_display;
use super::reference::{Goal, ReferenceSpec};
use super::settings::{Bounds, ControllerInput};
use crate::io::measurements::MeasuredCortisol;

/// Most days of recommendations.
pub const MAX_DAYS: u32 = 30;
/// Days of recommendations when a request names none.
pub const DEFAULT_DAYS: u32 = 1;
/// Longest history [days] (doses and measurements from day 1).
pub const MAX_HISTORY: u32 = MAX_HISTORY_DAYS;

/// A patient's history and the controller that reads it.
#[derive(Debug, Clone, PartialEq)]
pub struct NextRequest {
    pub patient: PatientSpec,
    pub reference: ReferenceSpec,
    pub controller: ControllerInput,
    /// Doses taken, day 1 the first day of the history.
    pub doses: Vec<DayDose>,
    /// Cortisol measured.
    pub measurements: Vec<MeasuredCortisol>,
    /// Now [min from 00:00 of day 1]; `None`: the last measurement or dose.
    pub now_t_min: Option<f64>,
    /// Days of recommendations from now.
    pub days: u32,
}

impl NextRequest {
    /// An empty history for `patient` and `reference`, the clinical controller, one day.
    pub fn new(patient: PatientSpec, reference: ReferenceSpec) -> Self {
        NextRequest {
            patient,
            reference,
            controller: ControllerInput::default(),
            doses: vec![],
            measurements: vec![],
            now_t_min: None,
            days: DEFAULT_DAYS,
        }
    }
}

/// The next doses.
#[derive(Debug, Clone)]
pub struct NextResult {
    pub patient: Patient,
    pub goal: Goal,
    pub settings: ControllerSettings,
    /// The sample "now" went to [min].
    pub now_t_min: f64,
    /// One per dosing opportunity from now for the asked days.
    pub doses: Vec<DoseDecision>,
    /// What the recommendation must report.
    pub events: Vec<Event>,
}

impl NextResult {
    /// How the doses are shown.
    pub fn shown(&self) -> DoseDisplay {
        dose_display(&self.settings)
    }
}

/// The regimen a history shows the patient on (the clinical design's taper start and
/// fallback): the doses of the last day before the day of the latest dose, or of that day when
/// the history has only one; `None` without doses (the standard 20 mg/day is then assumed).
pub fn current_regimen(doses: &[DayDose]) -> Option<Regimen> {
    let last = doses.iter().map(|d| d.day).max()?;
    let day = doses
        .iter()
        .map(|d| d.day)
        .filter(|&d| d < last)
        .max()
        .unwrap_or(last);
    let mut items: Vec<(f64, f64)> = doses
        .iter()
        .filter(|d| d.day == day && d.dose_mg > 0.0)
        .map(|d| (d.clock_min, d.dose_mg))
        .collect();
    items.sort_by(|a, b| a.0.total_cmp(&b.0));
    items.dedup_by(|b, a| {
        let same = a.0 == b.0;
        if same {
            a.1 += b.1;
        }
        same
    });
    (!items.is_empty()).then_some(Regimen { items })
}

/// Recommend from `req`'s history within `bounds`.
pub fn next(req: &NextRequest, bounds: &Bounds) -> Result<NextResult> {
    parse::days(req.days, bounds.days(MAX_DAYS))?;
    if req.doses.is_empty() && req.measurements.is_empty() && req.now_t_min.is_none() {
        return Err(Error::Missing {
            what: "no history".into(),
            fields: vec![Field::Doses, Field::Measurements, Field::Now],
        });
    }
    let patient = req.patient.build()?;
    let (reference, goal) = req.reference.build()?;
    let dose_model = req.patient.dose_model(req.controller.dose_model);
    let mut input = req.controller.clone();
    if input.clinical.current_regimen.is_none() {
        input.clinical.current_regimen = current_regimen(&req.doses);
    }
    let settings = input.config(dose_model, bounds)?;
    let doses = dose_events(Field::Doses, &req.doses, MAX_HISTORY)?;
    if let Some(i) = req.measurements.iter().position(|m| m.below_loq) {
        return Err(Error::entry(
            Field::Measurements,
            i,
            None,
            "below the limit of quantification; the controller needs measured values: leave it \
             out, or give the value the lab measured",
        ));
    }
    let measured: Vec<Measurement> = as_total(&req.measurements, &patient)?
        .iter()
        .map(|m| Measurement {
            t_min: m.t_min,
            cortisol_ug_dl: m.cortisol_ug_dl,
        })
        .collect();
    let next = next_doses(
        &patient,
        settings.clone(),
        reference,
        &doses,
        &measured,
        req.now_t_min,
        req.days,
    )
    .map_err(|e| req.patient.explain(e))?;
    Ok(NextResult {
        patient,
        goal,
        settings,
        now_t_min: next.now_t_min,
        doses: next.doses,
        events: next.events,
    })
}
