//! Measured cortisol files: CSV with header `day,time,cortisol_ug_dl` or
//! `day,time,cortisol_nmol_l` (serum total cortisol), `day,time,cortisol_free_nmol_l` (serum
//! free cortisol) or `day,time,cortisol_saliva_nmol_l` (salivary cortisol, read as free
//! cortisol, [`hpa_core::assay`]); `clock` is accepted for `time`; day counted from 1, time
//! HH:MM. The unit and what was measured come from the header (1 µg/dL = 27.59 nmol/L); values
//! are returned in µg/dL. Free and salivary cortisol need a patient with binding kinetics.
//!
//! A value below the assay's limit of quantification (LOQ) is written as the lab reports it,
//! `<14` (the limit, in the column's unit), or with an optional fourth column `loq` (the row's
//! limit, same unit): a row whose value is empty, `<…` or below its `loq` is censored at that
//! limit (the fit's Beal M3 likelihood).
//!
//! A value implausible for its unit is an error that suggests the other unit: above
//! [`MAX_UG_DL`] in a µg/dL column, a µg/dL series whose median exceeds
//! [`MAX_PLAUSIBLE_MEDIAN_UG_DL`] (both: a day curve in nmol/L), or a nmol/L column whose values
//! all stay below [`MIN_PLAUSIBLE_MAX_NMOL_L`] (a day curve in µg/dL); a free or salivary value
//! above [`MAX_FREE_NMOL_L`] is an error that suggests total cortisol.

use std::path::Path;

use anyhow::{Context, Result, bail};
use hpa_core::assay::MeasurementKind;
use hpa_core::dosing::{format_clock, parse_clock};
use hpa_core::model::circadian::DAY_MIN;

/// nmol/L per µg/dL (cortisol, molar mass 362.46 g/mol).
pub const NMOL_L_PER_UG_DL: f64 = 27.59;
/// Largest plausible serum cortisol [µg/dL] (2759 nmol/L, far above any stress response).
pub const MAX_UG_DL: f64 = 100.0;
/// A nmol/L day curve whose highest value is below this [nmol/L] (1.45 µg/dL) is almost surely
/// written in µg/dL.
pub const MIN_PLAUSIBLE_MAX_NMOL_L: f64 = 40.0;
/// A µg/dL day curve whose median is above this [µg/dL] (828 nmol/L, a level reached only at
/// the peak of a large dose) is almost surely written in nmol/L: a patient with low cortisol
/// (peak 3.4 µg/dL = 94 nmol/L) has nmol/L values below [`MAX_UG_DL`].
pub const MAX_PLAUSIBLE_MEDIAN_UG_DL: f64 = 30.0;

/// Largest plausible free or salivary cortisol [nmol/L]: the free cortisol of the median
/// binding patient at [`MAX_UG_DL`] total (about 509 nmol/L free at 2759 nmol/L total).
pub const MAX_FREE_NMOL_L: f64 = 500.0;

/// What a cortisol column measured and in which unit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CortisolUnit {
    /// Serum total cortisol [µg/dL].
    UgDl,
    /// Serum total cortisol [nmol/L].
    NmolL,
    /// Serum free cortisol [nmol/L].
    FreeNmolL,
    /// Salivary cortisol [nmol/L].
    SalivaNmolL,
}

impl CortisolUnit {
    /// Every column, in the order messages list them.
    pub const ALL: [CortisolUnit; 4] = [
        CortisolUnit::UgDl,
        CortisolUnit::NmolL,
        CortisolUnit::FreeNmolL,
        CortisolUnit::SalivaNmolL,
    ];

    /// The column name: `cortisol_ug_dl`, `cortisol_nmol_l`, `cortisol_free_nmol_l` or
    /// `cortisol_saliva_nmol_l`.
    pub fn column(self) -> &'static str {
        match self {
            CortisolUnit::UgDl => "cortisol_ug_dl",
            CortisolUnit::NmolL => "cortisol_nmol_l",
            CortisolUnit::FreeNmolL => "cortisol_free_nmol_l",
            CortisolUnit::SalivaNmolL => "cortisol_saliva_nmol_l",
        }
    }

    /// The column named `name`, if it is one.
    pub fn from_column(name: &str) -> Option<Self> {
        CortisolUnit::ALL.into_iter().find(|u| u.column() == name)
    }

    /// What the column measured.
    pub fn kind(self) -> MeasurementKind {
        match self {
            CortisolUnit::UgDl | CortisolUnit::NmolL => MeasurementKind::SerumTotal,
            CortisolUnit::FreeNmolL => MeasurementKind::SerumFree,
            CortisolUnit::SalivaNmolL => MeasurementKind::Saliva,
        }
    }

    /// A value in this unit, in µg/dL.
    pub fn to_ug_dl(self, v: f64) -> f64 {
        match self {
            CortisolUnit::UgDl => v,
            _ => v / NMOL_L_PER_UG_DL,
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
    /// Cortisol of the `kind` measured [µg/dL]; with `below_loq` the limit of quantification.
    pub cortisol_ug_dl: f64,
    /// Reported below the limit of quantification `cortisol_ug_dl` (censored).
    pub below_loq: bool,
    /// Serum total, serum free or salivary cortisol.
    pub kind: MeasurementKind,
}

impl MeasuredCortisol {
    /// The clock time as `HH:MM`.
    pub fn clock(&self) -> String {
        format_clock(self.clock_min)
    }

    /// The observation of the fit.
    pub fn observation(&self) -> hpa_core::fit::Observation {
        hpa_core::fit::Observation {
            t_min: self.t_min,
            cortisol_ug_dl: self.cortisol_ug_dl,
            kind: self.kind,
            below_loq: self.below_loq,
        }
    }
}

/// Check one value as written in `unit` (named `at` in messages) and return it in µg/dL.
pub fn cortisol_value(at: &str, unit: CortisolUnit, value: f64) -> Result<f64> {
    if !(value.is_finite() && value > 0.0) {
        bail!(
            "{at}: cortisol {} is not a positive number (a value below the assay's limit is \
             written `<LIMIT`)",
            hpa_core::num(value)
        );
    }
    if unit == CortisolUnit::UgDl && value > MAX_UG_DL {
        bail!(
            "{at}: cortisol {} µg/dL is implausible (above {MAX_UG_DL}); values like this \
             are nmol/L: write them under the header cortisol_nmol_l",
            hpa_core::num(value)
        );
    }
    if unit.kind().needs_binding() && value > MAX_FREE_NMOL_L {
        bail!(
            "{at}: {} cortisol {} nmol/L is implausible (above {MAX_FREE_NMOL_L}); values like \
             this are total serum cortisol: write them under the header cortisol_nmol_l",
            unit.kind().name(),
            hpa_core::num(value)
        );
    }
    Ok(unit.to_ug_dl(value))
}

/// Check a whole series written in `unit` (named `source`): a nmol/L series that never reaches
/// [`MIN_PLAUSIBLE_MAX_NMOL_L`] looks like µg/dL; a µg/dL series whose median is above
/// [`MAX_PLAUSIBLE_MEDIAN_UG_DL`] looks like nmol/L.
pub fn check_series_unit(
    source: &str,
    unit: CortisolUnit,
    values_as_written: &[f64],
) -> Result<()> {
    if values_as_written.is_empty() {
        return Ok(());
    }
    let max = values_as_written.iter().copied().fold(0.0, f64::max);
    if unit == CortisolUnit::NmolL && max < MIN_PLAUSIBLE_MAX_NMOL_L {
        bail!(
            "{source}: every cortisol value is below {MIN_PLAUSIBLE_MAX_NMOL_L} nmol/L (highest \
             {}); values like this are µg/dL: write them under the header cortisol_ug_dl",
            hpa_core::num(max)
        );
    }
    let mut sorted = values_as_written.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    let median = 0.5 * (sorted[(n - 1) / 2] + sorted[n / 2]);
    if unit == CortisolUnit::UgDl && median > MAX_PLAUSIBLE_MEDIAN_UG_DL {
        bail!(
            "{source}: the median cortisol is {} µg/dL ({} nmol/L), far above any day curve on \
             replacement (above {MAX_PLAUSIBLE_MEDIAN_UG_DL}); values like this are nmol/L: write \
             them under the header cortisol_nmol_l",
            hpa_core::num(median),
            hpa_core::num((median * NMOL_L_PER_UG_DL).round())
        );
    }
    Ok(())
}

/// The unit named by a header and whether it has a `loq` column, if it is one of the accepted
/// headers.
fn header_unit(headers: &csv::StringRecord) -> Option<(CortisolUnit, bool)> {
    let h: Vec<&str> = headers.iter().collect();
    let loq = match h.len() {
        3 => false,
        4 if h[3] == "loq" => true,
        _ => return None,
    };
    if h[0] != "day" || !(h[1] == "time" || h[1] == "clock") {
        return None;
    }
    CortisolUnit::from_column(h[2]).map(|u| (u, loq))
}

/// A value cell as written: a number, or `<L` (below the limit L), or empty (below the row's
/// `loq`); then the value or the limit in the column's unit and whether it is censored.
fn value_cell(at: &str, cell: &str, loq: Option<&str>) -> Result<(f64, bool)> {
    let number = |text: &str, what: &str| -> Result<f64> {
        text.trim()
            .parse::<f64>()
            .map_err(|_| anyhow::anyhow!("{at}: {what} `{text}` is not a number"))
    };
    let loq = match loq.map(str::trim) {
        None | Some("") => None,
        Some(l) => Some(number(l, "loq")?),
    };
    if let Some(limit) = cell.strip_prefix('<') {
        let limit = number(limit, "limit of quantification")?;
        return Ok((limit, true));
    }
    if cell.is_empty() {
        return match loq {
            Some(l) => Ok((l, true)),
            None => bail!(
                "{at}: no cortisol value; write the value, or `<LIMIT` for a value below the \
                 assay's limit of quantification"
            ),
        };
    }
    let v = number(cell, "cortisol")?;
    match loq {
        Some(l) if v < l => Ok((l, true)),
        _ => Ok((v, false)),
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
    let (unit, has_loq) = header_unit(&headers).with_context(|| {
        format!(
            "{source}, line 1: header is `{}`; expected `day,time,cortisol_ug_dl` or \
             `day,time,cortisol_nmol_l` (serum total), `day,time,cortisol_free_nmol_l` (serum \
             free) or `day,time,cortisol_saliva_nmol_l` (saliva); `clock` may replace `time`, \
             optionally with a fourth column `loq`",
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
        let (value, below_loq) = value_cell(&at, &rec[2], has_loq.then(|| &rec[3]))?;
        let cortisol_ug_dl = cortisol_value(&at, unit, value)?;
        if !below_loq {
            written.push(value);
        }
        out.push(MeasuredCortisol {
            day,
            clock_min,
            t_min: f64::from(day - 1) * DAY_MIN + clock_min,
            cortisol_ug_dl,
            below_loq,
            kind: unit.kind(),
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
    let text = super::input::read_text(path, "measurements file")?;
    parse_measurements_csv(&text, &path.display().to_string(), days)
}

/// [`read_measurements_file`] for a use that needs measured values (the controller of `hpa
/// next`): a value below the limit of quantification is an error naming its line.
pub fn read_quantified_file(path: &Path, days: u32) -> Result<Vec<MeasuredCortisol>> {
    let m = read_measurements_file(path, days)?;
    if let Some(i) = m.iter().position(|m| m.below_loq) {
        bail!(
            "{}: measurement {} (day {} {}) is below the limit of quantification; the controller \
             needs measured values: leave it out, or give the value the lab measured",
            path.display(),
            i + 1,
            m[i].day,
            m[i].clock()
        );
    }
    Ok(m)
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
        assert_eq!(b[0].kind, MeasurementKind::SerumTotal);
    }

    #[test]
    fn free_and_saliva_columns_read_their_kind_in_micrograms() {
        for (column, kind) in [
            ("cortisol_free_nmol_l", MeasurementKind::SerumFree),
            ("cortisol_saliva_nmol_l", MeasurementKind::Saliva),
        ] {
            let text = format!("day,time,{column}\n1,08:00,27.59\n1,22:00,<1\n");
            let m = parse_measurements_csv(&text, "s.csv", 1).unwrap();
            assert!((m[0].cortisol_ug_dl - 1.0).abs() < 1e-12);
            assert!(m[1].below_loq && (m[1].cortisol_ug_dl - 1.0 / 27.59).abs() < 1e-15);
            assert!(
                m.iter()
                    .all(|x| x.kind == kind && x.observation().kind == kind)
            );
            // A total serum value under a free column is refused, naming the total column.
            let e =
                parse_measurements_csv(&format!("day,time,{column}\n1,08:00,600\n"), "s.csv", 1)
                    .unwrap_err()
                    .to_string();
            assert!(
                e.contains("s.csv, line 2") && e.contains("cortisol_nmol_l"),
                "{e}"
            );
        }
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
