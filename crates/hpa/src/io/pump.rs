//! Pump programs: CSV with header `start,end,mg_per_h`, clock times HH:MM (an end of 24:00 is
//! midnight at the day's end). The blocks are checked (overlaps, rates, resolution) by
//! [`hpa_core::formulation::PumpProgram::new`].

use std::path::Path;

use anyhow::{Context, Result};
use hpa_core::dosing::parse_clock;
use hpa_core::formulation::PumpBlock;
use hpa_core::model::circadian::DAY_MIN;

use super::table::reader_with_columns;

/// The blocks of a program's text (named `source` in messages).
pub fn parse_rates_csv(text: &str, source: &str) -> Result<Vec<PumpBlock>> {
    let mut rdr = reader_with_columns(text, source, &[&["start"], &["end"], &["mg_per_h"]])?;
    let mut out = Vec::new();
    for (i, rec) in rdr.records().enumerate() {
        let line = i + 2;
        let rec = rec.with_context(|| format!("{source}, line {line}: malformed CSV row"))?;
        let start_min = parse_clock(&rec[0]).with_context(|| format!("{source}, line {line}"))?;
        let end_min = if rec[1].trim() == "24:00" {
            DAY_MIN
        } else {
            parse_clock(&rec[1]).with_context(|| format!("{source}, line {line}"))?
        };
        let rate_mg_per_h: f64 = rec[2].trim().parse().with_context(|| {
            format!(
                "{source}, line {line}: rate `{}` is not a number of mg/h",
                &rec[2]
            )
        })?;
        out.push(PumpBlock {
            start_min,
            end_min,
            rate_mg_per_h,
        });
    }
    if out.is_empty() {
        anyhow::bail!("{source}: no blocks; expected rows start,end,mg_per_h");
    }
    Ok(out)
}

/// The blocks of the program file at `path`.
pub fn read_rates_file(path: &Path) -> Result<Vec<PumpBlock>> {
    let text = super::input::read_text(path, "pump program")?;
    parse_rates_csv(&text, &path.display().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_program_reads_with_a_midnight_end_and_bad_rows_name_their_line() {
        let b = parse_rates_csv(
            "start,end,mg_per_h\n00:00,08:00,1.2\n19:00,24:00,0.4\n",
            "p",
        )
        .unwrap();
        assert_eq!(b.len(), 2);
        assert_eq!(b[1].end_min, DAY_MIN);
        let e = parse_rates_csv("start,end,mg_per_h\n00:00,08:00,fast\n", "p.csv").unwrap_err();
        assert!(format!("{e:#}").contains("p.csv, line 2"), "{e:#}");
        let e = parse_rates_csv("start,end,mg_per_h\n25:00,08:00,1\n", "p.csv").unwrap_err();
        assert!(format!("{e:#}").contains("line 2"), "{e:#}");
    }
}
