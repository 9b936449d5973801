//! The periodic steady state of a daily regimen: the state s at 00:00 that one day of the
//! regimen brings back to itself, Φ(s) = s, where Φ is the one-day flow of the simulated patient
//! ([`super::simulate`]) with the regimen's doses. Starting there, day 1 of a run is a day like
//! every other on that regimen instead of a loading day from the untreated state.
//!
//! Solved by Newton's method on g(s) = Φ(s) − s with a central finite-difference Jacobian of Φ
//! (4 × 4: CRH, ACTH, cortisol, gut), started from the equilibrium of the circadian-averaged
//! model with the regimen's daily total as a constant input. The slowest mode of primary AI
//! decays by only about 20 % a day, so iterating Φ itself would need about a hundred days.

use nalgebra::{Matrix4, Vector4};

use super::simulate::{Plant, PlantState, states_at};
use crate::design::equilibrium::{equilibrium, equilibrium_with_input};
use crate::dosing::{DoseModel, Regimen};
use crate::error::{HpaError, Result};
use crate::model::circadian::DAY_MIN;

/// Relative size of g at which Newton stops (per component, against max(|s|, 1e-3)).
const TOLERANCE: f64 = 1e-9;
/// Newton iterations allowed.
const MAX_ITERATIONS: usize = 30;

fn vec4(s: &PlantState) -> Vector4<f64> {
    Vector4::new(s.x[0], s.x[1], s.x[2], s.gut_mg)
}

fn state4(v: &Vector4<f64>) -> PlantState {
    PlantState {
        x: [v[0], v[1], v[2]],
        gut_mg: v[3],
    }
}

/// Φ(s): the state at 24:00 after one day of `regimen` from `s` at 00:00 (before any dose of
/// the next day).
pub fn one_day(plant: &Plant, regimen: &Regimen, s: PlantState) -> Result<PlantState> {
    let events = regimen.events(1);
    Ok(states_at(plant, s, &events, &[DAY_MIN])?[0])
}

/// Scale of each component for the convergence test and the difference steps.
fn scale(v: &Vector4<f64>) -> Vector4<f64> {
    v.map(|x| x.abs().max(1e-3))
}

/// The periodic steady state of `regimen` for `plant`: the state at 00:00 (before that
/// instant's doses) that one day of the regimen reproduces to [`TOLERANCE`] relative.
pub fn periodic_steady_state(plant: &Plant, regimen: &Regimen) -> Result<PlantState> {
    let p = plant.patient;
    let f = match plant.dose_model {
        DoseModel::Bolus => 1.0,
        DoseModel::Oral => p.dose.F,
    };
    let u = p.dose.kappa * f * regimen.daily_total_mg() / DAY_MIN;
    let guess = equilibrium_with_input(p, u).or_else(|_| equilibrium(p))?;
    let mut s = Vector4::new(guess.state[0], guess.state[1], guess.state[2], 0.0);
    let phi = |v: &Vector4<f64>| one_day(plant, regimen, state4(v)).map(|r| vec4(&r));
    let mut g = phi(&s)? - s;
    for _ in 0..MAX_ITERATIONS {
        let sc = scale(&s);
        if g.component_div(&sc).amax() < TOLERANCE {
            return Ok(state4(&s));
        }
        let mut jac = Matrix4::zeros();
        for c in 0..4 {
            let h = 1e-5 * sc[c];
            let (mut sp, mut sm) = (s, s);
            sp[c] += h;
            sm[c] -= h;
            jac.set_column(c, &((phi(&sp)? - phi(&sm)?) / (2.0 * h)));
        }
        jac -= Matrix4::identity();
        let step = jac.lu().solve(&(-g)).ok_or_else(|| {
            HpaError::numerical(
                "periodic steady state",
                "singular Jacobian of the one-day map",
            )
        })?;
        // Damped: keep every concentration >= 0 and make g smaller.
        let mut lambda = 1.0;
        loop {
            let trial = s + step * lambda;
            if trial.iter().all(|v| *v >= 0.0) {
                let gt = phi(&trial)? - trial;
                if gt.component_div(&sc).amax() < g.component_div(&sc).amax() || lambda < 1e-3 {
                    s = trial;
                    g = gt;
                    break;
                }
            }
            lambda *= 0.5;
            if lambda < 1e-3 {
                return Err(HpaError::numerical(
                    "periodic steady state",
                    "Newton's step could not reduce the one-day mismatch",
                ));
            }
        }
    }
    Err(HpaError::numerical(
        "periodic steady state",
        format!("no convergence in {MAX_ITERATIONS} Newton iterations"),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::patient::{Patient, Preset};

    /// The state at 00:00 after `days` days of `regimen` from the untreated equilibrium.
    fn after_days(plant: &Plant, regimen: &Regimen, days: u32) -> PlantState {
        let x0 = PlantState::new(equilibrium(plant.patient).unwrap().state);
        let t = f64::from(days) * DAY_MIN;
        states_at(plant, x0, &regimen.events(days), &[t]).unwrap()[0]
    }

    #[test]
    fn the_periodic_state_is_where_a_long_run_ends() {
        // Primary AI's slowest mode decays by about 20 % a day: after 150 days the start is
        // forgotten to ~1e-14.
        for (preset, dm) in [
            (Preset::Primary, DoseModel::Bolus),
            (Preset::Secondary, DoseModel::Oral),
        ] {
            let p = Patient::preset(preset);
            let plant = Plant::new(&p, dm);
            let r = Regimen::hc20();
            let pss = periodic_steady_state(&plant, &r).unwrap();
            let long = after_days(&plant, &r, 150);
            for c in 0..3 {
                let rel = (pss.x[c] - long.x[c]).abs() / long.x[c].abs();
                assert!(
                    rel < 1e-6,
                    "{preset:?} {dm:?} state {c}: {pss:?} vs {long:?}"
                );
            }
            assert!((pss.gut_mg - long.gut_mg).abs() < 1e-8);
            // And it differs from the untreated start (day 1 is no loading day).
            let x0 = equilibrium(&p).unwrap().state;
            assert!((pss.x[2] - x0[2]).abs() > 0.1 * x0[2], "{pss:?} vs {x0:?}");
        }
    }

    #[test]
    fn no_doses_gives_a_periodic_untreated_state() {
        let p = Patient::preset(Preset::Secondary);
        let plant = Plant::new(&p, DoseModel::Bolus);
        let none = Regimen { items: vec![] };
        let pss = periodic_steady_state(&plant, &none).unwrap();
        let day = one_day(&plant, &none, pss).unwrap();
        for c in 0..3 {
            assert!((day.x[c] - pss.x[c]).abs() <= 1e-8 * pss.x[c].abs().max(1e-3));
        }
    }
}
