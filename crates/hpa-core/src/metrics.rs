//! Tracking metrics of a run, shared by the CLI summary, the reproduce report and the web API.
//! Everything is computed over the samples with t ≥ [`METRICS_FROM_MIN`] (day 2 to the end: day 1
//! is the start-up from the untreated state), normally minute samples.

use crate::plant::simulate::Trajectory;

/// Metrics start at 24:00 of day 1 [min].
pub const METRICS_FROM_MIN: f64 = 1440.0;
/// Normal cortisol range quoted by the seed [µg/dL].
pub const NORMAL_RANGE_UG_DL: (f64, f64) = (3.0, 25.0);
/// Normal ranges quoted by the seed, as `[low, high]`: CRH [pg/mL].
pub const NORMAL_CRH_PG_ML: [f64; 2] = [2.0, 28.0];
/// ACTH [pg/mL].
pub const NORMAL_ACTH_PG_ML: [f64; 2] = [5.0, 50.0];
/// Cortisol [µg/dL] (the same as [`NORMAL_RANGE_UG_DL`]).
pub const NORMAL_CORTISOL_UG_DL: [f64; 2] = [NORMAL_RANGE_UG_DL.0, NORMAL_RANGE_UG_DL.1];

/// Cortisol statistics against a reference.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Metrics {
    /// Root-mean-square of cortisol − reference [µg/dL].
    pub rmse_ug_dl: f64,
    pub mean_cortisol_ug_dl: f64,
    pub min_cortisol_ug_dl: f64,
    pub max_cortisol_ug_dl: f64,
    /// Fraction of samples with cortisol within 3–25 µg/dL.
    pub time_in_range: f64,
    /// Samples used.
    pub samples: usize,
}

/// Metrics of `traj` against `reference_ug_dl` (one value per sample), from t ≥ 1440 min; if the
/// run ends by 24:00 of day 1 (a one-day run), over all samples.
pub fn metrics(traj: &Trajectory, reference_ug_dl: &[f64]) -> Metrics {
    let from = if traj.t_min.last().is_some_and(|&t| t > METRICS_FROM_MIN) {
        METRICS_FROM_MIN
    } else {
        f64::NEG_INFINITY
    };
    let mut m = Metrics {
        min_cortisol_ug_dl: f64::INFINITY,
        max_cortisol_ug_dl: f64::NEG_INFINITY,
        ..Default::default()
    };
    let (mut se, mut sum, mut inr) = (0.0, 0.0, 0usize);
    for ((t, x), r) in traj.t_min.iter().zip(&traj.x).zip(reference_ug_dl) {
        if *t < from {
            continue;
        }
        let c = x[crate::model::CORTISOL];
        se += (c - r) * (c - r);
        sum += c;
        m.min_cortisol_ug_dl = m.min_cortisol_ug_dl.min(c);
        m.max_cortisol_ug_dl = m.max_cortisol_ug_dl.max(c);
        if (NORMAL_RANGE_UG_DL.0..=NORMAL_RANGE_UG_DL.1).contains(&c) {
            inr += 1;
        }
        m.samples += 1;
    }
    if m.samples > 0 {
        let n = m.samples as f64;
        m.rmse_ug_dl = (se / n).sqrt();
        m.mean_cortisol_ug_dl = sum / n;
        m.time_in_range = inr as f64 / n;
    } else {
        m.min_cortisol_ug_dl = f64::NAN;
        m.max_cortisol_ug_dl = f64::NAN;
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_skip_day_one_and_match_a_hand_computation() {
        let mut tr = Trajectory::default();
        for (t, c) in [(0.0, 100.0), (1440.0, 8.0), (1441.0, 12.0), (1442.0, 2.0)] {
            tr.t_min.push(t);
            tr.x.push([0.0, 0.0, c]);
        }
        let m = metrics(&tr, &[10.0; 4]);
        assert_eq!(m.samples, 3);
        assert!((m.rmse_ug_dl - ((4.0 + 4.0 + 64.0) / 3.0f64).sqrt()).abs() < 1e-12);
        assert!((m.mean_cortisol_ug_dl - 22.0 / 3.0).abs() < 1e-12);
        assert_eq!((m.min_cortisol_ug_dl, m.max_cortisol_ug_dl), (2.0, 12.0));
        assert!((m.time_in_range - 2.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn a_one_day_run_uses_every_sample() {
        let mut tr = Trajectory::default();
        for (t, c) in [(0.0, 4.0), (720.0, 8.0), (1440.0, 12.0)] {
            tr.t_min.push(t);
            tr.x.push([0.0, 0.0, c]);
        }
        let m = metrics(&tr, &[10.0; 3]);
        assert_eq!(m.samples, 3);
        assert!((m.mean_cortisol_ug_dl - 8.0).abs() < 1e-12);
        assert!((m.rmse_ug_dl - ((36.0 + 4.0 + 4.0) / 3.0f64).sqrt()).abs() < 1e-12);
    }
}
