//! `hpa compare`: candidate daily regimens for one patient side by side from the same start,
//! each with its metrics against the goal and the measured cortisol against its prediction;
//! prints JSON (stdout, or `--out FILE` written atomically).

use std::path::{Path, PathBuf};

use anyhow::Result;
use hpa_core::dosing::DoseModel;
use hpa_core::formulation::Formulation;

use super::controller_args::{reference_arg, reference_file};
use super::flags::{Sources, clap_parser, cli_error, whole};
use super::patient_args::PatientArgs;
use crate::app::compare::{CompareRequest, NamedRegimen, compare};
use crate::app::formulations::{FormulationsRequest, compare_formulations};
use crate::app::settings::Bounds;
use crate::app::simulate::DEFAULT_DAYS;
use crate::app::start::Start;
use crate::app::{Field, parse};
use crate::io::measurements::read_measurements_file;
use crate::io::output::{Plan, Staged};
use crate::plot::figures::formulations_figure;
use crate::plot::{Format, render};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub patient: PatientArgs,
    /// A candidate daily regimen: hc20, hc25 or HH:MM=mg,… (repeatable, in output order).
    #[arg(
        long = "regimen",
        required_unless_present = "formulations",
        value_name = "SPEC"
    )]
    pub regimens: Vec<String>,
    /// Instead of regimens: plan each formulation (ir, plenadren, efmody, pump; comma-separated)
    /// for the patient under the clinical objective and its own rules, and write one CSV table
    /// (docs/formulations.md); the goal defaults to the healthy profile, a plan runs 3 days.
    #[arg(
        long,
        value_delimiter = ',',
        value_name = "LIST",
        value_parser = clap_parser(parse::formulation),
        conflicts_with_all = ["regimens", "dose_model", "start_regimen", "measurements", "days"]
    )]
    pub formulations: Vec<Formulation>,
    /// With --formulations: draw the last planned day of every plan over the zone; the format
    /// follows the extension (.svg or .png).
    #[arg(long, value_name = "FILE.{svg,png}", requires = "formulations")]
    pub plot: Option<PathBuf>,
    /// Days to run (1–730); metrics from day 2.
    #[arg(long, default_value_t = DEFAULT_DAYS, value_parser = whole::<u32>, allow_negative_numbers = true)]
    pub days: u32,
    /// Dose model: default oral for the -hc presets, bolus for the paper's.
    #[arg(long, value_name = "bolus|oral", value_parser = clap_parser(parse::dose_model))]
    pub dose_model: Option<DoseModel>,
    /// Start every candidate from the periodic steady state of this regimen (what the patient
    /// takes now) instead of the untreated equilibrium.
    #[arg(long, value_name = "SPEC")]
    pub start_regimen: Option<String>,
    /// The goal the metrics are computed against: a level in µg/dL, `sin`, `healthy` or a CSV
    /// file `t_min,cortisol` (default 10; with --formulations, healthy).
    #[arg(long, value_name = "R", allow_negative_numbers = true)]
    pub reference: Option<String>,
    /// Cortisol measured: CSV `day,time,cortisol_ug_dl` or `day,time,cortisol_nmol_l`
    /// (`cortisol_free_nmol_l`, `cortisol_saliva_nmol_l`: as the total at which they read),
    /// compared with each candidate's prediction.
    #[arg(long, value_name = "FILE.csv")]
    pub measurements: Option<PathBuf>,
    /// Output JSON file (standard output without it, or with `-`).
    #[arg(long, value_name = "FILE.json")]
    pub out: Option<PathBuf>,
}

impl Args {
    fn sources(&self) -> Sources {
        self.patient
            .sources()
            .file(Field::Measurements, self.measurements.as_deref())
            .file(Field::Reference, reference_file(self.reference_text()))
    }

    /// The goal as given, or the default of the mode (10 µg/dL; healthy with formulations).
    fn reference_text(&self) -> &str {
        match (&self.reference, self.formulations.is_empty()) {
            (Some(r), _) => r,
            (None, true) => "10",
            (None, false) => "healthy",
        }
    }

    /// The formulations request these flags make.
    pub fn formulations_request(&self) -> Result<FormulationsRequest> {
        let mut req = FormulationsRequest::new(self.patient.spec()?, self.formulations.clone());
        req.reference = reference_arg(self.reference_text())?;
        Ok(req)
    }

    /// The request these flags make (reading the measurement and reference files).
    pub fn request(&self) -> Result<CompareRequest> {
        let regimens = self
            .regimens
            .iter()
            .enumerate()
            .map(|(i, r)| NamedRegimen::parse(Field::Regimens, i, r))
            .collect::<crate::app::Result<Vec<_>>>()
            .map_err(cli_error)?;
        let mut req = CompareRequest::new(self.patient.spec()?, regimens);
        req.days = self.days;
        req.dose_model = self.dose_model;
        if let Some(s) = &self.start_regimen {
            req.start =
                Start::Regimen(parse::regimen_of(Field::StartRegimen, s).map_err(cli_error)?);
        }
        req.reference = reference_arg(self.reference_text())?;
        if let Some(f) = &self.measurements {
            req.measurements = read_measurements_file(f, crate::app::compare::MAX_DAYS)?;
        }
        Ok(req)
    }
}

pub fn run(a: Args) -> Result<()> {
    output_plan(&a).check(None)?;
    if !a.formulations.is_empty() {
        return run_formulations(&a);
    }
    let req = a.request()?;
    let r = compare(&req, &Bounds::default()).map_err(|e| a.sources().error(e))?;
    let text = serde_json::to_string_pretty(&r.record(&req))? + "\n";
    let mut staged = Staged::new();
    staged.add(a.out.as_deref().unwrap_or(Path::new("-")), text.as_bytes())?;
    staged.commit()
}

/// The files `hpa compare` reads and writes.
fn output_plan(a: &Args) -> Plan {
    let mut plan = Plan::new();
    if let Some(p) = &a.patient.params {
        plan.input("--params", p);
    }
    if let Some(p) = &a.measurements {
        plan.input("--measurements", p);
    }
    if let Some(p) = &a.plot {
        plan.output("--plot", p);
    }
    if let Some(p) = reference_file(a.reference_text()) {
        plan.input("--reference", p);
    }
    if let Some(p) = &a.out {
        plan.output("--out", p);
    }
    plan
}

/// `--formulations`: plan each, write the table and the figure (rendered before anything is
/// written, so a failure writes nothing).
fn run_formulations(a: &Args) -> Result<()> {
    if let Some(p) = &a.plot {
        Format::from_path(p)?;
    }
    let req = a.formulations_request()?;
    let r = compare_formulations(&req).map_err(|e| a.sources().error(e))?;
    let mut staged = Staged::new();
    let table = crate::io::table::formulations_csv(&r);
    staged.add(a.out.as_deref().unwrap_or(Path::new("-")), table.as_bytes())?;
    if let Some(path) = &a.plot {
        let subtitle = format!(
            "patient {}, goal {}; the plan's third day from the untreated state",
            r.patient.preset.name(),
            r.goal.description
        );
        let fig = formulations_figure(Some(subtitle), &r);
        staged.add(path, &render(&fig.into(), Format::from_path(path)?)?)?;
    }
    staged.commit()
}
