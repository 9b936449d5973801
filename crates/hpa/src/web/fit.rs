//! A one-parameter fit of the patient to measured cortisol: the kappa (rise of cortisol per mg of
//! hydrocortisone, µg/dL per mg) that best predicts the measurements under the regimen they were
//! taken on. Offered to the physician as a suggestion, never applied by itself.
//!
//! kappa scales every dose's effect on cortisol; in primary AI, where nearly all cortisol comes
//! from the tablets, it is the parameter a few measurements can pin down. The search is a
//! golden-section search on ln kappa over [0.2, 5] minimizing the RMS of measured − predicted.

use hpa_core::dosing::{DoseEvent, DoseModel};
use hpa_core::model::circadian::DAY_MIN;
use hpa_core::patient::Patient;
use hpa_core::plant::simulate::{Plant, PlantState, simulate};
use serde::Serialize;

use crate::app::numbers::round_sig;

/// Search range of kappa [µg/dL per mg].
pub const KAPPA_RANGE: (f64, f64) = (0.2, 5.0);
/// Golden-section steps (the bracket shrinks to 0.618^24 ≈ 1e-5 of its width in ln kappa).
const STEPS: usize = 24;

/// The best kappa and how well it fits.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct KappaFit {
    /// The patient's kappa used for the recommendation.
    pub current_kappa: f64,
    /// RMS of measured − predicted with the current kappa [µg/dL].
    pub current_rmse_ug_dl: f64,
    /// The best-fitting kappa.
    pub kappa: f64,
    /// RMS of measured − predicted with it [µg/dL].
    pub rmse_ug_dl: f64,
}

/// Fit kappa to at least two measurements taken on days 1..=`days` under `events` (which span
/// `run_in_days + days` days from the untreated equilibrium `x0`; measurements are on the last
/// `days`). `None` with fewer than two measurements or if a simulation fails.
pub fn fit_kappa(
    patient: &Patient,
    dose_model: DoseModel,
    x0: PlantState,
    events: &[DoseEvent],
    run_in_days: u32,
    days: u32,
    measured: &[(f64, f64)],
) -> Option<KappaFit> {
    if measured.len() < 2 {
        return None;
    }
    let t_end = f64::from(run_in_days + days) * DAY_MIN;
    let offset = f64::from(run_in_days) * DAY_MIN;
    // RMS misfit with kappa = e^ln_k; `None` if the simulation fails.
    let f = |ln_k: f64| -> Option<f64> {
        let mut p = patient.clone();
        p.dose.kappa = ln_k.exp();
        let tr = simulate(&Plant::new(&p, dose_model), x0, events, t_end, 10.0).ok()?;
        let se: f64 = measured
            .iter()
            .map(|&(t, y)| {
                let d = y - tr.cortisol_at(t + offset);
                d * d
            })
            .sum();
        Some((se / measured.len() as f64).sqrt())
    };
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut a, mut b) = (KAPPA_RANGE.0.ln(), KAPPA_RANGE.1.ln());
    let mut c = b - g * (b - a);
    let mut d = a + g * (b - a);
    let (mut fc, mut fd) = (f(c)?, f(d)?);
    for _ in 0..STEPS {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = f(c)?;
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = f(d)?;
        }
    }
    let (ln_k, rmse) = if fc < fd { (c, fc) } else { (d, fd) };
    let current = patient.dose.kappa;
    Some(KappaFit {
        current_kappa: current,
        current_rmse_ug_dl: round_sig(f(current.ln())?, 4),
        kappa: round_sig(ln_k.exp(), 3),
        rmse_ug_dl: round_sig(rmse, 4),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use hpa_core::design::equilibrium::equilibrium;
    use hpa_core::dosing::Regimen;
    use hpa_core::patient::Preset;

    #[test]
    fn the_kappa_that_made_the_measurements_is_found_again() {
        // Measurements simulated with kappa = 1.6 on hc20; the fit from the preset's kappa = 1
        // must come back to 1.6 with a near-zero misfit.
        let mut truth = Patient::preset(Preset::Primary);
        truth.set_param("kappa", 1.6).unwrap();
        let x0 = PlantState::new(equilibrium(&truth).unwrap().state);
        let events = Regimen::hc20().events(2);
        let tr = simulate(
            &Plant::new(&truth, DoseModel::Bolus),
            x0,
            &events,
            2.0 * DAY_MIN,
            10.0,
        )
        .unwrap();
        let measured: Vec<(f64, f64)> = [540.0, 900.0, 1980.0, 2400.0]
            .iter()
            .map(|&t| (t, tr.cortisol_at(t)))
            .collect();
        let patient = Patient::preset(Preset::Primary);
        let fit = fit_kappa(&patient, DoseModel::Bolus, x0, &events, 0, 2, &measured).unwrap();
        assert!((fit.kappa - 1.6).abs() < 0.01, "{fit:?}");
        assert!(fit.rmse_ug_dl < 0.05, "{fit:?}");
        assert!(fit.current_rmse_ug_dl > 1.0, "{fit:?}");
        assert_eq!(fit.current_kappa, 1.0);
    }

    #[test]
    fn one_measurement_is_not_enough() {
        let p = Patient::preset(Preset::Primary);
        let x0 = PlantState::new(equilibrium(&p).unwrap().state);
        assert_eq!(
            fit_kappa(&p, DoseModel::Bolus, x0, &[], 0, 1, &[(600.0, 8.0)]),
            None
        );
    }
}
