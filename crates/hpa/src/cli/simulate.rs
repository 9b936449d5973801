//! `hpa simulate`: a patient under a regimen, written as CSV
//! `t_min,crh,acth,cortisol,circadian,dose_mg`, with `cortisol_free` (µg/dL) after the total
//! `cortisol` when the patient's kinetics bind cortisol.

use std::path::{Path, PathBuf};

use anyhow::Result;
use hpa_core::dosing::DoseModel;
use hpa_core::formulation::Formulation;
use hpa_core::patient::Preset;
use hpa_core::plant::simulate::Method;

use super::flags::{Sources, clap_parser, whole};
use super::patient_args::PatientArgs;
use crate::app::Field;
use crate::app::parse;
use crate::app::settings::Bounds;
use crate::app::simulate::{DEFAULT_DAYS, SimulateRequest, SimulateResult, simulate};
use crate::io::doses::read_doses_file;
use crate::io::output::{Plan, Staged};
use crate::io::pump::read_rates_file;
use crate::io::table::trajectory_csv_with_free;
use crate::plot::figures::{RunView, doses_of, run_figure};
use crate::plot::style::Case;
use crate::plot::{Format, render};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub patient: PatientArgs,
    /// Daily regimen: hc20 (12/4/4 mg), hc25 (15/5/5 mg) at 08:00/14:00/20:00, none, or a list
    /// HH:MM=mg,HH:MM=mg,…
    #[arg(long, default_value = "none", value_name = "SPEC")]
    pub regimen: String,
    /// CSV file of one-off doses with header `day,time,dose_mg` (day from 1, time HH:MM).
    #[arg(long, value_name = "FILE.csv")]
    pub doses: Option<PathBuf>,
    /// Number of days to simulate (1–730).
    #[arg(long, default_value_t = DEFAULT_DAYS, value_parser = whole::<u32>, allow_negative_numbers = true)]
    pub days: u32,
    /// How a dose enters the model: bolus (instant rise kappa·D) or oral (gut absorption);
    /// default: oral for the -hc presets, bolus for the paper's.
    #[arg(long, value_name = "bolus|oral", value_parser = clap_parser(parse::dose_model))]
    pub dose_model: Option<DoseModel>,
    /// The doses' formulation: ir (immediate release, the oral dose model), plenadren (dual
    /// release, whole 5 and 20 mg tablets), efmody (delayed and sustained release, whole 5, 10
    /// and 20 mg capsules) or pump (subcutaneous infusion by --rates, the regimen's doses as
    /// boluses); default: the dose model's immediate release (docs/formulations.md).
    #[arg(long, value_name = "ir|plenadren|efmody|pump", value_parser = clap_parser(parse::formulation))]
    pub formulation: Option<Formulation>,
    /// The pump's daily program: CSV with header `start,end,mg_per_h` (HH:MM, an end of 24:00
    /// allowed), with --formulation pump.
    #[arg(long, value_name = "FILE.csv")]
    pub rates: Option<PathBuf>,
    /// Initial state: `equilibrium` (of the circadian-averaged, untreated model) or CRH,ACTH,cortisol.
    #[arg(
        long,
        default_value = "equilibrium",
        value_name = "equilibrium|X1,X2,X3"
    )]
    pub initial: String,
    /// Sampling interval of the output [min].
    #[arg(
        long,
        default_value_t = crate::app::simulate::DEFAULT_SAMPLE_MIN,
        value_name = "M",
        allow_negative_numbers = true
    )]
    pub sample_min: f64,
    /// Integration method: dopri5 (ode45-class, default), dop853, or kvaerno745 (alias stiff, for stiff parameter sets).
    #[arg(long, default_value = "dopri5", value_parser = clap_parser(parse::method))]
    pub method: Method,
    /// Output CSV file (standard output without it, or with `-`).
    #[arg(long, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
    /// Also draw the run (doses, CRH, ACTH, cortisol) to a figure; the format follows the
    /// extension (.svg or .png).
    #[arg(long, value_name = "FILE.{svg,png}")]
    pub plot: Option<PathBuf>,
}

impl Args {
    fn sources(&self) -> Sources {
        self.patient
            .sources()
            .file(Field::Doses, self.doses.as_deref())
            .file(Field::Rates, self.rates.as_deref())
    }

    /// The request these flags make.
    pub fn request(&self) -> Result<SimulateRequest> {
        let err = |e| self.sources().error(e);
        let mut req = SimulateRequest::new(self.patient.spec()?);
        req.regimen = parse::regimen(&self.regimen).map_err(err)?;
        if let Some(f) = &self.doses {
            req.doses = read_doses_file(f)?;
        }
        req.days = self.days;
        req.dose_model = self.dose_model;
        req.initial = parse::initial(&self.initial).map_err(err)?;
        req.sample_min = self.sample_min;
        req.method = self.method;
        req.formulation = self.formulation;
        if let Some(f) = &self.rates {
            req.pump =
                Some(crate::app::formulation::pump_program(read_rates_file(f)?).map_err(err)?);
        }
        Ok(req)
    }
}

pub fn run(a: Args) -> Result<()> {
    output_plan(&a).check(None)?;
    if let Some(p) = &a.plot {
        Format::from_path(p)?;
    }
    let req = a.request()?;
    let r = simulate(&req, &Bounds::default()).map_err(|e| a.sources().error(e))?;
    // The figure is rendered before anything is written, so a failure writes nothing.
    let figure = match &a.plot {
        Some(path) => Some((
            path,
            render(&figure(&a, &r).into(), Format::from_path(path)?)?,
        )),
        None => None,
    };
    let tr = &r.trajectory;
    let free = r.cortisol_free_ug_dl.as_deref();
    let circadian = tr.circadian(&r.patient);
    let csv = trajectory_csv_with_free(tr, free, "circadian", &circadian, None);
    let mut staged = Staged::new();
    staged.add(a.out.as_deref().unwrap_or(Path::new("-")), csv.as_bytes())?;
    if let Some((path, bytes)) = figure {
        staged.add(path, &bytes)?;
    }
    staged.commit()
}

/// The run drawn, in the colours of the reproduction's cases where it is one of them.
fn figure(a: &Args, r: &SimulateResult) -> crate::plot::stack::StackFigure {
    let doses = doses_of(&r.trajectory);
    let case = match (r.patient.preset, a.regimen.trim(), doses.is_empty()) {
        (Preset::Normal, _, true) => Case::Normal,
        (_, _, true) => Case::Untreated,
        (_, "hc20", _) if a.doses.is_none() => Case::Hc20,
        (_, "hc25", _) if a.doses.is_none() => Case::Hc25,
        _ => Case::Other,
    };
    let label = format!("{} patient", r.patient.preset.name());
    let run = RunView {
        case,
        label: &label,
        trajectory: &r.trajectory,
        reference: None,
        doses: &doses,
    };
    let subtitle = format!(
        "patient {}, regimen {}{}, {} days, dose model {} (kappa = {} µg/dL per mg)",
        r.patient.preset.name(),
        a.regimen,
        a.formulation
            .map_or(String::new(), |f| format!(" ({})", f.name())),
        r.days,
        r.dose_model.name(),
        r.patient.dose.kappa
    );
    run_figure("hpa simulate", Some(subtitle), &run, true)
}

/// The files `hpa simulate` reads and writes.
fn output_plan(a: &Args) -> Plan {
    let mut plan = Plan::new();
    if let Some(p) = &a.patient.params {
        plan.input("--params", p);
    }
    if let Some(p) = &a.doses {
        plan.input("--doses", p);
    }
    if let Some(p) = &a.rates {
        plan.input("--rates", p);
    }
    if let Some(p) = &a.out {
        plan.output("--out", p);
    }
    if let Some(p) = &a.plot {
        plan.output("--plot", p);
    }
    plan
}
