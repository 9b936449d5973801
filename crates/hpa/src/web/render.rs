//! The answer of `POST /api/recommend`: the plan as a schedule a patient can follow (clock time,
//! mg, tablets, daily totals), the predicted curves, the standard regimens for comparison, the
//! measured cortisol against the current regimen's prediction, warnings, assumptions and the
//! posterior band; built from the application layer's plan and comparison.

use std::collections::BTreeMap;

use hpa_core::closed_loop::ClosedLoopResult;
use hpa_core::control::ControllerSettings;
use hpa_core::dosing::format_clock;
use hpa_core::metrics::Metrics;
use serde::Serialize;

use super::request::{Curves, HPA_VERSION, ScheduleItem, parameter_table};
use super::warnings::is_at;
use crate::app::compare::{CompareResult, MeasurementComparison};
use crate::app::numbers::round_sig;
use crate::app::plan::{PlanRequest, PlanResult};
use crate::app::reference::Goal;
use crate::app::settings::ControllerView;

/// The settings that ran (defaults filled in).
#[derive(Debug, Clone, Serialize)]
pub struct Settings {
    pub preset: String,
    #[serde(flatten)]
    pub controller: ControllerView,
    pub sample_min: u32,
    /// `untreated` or `current_regimen`.
    pub start: &'static str,
    /// Assay noise on the controller's cortisol samples [µg/dL SD] (0: none) and its seed.
    pub assay_noise_sd_ug_dl: f64,
    pub noise_seed: u64,
}

/// One dose of the recommended schedule.
#[derive(Debug, Clone, Serialize)]
pub struct PlannedDose {
    #[serde(flatten)]
    pub item: ScheduleItem,
    /// The optimizer's continuous dose before rounding to the step [mg] (`null` if it failed).
    pub continuous_mg: Option<f64>,
    /// The optimizer failed and the documented safe fallback decided.
    pub fallback: bool,
    /// How the optimizer's solve ended: `solved`, `almost_solved` or `failed`.
    pub qp_status: &'static str,
    /// The dose equals the per-dose maximum.
    pub at_dose_limit: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct DaySummary {
    pub day: u32,
    pub total_mg: f64,
    pub tablets: Vec<String>,
    pub daily_max_reached: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct MetricsOut {
    pub rmse_ug_dl: f64,
    pub mean_cortisol_ug_dl: f64,
    pub min_cortisol_ug_dl: f64,
    pub max_cortisol_ug_dl: f64,
    pub time_in_range: f64,
}

impl From<Metrics> for MetricsOut {
    fn from(m: Metrics) -> Self {
        MetricsOut {
            rmse_ug_dl: round_sig(m.rmse_ug_dl, 5),
            mean_cortisol_ug_dl: round_sig(m.mean_cortisol_ug_dl, 5),
            min_cortisol_ug_dl: round_sig(m.min_cortisol_ug_dl, 5),
            max_cortisol_ug_dl: round_sig(m.max_cortisol_ug_dl, 5),
            time_in_range: round_sig(m.time_in_range, 5),
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    pub name: &'static str,
    pub label: &'static str,
    pub daily_total_mg: f64,
    pub metrics: MetricsOut,
    /// The clinical outcome measures (from day 2).
    pub clinical: serde_json::Value,
    pub trajectory: Curves,
}

/// The response body.
#[derive(Debug, Clone, Serialize)]
pub struct RecommendResponse {
    pub hpa_version: &'static str,
    pub patient: String,
    /// Every parameter used (preset plus overrides, dose-model parameters included).
    pub parameters: BTreeMap<&'static str, f64>,
    pub days: u32,
    pub settings: Settings,
    pub goal: Goal,
    pub schedule: Vec<PlannedDose>,
    pub days_summary: Vec<DaySummary>,
    pub feasible: bool,
    /// Highest daily-mean cortisol sustainable under the daily maximum [µg/dL].
    pub highest_sustainable_ug_dl: f64,
    pub warnings: Vec<String>,
    /// The controller's own notes (also among the warnings).
    pub notes: Vec<String>,
    pub assumptions: Vec<String>,
    pub metrics: MetricsOut,
    pub trajectory: Curves,
    pub comparison: Vec<Comparison>,
    pub measurements: Option<MeasurementComparison>,
    /// The schedule on the posterior draws (with `posterior` in the request).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub posterior: Option<serde_json::Value>,
    /// The clinical outcome measures of the plan (from day 2).
    pub clinical: serde_json::Value,
    /// Hard stops loosened beyond the guideline, explicitly, in words.
    pub overrides: Vec<String>,
}

/// What the page asked for besides the plan: the patient's name as sent, the curves' sampling,
/// the comparison and the warnings that depend on the current regimen.
pub struct Extras {
    pub patient: String,
    pub sample_min: u32,
    /// The standard regimens' runs, with their labels.
    pub comparison: Vec<(&'static str, &'static str, CompareResult)>,
    pub measurements: Option<MeasurementComparison>,
    pub warnings: Vec<String>,
}

/// The response of a plan and its extras.
pub fn response(req: &PlanRequest, plan: &PlanResult, extras: Extras) -> RecommendResponse {
    let res = &plan.run;
    let cfg = &res.settings;
    let step = extras.sample_min as usize;
    RecommendResponse {
        hpa_version: HPA_VERSION,
        patient: extras.patient,
        parameters: parameter_table(&plan.patient),
        days: req.days,
        settings: Settings {
            preset: cfg.preset.name().to_string(),
            controller: ControllerView::from(cfg),
            sample_min: extras.sample_min,
            start: req.start.name(),
            assay_noise_sd_ug_dl: res.scenario.assay_noise_sd_ug_dl,
            noise_seed: res.scenario.noise_seed,
        },
        assumptions: assumptions(
            cfg,
            &plan.goal,
            plan.patient.preset.name(),
            req.start.name() != "untreated",
        ),
        goal: plan.goal.clone(),
        schedule: schedule(plan),
        days_summary: days_summary(plan),
        feasible: res.feasible,
        highest_sustainable_ug_dl: round_sig(res.highest_sustainable_ug_dl, 4),
        warnings: extras.warnings,
        notes: res.notes(),
        metrics: res.metrics.into(),
        trajectory: Curves::from_trajectory(&res.trajectory, step, Some(&res.reference_ug_dl)),
        comparison: extras
            .comparison
            .iter()
            .map(|(name, label, c)| comparison(name, label, c, step))
            .collect(),
        measurements: extras.measurements,
        posterior: plan.posterior.as_ref().map(|p| posterior(p, cfg)),
        clinical: crate::app::plan::clinical_json(&res.clinical),
        overrides: cfg.overrides().iter().map(ToString::to_string).collect(),
    }
}

fn comparison(
    name: &'static str,
    label: &'static str,
    c: &CompareResult,
    step: usize,
) -> Comparison {
    let run = &c.candidates[0];
    Comparison {
        name,
        label,
        daily_total_mg: run.daily_total_mg,
        metrics: run.metrics.into(),
        clinical: crate::app::plan::clinical_json(&run.clinical),
        trajectory: Curves::from_trajectory(&run.trajectory, step, None),
    }
}

fn schedule(plan: &PlanResult) -> Vec<PlannedDose> {
    let cfg = &plan.run.settings;
    let shown = plan.shown();
    plan.run
        .decisions
        .iter()
        .map(|d| PlannedDose {
            item: ScheduleItem::shown(d.t_min, d.dose_mg, shown),
            continuous_mg: d
                .continuous_mg
                .is_finite()
                .then(|| round_sig(d.continuous_mg, 4)),
            fallback: d.fallback,
            qp_status: d.qp_status.name(),
            at_dose_limit: is_at(d.dose_mg, cfg.max_dose_mg),
        })
        .collect()
}

fn days_summary(plan: &PlanResult) -> Vec<DaySummary> {
    let shown = plan.shown();
    let res = &plan.run;
    res.daily_totals_mg
        .iter()
        .enumerate()
        .map(|(i, &t)| DaySummary {
            day: i as u32 + 1,
            total_mg: shown.value(t),
            tablets: daily_tablets(res, i as u32 + 1),
            daily_max_reached: is_at(t, res.settings.daily_max_mg),
        })
        .collect()
}

/// The posterior evaluation: draws, RMSE quantiles, risks and the band (to 5 digits).
fn posterior(p: &crate::app::plan::PosteriorOutcome, c: &ControllerSettings) -> serde_json::Value {
    let mut v = crate::app::plan::posterior_json(p, c);
    let ev = &p.evaluation;
    let r = |x: &[f64]| x.iter().map(|y| round_sig(*y, 5)).collect::<Vec<_>>();
    v["band"] = serde_json::json!({
        "t_min": ev.t_min, "p05_ug_dl": r(&ev.p05), "p50_ug_dl": r(&ev.p50), "p95_ug_dl": r(&ev.p95),
    });
    v
}

fn assumptions(
    cfg: &ControllerSettings,
    goal: &Goal,
    preset: &str,
    on_current: bool,
) -> Vec<String> {
    vec![
        format!(
            "Patient model: the {preset} preset of the seed paper's HPA-axis model, with the \
             listed parameters; individual patients differ."
        ),
        if on_current {
            "Day 1 starts at 00:00 on the current regimen: its periodic steady state (the \
             state that a day of the regimen brings back to itself); metrics count from day 2."
                .to_string()
        } else {
            "Day 1 starts at 00:00 from the untreated steady state (no hydrocortisone on board); \
             day 1 is the start-up, so metrics count from day 2."
                .to_string()
        },
        format!(
            "Doses are taken exactly at {} and act as the {} dose model describes{}.",
            cfg.dose_times_min
                .iter()
                .map(|t| format_clock(*t))
                .collect::<Vec<_>>()
                .join(", "),
            cfg.dose_model.name(),
            if !cfg.dose_model.has_gut() {
                " (an immediate rise of cortisol by kappa µg/dL per mg)"
            } else {
                " (first-order absorption from the gut)"
            }
        ),
        format!(
            "Goal: {}; the controller ({} preset) re-plans at every dose from the model's own \
             cortisol, sampled every {} min; no stress, illness or missed doses are modelled.",
            goal.description,
            cfg.preset.name(),
            cfg.ts_min
        ),
        "Tablets: hydrocortisone 5, 10 and 20 mg, scored, so halves (2.5, 5, 10 mg) can be taken."
            .to_string(),
    ]
}

fn daily_tablets(res: &ClosedLoopResult, day: u32) -> Vec<String> {
    res.decisions
        .iter()
        .filter(|d| d.day == day && d.dose_mg > 0.0)
        .map(|d| {
            format!(
                "{} {}",
                format_clock(d.clock_min),
                super::tablets::format_tablets(d.dose_mg)
                    .unwrap_or_else(|| format!("{} mg", round_sig(d.dose_mg, 4)))
            )
        })
        .collect()
}
