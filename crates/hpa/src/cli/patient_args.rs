//! The patient options shared by every subcommand: `--patient` and `--params`.

use std::path::PathBuf;

use anyhow::Result;
use hpa_core::patient::{Patient, Preset};

use crate::io::params::apply_params_file;

/// Which patient to model.
#[derive(clap::Args, Debug, Clone)]
pub struct PatientArgs {
    /// Patient preset: normal (healthy, Bangsgaard & Ottesen 2017), primary or secondary AI
    /// (seed Table 2), primary-hc or secondary-hc (the same with published hydrocortisone
    /// kinetics: half-life 2 h, V 40 L, F 0.96, ka 1.4 /h).
    #[arg(long, value_parser = parse_preset)]
    pub patient: Preset,
    /// TOML file of parameter overrides, keys named as in the paper (k0 = 40.0, delta = 90, …).
    #[arg(long, value_name = "FILE.toml")]
    pub params: Option<PathBuf>,
}

fn parse_preset(s: &str) -> Result<Preset, String> {
    s.parse::<Preset>().map_err(|e| e.to_string())
}

impl PatientArgs {
    /// The preset with any overrides applied.
    pub fn build(&self) -> Result<Patient> {
        let mut p = Patient::preset(self.patient);
        if let Some(file) = &self.params {
            apply_params_file(&mut p, file)?;
        }
        Ok(p)
    }
}
