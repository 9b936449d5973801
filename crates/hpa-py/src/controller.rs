//! `hpa.Controller`, the stepping MPC for a caller's own plant, and `hpa.Plant`, the simulated
//! patient stepped the same way the closed loop of `hpa mpc` steps it.

use hpa::app::controller::design;
use hpa::app::parse;
use hpa::app::settings::Bounds;
use hpa_core::control::{Controller, Event};
use hpa_core::plant::stepping::SteppingPlant;
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert;
use crate::error::{Sources, app_err};
use crate::patient::PyPatient;
use crate::values::{self, ControllerKw};

/// A library error of stepping, as a Python exception.
fn core_err(e: hpa_core::HpaError) -> PyErr {
    app_err(e.into())
}

/// The MPC stepped sample by sample, for a plant of your own.
///
/// `Controller(patient, reference, preset="clinical", **settings)` designs the controller;
/// `reference` and the settings are `mpc`'s (the clinical hard stops, or the QP presets'
/// `ts_min`, `horizon`, `control_horizon`, `quantize`, `w_y`, `w_u`), without the posterior. Then call `step(t_min, measured_ug_dl)`
/// at t = 0, Ts, 2·Ts, … with the cortisol measured there [µg/dL] (before any dose at t_min),
/// or `None` when nothing was measured. The recommended dose is assumed taken unless
/// `record_dose(dose_mg)` says otherwise before the next step.
#[pyclass(module = "hpa", name = "Controller")]
pub struct PyController {
    inner: Controller,
    feasible: bool,
    highest_sustainable_ug_dl: f64,
    design_events: Vec<Event>,
}

#[pymethods]
impl PyController {
    #[new]
    #[pyo3(signature = (patient, reference, *, preset=None, ts_min=None, horizon=None, control_horizon=None, quantize=None, dose_step_mg=None, max_dose_mg=None, daily_max_mg=None, daily_min_mg=None, dose_times=None, dose_model=None, w_y=None, w_u=None, waking=None, min_doses_per_day=None, largest_first=None, bedtime=None, last_dose_before_bed_h=None, max_daily_change_mg=None, overrides=None))]
    #[allow(clippy::too_many_arguments)]
    fn new<'py>(
        py: Python<'py>,
        patient: &Bound<'py, PyPatient>,
        reference: &Bound<'py, PyAny>,
        preset: Option<String>,
        ts_min: Option<f64>,
        horizon: Option<usize>,
        control_horizon: Option<usize>,
        quantize: Option<String>,
        dose_step_mg: Option<f64>,
        max_dose_mg: Option<f64>,
        daily_max_mg: Option<f64>,
        daily_min_mg: Option<f64>,
        dose_times: Option<Bound<'py, PyAny>>,
        dose_model: Option<String>,
        w_y: Option<f64>,
        w_u: Option<f64>,
        waking: Option<String>,
        min_doses_per_day: Option<usize>,
        largest_first: Option<bool>,
        bedtime: Option<String>,
        last_dose_before_bed_h: Option<f64>,
        max_daily_change_mg: Option<f64>,
        overrides: Option<Bound<'py, PyAny>>,
    ) -> PyResult<Self> {
        let mut src = Sources::default();
        let kw = ControllerKw {
            preset,
            ts_min,
            horizon,
            control_horizon,
            quantize,
            dose_step_mg,
            max_dose_mg,
            daily_max_mg,
            daily_min_mg,
            dose_times,
            dose_model,
            w_y,
            w_u,
            clinical: values::ClinicalKw {
                waking,
                min_doses_per_day,
                largest_first,
                bedtime,
                last_dose_before_bed_h,
                max_daily_change_mg,
                overrides,
                max_low_risk: None,
            },
        };
        let input = kw.input()?;
        let reference = values::reference(reference, &mut src)?;
        let spec = patient.get().spec.clone();
        let d = py
            .detach(|| design(&spec, &reference, &input, &Bounds::default()))
            .map_err(|e| src.error(e))?;
        Ok(PyController {
            inner: d.controller,
            feasible: d.feasible,
            highest_sustainable_ug_dl: d.highest_sustainable_ug_dl,
            design_events: d.events,
        })
    }

    /// Step to sample `t_min` [min] (the next of the Ts grid) with the cortisol measured there
    /// [µg/dL] or `None`. Returns `t_min`, `dose_mg` (0 when t_min is not a dosing time),
    /// `decision` (None, or day, clock, t_min, dose_mg, continuous_mg — the QP's optimum before
    /// quantization — and fallback), `estimate` (t_min, cortisol_ug_dl, disturbance_ug_dl) and
    /// `events` (kind, message, fields).
    #[pyo3(signature = (t_min, measured_ug_dl=None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        t_min: f64,
        measured_ug_dl: Option<f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let ctl = &mut self.inner;
        let s = py
            .detach(|| ctl.step(t_min, measured_ug_dl))
            .map_err(core_err)?;
        let out = PyDict::new(py);
        out.set_item("t_min", s.t_min)?;
        out.set_item("dose_mg", s.dose_mg)?;
        match &s.decision {
            Some(d) => out.set_item("decision", convert::decision(py, d)?)?,
            None => out.set_item("decision", py.None())?,
        }
        out.set_item("estimate", convert::estimate(py, &s.estimate)?)?;
        out.set_item("events", convert::events(py, &s.events)?)?;
        Ok(out)
    }

    /// The dose actually taken at the last stepped sample [mg], instead of the recommendation:
    /// the estimate and the day's total follow it.
    fn record_dose(&mut self, dose_mg: f64) -> PyResult<()> {
        self.inner.record_dose(dose_mg).map_err(core_err)
    }

    /// Time of the next sample to step [min].
    #[getter]
    fn next_t_min(&self) -> f64 {
        self.inner.next_t_min()
    }

    /// Sample time Ts [min].
    #[getter]
    fn ts_min(&self) -> f64 {
        self.inner.settings().ts_min
    }

    /// Whether the clock time of `t_min` [min] (any day) is a dosing time.
    fn is_dosing_time(&self, t_min: f64) -> bool {
        self.inner.is_dosing_time(t_min)
    }

    /// Hydrocortisone taken per calendar day so far [mg], day 1 first.
    #[getter]
    fn daily_totals_mg(&self) -> Vec<f64> {
        self.inner.daily_totals_mg().to_vec()
    }

    /// Operating point of the design model {crh, acth [pg/mL], cortisol [µg/dL]}.
    #[getter]
    fn operating_point<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let x = self.inner.operating_point();
        let d = PyDict::new(py);
        for (k, v) in ["crh", "acth", "cortisol"].into_iter().zip(x) {
            d.set_item(k, v)?;
        }
        Ok(d)
    }

    /// False if the reference's daily mean cannot be sustained under the limits.
    #[getter]
    fn feasible(&self) -> bool {
        self.feasible
    }

    /// Highest daily-mean cortisol sustainable under the limits [µg/dL].
    #[getter]
    fn highest_sustainable_ug_dl(&self) -> f64 {
        self.highest_sustainable_ug_dl
    }

    /// What the design must report (an infeasible reference), as `step`'s events.
    #[getter]
    fn design_events<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        convert::events(py, &self.design_events)
    }

    /// Solver statistics so far (as summary.json's `solver`, without the solver's name).
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.inner.stats();
        let d = PyDict::new(py);
        d.set_item("solves", s.solves)?;
        d.set_item("failures", s.failures)?;
        d.set_item("active_set_solves", s.active_set_solves)?;
        d.set_item("fallbacks", s.fallbacks)?;
        d.set_item("iterations", s.iterations)?;
        d.set_item("solve_time_s", s.solve_time_s)?;
        d.set_item("exact_nodes", s.exact_nodes)?;
        d.set_item("exact_capped", s.exact_capped)?;
        d.set_item("dare_residual", s.dare_residual)?;
        d.set_item("dare_iterations", s.dare_iterations)?;
        Ok(d)
    }
}

/// The simulated patient stepped in time: `Plant(patient, dose_model=None,
/// initial="equilibrium")` at t = 0 (the dose model by default the preset's); `step(dose_mg, t_next_min)` gives a dose now and integrates
/// to `t_next_min` (whole minutes later), recording every minute. It is the plant of `hpa mpc`'s
/// closed loop.
#[pyclass(module = "hpa", name = "Plant")]
pub struct PyPlant {
    inner: SteppingPlant<'static>,
}

#[pymethods]
impl PyPlant {
    #[new]
    #[pyo3(signature = (patient, dose_model=None, initial=None))]
    fn new(
        py: Python<'_>,
        patient: &Bound<'_, PyPatient>,
        dose_model: Option<&str>,
        initial: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let p = patient.get().inner.clone();
        let dm = patient
            .get()
            .spec
            .dose_model(values::dose_model(dose_model)?);
        let initial = values::initial(initial)?;
        let x0 = py
            .detach(|| parse::initial_state(&p, initial))
            .map_err(app_err)?;
        Ok(PyPlant {
            inner: SteppingPlant::owned(p, dm, x0.x, 1441).map_err(core_err)?,
        })
    }

    /// Time now [min].
    #[getter]
    fn t_min(&self) -> f64 {
        self.inner.t_min()
    }

    /// Cortisol now [µg/dL], before any dose at this instant.
    #[getter]
    fn cortisol_ug_dl(&self) -> f64 {
        self.inner.cortisol_ug_dl()
    }

    /// Give `dose_mg` [mg] now, then integrate to `t_next_min` [min].
    fn step(&mut self, py: Python<'_>, dose_mg: f64, t_next_min: f64) -> PyResult<()> {
        let plant = &mut self.inner;
        py.detach(|| plant.step(dose_mg, t_next_min))
            .map_err(core_err)
    }

    /// The minutes so far (not the state now) as numpy arrays `t_min, crh, acth, cortisol,
    /// circadian, dose_mg`.
    fn trajectory<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let tr = self.inner.trajectory();
        let d = convert::trajectory(py, tr, "circadian", tr.circadian(self.inner.patient()))?;
        d.set_item("gut_mg", tr.gut_mg.clone().into_pyarray(py))?;
        Ok(d)
    }
}
