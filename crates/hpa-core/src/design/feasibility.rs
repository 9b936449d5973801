//! Can the limits sustain the reference? The highest daily-mean cortisol a daily amount of
//! hydrocortisone can hold, from the circadian-averaged model.

use crate::design::equilibrium::equilibrium_with_input;
use crate::dosing::DoseModel;
use crate::error::Result;
use crate::model::CORTISOL;
use crate::patient::Patient;

/// The answer of the design to "can this reference be followed under these limits?".
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feasibility {
    /// The reference's daily mean is at most the highest sustainable level.
    pub feasible: bool,
    /// Daily mean of the reference [µg/dL].
    pub reference_mean_ug_dl: f64,
    /// Highest sustainable daily-mean cortisol [µg/dL] (see [`highest_sustainable_cortisol`]).
    pub highest_sustainable_ug_dl: f64,
    /// Most hydrocortisone the limits let be given per day [mg].
    pub deliverable_daily_mg: f64,
    /// Daily-mean cortisol of the untreated patient [µg/dL] (the equilibrium without input).
    pub untreated_ug_dl: f64,
}

impl Feasibility {
    /// Compare the reference's daily mean with what `daily_mg` a day can sustain.
    pub fn assess(
        patient: &Patient,
        dose_model: DoseModel,
        daily_mg: f64,
        reference_mean_ug_dl: f64,
    ) -> Result<Self> {
        let highest = highest_sustainable_cortisol(patient, dose_model, daily_mg)?;
        let untreated = highest_sustainable_cortisol(patient, dose_model, 0.0)?;
        Ok(Feasibility {
            untreated_ug_dl: untreated,
            feasible: reference_mean_ug_dl <= highest + 1e-9,
            reference_mean_ug_dl,
            highest_sustainable_ug_dl: highest,
            deliverable_daily_mg: daily_mg,
        })
    }
}

/// Highest sustainable daily-mean cortisol [µg/dL]: the equilibrium of the circadian-averaged
/// model when `daily_mg` is spread evenly over the day as a constant input
/// (kappa·F·daily/1440 µg/dL/min). Any schedule of doses with that daily total gives about
/// the same daily mean at its periodic steady state (exactly so for the linear cortisol
/// elimination of eq. 3 when the endogenous production is small, as in primary AI).
pub fn highest_sustainable_cortisol(
    patient: &Patient,
    dose_model: DoseModel,
    daily_mg: f64,
) -> Result<f64> {
    let u = dose_model.mean_input_rate(&patient.dose, daily_mg);
    Ok(equilibrium_with_input(patient, u)?.state[CORTISOL])
}
