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
    let from = measured_from(traj);
    let mut sums = Tracking::default();
    for ((t, x), r) in traj.t_min.iter().zip(&traj.x).zip(reference_ug_dl) {
        if *t >= from {
            sums.add(x[crate::model::CORTISOL], *r);
        }
    }
    sums.metrics()
}

/// The first time measured: [`METRICS_FROM_MIN`] when the record reaches past it, else the
/// record's start (a one-day run).
fn measured_from(traj: &Trajectory) -> f64 {
    if traj.t_min.last().is_some_and(|&t| t > METRICS_FROM_MIN) {
        METRICS_FROM_MIN
    } else {
        f64::NEG_INFINITY
    }
}

/// Running sums of cortisol against a reference over the measured samples, one sample at a
/// time: the tracking measures of [`Metrics`] and of the trial. A plain value, so that a pass
/// keeps it in registers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tracking {
    /// Σ (cortisol − reference)² [(µg/dL)²] and Σ cortisol [µg/dL].
    pub squared_error: f64,
    pub sum_ug_dl: f64,
    /// Samples added; those within 3–25 µg/dL and below 3 ([`NORMAL_RANGE_UG_DL`]; the rest,
    /// NaN included, count as above).
    pub samples: usize,
    pub in_range: usize,
    pub below_range: usize,
    /// Lowest and highest cortisol [µg/dL] (±∞ before the first sample).
    pub min_ug_dl: f64,
    pub max_ug_dl: f64,
}

impl Default for Tracking {
    fn default() -> Self {
        Tracking {
            squared_error: 0.0,
            sum_ug_dl: 0.0,
            samples: 0,
            in_range: 0,
            below_range: 0,
            min_ug_dl: f64::INFINITY,
            max_ug_dl: f64::NEG_INFINITY,
        }
    }
}

impl Tracking {
    /// Add a sample of cortisol `c` against reference `r` [µg/dL].
    #[inline]
    pub fn add(&mut self, c: f64, r: f64) {
        let e = c - r;
        self.squared_error += e * e;
        self.sum_ug_dl += c;
        self.samples += 1;
        self.min_ug_dl = self.min_ug_dl.min(c);
        self.max_ug_dl = self.max_ug_dl.max(c);
        self.in_range += usize::from((NORMAL_RANGE_UG_DL.0..=NORMAL_RANGE_UG_DL.1).contains(&c));
        self.below_range += usize::from(c < NORMAL_RANGE_UG_DL.0);
    }

    /// Samples above the normal range (or NaN).
    pub fn above_range(&self) -> usize {
        self.samples - self.in_range - self.below_range
    }

    /// The [`Metrics`] of the samples added (NaN extremes without one).
    pub fn metrics(&self) -> Metrics {
        let mut m = Metrics {
            min_cortisol_ug_dl: self.min_ug_dl,
            max_cortisol_ug_dl: self.max_ug_dl,
            samples: self.samples,
            ..Default::default()
        };
        if self.samples > 0 {
            let n = self.samples as f64;
            m.rmse_ug_dl = (self.squared_error / n).sqrt();
            m.mean_cortisol_ug_dl = self.sum_ug_dl / n;
            m.time_in_range = self.in_range as f64 / n;
        } else {
            m.min_cortisol_ug_dl = f64::NAN;
            m.max_cortisol_ug_dl = f64::NAN;
        }
        m
    }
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
    clinical_and_tracking(traj, zone, days).0
}

/// [`clinical_metrics`] and, in the same pass over the same samples, the [`Tracking`] sums of
/// cortisol against the zone's reference.
pub fn clinical_and_tracking(
    traj: &Trajectory,
    zone: &Zone,
    days: u32,
) -> (ClinicalMetrics, Tracking) {
    let from = measured_from(traj);
    let mut tracking = Tracking::default();
    let (mut waking, mut low, mut below, mut above) = (0usize, 0usize, 0usize, 0usize);
    let mut min_waking = f64::INFINITY;
    let mut m = ClinicalMetrics {
        daily_mg: vec![0.0; days as usize],
        doses_per_day: vec![0; days as usize],
        ..Default::default()
    };
    let t_end = f64::from(days) * DAY_MIN;
    let mut zone = zone.minutes();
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
        tracking.add(c, z.reference_ug_dl);
        below += usize::from(c < z.lower_ug_dl);
        above += usize::from(c > z.upper_ug_dl);
        if z.waking {
            waking += 1;
            low += usize::from(c < LOW_UG_DL);
            min_waking = min_waking.min(c);
        }
    }
    let n = tracking.samples;
    let frac = |a: usize, b: usize| if b > 0 { a as f64 / b as f64 } else { 0.0 };
    m.waking_time_below_3 = frac(low, waking);
    m.time_below_zone = frac(below, n);
    m.time_above_zone = frac(above, n);
    m.min_waking_cortisol_ug_dl = if waking > 0 { min_waking } else { f64::NAN };
    (m, tracking)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::reference::Reference;
    use crate::control::zone::ClockWindow;

    #[test]
    fn the_pass_sums_each_measured_sample_against_its_reference() {
        // Two days at 30-minute steps on the healthy reference: the samples from 24:00 on, each
        // against the reference's own value at its time, summed by hand.
        let mut tr = Trajectory::default();
        for i in 0..=96 {
            let t = f64::from(i) * 30.0;
            tr.push(
                t,
                crate::plant::simulate::PlantState::new([0.0, 0.0, 0.01 * t]),
                0.0,
            );
        }
        let r = Reference::healthy();
        let z = Zone::new(r.clone(), ClockWindow::WAKING);
        let (m, sums) = clinical_and_tracking(&tr, &z, 2);
        let measured: Vec<(f64, f64)> = (48..=96)
            .map(|i| f64::from(i) * 30.0)
            .map(|t| (0.01 * t, r.value(t)))
            .collect();
        let se: f64 = measured.iter().map(|(c, rv)| (c - rv) * (c - rv)).sum();
        assert_eq!(sums.samples, 49);
        assert_eq!(sums.squared_error.to_bits(), se.to_bits());
        assert_eq!((sums.min_ug_dl, sums.max_ug_dl), (14.4, 28.8));
        // 14.4–25 µg/dL in range (t ≤ 2500 min: samples 48–83), none below, 26–28.8 above.
        assert_eq!(
            (sums.in_range, sums.below_range, sums.above_range()),
            (36, 0, 13)
        );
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
