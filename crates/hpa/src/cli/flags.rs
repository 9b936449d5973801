//! How the command line spells the application layer's inputs: each [`Field`] is a flag, an
//! entry of a file is the file's line, and a bad setting's message begins with its flag
//! (`--dose-times 8pm; expected HH:MM …`).

use std::path::{Path, PathBuf};

use crate::app::error::with_hint;
use crate::app::{Error, Field};

pub use crate::app::parse::whole;

/// The flag of a field.
pub fn flag(f: Field) -> &'static str {
    match f {
        Field::Patient => "--patient",
        Field::Params => "--params",
        Field::Kinetics => "--kinetics",
        Field::CbgNmolL => "--cbg-nmol-l",
        Field::Days => "--days",
        Field::DoseModel => "--dose-model",
        Field::Regimen | Field::Regimens => "--regimen",
        Field::Doses => "--doses",
        Field::Initial => "--initial",
        Field::SampleMin => "--sample-min",
        Field::Method => "--method",
        Field::Preset => "--preset",
        Field::TsMin => "--ts-min",
        Field::Horizon => "--horizon",
        Field::ControlHorizon => "--control-horizon",
        Field::Quantize => "--quantize",
        Field::DoseStepMg => "--dose-step-mg",
        Field::MaxDoseMg => "--max-dose-mg",
        Field::DailyMaxMg => "--daily-max-mg",
        Field::DailyMinMg => "--daily-min-mg",
        Field::DoseTimes => "--dose-times",
        Field::MeasureTimes => "--measure-times",
        Field::NoiseSd => "--noise-sd",
        Field::Seed => "--seed",
        Field::WY => "--w-y",
        Field::WU => "--w-u",
        Field::Reference => "--reference",
        Field::Now => "--now",
        Field::StartRegimen => "--start-regimen",
        Field::Measurements => "--measurements",
        Field::Fit => "--fit",
        Field::AssayCv => "--assay-cv",
        Field::Prior => "--prior",
        Field::Posterior => "--posterior",
        Field::Population => "--population",
        Field::Patients => "--patients",
        Field::Policies => "--policy",
        Field::Shard => "--shard",
        Field::Threads => "--threads",
        Field::SampleClock => "--sample-clock",
        Field::Baseline => "--baseline",
        Field::Waking => "--waking",
        Field::MinDosesPerDay => "--min-doses-per-day",
        Field::LargestFirst => "--largest-first",
        Field::Bedtime => "--bedtime",
        Field::LastDoseBeforeBedH => "--last-dose-before-bed-h",
        Field::MaxDailyChangeMg => "--max-daily-change-mg",
        Field::MaxLowRisk => "--max-low-risk",
        Field::Override => "--override",
        Field::Information => "--information",
        Field::Measure => "--measure",
        Field::DayCurve => "--day-curve",
        Field::AssayLoqNmolL => "--assay-loq-nmol-l",
        Field::Formulation => "--formulation",
        Field::Rates => "--rates",
        Field::Formulations => "--formulations",
        Field::Sensor => "--sensor",
        Field::SensorMin => "--sensor-min",
        Field::SensorLagMin => "--sensor-lag-min",
        Field::SensorNoiseCv => "--sensor-noise-cv",
        Field::SensorDropout => "--sensor-dropout",
        Field::SensorOutage => "--sensor-outage",
        Field::MaxRateMgPerH => "--max-rate-mg-per-h",
        Field::WindowH => "--window-h",
        Field::WindowMaxMg => "--window-max-mg",
        Field::StaleMin => "--stale-min",
    }
}

/// Where a command took its inputs from: the file behind each file-valued flag, and the
/// patient's source (`--params FILE` or the preset), for messages.
#[derive(Debug, Clone, Default)]
pub struct Sources {
    files: Vec<(Field, PathBuf)>,
    /// `--params` file, if one was given.
    pub params: Option<PathBuf>,
    /// `the primary preset` or the parameter file's path.
    pub patient: String,
}

impl Sources {
    /// The sources of a patient given as `preset` with an optional parameter file.
    pub fn new(preset: &str, params: Option<&Path>) -> Self {
        Sources {
            files: vec![],
            params: params.map(Path::to_path_buf),
            patient: match params {
                Some(p) => p.display().to_string(),
                None => format!("the {preset} preset"),
            },
        }
    }

    /// `field` was read from the file `path`.
    pub fn file(mut self, field: Field, path: Option<&Path>) -> Self {
        if let Some(p) = path {
            self.files.push((field, p.to_path_buf()));
        }
        self
    }

    fn path_of(&self, field: Field) -> Option<&Path> {
        self.files
            .iter()
            .find(|(f, _)| *f == field)
            .map(|(_, p)| p.as_path())
    }

    /// An application error as the command line shows it.
    pub fn error(&self, e: Error) -> anyhow::Error {
        match e {
            Error::Setting { field, detail } => match self.path_of(field) {
                Some(p) => anyhow::anyhow!("{}: {detail}", p.display()),
                None => anyhow::anyhow!("{} {detail}", flag(field)),
            },
            // A file's entry i is on line i + 2 (after the header line).
            Error::Entry {
                field,
                index,
                detail,
                ..
            } => match self.path_of(field) {
                Some(p) => anyhow::anyhow!("{}, line {}: {detail}", p.display(), index + 2),
                None => anyhow::anyhow!("{} {detail}", flag(field)),
            },
            Error::Missing { what, fields } => {
                let flags: Vec<&str> = fields.iter().map(|f| flag(*f)).collect();
                anyhow::anyhow!("{what}: give {}", or_list(&flags))
            }
            Error::Parameter { message, .. } => anyhow::anyhow!("{}: {message}", self.patient),
            Error::Numerical { message, hint, .. } => {
                let e = anyhow::anyhow!("{}", with_hint(&message, hint.as_deref()));
                match &self.params {
                    Some(f) => e.context(format!("with the parameters of {}", f.display())),
                    None => e,
                }
            }
            Error::Input { message } => anyhow::anyhow!("{message}"),
            Error::Cancelled => anyhow::Error::new(hpa_core::HpaError::Cancelled),
        }
    }
}

impl Sources {
    /// An error of a workflow that also does I/O: its application error spelled, any other as
    /// it is.
    pub fn spell(&self, e: anyhow::Error) -> anyhow::Error {
        match e.downcast::<Error>() {
            Ok(e) => self.error(e),
            Err(e) => e,
        }
    }
}

/// `a`, `a or b`, `a, b or c`.
pub fn or_list(items: &[&str]) -> String {
    match items {
        [] => String::new(),
        [a] => a.to_string(),
        [init @ .., last] => format!("{} or {last}", init.join(", ")),
    }
}

/// An application error as the command line shows it, with no file behind any flag.
pub fn cli_error(e: Error) -> anyhow::Error {
    Sources::default().error(e)
}

/// A value parser for clap from one of the application layer's parsers, its error spelled
/// without the flag (clap names the flag itself).
pub fn clap_parser<T: 'static>(
    parse: fn(&str) -> crate::app::Result<T>,
) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync + 'static {
    move |s| {
        parse(s).map_err(|e| match e {
            Error::Setting { detail, .. } => detail,
            e => e.to_string(),
        })
    }
}
