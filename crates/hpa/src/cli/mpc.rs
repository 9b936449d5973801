//! `hpa mpc`: a closed-loop dose recommendation by MPC; writes `trajectory.csv`, `doses.csv` and
//! `summary.json` into `--out DIR`, or prints `doses.csv` to stdout without `--out` (or with
//! `--out -`). Everything is computed before anything is written, and every file is written
//! atomically, so bad input leaves no output behind. `summary.json` records what ran: the hpa
//! version, every parameter, the parameter file's SHA-256, the dose model and the assay noise.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use hpa_core::formulation::Formulation;

use super::controller_args::{ControllerArgs, clocks};
use super::flags::{Sources, clap_parser, whole};
use super::patient_args::PatientArgs;
use crate::app::formulations::{FormulationsRequest, compare_formulations};
use crate::app::plan::{DEFAULT_DAYS, PlanRequest, PlanResult, plan};
use crate::app::pump_loop::{self, PumpLoopOutcome, PumpLoopRequest, SensorKind};
use crate::app::settings::{Bounds, ScenarioInput};
use crate::app::start::Start;
use crate::app::{Field, parse};
use crate::io::fit_json::read_fit;
use crate::io::output::{Plan, Staged, create_folder, keep_created, remove_created};
use crate::io::table::{band_csv, decisions_csv, trajectory_csv};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub patient: PatientArgs,
    #[command(flatten)]
    pub controller: ControllerArgs,
    /// Days to run from the untreated equilibrium (1–730).
    #[arg(long, default_value_t = DEFAULT_DAYS, value_parser = whole::<u32>, allow_negative_numbers = true)]
    pub days: u32,
    /// Measure cortisol only at these clock times HH:MM,… (default: every sample).
    #[arg(long, value_name = "HH:MM,…")]
    pub measure_times: Option<String>,
    /// Standard deviation of Gaussian assay noise [µg/dL] (default 0).
    #[arg(long, value_name = "SD", allow_negative_numbers = true)]
    pub noise_sd: Option<f64>,
    /// Seed of the assay noise and of the posterior draws (default 1).
    #[arg(long, value_name = "N", value_parser = whole::<u64>, allow_negative_numbers = true)]
    pub seed: Option<u64>,
    /// Start from the periodic steady state of this daily regimen (the patient's current one:
    /// hc20, hc25 or HH:MM=mg,…) instead of the untreated equilibrium, so day 1 is no loading day.
    #[arg(long, value_name = "SPEC", value_parser = clap_parser(start_regimen))]
    pub start_regimen: Option<Start>,
    /// fit.json of `hpa fit`: the clinical design plans over 100 posterior draws of the fitted
    /// parameters (its risk limit), and the schedule is evaluated on 200 fresh ones (seeded by
    /// --seed); writes band.csv and summary.json's `posterior`.
    #[arg(long, value_name = "DIR/fit.json")]
    pub posterior: Option<PathBuf>,
    /// Clinical, with a fit's posterior: the largest share of posterior draws with waking
    /// cortisol below 3 µg/dL [default: 0.10].
    #[arg(long, value_name = "P", allow_negative_numbers = true)]
    pub max_low_risk: Option<f64>,
    /// Output folder (created; trajectory.csv, doses.csv, summary.json). Absent or `-`: print
    /// doses.csv to stdout and write no files.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Also draw the run (doses, CRH, ACTH, cortisol with the reference) to a figure; the format
    /// follows the extension (.svg or .png).
    #[arg(long, value_name = "FILE.{svg,png}")]
    pub plot: Option<PathBuf>,
    /// Plan within a formulation instead of running the closed loop: the daily plan of least
    /// clinical cost under the formulation's own rules (plenadren once on waking, efmody at
    /// bedtime and on waking, whole units; the pump's block rates at 0.1 mg/h) against the
    /// zone around --reference; prints its row (plan, daily dose, clinical measures) as CSV,
    /// or writes DIR/plan.csv with --out (docs/formulations.md).
    #[arg(
        long,
        value_name = "ir|plenadren|efmody|pump",
        value_parser = clap_parser(parse::formulation),
        conflicts_with_all = ["posterior", "start_regimen", "measure_times", "noise_sd", "max_low_risk"]
    )]
    pub formulation: Option<Formulation>,
    /// With --formulation pump: run the pump loop on a continuous sensor (interstitial: a
    /// microdialysis-like tissue cortisol sensor with lag, noise and dropouts); the pump
    /// corrects its programmed basal toward the zone each sample under --max-rate-mg-per-h and
    /// --window-max-mg, and falls back to the basal on missing, stale or implausible data. Needs
    /// --out DIR: writes plan.csv, pump_loop.csv (each sample) and pump_loop.json (the counts
    /// and the clinical measures beside the open-loop program).
    #[arg(long, value_name = "interstitial", requires = "formulation", value_parser = clap_parser(pump_loop::sensor_kind))]
    pub sensor: Option<SensorKind>,
    /// The sensor's sampling interval [min], a divisor of a day [default: 20].
    #[arg(
        long,
        value_name = "M",
        requires = "sensor",
        allow_negative_numbers = true
    )]
    pub sensor_min: Option<f64>,
    /// The sensor's lag behind plasma cortisol, a first-order time constant [min] [default: 15].
    #[arg(
        long,
        value_name = "M",
        requires = "sensor",
        allow_negative_numbers = true
    )]
    pub sensor_lag_min: Option<f64>,
    /// The sensor's multiplicative noise, a coefficient of variation [default: 0.10].
    #[arg(
        long,
        value_name = "CV",
        requires = "sensor",
        allow_negative_numbers = true
    )]
    pub sensor_noise_cv: Option<f64>,
    /// The probability that a sensor sample is lost [default: 0.05].
    #[arg(
        long,
        value_name = "P",
        requires = "sensor",
        allow_negative_numbers = true
    )]
    pub sensor_dropout: Option<f64>,
    /// Windows without sensor data: HH:MM-HH:MM (every day) or D@HH:MM-HH:MM (day D), comma-
    /// separated.
    #[arg(long, value_name = "SPEC,…", requires = "sensor")]
    pub sensor_outage: Option<String>,
    /// The pump's highest rate [mg/h], on its 0.1 mg/h resolution [default: 3].
    #[arg(
        long,
        value_name = "MG_PER_H",
        requires = "sensor",
        allow_negative_numbers = true
    )]
    pub max_rate_mg_per_h: Option<f64>,
    /// The length of the pump's rolling window [h] [default: 24].
    #[arg(
        long,
        value_name = "H",
        requires = "sensor",
        allow_negative_numbers = true
    )]
    pub window_h: Option<f64>,
    /// The most the pump delivers in any rolling window [mg] [default: 30].
    #[arg(
        long,
        value_name = "MG",
        requires = "sensor",
        allow_negative_numbers = true
    )]
    pub window_max_mg: Option<f64>,
    /// A reading older than this is stale and the pump runs its basal [min] [default: 45].
    #[arg(
        long,
        value_name = "M",
        requires = "sensor",
        allow_negative_numbers = true
    )]
    pub stale_min: Option<f64>,
    /// The pump's programmed basal for the loop: CSV with header `start,end,mg_per_h` (HH:MM,
    /// an end of 24:00 allowed) [default: the planned program].
    #[arg(long, value_name = "FILE.csv", requires = "sensor")]
    pub rates: Option<PathBuf>,
}

/// `--start-regimen SPEC` as a start.
fn start_regimen(text: &str) -> crate::app::Result<Start> {
    parse::regimen_of(Field::StartRegimen, text).map(Start::Regimen)
}

impl Args {
    fn sources(&self) -> Sources {
        self.patient
            .sources()
            .file(Field::Reference, self.controller.reference_file())
            .file(Field::Posterior, self.posterior.as_deref())
            .file(Field::Rates, self.rates.as_deref())
    }

    /// The request these flags make (reading the parameter, reference and fit files).
    pub fn request(&self) -> Result<PlanRequest> {
        let mut req = PlanRequest::new(self.patient.spec()?, self.controller.reference()?);
        req.controller = self.controller.input()?;
        req.controller.clinical.max_low_risk = self.max_low_risk;
        req.scenario = ScenarioInput {
            measure_times_min: clocks(Field::MeasureTimes, &self.measure_times)?,
            noise_sd_ug_dl: self.noise_sd,
            seed: self.seed,
        };
        req.days = self.days;
        req.start = self.start_regimen.clone().unwrap_or_default();
        req.posterior = self.posterior.as_deref().map(read_fit).transpose()?;
        Ok(req)
    }
}

/// The files of a run written into `--out DIR`.
pub const OUT_FILES: [&str; 3] = ["trajectory.csv", "doses.csv", "summary.json"];

fn check_out(out: &Path) -> Result<()> {
    if let Ok(meta) = std::fs::symlink_metadata(out)
        && !meta.is_dir()
    {
        bail!(
            "--out {}: exists and is not a folder (hpa writes into a real folder, not through a \
             link); choose another --out",
            out.display()
        );
    }
    Ok(())
}

/// The files `hpa mpc` reads and writes.
fn output_plan(a: &Args, out: Option<&Path>) -> Plan {
    let mut plan = Plan::new();
    if let Some(p) = &a.patient.params {
        plan.input("--params", p);
    }
    if let Some(reference) = a.controller.reference_file() {
        plan.input("--reference", reference);
    }
    if let Some(out) = out {
        let names: &[&str] = if a.sensor.is_some() {
            &PUMP_LOOP_FILES
        } else {
            &OUT_FILES
        };
        for name in names {
            plan.output(&format!("--out {}", out.display()), &out.join(name));
        }
    }
    if let Some(p) = &a.posterior {
        plan.input("--posterior", p);
        if let Some(out) = out {
            plan.output(&format!("--out {}", out.display()), &out.join("band.csv"));
        }
    }
    if let Some(p) = &a.plot {
        plan.output("--plot", p);
    }
    if let Some(p) = &a.rates {
        plan.input("--rates", p);
    }
    plan
}

pub fn run(a: Args) -> Result<()> {
    let out = a.out.as_deref().filter(|o| *o != Path::new("-"));
    if let Some(out) = out {
        check_out(out)?;
    }
    output_plan(&a, out).check(out)?;
    if let Some(p) = &a.plot {
        crate::plot::Format::from_path(p)?;
    }
    if let Some(f) = a.formulation {
        if a.sensor.is_some() {
            return run_pump_loop(&a, f, out);
        }
        if a.seed.is_some() {
            bail!("--seed: with --formulation only the pump loop (--sensor) draws noise");
        }
        return run_formulation(&a, f, out);
    }
    let req = a.request()?;
    let r = plan(&req, &Bounds::default()).map_err(|e| a.sources().error(e))?;
    // The figure is rendered before anything is written, so a failure leaves no output folder.
    let figure = match &a.plot {
        Some(path) => Some((path, figure(&a, &r, path)?)),
        None => None,
    };
    let mut staged = Staged::new();
    match out {
        Some(out) => {
            let created = create_folder(out).with_context(|| format!("--out {}", out.display()))?;
            let written =
                stage_files(&mut staged, out, &req, &r, figure).and_then(|()| staged.commit());
            match &written {
                Ok(()) => keep_created(&created),
                Err(_) => remove_created(&created),
            }
            written?;
        }
        None => {
            staged.add(
                Path::new("-"),
                decisions_csv(&r.run.decisions, r.shown()).as_bytes(),
            )?;
            if let Some((path, bytes)) = figure {
                staged.add(path, &bytes)?;
            }
            staged.commit()?;
        }
    }
    for n in r.run.notes() {
        crate::note!("hpa: note: {n}");
    }
    Ok(())
}

/// trajectory.csv, doses.csv, summary.json (and band.csv, the figure) staged in `out`.
fn stage_files(
    staged: &mut Staged,
    out: &Path,
    req: &PlanRequest,
    r: &PlanResult,
    figure: Option<(&PathBuf, Vec<u8>)>,
) -> Result<()> {
    let shown = r.shown();
    let tr = trajectory_csv(
        &r.run.trajectory,
        "reference",
        &r.run.reference_ug_dl,
        Some(shown),
    );
    staged.add(&out.join(OUT_FILES[0]), tr.as_bytes())?;
    staged.add(
        &out.join(OUT_FILES[1]),
        decisions_csv(&r.run.decisions, shown).as_bytes(),
    )?;
    let summary = serde_json::to_string_pretty(&r.summary(req))? + "\n";
    staged.add(&out.join(OUT_FILES[2]), summary.as_bytes())?;
    if let Some(ev) = &r.posterior {
        staged.add(&out.join("band.csv"), band_csv(&ev.evaluation).as_bytes())?;
    }
    if let Some((path, bytes)) = figure {
        staged.add(path, &bytes)?;
    }
    Ok(())
}

/// The run drawn, with the posterior band when there is one.
fn figure(a: &Args, r: &PlanResult, path: &Path) -> Result<Vec<u8>> {
    let mut fig =
        crate::plot::figures::closed_loop_figure(&r.run, &r.patient, &a.controller.reference);
    if let Some(ev) = &r.posterior {
        crate::plot::figures::add_cortisol_band(
            &mut fig,
            &ev.evaluation.t_min,
            &ev.evaluation.p05,
            &ev.evaluation.p95,
        );
    }
    crate::plot::render(&fig.into(), crate::plot::Format::from_path(path)?)
}

/// `--formulation`: the formulation's clinical plan, its row as CSV (and the figure).
fn run_formulation(a: &Args, f: Formulation, out: Option<&Path>) -> Result<()> {
    let mut req = FormulationsRequest::new(a.patient.spec()?, vec![f]);
    req.reference = super::controller_args::reference_arg(&a.controller.reference)?;
    let r = compare_formulations(&req).map_err(|e| a.sources().error(e))?;
    let figure = match &a.plot {
        Some(path) => {
            let fig = crate::plot::figures::formulations_figure(None, &r);
            Some((
                path,
                crate::plot::render(&fig.into(), crate::plot::Format::from_path(path)?)?,
            ))
        }
        None => None,
    };
    let table = crate::io::table::formulations_csv(&r);
    let mut staged = Staged::new();
    let created = match out {
        Some(dir) => {
            let created = create_folder(dir).with_context(|| format!("--out {}", dir.display()))?;
            staged.add(&dir.join("plan.csv"), table.as_bytes())?;
            Some(created)
        }
        None => {
            staged.add(Path::new("-"), table.as_bytes())?;
            None
        }
    };
    if let Some((path, bytes)) = figure {
        staged.add(path, &bytes)?;
    }
    let written = staged.commit();
    if let Some(c) = &created {
        match &written {
            Ok(()) => keep_created(c),
            Err(_) => remove_created(c),
        }
    }
    written
}

/// The files of `--sensor` written into `--out DIR`.
pub const PUMP_LOOP_FILES: [&str; 3] = ["plan.csv", "pump_loop.csv", "pump_loop.json"];

impl Args {
    /// The pump loop request these flags make (reading the rates file).
    fn pump_loop_request(&self, f: Formulation) -> Result<PumpLoopRequest> {
        let err = |e| self.sources().error(e);
        let mut plan = FormulationsRequest::new(self.patient.spec()?, vec![Formulation::Pump]);
        plan.reference = super::controller_args::reference_arg(&self.controller.reference)?;
        let mut req = PumpLoopRequest::new(plan);
        req.formulation = f;
        req.days = self.days;
        let s = &mut req.sensor;
        s.sample_min = self.sensor_min.unwrap_or(s.sample_min);
        s.lag_min = self.sensor_lag_min.unwrap_or(s.lag_min);
        s.noise_cv = self.sensor_noise_cv.unwrap_or(s.noise_cv);
        s.dropout_p = self.sensor_dropout.unwrap_or(s.dropout_p);
        s.seed = self.seed.unwrap_or(s.seed);
        if let Some(o) = &self.sensor_outage {
            s.outages = pump_loop::outages(o).map_err(err)?;
        }
        let l = &mut req.limits;
        l.max_rate_mg_per_h = self.max_rate_mg_per_h.unwrap_or(l.max_rate_mg_per_h);
        l.window_max_mg = self.window_max_mg.unwrap_or(l.window_max_mg);
        l.stale_min = self.stale_min.unwrap_or(l.stale_min);
        req.window_h = self.window_h.unwrap_or(req.window_h);
        if let Some(f) = &self.rates {
            let blocks = crate::io::pump::read_rates_file(f)?;
            req.program = Some(crate::app::formulation::pump_program(blocks).map_err(err)?);
        }
        Ok(req)
    }
}

/// `--sensor`: the pump loop's plan row, samples and summary into `--out DIR`.
fn run_pump_loop(a: &Args, f: Formulation, out: Option<&Path>) -> Result<()> {
    let Some(dir) = out else {
        bail!(
            "--sensor: the pump loop writes {} into a folder; give --out DIR",
            PUMP_LOOP_FILES.join(", ")
        );
    };
    if a.plot.is_some() {
        bail!("--plot: not drawn for the pump loop (--sensor); leave it out");
    }
    let req = a.pump_loop_request(f)?;
    let r: PumpLoopOutcome = pump_loop::pump_loop(&req).map_err(|e| a.sources().error(e))?;
    let summary = serde_json::to_string_pretty(&r.record(&req))? + "\n";
    let files = [
        crate::io::table::formulations_csv(&r.plan),
        crate::io::table::pump_loop_csv(&r.run),
        summary,
    ];
    let mut staged = Staged::new();
    let created = create_folder(dir).with_context(|| format!("--out {}", dir.display()))?;
    let written = PUMP_LOOP_FILES
        .iter()
        .zip(&files)
        .try_for_each(|(name, text)| staged.add(&dir.join(name), text.as_bytes()))
        .and_then(|()| staged.commit());
    match &written {
        Ok(()) => keep_created(&created),
        Err(_) => remove_created(&created),
    }
    written?;
    for e in r
        .run
        .events
        .iter()
        .filter(|e| matches!(e, hpa_core::pump_loop::PumpLoopEvent::ProgramClipped { .. }))
    {
        crate::note!("hpa: note: {e}");
    }
    Ok(())
}
