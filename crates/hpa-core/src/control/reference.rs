//! Cortisol references for the controller [µg/dL]: a constant, the seed's "high in the
//! afternoon" sinusoid r(t) = 10 + 5·cos(2π(t − 840)/1440) (peak 15 µg/dL at 14:00, trough 5 at
//! 02:00), or a daily table of (clock minute, cortisol) points interpolated linearly and repeated
//! every day (wrapping from the last point of the day to the first point of the next).
//! [`Reference::healthy`] tabulates the published healthy 24-h profile ([`healthy_ug_dl`]).

use crate::error::{HpaError, Result};
use crate::model::circadian::{DAY_MIN, clock_min};

/// A cortisol reference trajectory.
#[derive(Debug, Clone, PartialEq)]
pub enum Reference {
    /// The same level all the time [µg/dL].
    Constant(f64),
    /// 10 + 5·cos(2π(t − 840)/1440) µg/dL.
    Sin,
    /// Points `(t_min in [0, 1440), cortisol µg/dL)`, strictly increasing in time, periodic daily.
    Table(Vec<(f64, f64)>),
}

/// Largest reference accepted [µg/dL] (far above any physiological cortisol).
pub const MAX_REFERENCE_UG_DL: f64 = 100.0;

fn check_level(what: &str, v: f64) -> Result<f64> {
    if v.is_finite() && (0.0..=MAX_REFERENCE_UG_DL).contains(&v) {
        Ok(v)
    } else {
        Err(HpaError::input(
            what,
            format!("{v} µg/dL; expected a cortisol level from 0 to {MAX_REFERENCE_UG_DL}"),
        ))
    }
}

/// Healthy 24-h serum cortisol (Debono et al. 2009, J Clin Endocrinol Metab, 33 subjects sampled
/// every 20 min): peak [`HEALTHY_PEAK`] at 08:30, nadir [`HEALTHY_NADIR`] at 00:20.
pub const HEALTHY_PEAK: (f64, f64) = (510.0, 15.5);
/// (clock minute, µg/dL) of the healthy nadir; Debono reports below 2.0 (1.5–2.5) µg/dL.
pub const HEALTHY_NADIR: (f64, f64) = (20.0, 1.8);

/// A smooth (C¹) curve through the healthy profile at clock minute `t_min` [µg/dL]. Rise from the
/// nadir to the peak: `n + (P − n)(1 − cos πu²)/2`, u the fraction of 00:20→08:30 (flat until
/// about 02:00, half-way by about 05:50); fall from the peak to the next nadir:
/// `n + (P − n)(1 + cos πv^0.6)/2`, v the fraction of 08:30→00:20 (quick after the peak, slow at
/// night: about 10.7 at 12:00, 5.8 at 16:00, 2.8 at 20:00). Daily mean 6.41 µg/dL.
pub fn healthy_ug_dl(t_min: f64) -> f64 {
    let ((tn, n), (tp, p)) = (HEALTHY_NADIR, HEALTHY_PEAK);
    let t = clock_min(t_min);
    let shape = if (tn..=tp).contains(&t) {
        let u = (t - tn) / (tp - tn);
        (1.0 - (std::f64::consts::PI * u * u).cos()) / 2.0
    } else {
        let since_peak = if t > tp { t - tp } else { t + DAY_MIN - tp };
        let v = since_peak / (tn + DAY_MIN - tp);
        (1.0 + (std::f64::consts::PI * v.powf(0.6)).cos()) / 2.0
    };
    n + (p - n) * shape
}

impl Reference {
    /// The healthy profile [`healthy_ug_dl`] as a daily table, one point every 5 minutes.
    pub fn healthy() -> Self {
        Reference::Table(
            (0..288)
                .map(|i| {
                    let t = f64::from(i) * 5.0;
                    (t, healthy_ug_dl(t))
                })
                .collect(),
        )
    }

    /// A constant reference, checked.
    pub fn constant(ug_dl: f64) -> Result<Self> {
        Ok(Reference::Constant(check_level("reference", ug_dl)?))
    }

    /// A daily table, checked: at least one point, times in [0, 1440) strictly increasing.
    pub fn table(points: Vec<(f64, f64)>) -> Result<Self> {
        if points.is_empty() {
            return Err(HpaError::input(
                "reference table",
                "no points; expected rows t_min,cortisol",
            ));
        }
        for (i, &(t, c)) in points.iter().enumerate() {
            if !(t.is_finite() && (0.0..DAY_MIN).contains(&t)) {
                return Err(HpaError::input(
                    "reference table",
                    format!(
                        "row {}: t_min = {t}; expected a minute of the day in [0, 1440)",
                        i + 1
                    ),
                ));
            }
            check_level(&format!("reference table row {}", i + 1), c)?;
            if i > 0 && t <= points[i - 1].0 {
                return Err(HpaError::input(
                    "reference table",
                    format!(
                        "row {}: t_min = {t} is not after the previous row; expected strictly increasing times",
                        i + 1
                    ),
                ));
            }
        }
        Ok(Reference::Table(points))
    }

    /// Parse `sin` or a number; tables are read from a file by the caller.
    pub fn parse(spec: &str) -> Result<Self> {
        let s = spec.trim();
        if s == "sin" {
            return Ok(Reference::Sin);
        }
        match s.parse::<f64>() {
            Ok(v) => Reference::constant(v),
            Err(_) => Err(HpaError::input(
                "reference",
                format!(
                    "`{spec}`; expected a level in µg/dL (e.g. 10), `sin`, or a CSV file t_min,cortisol"
                ),
            )),
        }
    }

    /// Reference cortisol at `t_min` [µg/dL].
    pub fn value(&self, t_min: f64) -> f64 {
        match self {
            Reference::Constant(v) => *v,
            Reference::Sin => {
                10.0 + 5.0 * (2.0 * std::f64::consts::PI * (t_min - 840.0) / DAY_MIN).cos()
            }
            Reference::Table(p) => {
                let tc = clock_min(t_min);
                let n = p.len();
                if n == 1 {
                    return p[0].1;
                }
                // Segment [p[i], p[i+1]] containing tc, wrapping around midnight (times are
                // strictly increasing: the last point at or before tc by bisection).
                let i = p.partition_point(|&(t, _)| t <= tc).checked_sub(1);
                let (t0, c0, t1, c1) = match i {
                    Some(i) if i + 1 < n => (p[i].0, p[i].1, p[i + 1].0, p[i + 1].1),
                    Some(i) => (p[i].0, p[i].1, p[0].0 + DAY_MIN, p[0].1),
                    None => (p[n - 1].0 - DAY_MIN, p[n - 1].1, p[0].0, p[0].1),
                };
                c0 + (c1 - c0) * (tc - t0) / (t1 - t0)
            }
        }
    }

    /// Daily mean of the reference [µg/dL] (trapezoid on a 1-minute grid).
    pub fn daily_mean(&self) -> f64 {
        (0..1440).map(|m| self.value(m as f64)).sum::<f64>() / DAY_MIN
    }

    /// Short label for summaries: the number, `sin`, or `table`.
    pub fn label(&self) -> String {
        match self {
            Reference::Constant(v) => format!("{v}"),
            Reference::Sin => "sin".into(),
            Reference::Table(_) => "table".into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sin_peaks_at_15_at_14h_and_has_mean_10() {
        let r = Reference::Sin;
        assert!((r.value(840.0) - 15.0).abs() < 1e-12);
        assert!((r.value(120.0) - 5.0).abs() < 1e-12);
        assert!((r.daily_mean() - 10.0).abs() < 1e-9);
    }

    #[test]
    fn table_interpolates_and_wraps_daily() {
        let r = Reference::table(vec![(480.0, 15.0), (1200.0, 5.0)]).unwrap();
        assert!((r.value(480.0) - 15.0).abs() < 1e-12);
        assert!((r.value(840.0) - 10.0).abs() < 1e-12);
        // 20:00 → 08:00 next day spans 720 min: at 02:00 halfway from 5 to 15.
        assert!((r.value(120.0) - 10.0).abs() < 1e-12);
        assert!((r.value(120.0 + 3.0 * 1440.0) - 10.0).abs() < 1e-12);
        assert!((r.value(1440.0 + 480.0) - 15.0).abs() < 1e-12);
    }

    #[test]
    fn bad_references_are_rejected_with_the_reason() {
        assert!(
            Reference::parse("abc")
                .unwrap_err()
                .to_string()
                .contains("`abc`")
        );
        assert!(Reference::parse("-1").is_err());
        assert!(Reference::parse("NaN").is_err());
        assert!(Reference::table(vec![]).is_err());
        assert!(
            Reference::table(vec![(10.0, 1.0), (10.0, 2.0)])
                .unwrap_err()
                .to_string()
                .contains("row 2")
        );
        assert!(Reference::table(vec![(1440.0, 1.0)]).is_err());
        assert_eq!(Reference::parse(" 15 ").unwrap(), Reference::Constant(15.0));
    }
    #[test]
    fn healthy_profile_passes_through_the_published_peak_and_nadir() {
        let (tp, p) = HEALTHY_PEAK;
        let (tn, n) = HEALTHY_NADIR;
        assert!((healthy_ug_dl(tp) - 15.5).abs() < 1e-12 && (healthy_ug_dl(tn) - n).abs() < 1e-12);
        // The peak and the nadir are the extremes of the day (1-minute scan).
        let day: Vec<f64> = (0..1440).map(|m| healthy_ug_dl(m as f64)).collect();
        let max = day.iter().cloned().fold(f64::MIN, f64::max);
        let min = day.iter().cloned().fold(f64::MAX, f64::min);
        assert!((max - p).abs() < 1e-9 && (min - n).abs() < 1e-9 && n < 2.0);
        // Flat until 02:00, rising by 04:00 (Debono: the rise starts between 02:00 and 04:00).
        assert!(healthy_ug_dl(120.0) < n + 0.1 && healthy_ug_dl(240.0) > n + 1.0);
        // Periodic, and without a kink: one-sided slopes agree at both joins and at midnight to
        // 0.002 µg/dL/min, 3 % of the steepest slope of the day (0.07 µg/dL/min in the rise).
        assert!((healthy_ug_dl(-30.0) - healthy_ug_dl(1410.0)).abs() < 1e-12);
        for t in [tn, tp, 0.0] {
            let h = 1e-4;
            let left = (healthy_ug_dl(t) - healthy_ug_dl(t - h)) / h;
            let right = (healthy_ug_dl(t + h) - healthy_ug_dl(t)) / h;
            assert!(
                (left - right).abs() < 2e-3,
                "slope jump at {t}: {left} vs {right}"
            );
        }
        // Below 3 µg/dL only in the night, 19:30–04:00.
        for m in 0..1440 {
            let night = !(240..1170).contains(&m);
            assert!(night || day[m] >= 3.0, "{m}: {}", day[m]);
        }
    }

    #[test]
    fn healthy_table_matches_the_curve_and_its_mean() {
        let r = Reference::healthy();
        // Between the 5-minute points the table is within 0.02 µg/dL of the curve.
        let worst = (0..14400)
            .map(|i| {
                let t = i as f64 * 0.1;
                (r.value(t) - healthy_ug_dl(t)).abs()
            })
            .fold(0.0, f64::max);
        assert!(worst < 0.02, "{worst}");
        // Daily mean against a 0.01-minute midpoint rule on the curve itself.
        let fine = (0..144_000)
            .map(|i| healthy_ug_dl((i as f64 + 0.5) * 0.01))
            .sum::<f64>()
            / 144_000.0;
        assert!(
            (r.daily_mean() - fine).abs() < 0.01 && (fine - 6.41).abs() < 0.01,
            "{fine}"
        );
    }
}
