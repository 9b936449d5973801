//! One-off dose files: CSV with header `day,time,dose_mg` (day counted from 1, time HH:MM).

use std::path::Path;

use anyhow::{Context, Result};
use hpa_core::circadian::DAY_MIN;
use hpa_core::dosing::{DoseEvent, check_dose_mg, parse_clock};

use super::table::reader_with_header;

/// Parse the text of a dose file (named `source` in messages).
pub fn parse_doses_csv(text: &str, source: &str) -> Result<Vec<DoseEvent>> {
    let mut rdr = reader_with_header(text, source, &["day", "time", "dose_mg"])?;
    let mut out = Vec::new();
    for (i, rec) in rdr.records().enumerate() {
        let line = i + 2;
        let rec = rec.with_context(|| format!("{source}, line {line}: malformed CSV row"))?;
        let day: u32 = rec[0].parse().ok().filter(|d| *d >= 1).with_context(|| {
            format!(
                "{source}, line {line}: day `{}` is not a whole number >= 1",
                &rec[0]
            )
        })?;
        let clock = parse_clock(&rec[1]).with_context(|| format!("{source}, line {line}"))?;
        let mg: f64 = rec[2].parse().with_context(|| {
            format!(
                "{source}, line {line}: dose `{}` is not a number of mg",
                &rec[2]
            )
        })?;
        let mg = check_dose_mg(&format!("{source}, line {line}"), mg)?;
        out.push(DoseEvent {
            t_min: f64::from(day - 1) * DAY_MIN + clock,
            dose_mg: mg,
        });
    }
    Ok(out)
}

/// Read a dose file.
pub fn read_doses_file(path: &Path) -> Result<Vec<DoseEvent>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read dose file {}", path.display()))?;
    parse_doses_csv(&text, &path.display().to_string())
}
