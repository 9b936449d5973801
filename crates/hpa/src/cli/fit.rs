//! `hpa fit`: the individual (MAP) patient from a dose history and measured cortisol. Writes
//! `patient.toml` (a `--params` file), `fit.json`, `fit.svg` and `fit.png` into `--out DIR`.
//! Everything is computed before anything is written, so bad input writes nothing.
//!
//! Exit status: 0 for a clean fit, [`EXIT_WARNINGS`] when the fit was written with warnings
//! (also printed on stderr), 1 for an error (nothing written), 2 for a usage error.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use hpa_core::dosing::DoseModel;

use super::flags::{Sources, clap_parser, whole};
use super::patient_args::PatientArgs;
use crate::app::fit::{DEFAULT_ASSAY_CV, DEFAULT_SEED, FitOutcome, FitRequest, MAX_DAYS, fit};
use crate::app::settings::Bounds;
use crate::app::{Field, parse};
use crate::io::doses::read_doses_file;
use crate::io::measurements::read_measurements_file;
use crate::io::output::{Plan, Staged, create_folder, keep_created, remove_created};
use crate::io::params::params_toml;
use crate::io::prior::read_prior_file;
use crate::plot::figures::{FitView, fit_figure};
use crate::plot::{Format, render};

/// Exit status of a fit written with warnings.
pub const EXIT_WARNINGS: u8 = 3;
/// The outcome "written with warnings" of a fit, carried to `main` as an error value so that the
/// exit status is [`EXIT_WARNINGS`] (the files are written and the warnings already printed).
#[derive(Debug)]
pub struct WrittenWithWarnings;

impl std::fmt::Display for WrittenWithWarnings {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("the fit was written with warnings")
    }
}

impl std::error::Error for WrittenWithWarnings {}

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub patient: PatientArgs,
    /// The regimen the patient was on: hc20, hc25, none or HH:MM=mg,… (every day of the history).
    #[arg(long, value_name = "SPEC")]
    pub regimen: Option<String>,
    /// Length of the history [days] from 00:00 of day 1 (default: up to the last measured day).
    #[arg(long, value_parser = whole::<u32>, allow_negative_numbers = true)]
    pub days: Option<u32>,
    /// CSV of one-off doses `day,time,dose_mg` (added to the regimen's).
    #[arg(long, value_name = "FILE.csv")]
    pub doses: Option<PathBuf>,
    /// CSV of measured cortisol `day,time,cortisol_ug_dl` or `day,time,cortisol_nmol_l` (serum
    /// total), `day,time,cortisol_free_nmol_l` (serum free) or `day,time,cortisol_saliva_nmol_l`
    /// (saliva); free and salivary cortisol need binding kinetics.
    #[arg(long, value_name = "FILE.csv")]
    pub measurements: PathBuf,
    /// How a dose enters the model: bolus or oral; default: oral for the -hc presets, bolus for
    /// the paper's.
    #[arg(long, value_name = "bolus|oral", value_parser = clap_parser(parse::dose_model))]
    pub dose_model: Option<DoseModel>,
    /// Free parameters, comma-separated names of the patient's table (default: w3,kappa; oral:
    /// w3,kappa,ka).
    #[arg(long, value_name = "NAME,…")]
    pub fit: Option<String>,
    /// Coefficient of variation of the assay (proportional error), e.g. 0.1 for 10 %.
    #[arg(
        long,
        default_value_t = DEFAULT_ASSAY_CV,
        value_name = "CV",
        allow_negative_numbers = true
    )]
    pub assay_cv: f64,
    /// TOML file of priors: a table per parameter with any of median, cv, lower, upper.
    #[arg(long, value_name = "FILE.toml")]
    pub prior: Option<PathBuf>,
    /// State at 00:00 of day 1: `equilibrium` (untreated, of each candidate patient) or
    /// CRH,ACTH,cortisol.
    #[arg(
        long,
        default_value = "equilibrium",
        value_name = "equilibrium|X1,X2,X3"
    )]
    pub initial: String,
    /// Seed of the posterior draws behind the band.
    #[arg(long, default_value_t = DEFAULT_SEED, value_parser = whole::<u64>, allow_negative_numbers = true)]
    pub seed: u64,
    /// Output folder (created): patient.toml, fit.json, fit.svg, fit.png.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

impl Args {
    fn sources(&self) -> Sources {
        self.patient
            .sources()
            .file(Field::Measurements, Some(&self.measurements))
            .file(Field::Doses, self.doses.as_deref())
            .file(Field::Prior, self.prior.as_deref())
    }

    /// The request these flags make (reading the measurement, dose and prior files).
    pub fn request(&self) -> Result<FitRequest> {
        let err = |e| self.sources().error(e);
        let measured = read_measurements_file(&self.measurements, MAX_DAYS)?;
        let mut req = FitRequest::new(self.patient.spec()?, measured);
        req.regimen = self
            .regimen
            .as_deref()
            .map(parse::regimen)
            .transpose()
            .map_err(err)?;
        if let Some(f) = &self.doses {
            req.doses = read_doses_file(f)?;
        }
        req.days = self.days;
        req.dose_model = self.dose_model;
        req.fit = self.fit.as_deref().map(free_names).transpose()?;
        req.assay_cv = self.assay_cv;
        if let Some(f) = &self.prior {
            req.prior = read_prior_file(f)?;
        }
        req.initial = parse::initial(&self.initial).map_err(err)?;
        req.seed = self.seed;
        req.curves = true;
        Ok(req)
    }
}

/// `--fit w3,kappa` as names.
fn free_names(text: &str) -> Result<Vec<String>> {
    let names: Vec<String> = text.split(',').map(|n| n.trim().to_string()).collect();
    if names.iter().any(String::is_empty) {
        bail!("--fit `{text}`: expected comma-separated parameter names, e.g. w3,kappa");
    }
    Ok(names)
}

fn check_out(out: &Path) -> Result<()> {
    if out.exists() && !out.is_dir() {
        bail!("--out {}: exists and is not a folder", out.display());
    }
    Ok(())
}

/// The files `hpa fit` writes into `--out DIR`.
pub const OUT_FILES: [&str; 4] = ["patient.toml", "fit.json", "fit.svg", "fit.png"];

/// The files `hpa fit` reads and writes (an output may never replace an input).
fn output_plan(a: &Args) -> Plan {
    let mut plan = Plan::new();
    plan.input("--measurements", &a.measurements);
    for (flag, p) in [
        ("--params", &a.patient.params),
        ("--doses", &a.doses),
        ("--prior", &a.prior),
    ] {
        if let Some(p) = p {
            plan.input(flag, p);
        }
    }
    for name in OUT_FILES {
        plan.output(&format!("--out {}", a.out.display()), &a.out.join(name));
    }
    plan
}

/// Run a fit; `Ok(true)` when it was written with warnings.
pub fn run(a: Args) -> Result<bool> {
    check_out(&a.out)?;
    output_plan(&a).check(Some(&a.out))?;
    let req = a.request()?;
    let r = fit(&req, &Bounds::default()).map_err(|e| a.sources().error(e))?;
    let files = files(&a, &r)?;
    let created = create_folder(&a.out).with_context(|| format!("--out {}", a.out.display()))?;
    let written = (|| -> Result<()> {
        let mut staged = Staged::new();
        for (name, bytes) in OUT_FILES.iter().zip(&files) {
            staged.add(&a.out.join(name), bytes)?;
        }
        staged.commit()
    })();
    match &written {
        Ok(()) => keep_created(&created),
        Err(_) => remove_created(&created),
    }
    written?;
    for w in &r.result.warnings {
        crate::note!("hpa: warning: {w}");
    }
    Ok(!r.result.warnings.is_empty())
}

/// patient.toml, fit.json, fit.svg and fit.png, in [`OUT_FILES`]' order.
fn files(a: &Args, r: &FitOutcome) -> Result<[Vec<u8>; 4]> {
    let problem = &r.problem;
    let comment = format!(
        "hpa fit: patient {} ({}), fitted {} to {} measurements of {}\n\
         use as: --patient {} --params patient.toml",
        problem.patient.preset.name(),
        problem.dose_model.name(),
        r.free_names().join(", "),
        r.result.residuals.len(),
        a.measurements.display(),
        problem.patient.preset.name(),
    );
    let toml_text = params_toml(&r.fitted_params(), &comment);
    let json_text = serde_json::to_string_pretty(&r.json())? + "\n";
    let fig = crate::plot::Figure::from(figure(r)?);
    Ok([
        toml_text.into_bytes(),
        json_text.into_bytes(),
        render(&fig, Format::Svg)?,
        render(&fig, Format::Png)?,
    ])
}

/// The measured values, the fitted and population predictions and the 90 % band.
fn figure(r: &FitOutcome) -> Result<crate::plot::stack::StackFigure> {
    let curves = r
        .curves
        .as_ref()
        .context("the fit's curves were not computed")?;
    let problem = &r.problem;
    let measured: Vec<(f64, f64)> = r
        .measured_as_total()
        .map_err(super::flags::cli_error)?
        .iter()
        .map(|m| (m.t_min, m.cortisol_ug_dl))
        .collect();
    let view = FitView {
        t_min: &curves.t_min,
        fitted: &curves.fitted,
        band: (&curves.p05, &curves.p95),
        population: &curves.population,
        measured: &measured,
    };
    let estimates: Vec<String> = r
        .result
        .estimates
        .iter()
        .map(|e| format!("{} = {:.4}", e.prior.name, e.estimate))
        .collect();
    let subtitle = format!(
        "patient {}, {} doses, {} days; fitted {}; RMSE {:.2} µg/dL (unfitted {:.2}); assay cv {:.0} %",
        problem.patient.preset.name(),
        problem.dose_model.name(),
        r.days,
        estimates.join(", "),
        r.result.rmse_ug_dl,
        r.result.population_rmse_ug_dl,
        100.0 * problem.assay_cv
    );
    Ok(fit_figure(
        "hpa fit: measured and predicted cortisol",
        Some(subtitle),
        &view,
    ))
}
