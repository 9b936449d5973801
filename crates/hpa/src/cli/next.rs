//! `hpa next`: the controller at the bedside. Steps the MPC through the doses a patient took and
//! the cortisol measured, then prints the recommended doses of the next days as CSV
//! `day,clock,dose_mg` (stdout, or `--out FILE` written atomically).

use std::path::{Path, PathBuf};

use anyhow::Result;

use super::controller_args::ControllerArgs;
use super::flags::{Sources, whole};
use super::patient_args::PatientArgs;
use crate::app::next::{DEFAULT_DAYS, MAX_HISTORY, NextRequest, next};
use crate::app::settings::Bounds;
use crate::app::{Field, parse};
use crate::io::doses::read_doses_file;
use crate::io::measurements::read_measurements_file;
use crate::io::output::{Plan, Staged};
use crate::io::table::decisions_csv;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub patient: PatientArgs,
    #[command(flatten)]
    pub controller: ControllerArgs,
    /// Doses taken: CSV `day,time,dose_mg` (or `day,clock,dose_mg`, the doses.csv of `hpa mpc`);
    /// day 1 is the first day of the history.
    #[arg(long, value_name = "FILE.csv")]
    pub doses: Option<PathBuf>,
    /// Cortisol measured: CSV `day,time,cortisol_ug_dl` or `day,time,cortisol_nmol_l` (serum
    /// total), `cortisol_free_nmol_l` or `cortisol_saliva_nmol_l` (need binding kinetics).
    #[arg(long, value_name = "FILE.csv")]
    pub measurements: Option<PathBuf>,
    /// Now, as DAY,HH:MM (default: the last measurement or dose).
    #[arg(long, value_name = "DAY,HH:MM")]
    pub now: Option<String>,
    /// Days of recommendations from now (1–30).
    #[arg(long, default_value_t = DEFAULT_DAYS, value_parser = whole::<u32>, allow_negative_numbers = true)]
    pub days: u32,
    /// Output CSV file (standard output without it, or with `-`).
    #[arg(long, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
}

impl Args {
    fn sources(&self) -> Sources {
        self.patient
            .sources()
            .file(Field::Doses, self.doses.as_deref())
            .file(Field::Measurements, self.measurements.as_deref())
            .file(Field::Reference, self.controller.reference_file())
    }

    /// The request these flags make (reading the history's files).
    pub fn request(&self) -> Result<NextRequest> {
        let err = |e| self.sources().error(e);
        let mut req = NextRequest::new(self.patient.spec()?, self.controller.reference()?);
        req.controller = self.controller.input()?;
        if let Some(f) = &self.doses {
            req.doses = read_doses_file(f)?;
        }
        if let Some(f) = &self.measurements {
            req.measurements = read_measurements_file(f, MAX_HISTORY)?;
        }
        req.now_t_min = self
            .now
            .as_deref()
            .map(|t| parse::day_clock(Field::Now, t, MAX_HISTORY))
            .transpose()
            .map_err(err)?;
        req.days = self.days;
        Ok(req)
    }
}

pub fn run(a: Args) -> Result<()> {
    output_plan(&a).check(None)?;
    let req = a.request()?;
    let r = next(&req, &Bounds::default()).map_err(|e| a.sources().error(e))?;
    let csv = decisions_csv(&r.doses, r.shown());
    let mut staged = Staged::new();
    staged.add(a.out.as_deref().unwrap_or(Path::new("-")), csv.as_bytes())?;
    staged.commit()?;
    for e in &r.events {
        crate::note!("hpa: note: {e}");
    }
    Ok(())
}

/// The files `hpa next` reads and writes.
fn output_plan(a: &Args) -> Plan {
    let mut plan = Plan::new();
    if let Some(p) = &a.patient.params {
        plan.input("--params", p);
    }
    if let Some(p) = &a.doses {
        plan.input("--doses", p);
    }
    if let Some(p) = &a.measurements {
        plan.input("--measurements", p);
    }
    if let Some(reference) = a.controller.reference_file() {
        plan.input("--reference", reference);
    }
    if let Some(p) = &a.out {
        plan.output("--out", p);
    }
    plan
}
