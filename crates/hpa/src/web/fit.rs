//! `POST /api/fit`: the individual patient from measured cortisol under a dose history, as
//! `hpa fit` computes it (the application's fit workflow). The answer is the content of
//! `fit.json` (same keys, one builder for both) plus `params` (the fitted patient as parameter
//! overrides, ready for `/api/recommend`), and `curves` to draw: the fitted and population
//! predictions and the 90 % posterior band over the measured days.

use std::collections::BTreeMap;

use hpa_core::dosing::format_clock;
use serde::Deserialize;
use serde_json::{Value, json};

use super::error::ApiError;
use super::limits::SETTINGS_BOUNDS;
use super::request::{
    DayDose, InitialSpec, Measurement, RegimenSpec, app_error, day_doses, dose_model, initial,
    measurements, patient_spec, regimen,
};
use crate::app::Field;
use crate::app::fit::{
    DEFAULT_ASSAY_CV, DEFAULT_SEED, FitOutcome, FitRequest, MAX_DAYS, PriorPatch, fit,
};
use crate::app::numbers::round_sig;
use crate::app::plausible::{check_current_daily, fit_implausible};

/// The request body: the patient fields of `/api/simulate`, the history and the measurements.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitRequestBody {
    pub patient: String,
    #[serde(default)]
    pub params: BTreeMap<String, f64>,
    /// `linear` or `binding`; absent: the preset's.
    pub kinetics: Option<String>,
    /// The patient's CBG [nmol/L] (binding kinetics); absent: the population's.
    pub cbg_nmol_l: Option<f64>,
    pub dose_model: Option<String>,
    pub regimen: Option<RegimenSpec>,
    /// The physician confirms a regimen above 40 mg/day.
    #[serde(default)]
    pub confirm_high_regimen: bool,
    #[serde(default)]
    pub doses: Vec<DayDose>,
    /// Length of the history; default: up to the last measured day.
    pub days: Option<u32>,
    pub measurements: Vec<Measurement>,
    /// Free parameters (default w3, kappa; oral also ka).
    pub fit: Option<Vec<String>>,
    /// Assay coefficient of variation (default 0.1).
    pub assay_cv: Option<f64>,
    /// Prior changes by parameter: `{"w3": {"median": …, "cv": …, "lower": …, "upper": …}}`.
    #[serde(default)]
    pub prior: BTreeMap<String, PriorJson>,
    pub initial: Option<InitialSpec>,
    /// Seed of the posterior draws (default 1).
    pub seed: Option<u64>,
}

/// One parameter's prior changes.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PriorJson {
    pub median: Option<f64>,
    pub cv: Option<f64>,
    pub lower: Option<f64>,
    pub upper: Option<f64>,
}

/// The application's request of a body.
pub fn request(body: &FitRequestBody) -> Result<FitRequest, ApiError> {
    let measured = measurements(&body.measurements, MAX_DAYS)?;
    let mut req = FitRequest::new(
        patient_spec(
            &body.patient,
            &body.params,
            body.kinetics.as_deref(),
            body.cbg_nmol_l,
        )?,
        measured,
    );
    req.dose_model = dose_model(body.dose_model.as_deref())?;
    req.regimen = body
        .regimen
        .as_ref()
        .map(|r| regimen(Field::Regimen, "regimen", r))
        .transpose()?;
    if let Some(r) = &req.regimen {
        check_current_daily(
            Field::Regimen,
            r.daily_total_mg(),
            body.confirm_high_regimen,
        )
        .map_err(app_error)?;
    }
    req.doses = day_doses(&body.doses)?;
    req.days = body.days;
    req.fit = body.fit.clone();
    req.assay_cv = body.assay_cv.unwrap_or(DEFAULT_ASSAY_CV);
    req.prior = body
        .prior
        .iter()
        .map(|(k, p)| {
            let patch = PriorPatch {
                median: p.median,
                cv: p.cv,
                lower: p.lower,
                upper: p.upper,
            };
            (k.clone(), patch)
        })
        .collect();
    req.initial = initial(body.initial.as_ref())?;
    req.seed = body.seed.unwrap_or(DEFAULT_SEED);
    req.curves = true;
    Ok(req)
}

/// Validate, fit, answer.
pub fn fit_patient(body: &FitRequestBody) -> Result<Value, ApiError> {
    let req = request(body)?;
    let r = fit(&req, &SETTINGS_BOUNDS).map_err(app_error)?;
    Ok(response(body, &r))
}

fn rounded(v: &[f64]) -> Vec<f64> {
    v.iter().map(|x| round_sig(*x, 5)).collect()
}

/// fit.json's content with the fitted `params`, the request's patient, dose model and days, and
/// the curves (to 5 digits).
fn response(body: &FitRequestBody, r: &FitOutcome) -> Value {
    let mut v = r.json();
    let params: BTreeMap<&str, f64> = r
        .fitted_params()
        .into_iter()
        .map(|(n, x, _)| (n, x))
        .collect();
    let fitted: Vec<(&str, f64)> = params.iter().map(|(k, x)| (*k, *x)).collect();
    v["implausible"] = json!(fit_implausible(&fitted));
    v["params"] = json!(params);
    v["patient"] = json!(body.patient);
    v["dose_model"] = json!(r.problem.dose_model.name());
    v["days"] = json!(r.days);
    if let Some(c) = &r.curves {
        v["curves"] = json!({
            "t_min": c.t_min,
            "clock": c.t_min.iter().map(|t| format_clock(*t)).collect::<Vec<_>>(),
            "fitted_ug_dl": rounded(&c.fitted),
            "population_ug_dl": rounded(&c.population),
            "p05_ug_dl": rounded(&c.p05),
            "p95_ug_dl": rounded(&c.p95),
        });
    }
    v
}
