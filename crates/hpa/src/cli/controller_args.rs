//! The controller options shared by `hpa mpc` and `hpa next`: the reference, the preset and
//! every setting that overrides it.

use anyhow::{Context, Result};
use hpa_core::control::{ControllerSettings, Quantize};
use hpa_core::dosing::{DoseModel, parse_clock};

use super::simulate::parse_dose_model;

/// The cortisol goal and the controller that follows it.
#[derive(clap::Args, Debug)]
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
    #[arg(long, value_name = "NP")]
    pub horizon: Option<usize>,
    /// Control horizon Nc [free dosing opportunities]; presets: paper 4, recommended 6.
    #[arg(long, value_name = "NC")]
    pub control_horizon: Option<usize>,
    /// Quantization: round (paper), exact (recommended) or none.
    #[arg(long, value_parser = parse_quantize)]
    pub quantize: Option<Quantize>,
    /// Dose step q [mg]; preset: 5.
    #[arg(long, value_name = "Q", allow_negative_numbers = true)]
    pub dose_step_mg: Option<f64>,
    /// Largest single dose [mg]; preset: 15.
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    pub max_dose_mg: Option<f64>,
    /// Largest total per calendar day [mg]; preset: 30.
    #[arg(long, value_name = "Y", allow_negative_numbers = true)]
    pub daily_max_mg: Option<f64>,
    /// Dosing clock times HH:MM,…, on the sample grid; preset: 08:00,14:00,20:00.
    #[arg(long, value_name = "HH:MM,…")]
    pub dose_times: Option<String>,
    /// Dose model: bolus (preset) or oral.
    #[arg(long, value_parser = parse_dose_model)]
    pub dose_model: Option<DoseModel>,
    /// Weight on the squared output error [1/(µg/dL)²]; preset: 1.
    #[arg(long, value_name = "W", allow_negative_numbers = true)]
    pub w_y: Option<f64>,
    /// Weight on the squared dose [1/mg²]; preset: 0.
    #[arg(long, value_name = "W", allow_negative_numbers = true)]
    pub w_u: Option<f64>,
}

fn parse_quantize(s: &str) -> Result<Quantize, String> {
    s.parse().map_err(|e: hpa_core::HpaError| e.to_string())
}

/// A comma-separated list of clock times given to `--flag`.
pub fn clock_list(flag: &str, spec: &str) -> Result<Vec<f64>> {
    spec.split(',')
        .map(|s| parse_clock(s.trim()).with_context(|| format!("--{flag} `{spec}`")))
        .collect()
}

/// A configuration error names its setting as the flag: `--horizon 0: …`.
pub fn as_flag(e: hpa_core::HpaError) -> anyhow::Error {
    match e {
        hpa_core::HpaError::InvalidInput { what, detail } => anyhow::anyhow!("--{what} {detail}"),
        e => e.into(),
    }
}

impl ControllerArgs {
    /// The controller's settings: the preset with every given flag applied, checked.
    pub fn settings(&self) -> Result<ControllerSettings> {
        let mut c = ControllerSettings::preset(&self.preset).context("--preset")?;
        macro_rules! set {
            ($($field:ident),*) => { $( if let Some(v) = self.$field { c.$field = v; } )* };
        }
        set!(
            ts_min,
            horizon,
            control_horizon,
            quantize,
            dose_step_mg,
            max_dose_mg
        );
        set!(daily_max_mg, dose_model, w_y, w_u);
        if let Some(s) = &self.dose_times {
            c.dose_times_min = clock_list("dose-times", s)?;
        }
        c.validate().map_err(as_flag)?;
        Ok(c)
    }
}
