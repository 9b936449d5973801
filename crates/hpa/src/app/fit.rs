//! The fit workflow (`hpa fit`, `/api/fit`, `hpa.fit`): the individual (MAP) patient from a dose
//! history and measured cortisol, with the record of `fit.json` and the figure's curves.

use hpa_core::dosing::{DoseEvent, DoseModel, Regimen};
use hpa_core::fit::{
    FIT_OPTIONS, FitResult, FitSettings, Prior, Problem, Start, fit as map_fit, prediction_band,
    prior::{default_free_for, domain_of},
};
use hpa_core::kinetics::Kinetics;
use hpa_core::model::circadian::DAY_MIN;
use hpa_core::patient::Patient;
use serde_json::Value;

use super::error::{Error, Field, Result, core_detail};
use super::history::{DayDose, by_time, check_measured_days, regimen_and_one_off};
use super::parse::{self, Initial};
use super::patient::{KineticsKind, PatientSpec};
use super::settings::Bounds;
use crate::io::fit_json;
use crate::io::measurements::MeasuredCortisol;

/// Longest dose history [days].
pub const MAX_DAYS: u32 = super::simulate::MAX_DAYS;
/// Assay coefficient of variation when a request names none.
pub const DEFAULT_ASSAY_CV: f64 = 0.1;
/// Seed of the band's posterior draws when a request names none.
pub const DEFAULT_SEED: u64 = 1;
/// Posterior draws behind the 90 % band of the figure.
pub const BAND_DRAWS: usize = 200;
/// Grid of the figure's curves [min].
pub const FIGURE_STEP_MIN: f64 = 5.0;

/// Changes to a free parameter's default prior (a log-normal around the patient's value).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PriorPatch {
    pub median: Option<f64>,
    pub cv: Option<f64>,
    pub lower: Option<f64>,
    pub upper: Option<f64>,
}

/// What to fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitRequest {
    pub patient: PatientSpec,
    /// The regimen the patient was on, every day of the history.
    pub regimen: Option<Regimen>,
    /// One-off doses besides the regimen's.
    pub doses: Vec<DayDose>,
    /// Length of the history; `None`: up to the last measured day.
    pub days: Option<u32>,
    pub measurements: Vec<MeasuredCortisol>,
    /// `None`: the preset's.
    pub dose_model: Option<DoseModel>,
    /// Free parameters; `None`: w3, kappa (oral: also ka).
    pub fit: Option<Vec<String>>,
    /// Proportional assay error (0.1 = 10 %).
    pub assay_cv: f64,
    /// Prior changes by parameter name.
    pub prior: Vec<(String, PriorPatch)>,
    /// The state at 00:00 of day 1 (the untreated equilibrium of each candidate patient).
    pub initial: Initial,
    /// Seed of the band's draws.
    pub seed: u64,
    /// Also compute the figure's curves and the 90 % band (200 simulations).
    pub curves: bool,
}

impl FitRequest {
    /// The defaults for `patient` and `measurements`.
    pub fn new(patient: PatientSpec, measurements: Vec<MeasuredCortisol>) -> Self {
        FitRequest {
            patient,
            regimen: None,
            doses: vec![],
            days: None,
            measurements,
            dose_model: None,
            fit: None,
            assay_cv: DEFAULT_ASSAY_CV,
            prior: vec![],
            initial: Initial::Equilibrium,
            seed: DEFAULT_SEED,
            curves: false,
        }
    }
}

/// The curves of the figure: cortisol of the fitted and the population patient over the
/// measured days, and the posterior band [µg/dL].
#[derive(Debug, Clone)]
pub struct FitCurves {
    pub t_min: Vec<f64>,
    pub fitted: Vec<f64>,
    pub population: Vec<f64>,
    pub p05: Vec<f64>,
    pub p95: Vec<f64>,
}

/// A fit.
#[derive(Debug, Clone)]
pub struct FitOutcome {
    pub problem: Problem,
    pub result: FitResult,
    /// The measurements in time order.
    pub measured: Vec<MeasuredCortisol>,
    pub days: u32,
    pub curves: Option<FitCurves>,
}

/// Fit `req` within `bounds`.
pub fn fit(req: &FitRequest, bounds: &Bounds) -> Result<FitOutcome> {
    let patient = req.patient.build()?;
    let (problem, measured, days) = problem(req, patient, bounds)?;
    let fit_error = |e| req.patient.blame(Error::at(Field::Measurements, e));
    let result = map_fit(&problem, &FitSettings::default()).map_err(fit_error)?;
    let curves = match req.curves {
        true => Some(fit_curves(&problem, &result, BAND_DRAWS, req.seed).map_err(fit_error)?),
        false => None,
    };
    Ok(FitOutcome {
        problem,
        result,
        measured,
        days,
        curves,
    })
}

/// Every input checked, as the fit's problem.
fn problem(
    req: &FitRequest,
    patient: Patient,
    bounds: &Bounds,
) -> Result<(Problem, Vec<MeasuredCortisol>, u32)> {
    if req.regimen.is_none() && req.doses.is_empty() {
        return Err(Error::Missing {
            what: "no dose history".into(),
            fields: vec![Field::Regimen, Field::Doses],
        });
    }
    let last_day = req.measurements.iter().map(|m| m.day).max().unwrap_or(1);
    let days = req.days.unwrap_or(last_day);
    parse::days(days, bounds.days(MAX_DAYS))?;
    check_measured_days(&req.measurements, days)?;
    let measured = by_time(&req.measurements);
    let doses = history(req, days)?;
    let priors = priors(req, &patient)?;
    check_counts(&measured, &priors)?;
    hpa_core::fit::check_assay_cv(req.assay_cv).map_err(|e| Error::at(Field::AssayCv, e))?;
    let start = match req.initial {
        Initial::Equilibrium => Start::UntreatedEquilibrium,
        Initial::State(x) => Start::State(parse::initial_state(&patient, Initial::State(x))?),
    };
    let observations = measured.iter().map(MeasuredCortisol::observation).collect();
    let problem = Problem {
        dose_model: req.patient.dose_model(req.dose_model),
        patient,
        start,
        doses,
        observations,
        priors,
        assay_cv: req.assay_cv,
        options: FIT_OPTIONS,
    };
    Ok((problem, measured, days))
}

/// The doses of the history: the regimen's every day, then the one-off doses.
fn history(req: &FitRequest, days: u32) -> Result<Vec<DoseEvent>> {
    let regimen = match &req.regimen {
        Some(r) => r.events(days),
        None => vec![],
    };
    regimen_and_one_off(regimen, Field::Doses, &req.doses, days)
}

/// The free parameters' names: the request's, or the defaults for the patient's kinetics and
/// the dose model (w3, kappa under linear kinetics; cl_free, v_free under binding; and ka,
/// oral).
fn free_names(req: &FitRequest, kinetics: &Kinetics, dose_model: DoseModel) -> Result<Vec<String>> {
    match &req.fit {
        None => Ok(default_free_for(kinetics, dose_model)
            .iter()
            .map(|s| s.to_string())
            .collect()),
        Some(names) => {
            if names.is_empty() || names.iter().any(|n| n.trim().is_empty()) {
                return Err(Error::setting(
                    Field::Fit,
                    format!(
                        "`{}`: expected parameter names, e.g. w3,kappa",
                        names.join(",")
                    ),
                ));
            }
            Ok(names.iter().map(|n| n.trim().to_string()).collect())
        }
    }
}

/// The priors: the defaults for the patient, changed by the request's patches.
fn priors(req: &FitRequest, patient: &Patient) -> Result<Vec<Prior>> {
    let mut priors: Vec<Prior> = Vec::new();
    for name in free_names(
        req,
        &patient.kinetics,
        req.patient.dose_model(req.dose_model),
    )? {
        if priors.iter().any(|p| p.name == name) {
            return Err(Error::setting(
                Field::Fit,
                format!("`{name}` is named twice"),
            ));
        }
        let p = Prior::default_for(patient, &name)
            .map_err(|e| Error::setting(Field::Fit, e.to_string()))?;
        priors.push(p);
    }
    for (name, patch) in &req.prior {
        let Some(prior) = priors.iter_mut().find(|p| &p.name == name) else {
            let free: Vec<&str> = priors.iter().map(|p| p.name.as_str()).collect();
            return Err(Error::setting(
                Field::Prior,
                format!(
                    "a prior for `{name}`, which is not fitted; the free parameters are {}",
                    free.join(", ")
                ),
            ));
        };
        apply(prior, patch);
        let domain = domain_of(patient, name).expect("checked by default_for");
        prior
            .validate(domain)
            .map_err(|e| Error::setting(Field::Prior, e.to_string()))?;
    }
    Ok(priors)
}

fn apply(prior: &mut Prior, patch: &PriorPatch) {
    prior.median = patch.median.unwrap_or(prior.median);
    prior.cv = patch.cv.unwrap_or(prior.cv);
    prior.lower = patch.lower.unwrap_or(prior.lower);
    prior.upper = patch.upper.unwrap_or(prior.upper);
}

fn check_counts(measured: &[MeasuredCortisol], priors: &[Prior]) -> Result<()> {
    if measured.len() < priors.len() + 1 {
        let names: Vec<&str> = priors.iter().map(|p| p.name.as_str()).collect();
        return Err(Error::setting(
            Field::Measurements,
            format!(
                "{} measurements for {} free parameters ({}); at least {} are needed",
                measured.len(),
                priors.len(),
                names.join(", "),
                priors.len() + 1
            ),
        ));
    }
    Ok(())
}

/// The curves over the days that hold measurements (from the first to the last measured day).
pub fn fit_curves(
    problem: &Problem,
    r: &FitResult,
    draws: usize,
    seed: u64,
) -> hpa_core::Result<FitCurves> {
    let times = problem.observations.iter().map(|o| o.t_min);
    let first = times.clone().fold(f64::INFINITY, f64::min);
    let last = times.fold(0.0, f64::max);
    let t0 = (first / DAY_MIN).floor() * DAY_MIN;
    let t1 = ((last / DAY_MIN).floor() + 1.0) * DAY_MIN;
    let n = ((t1 - t0) / FIGURE_STEP_MIN).round() as usize;
    let t: Vec<f64> = (0..=n).map(|i| t0 + i as f64 * FIGURE_STEP_MIN).collect();
    let fitted = problem.cortisol_at(&r.patient, &t)?;
    let population = problem.cortisol_at(&problem.patient_at(&problem.phi_median())?, &t)?;
    let band = prediction_band(problem, r, &t, draws, seed)?;
    Ok(FitCurves {
        t_min: t,
        fitted,
        population,
        p05: band.p05,
        p95: band.p95,
    })
}

impl FitOutcome {
    /// The fitted parameters' names, in the fit's order.
    pub fn free_names(&self) -> Vec<String> {
        self.result
            .estimates
            .iter()
            .map(|e| e.prior.name.clone())
            .collect()
    }

    /// The parameters of the fitted patient that a parameter file must hold: every one that
    /// differs from its preset, and every fitted one, as `(name, value, unit)`.
    pub fn fitted_params(&self) -> Vec<(&'static str, f64, &'static str)> {
        fit_json::fitted_params(&self.result.patient, &self.free_names())
    }

    /// The measurements as the fitted patient's total cortisol at which each reads its value
    /// (free and salivary values through the binding), for a figure of total cortisol.
    pub fn measured_as_total(&self) -> Result<Vec<MeasuredCortisol>> {
        super::history::as_total(&self.measured, &self.result.patient)
    }

    /// The fitted patient as a preset with overrides (a plan's patient).
    pub fn fitted_spec(&self) -> PatientSpec {
        let overrides = self
            .fitted_params()
            .into_iter()
            .map(|(n, v, _)| (n.to_string(), v))
            .collect();
        let mut spec = PatientSpec::with(self.result.patient.preset, overrides);
        spec.kinetics = Some(KineticsKind::of(&self.result.patient.kinetics));
        spec
    }

    /// `fit.json`: what was fitted (preset, dose model, parameters), estimates with SEs,
    /// intervals and priors, the half-life, correlations, the objective, RMSE, convergence,
    /// warnings and each measurement against the predictions ([`fit_json::fit_json`]).
    pub fn json(&self) -> Value {
        fit_json::fit_json(&self.result, &self.measured)
    }
}

/// A detail of a library error (for edges that add their own lead).
pub fn detail_of(e: hpa_core::HpaError) -> String {
    core_detail(e)
}
