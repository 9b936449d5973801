//! The application layer's typed errors. A workflow names the input at fault by its [`Field`]
//! (and, for a list, the entry and column); each edge spells that its own way: the command line
//! as a flag or a file's line (`--dose-times`, `doses.csv, line 3`), the web API as a JSON field
//! path (`dose_times`, `doses[1].day`), Python as a keyword (`dose_times=`, `doses[1]`).

use hpa_core::{HpaError, Setting};

/// An input of a workflow request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Field {
    /// Patient preset.
    Patient,
    /// Parameter overrides of the patient.
    Params,
    /// The patient's cortisol kinetics (linear or binding).
    Kinetics,
    /// The patient's CBG [nmol/L] (binding kinetics).
    CbgNmolL,
    Days,
    DoseModel,
    /// A daily regimen (simulate, fit).
    Regimen,
    /// One-off doses (simulate, fit) or the doses taken (next).
    Doses,
    Initial,
    SampleMin,
    Method,
    /// Controller preset.
    Preset,
    TsMin,
    Horizon,
    ControlHorizon,
    Quantize,
    DoseStepMg,
    MaxDoseMg,
    DailyMaxMg,
    DailyMinMg,
    DoseTimes,
    MeasureTimes,
    NoiseSd,
    /// Seed of the assay noise and of posterior draws.
    Seed,
    WY,
    WU,
    Reference,
    /// The instant a recommendation is made from.
    Now,
    /// The regimen the patient takes now, whose periodic steady state a plan starts from.
    StartRegimen,
    /// Measured cortisol.
    Measurements,
    /// The free parameters of a fit.
    Fit,
    AssayCv,
    /// Prior overrides of a fit.
    Prior,
    /// A fit's posterior (estimates, relative SEs, correlations).
    Posterior,
    /// The candidate regimens of a comparison.
    Regimens,
    Population,
    Patients,
    Policies,
    Shard,
    Threads,
    SampleClock,
    /// The policy the others are compared with.
    Baseline,
    /// Waking hours of the clinical design (HH:MM-HH:MM).
    Waking,
    MinDosesPerDay,
    LargestFirst,
    Bedtime,
    LastDoseBeforeBedH,
    MaxDailyChangeMg,
    /// Largest share of posterior draws with waking cortisol below 3 µg/dL.
    MaxLowRisk,
    /// An explicit override of a guideline hard stop.
    Override,
    /// What a trial's controllers know of each patient.
    Information,
    /// What a trial's controllers measure during the run.
    Measure,
    /// The clinic's day-curve sample times.
    DayCurve,
    /// The assay's lower limit of quantification [nmol/L].
    AssayLoqNmolL,
    /// The formulation of hydrocortisone (ir, plenadren, efmody, pump).
    Formulation,
    /// The pump's program of infusion blocks.
    Rates,
    /// The formulations compared.
    Formulations,
    /// The sensor a pump loop reads.
    Sensor,
    /// The sensor's sampling interval [min].
    SensorMin,
    /// The sensor's lag behind plasma [min].
    SensorLagMin,
    /// The sensor's noise, a coefficient of variation.
    SensorNoiseCv,
    /// The probability a sensor sample is lost.
    SensorDropout,
    /// Windows without sensor data.
    SensorOutage,
    /// The pump's highest rate [mg/h].
    MaxRateMgPerH,
    /// The length of the pump's rolling window [h].
    WindowH,
    /// The most the pump delivers in a rolling window [mg].
    WindowMaxMg,
    /// The age after which a reading is stale [min].
    StaleMin,
}

impl From<Setting> for Field {
    fn from(s: Setting) -> Self {
        match s {
            Setting::Patient => Field::Patient,
            Setting::Days => Field::Days,
            Setting::DoseModel => Field::DoseModel,
            Setting::Regimen => Field::Regimen,
            Setting::Doses => Field::Doses,
            Setting::Initial => Field::Initial,
            Setting::SampleMin => Field::SampleMin,
            Setting::Method => Field::Method,
            Setting::Preset => Field::Preset,
            Setting::TsMin => Field::TsMin,
            Setting::Horizon => Field::Horizon,
            Setting::ControlHorizon => Field::ControlHorizon,
            Setting::Quantize => Field::Quantize,
            Setting::DoseStepMg => Field::DoseStepMg,
            Setting::MaxDoseMg => Field::MaxDoseMg,
            Setting::DailyMaxMg => Field::DailyMaxMg,
            Setting::DailyMinMg => Field::DailyMinMg,
            Setting::DoseTimes => Field::DoseTimes,
            Setting::MeasureTimes => Field::MeasureTimes,
            Setting::NoiseSd => Field::NoiseSd,
            Setting::WY => Field::WY,
            Setting::WU => Field::WU,
            Setting::Reference => Field::Reference,
            Setting::Now => Field::Now,
            Setting::Waking => Field::Waking,
            Setting::MinDosesPerDay => Field::MinDosesPerDay,
            Setting::LargestFirst => Field::LargestFirst,
            Setting::Bedtime => Field::Bedtime,
            Setting::LastDoseBeforeBedH => Field::LastDoseBeforeBedH,
            Setting::MaxDailyChangeMg => Field::MaxDailyChangeMg,
            Setting::MaxLowRisk => Field::MaxLowRisk,
            Setting::CurrentRegimen => Field::StartRegimen,
            Setting::ClinicalWeight => Field::Preset,
            Setting::Override => Field::Override,
        }
    }
}

impl Field {
    /// The name shared by the web API and Python (`dose_step_mg`); the command line writes it
    /// with dashes (`--dose-step-mg`), except where the command line says otherwise.
    pub fn name(self) -> &'static str {
        match self {
            Field::Patient => "patient",
            Field::Params => "params",
            Field::Kinetics => "kinetics",
            Field::CbgNmolL => "cbg_nmol_l",
            Field::Days => "days",
            Field::DoseModel => "dose_model",
            Field::Regimen => "regimen",
            Field::Doses => "doses",
            Field::Initial => "initial",
            Field::SampleMin => "sample_min",
            Field::Method => "method",
            Field::Preset => "preset",
            Field::TsMin => "ts_min",
            Field::Horizon => "horizon",
            Field::ControlHorizon => "control_horizon",
            Field::Quantize => "quantize",
            Field::DoseStepMg => "dose_step_mg",
            Field::MaxDoseMg => "max_dose_mg",
            Field::DailyMaxMg => "daily_max_mg",
            Field::DailyMinMg => "daily_min_mg",
            Field::DoseTimes => "dose_times",
            Field::MeasureTimes => "measure_times",
            Field::NoiseSd => "noise_sd",
            Field::Seed => "seed",
            Field::WY => "w_y",
            Field::WU => "w_u",
            Field::Reference => "reference",
            Field::Now => "now",
            Field::StartRegimen => "start_regimen",
            Field::Measurements => "measurements",
            Field::Fit => "fit",
            Field::AssayCv => "assay_cv",
            Field::Prior => "prior",
            Field::Posterior => "posterior",
            Field::Regimens => "regimens",
            Field::Population => "population",
            Field::Patients => "patients",
            Field::Policies => "policies",
            Field::Shard => "shard",
            Field::Threads => "threads",
            Field::SampleClock => "sample_clock",
            Field::Baseline => "baseline",
            Field::Waking => "waking",
            Field::MinDosesPerDay => "min_doses_per_day",
            Field::LargestFirst => "largest_first",
            Field::Bedtime => "bedtime",
            Field::LastDoseBeforeBedH => "last_dose_before_bed_h",
            Field::MaxDailyChangeMg => "max_daily_change_mg",
            Field::MaxLowRisk => "max_low_risk",
            Field::Override => "overrides",
            Field::Information => "information",
            Field::Measure => "measure",
            Field::DayCurve => "day_curve",
            Field::AssayLoqNmolL => "assay_loq_nmol_l",
            Field::Formulation => "formulation",
            Field::Rates => "rates",
            Field::Formulations => "formulations",
            Field::Sensor => "sensor",
            Field::SensorMin => "sensor_min",
            Field::SensorLagMin => "sensor_lag_min",
            Field::SensorNoiseCv => "sensor_noise_cv",
            Field::SensorDropout => "sensor_dropout",
            Field::SensorOutage => "sensor_outage",
            Field::MaxRateMgPerH => "max_rate_mg_per_h",
            Field::WindowH => "window_h",
            Field::WindowMaxMg => "window_max_mg",
            Field::StaleMin => "stale_min",
        }
    }
}

/// What went wrong in a workflow, with the input at fault.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// A bad value of an input; `detail` starts with the value (`0: expected …`).
    Setting { field: Field, detail: String },
    /// A bad entry of a list input: `index` counts from 0 (an edge that reads a file turns it
    /// into a line), `column` names the entry's part at fault (`day`, `dose_mg`) if one is.
    Entry {
        field: Field,
        index: usize,
        column: Option<&'static str>,
        detail: String,
    },
    /// Inputs of which at least one must be given.
    Missing { what: String, fields: Vec<Field> },
    /// A patient parameter the model refuses (unknown name, value outside its domain).
    Parameter { key: String, message: String },
    /// A numerical method failed on well-formed input (an extreme patient). `field` is the input
    /// that made it fail; `hint` names the changed parameter furthest from its preset.
    Numerical {
        field: Field,
        message: String,
        hint: Option<String>,
    },
    /// Bad input the science library named in its own words.
    Input { message: String },
    /// The computation was stopped by its time limit or a shutdown ([`hpa_core::Cancel`]).
    Cancelled,
}

/// Result alias of the application layer.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// A bad value of `field`.
    pub fn setting(field: Field, detail: impl Into<String>) -> Self {
        Error::Setting {
            field,
            detail: detail.into(),
        }
    }

    /// A bad entry `index` of `field`.
    pub fn entry(
        field: Field,
        index: usize,
        column: Option<&'static str>,
        detail: impl Into<String>,
    ) -> Self {
        Error::Entry {
            field,
            index,
            column,
            detail: detail.into(),
        }
    }

    /// A library error of parsing or checking `field`: a bad input or setting becomes a bad
    /// value of `field`, a numerical failure is blamed on `field`.
    pub fn at(field: Field, e: HpaError) -> Self {
        match e {
            HpaError::InvalidInput { detail, .. } | HpaError::InvalidSetting { detail, .. } => {
                Error::Setting { field, detail }
            }
            e => Error::from_core(e, field),
        }
    }

    /// A library error; a numerical failure is blamed on `numerical_field`.
    pub fn from_core(e: HpaError, numerical_field: Field) -> Self {
        match e {
            HpaError::InvalidSetting { setting, detail } => Error::Setting {
                field: setting.into(),
                detail,
            },
            HpaError::UnknownParameter { ref key, .. }
            | HpaError::InvalidParameter { ref key, .. } => Error::Parameter {
                key: key.clone(),
                message: e.to_string(),
            },
            HpaError::Numerical { .. } => Error::Numerical {
                field: numerical_field,
                message: e.to_string(),
                hint: None,
            },
            HpaError::InvalidInput { .. } => Error::Input {
                message: e.to_string(),
            },
            HpaError::Cancelled => Error::Cancelled,
        }
    }

    /// The same error with a numerical failure's hint set (the override likeliest to blame).
    pub fn with_hint(self, hint: Option<String>) -> Self {
        match self {
            Error::Numerical { field, message, .. } => Error::Numerical {
                field,
                message,
                hint,
            },
            e => e,
        }
    }

    /// The message without any edge's naming of the input (for logs and tests).
    pub fn neutral(&self) -> String {
        match self {
            Error::Setting { field, detail } => format!("{}: {detail}", field.name()),
            Error::Entry {
                field,
                index,
                detail,
                ..
            } => format!("{}[{index}]: {detail}", field.name()),
            Error::Missing { what, fields } => {
                let names: Vec<&str> = fields.iter().map(|f| f.name()).collect();
                format!("{what}: give {}", names.join(" or "))
            }
            Error::Parameter { message, .. } | Error::Input { message } => message.clone(),
            Error::Numerical { message, hint, .. } => with_hint(message, hint.as_deref()),
            Error::Cancelled => HpaError::Cancelled.to_string(),
        }
    }
}

/// The detail of a library error about a bad input, without its `invalid …:` lead.
pub fn core_detail(e: HpaError) -> String {
    match e {
        HpaError::InvalidInput { detail, .. } | HpaError::InvalidSetting { detail, .. } => detail,
        e => e.to_string(),
    }
}

/// A numerical failure's message with its hint.
pub fn with_hint(message: &str, hint: Option<&str>) -> String {
    match hint {
        Some(h) => format!("{message}; of the changed parameters, {h} is furthest from its preset"),
        None => message.to_string(),
    }
}

impl From<HpaError> for Error {
    /// A library error; a numerical failure is blamed on the patient's parameters.
    fn from(e: HpaError) -> Self {
        Error::from_core(e, Field::Params)
    }
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.neutral())
    }
}

impl std::error::Error for Error {}
