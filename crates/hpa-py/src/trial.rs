//! `hpa.trial`: the trial workflow (`hpa trial`) with every table returned instead of written:
//! patients.csv, doses.csv, samples.csv and profile_counts.csv as columns, summary.json and
//! trial.json as dicts.

use hpa::app::Field;
use hpa::app::trial::{
    DEFAULT_DAYS, DEFAULT_START_REGIMEN, PopulationInput, ProfileCount, TrialRequest,
    parse_information, parse_measure, run_in_memory, shard as shard_of,
};
use hpa::io::population::read_population_file;
use hpa::trial::files::{METRIC_COLUMNS, PatientResult};
use hpa::trial::manifest::Manifest;
use hpa::trial::metrics::values as metric_values;
use hpa_core::day_curve::{DEFAULT_ASSAY_CV, DEFAULT_LOQ_NMOL_L};
use hpa_core::dosing::format_clock;
use hpa_core::population::Population;
use std::sync::{Arc, Mutex};

use hpa_core::dosing::check_dose_mg;
use hpa_core::trial::{StepPolicy, StepState, SteppedPolicy};
use numpy::IntoPyArray;
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert;
use crate::error::{Sources, app_err, file_err};
use crate::interrupt::interruptible;
use crate::simulate::frame;
use crate::values;
use crate::values::whole;

/// The rows of patients.csv, column by column.
#[derive(Default)]
struct Patients {
    drawn: Vec<String>,
    patient: Vec<u64>,
    policy: Vec<String>,
    drawn_values: Vec<Vec<f64>>,
    /// `fit_NAME` columns (the `fitted` information).
    fitted: Vec<String>,
    fitted_values: Vec<Vec<f64>>,
    metrics: Vec<Vec<f64>>,
    status: Vec<String>,
}

/// The rows of doses.csv (`dose_mg`) or samples.csv (`cortisol_ug_dl`), column by column.
#[derive(Default)]
struct Rows {
    patient: Vec<u64>,
    policy: Vec<String>,
    day: Vec<u32>,
    clock: Vec<String>,
    value: Vec<f64>,
}

impl Rows {
    fn push(&mut self, patient: u64, policy: &str, day: u32, clock_min: f64, value: f64) {
        self.patient.push(patient);
        self.policy.push(policy.to_string());
        self.day.push(day);
        self.clock.push(format_clock(clock_min));
        self.value.push(value);
    }
}

/// Every table of a trial, as `TrialFiles::write` writes them.
#[derive(Default)]
struct Tables {
    patients: Patients,
    doses: Rows,
    samples: Rows,
}

impl Tables {
    /// One patient's rows (every policy, in order); a value that is empty in the file (a failed
    /// draw or run) is NaN.
    fn add(&mut self, m: &Manifest, r: &PatientResult) {
        if self.patients.metrics.is_empty() {
            self.patients = Patients {
                drawn: m.drawn.iter().map(|d| d.name.clone()).collect(),
                drawn_values: vec![vec![]; m.drawn.len()],
                fitted: m
                    .fit_parameters
                    .iter()
                    .map(|n| format!("fit_{n}"))
                    .collect(),
                fitted_values: vec![vec![]; m.fit_parameters.len()],
                metrics: vec![vec![]; METRIC_COLUMNS.len() - 1],
                ..Patients::default()
            };
        }
        let p = &mut self.patients;
        for (name, run) in m.policies.iter().zip(&r.runs) {
            p.patient.push(r.number);
            p.policy.push(name.clone());
            for (i, col) in p.drawn_values.iter_mut().enumerate() {
                col.push(r.drawn.as_ref().map_or(f64::NAN, |v| v[i]));
            }
            for (i, col) in p.fitted_values.iter_mut().enumerate() {
                col.push(r.fitted.as_ref().map_or(f64::NAN, |v| v[i]));
            }
            let mut values = vec![f64::NAN; METRIC_COLUMNS.len() - 1];
            match run {
                Ok(run) => {
                    p.status.push("ok".into());
                    for d in &run.doses {
                        self.doses
                            .push(r.number, name, d.day, d.clock_min, d.dose_mg);
                    }
                    for s in &run.samples {
                        self.samples
                            .push(r.number, name, s.day, s.clock_min, s.cortisol_ug_dl);
                    }
                    // The trial's table of metrics (one definition), then the violations.
                    let x = metric_values(&run.metrics);
                    values[..x.len()].copy_from_slice(&x);
                    values[x.len()] = f64::from(run.metrics.limit_violations);
                }
                Err(why) => p.status.push(format!("failed: {why}")),
            }
            for (col, x) in p.metrics.iter_mut().zip(values) {
                col.push(x);
            }
        }
    }
}

fn patients_table<'py>(py: Python<'py>, p: Patients) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("patient", p.patient.into_pyarray(py))?;
    d.set_item("policy", p.policy)?;
    for (name, col) in p.drawn.iter().zip(p.drawn_values) {
        d.set_item(name, col.into_pyarray(py))?;
    }
    for (name, col) in p.fitted.iter().zip(p.fitted_values) {
        d.set_item(name, col.into_pyarray(py))?;
    }
    for (name, col) in METRIC_COLUMNS.iter().zip(p.metrics) {
        d.set_item(*name, col.into_pyarray(py))?;
    }
    d.set_item("status", p.status)?;
    Ok(d)
}

fn rows_table<'py>(py: Python<'py>, r: Rows, value: &str) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("patient", r.patient.into_pyarray(py))?;
    d.set_item("policy", r.policy)?;
    d.set_item("day", r.day.into_pyarray(py))?;
    d.set_item("clock", r.clock)?;
    d.set_item(value, r.value.into_pyarray(py))?;
    Ok(d)
}

fn profile_table<'py>(py: Python<'py>, rows: &[ProfileCount]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item(
        "policy",
        rows.iter().map(|r| r.policy.clone()).collect::<Vec<_>>(),
    )?;
    d.set_item(
        "clock_min",
        rows.iter()
            .map(|r| r.clock_min)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    let bins: Vec<f64> = rows.iter().map(|r| r.bin_ug_dl).collect();
    d.set_item("cortisol_bin_ug_dl", bins.into_pyarray(py))?;
    d.set_item(
        "count",
        rows.iter()
            .map(|r| r.count)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    Ok(d)
}

/// A Python callable as a trial policy: asked for the dose every hour of each patient's run
/// (`hpa_core::trial::StepState` as a dict); its first exception or bad dose is kept and
/// raised when the trial returns, naming the policy, the patient and the step.
struct PyPolicy {
    name: String,
    callable: Py<PyAny>,
    error: Arc<Mutex<Option<PyErr>>>,
}

impl PyPolicy {
    fn fail(&self, err: PyErr) -> String {
        let text = err.to_string();
        let mut slot = self.error.lock().unwrap_or_else(|e| e.into_inner());
        if slot.is_none() {
            *slot = Some(err);
        }
        text
    }

    fn state<'py>(py: Python<'py>, s: &StepState) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("patient", s.patient)?;
        d.set_item("step", s.step)?;
        d.set_item("t_min", s.t_min)?;
        d.set_item("day", s.day)?;
        d.set_item("clock", format_clock(s.clock_min))?;
        d.set_item("clock_min", s.clock_min)?;
        let m_t: Vec<f64> = s.measured.iter().map(|m| m.t_min).collect();
        let m_c: Vec<f64> = s.measured.iter().map(|m| m.cortisol_ug_dl).collect();
        d.set_item("measured_t_min", m_t)?;
        d.set_item("measured_ug_dl", m_c)?;
        let d_t: Vec<f64> = s.doses.iter().map(|d| d.t_min).collect();
        let d_mg: Vec<f64> = s.doses.iter().map(|d| d.dose_mg).collect();
        d.set_item("doses_t_min", d_t)?;
        d.set_item("doses_mg", d_mg)?;
        Ok(d)
    }
}

impl StepPolicy for PyPolicy {
    fn dose_mg(&self, s: &StepState) -> Result<f64, String> {
        if self
            .error
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .is_some()
        {
            return Err(format!(
                "policy `{}` failed earlier in the trial",
                self.name
            ));
        }
        let at = format!("patient {}, {}", s.patient, s.label());
        Python::attach(|py| {
            let called = Self::state(py, s).and_then(|state| self.callable.call1(py, (state,)));
            let value = match called {
                Ok(v) => v,
                Err(e) => {
                    let err = PyRuntimeError::new_err(format!(
                        "policy `{}` raised at {at}: {e}",
                        self.name
                    ));
                    err.set_cause(py, Some(e));
                    return Err(self.fail(err));
                }
            };
            let dose_mg: f64 = match value.extract(py) {
                Ok(d) => d,
                Err(_) => {
                    let shown = value
                        .bind(py)
                        .repr()
                        .map_or_else(|_| "?".to_string(), |r| r.to_string());
                    return Err(self.fail(PyTypeError::new_err(format!(
                        "policy `{}` returned {shown} at {at}; expected a dose in mg (a float)",
                        self.name
                    ))));
                }
            };
            match check_dose_mg("dose", dose_mg) {
                Ok(d) => Ok(d),
                Err(e) => Err(self.fail(PyValueError::new_err(format!(
                    "policy `{}` at {at}: {e}",
                    self.name
                )))),
            }
        })
    }
}

/// A stepped policy and the name it goes by.
type NamedStepped = (String, SteppedPolicy);

/// The `policies` list: names as `hpa trial --policy` takes them, and callables, each named
/// `python:` and its `__name__`. A lone name or callable is a list of one (a str is not read
/// letter by letter).
fn policy_list(
    policies: &Bound<'_, PyAny>,
    error: &Arc<Mutex<Option<PyErr>>>,
) -> PyResult<(Vec<String>, Vec<NamedStepped>)> {
    let (mut names, mut stepped) = (vec![], vec![]);
    let items: Vec<Bound<'_, PyAny>> =
        if policies.is_instance_of::<pyo3::types::PyString>() || policies.is_callable() {
            vec![policies.clone()]
        } else {
            policies.try_iter()?.collect::<PyResult<_>>()?
        };
    for (i, p) in items.into_iter().enumerate() {
        if let Ok(name) = p.extract::<String>() {
            names.push(name);
        } else if p.is_callable() {
            let own: String = p
                .getattr("__name__")
                .and_then(|n| n.extract())
                .unwrap_or_else(|_| "policy".into());
            let name = format!("python:{own}");
            names.push(name.clone());
            stepped.push((
                name.clone(),
                SteppedPolicy(Arc::new(PyPolicy {
                    name,
                    callable: p.unbind(),
                    error: error.clone(),
                })),
            ));
        } else {
            return Err(PyTypeError::new_err(format!(
                "policies[{i}]: expected a policy name (str) or a callable step_state -> dose_mg"
            )));
        }
    }
    Ok((names, stepped))
}

/// `population`: a built-in name or a population TOML file.
fn population(v: &Bound<'_, PyAny>) -> PyResult<PopulationInput> {
    let name: Option<String> = v.extract().ok();
    if let Some(n) = &name
        && Population::BUILTIN.contains(&n.as_str())
    {
        return Ok(PopulationInput::Builtin(n.clone()));
    }
    match values::path(v)? {
        Some(p) if p.is_file() || p.extension().is_some_and(|e| e == "toml") => Ok({
            let (population, sha256) = read_population_file(&p).map_err(file_err)?;
            PopulationInput::Given {
                population: Box::new(population),
                sha256: Some(sha256),
            }
        }),
        _ => match name {
            Some(n) => Ok(PopulationInput::Builtin(n)),
            None => Err(PyTypeError::new_err(format!(
                "population={}: expected a population name ({}) or the path of a population \
                 TOML file",
                v.repr()?,
                Population::BUILTIN.join(", ")
            ))),
        },
    }
}

/// An in-silico trial (`hpa trial`): a virtual cohort drawn from a population, every patient
/// run under every policy.
///
/// `population`: primary, secondary, primary-hc, secondary-hc or a population TOML file;
/// `patients` (N ≥ 1), `seed` (patient i is drawn from (seed, i) alone), `policies` (a list of
/// hc20, hc25, "regimen:HH:MM=mg,…", clinical, paper, recommended, and callables
/// `policy(step_state) -> dose_mg` asked every hour, see docs/trial.md); `days` (6), `reference` (µg/dL,
/// "sin", "healthy" or a CSV), `dose_model` (default the population's preset's), `max_dose_mg`,
/// `daily_max_mg`, `dose_step_mg`, `dose_times`, `sample_clock` (clock times of samples.csv),
/// `threads`, `shard=(k, n)` (patients split into n contiguous blocks, block k only);
/// `information` (what the controller policies know of each patient: "oracle", "population"
/// or "fitted", the default), `measure` ("none", "hourly" or "day-curve-every N" under fitted;
/// default hourly under oracle, none otherwise), and the day curve of `fitted`: `start_regimen` ("hc20"), `day_curve` (clock
/// times, default 08:00,09:00,10:00,12:00,14:00,16:00,20:00), `assay_cv` (0.10) and
/// `assay_loq_nmol_l` (14; values below it are censored); `max_low_risk` (fitted: the
/// `clinical` policy keeps this largest share of 100 draws of each fit's posterior with waking
/// cortisol below 3 µg/dL; default off).
///
/// Returns every table of `hpa trial`'s folder: `patients` (patients.csv: `patient`, `policy`,
/// the drawn parameters, the fitted ones `fit_NAME` (`fitted`), the metrics of patients.csv
/// (`rmse_ug_dl`, …, the clinical measures `waking_time_below_3`, …, `hard_stop_violations`),
/// `limit_violations`, `status`;
/// the numbers of a failed row NaN), `doses` (doses.csv), `samples` (samples.csv, with
/// `sample_clock`), `profile_counts` (profile_counts.csv), `summary` (summary.json) and
/// `manifest` (trial.json) — tables as numpy arrays and lists, or DataFrames with `as_frame=True`.
#[pyfunction]
#[pyo3(signature = (population, *, patients, seed, policies, baseline=None, days=DEFAULT_DAYS, reference=None, dose_model=None, kinetics=None, max_dose_mg=None, daily_max_mg=None, dose_step_mg=None, dose_times=None, sample_clock=None, threads=None, shard=None, information="fitted", measure=None, start_regimen=DEFAULT_START_REGIMEN, day_curve=None, assay_cv=DEFAULT_ASSAY_CV, assay_loq_nmol_l=DEFAULT_LOQ_NMOL_L, max_low_risk=None, as_frame=false))]
#[allow(clippy::too_many_arguments)]
pub fn trial<'py>(
    py: Python<'py>,
    population: &Bound<'py, PyAny>,
    patients: &Bound<'py, PyAny>,
    seed: &Bound<'py, PyAny>,
    policies: &Bound<'py, PyAny>,
    baseline: Option<String>,
    days: u32,
    reference: Option<&Bound<'py, PyAny>>,
    dose_model: Option<&str>,
    kinetics: Option<&str>,
    max_dose_mg: Option<f64>,
    daily_max_mg: Option<f64>,
    dose_step_mg: Option<f64>,
    dose_times: Option<&Bound<'py, PyAny>>,
    sample_clock: Option<&Bound<'py, PyAny>>,
    threads: Option<&Bound<'py, PyAny>>,
    shard: Option<(Bound<'py, PyAny>, Bound<'py, PyAny>)>,
    information: &str,
    measure: Option<&str>,
    start_regimen: &str,
    day_curve: Option<&Bound<'py, PyAny>>,
    assay_cv: f64,
    assay_loq_nmol_l: f64,
    max_low_risk: Option<f64>,
    as_frame: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let mut src = Sources::default();
    let failed: Arc<Mutex<Option<PyErr>>> = Arc::default();
    // The call as trial.json's `command_line` records it: the keywords given, callables by name,
    // without `threads` and `shard` (as the command line leaves out --threads and --shard).
    let mut call = vec!["hpa.trial".to_string(), population.repr()?.to_string()];
    let given = [
        ("patients", Some(patients)),
        ("seed", Some(seed)),
        ("reference", reference),
        ("dose_times", dose_times),
        ("sample_clock", sample_clock),
        ("day_curve", day_curve),
    ];
    let (policies, stepped) = policy_list(policies, &failed)?;
    for (name, v) in given {
        if let Some(v) = v.filter(|v| !v.is_none()) {
            call.push(format!("{name}={}", v.repr()?));
        }
    }
    call.push(format!("policies={policies:?}"));
    let text = [
        ("baseline", baseline.clone()),
        ("dose_model", dose_model.map(String::from)),
        ("kinetics", kinetics.map(String::from)),
        ("measure", measure.map(String::from)),
    ];
    for (name, v) in text.into_iter().filter_map(|(n, v)| v.map(|v| (n, v))) {
        call.push(format!("{name}={v:?}"));
    }
    let numbers = [
        ("max_dose_mg", max_dose_mg),
        ("daily_max_mg", daily_max_mg),
        ("dose_step_mg", dose_step_mg),
        ("max_low_risk", max_low_risk),
    ];
    for (name, v) in numbers.into_iter().filter_map(|(n, v)| v.map(|v| (n, v))) {
        call.push(format!("{name}={v}"));
    }
    call.push(format!("days={days}"));
    call.push(format!("information={information:?}"));
    call.push(format!("start_regimen={start_regimen:?}"));
    call.push(format!("assay_cv={assay_cv}"));
    call.push(format!("assay_loq_nmol_l={assay_loq_nmol_l}"));
    let (patients, seed) = (whole("patients", patients)?, whole("seed", seed)?);
    let mut req = TrialRequest::new(self::population(population)?, patients, seed, policies);
    req.command_line = call;
    req.stepped = stepped;
    req.days = days;
    req.baseline = baseline;
    if let Some(r) = reference.filter(|r| !r.is_none()) {
        req.reference = values::reference(r, &mut src)?;
    }
    req.dose_model = values::dose_model(dose_model)?;
    req.kinetics = kinetics
        .map(hpa::app::patient::parse_kinetics)
        .transpose()
        .map_err(app_err)?;
    req.max_dose_mg = max_dose_mg;
    req.daily_max_mg = daily_max_mg;
    req.dose_step_mg = dose_step_mg;
    req.dose_times_min = values::sorted_clocks(Field::DoseTimes, dose_times)?;
    req.sample_clock_min = values::sorted_clocks(Field::SampleClock, sample_clock)?;
    if let Some((k, n)) = shard {
        req.shard = shard_of(whole("shard[0]", &k)?, whole("shard[1]", &n)?).map_err(app_err)?;
    }
    req.threads = threads.map(|t| whole("threads", t)).transpose()?;
    req.information = parse_information(information).map_err(app_err)?;
    req.measure = values::text(measure, parse_measure)?;
    req.start_regimen = start_regimen.to_string();
    req.day_curve_min = values::sorted_clocks(Field::DayCurve, day_curve)?;
    req.assay_cv = assay_cv;
    req.assay_loq_nmol_l = assay_loq_nmol_l;
    req.max_low_risk = max_low_risk;
    let mut t = Tables::default();
    let record = interruptible(py, || {
        run_in_memory(&req, |m, chunk| chunk.iter().for_each(|r| t.add(m, r)))
    })?;
    // A callable's exception or bad dose is the trial's error.
    if let Some(e) = failed.lock().unwrap_or_else(|e| e.into_inner()).take() {
        return Err(e);
    }
    let record = record.map_err(|e| src.any(e))?;
    let out = PyDict::new(py);
    out.set_item(
        "patients",
        frame(py, patients_table(py, t.patients)?, as_frame)?,
    )?;
    out.set_item(
        "doses",
        frame(py, rows_table(py, t.doses, "dose_mg")?, as_frame)?,
    )?;
    let samples = match req.sample_clock_min {
        Some(_) => frame(py, rows_table(py, t.samples, "cortisol_ug_dl")?, as_frame)?,
        None => py.None().into_bound(py),
    };
    out.set_item("samples", samples)?;
    out.set_item(
        "profile_counts",
        frame(py, profile_table(py, &record.profile_counts)?, as_frame)?,
    )?;
    out.set_item("summary", convert::json(py, &record.summary)?)?;
    let manifest = serde_json::to_value(&record.manifest).map_err(|e| file_err(e.into()))?;
    out.set_item("manifest", convert::json(py, &manifest)?)?;
    Ok(out)
}
