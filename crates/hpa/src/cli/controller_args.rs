//! The controller options shared by `hpa mpc` and `hpa next`: the reference, the preset and
//! every setting that overrides it, read into the application layer's [`SettingsInput`].

use anyhow::Result;
use hpa_core::control::ControllerSettings;

use super::flags::{cli_error, whole};
use crate::app::parse;
use crate::app::settings::{Bounds, SettingsInput};

/// The cortisol goal and the controller that follows it.
#[derive(clap::Args, Debug, Clone)]
pub struct ControllerArgs {
    /// Cortisol reference: a level in µg/dL (10), `sin` (10 + 5·cos(2π(t − 840)/1440), peak 15 at
    /// 14:00), or a CSV file `t_min,cortisol` (daily, interpolated linearly).
    #[arg(long, value_name = "R", allow_negative_numbers = true)]
    pub reference: String,
    /// Controller preset: `recommended` (default) or `paper` (the seed's MATLAB controller).
    #[arg(long, default_value = "recommended", value_name = "paper|recommended")]
    pub preset: String,
    /// Sample time Ts [min] (whole minutes dividing 1440); preset: 60.
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub ts_min: Option<f64>,
    /// Prediction horizon Np [samples]; presets: paper 10, recommended 30.
    #[arg(long, value_name = "NP", value_parser = whole::<usize>, allow_negative_numbers = true)]
    pub horizon: Option<usize>,
    /// Control horizon Nc [free dosing opportunities]; presets: paper 4, recommended 6.
    #[arg(long, value_name = "NC", value_parser = whole::<usize>, allow_negative_numbers = true)]
    pub control_horizon: Option<usize>,
    /// Quantization: round (paper), exact (recommended) or none.
    #[arg(long, value_name = "round|exact|none")]
    pub quantize: Option<String>,
    /// Dose step q [mg]; preset: 5.
    #[arg(long, value_name = "Q", allow_negative_numbers = true)]
    pub dose_step_mg: Option<f64>,
    /// Largest single dose [mg]; preset: 15.
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    pub max_dose_mg: Option<f64>,
    /// Largest total per calendar day [mg]; preset: 30.
    #[arg(long, value_name = "Y", allow_negative_numbers = true)]
    pub daily_max_mg: Option<f64>,
    /// Smallest total per calendar day [mg], kept like the maximum (default 0: none).
    #[arg(long, value_name = "Z", allow_negative_numbers = true)]
    pub daily_min_mg: Option<f64>,
    /// Dosing clock times HH:MM,…, on the sample grid; preset: 08:00,14:00,20:00.
    #[arg(long, value_name = "HH:MM,…")]
    pub dose_times: Option<String>,
    /// Dose model: bolus (preset) or oral.
    #[arg(long, value_name = "bolus|oral")]
    pub dose_model: Option<String>,
    /// Weight on the squared output error [1/(µg/dL)²]; preset: 1.
    #[arg(long, value_name = "W", allow_negative_numbers = true)]
    pub w_y: Option<f64>,
    /// Weight on the squared dose [1/mg²]; preset: 0.
    #[arg(long, value_name = "W", allow_negative_numbers = true)]
    pub w_u: Option<f64>,
}

/// A comma-separated flag value as a list of strings.
pub fn list(s: &Option<String>) -> Option<Vec<String>> {
    s.as_deref()
        .map(|t| parse::comma_list(t).into_iter().map(String::from).collect())
}

impl ControllerArgs {
    /// The controller's settings as the command line gave them (no scenario).
    pub fn input(&self) -> SettingsInput {
        SettingsInput {
            preset: Some(self.preset.clone()),
            ts_min: self.ts_min,
            horizon: self.horizon,
            control_horizon: self.control_horizon,
            quantize: self.quantize.clone(),
            dose_step_mg: self.dose_step_mg,
            max_dose_mg: self.max_dose_mg,
            daily_max_mg: self.daily_max_mg,
            daily_min_mg: self.daily_min_mg,
            dose_times: list(&self.dose_times),
            dose_model: self.dose_model.clone(),
            w_y: self.w_y,
            w_u: self.w_u,
            ..SettingsInput::default()
        }
    }

    /// The controller's settings: the preset with every given flag applied, checked.
    pub fn settings(&self) -> Result<ControllerSettings> {
        self.input().config(&Bounds::default()).map_err(cli_error)
    }
}
