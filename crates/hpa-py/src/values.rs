//! Python values as the application layer's inputs. Every call takes the same forms: a regimen
//! as text (`"hc20"`, `"08:00=12,14:00=4"`) or `(clock, dose_mg)` pairs; doses and measurements
//! as a CSV path or `(day, "HH:MM", value)` rows; a goal as a level, `"sin"`, `"healthy"`, a CSV
//! path or `(t_min, cortisol)` points; clock lists as `"08:00,14:00"` or a list.

use std::path::PathBuf;

use hpa::app::clinical::ClinicalInput;
use hpa::app::fit::PriorPatch;
use hpa::app::formulation;
use hpa::app::history::{DayDose, MeasuredValue};
use hpa::app::parse::{self, Initial};
use hpa::app::reference::ReferenceSpec;
use hpa::app::settings::ControllerInput;
use hpa::app::{Field, history};
use hpa::io::fit_json::FitRecord;
use hpa::io::measurements::{CortisolUnit, MeasuredCortisol};
use hpa_core::dosing::{DoseModel, Regimen};
use hpa_core::formulation::PumpProgram;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};

use crate::error::{Sources, app_err, file_err, keyword};

/// `v` as a path if it is text or path-like.
pub fn path(v: &Bound<'_, PyAny>) -> PyResult<Option<PathBuf>> {
    if v.is_instance_of::<PyString>() || v.hasattr("__fspath__")? {
        return Ok(Some(v.extract::<PathBuf>()?));
    }
    Ok(None)
}

fn type_error(field: Field, expected: &str) -> PyErr {
    PyTypeError::new_err(format!("{}: expected {expected}", keyword(field)))
}

/// The whole-number keyword `name` (a Python int in `T`'s range): a `ValueError` that names it
/// for a negative or too large value and a `TypeError` for another type, where PyO3's own
/// conversion raises an `OverflowError` that names nothing.
pub fn whole<T: TryFrom<i128>>(name: &str, v: &Bound<'_, PyAny>) -> PyResult<T> {
    if v.is_instance_of::<pyo3::types::PyBool>() || !v.is_instance_of::<pyo3::types::PyInt>() {
        return Err(PyTypeError::new_err(format!(
            "{name}={}: expected a whole number (int)",
            v.repr()?
        )));
    }
    let out_of_range = || {
        PyValueError::new_err(match v.lt(0) {
            Ok(true) => format!("{name}={v}: is negative; expected a whole number"),
            _ => format!("{name}={v}: is far too large"),
        })
    };
    let wide: i128 = v.extract().map_err(|_| out_of_range())?;
    T::try_from(wide).map_err(|_| out_of_range())
}

/// A text keyword parsed by the application's parser.
pub fn text<T>(v: Option<&str>, f: fn(&str) -> hpa::app::Result<T>) -> PyResult<Option<T>> {
    v.map(f).transpose().map_err(app_err)
}

/// `dose_model`: `"bolus"`, `"oral"` or `None` (the preset's).
pub fn dose_model(v: Option<&str>) -> PyResult<Option<DoseModel>> {
    text(v, parse::dose_model)
}

/// A daily regimen of `field`: text or `(clock, dose_mg)` pairs.
pub fn regimen(field: Field, v: &Bound<'_, PyAny>) -> PyResult<Regimen> {
    if let Ok(s) = v.cast::<PyString>() {
        return parse::regimen_of(field, &s.to_cow()?).map_err(app_err);
    }
    let pairs: Vec<(String, f64)> = v.extract().map_err(|_| {
        type_error(
            field,
            "a regimen such as \"hc20\" or \"08:00=12,14:00=4\", or (\"HH:MM\", dose_mg) pairs",
        )
    })?;
    let entries = pairs
        .iter()
        .enumerate()
        .map(|(i, (c, mg))| Ok((parse::entry_clock(field, i, c)?, *mg)))
        .collect::<hpa::app::Result<Vec<_>>>()
        .map_err(app_err)?;
    parse::regimen_entries(field, &entries).map_err(app_err)
}

/// Doses of `field`: a CSV path (`day,time,dose_mg`) or `(day, "HH:MM", dose_mg)` rows.
pub fn doses(
    field: Field,
    v: Option<&Bound<'_, PyAny>>,
    src: &mut Sources,
) -> PyResult<Vec<DayDose>> {
    let Some(v) = v.filter(|v| !v.is_none()) else {
        return Ok(vec![]);
    };
    if let Some(p) = path(v)? {
        let rows = hpa::io::doses::read_doses_file(&p).map_err(file_err)?;
        src.file(field, p);
        return Ok(rows);
    }
    let rows: Vec<(u32, String, f64)> = v.extract().map_err(|_| {
        type_error(
            field,
            "a CSV file (day,time,dose_mg) or (day, \"HH:MM\", dose_mg) rows",
        )
    })?;
    rows.iter()
        .enumerate()
        .map(|(i, (day, clock, dose_mg))| {
            Ok(DayDose {
                day: *day,
                clock_min: parse::entry_clock(field, i, clock)?,
                dose_mg: *dose_mg,
            })
        })
        .collect::<hpa::app::Result<Vec<_>>>()
        .map_err(app_err)
}

/// The pump's daily program: a CSV path (`start,end,mg_per_h`) or `("HH:MM", "HH:MM", mg_per_h)`
/// rows (an end of `"24:00"` allowed); `None` without it.
pub fn rates(v: Option<&Bound<'_, PyAny>>, src: &mut Sources) -> PyResult<Option<PumpProgram>> {
    let Some(v) = v.filter(|v| !v.is_none()) else {
        return Ok(None);
    };
    let blocks = if let Some(p) = path(v)? {
        let blocks = hpa::io::pump::read_rates_file(&p).map_err(file_err)?;
        src.file(Field::Rates, p);
        blocks
    } else {
        let rows: Vec<(String, String, f64)> = v.extract().map_err(|_| {
            type_error(
                Field::Rates,
                "a CSV file (start,end,mg_per_h) or (\"HH:MM\", \"HH:MM\", mg_per_h) rows",
            )
        })?;
        rows.iter()
            .enumerate()
            .map(|(i, (start, end, mg))| formulation::pump_block(i, start, end, *mg))
            .collect::<hpa::app::Result<Vec<_>>>()
            .map_err(app_err)?
    };
    formulation::pump_program(blocks)
        .map(Some)
        .map_err(|e| src.error(e))
}

/// Measured cortisol: a CSV path (its header names the unit) or `(day, "HH:MM", value)` rows in
/// `unit` (`"ug_dl"` or `"nmol_l"`), checked for a history of `days` days.
pub fn measurements(
    v: Option<&Bound<'_, PyAny>>,
    unit: Option<&str>,
    days: u32,
    src: &mut Sources,
) -> PyResult<Vec<MeasuredCortisol>> {
    let Some(v) = v.filter(|v| !v.is_none()) else {
        return Ok(vec![]);
    };
    if let Some(p) = path(v)? {
        if unit.is_some() {
            return Err(PyValueError::new_err(
                "unit=: not taken with a measurements file; its header names the unit \
                 (cortisol_ug_dl, cortisol_nmol_l, cortisol_free_nmol_l or \
                 cortisol_saliva_nmol_l)",
            ));
        }
        let m = hpa::io::measurements::read_measurements_file(&p, days).map_err(file_err)?;
        src.file(Field::Measurements, p);
        return Ok(m);
    }
    let unit = match unit {
        Some("ug_dl") => CortisolUnit::UgDl,
        Some("nmol_l") => CortisolUnit::NmolL,
        Some("free_nmol_l") => CortisolUnit::FreeNmolL,
        Some("saliva_nmol_l") => CortisolUnit::SalivaNmolL,
        Some(u) => {
            return Err(PyValueError::new_err(format!(
                "unit=`{u}`: expected \"ug_dl\", \"nmol_l\" (serum total), \"free_nmol_l\" \
                 (serum free) or \"saliva_nmol_l\""
            )));
        }
        None => {
            return Err(PyValueError::new_err(
                "unit=: give unit=\"ug_dl\" or unit=\"nmol_l\" with a list of measurements",
            ));
        }
    };
    let rows: Vec<(u32, String, f64)> = v.extract().map_err(|_| {
        type_error(
            Field::Measurements,
            "a CSV file (day,time,cortisol_ug_dl or cortisol_nmol_l) or (day, \"HH:MM\", value) rows",
        )
    })?;
    let values = rows
        .iter()
        .enumerate()
        .map(|(i, (day, clock, value))| {
            Ok(MeasuredValue {
                day: *day,
                clock_min: parse::entry_clock(Field::Measurements, i, clock)?,
                value: *value,
                unit,
                below_loq: false,
            })
        })
        .collect::<hpa::app::Result<Vec<_>>>()
        .map_err(app_err)?;
    history::measurements(&values, days).map_err(app_err)
}

/// The goal: a level [µg/dL], `"sin"`, `"healthy"`, a CSV path (`t_min,cortisol`) or
/// `(t_min, cortisol)` points.
pub fn reference(v: &Bound<'_, PyAny>, src: &mut Sources) -> PyResult<ReferenceSpec> {
    if let Ok(x) = v.extract::<f64>()
        && !v.is_instance_of::<PyString>()
    {
        return Ok(ReferenceSpec::Level(x));
    }
    if let Ok(s) = v.cast::<PyString>() {
        let s = s.to_cow()?;
        let s: &str = &s;
        if let Ok(r) = ReferenceSpec::parse(s) {
            return Ok(r);
        }
        if !std::path::Path::new(s).is_file() {
            return Err(app_err(ReferenceSpec::parse(s).unwrap_err()));
        }
    }
    if let Some(p) = path(v)? {
        let (points, sha256) = hpa::io::reference::read_reference_points(&p).map_err(file_err)?;
        src.file(Field::Reference, p.clone());
        return Ok(ReferenceSpec::Table {
            source: p.display().to_string(),
            points,
            sha256: Some(sha256),
        });
    }
    let points: Vec<[f64; 2]> = v.extract().map_err(|_| {
        type_error(
            Field::Reference,
            "a level in µg/dL, \"sin\", \"healthy\", a CSV file or (t_min, cortisol) points",
        )
    })?;
    Ok(ReferenceSpec::Table {
        source: format!("table of {} points", points.len()),
        points: points.iter().map(|p| (p[0], p[1])).collect(),
        sha256: None,
    })
}

/// Clock times of `field`: `"08:00,14:00"` or a list of `"HH:MM"`.
pub fn clocks(field: Field, v: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Vec<f64>>> {
    let Some(v) = v.filter(|v| !v.is_none()) else {
        return Ok(None);
    };
    let items: Vec<String> = match v.cast::<PyString>() {
        Ok(s) => parse::comma_list(&s.to_cow()?)
            .into_iter()
            .map(String::from)
            .collect(),
        Err(_) => v
            .extract()
            .map_err(|_| type_error(field, "clock times \"HH:MM,HH:MM\" or a list of \"HH:MM\""))?,
    };
    parse::clock_list(field, &items).map(Some).map_err(app_err)
}

/// Sorted clock times of `field`, none twice.
pub fn sorted_clocks(field: Field, v: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Vec<f64>>> {
    let times = clocks(field, v)?;
    times
        .map(|t| {
            let text: Vec<String> = t
                .iter()
                .map(|m| hpa_core::dosing::format_clock(*m))
                .collect();
            parse::sorted_clock_list(field, &text)
        })
        .transpose()
        .map_err(app_err)
}

/// The initial state: `None` or `"equilibrium"`, `"CRH,ACTH,cortisol"` or three numbers.
pub fn initial(v: Option<&Bound<'_, PyAny>>) -> PyResult<Initial> {
    let Some(v) = v.filter(|v| !v.is_none()) else {
        return Ok(Initial::Equilibrium);
    };
    if let Ok(s) = v.cast::<PyString>() {
        return parse::initial(&s.to_cow()?).map_err(app_err);
    }
    let x: [f64; 3] = v
        .extract()
        .map_err(|_| type_error(Field::Initial, "\"equilibrium\" or [CRH, ACTH, cortisol]"))?;
    parse::check_initial(x).map(Initial::State).map_err(app_err)
}

/// A fit's posterior: a dict with fit.json's `parameters` and `correlation` (what `hpa.fit`
/// returns) or the path of a fit.json.
pub fn posterior(v: Option<&Bound<'_, PyAny>>, src: &mut Sources) -> PyResult<Option<FitRecord>> {
    let Some(v) = v.filter(|v| !v.is_none()) else {
        return Ok(None);
    };
    if let Some(p) = path(v)? {
        let post = hpa::io::fit_json::read_fit(&p).map_err(file_err)?;
        src.file(Field::Posterior, p);
        return Ok(Some(post));
    }
    let d = v.cast::<PyDict>().map_err(|_| {
        type_error(
            Field::Posterior,
            "the result of hpa.fit or the path of a fit.json",
        )
    })?;
    let py = v.py();
    let kept = PyDict::new(py);
    for key in [
        "patient",
        "dose_model",
        "params",
        "parameters",
        "correlation",
    ] {
        if let Some(x) = d.get_item(key)? {
            kept.set_item(key, x)?;
        }
    }
    let text: String = py
        .import("json")?
        .call_method1("dumps", (kept,))?
        .extract()?;
    hpa::io::fit_json::parse_fit(&text, "posterior")
        .map(Some)
        .map_err(|e| PyValueError::new_err(format!("{e:#}")))
}

/// Prior changes: `{name: {"median": …, "cv": …, "lower": …, "upper": …}}` or a TOML path.
pub fn prior(
    v: Option<&Bound<'_, PyAny>>,
    src: &mut Sources,
) -> PyResult<Vec<(String, PriorPatch)>> {
    let Some(v) = v.filter(|v| !v.is_none()) else {
        return Ok(vec![]);
    };
    if let Some(p) = path(v)? {
        let patches = hpa::io::prior::read_prior_file(&p).map_err(file_err)?;
        src.file(Field::Prior, p);
        return Ok(patches);
    }
    let d: Vec<(String, std::collections::HashMap<String, f64>)> = v
        .cast::<PyDict>()
        .map_err(|_| {
            type_error(
                Field::Prior,
                "{name: {median, cv, lower, upper}} or a TOML file",
            )
        })?
        .iter()
        .map(|(k, x)| Ok((k.extract()?, x.extract()?)))
        .collect::<PyResult<_>>()
        .map_err(|_: PyErr| {
            type_error(
                Field::Prior,
                "{name: {median, cv, lower, upper}} of numbers",
            )
        })?;
    d.into_iter()
        .map(|(name, keys)| {
            let mut patch = PriorPatch::default();
            for (k, x) in keys {
                let slot = match k.as_str() {
                    "median" => &mut patch.median,
                    "cv" => &mut patch.cv,
                    "lower" => &mut patch.lower,
                    "upper" => &mut patch.upper,
                    _ => {
                        return Err(PyValueError::new_err(format!(
                            "prior={{{name}: {{{k}: …}}}}: unknown key; expected median, cv, lower, upper"
                        )));
                    }
                };
                *slot = Some(x);
            }
            Ok((name, patch))
        })
        .collect()
}

/// The controller's keywords, as the application's input.
#[derive(Default)]
pub struct ControllerKw<'py> {
    pub preset: Option<String>,
    pub ts_min: Option<f64>,
    pub horizon: Option<usize>,
    pub control_horizon: Option<usize>,
    pub quantize: Option<String>,
    pub dose_step_mg: Option<f64>,
    pub max_dose_mg: Option<f64>,
    pub daily_max_mg: Option<f64>,
    pub daily_min_mg: Option<f64>,
    pub dose_times: Option<Bound<'py, PyAny>>,
    pub dose_model: Option<String>,
    pub w_y: Option<f64>,
    pub w_u: Option<f64>,
    pub clinical: ClinicalKw<'py>,
}

/// The clinical preset's keywords (docs/clinical.md).
#[derive(Default)]
pub struct ClinicalKw<'py> {
    pub waking: Option<String>,
    pub min_doses_per_day: Option<usize>,
    pub largest_first: Option<bool>,
    pub bedtime: Option<String>,
    pub last_dose_before_bed_h: Option<f64>,
    pub max_daily_change_mg: Option<f64>,
    /// `"daily-max,…"` or a list of hard-stop names.
    pub overrides: Option<Bound<'py, PyAny>>,
    pub max_low_risk: Option<f64>,
}

impl ClinicalKw<'_> {
    /// The clinical settings these keywords give.
    pub fn input(&self) -> PyResult<ClinicalInput> {
        let overrides = match self.overrides.as_ref().filter(|v| !v.is_none()) {
            None => vec![],
            Some(v) => {
                let text = match v.cast::<PyString>() {
                    Ok(s) => s.to_cow()?.into_owned(),
                    Err(_) => v
                        .extract::<Vec<String>>()
                        .map_err(|_| {
                            type_error(
                                Field::Override,
                                "hard-stop names \"daily-max,…\" or a list of them",
                            )
                        })?
                        .join(","),
                };
                parse::overrides(&text).map_err(app_err)?
            }
        };
        Ok(ClinicalInput {
            waking: text(self.waking.as_deref(), parse::waking)?,
            min_doses_per_day: self.min_doses_per_day,
            largest_first: self.largest_first,
            bedtime_min: text(self.bedtime.as_deref(), parse::bedtime)?,
            last_dose_before_bed_h: self.last_dose_before_bed_h,
            max_daily_change_mg: self.max_daily_change_mg,
            overrides,
            max_low_risk: self.max_low_risk,
            current_regimen: None,
        })
    }
}

impl ControllerKw<'_> {
    /// The controller settings these keywords give.
    pub fn input(&self) -> PyResult<ControllerInput> {
        Ok(ControllerInput {
            preset: text(self.preset.as_deref(), parse::controller_preset)?,
            ts_min: self.ts_min,
            horizon: self.horizon,
            control_horizon: self.control_horizon,
            quantize: text(self.quantize.as_deref(), parse::quantize)?,
            dose_step_mg: self.dose_step_mg,
            max_dose_mg: self.max_dose_mg,
            daily_max_mg: self.daily_max_mg,
            daily_min_mg: self.daily_min_mg,
            dose_times_min: clocks(Field::DoseTimes, self.dose_times.as_ref())?,
            dose_model: dose_model(self.dose_model.as_deref())?,
            w_y: self.w_y,
            w_u: self.w_u,
            clinical: self.clinical.input()?,
        })
    }
}
