//! Measured cortisol files: CSV with header `day,time,cortisol_ug_dl` or
//! `day,time,cortisol_nmol_l` (`clock` is accepted for `time`); day counted from 1, time HH:MM.
//! The unit comes from the header (1 µg/dL = 27.59 nmol/L); values are returned in µg/dL.
//!
//! A value implausible for its unit is an error that suggests the other unit: above
//! [`MAX_UG_DL`] in a µg/dL column (a day curve in nmol/L), or a nmol/L column whose values all
//! stay below [`MIN_PLAUSIBLE_MAX_NMOL_L`] (a day curve in µg/dL).

use std::path::Path;

use anyhow::{Context, Result, bail};
use hpa_core::dosing::{format_clock, parse_clock};
use hpa_core::model::circadian::DAY_MIN;

/// nmol/L per µg/dL (cortisol, molar mass 362.46 g/mol).
pub const NMOL_L_PER_UG_DL: f64 = 27.59;
/// Largest plausible serum cortisol [µg/dL] (2759 nmol/L, far above any stress response).
pub const MAX_UG_DL: f64 = 100.0;
/// A nmol/L day curve whose highest value is below this [nmol/L] (1.45 µg/dL) is almost surely
/// written in µg/dL.
pub const MIN_PLAUSIBLE_MAX_NMOL_L: f64 = 40.0;

/// The unit of a cortisol column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CortisolUnit {
    UgDl,
    NmolL,
}

impl CortisolUnit {
    /// The column name: `cortisol_ug_dl` or `cortisol_nmol_l`.
    pub fn column(self) -> &'static str {
        match self {
            CortisolUnit::UgDl => "cortisol_ug_dl",
            CortisolUnit::NmolL => "cortisol_nmol_l",
        }
    }

    /// A value in this unit, in µg/dL.
    pub fn to_ug_dl(self, v: f64) -> f64 {
        match self {
            CortisolUnit::UgDl => v,
            CortisolUnit::NmolL => v / NMOL_L_PER_UG_DL,
        }
    }
}

/// One measured cortisol value.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasuredCortisol {
    /// Day of the history, from 1.
    pub day: u32,
    /// Clock time [min after midnight].
    pub clock_min: f64,
    /// Minutes from 00:00 of day 1.
    pub t_min: f64,
    /// Serum cortisol [µg/dL].
    pub cortisol_ug_dl: f64,
}

impl MeasuredCortisol {
    /// The clock time as `HH:MM`.
    pub fn clock(&self) -> String {
        format_clock(self.clock_min)
    }
}

/// Check one value as written in `unit` (named `at` in messages) and return it in µg/dL.
pub fn cortisol_value(at: &str, unit: CortisolUnit, value: f64) -> Result<f64> {
    if !(value.is_finite() && value > 0.0) {
        bail!("{at}: cortisol {value} is not a positive number");
    }
    if unit == CortisolUnit::UgDl && value > MAX_UG_DL {
        bail!(
            "{at}: cortisol {value} µg/dL is implausible (above {MAX_UG_DL}); values like this \
             are nmol/L: write them under the header cortisol_nmol_l"
        );
    }
    Ok(unit.to_ug_dl(value))
}

/// Check a whole series written in `unit` (named `source`): a nmol/L series that never reaches
/// [`MIN_PLAUSIBLE_MAX_NMOL_L`] looks like µg/dL.
pub fn check_series_unit(
    source: &str,
    unit: CortisolUnit,
    values_as_written: &[f64],
) -> Result<()> {
    let max = values_as_written.iter().copied().fold(0.0, f64::max);
    if unit == CortisolUnit::NmolL
        && !values_as_written.is_empty()
        && max < MIN_PLAUSIBLE_MAX_NMOL_L
    {
        bail!(
            "{source}: every cortisol value is below {MIN_PLAUSIBLE_MAX_NMOL_L} nmol/L (highest \
             {max}); values like this are µg/dL: write them under the header cortisol_ug_dl"
        );
    }
    Ok(())
}

/// The unit named by a header, if it is one of the accepted headers.
fn header_unit(headers: &csv::StringRecord) -> Option<CortisolUnit> {
    let h: Vec<&str> = headers.iter().collect();
    if h.len() != 3 || h[0] != "day" || !(h[1] == "time" || h[1] == "clock") {
        return None;
    }
    match h[2] {
        "cortisol_ug_dl" => Some(CortisolUnit::UgDl),
        "cortisol_nmol_l" => Some(CortisolUnit::NmolL),
        _ => None,
    }
}

/// Parse the text of a measurements file (named `source` in messages) for a history of `days`
/// days. Every error names the file and line.
pub fn parse_measurements_csv(
    text: &str,
    source: &str,
    days: u32,
) -> Result<Vec<MeasuredCortisol>> {
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let headers = rdr
        .headers()
        .with_context(|| format!("{source}, line 1: cannot read the CSV header"))?
        .clone();
    let unit = header_unit(&headers).with_context(|| {
        format!(
            "{source}, line 1: header is `{}`; expected `day,time,cortisol_ug_dl` or \
             `day,time,cortisol_nmol_l` (`clock` may replace `time`)",
            headers.iter().collect::<Vec<_>>().join(",")
        )
    })?;
    let mut out = Vec::new();
    let mut written = Vec::new();
    for (i, rec) in rdr.records().enumerate() {
        let line = i + 2;
        let at = format!("{source}, line {line}");
        let rec = rec.with_context(|| format!("{at}: malformed CSV row"))?;
        let day: u32 = rec[0]
            .parse()
            .ok()
            .filter(|d| *d >= 1)
            .with_context(|| format!("{at}: day `{}` is not a whole number >= 1", &rec[0]))?;
        if day > days {
            bail!(
                "{at}: day {day} lies outside the {days}-day dose history; give more days \
                 (--days) or check the day"
            );
        }
        let clock_min = parse_clock(&rec[1]).with_context(|| at.clone())?;
        let value: f64 = rec[2]
            .parse()
            .map_err(|_| anyhow::anyhow!("{at}: cortisol `{}` is not a number", &rec[2]))?;
        let cortisol_ug_dl = cortisol_value(&at, unit, value)?;
        written.push(value);
        out.push(MeasuredCortisol {
            day,
            clock_min,
            t_min: f64::from(day - 1) * DAY_MIN + clock_min,
            cortisol_ug_dl,
        });
    }
    if out.is_empty() {
        bail!("{source}: no measurements below the header");
    }
    check_series_unit(source, unit, &written)?;
    Ok(out)
}

/// Read a measurements file for a history of `days` days.
pub fn read_measurements_file(path: &Path, days: u32) -> Result<Vec<MeasuredCortisol>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read measurements file {}", path.display()))?;
    parse_measurements_csv(&text, &path.display().to_string(), days)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_units_and_both_time_headers_read_to_micrograms() {
        let a =
            parse_measurements_csv("day,time,cortisol_ug_dl\n7,08:00,2.5\n", "m.csv", 7).unwrap();
        assert_eq!(a[0].t_min, 6.0 * 1440.0 + 480.0);
        assert_eq!(a[0].cortisol_ug_dl, 2.5);
        assert_eq!(a[0].clock(), "08:00");
        let b = parse_measurements_csv("day,clock,cortisol_nmol_l\n1,09:30,551.8\n", "m.csv", 1)
            .unwrap();
        assert!((b[0].cortisol_ug_dl - 20.0).abs() < 1e-12);
    }

    #[test]
    fn every_bad_row_names_the_file_and_line() {
        for (text, needle) in [
            ("day,time,cortisol\n1,08:00,3\n", "line 1"),
            (
                "time,day,cortisol_ug_dl\n",
                "expected `day,time,cortisol_ug_dl`",
            ),
            ("day,time,cortisol_ug_dl\n1,24:00,3\n", "line 2"),
            (
                "day,time,cortisol_ug_dl\n1,08:00,3\n3,08:00,3\n",
                "line 3: day 3 lies outside",
            ),
            ("day,time,cortisol_ug_dl\n0,08:00,3\n", "line 2: day `0`"),
            ("day,time,cortisol_ug_dl\n1,08:00,0\n", "line 2: cortisol 0"),
            ("day,time,cortisol_ug_dl\n1,08:00,-2\n", "not a positive"),
            ("day,time,cortisol_ug_dl\n1,08:00,NaN\n", "not a positive"),
            (
                "day,time,cortisol_ug_dl\n1,08:00,abc\n",
                "`abc` is not a number",
            ),
            (
                "day,time,cortisol_ug_dl\n1,08:00,3,4\n",
                "line 2: malformed",
            ),
            ("day,time,cortisol_ug_dl\n1,08:00,450\n", "cortisol_nmol_l"),
            (
                "day,time,cortisol_nmol_l\n1,08:00,3\n1,09:00,18\n",
                "cortisol_ug_dl",
            ),
            ("day,time,cortisol_ug_dl\n", "no measurements"),
        ] {
            let e = format!(
                "{:#}",
                parse_measurements_csv(text, "m.csv", 2).unwrap_err()
            );
            assert!(e.contains("m.csv") && e.contains(needle), "{text:?}: {e}");
        }
    }
}
