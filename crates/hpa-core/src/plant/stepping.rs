//! The simulated patient stepped in time, as a closed loop drives it: give a dose, integrate to
//! the next sample, recording every minute (a wrapper over [`Plant`]); a pump's rate is a
//! constant release into the depot over the step.

use std::borrow::Cow;

use crate::dosing::{DoseModel, check_dose_mg};
use crate::error::{HpaError, Result, num};
use crate::model::{CORTISOL, State};
use crate::patient::Patient;
use crate::plant::simulate::{
    Continuation, FirstStep, Plant, PlantState, Rows, SimOptions, Trajectory,
};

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
    /// The minutes recorded inside the step being integrated (kept between steps).
    minutes: Vec<f64>,
    /// The last full step of the integration before, for the next one.
    carried: Option<Carried>,
}

/// What an integration hands on ([`Continuation`]), the release it ran under [mg/min] and the
/// state it ended in.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Carried {
    next: Continuation,
    release_mg_per_min: f64,
    end: PlantState,
}

/// How the next integration starts from `state`: with the step the one before ended on when
/// nothing jumps between them (no dose, the same release), and with its rates of change at the
/// end as well when the state is that end bit for bit; else with an estimated step.
fn first_step(
    carried: Option<Carried>,
    dose_mg: f64,
    release_mg_per_min: f64,
    state: &PlantState,
) -> FirstStep {
    let bits = |s: &PlantState| [s.x[0], s.x[1], s.x[2], s.gut_mg].map(f64::to_bits);
    match carried {
        Some(c) if dose_mg == 0.0 && c.release_mg_per_min == release_mg_per_min => {
            match c.next.rate {
                Some(rate) if bits(&c.end) == bits(state) => FirstStep::Continued {
                    step_min: c.next.step_min,
                    rate,
                },
                _ => FirstStep::Length(c.next.step_min),
            }
        }
        _ => FirstStep::Estimated,
    }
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
        let trajectory = Trajectory::with_capacity(expected_minutes);
        Ok(SteppingPlant {
            patient,
            dose_model,
            options: SimOptions::default(),
            state: PlantState::new(x0),
            t_min: 0.0,
            trajectory,
            minutes: Vec::new(),
            carried: None,
        })
    }

    /// The same plant integrated with `options`.
    pub fn with_options(mut self, options: SimOptions) -> Self {
        self.options = options;
        self
    }

    /// The simulated patient.
    pub fn patient(&self) -> &Patient {
        &self.patient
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
        self.trajectory.push(t, self.state, dose_mg);
        self.minutes.clear();
        self.minutes
            .extend((1..(t_next_min - t) as usize).map(|m| t + m as f64));
        let first = first_step(self.carried, dose_mg, release_mg_per_min, &self.state);
        let start = self.trajectory.t_min.len();
        let mut rows = Rows::new(&mut self.trajectory, &self.minutes);
        let run = plant.advance_into(
            self.state,
            t,
            t_next_min,
            &mut rows,
            release_mg_per_min,
            first,
        );
        // A failed integration leaves no rows of its own behind.
        let (end, next) = run.inspect_err(|_| self.trajectory.truncate(start))?;
        self.carried = next.map(|next| Carried {
            next,
            release_mg_per_min,
            end,
        });
        let tr = &mut self.trajectory;
        for i in start..tr.t_min.len() {
            if let Err(e) =
                check_plausible(patient, "closed loop", tr.t_min[i], &tr.x[i], tr.gut_mg[i])
            {
                tr.truncate(i);
                return Err(e);
            }
        }
        check_plausible(patient, "closed loop", t_next_min, &end.x, end.gut_mg)?;
        self.state = end;
        self.t_min = t_next_min;
        Ok(())
    }

    /// The trajectory, closed with the state now (no dose).
    pub fn finish(mut self) -> Trajectory {
        self.trajectory.push(self.t_min, self.state, 0.0);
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
/// Called at every integrated minute of a closed loop: the check itself is four comparisons.
#[inline]
pub fn check_plausible(
    patient: &Patient,
    what: &str,
    t_min: f64,
    x: &State,
    gut_mg: f64,
) -> Result<()> {
    let values = [x[0], x[1], x[2], gut_mg];
    match (0..4).find(|&i| !plausible(values[i], PLAUSIBLE_MAX[i])) {
        None => Ok(()),
        Some(i) => implausible(patient, what, t_min, i, values[i]),
    }
}

/// |v| within `max` (NaN fails the comparison, ±∞ the bound).
#[inline]
fn plausible(v: f64, max: f64) -> bool {
    v.abs() <= max
}

/// The error of [`check_plausible`] for state `i` at `value`.
#[cold]
fn implausible(patient: &Patient, what: &str, t_min: f64, i: usize, value: f64) -> Result<()> {
    let names = ["CRH", "ACTH", "cortisol", "gut content"];
    let units = ["pg/mL", "pg/mL", "µg/dL", "mg"];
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
            num(value),
            units[i],
            num(PLAUSIBLE_MAX[i]),
            units[i]
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::equilibrium::equilibrium;
    use crate::dosing::DoseEvent;
    use crate::patient::Preset;
    use crate::plant::simulate::{Method, simulate};

    #[test]
    fn a_step_is_carried_only_when_nothing_jumps_and_its_rates_only_from_its_end() {
        let end = PlantState {
            x: [1.0, 2.0, 3.0],
            gut_mg: 0.0,
        };
        let rate = [0.5; 4];
        let c = |rate| {
            Some(Carried {
                next: Continuation {
                    step_min: 7.5,
                    rate,
                },
                release_mg_per_min: 0.01,
                end,
            })
        };
        let continued = FirstStep::Continued {
            step_min: 7.5,
            rate,
        };
        assert_eq!(first_step(c(Some(rate)), 0.0, 0.01, &end), continued);
        assert_eq!(first_step(c(None), 0.0, 0.01, &end), FirstStep::Length(7.5));
        // Another state, even by the sign of a zero: the step only.
        let signed = PlantState {
            gut_mg: -0.0,
            ..end
        };
        let moved = PlantState {
            x: [1.0, 2.0, 3.0 + 1e-15],
            ..end
        };
        for state in [signed, moved] {
            assert_eq!(
                first_step(c(Some(rate)), 0.0, 0.01, &state),
                FirstStep::Length(7.5)
            );
        }
        assert_eq!(
            first_step(c(Some(rate)), 2.5, 0.01, &end),
            FirstStep::Estimated
        );
        assert_eq!(
            first_step(c(Some(rate)), 0.0, 0.02, &end),
            FirstStep::Estimated
        );
        assert_eq!(first_step(None, 0.0, 0.01, &end), FirstStep::Estimated);
    }

    /// Largest error of `a` against `b` over every minute and hormone, relative (to 1e-3 at
    /// least).
    fn largest_error(a: &Trajectory, b: &Trajectory) -> f64 {
        assert_eq!(a.t_min, b.t_min);
        assert_eq!(a.dose_mg, b.dose_mg);
        let rel = |x: &State, y: &State| {
            (0..3).fold(0.0f64, |m, k| {
                m.max((x[k] - y[k]).abs() / y[k].abs().max(1e-3))
            })
        };
        a.x.iter().zip(&b.x).fold(0.0, |m, (x, y)| m.max(rel(x, y)))
    }

    /// Stepped hour by hour as a closed loop steps it (each dose-free hour starting with the
    /// step the hour before ended on, each dose with an estimated one), against one tight
    /// integration of the same doses: no less accurate than one integration at the same
    /// tolerance (whose error, largest just after a dose, is the dense output's).
    #[test]
    fn hourly_pieces_with_carried_steps_are_as_accurate_as_one_integration() {
        let patient = Patient::preset(Preset::PrimaryHc);
        let x0 = equilibrium(&patient).unwrap().state;
        let doses = [(480.0, 10.0), (840.0, 5.0), (1200.0, 5.0), (1920.0, 10.0)];
        let dose_at = |t: f64| doses.iter().find(|d| d.0 == t).map_or(0.0, |d| d.1);
        let events: Vec<DoseEvent> = doses
            .iter()
            .map(|&(t_min, dose_mg)| DoseEvent { t_min, dose_mg })
            .collect();
        let one = |options: SimOptions| {
            let plant = Plant {
                patient: &patient,
                dose_model: DoseModel::Oral,
                options,
            };
            simulate(&plant, PlantState::new(x0), &events, 2880.0, 1.0).unwrap()
        };
        let tight = one(SimOptions {
            method: Method::Dop853,
            rtol: 1e-12,
            atol: 1e-14,
        });
        for rtol in [1e-5, 1e-8] {
            let options = SimOptions {
                rtol,
                atol: rtol * 1e-3,
                ..SimOptions::default()
            };
            let mut plant = SteppingPlant::new(&patient, DoseModel::Oral, x0, 2 * 1440 + 1)
                .unwrap()
                .with_options(options);
            for hour in 0..48 {
                let t = f64::from(hour) * 60.0;
                plant.step(dose_at(t), t + 60.0).unwrap();
            }
            let stepped = largest_error(&plant.finish(), &tight);
            let whole = largest_error(&one(options), &tight);
            assert!(
                stepped <= 1.5 * whole && stepped < 1e3 * rtol,
                "rtol {rtol:e}: stepped {stepped:e}, one integration {whole:e}"
            );
        }
    }
}
