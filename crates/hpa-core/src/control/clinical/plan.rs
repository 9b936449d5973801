//! Choosing among the candidates of one decision: screen all by superposed dose responses,
//! simulate the best on the patient ([`super::Evaluation`]).

use super::Evaluation;
use super::candidates::Candidate;
use super::objective::{ClinicalWeights, ZoneGrid};
use super::predict::Model;
use crate::dosing::DoseEvent;
use crate::error::Result;
use crate::model::circadian::DAY_MIN;
use crate::plant::simulate::PlantState;

/// Relative margin by which a screened cost must beat the best simulated one to be simulated.
pub const SCREEN_TOLERANCE: f64 = 1e-3;

/// Most re-screens about the best simulated plan per decision.
pub const RELINEARIZE_ROUNDS: usize = 3;

/// Dose step of the local responses of a re-screen [mg].
pub const LOCAL_STEP_MG: f64 = 2.5;

/// Everything a decision's candidates are judged against.
#[derive(Debug, Clone, Copy)]
pub struct Judge<'a> {
    pub model: &'a Model,
    /// The model's state at the decision, before its dose.
    pub state: PlantState,
    /// Decision time [min] and its calendar day (0-based).
    pub t_min: f64,
    pub day: usize,
    /// Dosing slots of a day (clock [min]) and the decision's slot.
    pub slots: &'a [f64],
    pub slot: usize,
    /// Per-minute response to 1 mg at each slot [µg/dL per mg].
    pub responses: &'a [Vec<f64>],
    /// The zone on the horizon's grid.
    pub grid: &'a ZoneGrid,
    /// exp(estimated log-offset) at each grid point.
    pub multiplier: &'a [f64],
    pub weights: &'a ClinicalWeights,
    pub evaluation: Evaluation,
}

/// What screening adds responses to: the model's cortisol on the grid without the offset
/// [µg/dL] under `doses_mg` at the remaining slots (zero: the free response; else the previous
/// decision's simulated plan, when the patient followed it).
#[derive(Debug, Clone, PartialEq)]
pub struct Base {
    pub raw: Vec<f64>,
    pub doses_mg: Vec<f64>,
}

/// The choice.
#[derive(Debug, Clone, PartialEq)]
pub struct Choice {
    /// Index into the candidates.
    pub index: usize,
    /// Its cost (simulated, or screened under [`Evaluation::Linear`]).
    pub cost: f64,
    /// Its predicted cortisol on the grid [µg/dL], and the model's without the offset.
    pub cortisol: Vec<f64>,
    pub raw: Vec<f64>,
    /// Candidates screened and simulated.
    pub screened: usize,
    pub simulated: usize,
}

impl Judge<'_> {
    /// The doses of `c` in the horizon: today's remaining slots. (The horizon ends when the
    /// next day's first dose takes over; the next day's regimen only has to meet the rules.)
    pub fn events(&self, c: &Candidate) -> Vec<DoseEvent> {
        let today = self.day as f64 * DAY_MIN;
        self.slots[self.slot..]
            .iter()
            .zip(&c.today)
            .filter(|(_, d)| **d > 0.0)
            .map(|(&s, &d)| DoseEvent {
                t_min: today + s,
                dose_mg: d,
            })
            .collect()
    }

    fn cost(&self, c: &Candidate, cortisol: &[f64]) -> f64 {
        let mg: f64 = self.events(c).iter().map(|e| e.dose_mg).sum();
        self.grid.cost(cortisol, self.weights) + self.weights.dose_per_mg * mg
    }

    /// The candidate's cortisol simulated on the model: (with the offset, without).
    pub fn simulate(&self, c: &Candidate) -> Result<(Vec<f64>, Vec<f64>)> {
        let raw = self
            .model
            .cortisol(self.state, self.t_min, &self.events(c), &self.grid.t_min)?;
        let with = raw
            .iter()
            .zip(self.multiplier)
            .map(|(a, m)| a * m)
            .collect();
        Ok((with, raw))
    }

    /// The free response: the model's cortisol on the grid without further doses.
    pub fn free(&self) -> Result<Base> {
        Ok(Base {
            raw: self
                .model
                .cortisol(self.state, self.t_min, &[], &self.grid.t_min)?,
            doses_mg: vec![0.0; self.slots.len() - self.slot],
        })
    }

    /// Choose among `candidates` (not empty), screening from `base` (the free response when
    /// `None`).
    ///
    /// [`Evaluation::Screened`] screens along the orbit, simulates the best, then re-screens
    /// about the best simulated plan (its own dose responses, [`Judge::local`]) until the
    /// re-screen finds nothing better to simulate or [`RELINEARIZE_ROUNDS`] are spent: under
    /// CBG binding cortisol is not linear in the doses, and responses taken at one regimen
    /// misrank plans far from it.
    pub fn choose(&self, candidates: &[Candidate], base: Option<Base>) -> Result<Choice> {
        let base = match base {
            Some(b) => b,
            None => self.free()?,
        };
        let rows = self.orbit_rows();
        let screened = self.screen(candidates, &base, &rows);
        let n = screened.len();
        let limit = match self.evaluation {
            Evaluation::Linear => {
                let (cost, index, cortisol) = screened.into_iter().next().expect("not empty");
                let raw = cortisol
                    .iter()
                    .zip(self.multiplier)
                    .map(|(c, m)| c / m)
                    .collect();
                return Ok(Choice {
                    index,
                    cost,
                    cortisol,
                    raw,
                    screened: n,
                    simulated: 0,
                });
            }
            Evaluation::Exhaustive => n,
            Evaluation::Screened { max_simulated } => max_simulated.min(n),
        };
        let mut done = vec![false; n];
        let mut best = None;
        self.verify(candidates, &screened, limit, &mut done, &mut best)?;
        if matches!(self.evaluation, Evaluation::Screened { .. }) {
            for _ in 0..RELINEARIZE_ROUNDS {
                let b = best.as_ref().expect("at least one candidate is simulated");
                let (base, rows) = self.local(&candidates[b.index], &b.raw)?;
                let rescreened = self.screen(candidates, &base, &rows);
                let before = b.index;
                let left = limit.saturating_sub(done.iter().filter(|d| **d).count());
                if left == 0
                    || self.verify(candidates, &rescreened, left, &mut done, &mut best)? == 0
                    || best.as_ref().is_some_and(|b| b.index == before)
                {
                    break;
                }
            }
        }
        let mut b: Choice = best.expect("at least one candidate is simulated");
        b.screened = n;
        b.simulated = done.iter().filter(|d| **d).count();
        Ok(b)
    }

    /// Response of the grid to 1 mg at each of today's remaining slots, from the orbit's
    /// per-minute responses [µg/dL per mg].
    fn orbit_rows(&self) -> Vec<Vec<f64>> {
        let today = self.day as f64 * DAY_MIN;
        (self.slot..self.slots.len())
            .map(|j| {
                let te = today + self.slots[j];
                self.grid
                    .t_min
                    .iter()
                    .map(|&t| {
                        let lag = (t - te).round();
                        if lag < 0.0 {
                            0.0
                        } else {
                            self.responses[j].get(lag as usize).copied().unwrap_or(0.0)
                        }
                    })
                    .collect()
            })
            .collect()
    }

    /// The base and rows of a re-screen about `c` (its simulated cortisol without the offset,
    /// `raw`): each row the secant of the model's cortisol over [`LOCAL_STEP_MG`] more at one
    /// of today's slots.
    fn local(&self, c: &Candidate, raw: &[f64]) -> Result<(Base, Vec<Vec<f64>>)> {
        let rows = (0..c.today.len())
            .map(|k| {
                let mut today = c.today.clone();
                today[k] += LOCAL_STEP_MG;
                let bumped = Candidate {
                    today,
                    regimen: c.regimen.clone(),
                };
                let y = self.model.cortisol(
                    self.state,
                    self.t_min,
                    &self.events(&bumped),
                    &self.grid.t_min,
                )?;
                Ok(y.iter()
                    .zip(raw)
                    .map(|(a, b)| (a - b) / LOCAL_STEP_MG)
                    .collect())
            })
            .collect::<Result<Vec<Vec<f64>>>>()?;
        let base = Base {
            raw: raw.to_vec(),
            doses_mg: c.today.clone(),
        };
        Ok((base, rows))
    }

    /// Every candidate's screened (cost, index, cortisol with the offset), best first.
    fn screen(
        &self,
        candidates: &[Candidate],
        base: &Base,
        rows: &[Vec<f64>],
    ) -> Vec<(f64, usize, Vec<f64>)> {
        let mut screened: Vec<(f64, usize, Vec<f64>)> = candidates
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let mut y = base.raw.clone();
                for ((row, &d), &b) in rows.iter().zip(&c.today).zip(&base.doses_mg) {
                    let d = d - b;
                    if d != 0.0 {
                        for (v, u) in y.iter_mut().zip(row) {
                            *v += d * u;
                        }
                    }
                }
                for (v, m) in y.iter_mut().zip(self.multiplier) {
                    *v *= m;
                }
                (self.cost(c, &y), i, y)
            })
            .collect();
        screened.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        screened
    }

    /// Simulate the not yet simulated candidates of `screened` in its order, at most `limit`
    /// of them, keeping the best in `best`; the count simulated. Stops (except
    /// [`Evaluation::Exhaustive`]) when no screened cost is clearly (by more than the
    /// screening's own error on a plant linear in the doses) below the best simulated one.
    fn verify(
        &self,
        candidates: &[Candidate],
        screened: &[(f64, usize, Vec<f64>)],
        limit: usize,
        done: &mut [bool],
        best: &mut Option<Choice>,
    ) -> Result<usize> {
        let mut simulated = 0;
        for (screened_cost, index, _) in screened {
            if simulated == limit {
                break;
            }
            if let Some(b) = best.as_ref()
                && self.evaluation != Evaluation::Exhaustive
                && *screened_cost >= b.cost - SCREEN_TOLERANCE * (1.0 + b.cost.abs())
            {
                break;
            }
            if done[*index] {
                continue;
            }
            let (cortisol, raw) = self.simulate(&candidates[*index])?;
            done[*index] = true;
            simulated += 1;
            let cost = self.cost(&candidates[*index], &cortisol);
            if best.as_ref().is_none_or(|b| cost < b.cost) {
                *best = Some(Choice {
                    index: *index,
                    cost,
                    cortisol,
                    raw,
                    screened: 0,
                    simulated: 0,
                });
            }
        }
        Ok(simulated)
    }
}
