//! The simulated patient stepped in time, as a closed loop drives it: give a dose, integrate to
//! the next sample, recording every minute (a wrapper over [`Plant`]); a pump's rate is a
//! constant release into the depot over the step.

use std::borrow::Cow;

use crate::dosing::{DoseModel, check_dose_mg};
use crate::error::{HpaError, Result, num};
use crate::model::{CORTISOL, State};
use crate::patient::Patient;
use crate::plant::simulate::{Plant, PlantState, SimOptions, Trajectory};

/// A patient's state at a time, with the trajectory so far. It borrows its patient
/// ([`SteppingPlant::new`]) or owns it ([`SteppingPlant::owned`], for front ends that keep a
/// plant between calls).
#[derive(Debug, Clone)]
pub struct SteppingPlant<'a> {
    patient: Cow<'a, Patient>,
    dose_model: DoseModel,
    options: SimOptions,
    state: PlantState,
    t_min: f64,
    trajectory: Trajectory,
}

impl<'a> SteppingPlant<'a> {
    /// The patient at t = 0 in hormone state `x0` with an empty gut; `expected_minutes` sizes
    /// the trajectory's buffers.
    pub fn new(
        patient: &'a Patient,
        dose_model: DoseModel,
        x0: State,
        expected_minutes: usize,
    ) -> Result<Self> {
        Self::with(Cow::Borrowed(patient), dose_model, x0, expected_minutes)
    }

    fn with(
        patient: Cow<'a, Patient>,
        dose_model: DoseModel,
        x0: State,
        expected_minutes: usize,
    ) -> Result<Self> {
        check_plausible(&patient, "closed loop", 0.0, &x0, 0.0)?;
        let mut trajectory = Trajectory::default();
        for v in [
            &mut trajectory.t_min,
            &mut trajectory.gut_mg,
            &mut trajectory.circadian,
            &mut trajectory.dose_mg,
        ] {
            v.reserve(expected_minutes);
        }
        trajectory.x.reserve(expected_minutes);
        Ok(SteppingPlant {
            patient,
            dose_model,
            options: SimOptions::default(),
            state: PlantState::new(x0),
            t_min: 0.0,
            trajectory,
        })
    }

    /// The same plant integrated with `options`.
    pub fn with_options(mut self, options: SimOptions) -> Self {
        self.options = options;
        self
    }

    /// Time now [min].
    pub fn t_min(&self) -> f64 {
        self.t_min
    }

    /// Cortisol now [µg/dL], before any dose at this instant.
    pub fn cortisol_ug_dl(&self) -> f64 {
        self.state.x[CORTISOL]
    }

    /// Give `dose_mg` now, then integrate to `t_next_min` (a whole number of minutes later),
    /// recording every minute from now (the dose in this minute's row) up to, not including,
    /// `t_next_min`.
    pub fn step(&mut self, dose_mg: f64, t_next_min: f64) -> Result<()> {
        self.step_released(dose_mg, 0.0, t_next_min)
    }

    /// As [`SteppingPlant::step`], with hydrocortisone released into the depot at the constant
    /// `release_mg_per_min` [mg/min] until `t_next_min` (a pump's rate; needs the oral depot).
    pub fn step_released(
        &mut self,
        dose_mg: f64,
        release_mg_per_min: f64,
        t_next_min: f64,
    ) -> Result<()> {
        let t = self.t_min;
        if !(release_mg_per_min.is_finite() && release_mg_per_min >= 0.0) {
            return Err(HpaError::input(
                "release",
                format!("{release_mg_per_min} mg/min; expected a finite rate >= 0"),
            ));
        }
        if release_mg_per_min > 0.0 && !self.dose_model.has_gut() {
            return Err(HpaError::input(
                "dose model",
                format!(
                    "{}: a pump needs the oral dose model's depot",
                    self.dose_model.name()
                ),
            ));
        }
        check_dose_mg("dose", dose_mg)?;
        let minutes = t_next_min - t;
        if !(minutes >= 1.0 && minutes.fract() == 0.0) {
            return Err(HpaError::input(
                "next time",
                format!("{t_next_min} min; expected a whole number of minutes after {t} min"),
            ));
        }
        let patient: &Patient = &self.patient;
        let mut plant = Plant::new(patient, self.dose_model);
        plant.options = self.options;
        plant.apply_dose(&mut self.state, dose_mg);
        self.trajectory.push(patient, t, self.state, dose_mg);
        let inside: Vec<f64> = (1..(t_next_min - t) as usize)
            .map(|m| t + m as f64)
            .collect();
        let (states, end) =
            plant.advance_released(self.state, t, t_next_min, &inside, release_mg_per_min)?;
        for (ti, s) in inside.iter().zip(states) {
            check_plausible(patient, "closed loop", *ti, &s.x, s.gut_mg)?;
            self.trajectory.push(patient, *ti, s, 0.0);
        }
        check_plausible(patient, "closed loop", t_next_min, &end.x, end.gut_mg)?;
        self.state = end;
        self.t_min = t_next_min;
        Ok(())
    }

    /// The trajectory, closed with the state now (no dose).
    pub fn finish(mut self) -> Trajectory {
        self.trajectory
            .push(&self.patient, self.t_min, self.state, 0.0);
        self.trajectory
    }

    /// The trajectory so far, without the state now.
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }
}

impl SteppingPlant<'static> {
    /// As [`SteppingPlant::new`], owning its patient.
    pub fn owned(
        patient: Patient,
        dose_model: DoseModel,
        x0: State,
        expected_minutes: usize,
    ) -> Result<Self> {
        Self::with(Cow::Owned(patient), dose_model, x0, expected_minutes)
    }
}

/// Largest hormone levels taken as physiology: CRH and ACTH [pg/mL], cortisol [µg/dL] (the
/// highest measured serum cortisol is about 100 µg/dL; these bounds are far above any), and
/// hydrocortisone in the gut [mg].
pub const PLAUSIBLE_MAX: [f64; 4] = [1e6, 1e6, 1e4, 1e4];

/// Check that a state of `patient` at `t_min` is finite and not absurd; the error names the
/// state, the time and the parameters most changed from the preset (their likely cause).
pub fn check_plausible(
    patient: &Patient,
    what: &str,
    t_min: f64,
    x: &State,
    gut_mg: f64,
) -> Result<()> {
    let names = ["CRH", "ACTH", "cortisol", "gut content"];
    let units = ["pg/mL", "pg/mL", "µg/dL", "mg"];
    let values = [x[0], x[1], x[2], gut_mg];
    let Some(i) = (0..4).find(|&i| !(values[i].is_finite() && values[i].abs() <= PLAUSIBLE_MAX[i]))
    else {
        return Ok(());
    };
    let changed = patient.changed_from_preset(3);
    let cause = if changed.is_empty() {
        format!("the {} preset itself", patient.preset.name())
    } else {
        format!(
            "the parameters furthest from the {} preset: {}",
            patient.preset.name(),
            changed.join(", ")
        )
    };
    Err(HpaError::numerical(
        what,
        format!(
            "{} reached {} {} at t = {t_min} min (above {} {}, outside any physiology); check {cause}",
            names[i],
            num(values[i]),
            units[i],
            num(PLAUSIBLE_MAX[i]),
            units[i]
        ),
    ))
}
