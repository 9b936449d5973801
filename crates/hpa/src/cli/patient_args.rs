//! The patient options shared by every subcommand: `--patient` and `--params`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use hpa_core::patient::{Patient, Preset};

use super::flags::clap_parser;
use crate::app::patient::{PatientSpec, blame, parse_preset};
use crate::io::params::read_params_file;
use crate::io::trace::{ParamsFile, traced_overrides};

/// Which patient to model.
#[derive(clap::Args, Debug, Clone)]
pub struct PatientArgs {
    /// Patient preset: normal (healthy, Bangsgaard & Ottesen 2017), primary or secondary AI
    /// (seed Table 2), primary-hc or secondary-hc (the same with published hydrocortisone
    /// kinetics: half-life 2 h, V 40 L, F 0.96, ka 1.4 /h).
    #[arg(long, value_parser = clap_parser(parse_preset))]
    pub patient: Preset,
    /// TOML file of parameter overrides, keys named as in the paper (k0 = 40.0, delta = 90, …).
    #[arg(long, value_name = "FILE.toml")]
    pub params: Option<PathBuf>,
}

impl PatientArgs {
    /// The preset and the overrides of `--params`.
    pub fn spec(&self) -> Result<PatientSpec> {
        let mut spec = PatientSpec::new(self.patient);
        if let Some(file) = &self.params {
            spec.overrides = read_params_file(file)?;
        }
        Ok(spec)
    }

    /// The preset with any overrides applied.
    pub fn build(&self) -> Result<Patient> {
        let spec = self.spec()?;
        spec.build().with_context(|| self.source())
    }

    /// Where the patient came from, for messages: `--params FILE` or the preset.
    pub fn source(&self) -> String {
        match &self.params {
            Some(f) => f.display().to_string(),
            None => format!("the {} preset", self.patient.name()),
        }
    }

    /// A library error of a computation on this patient as the command line shows it: a
    /// numerical failure names the parameter file and its likeliest parameter.
    pub fn explain(&self, e: hpa_core::HpaError) -> anyhow::Error {
        let numerical = matches!(e, hpa_core::HpaError::Numerical { .. });
        let e = match self.spec() {
            Ok(spec) => blame(&spec, e),
            Err(_) => e,
        };
        let e = super::flags::cli_error(e);
        match (&self.params, numerical) {
            (Some(f), true) => e.context(format!("with the parameters of {}", f.display())),
            _ => e,
        }
    }

    /// The patient, and the parameter file's path and SHA-256 when one was given.
    pub fn build_traced(&self) -> Result<(Patient, Option<ParamsFile>)> {
        let mut spec = PatientSpec::new(self.patient);
        let trace = match &self.params {
            Some(path) => {
                let (trace, overrides) = traced_overrides(path)?;
                spec.overrides = overrides;
                Some(trace)
            }
            None => None,
        };
        Ok((spec.build().with_context(|| self.source())?, trace))
    }
}
