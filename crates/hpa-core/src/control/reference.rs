//! Cortisol references for the controller [µg/dL]: a constant, the seed's "high in the
//! afternoon" sinusoid r(t) = 10 + 5·cos(2π(t − 840)/1440) (peak 15 µg/dL at 14:00, trough 5 at
//! 02:00), or a daily table of (clock minute, cortisol) points interpolated linearly and repeated
//! every day (wrapping from the last point of the day to the first point of the next).

use crate::error::{HpaError, Result};
use crate::model::circadian::DAY_MIN;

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

impl Reference {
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
                let tc = t_min.rem_euclid(DAY_MIN);
                let n = p.len();
                if n == 1 {
                    return p[0].1;
                }
                // Segment [p[i], p[i+1]] containing tc, wrapping around midnight.
                let i = p.iter().rposition(|&(t, _)| t <= tc);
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
}
