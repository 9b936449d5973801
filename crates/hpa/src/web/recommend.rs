//! `POST /api/recommend`: the MPC's dose schedule for the next days (the application's plan
//! workflow, `hpa mpc`), as a table a patient can follow, with the predicted curves, the standard
//! 20 and 25 mg/day regimens for comparison (the compare workflow), warnings, and the
//! physician's measured cortisol compared with the model's prediction: parse → plan → compare →
//! render.
//!
//! Measured values are compared, not assimilated: the closed loop's Kalman filter reads the
//! simulated patient's cortisol at every sample (as in the paper; `/api/next` steps the
//! controller through real measurements). The comparison is made against the regimen the
//! patient was on when measured (`current_regimen`, default hc20), and a large mismatch is a
//! warning that the model's parameters may not fit the patient.

use std::collections::BTreeMap;

use hpa_core::dosing::Regimen;
use serde::Deserialize;

use super::error::ApiError;
use super::limits::SETTINGS_BOUNDS;
use super::render::{Extras, RecommendResponse, response};
use super::request::{
    ClockList, Measurement, ReferenceJson, RegimenSpec, clocks, measurements, patient_spec,
    reference, regimen,
};
use super::warnings;
use crate::app::compare::{CompareRequest, NamedRegimen, compare};
use crate::app::plan::{DEFAULT_DAYS, PlanRequest, PlanResult, plan};
use crate::app::settings::ScenarioInput;
use crate::app::start::Start;
use crate::app::{Error, Field};
use crate::io::fit_json::parse_fit;
use crate::io::measurements::MeasuredCortisol;

/// The request body. Only `patient` and `reference` are required.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecommendRequest {
    pub patient: String,
    #[serde(default)]
    pub params: BTreeMap<String, f64>,
    /// `linear` or `binding`; absent: the preset's.
    pub kinetics: Option<String>,
    /// The patient's CBG [nmol/L] (binding kinetics); absent: the population's.
    pub cbg_nmol_l: Option<f64>,
    pub reference: ReferenceJson,
    pub preset: Option<String>,
    pub days: Option<u32>,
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
    /// With `posterior`: the largest share of draws with waking cortisol below 3 µg/dL.
    pub max_low_risk: Option<f64>,
    /// Clock times at which the simulated patient's cortisol is measured (default: every sample).
    pub measure_times: Option<ClockList>,
    /// Assay noise on those measurements [µg/dL SD].
    pub noise_sd: Option<f64>,
    /// Seed of the assay noise and of the posterior draws (default 1).
    pub seed: Option<u64>,
    #[serde(default)]
    pub measurements: Vec<Measurement>,
    pub current_regimen: Option<RegimenSpec>,
    /// The physician confirms a current regimen above 40 mg/day.
    #[serde(default)]
    pub confirm_high_regimen: bool,
    pub start: Option<String>,
    pub compare: Option<bool>,
    pub sample_min: Option<u32>,
    /// A fit's answer (`/api/fit` or fit.json: `parameters`, `correlation`): the schedule is also
    /// evaluated on posterior draws around the patient, as `hpa mpc --posterior`.
    pub posterior: Option<serde_json::Value>,
    /// The physician acknowledges a `posterior` outside the published kinetics (`/api/fit`'s
    /// `implausible`).
    #[serde(default)]
    pub acknowledge_implausible_fit: bool,
}

/// How this endpoint names the inputs it spells otherwise.
const RENAMED: [(Field, &str); 1] = [(Field::StartRegimen, "current_regimen")];

fn plan_error(e: Error) -> ApiError {
    ApiError::from_app(e, &RENAMED)
}

/// The controller settings of a body with the controller's fields (`preset`, `ts_min`, …,
/// `w_u`), as the application's input.
macro_rules! controller_input {
    ($body:expr) => {{
        let body = $body;
        let preset = body
            .preset
            .as_deref()
            .map(crate::app::parse::controller_preset);
        let quantize = body.quantize.as_deref().map(crate::app::parse::quantize);
        let dose_times = body.dose_times.as_ref();
        Ok::<_, ApiError>(crate::app::settings::ControllerInput {
            preset: preset.transpose().map_err(super::request::app_error)?,
            ts_min: body.ts_min,
            horizon: body.horizon,
            control_horizon: body.control_horizon,
            quantize: quantize.transpose().map_err(super::request::app_error)?,
            dose_step_mg: body.dose_step_mg,
            max_dose_mg: body.max_dose_mg,
            daily_max_mg: body.daily_max_mg,
            daily_min_mg: body.daily_min_mg,
            dose_times_min: super::request::clocks(crate::app::Field::DoseTimes, dose_times)?,
            dose_model: super::request::dose_model(body.dose_model.as_deref())?,
            w_y: body.w_y,
            w_u: body.w_u,
            clinical: super::request::clinical_input(super::request::ClinicalFields {
                waking: body.waking.as_deref(),
                min_doses_per_day: body.min_doses_per_day,
                largest_first: body.largest_first,
                bedtime: body.bedtime.as_deref(),
                last_dose_before_bed_h: body.last_dose_before_bed_h,
                max_daily_change_mg: body.max_daily_change_mg,
                overrides: body.overrides.as_ref(),
                max_low_risk: None,
            })?,
        })
    }};
}
pub(super) use controller_input;

/// The regimen the patient takes now (default hc20) and whether the plan starts from it.
fn current(body: &RecommendRequest) -> Result<(Regimen, bool), ApiError> {
    let current = match &body.current_regimen {
        None => Regimen::hc20(),
        Some(spec) => regimen(Field::StartRegimen, "current_regimen", spec)?,
    };
    crate::app::plausible::check_current_daily(
        Field::StartRegimen,
        current.daily_total_mg(),
        body.confirm_high_regimen,
    )
    .map_err(plan_error)?;
    let on_current = match body.start.as_deref() {
        None | Some("untreated") => false,
        Some("current_regimen") => true,
        Some(other) => {
            return Err(ApiError::field(
                "start",
                format!("`{other}`: expected \"untreated\" or \"current_regimen\""),
            ));
        }
    };
    Ok((current, on_current))
}

/// The application's plan request of a body, and the current regimen.
pub fn request(body: &RecommendRequest) -> Result<(PlanRequest, Regimen), ApiError> {
    let mut req = PlanRequest::new(
        patient_spec(
            &body.patient,
            &body.params,
            body.kinetics.as_deref(),
            body.cbg_nmol_l,
        )?,
        reference(&body.reference)?,
    );
    req.days = body.days.unwrap_or(DEFAULT_DAYS);
    req.controller = controller_input!(body)?;
    req.controller.clinical.max_low_risk = body.max_low_risk;
    req.scenario = ScenarioInput {
        measure_times_min: clocks(Field::MeasureTimes, body.measure_times.as_ref())?,
        noise_sd_ug_dl: body.noise_sd,
        seed: body.seed,
    };
    let (current, on_current) = current(body)?;
    if body.current_regimen.is_some() {
        req.controller.clinical.current_regimen = Some(current.clone());
    }
    if on_current {
        req.start = Start::Regimen(current.clone());
    }
    check_fit(body)?;
    req.posterior = body
        .posterior
        .as_ref()
        .map(|v| parse_fit(&v.to_string(), "posterior"))
        .transpose()
        .map_err(|e| ApiError::field("posterior", format!("{e:#}")))?;
    Ok((req, current))
}

/// A plan on a fitted patient (`posterior` given) whose fitted half-life or rise lies outside the
/// published range needs `acknowledge_implausible_fit`.
fn check_fit(body: &RecommendRequest) -> Result<(), ApiError> {
    let Some(fitted) = body
        .posterior
        .as_ref()
        .and_then(|p| p["parameters"].as_object())
    else {
        return Ok(());
    };
    let values: Vec<(&str, f64)> = fitted
        .keys()
        .filter_map(|k| body.params.get(k).map(|v| (k.as_str(), *v)))
        .collect();
    crate::app::plausible::check_fit_acknowledged(
        Field::Posterior,
        &values,
        body.acknowledge_implausible_fit,
    )
    .map_err(plan_error)
}

/// `sample_min`: the curves' sampling, a whole number of minutes from 1 to 60 (default 1).
fn sample_min(body: &RecommendRequest) -> Result<u32, ApiError> {
    let s = body.sample_min.unwrap_or(1);
    if !(1..=60).contains(&s) {
        return Err(ApiError::field(
            "sample_min",
            format!("{s}: expected a whole number of minutes from 1 to 60"),
        ));
    }
    Ok(s)
}

/// Validate, plan, compare, answer.
pub fn recommend(body: &RecommendRequest) -> Result<RecommendResponse, ApiError> {
    let (req, current) = request(body)?;
    let sample_min = sample_min(body)?;
    let measured = measurements(&body.measurements, req.days)?;
    let plan = plan(&req, &SETTINGS_BOUNDS).map_err(plan_error)?;
    let (comparison, measurements) = comparisons(body, &req, &plan, &current, &measured)?;
    let mut warnings = warnings::for_plan(
        &plan.run,
        &plan.run.settings,
        &plan.goal,
        !body.params.is_empty(),
    );
    if body.current_regimen.is_some() {
        warnings.extend(warnings::below_current_warning(
            &plan.run.daily_totals_mg,
            &current,
        ));
    }
    warnings.extend(measurements.iter().filter_map(warnings::mismatch));
    let extras = Extras {
        patient: body.patient.clone(),
        sample_min,
        comparison,
        measurements,
        warnings,
    };
    Ok(response(&req, &plan, extras))
}

/// The standard regimens named on the page.
const STANDARD: [(&str, &str); 2] = [
    ("hc20", "Standard 20 mg/day (12/4/4 mg)"),
    ("hc25", "Standard 25 mg/day (15/5/5 mg)"),
];

type Comparisons = (
    Vec<(
        &'static str,
        &'static str,
        crate::app::compare::CompareResult,
    )>,
    Option<crate::app::compare::MeasurementComparison>,
);

/// The standard regimens from the plan's start (unless `compare` is false) and the measurements
/// against the current regimen's prediction.
fn comparisons(
    body: &RecommendRequest,
    req: &PlanRequest,
    plan: &PlanResult,
    current: &Regimen,
    measured: &[MeasuredCortisol],
) -> Result<Comparisons, ApiError> {
    let one = |name: &str, regimen: Regimen| {
        let mut c = CompareRequest::new(
            req.patient.clone(),
            vec![NamedRegimen {
                name: name.to_string(),
                regimen,
            }],
        );
        c.days = req.days;
        c.dose_model = Some(plan.run.settings.dose_model);
        c.start = req.start.clone();
        c.reference = req.reference.clone();
        c.measurements = measured.to_vec();
        c.waking = hpa_core::closed_loop::waking_window(&plan.run.settings);
        compare(&c, &SETTINGS_BOUNDS).map_err(plan_error)
    };
    let mut out = Vec::new();
    let mut measured_cmp = None;
    if body.compare.unwrap_or(true) {
        for (name, label) in STANDARD {
            let r = one(name, Regimen::parse(name).expect("a standard regimen"))?;
            if r.candidates[0].regimen == *current {
                measured_cmp = labelled(&r, label);
            }
            out.push((name, label, r));
        }
        if !out
            .iter()
            .any(|(_, _, r)| r.candidates[0].regimen == *current)
        {
            let r = one("current", current.clone())?;
            measured_cmp = measured_cmp.or_else(|| labelled(&r, "the current regimen"));
            out.push(("current", "The current regimen", r));
        }
    }
    if !measured.is_empty() && measured_cmp.is_none() {
        measured_cmp = labelled(&one("current", current.clone())?, "the current regimen");
    }
    Ok((out, measured_cmp))
}

fn labelled(
    r: &crate::app::compare::CompareResult,
    label: &str,
) -> Option<crate::app::compare::MeasurementComparison> {
    r.candidates[0].measured.clone().map(|mut m| {
        m.compared_with = label.to_string();
        m
    })
}
