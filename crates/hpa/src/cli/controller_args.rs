//! The controller options shared by `hpa mpc` and `hpa next`: the reference, the preset and
//! every setting that overrides it, read into the application layer's [`ControllerInput`].

use std::path::Path;

use anyhow::{Context, Result};
use hpa_core::control::{ControllerPreset, Quantize};
use hpa_core::dosing::DoseModel;

use super::flags::{clap_parser, cli_error, whole};
use crate::app::Field;
use crate::app::clinical::ClinicalInput;
use crate::app::parse;
use crate::app::reference::ReferenceSpec;
use crate::app::settings::ControllerInput;
use crate::io::reference::read_reference_points;
use hpa_core::control::clinical::stops::HardStop;
use hpa_core::control::zone::ClockWindow;

/// The cortisol goal and the controller that follows it.
#[derive(clap::Args, Debug, Clone)]
pub struct ControllerArgs {
    /// Cortisol reference: a level in µg/dL (10), `sin` (10 + 5·cos(2π(t − 840)/1440), peak 15 at
    /// 14:00), `healthy` (the published healthy 24-h profile, Debono 2009: 15.5 µg/dL at 08:30,
    /// 1.8 at 00:20), or a CSV file `t_min,cortisol` (daily, interpolated linearly).
    #[arg(long, value_name = "R", allow_negative_numbers = true)]
    pub reference: String,
    /// Controller preset: `clinical` (default: a zone, hard stops, plans judged on the patient;
    /// docs/clinical.md), `recommended` or `paper` (the seed's MATLAB controller).
    #[arg(long, value_name = "clinical|recommended|paper", value_parser = clap_parser(parse::controller_preset))]
    pub preset: Option<ControllerPreset>,
    /// Sample time Ts [min] (whole minutes dividing 1440); preset: 60.
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub ts_min: Option<f64>,
    /// Prediction horizon Np [samples]; presets: paper 10, recommended 30.
    #[arg(long, value_name = "NP", value_parser = whole::<usize>, allow_negative_numbers = true)]
    pub horizon: Option<usize>,
    /// Control horizon Nc [free dosing opportunities]; presets: paper 4, recommended 6.
    #[arg(long, value_name = "NC", value_parser = whole::<usize>, allow_negative_numbers = true)]
    pub control_horizon: Option<usize>,
    /// Quantization: round (paper), exact (recommended, clinical) or none.
    #[arg(long, value_name = "round|exact|none", value_parser = clap_parser(parse::quantize))]
    pub quantize: Option<Quantize>,
    /// Dose step q [mg]; presets: clinical 2.5, paper and recommended 5.
    #[arg(long, value_name = "Q", allow_negative_numbers = true)]
    pub dose_step_mg: Option<f64>,
    /// Largest single dose [mg]; presets: clinical 20, paper and recommended 15.
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    pub max_dose_mg: Option<f64>,
    /// Largest total per calendar day [mg]; presets: clinical 25 (the guideline; more needs
    /// `--override daily-max`), paper and recommended 30.
    #[arg(long, value_name = "Y", allow_negative_numbers = true)]
    pub daily_max_mg: Option<f64>,
    /// Smallest total per calendar day [mg], kept like the maximum; presets: clinical 15 (the
    /// guideline; less needs `--override daily-min`), paper and recommended 0 (none).
    #[arg(long, value_name = "Z", allow_negative_numbers = true)]
    pub daily_min_mg: Option<f64>,
    /// Dosing clock times HH:MM,…: any minute for clinical (default 07:30,12:00,17:00), on the
    /// sample grid for paper and recommended (default 08:00,14:00,20:00).
    #[arg(long, value_name = "HH:MM,…")]
    pub dose_times: Option<String>,
    /// Dose model: oral for the -hc presets, bolus for the paper's (the preset's default), or
    /// either named.
    #[arg(long, value_name = "bolus|oral", value_parser = clap_parser(parse::dose_model))]
    pub dose_model: Option<DoseModel>,
    /// Weight on the squared output error [1/(µg/dL)²]; preset: 1.
    #[arg(long, value_name = "W", allow_negative_numbers = true)]
    pub w_y: Option<f64>,
    /// Weight on the squared dose [1/mg²]; preset: 0.
    #[arg(long, value_name = "W", allow_negative_numbers = true)]
    pub w_u: Option<f64>,
    #[command(flatten)]
    pub clinical: ClinicalArgs,
}

/// The clinical preset's hard stops and objective settings (docs/clinical.md).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ClinicalArgs {
    /// Clinical: waking hours HH:MM-HH:MM, where cortisol below 3 µg/dL costs most [default:
    /// 09:00-20:00].
    #[arg(long, value_name = "HH:MM-HH:MM", value_parser = clap_parser(parse::waking))]
    pub waking: Option<ClockWindow>,
    /// Clinical hard stop: fewest doses a day [default: 2; fewer needs `--override
    /// min-doses-per-day`].
    #[arg(long, value_name = "N", value_parser = whole::<usize>)]
    pub min_doses_per_day: Option<usize>,
    /// Clinical hard stop: the first dose of the day the largest [default: on; off needs
    /// `--override largest-first`].
    #[arg(long, value_name = "on|off", value_parser = clap_parser(parse::largest_first))]
    pub largest_first: Option<bool>,
    /// Clinical: bedtime HH:MM [default: 23:00].
    #[arg(long, value_name = "HH:MM", value_parser = clap_parser(parse::bedtime))]
    pub bedtime: Option<f64>,
    /// Clinical hard stop: no dose later than this many hours before bedtime [default: 4;
    /// less needs `--override last-dose-before-bed`].
    #[arg(long, value_name = "H", allow_negative_numbers = true)]
    pub last_dose_before_bed_h: Option<f64>,
    /// Clinical hard stop: largest change of the daily total from the day before, day 1 from
    /// the current regimen [mg] [default: 5; more needs `--override max-daily-change`].
    #[arg(long, value_name = "MG", allow_negative_numbers = true)]
    pub max_daily_change_mg: Option<f64>,
    /// Clinical: loosen these hard stops beyond the guideline, explicitly (recorded in the
    /// outputs): daily-min, daily-max, min-doses-per-day, largest-first, last-dose-before-bed,
    /// max-daily-change; comma-separated or repeated.
    #[arg(long = "override", value_name = "STOP,…", value_parser = clap_parser(parse::overrides))]
    pub overrides: Vec<Vec<HardStop>>,
}

impl ClinicalArgs {
    /// The clinical settings as the command line gave them.
    pub fn input(&self) -> ClinicalInput {
        ClinicalInput {
            waking: self.waking,
            min_doses_per_day: self.min_doses_per_day,
            largest_first: self.largest_first,
            bedtime_min: self.bedtime,
            last_dose_before_bed_h: self.last_dose_before_bed_h,
            max_daily_change_mg: self.max_daily_change_mg,
            overrides: self.overrides.concat(),
            max_low_risk: None,
            current_regimen: None,
        }
    }
}

/// Clock times `HH:MM,…` of `field` from a flag.
pub fn clocks(field: Field, text: &Option<String>) -> Result<Option<Vec<f64>>> {
    text.as_deref()
        .map(|t| parse::clock_list(field, &parse::comma_list(t)))
        .transpose()
        .map_err(cli_error)
}

impl ControllerArgs {
    /// The controller's settings as the command line gave them.
    pub fn input(&self) -> Result<ControllerInput> {
        Ok(ControllerInput {
            preset: self.preset,
            ts_min: self.ts_min,
            horizon: self.horizon,
            control_horizon: self.control_horizon,
            quantize: self.quantize,
            dose_step_mg: self.dose_step_mg,
            max_dose_mg: self.max_dose_mg,
            daily_max_mg: self.daily_max_mg,
            daily_min_mg: self.daily_min_mg,
            dose_times_min: clocks(Field::DoseTimes, &self.dose_times)?,
            dose_model: self.dose_model,
            w_y: self.w_y,
            w_u: self.w_u,
            clinical: self.clinical.input(),
        })
    }

    /// The goal: a level, `sin`, `healthy`, or the table of a CSV file.
    pub fn reference(&self) -> Result<ReferenceSpec> {
        reference_arg(&self.reference)
    }

    /// The reference file, if `--reference` names one.
    pub fn reference_file(&self) -> Option<&Path> {
        reference_file(&self.reference)
    }
}

/// A `--reference` value that is a file (not a level or a name).
pub fn reference_file(text: &str) -> Option<&Path> {
    let path = Path::new(text);
    (ReferenceSpec::parse(text).is_err() && path.is_file()).then_some(path)
}

/// `--reference`: a level, `sin`, `healthy`, or a CSV file `t_min,cortisol`.
pub fn reference_arg(text: &str) -> Result<ReferenceSpec> {
    match reference_file(text) {
        Some(path) => {
            let (points, sha256) = read_reference_points(path).context("--reference")?;
            Ok(ReferenceSpec::Table {
                source: text.to_string(),
                points,
                sha256: Some(sha256),
            })
        }
        None => ReferenceSpec::parse(text).map_err(cli_error),
    }
}
