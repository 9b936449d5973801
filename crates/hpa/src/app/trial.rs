//! The trial workflow (`hpa trial`, `hpa.trial`): a virtual cohort drawn from a population,
//! every patient run under every policy. The request is checked here; the runner, its files,
//! summary and report are [`crate::trial`]'s.

use std::path::Path;

use hpa_core::control::clinical::risk::allowed_low_draws;
use hpa_core::control::clinical::stops::HardStop;
use hpa_core::control::{ControllerPreset, ControllerSettings};
use hpa_core::day_curve::{DEFAULT_ASSAY_CV, DEFAULT_LOQ_NMOL_L, DayCurvePlan};
use hpa_core::dosing::{DoseModel, Regimen, format_clock};
use hpa_core::fit::prior::default_free_for;
use hpa_core::formulation::{Formulation, PumpBlock, PumpProgram};
use hpa_core::formulation_trial::{Delivery, LoopProgram};
use hpa_core::kinetics::NMOL_L_PER_UG_DL;
use hpa_core::population::Population;
use hpa_core::trial::{Limits, Policy, SteppedPolicy, TrialMeasure};
use serde_json::Value;

use super::error::{Error, Field, Result, core_detail};
use super::parse;
use super::patient::{KineticsKind, default_dose_model};
use super::plan::PLANNING_DRAWS;
use super::reference::ReferenceSpec;
use crate::trial::aggregate::{Aggregate, BIN_UG_DL, profile_clocks};
use crate::trial::files::PatientResult;
use crate::trial::manifest::Manifest;
use crate::trial::{Information, NamedPolicy, PosteriorRisk, Shard, TrialSpec, report, runner};

/// Longest run per patient [days].
pub const MAX_DAYS: u32 = hpa_core::closed_loop::MAX_DAYS;
/// Days per patient when a request names none.
pub const DEFAULT_DAYS: u32 = super::simulate::DEFAULT_DAYS;
/// Most patients of one trial.
pub const MAX_PATIENTS: u64 = crate::trial::MAX_PATIENTS;

/// The population a cohort is drawn from.
#[derive(Debug, Clone)]
pub enum PopulationInput {
    /// `primary`, `secondary`, `primary-hc` or `secondary-hc` (its variability depends on the
    /// dose model: ka and F vary under the oral model).
    Builtin(String),
    /// A population read from a file (its name the file's), with the SHA-256 of its bytes.
    Given {
        population: Box<Population>,
        sha256: Option<String>,
    },
}

/// A trial.
#[derive(Debug, Clone)]
pub struct TrialRequest {
    pub population: PopulationInput,
    pub patients: u64,
    /// Patient i is drawn from (seed, i) alone.
    pub seed: u64,
    /// `hc20`, `hc25`, `regimen:HH:MM=mg,…`, `clinical`, `paper`, `recommended`,
    /// `plenadren:SPEC`, `efmody:SPEC`, `pump:FILE`, `pump:standard`, `clinical:FORMULATION` or
    /// the name of one of `stepped`, in output order.
    pub policies: Vec<String>,
    /// Policies stepped from outside (a Python callable), by the name `policies` gives them.
    pub stepped: Vec<(String, SteppedPolicy)>,
    /// The policy every other one is compared with, patient by patient; `None`: the first.
    pub baseline: Option<String>,
    /// The command line (or call) recorded in the outputs; empty: none recorded.
    pub command_line: Vec<String>,
    pub days: u32,
    pub reference: ReferenceSpec,
    /// `None`: the population's base preset's ([`default_dose_model`]).
    pub dose_model: Option<DoseModel>,
    /// The kinetics of a built-in population's patients; `None`: its base preset's (binding for
    /// the `-hc` populations). A population file says its own (`kinetics = "linear"`).
    pub kinetics: Option<KineticsKind>,
    /// Limits of the MPC policies, checked for every policy [mg]; `None`: the presets'.
    pub max_dose_mg: Option<f64>,
    pub daily_max_mg: Option<f64>,
    pub dose_step_mg: Option<f64>,
    /// Dosing opportunities of the MPC policies [min after midnight].
    pub dose_times_min: Option<Vec<f64>>,
    /// Clock times at which cortisol is sampled every day [min after midnight].
    pub sample_clock_min: Option<Vec<f64>>,
    /// What the controller policies know of each patient.
    pub information: InformationKind,
    /// What they measure during the run; `None`: hourly under `oracle`, nothing otherwise.
    pub measure: Option<TrialMeasure>,
    /// The regimen of the week before the day curve (`fitted`): hc20, hc25 or regimen:HH:MM=mg,…
    pub start_regimen: String,
    /// The day curve's sample times (`fitted`) [min after midnight]; `None`: the clinic's
    /// 7-point curve.
    pub day_curve_min: Option<Vec<f64>>,
    /// Proportional error of the day curve's assay (0.10 = 10 %).
    pub assay_cv: f64,
    /// The assay's lower limit of quantification [nmol/L]; values below it are censored.
    pub assay_loq_nmol_l: f64,
    /// The `clinical` policy keeps this risk limit over [`PLANNING_DRAWS`] draws of each
    /// patient's fit (`fitted` only): the largest share of draws with waking cortisol below
    /// 3 µg/dL. `None`: designed on the fit alone.
    pub max_low_risk: Option<f64>,
    pub shard: Shard,
    /// Worker threads; `None`: the machine's cores.
    pub threads: Option<usize>,
}

impl TrialRequest {
    /// The defaults: 6 days, goal 10 µg/dL, the presets' limits, the whole cohort.
    pub fn new(
        population: PopulationInput,
        patients: u64,
        seed: u64,
        policies: Vec<String>,
    ) -> Self {
        TrialRequest {
            population,
            patients,
            seed,
            policies,
            stepped: Vec::new(),
            baseline: None,
            command_line: Vec::new(),
            days: DEFAULT_DAYS,
            reference: ReferenceSpec::default(),
            dose_model: None,
            kinetics: None,
            max_dose_mg: None,
            daily_max_mg: None,
            dose_step_mg: None,
            dose_times_min: None,
            sample_clock_min: None,
            information: InformationKind::Fitted,
            measure: None,
            start_regimen: DEFAULT_START_REGIMEN.to_string(),
            day_curve_min: None,
            assay_cv: DEFAULT_ASSAY_CV,
            assay_loq_nmol_l: DEFAULT_LOQ_NMOL_L,
            max_low_risk: None,
            shard: Shard { index: 1, count: 1 },
            threads: None,
        }
    }
}

/// The regimen of the week before the day curve when a request names none.
pub const DEFAULT_START_REGIMEN: &str = "hc20";

/// Most worker threads a trial starts: far above any machine's cores, far below the count at
/// which starting them exhausts the memory (a million took minutes and never ran).
pub const MAX_THREADS: usize = 1024;

/// What the controller policies of a trial know of each patient.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InformationKind {
    /// The patient's true parameters, and (by default) noise-free hourly cortisol.
    Oracle,
    /// The population's typical patient.
    Population,
    /// The patient fitted to a day curve after a week on the start regimen.
    Fitted,
}

/// `oracle`, `population` or `fitted`.
pub fn parse_information(text: &str) -> Result<InformationKind> {
    match text.trim() {
        "oracle" => Ok(InformationKind::Oracle),
        "population" => Ok(InformationKind::Population),
        "fitted" => Ok(InformationKind::Fitted),
        _ => Err(Error::setting(
            Field::Information,
            format!("`{text}`: expected oracle, population or fitted"),
        )),
    }
}

/// `none`, `hourly` or `day-curve-every N` (N whole days ≥ 1; checked against the trial's days
/// by [`spec`]).
pub fn parse_measure(text: &str) -> Result<TrialMeasure> {
    let words: Vec<&str> = text.split_whitespace().collect();
    match words.as_slice() {
        ["none"] => Ok(TrialMeasure::None),
        ["hourly"] => Ok(TrialMeasure::Hourly),
        ["day-curve-every", n] => match n.parse::<u32>() {
            Ok(days) if days >= 1 => Ok(TrialMeasure::DayCurveEvery { days }),
            _ => Err(Error::setting(
                Field::Measure,
                format!("`{text}`: expected day-curve-every N with N a whole number of days >= 1"),
            )),
        },
        ["day-curve-every"] => Err(Error::setting(
            Field::Measure,
            format!("`{text}`: expected day-curve-every N, N the days between day curves"),
        )),
        _ => Err(Error::setting(
            Field::Measure,
            format!("`{text}`: expected none, hourly or day-curve-every N"),
        )),
    }
}

/// The information of `req`, its day curve checked (`fitted`, `free` parameters to fit), and
/// what the controllers measure (day curves during the run: every 1 to `days` days, and only
/// with the day curve of `fitted`).
fn information(req: &TrialRequest, free: usize) -> Result<(Information, TrialMeasure)> {
    let measure = req.measure.unwrap_or(match req.information {
        InformationKind::Oracle => TrialMeasure::Hourly,
        _ => TrialMeasure::None,
    });
    if let TrialMeasure::DayCurveEvery { days } = measure {
        if days == 0 || days > req.days {
            return Err(Error::setting(
                Field::Measure,
                format!(
                    "day-curve-every {days}: expected 1 to the trial's {} days",
                    req.days
                ),
            ));
        }
        if req.information != InformationKind::Fitted {
            return Err(Error::setting(
                Field::Measure,
                format!(
                    "day-curve-every {days} reads the clinic's day curve (--day-curve, --assay-cv, \
                     --assay-loq-nmol-l) during the run; it needs --information fitted"
                ),
            ));
        }
    }
    if req.information != InformationKind::Fitted {
        day_curve_unused(req)?;
    }
    let info = match req.information {
        InformationKind::Oracle => Information::Oracle,
        InformationKind::Population => Information::Population,
        InformationKind::Fitted => Information::Fitted {
            plan: day_curve_plan(req, free)?,
            start_regimen: req.start_regimen.trim().to_string(),
            posterior_risk: req.max_low_risk.map(|r| PosteriorRisk {
                draws: PLANNING_DRAWS,
                max_low_risk: r,
            }),
        },
    };
    Ok((info, measure))
}

/// Refuse a setting of the clinic's day curve when no arm fits one: silently ignored, it would
/// read as though the controllers had learned the patient from it.
fn day_curve_unused(req: &TrialRequest) -> Result<()> {
    let set = [
        (
            Field::StartRegimen,
            (req.start_regimen.trim() != DEFAULT_START_REGIMEN)
                .then(|| format!("`{}`", req.start_regimen.trim())),
        ),
        (
            Field::DayCurve,
            req.day_curve_min.as_ref().map(|c| {
                c.iter()
                    .map(|&t| format_clock(t))
                    .collect::<Vec<_>>()
                    .join(",")
            }),
        ),
        (
            Field::AssayCv,
            (req.assay_cv != DEFAULT_ASSAY_CV).then(|| hpa_core::num(req.assay_cv)),
        ),
        (
            Field::AssayLoqNmolL,
            (req.assay_loq_nmol_l != DEFAULT_LOQ_NMOL_L)
                .then(|| hpa_core::num(req.assay_loq_nmol_l)),
        ),
    ];
    match set
        .into_iter()
        .find_map(|(field, value)| value.map(|v| (field, v)))
    {
        Some((field, value)) => Err(Error::setting(
            field,
            format!(
                "{value}: the clinic's day curve is drawn and fitted only when the information \
                 is `fitted`; under `{}` no arm reads it — leave it out, or choose fitted",
                match req.information {
                    InformationKind::Oracle => "oracle",
                    InformationKind::Population => "population",
                    InformationKind::Fitted => "fitted",
                }
            ),
        )),
        None => Ok(()),
    }
}

/// A risk limit over each fit's posterior needs the fit (`fitted`) and the policy that keeps it
/// (`clinical`); its value is checked with the policy's settings.
fn posterior_risk(req: &TrialRequest) -> Result<()> {
    let Some(r) = req.max_low_risk else {
        return Ok(());
    };
    if req.information != InformationKind::Fitted {
        return Err(Error::setting(
            Field::MaxLowRisk,
            format!("{r}: a limit on draws of each patient's fit; it needs --information fitted"),
        ));
    }
    if allowed_low_draws(PLANNING_DRAWS, r).is_none() {
        return Err(Error::setting(
            Field::MaxLowRisk,
            format!(
                "{r}: no plan can meet it on {PLANNING_DRAWS} draws (even with none of them low, \
                 the one-sided 95 % bound on the share is above it); expected at least {}",
                smallest_reachable_risk()
            ),
        ));
    }
    if !req.policies.iter().any(|p| p.trim() == "clinical") {
        return Err(Error::setting(
            Field::MaxLowRisk,
            format!(
                "{r}: the `clinical` policy keeps it, and the trial has none; add --policy \
                 clinical or leave it out"
            ),
        ));
    }
    Ok(())
}

/// The smallest limit a plan can meet on [`PLANNING_DRAWS`] draws, rounded up to 0.1 %.
fn smallest_reachable_risk() -> f64 {
    (1..=1000)
        .map(|k| f64::from(k) / 1000.0)
        .find(|r| allowed_low_draws(PLANNING_DRAWS, *r).is_some())
        .unwrap_or(1.0)
}

/// The clinic's day curve of a `fitted` trial, with at least `free` + 1 samples.
fn day_curve_plan(req: &TrialRequest, free: usize) -> Result<DayCurvePlan> {
    let regimen = match req.start_regimen.trim() {
        "hc20" => Regimen::hc20(),
        "hc25" => Regimen::hc25(),
        t => match t.strip_prefix("regimen:") {
            Some(r) if !r.trim().is_empty() => Regimen::parse(r).map_err(|e| {
                Error::setting(Field::StartRegimen, format!("`{t}`: {}", core_detail(e)))
            })?,
            _ => {
                return Err(Error::setting(
                    Field::StartRegimen,
                    format!("`{t}`: expected hc20, hc25 or regimen:HH:MM=mg,…"),
                ));
            }
        },
    };
    hpa_core::fit::check_assay_cv(req.assay_cv).map_err(|e| Error::at(Field::AssayCv, e))?;
    let loq = req.assay_loq_nmol_l;
    if !(loq.is_finite() && loq >= 0.0) {
        return Err(Error::setting(
            Field::AssayLoqNmolL,
            format!("{loq}: expected a limit in nmol/L >= 0"),
        ));
    }
    let defaults = DayCurvePlan::clinic_default();
    let plan = DayCurvePlan {
        regimen,
        clock_min: req.day_curve_min.clone().unwrap_or(defaults.clock_min),
        assay_cv: req.assay_cv,
        loq_ug_dl: loq / NMOL_L_PER_UG_DL,
        days: defaults.days,
    };
    if plan.clock_min.len() < free + 1 {
        return Err(Error::setting(
            Field::DayCurve,
            format!(
                "{} sample times for {free} fitted parameters; at least {} are needed",
                plan.clock_min.len(),
                free + 1
            ),
        ));
    }
    plan.validate().map_err(|e| Error::at(Field::DayCurve, e))?;
    Ok(plan)
}

/// Shard `index` of `count` (1 ≤ index ≤ count).
pub fn shard(index: u64, count: u64) -> Result<Shard> {
    if index == 0 || count == 0 || index > count {
        return Err(Error::setting(
            Field::Shard,
            format!("{index}/{count}: expected K/N with whole numbers 1 ≤ K ≤ N"),
        ));
    }
    Ok(Shard { index, count })
}

/// `K/N` as a shard.
pub fn parse_shard(text: &str) -> Result<Shard> {
    let bad = || {
        Error::setting(
            Field::Shard,
            format!("`{text}`: expected K/N with whole numbers 1 ≤ K ≤ N"),
        )
    };
    let (k, n) = text.split_once('/').ok_or_else(bad)?;
    let k: u64 = k.trim().parse().map_err(|_| bad())?;
    let n: u64 = n.trim().parse().map_err(|_| bad())?;
    shard(k, n).map_err(|_| bad())
}

/// The trial `req` checked and resolved; nothing run yet.
pub fn spec(req: &TrialRequest) -> Result<TrialSpec> {
    if req.patients == 0 {
        return Err(Error::setting(
            Field::Patients,
            "0: expected at least 1 patient",
        ));
    }
    if req.patients > MAX_PATIENTS {
        return Err(Error::setting(
            Field::Patients,
            format!(
                "{}: at most {MAX_PATIENTS} patients in one trial (the summary keeps every \
                 patient's metrics, 64 bytes per patient and policy); run a larger study as \
                 several trials of other seeds",
                req.patients
            ),
        ));
    }
    parse::days(req.days, MAX_DAYS)?;
    let (population, population_sha256, dose_model) = population(req)?;
    let (reference, _) = req.reference.build()?;
    let limits = limits(req)?;
    let policies = policies(req, &limits, dose_model)?;
    if req.shard.count > req.patients {
        return Err(Error::setting(
            Field::Shard,
            format!(
                "{}/{}: more shards than the {} patients",
                req.shard.index, req.shard.count, req.patients
            ),
        ));
    }
    if let Some(t) = req.threads.filter(|t| !(1..=MAX_THREADS).contains(t)) {
        return Err(Error::setting(
            Field::Threads,
            format!("{t}: expected 1 to {MAX_THREADS} worker threads"),
        ));
    }
    let free = default_free_for(&population.kinetics, dose_model).len();
    posterior_risk(req)?;
    let (information, measure) = information(req, free)?;
    let baseline = baseline(req, &policies)?;
    let reference_sha256 = match &req.reference {
        ReferenceSpec::Table { sha256, .. } => sha256.clone(),
        _ => None,
    };
    Ok(TrialSpec {
        population,
        population_sha256,
        patients: req.patients,
        seed: req.seed,
        policies,
        baseline,
        days: req.days,
        reference,
        reference_label: req.reference.label(),
        reference_sha256,
        command_line: req.command_line.clone(),
        dose_model,
        limits,
        dose_times: req.dose_times_min.as_ref().map(|t| clock_text(t)),
        sample_clock_min: req.sample_clock_min.clone(),
        information,
        measure,
        shard: req.shard,
    })
}

/// The index of the request's baseline among `policies` (default: the first).
fn baseline(req: &TrialRequest, policies: &[NamedPolicy]) -> Result<usize> {
    let index = match &req.baseline {
        None => 0,
        Some(b) => policies.iter().position(|p| p.name == *b).ok_or_else(|| {
            Error::setting(
                Field::Baseline,
                format!(
                    "`{b}` is not one of the policies ({})",
                    policies
                        .iter()
                        .map(|p| p.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            )
        })?,
    };
    Ok(index)
}

fn clock_text(times: &[f64]) -> String {
    times
        .iter()
        .map(|t| format_clock(*t))
        .collect::<Vec<_>>()
        .join(",")
}

/// The population, its file's SHA-256 and the dose model (the request's, or its base preset's).
fn population(req: &TrialRequest) -> Result<(Population, Option<String>, DoseModel)> {
    match &req.population {
        PopulationInput::Builtin(name) => {
            let base = builtin_base(name)?;
            let dm = req.dose_model.unwrap_or(default_dose_model(base));
            let kinetics = req
                .kinetics
                .map_or_else(|| base.default_kinetics(), KineticsKind::kinetics);
            let p = Population::builtin_with(name, dm, kinetics)
                .map_err(|e| Error::at(Field::Population, e))?;
            Ok((p, None, dm))
        }
        PopulationInput::Given { .. } if req.kinetics.is_some() => Err(Error::setting(
            Field::Kinetics,
            "a population file says its own kinetics (its `kinetics` key, default its base \
             preset's); give the kinetics only with a built-in population",
        )),
        PopulationInput::Given { population, sha256 } => {
            let dm = req
                .dose_model
                .unwrap_or(default_dose_model(population.base));
            Ok(((**population).clone(), sha256.clone(), dm))
        }
    }
}

/// The base preset of a built-in population.
fn builtin_base(name: &str) -> Result<hpa_core::patient::Preset> {
    if !Population::BUILTIN.contains(&name) {
        return Err(Error::setting(
            Field::Population,
            format!(
                "`{name}`: expected one of {} or a FILE.toml",
                Population::BUILTIN.join(", ")
            ),
        ));
    }
    name.parse().map_err(|e| Error::at(Field::Population, e))
}

fn limits(req: &TrialRequest) -> Result<Limits> {
    let defaults = ControllerSettings::recommended();
    let limits = Limits {
        max_dose_mg: req.max_dose_mg.unwrap_or(defaults.max_dose_mg),
        daily_max_mg: req.daily_max_mg.unwrap_or(defaults.daily_max_mg),
        dose_step_mg: req.dose_step_mg.unwrap_or(defaults.dose_step_mg),
    };
    for (field, v) in [
        (Field::MaxDoseMg, limits.max_dose_mg),
        (Field::DailyMaxMg, limits.daily_max_mg),
        (Field::DoseStepMg, limits.dose_step_mg),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::setting(
                field,
                format!("{v}: expected a number of mg > 0"),
            ));
        }
    }
    Ok(limits)
}

fn policies(req: &TrialRequest, limits: &Limits, dm: DoseModel) -> Result<Vec<NamedPolicy>> {
    let mut out: Vec<NamedPolicy> = Vec::new();
    for (i, p) in req.policies.iter().enumerate() {
        if out.iter().any(|q| q.name == *p) {
            return Err(Error::entry(
                Field::Policies,
                i,
                None,
                format!("`{p}` is given twice"),
            ));
        }
        let (policy, file_sha256) = match formulation_policy(p, dm) {
            Some(f) => f.map_err(|detail| Error::entry(Field::Policies, i, None, detail))?,
            None => (policy(req, i, p, limits, dm)?, None),
        };
        out.push(NamedPolicy {
            name: p.clone(),
            policy,
            file_sha256,
        });
    }
    if out.is_empty() {
        return Err(Error::setting(
            Field::Policies,
            "none given: expected at least one policy",
        ));
    }
    Ok(out)
}

/// The regimen every trial patient is on before day 1 (the clinical policy's taper start and
/// fallback, and the day before day 1 of the hard-stop count): the standard 20 mg/day.
fn current_regimen() -> Regimen {
    Regimen::hc20()
}

/// A controller policy on the trial's dose model and dosing times, checked.
fn mpc_policy(req: &TrialRequest, mut c: ControllerSettings, dm: DoseModel) -> Result<Policy> {
    c.dose_model = dm;
    if let Some(t) = &req.dose_times_min {
        c.dose_times_min = t.clone();
    }
    c.validate()?;
    Ok(Policy::Mpc(Box::new(c)))
}

/// Policy `spec` (entry `i`), the limits applied to the MPC presets.
fn policy(
    req: &TrialRequest,
    i: usize,
    spec: &str,
    limits: &Limits,
    dm: DoseModel,
) -> Result<Policy> {
    let entry = |detail: String| Error::entry(Field::Policies, i, None, detail);
    if let Some((_, stepped)) = req.stepped.iter().find(|(name, _)| name == spec) {
        return Ok(Policy::Stepped(stepped.clone()));
    }
    match spec {
        "hc20" => Ok(Policy::Regimen(Regimen::hc20())),
        "hc25" => Ok(Policy::Regimen(Regimen::hc25())),
        "paper" | "recommended" => {
            let preset: ControllerPreset = spec.parse().map_err(|e| entry(core_detail(e)))?;
            let mut c = preset.settings();
            c.max_dose_mg = limits.max_dose_mg;
            c.daily_max_mg = limits.daily_max_mg;
            c.dose_step_mg = limits.dose_step_mg;
            mpc_policy(req, c, dm)
        }
        "clinical" => {
            let Policy::Mpc(mut c) = Policy::clinical(dm, current_regimen()) else {
                unreachable!("the clinical policy is a controller")
            };
            if let (Some(cs), Some(r)) = (c.clinical.as_mut(), req.max_low_risk) {
                cs.max_low_risk = r;
            }
            // The clinical design keeps its guideline limits unless the trial sets its own.
            c.max_dose_mg = req.max_dose_mg.unwrap_or(c.max_dose_mg);
            c.daily_max_mg = req.daily_max_mg.unwrap_or(c.daily_max_mg);
            // A trial's daily maximum above the guideline is the researcher's explicit override.
            if let Some(cs) = c.clinical.as_mut()
                && c.daily_max_mg > hpa_core::dosing::GUIDELINE_DAILY_MG[1]
            {
                cs.overrides.push(HardStop::DailyMax);
            }
            c.dose_step_mg = req.dose_step_mg.unwrap_or(c.dose_step_mg);
            mpc_policy(req, *c, dm)
        }
        _ => match spec.strip_prefix("regimen:") {
            Some(r) if !r.trim().is_empty() => Regimen::parse(r)
                .map(Policy::Regimen)
                .map_err(|e| entry(format!("`{spec}`: {}", core_detail(e)))),
            _ => Err(entry(format!(
                "`{spec}`: expected hc20, hc25, regimen:HH:MM=mg,…, clinical, recommended, paper, \
                 plenadren:HH:MM=mg,…, efmody:HH:MM=mg,…, pump:FILE.csv, pump:standard, \
                 clinical:ir|plenadren|efmody|pump or pump-loop:standard|clinical|FILE.csv"
            ))),
        },
    }
}

/// A formulation policy (`plenadren:SPEC`, `efmody:SPEC`, `pump:FILE`, `pump:standard`,
/// `clinical:FORMULATION`, `pump-loop:standard|clinical|FILE`) with the SHA-256 of its program file; `None` if `spec` is none, an
/// error naming the policy if it is one that is wrong (every formulation runs on the oral dose
/// model's depot, so the bolus dose model is refused).
fn formulation_policy(
    spec: &str,
    dm: DoseModel,
) -> Option<std::result::Result<(Policy, Option<String>), String>> {
    let (kind, rest) = spec.split_once(':')?;
    if !["plenadren", "efmody", "pump", "clinical", "pump-loop"].contains(&kind) {
        return None;
    }
    let named = |e: String| format!("`{spec}`: {e}");
    Some(delivery(kind, rest.trim()).map_err(named).and_then(|(d, sha)| match dm {
        DoseModel::Bolus => Err(named(format!(
            "the {} formulation releases into the depot of the oral dose model (ir is the oral \
             dose model), not the bolus model's instant rise; leave --dose-model out or set it \
             to oral",
            d.formulation().name()
        ))),
        DoseModel::Oral => Ok((Policy::Formulation(d), sha)),
    }))
}

/// The delivery of a formulation policy `kind:rest`, and its program file's SHA-256.
fn delivery(kind: &str, rest: &str) -> std::result::Result<(Delivery, Option<String>), String> {
    match kind {
        "clinical" => {
            let f: Formulation = rest.parse().map_err(core_detail)?;
            Ok((Delivery::Clinical(f), None))
        }
        "pump" if rest == "standard" => Ok((Delivery::Pump(PumpProgram::standard()), None)),
        "pump" => {
            let (program, sha) = pump_file(rest)?;
            Ok((Delivery::Pump(program), Some(sha)))
        }
        "pump-loop" => match rest {
            "standard" => Ok((
                Delivery::PumpLoop(LoopProgram::Program(PumpProgram::standard())),
                None,
            )),
            "clinical" => Ok((Delivery::PumpLoop(LoopProgram::Clinical), None)),
            "" => Err(
                "expected pump-loop:standard, pump-loop:clinical or pump-loop:FILE.csv \
                       (start,end,mg_per_h)"
                    .into(),
            ),
            file => {
                let (program, sha) = pump_file(file)?;
                Ok((Delivery::PumpLoop(LoopProgram::Program(program)), Some(sha)))
            }
        },
        _ => {
            let f: Formulation = kind.parse().map_err(core_detail)?;
            let regimen = Regimen::parse(rest).map_err(core_detail)?;
            Ok((Delivery::intakes(f, regimen).map_err(core_detail)?, None))
        }
    }
}

/// The pump program of file `path` and the SHA-256 of its bytes.
fn pump_file(path: &str) -> std::result::Result<(PumpProgram, String), String> {
    let (blocks, sha) = read_pump_file(path)?;
    let program = PumpProgram::new(blocks, vec![]).map_err(core_detail)?;
    Ok((program, sha))
}

/// The blocks of the pump program file `path` and the SHA-256 of its bytes.
fn read_pump_file(path: &str) -> std::result::Result<(Vec<PumpBlock>, String), String> {
    if path.is_empty() {
        return Err("expected pump:FILE.csv (start,end,mg_per_h) or pump:standard".into());
    }
    let bytes = crate::io::input::read_bytes(Path::new(path), "pump program")
        .map_err(|e| format!("{e:#}"))?;
    let text = std::str::from_utf8(&bytes)
        .map_err(|_| format!("pump program {path}: not a UTF-8 text file"))?;
    let blocks = crate::io::pump::parse_rates_csv(text, path).map_err(|e| format!("{e:#}"))?;
    Ok((blocks, crate::io::trace::sha256_hex(&bytes)))
}

/// Run the trial `req` into the folder `out` (patients.csv, doses.csv, samples.csv,
/// profile_counts.csv, trial.json, summary.json, report.md and figures).
pub fn run(req: &TrialRequest, out: &Path) -> anyhow::Result<()> {
    let spec = spec(req)?;
    crate::trial::run(&spec, out, req.threads)
}

/// One non-empty bin of the last-day histogram: patients of `policy` whose cortisol at
/// `clock_min` fell in [`bin_ug_dl`, `bin_ug_dl` + 0.1).
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileCount {
    pub policy: String,
    pub clock_min: f64,
    pub bin_ug_dl: f64,
    pub count: u64,
}

/// A trial's record without its files: the manifest, the summary (summary.json) and the
/// last-day histogram (profile_counts.csv).
#[derive(Debug, Clone)]
pub struct TrialRecord {
    pub manifest: Manifest,
    pub summary: Value,
    pub profile_counts: Vec<ProfileCount>,
}

/// Run the trial `req` in memory: each chunk of patients (in patient order) goes to `each`, the
/// record comes back.
pub fn run_in_memory(
    req: &TrialRequest,
    mut each: impl FnMut(&Manifest, &[PatientResult]) + Send,
) -> anyhow::Result<TrialRecord> {
    let spec = spec(req)?;
    let manifest = Manifest::of(&spec);
    let mut agg = Aggregate::new(&manifest);
    let range = (manifest.first_patient, manifest.end_patient);
    runner::for_each_chunk(&spec, range, req.threads, |chunk| {
        each(&manifest, chunk);
        for r in chunk {
            runner::aggregate(&mut agg, r);
        }
        Ok(())
    })?;
    let comparisons = runner::workers(req.threads)?
        .install(|| crate::trial::compare::comparisons(&manifest, &agg));
    Ok(TrialRecord {
        // No files were written: summary.json's `files` is empty.
        summary: report::summary(&manifest, &agg, &comparisons, &[]),
        profile_counts: profile_counts(&manifest, &agg),
        manifest,
    })
}

fn profile_counts(m: &Manifest, agg: &Aggregate) -> Vec<ProfileCount> {
    let clocks = profile_clocks();
    let mut out = Vec::new();
    for (name, a) in m.policies.iter().zip(&agg.policies) {
        for (clock, row) in clocks.iter().zip(&a.profile) {
            for (b, &count) in row.iter().enumerate().filter(|(_, c)| **c > 0) {
                out.push(ProfileCount {
                    policy: name.clone(),
                    clock_min: *clock,
                    bin_ug_dl: (b as f64 * BIN_UG_DL * 10.0).round() / 10.0,
                    count,
                });
            }
        }
    }
    out
}
