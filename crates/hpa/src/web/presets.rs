//! `GET /api/presets`: the patient presets with every parameter (value, unit, valid range), the
//! standard regimens, the normal ranges and the API's limits, so the page builds its form from
//! the same tables the library validates with.

use hpa_core::Domain;
use hpa_core::control::clinical::stops::GUIDELINE_MIN_DOSES_PER_DAY;
use hpa_core::dosing::{GUIDELINE_DAILY_MG, Regimen, format_clock};
use hpa_core::metrics::{NORMAL_ACTH_PG_ML, NORMAL_CORTISOL_UG_DL, NORMAL_CRH_PG_ML};
use hpa_core::patient::{Patient, Preset};
use serde::Serialize;

use hpa_core::control::ControllerSettings;

use super::limits::{self, DEFAULT_DAYS, MAX_DAYS, MAX_LIST_ITEMS, MAX_SAMPLE_MIN};
use super::tablets::TABLET_STRENGTHS_MG;
use crate::app::patient::default_dose_model;

/// Parameters the page shows first (the rest sit under "all parameters").
pub const KEY_PARAMETERS: [&str; 6] = ["k0", "k1", "k2", "w3", "kappa", "delta"];

#[derive(Serialize)]
pub struct PresetsResponse {
    presets: Vec<PresetInfo>,
    regimens: Vec<RegimenInfo>,
    normal_ranges: NormalRanges,
    tablets_mg: Vec<f64>,
    controllers: Vec<ControllerInfo>,
    /// The guideline's hard stops: a limit beyond them needs an explicit override.
    guideline: Guideline,
    limits: Limits,
}

/// The guideline's daily range and fewest doses per day (Endocrine Society, docs/clinical.md).
#[derive(Serialize)]
struct Guideline {
    daily_min_mg: f64,
    daily_max_mg: f64,
    min_doses_per_day: usize,
}

/// The MPC presets' settings: the defaults of `/api/recommend`.
#[derive(Serialize)]
struct ControllerInfo {
    name: String,
    dose_step_mg: f64,
    max_dose_mg: f64,
    daily_max_mg: f64,
    daily_min_mg: f64,
    /// The fewest doses per day (the clinical preset's hard stop; absent for the others).
    min_doses_per_day: Option<usize>,
    dose_times: Vec<String>,
    quantize: &'static str,
    horizon: usize,
    control_horizon: usize,
    ts_min: f64,
    dose_model: &'static str,
}

#[derive(Serialize)]
struct PresetInfo {
    name: &'static str,
    description: &'static str,
    model: &'static str,
    /// The dose model a request without `dose_model` uses for this preset.
    default_dose_model: &'static str,
    parameters: Vec<ParamInfo>,
}

#[derive(Serialize)]
struct ParamInfo {
    name: &'static str,
    value: f64,
    unit: &'static str,
    description: &'static str,
    /// The valid range in words, e.g. "a number in [0, 1]".
    range: String,
    /// Lower bound (`null` if none) and whether it is excluded.
    min: Option<f64>,
    min_exclusive: bool,
    max: Option<f64>,
    key: bool,
}

#[derive(Serialize)]
struct RegimenInfo {
    name: &'static str,
    label: &'static str,
    daily_total_mg: f64,
    doses: Vec<ClockDoseOut>,
}

#[derive(Serialize)]
struct ClockDoseOut {
    clock: String,
    dose_mg: f64,
}

#[derive(Serialize)]
struct NormalRanges {
    crh_pg_ml: [f64; 2],
    acth_pg_ml: [f64; 2],
    cortisol_ug_dl: [f64; 2],
}

#[derive(Serialize)]
struct Limits {
    max_days: u32,
    default_days: u32,
    max_list_items: usize,
    max_sample_min: f64,
    max_body_bytes: usize,
    dose_steps_mg: [f64; 2],
    max_dose_mg: f64,
    daily_max_mg: f64,
    max_dose_times: usize,
    max_horizon_min: f64,
    max_control_horizon: usize,
}

fn bounds(d: Domain) -> (Option<f64>, bool, Option<f64>) {
    match d {
        Domain::Finite => (None, false, None),
        Domain::Positive => (Some(0.0), true, None),
        Domain::NonNegative => (Some(0.0), false, None),
        Domain::Closed(lo, hi) => (Some(lo), false, Some(hi)),
        Domain::LeftOpen(lo, hi) => (Some(lo), true, Some(hi)),
    }
}

fn description(p: Preset) -> &'static str {
    match p {
        Preset::Normal => "Healthy individual (Bangsgaard & Ottesen 2017, subject f)",
        Preset::Primary => "Primary adrenal insufficiency (seed Table 2)",
        Preset::Secondary => "Secondary adrenal insufficiency (seed Table 2)",
        Preset::PrimaryHc => {
            "Primary adrenal insufficiency (seed Table 2) with published hydrocortisone kinetics"
        }
        Preset::SecondaryHc => {
            "Secondary adrenal insufficiency (seed Table 2) with published hydrocortisone kinetics"
        }
    }
}

/// The response (independent of the request; built once per call, cheaply).
pub fn presets() -> PresetsResponse {
    PresetsResponse {
        presets: Preset::ALL.into_iter().map(preset_info).collect(),
        regimens: vec![
            regimen_info("hc20", "Standard 20 mg/day (12/4/4 mg)", Regimen::hc20()),
            regimen_info("hc25", "Standard 25 mg/day (15/5/5 mg)", Regimen::hc25()),
        ],
        normal_ranges: NormalRanges {
            crh_pg_ml: NORMAL_CRH_PG_ML,
            acth_pg_ml: NORMAL_ACTH_PG_ML,
            cortisol_ug_dl: NORMAL_CORTISOL_UG_DL,
        },
        tablets_mg: TABLET_STRENGTHS_MG.iter().rev().copied().collect(),
        controllers: [
            ControllerSettings::clinical(),
            ControllerSettings::recommended(),
            ControllerSettings::paper(),
        ]
        .iter()
        .map(controller_info)
        .collect(),
        guideline: Guideline {
            daily_min_mg: GUIDELINE_DAILY_MG[0],
            daily_max_mg: GUIDELINE_DAILY_MG[1],
            min_doses_per_day: GUIDELINE_MIN_DOSES_PER_DAY,
        },
        limits: limits_info(),
    }
}

fn preset_info(p: Preset) -> PresetInfo {
    let patient = Patient::preset(p);
    let parameters = patient
        .specs()
        .into_iter()
        .map(|s| {
            let (min, min_exclusive, max) = bounds(s.domain);
            ParamInfo {
                name: s.name,
                value: s.value,
                unit: s.unit,
                description: s.description,
                range: s.domain.describe(),
                min,
                min_exclusive,
                max,
                key: KEY_PARAMETERS.contains(&s.name),
            }
        })
        .collect();
    PresetInfo {
        name: p.name(),
        description: description(p),
        model: patient.model.name(),
        default_dose_model: default_dose_model(p).name(),
        parameters,
    }
}

fn regimen_info(name: &'static str, label: &'static str, r: Regimen) -> RegimenInfo {
    RegimenInfo {
        name,
        label,
        daily_total_mg: r.daily_total_mg(),
        doses: r
            .items
            .iter()
            .map(|&(t, mg)| ClockDoseOut {
                clock: format_clock(t),
                dose_mg: mg,
            })
            .collect(),
    }
}

fn controller_info(c: &ControllerSettings) -> ControllerInfo {
    ControllerInfo {
        dose_step_mg: c.dose_step_mg,
        max_dose_mg: c.max_dose_mg,
        daily_max_mg: c.daily_max_mg,
        daily_min_mg: c.daily_min_mg,
        min_doses_per_day: c.clinical.as_ref().map(|k| k.min_doses_per_day),
        dose_times: c.dose_times_min.iter().map(|t| format_clock(*t)).collect(),
        quantize: c.quantize.name(),
        horizon: c.horizon,
        control_horizon: c.control_horizon,
        ts_min: c.ts_min,
        dose_model: c.dose_model.name(),
        name: c.preset.name().to_string(),
    }
}

fn limits_info() -> Limits {
    Limits {
        max_days: MAX_DAYS,
        default_days: DEFAULT_DAYS,
        max_list_items: MAX_LIST_ITEMS,
        max_sample_min: MAX_SAMPLE_MIN,
        max_body_bytes: limits::MAX_BODY_BYTES,
        dose_steps_mg: limits::DOSE_STEPS_MG,
        max_dose_mg: limits::MAX_DOSE_LIMIT_MG,
        daily_max_mg: limits::DAILY_MAX_LIMIT_MG,
        max_dose_times: limits::MAX_DOSE_TIMES,
        max_horizon_min: limits::MAX_HORIZON_MIN,
        max_control_horizon: limits::MAX_CONTROL_HORIZON,
    }
}
