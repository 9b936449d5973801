//! The seed's experiments, computed (no I/O): the circadian drive, the standard schedules, the
//! open-loop comparisons for secondary and primary AI, and the closed loops of the MPC.

use anyhow::{Context, Result};
use hpa_core::control::reference::Reference;
use hpa_core::design::equilibrium::equilibrium;
use hpa_core::dosing::{DoseModel, Regimen};
use hpa_core::model::circadian::DAY_MIN;
use hpa_core::patient::{Patient, Preset};
use hpa_core::plant::simulate::{Plant, PlantState, Trajectory, simulate};

use crate::app::patient::PatientSpec;
use crate::io::params::parse_params_toml;
use crate::io::trace::ParamsFile;
use crate::plot::style::Case;

/// Length of every experiment by default [days] (the seed's six days, sections 3 and 4.2).
pub const DAYS: u32 = 6;

/// What the experiments run with: the paper's defaults (6 days, `bolus` doses, the presets'
/// parameters) unless `hpa reproduce --days`, `--dose-model` or `--params` changed them.
#[derive(Debug, Clone)]
pub struct Setup {
    pub days: u32,
    pub dose_model: DoseModel,
    /// The parameter file (its trace and its TOML text), applied to both AI patients; the normal
    /// individual, a different model, keeps its own parameters.
    pub params: Option<(ParamsFile, String)>,
}

impl Setup {
    /// The AI patient of `preset` with the parameter file applied.
    pub fn patient(&self, preset: Preset) -> Result<Patient> {
        let mut spec = PatientSpec::new(preset);
        if let Some((file, text)) = &self.params {
            spec.overrides = parse_params_toml(text, &file.path)?;
        }
        spec.build().with_context(|| match &self.params {
            Some((file, _)) => file.path.clone(),
            None => format!("the {} preset", preset.name()),
        })
    }

    /// What differs from the paper's defaults, in words (empty: nothing).
    pub fn changes(&self) -> Vec<String> {
        let mut v = Vec::new();
        if self.days != DAYS {
            v.push(format!(
                "`--days {}`: every experiment runs {} days instead of the paper's {DAYS}",
                self.days, self.days
            ));
        }
        if self.dose_model != DoseModel::Bolus {
            v.push(format!(
                "`--dose-model {}`: doses act through the `{}` dose model instead of hpa's \
                 default `bolus`",
                self.dose_model.name(),
                self.dose_model.name()
            ));
        }
        if let Some((file, text)) = &self.params {
            let keys: Vec<String> = text
                .parse::<toml::Table>()
                .map(|t| t.iter().map(|(k, v)| format!("{k} = {v}")).collect())
                .unwrap_or_default();
            v.push(format!(
                "`--params {}` (SHA-256 `{}`) on both AI patients: {}",
                file.path,
                file.sha256,
                keys.join(", ")
            ));
        }
        v
    }
}
/// Sampling of every trajectory [min].
pub const SAMPLE_MIN: f64 = 1.0;

/// The references of the seed's MPC experiments.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RefCase {
    /// Constant 10 µg/dL.
    C10,
    /// Constant 15 µg/dL.
    C15,
    /// 10 + 5·cos(2π(t − 840)/1440) µg/dL.
    Sin,
}

impl RefCase {
    pub const ALL: [RefCase; 3] = [RefCase::C10, RefCase::C15, RefCase::Sin];

    /// As on the command line (`--reference`).
    pub fn spec(self) -> &'static str {
        match self {
            RefCase::C10 => "10",
            RefCase::C15 => "15",
            RefCase::Sin => "sin",
        }
    }

    /// For tables and figures.
    pub fn describe(self) -> &'static str {
        match self {
            RefCase::C10 => "10 µg/dL",
            RefCase::C15 => "15 µg/dL",
            RefCase::Sin => "sinusoid",
        }
    }

    /// The reference of hpa-core.
    pub fn reference(self) -> Reference {
        match self {
            RefCase::C10 => Reference::Constant(10.0),
            RefCase::C15 => Reference::Constant(15.0),
            RefCase::Sin => Reference::Sin,
        }
    }

    /// Reference cortisol at `t_min` [µg/dL].
    pub fn value(self, t_min: f64) -> f64 {
        self.reference().value(t_min)
    }

    /// The reference at every sample of `tr`.
    pub fn series(self, tr: &Trajectory) -> Vec<f64> {
        tr.sample(|t| self.value(t))
    }
}

pub use hpa_core::metrics::{METRICS_FROM_MIN, Metrics, metrics};

/// Mean daily total of the doses given on days 2..=days [mg/day].
pub fn mean_daily_dose_mg(doses: &[(f64, f64)], days: u32) -> f64 {
    if days < 2 {
        return doses.iter().map(|d| d.1).sum();
    }
    let total: f64 = doses
        .iter()
        .filter(|d| d.0 >= METRICS_FROM_MIN)
        .map(|d| d.1)
        .sum();
    // `+ 0.0` turns the -0.0 of an empty sum into 0.
    total / f64::from(days - 1) + 0.0
}

/// One simulated run of a figure.
#[derive(Debug, Clone)]
pub struct Run {
    pub case: Case,
    pub trajectory: Trajectory,
    /// Dosing opportunities `(t_min, dose_mg)`.
    pub doses: Vec<(f64, f64)>,
}

/// The open-loop comparison of one AI type (seed figs. 5 and 6).
#[derive(Debug, Clone)]
pub struct OpenLoop {
    pub preset: Preset,
    pub patient: Patient,
    /// Untreated equilibrium the AI runs start from.
    pub x0_ai: [f64; 3],
    /// Equilibrium the normal individual starts from.
    pub x0_normal: [f64; 3],
    /// Normal individual, untreated AI, HC 20 mg/day, HC 25 mg/day.
    pub runs: Vec<Run>,
}

fn run_regimen(
    patient: &Patient,
    x0: [f64; 3],
    regimen: &Regimen,
    case: Case,
    setup: &Setup,
) -> Result<Run> {
    let plant = Plant::new(patient, setup.dose_model);
    let events = regimen.events(setup.days);
    let tr = simulate(
        &plant,
        PlantState::new(x0),
        &events,
        f64::from(setup.days) * DAY_MIN,
        SAMPLE_MIN,
    )
    .with_context(|| format!("simulating {} ({})", patient.preset.name(), case.label()))?;
    Ok(Run {
        case,
        trajectory: tr,
        doses: events.iter().map(|e| (e.t_min, e.dose_mg)).collect(),
    })
}

/// Normal individual, untreated AI and the two standard therapies over the setup's days, every
/// run from its untreated equilibrium.
pub fn open_loop(preset: Preset, setup: &Setup) -> Result<OpenLoop> {
    let patient = setup.patient(preset)?;
    let normal = Patient::preset(Preset::Normal);
    let x0_ai = equilibrium(&patient)
        .with_context(|| format!("equilibrium of {}", preset.name()))?
        .state;
    let x0_normal = equilibrium(&normal)
        .context("equilibrium of the normal individual")?
        .state;
    let none = Regimen { items: vec![] };
    let runs = vec![
        run_regimen(&normal, x0_normal, &none, Case::Normal, setup)?,
        run_regimen(&patient, x0_ai, &none, Case::Untreated, setup)?,
        run_regimen(&patient, x0_ai, &Regimen::hc20(), Case::Hc20, setup)?,
        run_regimen(&patient, x0_ai, &Regimen::hc25(), Case::Hc25, setup)?,
    ];
    Ok(OpenLoop {
        preset,
        patient,
        x0_ai,
        x0_normal,
        runs,
    })
}

/// The name of an AI type in prose.
pub fn ai_name(p: Preset) -> &'static str {
    match p {
        Preset::Primary => "primary AI",
        Preset::Secondary => "secondary AI",
        Preset::Normal => "normal individual",
        Preset::PrimaryHc => "primary AI (hydrocortisone kinetics)",
        Preset::SecondaryHc => "secondary AI (hydrocortisone kinetics)",
    }
}
