//! `hpa.trial`: the `hpa trial` command with the per-patient table (patients.csv) returned.

use anyhow::Result;
use hpa::cli::trial::{RunArgs, spec as trial_spec};
use hpa::trial::files::{METRIC_COLUMNS, PatientResult};
use hpa::trial::manifest::Manifest;
use hpa::trial::runner::for_each_chunk;
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::args::{flag_value, flags, parse};
use crate::error::py_err;
use crate::run::frame;

/// Flags of `hpa trial` this call does not take.
const REFUSED: [(&str, &str); 2] = [
    (
        "out",
        "not an argument here: the per-patient table is returned",
    ),
    (
        "sample_clock",
        "not taken here: the per-patient table has no samples (use `hpa trial --sample-clock`)",
    ),
];

/// The rows of patients.csv, column by column.
struct Table {
    drawn: Vec<String>,
    patient: Vec<u64>,
    policy: Vec<String>,
    drawn_values: Vec<Vec<f64>>,
    metrics: Vec<Vec<f64>>,
    status: Vec<String>,
}

impl Table {
    fn new(m: &Manifest) -> Self {
        Table {
            drawn: m.drawn.iter().map(|d| d.name.clone()).collect(),
            patient: vec![],
            policy: vec![],
            drawn_values: vec![vec![]; m.drawn.len()],
            metrics: vec![vec![]; METRIC_COLUMNS.len() - 1],
            status: vec![],
        }
    }

    /// One patient's rows (every policy, in order), as `TrialFiles::write` writes them; a value
    /// that is empty in the file (a failed draw or run) is NaN.
    fn add(&mut self, policies: &[String], r: &PatientResult) {
        for (name, run) in policies.iter().zip(&r.runs) {
            self.patient.push(r.number);
            self.policy.push(name.clone());
            for (i, col) in self.drawn_values.iter_mut().enumerate() {
                col.push(r.drawn.as_ref().map_or(f64::NAN, |v| v[i]));
            }
            let values = match run {
                Ok(run) => {
                    let m = &run.metrics;
                    self.status.push("ok".into());
                    [
                        m.rmse_ug_dl,
                        m.time_in_range,
                        m.time_below_3,
                        m.time_above_25,
                        m.min_cortisol_ug_dl,
                        m.max_cortisol_ug_dl,
                        m.mean_daily_mg,
                        f64::from(m.limit_violations),
                    ]
                }
                Err(why) => {
                    self.status.push(format!("failed: {why}"));
                    [f64::NAN; 8]
                }
            };
            for (col, x) in self.metrics.iter_mut().zip(values) {
                col.push(x);
            }
        }
    }
}

/// Run the trial and collect its table.
fn table(a: &RunArgs) -> Result<Table> {
    let spec = trial_spec(a)?;
    let m = Manifest::of(&spec);
    let mut t = Table::new(&m);
    for_each_chunk(
        &spec,
        (m.first_patient, m.end_patient),
        a.threads,
        |chunk| {
            for r in chunk {
                t.add(&m.policies, r);
            }
            Ok(())
        },
    )?;
    Ok(t)
}

/// An in-silico trial (`hpa trial`): a virtual cohort drawn from a population, every patient
/// run under every policy.
///
/// `population`: primary, secondary, primary-hc, secondary-hc or a population TOML file;
/// `patients` (N ≥ 1), `seed` (patient i is drawn from (seed, i) alone), `policies` (a list of
/// hc20, hc25, "regimen:HH:MM=mg,…", paper, recommended). Flags as keywords: `days` (6),
/// `reference` (µg/dL, "sin" or a CSV), `dose_model`, `max_dose_mg`, `daily_max_mg`,
/// `dose_step_mg`, `dose_times`, `threads`, `shard=(k, n)` (patients split into n contiguous
/// blocks, block k only, 1 ≤ k ≤ n).
///
/// Returns patients.csv, one row per patient and policy: `patient` (number from 1), `policy`,
/// the drawn parameters, `rmse_ug_dl` [µg/dL], `time_in_range`, `time_below_3`,
/// `time_above_25` (fractions of time), `min_cortisol_ug_dl`, `max_cortisol_ug_dl` [µg/dL],
/// `mean_daily_mg` [mg/day], `limit_violations`, `status` ("ok" or "failed: why"; the numbers
/// of a failed row are NaN) — numpy arrays and lists, or a pandas DataFrame with
/// `as_frame=True`.
#[pyfunction]
#[pyo3(signature = (population, *, patients, seed, policies, shard=None, as_frame=false, **kwargs))]
#[allow(clippy::too_many_arguments)]
pub fn trial<'py>(
    py: Python<'py>,
    population: &Bound<'py, PyAny>,
    patients: &Bound<'py, PyAny>,
    seed: &Bound<'py, PyAny>,
    policies: Vec<String>,
    shard: Option<(i64, i64)>,
    as_frame: bool,
    kwargs: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let mut argv = vec![
        format!("--population={}", flag_value("population", population)?),
        format!("--patients={}", flag_value("patients", patients)?),
        format!("--seed={}", flag_value("seed", seed)?),
        "--out=.".into(),
    ];
    argv.extend(policies.iter().map(|p| format!("--policy={p}")));
    if let Some((k, n)) = shard {
        argv.push(format!("--shard={k}/{n}"));
    }
    argv.extend(flags(kwargs, &REFUSED)?);
    let a: RunArgs = parse("trial", argv)?;
    let t = py.detach(|| table(&a)).map_err(py_err)?;
    let d = PyDict::new(py);
    d.set_item("patient", t.patient.into_pyarray(py))?;
    d.set_item("policy", t.policy)?;
    for (name, col) in t.drawn.iter().zip(t.drawn_values) {
        d.set_item(name, col.into_pyarray(py))?;
    }
    for (name, col) in METRIC_COLUMNS.iter().zip(t.metrics) {
        d.set_item(*name, col.into_pyarray(py))?;
    }
    d.set_item("status", t.status)?;
    frame(py, d, as_frame)
}
