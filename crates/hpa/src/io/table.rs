//! CSV tables in and out: reading a file whose header must match exactly, and writing a
//! trajectory as `t_min,crh,acth,cortisol,<column>,dose_mg` (with `cortisol_free` after
//! `cortisol` for a patient whose kinetics bind cortisol).

use anyhow::{Context, Result, bail};
use hpa_core::closed_loop::DoseDecision;
use hpa_core::dosing::format_clock;
use hpa_core::fit::posterior_plan::PosteriorEvaluation;
use hpa_core::num;
use hpa_core::plant::simulate::Trajectory;

use crate::app::numbers::DoseDisplay;

/// A CSV reader over `text` (named `source` in messages) whose header must be `expected`.
pub fn reader_with_header<'a>(
    text: &'a str,
    source: &str,
    expected: &[&str],
) -> Result<csv::Reader<&'a [u8]>> {
    let columns: Vec<&[&str]> = expected.iter().map(std::slice::from_ref).collect();
    reader_with_columns(text, source, &columns)
}

/// A CSV reader over `text` whose header names each column by one of its accepted names
/// (`&[&["day"], &["time", "clock"], &["dose_mg"]]`), the first being the documented one.
pub fn reader_with_columns<'a>(
    text: &'a str,
    source: &str,
    columns: &[&[&str]],
) -> Result<csv::Reader<&'a [u8]>> {
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let headers = rdr
        .headers()
        .with_context(|| format!("{source}: cannot read the CSV header"))?;
    let ok = headers.len() == columns.len()
        && headers
            .iter()
            .zip(columns)
            .all(|(h, names)| names.contains(&h));
    if !ok {
        let documented: Vec<&str> = columns.iter().map(|c| c[0]).collect();
        let aliases: Vec<String> = columns
            .iter()
            .filter(|c| c.len() > 1)
            .map(|c| format!("`{}` for `{}`", c[1..].join("`, `"), c[0]))
            .collect();
        bail!(
            "{source}: header is `{}`; expected `{}`{}",
            headers.iter().collect::<Vec<_>>().join(","),
            documented.join(","),
            if aliases.is_empty() {
                String::new()
            } else {
                format!(" (or {})", aliases.join(", "))
            }
        );
    }
    Ok(rdr)
}

/// The CSV text of a trajectory with one extra column `name` (e.g. `circadian` or `reference`)
/// between cortisol and the dose: one row per sample, numbers as [`num`] writes them (exponent
/// form when huge or tiny), doses as `doses` shows them (as given without it).
pub fn trajectory_csv(
    tr: &Trajectory,
    name: &str,
    column: &[f64],
    doses: Option<DoseDisplay>,
) -> String {
    trajectory_csv_with_free(tr, None, name, column, doses)
}

/// [`trajectory_csv`] with, when `free` is given, free cortisol [µg/dL] in a column
/// `cortisol_free` right after the total `cortisol`.
pub fn trajectory_csv_with_free(
    tr: &Trajectory,
    free: Option<&[f64]>,
    name: &str,
    column: &[f64],
    doses: Option<DoseDisplay>,
) -> String {
    let mut s = String::with_capacity(tr.t_min.len() * 96);
    let free_header = if free.is_some() { "cortisol_free," } else { "" };
    s.push_str(&format!(
        "t_min,crh,acth,cortisol,{free_header}{name},dose_mg\n"
    ));
    for i in 0..tr.t_min.len() {
        let x = tr.x[i];
        let dose = match doses {
            Some(d) => d.text(tr.dose_mg[i]),
            None => num(tr.dose_mg[i]),
        };
        let free = free.map_or(String::new(), |f| format!("{},", num(f[i])));
        s.push_str(&format!(
            "{},{},{},{},{free}{},{dose}\n",
            num(tr.t_min[i]),
            num(x[0]),
            num(x[1]),
            num(x[2]),
            num(column[i])
        ));
    }
    s
}

/// Decisions as CSV `day,clock,dose_mg` (`hpa mpc`'s and `hpa next`'s doses.csv), one row each,
/// doses as `shown` writes them.
pub fn decisions_csv(decisions: &[DoseDecision], shown: DoseDisplay) -> String {
    let mut s = String::from("day,clock,dose_mg\n");
    for d in decisions {
        s.push_str(&format!(
            "{},{},{}\n",
            d.day,
            format_clock(d.clock_min),
            shown.text(d.dose_mg)
        ));
    }
    s
}

/// `band.csv`: `t_min,cortisol_p05,cortisol_p50,cortisol_p95` of a posterior evaluation.
pub fn band_csv(ev: &PosteriorEvaluation) -> String {
    let mut s = String::from("t_min,cortisol_p05,cortisol_p50,cortisol_p95\n");
    for i in 0..ev.t_min.len() {
        let row = [ev.t_min[i], ev.p05[i], ev.p50[i], ev.p95[i]].map(hpa_core::num);
        s.push_str(&(row.join(",") + "\n"));
    }
    s
}

/// The formulations table: one row a formulation, with its plan, daily dose, intakes and
/// clinical measures.
pub fn formulations_csv(r: &crate::app::formulations::FormulationsResult) -> String {
    let mut out = String::from(
        "formulation,plan,daily_mg,intakes_per_day,waking_time_below_3,time_below_zone,\
         time_above_zone,min_waking_cortisol_ug_dl,cortisol_0700_ug_dl,below_3_at_0700,cost\n",
    );
    for row in &r.rows {
        let c = &row.clinical;
        out.push_str(&format!(
            "{},{},{},{},{:.4},{:.4},{:.4},{:.3},{:.3},{},{:.5}\n",
            row.plan.formulation.name(),
            crate::app::formulations::plan_text(&row.plan),
            hpa_core::num(row.plan.daily_mg),
            row.plan.intakes_per_day(),
            c.waking_time_below_3,
            c.time_below_zone,
            c.time_above_zone,
            c.min_waking_cortisol_ug_dl,
            row.cortisol_0700_ug_dl,
            row.cortisol_0700_ug_dl < hpa_core::control::zone::LOW_UG_DL,
            row.plan.cost
        ));
    }
    out
}

/// The pump loop's samples: `t_min,clock,cortisol_ug_dl,reading_ug_dl,mode,cause,
/// correction_mg_per_h,rate_mg_per_h,window_mg` (reading empty when none came, cause empty
/// under control; the rate the interval's mean, the window total up to its end).
pub fn pump_loop_csv(r: &hpa_core::pump_loop::PumpLoopResult) -> String {
    use hpa_core::plant::interstitial::SensorSample;
    use hpa_core::pump_loop::Mode;
    let mut out = String::from(
        "t_min,clock,cortisol_ug_dl,reading_ug_dl,mode,cause,correction_mg_per_h,\
         rate_mg_per_h,window_mg\n",
    );
    for s in &r.samples {
        let reading = match s.sample {
            SensorSample::Reading(v) => hpa_core::num(v),
            SensorSample::Missing(_) => String::new(),
        };
        let (mode, cause, correction) = match s.decision.mode {
            Mode::Control {
                correction_mg_per_h,
            } => ("control", "", correction_mg_per_h),
            Mode::Fallback(c) => ("fallback", c.name(), 0.0),
        };
        let rate = s.decision.delivered_mg() * 60.0 / r.sample_min;
        out.push_str(&format!(
            "{},{},{},{reading},{mode},{cause},{},{},{}\n",
            hpa_core::num(s.t_min),
            hpa_core::dosing::format_clock(s.t_min),
            hpa_core::num(s.cortisol_ug_dl),
            hpa_core::num(correction),
            hpa_core::num(rate),
            hpa_core::num(s.decision.window_mg)
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn huge_and_tiny_values_are_written_in_exponent_form_and_read_back() {
        let tr = Trajectory {
            t_min: vec![0.0, 60.0],
            x: vec![[1e300, 2.5e-20, 7.5], [0.1, 12.25, 0.0]],
            gut_mg: vec![0.0, 0.0],
            dose_mg: vec![0.0, (12.2f64 / 0.1).round() * 0.1],
        };
        let circadian = [0.005, 0.5];
        let csv = trajectory_csv(
            &tr,
            "circadian",
            &circadian,
            Some(DoseDisplay::new(0.1, true)),
        );
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[1], "0,1e300,2.5e-20,7.5,0.005,0");
        assert_eq!(lines[2], "60,0.1,12.25,0,0.5,12.2");
        for l in &lines[1..] {
            assert!(l.split(',').all(|v| v.parse::<f64>().is_ok()), "{l}");
        }
        let with_free =
            trajectory_csv_with_free(&tr, Some(&[0.25, 1e-9]), "circadian", &circadian, None);
        let lines: Vec<&str> = with_free.lines().collect();
        assert_eq!(
            lines[0],
            "t_min,crh,acth,cortisol,cortisol_free,circadian,dose_mg"
        );
        assert_eq!(lines[1], "0,1e300,2.5e-20,7.5,0.25,0.005,0");
        assert!(
            lines[2].starts_with("60,0.1,12.25,0,1e-9,0.5,"),
            "{}",
            lines[2]
        );
    }
}
