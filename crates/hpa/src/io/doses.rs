//! One-off dose files: CSV with header `day,time,dose_mg` (day counted from 1, time HH:MM), or
//! `day,clock,dose_mg` as `hpa mpc` writes its `doses.csv`.

use std::path::Path;

use anyhow::{Context, Result, bail};
use hpa_core::dosing::{DoseEvent, check_dose_mg, parse_clock};
use hpa_core::model::circadian::DAY_MIN;

use super::table::reader_with_columns;

/// Parse the text of a dose file (named `source` in messages) for a run of `days` days; a dose
/// after the run's end (the end itself, 00:00 of day `days + 1`, is its last sample) is an error.
pub fn parse_doses_csv(text: &str, source: &str, days: u32) -> Result<Vec<DoseEvent>> {
    let mut rdr = reader_with_columns(text, source, &[&["day"], &["time", "clock"], &["dose_mg"]])?;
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
        let t_min = f64::from(day - 1) * DAY_MIN + clock;
        if t_min > f64::from(days) * DAY_MIN {
            bail!(
                "{source}, line {line}: a dose on day {day} at {} lies outside the {days} simulated \
                 days; simulate more days with --days",
                &rec[1]
            );
        }
        out.push(DoseEvent { t_min, dose_mg: mg });
    }
    Ok(out)
}

/// Read a dose file for a run of `days` days.
pub fn read_doses_file(path: &Path, days: u32) -> Result<Vec<DoseEvent>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read dose file {}", path.display()))?;
    parse_doses_csv(&text, &path.display().to_string(), days)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dose_after_the_last_day_names_the_file_line_and_flag() {
        let text = "day,time,dose_mg\n1,08:00,5\n3,08:00,5\n";
        let e = parse_doses_csv(text, "d.csv", 2).unwrap_err().to_string();
        assert!(
            e.contains("d.csv, line 3") && e.contains("day 3") && e.contains("--days"),
            "{e}"
        );
        // `clock` names the time column as well (doses.csv of `hpa mpc`).
        let c = parse_doses_csv("day,clock,dose_mg\n2,14:00,5\n", "d.csv", 2).unwrap();
        assert_eq!(c[0].t_min, DAY_MIN + 840.0);
        let e = parse_doses_csv("day,hour,dose_mg\n", "d.csv", 2)
            .unwrap_err()
            .to_string();
        assert!(e.contains("(or `clock` for `time`)"), "{e}");
        // 00:00 of the day after the last is the run's last sample: still inside.
        let ok = parse_doses_csv("day,time,dose_mg\n3,00:00,5\n", "d.csv", 2).unwrap();
        assert_eq!(ok[0].t_min, 2.0 * DAY_MIN);
    }

    #[test]
    fn a_clock_column_reads_like_a_time_column() {
        let a = parse_doses_csv("day,time,dose_mg\n1,08:00,5\n2,14:00,2.5\n", "a", 2).unwrap();
        let b = parse_doses_csv("day,clock,dose_mg\n1,08:00,5\n2,14:00,2.5\n", "b", 2).unwrap();
        assert_eq!(a, b);
        let e = parse_doses_csv("day,hour,dose_mg\n", "c", 2)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("expected `day,time,dose_mg` (or `clock` for `time`)"),
            "{e}"
        );
    }
}
