//! `POST /api/compare`: candidate daily regimens for one patient side by side (the
//! application's compare workflow, `hpa compare`): metrics against the goal, the measured
//! cortisol against each candidate's prediction, and each candidate's curves.

use std::collections::BTreeMap;

use hpa_core::formulation::Formulation;
use hpa_core::formulation_plan::PLAN_DAYS;
use serde::Deserialize;
use serde_json::{Value, json};

use super::error::ApiError;
use super::limits::SETTINGS_BOUNDS;
use super::request::{
    Curves, Measurement, ReferenceJson, RegimenSpec, app_error, dose_model, measurements,
    patient_spec, reference, regimen,
};
use crate::app::compare::{CompareRequest, NamedRegimen, compare as run};
use crate::app::error::core_detail;
use crate::app::formulations::{FormulationsRequest, compare_formulations};
use crate::app::simulate::DEFAULT_DAYS;
use crate::app::start::Start;
use crate::app::{Error, Field};

/// The request body. `patient` and `regimens` (or `formulations`) are required.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompareBody {
    pub patient: String,
    #[serde(default)]
    pub params: BTreeMap<String, f64>,
    /// `linear` or `binding`; absent: the preset's.
    pub kinetics: Option<String>,
    /// The patient's CBG [nmol/L] (binding kinetics); absent: the population's.
    pub cbg_nmol_l: Option<f64>,
    /// The candidates: `"hc20"`, `"08:00=10,13:00=5"` or lists of `{clock, dose_mg}`.
    #[serde(default)]
    pub regimens: Vec<RegimenSpec>,
    /// Instead of regimens: plan each formulation (`ir`, `plenadren`, `efmody`, `pump`) for the
    /// patient, like `hpa compare --formulations` (docs/formulations.md); the goal defaults to
    /// the healthy profile.
    #[serde(default)]
    pub formulations: Vec<String>,
    pub days: Option<u32>,
    pub dose_model: Option<String>,
    /// Start every candidate from the steady state of this regimen (default: untreated).
    pub start_regimen: Option<RegimenSpec>,
    /// The goal of the metrics (default 10 µg/dL).
    pub reference: Option<ReferenceJson>,
    #[serde(default)]
    pub measurements: Vec<Measurement>,
    /// Sampling of the curves sent back [min] (1–60, default 1); with `formulations` the rows
    /// carry curves only when it is given.
    pub sample_min: Option<u32>,
}

fn candidate(i: usize, spec: &RegimenSpec) -> Result<NamedRegimen, ApiError> {
    let name = format!("regimens[{i}]");
    // The error already names the candidate (`regimens[i]`, `regimens[i][j].clock`).
    let regimen = regimen(Field::Regimens, &name, spec)?;
    let label = match spec {
        RegimenSpec::Text(t) => t.trim().to_string(),
        RegimenSpec::Items(_) => name,
    };
    Ok(NamedRegimen {
        name: label,
        regimen,
    })
}

/// The application's request of a body.
pub fn request(body: &CompareBody) -> Result<CompareRequest, ApiError> {
    let regimens = body
        .regimens
        .iter()
        .enumerate()
        .map(|(i, r)| candidate(i, r))
        .collect::<Result<Vec<_>, _>>()?;
    let mut req = CompareRequest::new(
        patient_spec(
            &body.patient,
            &body.params,
            body.kinetics.as_deref(),
            body.cbg_nmol_l,
        )?,
        regimens,
    );
    req.days = body.days.unwrap_or(DEFAULT_DAYS);
    req.dose_model = dose_model(body.dose_model.as_deref())?;
    if let Some(s) = &body.start_regimen {
        req.start = Start::Regimen(regimen(Field::StartRegimen, "start_regimen", s)?);
    }
    if let Some(r) = &body.reference {
        req.reference = reference(r)?;
    }
    req.measurements = measurements(&body.measurements, req.days)?;
    Ok(req)
}

/// The formulations request of a body with `formulations`; the fields of the regimens'
/// comparison are refused with it.
pub fn formulations_request(body: &CompareBody) -> Result<FormulationsRequest, ApiError> {
    let given = [
        ("regimens", !body.regimens.is_empty()),
        ("days", body.days.is_some()),
        ("dose_model", body.dose_model.is_some()),
        ("start_regimen", body.start_regimen.is_some()),
        ("measurements", !body.measurements.is_empty()),
    ];
    if let Some((f, _)) = given.iter().find(|(_, g)| *g) {
        return Err(ApiError::field(
            *f,
            format!(
                "{f}: not taken with formulations (each formulation's plan runs {PLAN_DAYS} days \
                 from the untreated state under its own rules)"
            ),
        ));
    }
    let formulations = body
        .formulations
        .iter()
        .enumerate()
        .map(|(i, f)| {
            f.trim()
                .parse::<Formulation>()
                .map_err(|e| app_error(Error::entry(Field::Formulations, i, None, core_detail(e))))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut req = FormulationsRequest::new(
        patient_spec(
            &body.patient,
            &body.params,
            body.kinetics.as_deref(),
            body.cbg_nmol_l,
        )?,
        formulations,
    );
    if let Some(r) = &body.reference {
        req.reference = reference(r)?;
    }
    Ok(req)
}

/// Validate, compare, answer: `hpa compare`'s record with each candidate's curves, or with
/// `formulations` the plans' table (each row with its curves over the plan's days when
/// `sample_min` is given).
pub fn compare(body: &CompareBody) -> Result<Value, ApiError> {
    let step = body.sample_min.unwrap_or(1);
    if !(1..=60).contains(&step) {
        return Err(ApiError::field(
            "sample_min",
            format!("{step}: expected a whole number of minutes from 1 to 60"),
        ));
    }
    if !body.formulations.is_empty() {
        let req = formulations_request(body)?;
        let r = compare_formulations(&req).map_err(app_error)?;
        let mut v = r.record();
        if body.sample_min.is_some() {
            for (row, out) in r
                .rows
                .iter()
                .zip(v["rows"].as_array_mut().into_iter().flatten())
            {
                out["trajectory"] = json!(Curves::from_trajectory(
                    &row.trajectory,
                    step as usize,
                    None
                ));
            }
        }
        return Ok(v);
    }
    if body.regimens.is_empty() {
        return Err(ApiError::field(
            "regimens",
            "regimens: none given; give one or more regimens, or formulations",
        ));
    }
    let req = request(body)?;
    let r = run(&req, &SETTINGS_BOUNDS).map_err(|e: Error| app_error(e))?;
    let mut v = r.record(&req);
    for (c, out) in r
        .candidates
        .iter()
        .zip(v["candidates"].as_array_mut().into_iter().flatten())
    {
        out["trajectory"] = json!(Curves::from_trajectory(
            &c.trajectory,
            step as usize,
            Some(&c.reference_ug_dl)
        ));
    }
    Ok(v)
}
