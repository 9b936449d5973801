//! `hpa trial`: an in-silico trial — a virtual cohort drawn from a population, every patient run
//! under every policy — and `hpa trial merge`, which joins shards into the unsharded result.
//! The flags become an [`crate::app::trial::TrialRequest`]; see docs/trial.md.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use hpa_core::dosing::DoseModel;

use super::controller_args::reference_arg;
use super::flags::{Sources, clap_parser, cli_error, whole};
use crate::app::patient::{KineticsKind, parse_kinetics};
use crate::app::trial::{self as workflow, DEFAULT_DAYS, PopulationInput, TrialRequest};
use crate::app::{Field, parse};
use crate::io::population::read_population_file;

#[derive(clap::Args, Debug)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct Args {
    #[command(subcommand)]
    pub command: Option<Sub>,
    #[command(flatten)]
    pub run: RunArgs,
}

#[derive(clap::Subcommand, Debug)]
pub enum Sub {
    /// Join the output folders of shards 1/N … N/N into the unsharded result.
    Merge(MergeArgs),
}

#[derive(clap::Args, Debug)]
pub struct MergeArgs {
    /// Shard output folders (any order).
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// Output folder (must not exist, or be empty).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// primary, secondary, primary-hc, secondary-hc, or a FILE.toml (base, [median], [cv], [min], [max]).
    #[arg(long, required = true, value_name = "NAME|FILE.toml")]
    pub population: Option<String>,
    /// Number of virtual patients (≥ 1).
    #[arg(long, required = true, value_name = "N", value_parser = whole::<u64>, allow_negative_numbers = true)]
    pub patients: Option<u64>,
    /// Seed of the population: patient i is drawn from (seed, i) alone.
    #[arg(long, required = true, value_name = "S", value_parser = whole::<u64>, allow_negative_numbers = true)]
    pub seed: Option<u64>,
    /// hc20, hc25, regimen:HH:MM=mg,…, clinical (the clinical design from the standard 20
    /// mg/day, with its guideline limits), recommended, paper, plenadren:HH:MM=mg,…,
    /// efmody:HH:MM=mg,…, pump:FILE.csv (start,end,mg_per_h), pump:standard or
    /// clinical:ir|plenadren|efmody|pump (a formulation's plan; docs/trial.md) (repeatable, in
    /// output order).
    #[arg(long = "policy", required = true, value_name = "P")]
    pub policies: Vec<String>,
    /// The policy every other one is compared with, patient by patient (default: the first).
    #[arg(long, value_name = "P")]
    pub baseline: Option<String>,
    /// Days simulated per patient.
    #[arg(long, default_value_t = DEFAULT_DAYS, value_parser = whole::<u32>, allow_negative_numbers = true)]
    pub days: u32,
    /// Cortisol goal: a constant in µg/dL, `sin`, `healthy`, or a CSV file `t_min,cortisol`.
    #[arg(
        long,
        default_value = "10",
        value_name = "R",
        allow_negative_numbers = true
    )]
    pub reference: String,
    /// bolus or oral; default: oral for the -hc populations, bolus for the paper's.
    #[arg(long, value_name = "bolus|oral", value_parser = clap_parser(parse::dose_model))]
    pub dose_model: Option<DoseModel>,
    /// Cortisol kinetics of a built-in population's patients: linear, or binding (CBG and
    /// albumin); default: binding for the -hc populations, linear for the paper's.
    #[arg(long, value_name = "linear|binding", value_parser = clap_parser(parse_kinetics))]
    pub kinetics: Option<KineticsKind>,
    /// Largest single dose [mg] (MPC limit; checked for every policy).
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    pub max_dose_mg: Option<f64>,
    /// Largest daily total [mg] (MPC limit; checked for every policy).
    #[arg(long, value_name = "Y", allow_negative_numbers = true)]
    pub daily_max_mg: Option<f64>,
    /// Dose step [mg] (MPC quantization; the MPC policies' doses are checked against it).
    #[arg(long, value_name = "Q", allow_negative_numbers = true)]
    pub dose_step_mg: Option<f64>,
    /// Dosing opportunities of the MPC policies.
    #[arg(long, value_name = "HH:MM,…")]
    pub dose_times: Option<String>,
    /// Clock times at which cortisol is sampled every day (writes samples.csv).
    #[arg(long, value_name = "HH:MM,…")]
    pub sample_clock: Option<String>,
    /// What the controller policies know of each patient: oracle (its true parameters),
    /// population (the typical patient) or fitted (a fit of a day curve, as `hpa fit`).
    #[arg(
        long,
        default_value = "fitted",
        value_name = "oracle|population|fitted"
    )]
    pub information: String,
    /// What the controller policies measure during the run: none (the plan is followed),
    /// hourly (noise-free cortisol at every sample) or day-curve-every N (fitted: a new day
    /// curve at the --day-curve times, assay and limit on days N, 2N, …, read as `hpa next`
    /// reads measurements); default hourly under oracle, else none.
    #[arg(long, num_args = 1..=2, value_name = "none|hourly|day-curve-every N")]
    pub measure: Option<Vec<String>>,
    /// The regimen of the week before the day curve (fitted): hc20, hc25 or regimen:HH:MM=mg,….
    #[arg(long, default_value = workflow::DEFAULT_START_REGIMEN, value_name = "R")]
    pub start_regimen: String,
    /// Day-curve sample times on day 7, each before a dose at that time (fitted); default
    /// 08:00,09:00,10:00,12:00,14:00,16:00,20:00.
    #[arg(long, value_name = "HH:MM,…")]
    pub day_curve: Option<String>,
    /// Proportional error of the day curve's assay (fitted).
    #[arg(long, default_value_t = hpa_core::day_curve::DEFAULT_ASSAY_CV, value_name = "CV", allow_negative_numbers = true)]
    pub assay_cv: f64,
    /// The assay's lower limit of quantification [nmol/L] (fitted): values below it are censored.
    #[arg(long, default_value_t = hpa_core::day_curve::DEFAULT_LOQ_NMOL_L, value_name = "L", allow_negative_numbers = true)]
    pub assay_loq_nmol_l: f64,
    /// The `clinical` policy keeps this risk limit over 100 draws of each patient's fitted
    /// posterior (fitted): the largest share of draws with waking cortisol below 3 µg/dL, as
    /// `hpa mpc` does with a fit's posterior. Off by default (each draw costs simulations).
    #[arg(long, value_name = "R", allow_negative_numbers = true)]
    pub max_low_risk: Option<f64>,
    /// Worker threads (default: the machine's cores).
    #[arg(long, value_name = "T", value_parser = whole::<usize>, allow_negative_numbers = true)]
    pub threads: Option<usize>,
    /// Run only shard K of N (patients split into N contiguous blocks).
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    /// Output folder (must not exist, or be empty).
    #[arg(long, required = true, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// Sorted clock times `HH:MM,…` of `field`, none twice.
fn sorted_clocks(field: Field, text: &Option<String>) -> Result<Option<Vec<f64>>> {
    text.as_deref()
        .map(|t| parse::sorted_clock_list(field, &parse::comma_list(t)))
        .transpose()
        .map_err(cli_error)
}

/// `--population`: a built-in name, or a TOML file.
fn population(spec: &str) -> Result<PopulationInput> {
    let path = Path::new(spec);
    let builtin = hpa_core::population::Population::BUILTIN.contains(&spec);
    if !builtin && (path.extension().is_some_and(|e| e == "toml") || path.is_file()) {
        let (population, sha256) = read_population_file(path)?;
        return Ok(PopulationInput::Given {
            population: Box::new(population),
            sha256: Some(sha256),
        });
    }
    Ok(PopulationInput::Builtin(spec.to_string()))
}

impl RunArgs {
    fn sources(&self) -> Sources {
        let reference = super::controller_args::reference_file(&self.reference);
        Sources::default().file(Field::Reference, reference)
    }

    /// The request these flags make (reading the population and reference files).
    pub fn request(&self) -> Result<TrialRequest> {
        let err = |e| self.sources().error(e);
        let mut req = TrialRequest::new(
            population(self.population.as_deref().unwrap_or_default())?,
            self.patients.context("--patients is required")?,
            self.seed.context("--seed is required")?,
            self.policies.clone(),
        );
        req.days = self.days;
        req.reference = reference_arg(&self.reference)?;
        req.dose_model = self.dose_model;
        req.kinetics = self.kinetics;
        req.max_dose_mg = self.max_dose_mg;
        req.daily_max_mg = self.daily_max_mg;
        req.dose_step_mg = self.dose_step_mg;
        req.dose_times_min = sorted_clocks(Field::DoseTimes, &self.dose_times)?;
        req.sample_clock_min = sorted_clocks(Field::SampleClock, &self.sample_clock)?;
        self.information_into(&mut req)?;
        if let Some(s) = &self.shard {
            req.shard = workflow::parse_shard(s).map_err(err)?;
        }
        req.threads = self.threads;
        req.baseline = self.baseline.clone();
        req.command_line = crate::trial::manifest::trial_command_line(std::env::args_os());
        Ok(req)
    }
}

impl RunArgs {
    /// The information flags into `req`.
    fn information_into(&self, req: &mut TrialRequest) -> Result<()> {
        req.information = workflow::parse_information(&self.information).map_err(cli_error)?;
        req.measure = self
            .measure
            .as_ref()
            .map(|words| workflow::parse_measure(&words.join(" ")))
            .transpose()
            .map_err(cli_error)?;
        req.start_regimen = self.start_regimen.clone();
        req.day_curve_min = sorted_clocks(Field::DayCurve, &self.day_curve)?;
        req.assay_cv = self.assay_cv;
        req.assay_loq_nmol_l = self.assay_loq_nmol_l;
        req.max_low_risk = self.max_low_risk;
        Ok(())
    }
}

pub fn run(a: Args) -> Result<()> {
    match a.command {
        Some(Sub::Merge(m)) => crate::trial::merge::merge(&m.dirs, &m.out),
        None => {
            let out = a.run.out.clone().context("--out is required")?;
            let req = a.run.request()?;
            workflow::run(&req, &out).map_err(|e| a.run.sources().spell(e))
        }
    }
}
