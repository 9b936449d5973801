//! Tracking metrics of a run, shared by the CLI summary, the reproduce report and the web API,
//! and the clinical outcome measures ([`ClinicalMetrics`]: time below and above the zone,
//! waking cortisol below 3 µg/dL, the doses per day). Everything is computed over the samples
//! with t ≥ [`METRICS_FROM_MIN`] (day 2 to the end: day 1 is the start-up from the untreated
//! state), normally minute samples.

use crate::control::zone::{LOW_UG_DL, Zone};
use crate::model::circadian::DAY_MIN;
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

/// The clinical outcome measures of a run (from t ≥ 1440 min, as [`metrics`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ClinicalMetrics {
    /// Fraction of waking minutes with cortisol below 3 µg/dL.
    pub waking_time_below_3: f64,
    /// Fractions of all minutes below the zone's lower band (which holds in waking hours only)
    /// and above its upper band.
    pub time_below_zone: f64,
    pub time_above_zone: f64,
    /// Lowest waking cortisol [µg/dL] (NaN without a waking minute).
    pub min_waking_cortisol_ug_dl: f64,
    /// Hydrocortisone per calendar day [mg] and the number of doses (> 0 mg) per day, every
    /// day of the run (day 1 first).
    pub daily_mg: Vec<f64>,
    pub doses_per_day: Vec<usize>,
}

impl ClinicalMetrics {
    /// Days, from day 2 on (day 1 too in a one-day run), with no dose; with exactly one dose.
    pub fn zero_dose_days(&self) -> usize {
        self.count_from_day_2(|n| n == 0)
    }
    pub fn once_daily_days(&self) -> usize {
        self.count_from_day_2(|n| n == 1)
    }
    fn count_from_day_2(&self, f: impl Fn(usize) -> bool) -> usize {
        let skip = usize::from(self.doses_per_day.len() > 1);
        self.doses_per_day
            .iter()
            .skip(skip)
            .filter(|&&n| f(n))
            .count()
    }
    /// Fewest and most doses on a day from day 2 on.
    pub fn doses_per_day_range(&self) -> (usize, usize) {
        let skip = usize::from(self.doses_per_day.len() > 1);
        let d = self.doses_per_day.iter().skip(skip);
        (
            d.clone().copied().min().unwrap_or(0),
            d.copied().max().unwrap_or(0),
        )
    }
}

/// The clinical measures of `traj` (with its `dose_mg` column) against `zone`, over `days`
/// calendar days.
pub fn clinical_metrics(traj: &Trajectory, zone: &Zone, days: u32) -> ClinicalMetrics {
    clinical_metrics_with(traj, zone, days, |_, _| {})
}

/// [`clinical_metrics`], handing `each` the cortisol and the reference [µg/dL] of every sample
/// it measures (t ≥ [`METRICS_FROM_MIN`], in order): what a caller's own measures of the same
/// samples read, without a second pass or a second evaluation of the reference.
pub fn clinical_metrics_with(
    traj: &Trajectory,
    zone: &Zone,
    days: u32,
    mut each: impl FnMut(f64, f64),
) -> ClinicalMetrics {
    let from = if traj.t_min.last().is_some_and(|&t| t > METRICS_FROM_MIN) {
        METRICS_FROM_MIN
    } else {
        f64::NEG_INFINITY
    };
    let (mut n, mut waking, mut low, mut below, mut above) =
        (0usize, 0usize, 0usize, 0usize, 0usize);
    let mut min_waking = f64::INFINITY;
    let mut m = ClinicalMetrics {
        daily_mg: vec![0.0; days as usize],
        doses_per_day: vec![0; days as usize],
        ..Default::default()
    };
    let t_end = f64::from(days) * DAY_MIN;
    let zone = zone.minutes();
    for ((&t, x), &d) in traj.t_min.iter().zip(&traj.x).zip(&traj.dose_mg) {
        if d > 0.0 && t < t_end {
            let day = (t / DAY_MIN) as usize;
            m.daily_mg[day] += d;
            m.doses_per_day[day] += 1;
        }
        if t < from {
            continue;
        }
        let c = x[crate::model::CORTISOL];
        let z = zone.at(t);
        each(c, z.reference_ug_dl);
        n += 1;
        below += usize::from(c < z.lower_ug_dl);
        above += usize::from(c > z.upper_ug_dl);
        if z.waking {
            waking += 1;
            low += usize::from(c < LOW_UG_DL);
            min_waking = min_waking.min(c);
        }
    }
    let frac = |a: usize, b: usize| if b > 0 { a as f64 / b as f64 } else { 0.0 };
    m.waking_time_below_3 = frac(low, waking);
    m.time_below_zone = frac(below, n);
    m.time_above_zone = frac(above, n);
    m.min_waking_cortisol_ug_dl = if waking > 0 { min_waking } else { f64::NAN };
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::reference::Reference;
    use crate::control::zone::ClockWindow;

    #[test]
    fn the_pass_hands_on_each_measured_sample_with_its_reference() {
        // Two days at 30-minute steps on the healthy reference: the samples from 24:00 on, in
        // order, each with the reference's own value at its time.
        let mut tr = Trajectory::default();
        for i in 0..=96 {
            let t = f64::from(i) * 30.0;
            tr.push(
                t,
                crate::plant::simulate::PlantState::new([0.0, 0.0, 0.1 * t]),
                0.0,
            );
        }
        let r = Reference::healthy();
        let z = Zone::new(r.clone(), ClockWindow::WAKING);
        let mut seen = Vec::new();
        let m = clinical_metrics_with(&tr, &z, 2, |c, rv| seen.push((c, rv)));
        let want: Vec<(f64, f64)> = (48..=96)
            .map(|i| f64::from(i) * 30.0)
            .map(|t| (0.1 * t, r.value(t)))
            .collect();
        assert_eq!(seen, want);
        assert_eq!(m, clinical_metrics(&tr, &z, 2));
    }

    #[test]
    fn clinical_measures_match_a_hand_count() {
        // Two days at 10-minute steps: day 1 skipped; on day 2 cortisol 2 µg/dL from 09:00 to
        // 10:00 (7 waking samples below 3 and below the zone), 20 µg/dL from 14:00 to 15:00
        // (7 above 13.29), 10 elsewhere; doses of 10 and 5 mg on day 2, one of 20 on day 1.
        let mut tr = Trajectory::default();
        for i in 0..=288 {
            let t = f64::from(i) * 10.0;
            let c = match t - 1440.0 {
                x if (540.0..=600.0).contains(&x) => 2.0,
                x if (840.0..=900.0).contains(&x) => 20.0,
                _ => 10.0,
            };
            tr.t_min.push(t);
            tr.x.push([0.0, 0.0, c]);
            tr.dose_mg.push(match t {
                480.0 => 20.0,
                1920.0 => 10.0,
                2280.0 => 5.0,
                _ => 0.0,
            });
        }
        let z = Zone::new(Reference::Constant(10.0), ClockWindow::WAKING);
        let m = clinical_metrics(&tr, &z, 2);
        // Samples from 24:00: 145; waking ones 09:00 ≤ t < 20:00 on day 2: 66.
        assert!((m.waking_time_below_3 - 7.0 / 66.0).abs() < 1e-12, "{m:?}");
        assert!((m.time_below_zone - 7.0 / 145.0).abs() < 1e-12);
        assert!((m.time_above_zone - 7.0 / 145.0).abs() < 1e-12);
        assert_eq!(m.min_waking_cortisol_ug_dl, 2.0);
        assert_eq!(
            (m.daily_mg.clone(), m.doses_per_day.clone()),
            (vec![20.0, 15.0], vec![1, 2])
        );
        assert_eq!((m.zero_dose_days(), m.once_daily_days()), (0, 0));
        assert_eq!(m.doses_per_day_range(), (2, 2));
    }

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
