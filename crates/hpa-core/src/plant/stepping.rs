//! The simulated patient stepped in time, as a closed loop drives it: give a dose, integrate to
//! the next sample, recording every minute (a wrapper over [`Plant`]).

use std::borrow::Cow;

use crate::dosing::{DoseModel, check_dose_mg};
use crate::error::{HpaError, Result};
use crate::model::{CORTISOL, State};
use crate::patient::Patient;
use crate::plant::simulate::{Plant, PlantState, Trajectory};

/// A patient's state at a time, with the trajectory so far. It borrows its patient
/// ([`SteppingPlant::new`]) or owns it ([`SteppingPlant::owned`], for front ends that keep a
/// plant between calls).
#[derive(Debug, Clone)]
pub struct SteppingPlant<'a> {
    patient: Cow<'a, Patient>,
    dose_model: DoseModel,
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
    ) -> Self {
        Self::with(Cow::Borrowed(patient), dose_model, x0, expected_minutes)
    }

    fn with(
        patient: Cow<'a, Patient>,
        dose_model: DoseModel,
        x0: State,
        expected_minutes: usize,
    ) -> Self {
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
        SteppingPlant {
            patient,
            dose_model,
            state: PlantState::new(x0),
            t_min: 0.0,
            trajectory,
        }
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
        let t = self.t_min;
        check_dose_mg("dose", dose_mg)?;
        let minutes = t_next_min - t;
        if !(minutes >= 1.0 && minutes.fract() == 0.0) {
            return Err(HpaError::input(
                "next time",
                format!("{t_next_min} min; expected a whole number of minutes after {t} min"),
            ));
        }
        let patient: &Patient = &self.patient;
        let plant = Plant::new(patient, self.dose_model);
        plant.apply_dose(&mut self.state, dose_mg);
        self.trajectory.push(patient, t, self.state, dose_mg);
        let inside: Vec<f64> = (1..(t_next_min - t) as usize)
            .map(|m| t + m as f64)
            .collect();
        let (states, end) = plant.advance(self.state, t, t_next_min, &inside)?;
        for (ti, s) in inside.iter().zip(states) {
            self.trajectory.push(patient, *ti, s, 0.0);
        }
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
    ) -> Self {
        Self::with(Cow::Owned(patient), dose_model, x0, expected_minutes)
    }
}
