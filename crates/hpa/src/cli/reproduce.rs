//! `hpa reproduce`: every experiment and figure of the seed paper, with a report.

use std::path::PathBuf;

use anyhow::Result;
use hpa_core::closed_loop::MAX_DAYS;
use hpa_core::dosing::DoseModel;
use hpa_core::patient::Preset;

use super::flags::{clap_parser, cli_error, whole};
use crate::app::parse;
use crate::reproduce::Setup;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// TOML file of parameter overrides applied to both AI patients (not to the normal
    /// individual, a different model); the report names the file, its SHA-256 and its values.
    #[arg(long, value_name = "FILE.toml")]
    pub params: Option<PathBuf>,
    /// Dose model of every experiment: bolus (the default, as in the paper's runs) or oral.
    #[arg(long, value_parser = clap_parser(parse::dose_model), default_value = "bolus")]
    pub dose_model: DoseModel,
    /// Days of every experiment (the paper's: 6).
    #[arg(
        long,
        default_value_t = crate::reproduce::experiments::DAYS,
        value_parser = whole::<u32>,
        allow_negative_numbers = true
    )]
    pub days: u32,
    /// Output folder (replaced if it holds an earlier report; must otherwise be new or empty).
    #[arg(long, default_value = "results", value_name = "DIR")]
    pub out: PathBuf,
    /// No progress lines on stderr.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(a: Args) -> Result<()> {
    parse::days(a.days, MAX_DAYS).map_err(cli_error)?;
    let params = match &a.params {
        Some(path) => Some(crate::io::trace::read_params_file(path)?),
        None => None,
    };
    let setup = Setup {
        days: a.days,
        dose_model: a.dose_model,
        params,
    };
    // The file is checked against both AI patients before anything runs.
    for p in [Preset::Primary, Preset::Secondary] {
        setup.patient(p)?;
    }
    crate::reproduce::run(&a.out, a.quiet, &setup)
}
