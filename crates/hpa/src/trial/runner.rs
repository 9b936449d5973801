//! The parallel runner: patients in chunks, each chunk computed on a rayon pool and written in
//! patient order, so the files are the same for any thread count and memory does not grow with
//! the number of patients (beyond the summary's 64 bytes per patient and policy).

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use anyhow::{Context, Result};
use hpa_core::day_curve::{fit_day_curve, posterior_draws};
use hpa_core::fit::prior::default_free_for;
use hpa_core::patient::Patient;
use hpa_core::trial::{
    Knowledge, PatientRun, Policy, RunCurves, TrialSetup, run_patient_knowing, trial_sim_options,
    untreated_state,
};
use rayon::prelude::*;

use super::aggregate::{Aggregate, RowMetrics, profile_clocks};
use super::files::{FileDigest, PatientResult, TrialFiles, write_profile_counts};
use super::manifest::Manifest;
use super::metrics::values;
use super::progress::Progress;
use super::{Information, TrialSpec};

/// Patients per chunk: the unit of parallel work between two ordered writes.
pub const CHUNK: u64 = 256;

/// The shared run settings of a spec.
pub fn setup(spec: &TrialSpec) -> TrialSetup {
    TrialSetup {
        days: spec.days,
        reference: spec.reference.clone(),
        dose_model: spec.dose_model,
        limits: spec.limits,
        sample_clock_min: spec.sample_clock_min.clone().unwrap_or_default(),
        profile_clock_min: profile_clocks(),
        sim: trial_sim_options(),
        clinical: Default::default(),
    }
}

/// The names of the parameters fitted to each patient's day curve (`fitted` only): the fit's
/// default free parameters for the population's kinetics and the trial's dose model.
pub fn fit_parameters(spec: &TrialSpec) -> Vec<String> {
    match spec.information {
        Information::Fitted { .. } => default_free_for(&spec.population.kinetics, spec.dose_model)
            .into_iter()
            .map(String::from)
            .collect(),
        _ => vec![],
    }
}

/// What the controllers of one trial share: the population's typical patient (the design of
/// `population`, the prior of `fitted`).
pub struct Arms {
    typical: Option<Patient>,
    any_controller: bool,
}

impl Arms {
    pub fn of(spec: &TrialSpec) -> Result<Self> {
        let typical = match spec.information {
            Information::Oracle => None,
            _ => Some(
                spec.population
                    .typical()
                    .context("the population's typical patient")?,
            ),
        };
        let any_controller = spec.policies.iter().any(|p| designed(&p.policy));
        Ok(Arms {
            typical,
            any_controller,
        })
    }
}

/// Whether `policy` is designed on a model of the patient (a controller, a formulation's
/// clinical plan), and so depends on what the arm knows.
fn designed(policy: &Policy) -> bool {
    match policy {
        Policy::Mpc(_) => true,
        Policy::Formulation(d) => d.is_designed(),
        Policy::Regimen(_) | Policy::Stepped(_) => false,
    }
}

/// What the controllers of a patient are designed on, when not the patient itself.
struct Designed {
    patient: Patient,
    /// Draws of the fit's posterior the `clinical` policy keeps its risk limit over.
    draws: Option<Vec<Patient>>,
}

impl Designed {
    fn on(patient: Patient) -> Self {
        Designed {
            patient,
            draws: None,
        }
    }
}

/// What the controllers of `patient` (number `number`) are designed on, and the fitted values
/// when it is a fit; a failed fit is the message of every controller run.
fn design_of(
    spec: &TrialSpec,
    arms: &Arms,
    patient: &Patient,
    number: u64,
) -> (Result<Option<Designed>, String>, Option<Vec<f64>>) {
    let (typical, plan, risk) = match (&spec.information, &arms.typical) {
        _ if !arms.any_controller => return (Ok(None), None),
        (Information::Oracle, _) | (_, None) => return (Ok(None), None),
        (Information::Population, Some(t)) => return (Ok(Some(Designed::on(t.clone()))), None),
        (
            Information::Fitted {
                plan,
                posterior_risk,
                ..
            },
            Some(t),
        ) => (t, plan, posterior_risk),
    };
    let fit = catch_unwind(AssertUnwindSafe(|| {
        fit_day_curve(
            patient,
            typical,
            spec.dose_model,
            plan,
            (spec.seed, number),
            trial_sim_options(),
        )
    }));
    match fit {
        Ok(Ok(f)) => {
            let values = f.estimates.iter().map(|e| e.estimate).collect();
            let draws = match risk {
                Some(r) => match posterior_draws(&f, r.draws, (spec.seed, number)) {
                    Ok(d) => Some(d),
                    Err(e) => return (Err(format!("posterior draws: {e}")), Some(values)),
                },
                None => None,
            };
            let designed = Designed {
                patient: f.patient,
                draws,
            };
            (Ok(Some(designed)), Some(values))
        }
        Ok(Err(e)) => (Err(format!("fit: {e}")), None),
        Err(panic) => (
            Err(format!("fit: internal error: {}", panic_text(&panic))),
            None,
        ),
    }
}

/// One patient under every policy; failures (and panics) become messages.
pub fn run_one(spec: &TrialSpec, arms: &Arms, number: u64, setup: &TrialSetup) -> PatientResult {
    let policies = &spec.policies;
    let (patient, drawn) = match spec.population.draw(spec.seed, number) {
        Ok((p, d)) => (p, d),
        Err(e) => {
            let why = e.to_string();
            return PatientResult {
                number,
                drawn: Err(why.clone()),
                runs: policies.iter().map(|_| Err(why.clone())).collect(),
                fitted: None,
            };
        }
    };
    let fail_all = |why: String| PatientResult {
        number,
        drawn: Ok(drawn.clone()),
        runs: policies.iter().map(|_| Err(why.clone())).collect(),
        fitted: None,
    };
    let x0 = match catch_unwind(AssertUnwindSafe(|| untreated_state(&patient))) {
        Ok(Ok(x0)) => x0,
        Ok(Err(e)) => return fail_all(e.to_string()),
        Err(panic) => return fail_all(format!("internal error: {}", panic_text(&panic))),
    };
    let (design, fitted) = design_of(spec, arms, &patient, number);
    let runs = policies
        .iter()
        .map(|p| {
            let curves = match &spec.information {
                Information::Fitted { plan, .. } => Some(RunCurves {
                    plan,
                    seed: spec.seed,
                    stream: number,
                }),
                _ => None,
            };
            let knows = match (&p.policy, &design) {
                (policy, Err(why)) if designed(policy) => return Err(why.clone()),
                (_, Ok(Some(d))) => Knowledge {
                    design: &d.patient,
                    draws: d.draws.as_deref(),
                    measure: spec.measure,
                    curves,
                    patient: number,
                    seed: spec.seed,
                },
                _ => Knowledge {
                    design: &patient,
                    draws: None,
                    measure: spec.measure,
                    curves,
                    patient: number,
                    seed: spec.seed,
                },
            };
            let run = catch_unwind(AssertUnwindSafe(|| {
                run_patient_knowing(&patient, x0, &p.policy, setup, knows)
            }));
            match run {
                Ok(Ok(run)) => Ok(run),
                Ok(Err(e)) => Err(e.to_string()),
                Err(panic) => Err(format!("internal error: {}", panic_text(&panic))),
            }
        })
        .collect();
    PatientResult {
        number,
        drawn: Ok(drawn),
        runs,
        fitted,
    }
}

fn panic_text(p: &Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "panic".into())
}

/// Add a patient's rows to the aggregate.
pub fn aggregate(agg: &mut Aggregate, r: &PatientResult) {
    agg.add_patient(r.drawn.as_deref().ok());
    for (i, run) in r.runs.iter().enumerate() {
        agg.add_row(i, run.as_ref().ok().map(row_metrics));
        if let Ok(run) = run {
            agg.add_profile(i, &run.last_day_ug_dl);
        }
    }
}

fn row_metrics(run: &PatientRun) -> RowMetrics {
    RowMetrics {
        values: values(&run.metrics),
        limit_violations: u64::from(run.metrics.limit_violations),
    }
}

/// A pool of `threads` workers (default: the machine's cores): the runs' and the summary's
/// statistics', so that `--threads` bounds both.
pub fn workers(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        builder = builder.num_threads(t);
    }
    builder.build().context("cannot start the worker threads")
}

/// Run patients `first..end` of `spec` on `threads` workers (default: the machine's cores), a
/// chunk at a time, and hand each chunk to `each` in patient order, while the next chunk is
/// computed (so that writing the files does not idle the workers).
pub fn for_each_chunk(
    spec: &TrialSpec,
    (first, end): (u64, u64),
    threads: Option<usize>,
    mut each: impl FnMut(&[PatientResult]) -> Result<()> + Send,
) -> Result<()> {
    let pool = workers(threads)?;
    let setup = setup(spec);
    let arms = Arms::of(spec)?;
    // The caller's cancellation token (Ctrl-C from Python), for every worker's patients: once
    // cancelled, the patients under way stop within an integrator step and the run ends.
    let token = hpa_core::cancel::current();
    // A panicking model is recorded in patients.csv; keep the default hook from printing it.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let result = (|| -> Result<()> {
        let mut done: Option<Vec<PatientResult>> = None;
        let mut start = first;
        loop {
            let stop = (start + CHUNK).min(end);
            let compute = || {
                (start < end).then(|| {
                    (start..stop)
                        .into_par_iter()
                        .map(|i| match &token {
                            Some(t) => t.run(|| run_one(spec, &arms, i, &setup)),
                            None => run_one(spec, &arms, i, &setup),
                        })
                        .collect::<Vec<_>>()
                })
            };
            let hand_on = || done.take().map_or(Ok(()), |chunk| each(&chunk));
            let (next, handed) = pool.install(|| rayon::join(compute, hand_on));
            handed?;
            if let Some(t) = &token {
                t.check()?;
            }
            match next {
                Some(chunk) => done = Some(chunk),
                None => return Ok(()),
            }
            start = stop;
        }
    })();
    std::panic::set_hook(hook);
    result
}

/// Run the spec's patients into `dir`: trial.json, patients.csv, doses.csv, samples.csv,
/// profile_counts.csv. Returns the aggregate for the summary and report, and the data files'
/// digests.
pub fn run(
    spec: &TrialSpec,
    manifest: &Manifest,
    dir: &Path,
    threads: Option<usize>,
) -> Result<(Aggregate, Vec<(String, FileDigest)>)> {
    std::fs::write(dir.join("trial.json"), manifest.to_text()?)?;
    let mut files = TrialFiles::create(dir, manifest)?;
    let mut agg = Aggregate::new(manifest);
    let range = (manifest.first_patient, manifest.end_patient);
    let mut progress = Progress::new(range.1 - range.0);
    for_each_chunk(spec, range, threads, |chunk| {
        for r in chunk {
            files.write(r)?;
            aggregate(&mut agg, r);
        }
        progress.add(chunk.len() as u64);
        Ok(())
    })?;
    let mut digests = files.finish()?;
    digests.push((
        "profile_counts.csv".into(),
        write_profile_counts(dir, manifest, &agg)?,
    ));
    progress.finish();
    Ok((agg, digests))
}

/// Run the spec's patients without writing any file: the manifest and the aggregate that the
/// summary is made from (for studies of the statistics, such as the intervals' calibration).
pub fn collect(spec: &TrialSpec, threads: Option<usize>) -> Result<(Manifest, Aggregate)> {
    let manifest = Manifest::of(spec);
    let mut agg = Aggregate::new(&manifest);
    let range = (manifest.first_patient, manifest.end_patient);
    for_each_chunk(spec, range, threads, |chunk| {
        chunk.iter().for_each(|r| aggregate(&mut agg, r));
        Ok(())
    })?;
    Ok((manifest, agg))
}
