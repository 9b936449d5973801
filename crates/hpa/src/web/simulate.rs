//! `POST /api/simulate`: a patient under a daily regimen and one-off doses, like `hpa simulate`
//! (the application's simulate workflow), with the measured cortisol compared with the curve.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::error::ApiError;
use super::limits::SETTINGS_BOUNDS;
use super::request::{
    Curves, DayDose, HPA_VERSION, InitialSpec, Measurement, RegimenSpec, ScheduleItem, app_error,
    day_doses, dose_model, initial, measurements, parameter_table, patient_spec, regimen,
};
use crate::app::Field;
use crate::app::compare::{MeasurementComparison, compare_measurements};
use crate::app::formulation;
use crate::app::history::as_total;
use crate::app::numbers::round_sig;
use crate::app::simulate::{
    DEFAULT_DAYS, DEFAULT_SAMPLE_MIN, SimulateRequest as Request, SimulateResult, daily_totals_mg,
    simulate as run,
};

/// The request body. Only `patient` is required.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulateRequest {
    pub patient: String,
    #[serde(default)]
    pub params: BTreeMap<String, f64>,
    /// `linear` or `binding`; absent: the preset's.
    pub kinetics: Option<String>,
    /// The patient's CBG [nmol/L] (binding kinetics); absent: the population's.
    pub cbg_nmol_l: Option<f64>,
    pub regimen: Option<RegimenSpec>,
    #[serde(default)]
    pub doses: Vec<DayDose>,
    pub days: Option<u32>,
    pub dose_model: Option<String>,
    pub initial: Option<InitialSpec>,
    pub sample_min: Option<f64>,
    pub method: Option<String>,
    /// `ir`, `plenadren`, `efmody` or `pump` (docs/formulations.md); absent: the dose model's
    /// immediate release.
    pub formulation: Option<String>,
    /// The pump's daily program (with `formulation: "pump"`).
    #[serde(default)]
    pub rates: Vec<RateBlock>,
    #[serde(default)]
    pub measurements: Vec<Measurement>,
}

/// A block of the pump's daily program: clock times `HH:MM` (an end of `24:00` allowed) and
/// the rate [mg/h].
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RateBlock {
    pub start: String,
    pub end: String,
    pub mg_per_h: f64,
}

/// The response body.
#[derive(Debug, Clone, Serialize)]
pub struct SimulateResponse {
    pub hpa_version: &'static str,
    pub patient: String,
    /// Every parameter used (preset plus overrides, dose-model parameters included).
    pub parameters: BTreeMap<&'static str, f64>,
    pub days: u32,
    pub dose_model: &'static str,
    pub sample_min: f64,
    pub daily_totals_mg: Vec<f64>,
    /// Every dose taken, in time order.
    pub schedule: Vec<ScheduleItem>,
    pub trajectory: Curves,
    pub measurements: Option<MeasurementComparison>,
    pub warnings: Vec<String>,
}

/// The application's request of a body.
pub fn request(body: &SimulateRequest) -> Result<Request, ApiError> {
    let mut req = Request::new(patient_spec(
        &body.patient,
        &body.params,
        body.kinetics.as_deref(),
        body.cbg_nmol_l,
    )?);
    if let Some(r) = &body.regimen {
        req.regimen = regimen(Field::Regimen, "regimen", r)?;
    }
    req.doses = day_doses(&body.doses)?;
    req.days = body.days.unwrap_or(DEFAULT_DAYS);
    req.dose_model = dose_model(body.dose_model.as_deref())?;
    req.initial = initial(body.initial.as_ref())?;
    req.sample_min = body.sample_min.unwrap_or(DEFAULT_SAMPLE_MIN);
    if let Some(m) = &body.method {
        req.method = crate::app::parse::method(m).map_err(app_error)?;
    }
    if let Some(f) = &body.formulation {
        req.formulation = Some(crate::app::parse::formulation(f).map_err(app_error)?);
    }
    if !body.rates.is_empty() {
        let blocks = body
            .rates
            .iter()
            .enumerate()
            .map(|(i, b)| formulation::pump_block(i, &b.start, &b.end, b.mg_per_h))
            .collect::<crate::app::Result<Vec<_>>>()
            .map_err(app_error)?;
        req.pump = Some(formulation::pump_program(blocks).map_err(app_error)?);
    }
    Ok(req)
}

/// Parse, simulate, answer.
pub fn simulate(body: &SimulateRequest) -> Result<SimulateResponse, ApiError> {
    let req = request(body)?;
    let measured = measurements(&body.measurements, req.days)?;
    let r = run(&req, &SETTINGS_BOUNDS).map_err(app_error)?;
    let measured = as_total(&measured, &r.patient).map_err(app_error)?;
    let comparison = compare_measurements(&measured, &r.trajectory, "the simulated regimen");
    Ok(response(body, &r, comparison))
}

fn response(
    body: &SimulateRequest,
    r: &SimulateResult,
    comparison: Option<MeasurementComparison>,
) -> SimulateResponse {
    SimulateResponse {
        hpa_version: HPA_VERSION,
        patient: body.patient.clone(),
        parameters: parameter_table(&r.patient),
        days: r.days,
        dose_model: r.dose_model.name(),
        sample_min: body.sample_min.unwrap_or(DEFAULT_SAMPLE_MIN),
        daily_totals_mg: daily_totals_mg(&r.doses, r.days)
            .into_iter()
            .map(|t| round_sig(t, 6))
            .collect(),
        schedule: r
            .doses
            .iter()
            .map(|e| ScheduleItem::new(e.t_min, e.dose_mg))
            .collect(),
        trajectory: Curves::from_trajectory(&r.trajectory, 1, None)
            .with_free(r.cortisol_free_ug_dl.as_deref(), 1),
        warnings: comparison
            .iter()
            .filter_map(super::warnings::mismatch)
            .collect(),
        measurements: comparison,
    }
}
