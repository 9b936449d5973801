//! `hpa.Patient`: a preset with parameter overrides, by the papers' names.

use std::path::PathBuf;

use hpa::app::patient::{PatientSpec, equilibrium_json, parse_kinetics, parse_preset};
use hpa::io::trace::traced_overrides;
use hpa_core::patient::Patient;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::convert;
use crate::error::{app_err, file_err};

/// A patient model: a preset (`hpa.presets()`) with its kinetics and parameter overrides.
///
/// `Patient("primary", params="my.toml", k2=2e-5)` applies the TOML file first, then the keyword
/// overrides. `kinetics` is "linear" or "binding" (cortisol bound to CBG and albumin; the
/// default of the -hc presets), `cbg_nmol_l` the binding patient's CBG [nmol/L] (800). Keys are the papers' names (model, circadian and dose-model parameters, see
/// `parameter_table()`); each value is checked against its physical domain. A Patient is
/// immutable; `with_params(...)` makes a changed copy.
#[pyclass(module = "hpa", name = "Patient", frozen)]
#[derive(Clone)]
pub struct PyPatient {
    /// The preset, its overrides and the parameter file they came from.
    pub spec: PatientSpec,
    /// The patient built from `spec` (checked).
    pub inner: Patient,
}

impl PyPatient {
    /// A checked patient of `spec`.
    pub fn of(spec: PatientSpec) -> PyResult<Self> {
        let inner = spec.build().map_err(app_err)?;
        Ok(PyPatient { spec, inner })
    }
}

/// The keyword overrides `{name: number}`.
fn overrides(d: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<(String, f64)>> {
    d.into_iter()
        .flat_map(|d| d.iter())
        .map(|(k, v)| {
            let key: String = k.extract()?;
            let value: f64 = v
                .extract()
                .map_err(|_| PyTypeError::new_err(format!("parameter `{key}` must be a number")))?;
            Ok((key, value))
        })
        .collect()
}

#[pymethods]
impl PyPatient {
    #[new]
    #[pyo3(signature = (preset, params=None, kinetics=None, cbg_nmol_l=None, **overrides))]
    fn new(
        preset: &str,
        params: Option<PathBuf>,
        kinetics: Option<&str>,
        cbg_nmol_l: Option<f64>,
        overrides: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let mut spec = PatientSpec::new(parse_preset(preset).map_err(app_err)?);
        spec.kinetics = kinetics.map(parse_kinetics).transpose().map_err(app_err)?;
        spec.cbg_nmol_l = cbg_nmol_l;
        if let Some(path) = &params {
            let (trace, o) = traced_overrides(path).map_err(file_err)?;
            spec.overrides = o;
            spec.params_file = Some(trace);
        }
        spec.overrides.extend(self::overrides(overrides)?);
        PyPatient::of(spec)
    }

    /// The preset it started from.
    #[getter]
    fn preset(&self) -> &'static str {
        self.inner.preset.name()
    }

    /// Its cortisol kinetics: "linear" or "binding".
    #[getter]
    fn kinetics(&self) -> &'static str {
        self.inner.kinetics.name()
    }

    /// Every parameter value by name: model, then circadian, then dose model.
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for s in self.inner.specs() {
            d.set_item(s.name, s.value)?;
        }
        Ok(d)
    }

    /// The dose model a call uses for this patient when it names none: "oral" for the -hc
    /// presets, "bolus" for the paper's.
    #[getter]
    fn default_dose_model(&self) -> &'static str {
        self.spec.dose_model(None).name()
    }

    /// The parameter table: one dict per parameter with `name`, `value`, `unit`, `domain` and
    /// `description`.
    fn parameter_table<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.inner
            .specs()
            .into_iter()
            .map(|s| {
                let d = PyDict::new(py);
                d.set_item("name", s.name)?;
                d.set_item("value", s.value)?;
                d.set_item("unit", s.unit)?;
                d.set_item("domain", s.domain.describe())?;
                d.set_item("description", s.description)?;
                Ok(d)
            })
            .collect()
    }

    /// A copy with the keyword overrides applied.
    #[pyo3(signature = (**overrides))]
    fn with_params(&self, overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let mut spec = self.spec.clone();
        spec.overrides.extend(self::overrides(overrides)?);
        PyPatient::of(spec)
    }

    /// The equilibrium of the circadian-averaged, untreated model, as `hpa equilibrium --json`:
    /// `state` (crh, acth [pg/mL], cortisol [µg/dL]), `circadian_mean`, `jacobian` (row =
    /// equation, per min), `eigenvalues` ({re, im}, per min), `residual`, `positive_roots_found`.
    fn equilibrium<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = py
            .detach(|| equilibrium_json(&self.inner))
            .map_err(|e| app_err(self.spec.explain(e)))?;
        convert::json(py, &v)
    }

    /// Pickle support (for Dask and multiprocessing): the preset and every parameter.
    fn __getnewargs_ex__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyTuple>, Bound<'py, PyDict>)> {
        Ok((PyTuple::new(py, [self.preset()])?, self.params(py)?))
    }

    fn __repr__(&self) -> String {
        format!("Patient({:?})", self.preset())
    }
}
