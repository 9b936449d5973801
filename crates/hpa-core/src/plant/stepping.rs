//! The simulated patient stepped in time, as a closed loop drives it: give a dose, integrate to
//! the next sample, recording every minute (a wrapper over [`Plant`]).

use crate::dosing::DoseModel;
use crate::error::Result;
use crate::model::{CORTISOL, State};
use crate::patient::Patient;
use crate::plant::simulate::{Plant, PlantState, Trajectory};

/// A patient's state at a time, with the trajectory so far.
#[derive(Debug, Clone)]
pub struct SteppingPlant<'a> {
    plant: Plant<'a>,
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
            plant: Plant::new(patient, dose_model),
            state: PlantState::new(x0),
            t_min: 0.0,
            trajectory,
        }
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
        self.plant.apply_dose(&mut self.state, dose_mg);
        let patient = self.plant.patient;
        self.trajectory.push(patient, t, self.state, dose_mg);
        let inside: Vec<f64> = (1..(t_next_min - t) as usize)
            .map(|m| t + m as f64)
            .collect();
        let (states, end) = self.plant.advance(self.state, t, t_next_min, &inside)?;
        for (ti, s) in inside.iter().zip(states) {
            self.trajectory.push(patient, *ti, s, 0.0);
        }
        self.state = end;
        self.t_min = t_next_min;
        Ok(())
    }

    /// The trajectory, closed with the state now (no dose).
    pub fn finish(mut self) -> Trajectory {
        let patient = self.plant.patient;
        self.trajectory.push(patient, self.t_min, self.state, 0.0);
        self.trajectory
    }
}
