//! The simulate workflow: a patient under a daily regimen and one-off doses, from an initial
//! state, sampled on a grid.

use hpa_core::dosing::{DoseEvent, DoseModel, Regimen};
use hpa_core::formulation::{Formulation, PumpProgram};
use hpa_core::model::circadian::DAY_MIN;
use hpa_core::patient::Patient;
use hpa_core::plant::simulate::{
    Method, Plant, Trajectory, sample_grid, simulate as integrate, simulate_input,
};

use super::error::{Error, Field, Result, core_detail};
use super::history::{DayDose, regimen_and_one_off};
use super::parse::{self, Initial};
use super::patient::PatientSpec;
use super::settings::Bounds;

/// Longest simulation [days].
pub const MAX_DAYS: u32 = 730;
/// Days simulated when a request names none.
pub const DEFAULT_DAYS: u32 = 6;
/// Output sampling when a request names none [min].
pub const DEFAULT_SAMPLE_MIN: f64 = 1.0;

/// What to simulate.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulateRequest {
    pub patient: PatientSpec,
    /// The same doses every day.
    pub regimen: Regimen,
    /// One-off doses besides the regimen's.
    pub doses: Vec<DayDose>,
    pub days: u32,
    /// `None`: the preset's ([`super::patient::default_dose_model`]).
    pub dose_model: Option<DoseModel>,
    pub initial: Initial,
    /// Output sampling interval [min].
    pub sample_min: f64,
    pub method: Method,
    /// `None`: the dose model's immediate release. `Some`: the regimen's and one-off doses are
    /// intakes of this formulation ([`super::formulation`]).
    pub formulation: Option<Formulation>,
    /// The pump's program (with the pump formulation only).
    pub pump: Option<PumpProgram>,
}

impl SimulateRequest {
    /// The defaults for `patient`: no doses, 6 days, 1-minute samples, from the untreated
    /// equilibrium, Dormand–Prince 5(4).
    pub fn new(patient: PatientSpec) -> Self {
        SimulateRequest {
            patient,
            regimen: Regimen { items: vec![] },
            doses: vec![],
            days: DEFAULT_DAYS,
            dose_model: None,
            initial: Initial::Equilibrium,
            sample_min: DEFAULT_SAMPLE_MIN,
            method: Method::default(),
            formulation: None,
            pump: None,
        }
    }
}

/// A simulation.
#[derive(Debug, Clone)]
pub struct SimulateResult {
    pub patient: Patient,
    pub dose_model: DoseModel,
    pub days: u32,
    /// Every dose given, in time order.
    pub doses: Vec<DoseEvent>,
    pub trajectory: Trajectory,
    /// Free cortisol at each sample [µg/dL], if the patient's kinetics bind cortisol.
    pub cortisol_free_ug_dl: Option<Vec<f64>>,
}

/// Run `req` within `bounds` (the web's shorter runs and coarser sampling).
pub fn simulate(req: &SimulateRequest, bounds: &Bounds) -> Result<SimulateResult> {
    let patient = req.patient.build()?;
    let t_end = parse::days(req.days, bounds.days(MAX_DAYS))?;
    check_sample_min(req.sample_min, t_end, bounds)?;
    let mut doses = regimen_and_one_off(
        req.regimen.events(req.days),
        Field::Doses,
        &req.doses,
        req.days,
    )?;
    doses.sort_by(|a, b| a.t_min.total_cmp(&b.t_min));
    let x0 = parse::initial_state(&patient, req.initial).map_err(|e| req.patient.blame(e))?;
    let (dose_model, trajectory) = match req.formulation {
        None => {
            let dose_model = req.patient.dose_model(req.dose_model);
            if req.pump.is_some() {
                return Err(Error::setting(
                    Field::Rates,
                    "given without --formulation pump: a program of rates is the pump's",
                ));
            }
            let mut plant = Plant::new(&patient, dose_model);
            plant.options.method = req.method;
            let tr = integrate(&plant, x0, &doses, t_end, req.sample_min);
            (dose_model, tr.map_err(|e| req.patient.explain(e))?)
        }
        Some(f) => {
            let dose_model = super::formulation::dose_model(f, req.dose_model)?;
            let input = super::formulation::depot_input(f, &doses, req.pump.as_ref(), req.days)?;
            let depot = f.on_depot(&patient);
            let mut plant = Plant::new(&depot, dose_model);
            plant.options.method = req.method;
            let tr = simulate_input(&plant, x0, &input, t_end, req.sample_min);
            (dose_model, tr.map_err(|e| req.patient.explain(e))?)
        }
    };
    Ok(SimulateResult {
        cortisol_free_ug_dl: free_cortisol_ug_dl(&patient, &trajectory),
        patient,
        dose_model,
        days: req.days,
        doses,
        trajectory,
    })
}

/// Free cortisol [µg/dL] at each sample of `tr`, if `patient`'s kinetics bind cortisol.
pub fn free_cortisol_ug_dl(patient: &Patient, tr: &Trajectory) -> Option<Vec<f64>> {
    patient.kinetics.binding_params()?;
    tr.x.iter()
        .map(|x| patient.free_cortisol_ug_dl(x[2]))
        .collect()
}

fn check_sample_min(sample_min: f64, t_end: f64, bounds: &Bounds) -> Result<()> {
    if let Some((lo, hi)) = bounds.sample_min
        && !(sample_min.is_finite() && (lo..=hi).contains(&sample_min))
    {
        return Err(Error::setting(
            Field::SampleMin,
            format!("{sample_min}: expected a number of minutes from {lo} to {hi}"),
        ));
    }
    if !(sample_min.is_finite() && sample_min > 0.0) {
        return Err(Error::setting(
            Field::SampleMin,
            format!("{sample_min} min; expected a sample interval > 0 min"),
        ));
    }
    sample_grid(t_end, sample_min)
        .map(|_| ())
        .map_err(|e| Error::setting(Field::SampleMin, core_detail(e)))
}

/// Sum of doses per day (day 1 first) for `days` days [mg]; a dose at the run's last instant
/// counts on the last day.
pub fn daily_totals_mg(doses: &[DoseEvent], days: u32) -> Vec<f64> {
    let mut v = vec![0.0; days as usize];
    for e in doses {
        let d = (e.t_min / DAY_MIN).floor() as usize;
        if let Some(slot) = v.get_mut(d.min(days as usize - 1)) {
            *slot += e.dose_mg;
        }
    }
    v
}
