//! The plan workflow (`hpa mpc`, `/api/recommend`, `hpa.mpc`): the MPC in closed loop with the
//! simulated patient for a number of days, from the untreated patient or the steady state of
//! the regimen they take now, optionally evaluated on a fit's posterior draws.

use hpa_core::closed_loop::{ClosedLoopResult, MAX_DAYS, run_closed_loop_on_draws};
use hpa_core::control::clinical::risk::LowRisk;
use hpa_core::control::reference::Reference;
use hpa_core::control::{ControllerSettings, Quantize};
use hpa_core::dosing::format_clock;
use hpa_core::fit::posterior_plan::PosteriorEvaluation;
use hpa_core::metrics::{ClinicalMetrics, METRICS_FROM_MIN};
use hpa_core::patient::Patient;
use hpa_core::plant::simulate::SimOptions;
use serde_json::{Value, json};

use super::error::{Error, Field, Result};
use super::numbers::DoseDisplay;
use super::parse;
use super::patient::PatientSpec;
use super::posterior::{self, PosteriorRequest};
use super::reference::{Goal, ReferenceSpec};
use super::settings::{Bounds, ControllerInput, ScenarioInput, SettingsView};
use super::start::Start;
use crate::io::fit_json::{FitRecord, check_against};
use crate::io::trace::{HPA_VERSION, parameters};

/// Days planned when a request names none.
pub const DEFAULT_DAYS: u32 = super::simulate::DEFAULT_DAYS;

/// What to plan.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanRequest {
    pub patient: PatientSpec,
    pub reference: ReferenceSpec,
    pub controller: ControllerInput,
    pub scenario: ScenarioInput,
    /// Days from 00:00 of day 1.
    pub days: u32,
    pub start: Start,
    /// A fit's posterior: the plan's schedule is also evaluated on draws from it (seeded by
    /// the scenario's seed).
    pub posterior: Option<FitRecord>,
}

impl PlanRequest {
    /// The defaults for `patient` and `reference`: the clinical controller, 6 days from the
    /// untreated equilibrium, measured every sample without noise.
    pub fn new(patient: PatientSpec, reference: ReferenceSpec) -> Self {
        PlanRequest {
            patient,
            reference,
            controller: ControllerInput::default(),
            scenario: ScenarioInput::default(),
            days: DEFAULT_DAYS,
            start: Start::Untreated,
            posterior: None,
        }
    }
}

/// A plan.
#[derive(Debug, Clone)]
pub struct PlanResult {
    pub patient: Patient,
    pub goal: Goal,
    pub reference: Reference,
    /// The closed loop: trajectory, decisions, daily totals, feasibility, events, solver
    /// statistics, settings and scenario.
    pub run: ClosedLoopResult,
    pub posterior: Option<PosteriorOutcome>,
}

/// Posterior draws the clinical design plans over with a fit (its risk limit): 100, so that
/// the one-sided 95 % Clopper–Pearson bound at the default limit of 0.10 allows 4 low draws
/// (docs/clinical.md); the achieved risk is then measured on the [`posterior::POSTERIOR_DRAWS`]
/// fresh draws of the evaluation.
pub const PLANNING_DRAWS: usize = 100;
/// Offset of the planning draws' seed from the evaluation's, so the two sets are independent.
const PLANNING_SEED_OFFSET: u64 = 0x9E37_79B9_7F4A_7C15;

/// Plan `req` within `bounds`.
pub fn plan(req: &PlanRequest, bounds: &Bounds) -> Result<PlanResult> {
    let patient = req.patient.build()?;
    parse::days(req.days, bounds.days(MAX_DAYS))?;
    let (reference, goal) = req.reference.build()?;
    let dose_model = req.patient.dose_model(req.controller.dose_model);
    let cfg = controller_input(req).config(dose_model, bounds)?;
    let mut scenario = req.scenario.scenario(req.days, cfg.ts_min)?;
    scenario.initial_state = req
        .start
        .state(&patient, cfg.dose_model)
        .map_err(|e| req.patient.blame(e))?;
    if let Some(rec) = &req.posterior {
        check_against(rec, &patient, dose_model, &rec.source)
            .map_err(|e| Error::setting(Field::Posterior, format!("{e:#}")))?;
    } else if req.controller.clinical.max_low_risk.is_some() {
        return Err(Error::setting(
            Field::MaxLowRisk,
            "a limit on a fit's posterior draws; give the fit (posterior) or leave it out",
        ));
    }
    let planning = match (&req.posterior, &cfg.clinical) {
        (Some(rec), Some(_)) => Some(
            rec.posterior
                .draws(
                    &patient,
                    PLANNING_DRAWS,
                    scenario.noise_seed.wrapping_add(PLANNING_SEED_OFFSET),
                )
                .map_err(|e| Error::at(Field::Posterior, e))?,
        ),
        _ => None,
    };
    let run = run_closed_loop_on_draws(
        &patient,
        &cfg,
        &scenario,
        &reference,
        SimOptions::default(),
        planning.as_deref(),
    )
    .map_err(|e| req.patient.explain(e))?;
    let posterior = match &req.posterior {
        Some(rec) => Some(evaluate_posterior(req, rec, &patient, &run, &reference)?),
        None => None,
    };
    Ok(PlanResult {
        patient,
        goal,
        reference,
        run,
        posterior,
    })
}

/// The request's controller with the clinical design's current regimen: the one given, else
/// the regimen the plan starts on (the standard 20 mg/day when it starts untreated).
fn controller_input(req: &PlanRequest) -> ControllerInput {
    let mut input = req.controller.clone();
    if let (None, Start::Regimen(r)) = (&input.clinical.current_regimen, &req.start) {
        input.clinical.current_regimen = Some(r.clone());
    }
    input
}

/// The plan's schedule on [`posterior::POSTERIOR_DRAWS`] fresh draws of the fit, with the
/// clinical design's achieved low risk on the same draws.
fn evaluate_posterior(
    req: &PlanRequest,
    rec: &FitRecord,
    patient: &Patient,
    run: &ClosedLoopResult,
    reference: &Reference,
) -> Result<PosteriorOutcome> {
    let seed = run.scenario.noise_seed;
    let evaluation = posterior::evaluate(&PosteriorRequest {
        patient,
        posterior: &rec.posterior,
        dose_model: run.settings.dose_model,
        doses: &run.dose_events(),
        start: run.scenario.initial_state,
        reference,
        days: req.days,
        seed,
    })?;
    let fresh = rec
        .posterior
        .draws(patient, posterior::POSTERIOR_DRAWS, seed)
        .map_err(|e| Error::at(Field::Posterior, e))?;
    let fresh_low_risk = run
        .risk_on_draws(&fresh)
        .transpose()
        .map_err(|e| Error::from_core(e, Field::Posterior))?;
    Ok(PosteriorOutcome {
        evaluation,
        planning_low_risk: run.posterior_risk,
        fresh_low_risk,
    })
}

/// A plan's schedule on a fit's posterior.
#[derive(Debug, Clone)]
pub struct PosteriorOutcome {
    /// Band, RMSE quantiles and risks on [`posterior::POSTERIOR_DRAWS`] fresh draws.
    pub evaluation: PosteriorEvaluation,
    /// The clinical design: the run's doses on the [`PLANNING_DRAWS`] it planned over.
    pub planning_low_risk: Option<LowRisk>,
    /// The clinical design: the same on the fresh draws (not used in planning).
    pub fresh_low_risk: Option<LowRisk>,
}

/// How the doses of a controller are shown: to the dose step's precision.
pub fn dose_display(c: &ControllerSettings) -> DoseDisplay {
    DoseDisplay::new(c.dose_step_mg, c.quantize != Quantize::None)
}

impl PlanResult {
    /// How this plan's doses are shown.
    pub fn shown(&self) -> DoseDisplay {
        dose_display(&self.run.settings)
    }

    /// The record of the plan (`hpa mpc`'s summary.json): what ran (version, every parameter,
    /// the parameter file, dose model, noise, settings), the metrics, daily totals, notes,
    /// solver statistics, each decision and, with a posterior, its evaluation.
    pub fn summary(&self, req: &PlanRequest) -> Value {
        let r = &self.run;
        let m = r.metrics;
        let sc = &r.scenario;
        let shown = self.shown();
        let mut v = json!({
            "hpa_version": HPA_VERSION,
            "preset": r.settings.preset.name(),
            "patient": self.patient.preset.name(),
            "parameters": parameters(&self.patient),
            "kinetics": self.patient.kinetics.name(),
            "params_file": req.patient.params_file,
            "dose_model": r.settings.dose_model.name(),
            "assay_noise": {"sd_ug_dl": sc.assay_noise_sd_ug_dl, "seed": sc.noise_seed},
            "reference": req.reference.label(),
            "rmse_ug_dl": m.rmse_ug_dl,
            "mean_cortisol_ug_dl": m.mean_cortisol_ug_dl,
            "min_cortisol_ug_dl": m.min_cortisol_ug_dl,
            "max_cortisol_ug_dl": m.max_cortisol_ug_dl,
            "time_in_range": m.time_in_range,
            "metrics_from_min": METRICS_FROM_MIN,
            "clinical": clinical_json(&r.clinical),
            "overrides": r.settings.overrides().iter().map(ToString::to_string).collect::<Vec<_>>(),
            "daily_totals_mg": r.daily_totals_mg.iter().map(|t| shown.value(*t)).collect::<Vec<_>>(),
            "feasible": r.feasible,
            "highest_sustainable_ug_dl": r.highest_sustainable_ug_dl,
            "notes": r.notes(),
            "solver": solver_json(r),
            "decisions": decisions_json(r, shown),
            "operating_point": {"crh": r.operating_point[0], "acth": r.operating_point[1], "cortisol": r.operating_point[2]},
            "config": SettingsView::new(&r.settings, sc),
        });
        if let Some(p) = &self.posterior {
            v["posterior"] = posterior_json(p, &r.settings);
        }
        v
    }
}

/// The clinical outcome measures of a run (from day 2; daily doses and doses per day for every
/// day), under the keys every edge reports.
pub fn clinical_json(c: &ClinicalMetrics) -> Value {
    json!({
        "waking_time_below_3": c.waking_time_below_3,
        "time_below_zone": c.time_below_zone,
        "time_above_zone": c.time_above_zone,
        "min_waking_cortisol_ug_dl": c.min_waking_cortisol_ug_dl.is_finite().then_some(c.min_waking_cortisol_ug_dl),
        "daily_doses_mg": c.daily_mg,
        "doses_per_day": c.doses_per_day,
        "zero_dose_days": c.zero_dose_days(),
        "once_daily_days": c.once_daily_days(),
    })
}

/// The `posterior` object of a plan's summary: the evaluation on fresh draws and, for the
/// clinical design, its risk limit and the achieved low risk on the planning and the fresh
/// draws.
pub fn posterior_json(p: &PosteriorOutcome, c: &ControllerSettings) -> Value {
    let mut v = posterior::summary(&p.evaluation);
    let risk = |l: &LowRisk| json!({"draws": l.draws, "low_draws": l.low, "share": l.share()});
    if let Some(cs) = &c.clinical {
        v["max_low_risk"] = json!(cs.max_low_risk);
        v["planning_low_risk"] = p.planning_low_risk.as_ref().map_or(Value::Null, risk);
        v["fresh_low_risk"] = p.fresh_low_risk.as_ref().map_or(Value::Null, risk);
        v["risk_limit_met"] = json!(p.planning_low_risk.as_ref().is_some_and(|l| {
            hpa_core::control::clinical::risk::allowed_low_draws(l.draws, cs.max_low_risk)
                .is_some_and(|a| l.low <= a)
        }));
    }
    v
}

fn solver_json(r: &ClosedLoopResult) -> Value {
    let s = &r.solver;
    json!({
        "qp_solver": "clarabel",
        "solves": s.solves,
        "failures": s.failures,
        "active_set_solves": s.active_set_solves,
        "almost_solved": s.almost_solved,
        "retries": s.retries,
        "fallbacks": s.fallbacks,
        "iterations": s.iterations,
        "solve_time_s": s.solve_time_s,
        "exact_nodes": s.exact_nodes,
        "exact_capped": s.exact_capped,
        "dare_residual": s.dare_residual,
        "dare_iterations": s.dare_iterations,
    })
}

fn decisions_json(r: &ClosedLoopResult, shown: DoseDisplay) -> Vec<Value> {
    r.decisions
        .iter()
        .map(|d| {
            json!({
                "day": d.day,
                "clock": format_clock(d.clock_min),
                "dose_mg": shown.value(d.dose_mg),
                "continuous_mg": d.continuous_mg.is_finite().then_some(d.continuous_mg),
                "fallback": d.fallback,
                "qp_status": d.qp_status.name(),
                "qp_iterations": d.qp_iterations,
                "qp_attempts": d.qp_attempts,
            })
        })
        .collect()
}
