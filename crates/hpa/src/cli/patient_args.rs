//! The patient options shared by every subcommand: `--patient` and `--params`.

use std::path::PathBuf;

use anyhow::Result;
use hpa_core::patient::Preset;

use super::flags::{Sources, clap_parser};
use crate::app::patient::{KineticsKind, PatientSpec, parse_kinetics, parse_preset};
use crate::io::trace::traced_overrides;

/// Which patient to model.
#[derive(clap::Args, Debug, Clone)]
pub struct PatientArgs {
    /// Patient preset: normal (healthy, Bangsgaard & Ottesen 2017), primary or secondary AI
    /// (seed Table 2), primary-hc or secondary-hc (the same with published hydrocortisone
    /// kinetics: cortisol bound to CBG and albumin, F 0.96, ka 1.4 /h; with --kinetics linear
    /// half-life 2 h, V 40 L).
    #[arg(long, value_parser = clap_parser(parse_preset))]
    pub patient: Preset,
    /// Cortisol kinetics: linear (the seed's equation), or binding (cortisol bound to CBG and
    /// albumin, free cortisol cleared); default: binding for the -hc presets, linear for the
    /// paper's.
    #[arg(long, value_name = "linear|binding", value_parser = clap_parser(parse_kinetics))]
    pub kinetics: Option<KineticsKind>,
    /// The patient's CBG binding capacity [nmol/L] (binding kinetics; default 800, the
    /// population's).
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    pub cbg_nmol_l: Option<f64>,
    /// TOML file of parameter overrides, keys named as in the paper (k0 = 40.0, delta = 90, …).
    #[arg(long, value_name = "FILE.toml")]
    pub params: Option<PathBuf>,
}

impl PatientArgs {
    /// The preset, the overrides of `--params` and the file's path and SHA-256.
    pub fn spec(&self) -> Result<PatientSpec> {
        let mut spec = PatientSpec::new(self.patient);
        spec.kinetics = self.kinetics;
        spec.cbg_nmol_l = self.cbg_nmol_l;
        if let Some(path) = &self.params {
            let (trace, overrides) = traced_overrides(path)?;
            spec.overrides = overrides;
            spec.params_file = Some(trace);
        }
        Ok(spec)
    }

    /// Where the patient came from, for messages.
    pub fn sources(&self) -> Sources {
        Sources::new(self.patient.name(), self.params.as_deref())
    }
}
