//! JSON pieces shared by the endpoints and their translation into the application layer's
//! types: the patient, regimens, clock-timed doses and measurements, initial states, goals and
//! clock lists; and the curves and schedule items sent back. Checks are the application
//! layer's; only the JSON's shape and the API's size limits are checked here.

use std::collections::BTreeMap;

use hpa_core::dosing::Regimen;
use hpa_core::model::circadian::DAY_MIN;
use hpa_core::plant::simulate::Trajectory;
use serde::{Deserialize, Serialize};

use super::error::ApiError;
pub use super::limits::{MAX_LIST_ITEMS, MAX_REGIMEN_ITEMS};
use crate::app::clinical::ClinicalInput;
use crate::app::history::{DayDose as AppDayDose, MeasuredValue};
use crate::app::numbers::{DoseDisplay, round_sig};
use crate::app::parse::{self, Initial};
use crate::app::patient::{PatientSpec, parse_kinetics, parse_preset};
use crate::app::reference::ReferenceSpec;
use crate::app::{Error, Field};
use crate::io::measurements::CortisolUnit;

pub use crate::io::trace::{HPA_VERSION, parameters as parameter_table};

/// An application error with every field under its own name.
pub fn app_error(e: Error) -> ApiError {
    ApiError::from_app(e, &[])
}

/// A patient: preset name, kinetics (`linear`, `binding`; absent: the preset's), CBG [nmol/L]
/// and parameter overrides by the paper's names; a typed half-life (`w3`) or rise per 10 mg
/// (`kappa`) outside its clinical bounds is refused.
pub fn patient_spec(
    preset: &str,
    params: &BTreeMap<String, f64>,
    kinetics: Option<&str>,
    cbg_nmol_l: Option<f64>,
) -> Result<PatientSpec, ApiError> {
    let preset = parse_preset(preset).map_err(app_error)?;
    let overrides: Vec<(String, f64)> = params.iter().map(|(k, v)| (k.clone(), *v)).collect();
    crate::app::plausible::check_key_overrides(&overrides).map_err(app_error)?;
    let mut spec = PatientSpec::with(preset, overrides);
    spec.kinetics = kinetics
        .map(parse_kinetics)
        .transpose()
        .map_err(app_error)?;
    spec.cbg_nmol_l = cbg_nmol_l;
    Ok(spec)
}

/// `dose_model`: `bolus` or `oral`; absent: the preset's.
pub fn dose_model(s: Option<&str>) -> Result<Option<hpa_core::dosing::DoseModel>, ApiError> {
    s.map(parse::dose_model).transpose().map_err(app_error)
}

/// A daily regimen: `"hc20"`, `"hc25"`, `"none"`, `"HH:MM=mg,…"` or a list of
/// `{"clock": "HH:MM", "dose_mg": x}`.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum RegimenSpec {
    Text(String),
    Items(Vec<ClockDose>),
}

/// One dose at a clock time, every day.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClockDose {
    pub clock: String,
    pub dose_mg: f64,
}

fn too_many_regimen_items(field: &str, n: usize) -> ApiError {
    ApiError::field(
        field,
        format!("{n} doses a day: at most {MAX_REGIMEN_ITEMS} are accepted"),
    )
}

/// The regimen `spec` of the request field `name` (the application's `field`).
pub fn regimen(field: Field, name: &str, spec: &RegimenSpec) -> Result<Regimen, ApiError> {
    let renamed = [(field, name)];
    let err = |e| ApiError::from_app(e, &renamed);
    let r = match spec {
        RegimenSpec::Text(s) => parse::regimen_of(field, s).map_err(err)?,
        RegimenSpec::Items(items) => {
            if items.len() > MAX_REGIMEN_ITEMS {
                return Err(too_many_regimen_items(name, items.len()));
            }
            let entries = items
                .iter()
                .enumerate()
                .map(|(i, it)| Ok((parse::entry_clock(field, i, &it.clock)?, it.dose_mg)))
                .collect::<crate::app::Result<Vec<_>>>()
                .map_err(err)?;
            parse::regimen_entries(field, &entries).map_err(err)?
        }
    };
    if r.items.len() > MAX_REGIMEN_ITEMS {
        return Err(too_many_regimen_items(name, r.items.len()));
    }
    Ok(r)
}

/// A dose on a given day (from 1) at a clock time.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DayDose {
    pub day: u32,
    pub clock: String,
    pub dose_mg: f64,
}

fn at_most<T>(field: &str, what: &str, items: &[T]) -> Result<(), ApiError> {
    if items.len() > MAX_LIST_ITEMS {
        return Err(ApiError::field(
            field,
            format!(
                "{} {what}: at most {MAX_LIST_ITEMS} are accepted",
                items.len()
            ),
        ));
    }
    Ok(())
}

/// The doses of `doses` as the application's.
pub fn day_doses(doses: &[DayDose]) -> Result<Vec<AppDayDose>, ApiError> {
    at_most("doses", "doses", doses)?;
    doses
        .iter()
        .enumerate()
        .map(|(i, d)| {
            Ok(AppDayDose {
                day: d.day,
                clock_min: parse::entry_clock(Field::Doses, i, &d.clock)?,
                dose_mg: d.dose_mg,
            })
        })
        .collect::<crate::app::Result<Vec<_>>>()
        .map_err(app_error)
}

/// A measured cortisol on a given day (from 1) at a clock time: serum total in µg/dL or nmol/L,
/// serum free or salivary in nmol/L (exactly one of the four).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Measurement {
    pub day: u32,
    pub clock: String,
    pub cortisol_ug_dl: Option<f64>,
    pub cortisol_nmol_l: Option<f64>,
    pub cortisol_free_nmol_l: Option<f64>,
    pub cortisol_saliva_nmol_l: Option<f64>,
    /// The lab reported the value below its limit of quantification; the value given is the
    /// limit (a censored value: the fit uses it as such, `next` refuses it).
    #[serde(default)]
    pub below_loq: bool,
}

/// The measurements as the application's values, each in its unit.
pub fn measured_values(ms: &[Measurement]) -> Result<Vec<MeasuredValue>, ApiError> {
    at_most("measurements", "measurements", ms)?;
    ms.iter()
        .enumerate()
        .map(|(i, m)| {
            let given: Vec<(f64, CortisolUnit)> = [
                (m.cortisol_ug_dl, CortisolUnit::UgDl),
                (m.cortisol_nmol_l, CortisolUnit::NmolL),
                (m.cortisol_free_nmol_l, CortisolUnit::FreeNmolL),
                (m.cortisol_saliva_nmol_l, CortisolUnit::SalivaNmolL),
            ]
            .into_iter()
            .filter_map(|(v, u)| v.map(|v| (v, u)))
            .collect();
            let [(value, unit)] = given[..] else {
                return Err(ApiError::field(
                    format!("measurements[{i}]"),
                    "give exactly one of cortisol_ug_dl, cortisol_nmol_l, cortisol_free_nmol_l \
                     and cortisol_saliva_nmol_l",
                ));
            };
            let clock_min =
                parse::entry_clock(Field::Measurements, i, &m.clock).map_err(app_error)?;
            Ok(MeasuredValue {
                day: m.day,
                clock_min,
                value,
                unit,
                below_loq: m.below_loq,
            })
        })
        .collect()
}

/// The measurements of a history of `days` days, in µg/dL.
pub fn measurements(
    ms: &[Measurement],
    days: u32,
) -> Result<Vec<crate::io::measurements::MeasuredCortisol>, ApiError> {
    crate::app::history::measurements(&measured_values(ms)?, days).map_err(app_error)
}

/// Initial state: `"equilibrium"` (default) or `[CRH, ACTH, cortisol]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum InitialSpec {
    Named(String),
    State([f64; 3]),
}

/// The initial state of `spec`.
pub fn initial(spec: Option<&InitialSpec>) -> Result<Initial, ApiError> {
    match spec {
        None => Ok(Initial::Equilibrium),
        Some(InitialSpec::Named(s)) if s == "equilibrium" => Ok(Initial::Equilibrium),
        Some(InitialSpec::Named(s)) => Err(ApiError::field(
            "initial",
            format!("`{s}`: expected \"equilibrium\" or [CRH, ACTH, cortisol]"),
        )),
        Some(InitialSpec::State(x)) => parse::check_initial(*x)
            .map(Initial::State)
            .map_err(app_error),
    }
}

/// `reference`: a level in µg/dL, `"sin"`, `"healthy"`, or `[[t_min, cortisol], …]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum ReferenceJson {
    Level(f64),
    Name(String),
    Table(Vec<[f64; 2]>),
}

/// The goal of `spec`.
pub fn reference(spec: &ReferenceJson) -> Result<ReferenceSpec, ApiError> {
    match spec {
        ReferenceJson::Level(v) => Ok(ReferenceSpec::Level(*v)),
        ReferenceJson::Name(s) => ReferenceSpec::parse(s).map_err(app_error),
        ReferenceJson::Table(points) => {
            at_most("reference", "points", points)?;
            Ok(ReferenceSpec::Table {
                source: format!("table of {} points", points.len()),
                points: points.iter().map(|p| (p[0], p[1])).collect(),
                sha256: None,
            })
        }
    }
}

/// `dose_times`: `"08:00,14:00,20:00"` or `["08:00", "14:00", "20:00"]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum ClockList {
    Text(String),
    List(Vec<String>),
}

/// The clock times of `field`.
pub fn clocks(field: Field, list: Option<&ClockList>) -> Result<Option<Vec<f64>>, ApiError> {
    let Some(list) = list else { return Ok(None) };
    let items: Vec<String> = match list {
        ClockList::Text(s) => parse::comma_list(s).into_iter().map(String::from).collect(),
        ClockList::List(v) => v.clone(),
    };
    parse::clock_list(field, &items)
        .map(Some)
        .map_err(app_error)
}

/// The clinical preset's fields of a body.
pub struct ClinicalFields<'a> {
    pub waking: Option<&'a str>,
    pub min_doses_per_day: Option<usize>,
    pub largest_first: Option<bool>,
    pub bedtime: Option<&'a str>,
    pub last_dose_before_bed_h: Option<f64>,
    pub max_daily_change_mg: Option<f64>,
    pub overrides: Option<&'a ClockList>,
    pub max_low_risk: Option<f64>,
}

/// The clinical settings of a body, as the application's input.
pub fn clinical_input(f: ClinicalFields) -> Result<ClinicalInput, ApiError> {
    let overrides = match f.overrides {
        None => vec![],
        Some(ClockList::Text(s)) => parse::overrides(s).map_err(app_error)?,
        Some(ClockList::List(v)) => parse::overrides(&v.join(",")).map_err(app_error)?,
    };
    Ok(ClinicalInput {
        waking: f.waking.map(parse::waking).transpose().map_err(app_error)?,
        min_doses_per_day: f.min_doses_per_day,
        largest_first: f.largest_first,
        bedtime_min: f
            .bedtime
            .map(parse::bedtime)
            .transpose()
            .map_err(app_error)?,
        last_dose_before_bed_h: f.last_dose_before_bed_h,
        max_daily_change_mg: f.max_daily_change_mg,
        overrides,
        max_low_risk: f.max_low_risk,
        current_regimen: None,
    })
}

/// Curves as columns, ready for a chart.
#[derive(Debug, Clone, Serialize, Default)]
pub struct Curves {
    pub t_min: Vec<f64>,
    pub crh: Vec<f64>,
    pub acth: Vec<f64>,
    pub cortisol: Vec<f64>,
    /// Free cortisol [µg/dL], for a patient with binding kinetics.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cortisol_free: Option<Vec<f64>>,
    pub dose_mg: Vec<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference: Option<Vec<f64>>,
}

impl Curves {
    /// Every `step`-th sample of a trajectory (plus the last); doses in between are added to the
    /// kept sample at or after them, so the dose column still sums to the doses given.
    pub fn from_trajectory(tr: &Trajectory, step: usize, reference: Option<&[f64]>) -> Self {
        let step = step.max(1);
        let n = tr.t_min.len();
        let mut c = Curves {
            reference: reference.map(|_| Vec::new()),
            ..Default::default()
        };
        let mut pending = 0.0;
        for i in 0..n {
            pending += tr.dose_mg[i];
            if i % step == 0 || i + 1 == n {
                c.t_min.push(tr.t_min[i]);
                c.crh.push(round_sig(tr.x[i][0], 5));
                c.acth.push(round_sig(tr.x[i][1], 5));
                c.cortisol.push(round_sig(tr.x[i][2], 5));
                c.dose_mg.push(round_sig(pending, 6));
                pending = 0.0;
                if let (Some(r), Some(out)) = (reference, c.reference.as_mut()) {
                    out.push(r.get(i).map_or(f64::NAN, |v| round_sig(*v, 5)));
                }
            }
        }
        c
    }

    /// The same curves with free cortisol `free` (one value per sample of the trajectory they
    /// were taken from, every `step`-th kept as the others are).
    pub fn with_free(mut self, free: Option<&[f64]>, step: usize) -> Self {
        self.cortisol_free = free.map(|f| {
            let (step, n) = (step.max(1), f.len());
            (0..n)
                .filter(|i| i % step == 0 || i + 1 == n)
                .map(|i| round_sig(f[i], 5))
                .collect()
        });
        self
    }
}

/// One dose of a schedule, as a patient takes it.
#[derive(Debug, Clone, Serialize)]
pub struct ScheduleItem {
    /// Day from 1.
    pub day: u32,
    /// Clock time `HH:MM`.
    pub clock: String,
    /// Minutes from 00:00 of day 1.
    pub t_min: f64,
    pub dose_mg: f64,
    /// The dose as whole and half 5/10/20 mg tablets ("1½ × 10 mg"); `null` if no tablets make it.
    pub tablets: Option<String>,
}

impl ScheduleItem {
    /// A dose as given (to 6 significant digits).
    pub fn new(t_min: f64, dose_mg: f64) -> Self {
        Self::with_dose(t_min, round_sig(dose_mg, 6))
    }

    /// A planned dose as `display` shows it (to the dose step's precision).
    pub fn shown(t_min: f64, dose_mg: f64, display: DoseDisplay) -> Self {
        Self::with_dose(t_min, display.value(dose_mg))
    }

    fn with_dose(t_min: f64, dose_mg: f64) -> Self {
        ScheduleItem {
            day: (t_min / DAY_MIN).floor() as u32 + 1,
            clock: hpa_core::dosing::format_clock(t_min),
            t_min,
            dose_mg,
            tablets: super::tablets::format_tablets(dose_mg),
        }
    }
}
