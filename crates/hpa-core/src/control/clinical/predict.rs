//! The clinical design's prediction: the patient's own simulator (the plant's public API),
//! run from the controller's model state, and dose responses taken from it along the current
//! regimen's orbit to screen many candidates at once.
//!
//! A candidate's cortisol is screened by superposition, ĉ(t) = F(t) + Σₑ Dₑ·Uⱼ₍ₑ₎(t − tₑ): F the
//! free response from the state now (one simulation), Uⱼ the response to 1 mg at slot j on the
//! current regimen's orbit (a secant over [`RESPONSE_DOSE_MG`], computed once at design). This
//! is the plant linearized along its daily orbit — exact when cortisol is linear in the doses,
//! as in the seed's eq. 3 — and the best candidates are then simulated on the plant itself.

use crate::dosing::{DoseEvent, DoseModel};
use crate::error::{HpaError, Result};
use crate::model::CORTISOL;
use crate::model::circadian::DAY_MIN;
use crate::patient::Patient;
use crate::plant::simulate::{Plant, PlantState, SimOptions};

/// Size of the dose whose response is taken per mg [mg].
pub const RESPONSE_DOSE_MG: f64 = 5.0;

/// The patient the controller plans with, integrated at the planning tolerance.
#[derive(Debug, Clone)]
pub struct Model {
    pub patient: Patient,
    pub dose_model: DoseModel,
    pub options: SimOptions,
}

impl Model {
    fn plant(&self) -> Plant<'_> {
        Plant {
            patient: &self.patient,
            dose_model: self.dose_model,
            options: self.options,
        }
    }

    /// Cortisol at `times_min` (ascending, each ≥ `t0_min`) from `s0` at `t0_min` under `doses`
    /// (each at or after `t0_min`, in time order); a sample at the instant of a dose sees it.
    pub fn cortisol(
        &self,
        s0: PlantState,
        t0_min: f64,
        doses: &[DoseEvent],
        times_min: &[f64],
    ) -> Result<Vec<f64>> {
        Ok(self
            .states(s0, t0_min, doses, times_min)?
            .iter()
            .map(|s| s.x[CORTISOL])
            .collect())
    }

    /// The states at `times_min` (as [`Model::cortisol`]).
    pub fn states(
        &self,
        s0: PlantState,
        t0_min: f64,
        doses: &[DoseEvent],
        times_min: &[f64],
    ) -> Result<Vec<PlantState>> {
        let plant = self.plant();
        let mut out = Vec::with_capacity(times_min.len());
        let (mut s, mut t) = (s0, t0_min);
        let mut d = 0;
        let mut k = 0;
        let Some(&t_last) = times_min.last() else {
            return Ok(out);
        };
        loop {
            while d < doses.len() && doses[d].t_min <= t {
                plant.apply_dose(&mut s, doses[d].dose_mg);
                d += 1;
            }
            while k < times_min.len() && times_min[k] <= t {
                out.push(s);
                k += 1;
            }
            if k == times_min.len() {
                return Ok(out);
            }
            let t_next = doses
                .get(d)
                .map_or(t_last, |e| e.t_min.min(t_last))
                .min(t + DAY_MIN);
            let inside: Vec<f64> = times_min[k..]
                .iter()
                .copied()
                .take_while(|&x| x < t_next)
                .collect();
            let (states, end) = plant.advance(s, t, t_next, &inside)?;
            k += states.len();
            out.extend(states);
            s = end;
            t = t_next;
        }
    }

    /// The state at `t1_min` from `s0` at `t0_min` after a dose of `dose_mg` at `t0_min`.
    pub fn advance(
        &self,
        s0: PlantState,
        t0_min: f64,
        dose_mg: f64,
        t1_min: f64,
    ) -> Result<PlantState> {
        let plant = self.plant();
        let mut s = s0;
        plant.apply_dose(&mut s, dose_mg);
        let mut t = t0_min;
        while t < t1_min {
            let t_next = (t + DAY_MIN).min(t1_min);
            s = plant.advance(s, t, t_next, &[])?.1;
            t = t_next;
        }
        Ok(s)
    }

    /// Responses of cortisol to 1 mg at each of `slots` on the orbit of `regimen` (one dose per
    /// slot, daily) from `s0` at 00:00 of day 1, one value per minute for `minutes` minutes
    /// after the dose [µg/dL per mg]: the secant over an extra [`RESPONSE_DOSE_MG`].
    pub fn slot_responses(
        &self,
        s0: PlantState,
        slots: &[f64],
        regimen: &[f64],
        minutes: usize,
    ) -> Result<Vec<Vec<f64>>> {
        let Some(&last_slot) = slots.last() else {
            return Ok(vec![]);
        };
        let t_end = last_slot + minutes as f64;
        let days = (t_end / DAY_MIN).ceil() as u32 + 1;
        let base_doses = regimen_events(slots, regimen, days);
        let grid: Vec<f64> = (0..=t_end as usize).map(|m| m as f64).collect();
        let base_states = self.states(s0, 0.0, &base_doses, &grid)?;
        let base: Vec<f64> = base_states.iter().map(|s| s.x[CORTISOL]).collect();
        slots
            .iter()
            .map(|&c| {
                // From the orbit's state at the slot (its own dose given), 1 mg·RESPONSE_DOSE_MG more.
                let i = c as usize;
                let mut doses = vec![DoseEvent {
                    t_min: c,
                    dose_mg: RESPONSE_DOSE_MG,
                }];
                doses.extend(base_doses.iter().copied().filter(|d| d.t_min > c));
                let times = &grid[i..i + minutes];
                let with = self.cortisol(base_states[i], c, &doses, times)?;
                Ok(with
                    .iter()
                    .zip(&base[c as usize..])
                    .map(|(a, b)| (a - b) / RESPONSE_DOSE_MG)
                    .collect())
            })
            .collect()
    }

    /// The state at 00:00 after `days` days of `regimen` on `slots` from the equilibrium of the
    /// averaged patient under the regimen's mean input: a patient who has been on it.
    pub fn on_regimen(&self, slots: &[f64], regimen: &[f64], days: u32) -> Result<PlantState> {
        let total: f64 = regimen.iter().sum();
        let u = self.dose_model.mean_input_rate(&self.patient.dose, total);
        let x = crate::design::equilibrium::equilibrium_with_input(&self.patient, u)
            .or_else(|_| crate::design::equilibrium::equilibrium(&self.patient))?
            .state;
        let doses = regimen_events(slots, regimen, days);
        let end = f64::from(days) * DAY_MIN;
        let s = self
            .states(PlantState::new(x), 0.0, &doses, &[end])?
            .pop()
            .ok_or_else(|| HpaError::numerical("clinical design", "no state at the start"))?;
        Ok(s)
    }
}

/// The doses of a daily regimen (one per slot) on days 1..=days.
pub fn regimen_events(slots: &[f64], regimen: &[f64], days: u32) -> Vec<DoseEvent> {
    (0..days)
        .flat_map(|d| {
            slots
                .iter()
                .zip(regimen)
                .filter(|(_, mg)| **mg > 0.0)
                .map(move |(&c, &mg)| DoseEvent {
                    t_min: f64::from(d) * DAY_MIN + c,
                    dose_mg: mg,
                })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dosing::Regimen;
    use crate::patient::Preset;
    use crate::plant::simulate::{simulate, states_at};

    fn model(preset: Preset, dm: DoseModel) -> Model {
        Model {
            patient: Patient::preset(preset),
            dose_model: dm,
            options: SimOptions::default(),
        }
    }

    /// [`model`] with linear kinetics (the seed's eq. 3, linear in the dose).
    fn linear_model(preset: Preset, dm: DoseModel) -> Model {
        let mut m = model(preset, dm);
        m.patient = m
            .patient
            .with_kinetics(crate::kinetics::Kinetics::Linear)
            .unwrap();
        m
    }

    #[test]
    fn the_prediction_is_the_plant_simulator_from_any_start() {
        // Against the plant's own simulator from t = 0 (a different code path), read at the
        // minutes of a later window.
        for dm in [DoseModel::Bolus, DoseModel::Oral] {
            let m = model(Preset::PrimaryHc, dm);
            let plant = Plant::new(&m.patient, dm);
            let x0 = PlantState::new(
                crate::design::equilibrium::equilibrium(&m.patient)
                    .unwrap()
                    .state,
            );
            let doses = Regimen::hc20().events(2);
            let tr = simulate(&plant, x0, &doses, 2880.0, 1.0).unwrap();
            // Restart at 10:00 of day 1 from the simulator's state there.
            let t0 = 600.0;
            let s0 = states_at(&plant, x0, &doses, &[t0]).unwrap()[0];
            let later: Vec<DoseEvent> = doses.iter().copied().filter(|d| d.t_min >= t0).collect();
            let times: Vec<f64> = (0..=30).map(|i| t0 + 60.0 * f64::from(i)).collect();
            let got = m.cortisol(s0, t0, &later, &times).unwrap();
            for (t, c) in times.iter().zip(&got) {
                let want = tr.x[*t as usize][CORTISOL];
                assert!(
                    (c - want).abs() < 1e-7 * want.max(1.0),
                    "{dm:?} {t}: {c} vs {want}"
                );
            }
        }
    }

    /// The largest error of the orbit's responses predicting another regimen on `m`.
    fn superposition_error(m: &Model) -> (f64, Vec<Vec<f64>>) {
        let slots = [450.0, 720.0, 1020.0];
        let base = [10.0, 5.0, 5.0];
        let s0 = m.on_regimen(&slots, &base, 2).unwrap();
        let u = m.slot_responses(s0, &slots, &base, 2880).unwrap();
        let grid: Vec<f64> = (0..2880).map(f64::from).collect();
        let f = m
            .cortisol(s0, 0.0, &regimen_events(&slots, &base, 2), &grid)
            .unwrap();
        let other = [15.0, 2.5, 7.5];
        let exact = m
            .cortisol(s0, 0.0, &regimen_events(&slots, &other, 2), &grid)
            .unwrap();
        let mut worst = 0.0f64;
        for (i, t) in grid.iter().enumerate() {
            let mut c = f[i];
            for d in 0..2 {
                for j in 0..3 {
                    let te = f64::from(d) * DAY_MIN + slots[j];
                    if *t >= te {
                        c += (other[j] - base[j]) * u[j][(t - te) as usize];
                    }
                }
            }
            worst = worst.max((c - exact[i]).abs());
        }
        (worst, u)
    }

    #[test]
    fn dose_responses_superpose_exactly_without_feedback_and_nearly_with_it() {
        // Seed eq. 3 is linear in the dose: without cortisol's feedback on CRH and ACTH
        // (k0 = rho = 0) the orbit's responses predict another regimen on the plant exactly (to
        // the integrator's 1e-10). Primary AI's feedback reaches cortisol only through
        // k2·ACTH, so there the prediction is off by at most 0.05 µg/dL — what the simulation of
        // the best candidates corrects.
        let mut free = linear_model(Preset::PrimaryHc, DoseModel::Oral);
        for k in ["k0", "rho"] {
            free.patient.set_param(k, 0.0).unwrap();
        }
        let (worst, _) = superposition_error(&free);
        assert!(worst < 1e-6, "{worst}");
        let m = linear_model(Preset::PrimaryHc, DoseModel::Oral);
        let (worst, u) = superposition_error(&m);
        assert!(worst < 0.05 && worst > 1e-3, "{worst}");
        // The oral response starts at 0 and peaks about an hour after the dose.
        let peak = (0..600)
            .max_by(|&a, &b| u[0][a].total_cmp(&u[0][b]))
            .unwrap();
        assert!(u[0][0].abs() < 1e-12 && (40..120).contains(&peak), "{peak}");
    }
}
