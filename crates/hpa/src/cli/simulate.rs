//! `hpa simulate`: a patient under a regimen, written as CSV
//! `t_min,crh,acth,cortisol,circadian,dose_mg`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use hpa_core::design::equilibrium::equilibrium;
use hpa_core::dosing::{DoseEvent, DoseModel, Regimen};
use hpa_core::model::circadian::DAY_MIN;
use hpa_core::patient::{Patient, Preset};
use hpa_core::plant::simulate::{Method, Plant, PlantState, Trajectory, sample_grid, simulate};

use super::patient_args::PatientArgs;
use crate::io::doses::read_doses_file;
use crate::io::output::{check_output_path, write_atomic};
use crate::io::table::trajectory_csv;
use crate::plot::figures::{RunView, doses_of, run_figure};
use crate::plot::style::Case;
use crate::plot::{Format, render};

/// Longest simulation accepted [days].
pub const MAX_DAYS: u32 = 730;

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
    #[arg(long, default_value_t = 6)]
    pub days: u32,
    /// How a dose enters the model: bolus (instant rise kappa·D) or oral (gut absorption).
    #[arg(long, default_value = "bolus", value_parser = parse_dose_model)]
    pub dose_model: DoseModel,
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
        default_value_t = 1.0,
        value_name = "M",
        allow_negative_numbers = true
    )]
    pub sample_min: f64,
    /// Integration method: dopri5 (ode45-class, default), dop853, or kvaerno745 (alias stiff, for stiff parameter sets).
    #[arg(long, default_value = "dopri5", value_parser = parse_method)]
    pub method: Method,
    /// Output CSV file (stdout without it).
    #[arg(long, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
    /// Also draw the run (doses, CRH, ACTH, cortisol) to a figure; the format follows the
    /// extension (.svg or .png).
    #[arg(long, value_name = "FILE.{svg,png}")]
    pub plot: Option<PathBuf>,
}

pub fn parse_dose_model(s: &str) -> Result<DoseModel, String> {
    s.parse().map_err(|e: hpa_core::HpaError| e.to_string())
}

fn parse_method(s: &str) -> Result<Method, String> {
    s.parse().map_err(|e: hpa_core::HpaError| e.to_string())
}

/// Check `--days` against 1..=`max_days`; the run's length [min].
pub fn check_days(days: u32, max_days: u32) -> Result<f64> {
    if days == 0 || days > max_days {
        bail!("--days {days}: expected a whole number of days from 1 to {max_days}");
    }
    Ok(f64::from(days) * DAY_MIN)
}

/// Parse `--initial`: `equilibrium` or three positive numbers.
pub fn initial_state(patient: &Patient, spec: &str) -> Result<PlantState> {
    if spec.trim() == "equilibrium" {
        return Ok(PlantState::new(equilibrium(patient)?.state));
    }
    let parts: Vec<&str> = spec.split(',').collect();
    if parts.len() != 3 {
        bail!("--initial `{spec}`: expected `equilibrium` or three numbers CRH,ACTH,cortisol");
    }
    let mut x = [0.0; 3];
    for (i, (p, name)) in parts.iter().zip(["CRH", "ACTH", "cortisol"]).enumerate() {
        let v: f64 = p
            .trim()
            .parse()
            .with_context(|| format!("--initial `{spec}`: {name} `{p}` is not a number"))?;
        if !v.is_finite() || v < 0.0 {
            bail!("--initial `{spec}`: {name} = {v}; expected a finite concentration >= 0");
        }
        x[i] = v;
    }
    Ok(PlantState::new(x))
}

/// The run `a` asks for, of `patient` (built from `a.patient` by the CLI), with the one-off
/// doses `extra` besides the regimen and the dose file.
pub fn trajectory(a: &Args, patient: &Patient, extra: &[DoseEvent]) -> Result<Trajectory> {
    let t_end = check_days(a.days, MAX_DAYS)?;
    let regimen = Regimen::parse(&a.regimen).context("--regimen")?;
    let mut events: Vec<DoseEvent> = regimen.events(a.days);
    if let Some(f) = &a.doses {
        events.extend(read_doses_file(f, a.days)?);
    }
    events.extend_from_slice(extra);
    let x0 = initial_state(patient, &a.initial)?;
    let mut plant = Plant::new(patient, a.dose_model);
    plant.options.method = a.method;
    sample_grid(t_end, a.sample_min).context("--sample-min")?;
    Ok(simulate(&plant, x0, &events, t_end, a.sample_min)?)
}

pub fn run(a: Args) -> Result<()> {
    let patient = a.patient.build()?;
    check_days(a.days, MAX_DAYS)?;
    if let Some(p) = &a.plot {
        Format::from_path(p)?;
        check_output_path(p, None).context("--plot")?;
    }
    if let Some(p) = &a.out {
        check_output_path(p, None).context("--out")?;
    }
    let tr = trajectory(&a, &patient, &[])?;
    // The figure is rendered before anything is written, so a failure writes nothing.
    let mut figure = None;
    if let Some(path) = &a.plot {
        let doses = doses_of(&tr);
        // The colours of the reproduction's cases where the run is one of them.
        let case = match (patient.preset, a.regimen.trim(), doses.is_empty()) {
            (Preset::Normal, _, true) => Case::Normal,
            (_, _, true) => Case::Untreated,
            (_, "hc20", _) if a.doses.is_none() => Case::Hc20,
            (_, "hc25", _) if a.doses.is_none() => Case::Hc25,
            _ => Case::Other,
        };
        let label = format!("{} patient", patient.preset.name());
        let run = RunView {
            case,
            label: &label,
            trajectory: &tr,
            reference: None,
            doses: &doses,
        };
        let subtitle = format!(
            "patient {}, regimen {}, {} days, dose model {} (kappa = {} µg/dL per mg)",
            patient.preset.name(),
            a.regimen,
            a.days,
            a.dose_model.name(),
            patient.dose.kappa
        );
        let fig = run_figure("hpa simulate", Some(subtitle), &run, true);
        figure = Some((path, render(&fig.into(), Format::from_path(path)?)?));
    }
    let csv = trajectory_csv(&tr, "circadian", &tr.circadian);
    match &a.out {
        Some(path) => write_atomic(path, csv.as_bytes())?,
        None => {
            use std::io::Write;
            std::io::stdout()
                .lock()
                .write_all(csv.as_bytes())
                .context("cannot write to stdout")?;
        }
    }
    if let Some((path, bytes)) = figure {
        write_atomic(path, &bytes)?;
    }
    Ok(())
}
