//! The end of a run or a merge: `summary.json`, `profile_counts.csv`-based figures and
//! `report.md`, all computed from the aggregate alone (so a merge writes the same bytes).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use plotters::style::RGBColor;
use serde_json::{Value, json};

use super::aggregate::{
    Aggregate, PolicyAggregate, histogram_percentile, percentile, profile_clocks,
};
use super::manifest::Manifest;
use crate::plot::bars::{BarFigure, BarPanel};
use crate::plot::stack::{Line, Panel, StackFigure, TimeAxis};
use crate::plot::style::{CORTISOL_RANGE_UG_DL, Case};
use crate::plot::{Figure, Format, render};

/// Mean and 5th, 50th, 95th percentiles.
#[derive(Debug, Clone, Copy)]
pub struct Stats {
    pub mean: f64,
    pub p05: f64,
    pub p50: f64,
    pub p95: f64,
}

/// Statistics of values in patient order (the mean sums in that order).
pub fn stats(values: &[f64]) -> Option<Stats> {
    if values.is_empty() {
        return None;
    }
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    let mut s = values.to_vec();
    s.sort_by(f64::total_cmp);
    Some(Stats {
        mean,
        p05: percentile(&s, 0.05),
        p50: percentile(&s, 0.5),
        p95: percentile(&s, 0.95),
    })
}

fn stats_json(values: &[f64]) -> Value {
    match stats(values) {
        Some(s) => json!({"mean": s.mean, "p05": s.p05, "p50": s.p50, "p95": s.p95}),
        None => Value::Null,
    }
}

/// summary.json.
pub fn summary(m: &Manifest, agg: &Aggregate) -> Value {
    let mut policies = serde_json::Map::new();
    for (name, a) in m.policies.iter().zip(&agg.policies) {
        policies.insert(
            name.clone(),
            json!({
                "rmse_ug_dl": stats_json(&a.rmse_ug_dl),
                "time_in_range": stats_json(&a.time_in_range),
                "time_below_3": stats_json(&a.time_below_3),
                "mean_daily_mg": stats_json(&a.mean_daily_mg),
                "limit_violations": a.limit_violations,
                "failures": a.failures,
            }),
        );
    }
    json!({
        "patients": m.end_patient - m.first_patient,
        "seed": m.seed,
        "population": m.population,
        "days": m.days,
        "reference": m.reference,
        "dose_model": m.dose_model,
        "limits": {
            "max_dose_mg": m.max_dose_mg,
            "daily_max_mg": m.daily_max_mg,
            "dose_step_mg": m.dose_step_mg,
        },
        "policies": Value::Object(policies),
    })
}

/// The colour of a policy: the reproduce colours for the named ones, a palette otherwise.
fn color(name: &str, i: usize) -> RGBColor {
    match name {
        "hc20" => Case::Hc20.color(),
        "hc25" => Case::Hc25.color(),
        "paper" => Case::MpcPaper.color(),
        "recommended" => Case::MpcRecommended.color(),
        _ => [
            RGBColor(86, 180, 233),
            RGBColor(213, 94, 0),
            RGBColor(80, 80, 160),
            RGBColor(0, 0, 0),
        ][i % 4],
    }
}

/// A histogram figure of one metric: 10 equal bins from 0 to `top`, share of patients per policy.
fn histogram(
    m: &Manifest,
    agg: &Aggregate,
    title: &str,
    unit: &str,
    values: impl Fn(&PolicyAggregate) -> &[f64],
    scale: f64,
    top: f64,
) -> BarFigure {
    const BINS: usize = 10;
    let w = top / BINS as f64;
    let categories = (0..BINS)
        .map(|b| {
            (
                format!("{:.3}–", b as f64 * w),
                format!("{:.3}", (b + 1) as f64 * w),
            )
        })
        .map(|(a, b)| (trim(&a), trim(&b)))
        .collect();
    let mut share = vec![vec![None; m.policies.len()]; BINS];
    for (g, a) in agg.policies.iter().enumerate() {
        let v = values(a);
        if v.is_empty() {
            continue;
        }
        let mut counts = [0usize; BINS];
        for x in v {
            let b = ((x * scale / w).floor().max(0.0) as usize).min(BINS - 1);
            counts[b] += 1;
        }
        for b in 0..BINS {
            share[b][g] = Some(100.0 * counts[b] as f64 / v.len() as f64);
        }
    }
    BarFigure {
        title: title.to_string(),
        subtitle: Some(subtitle(m)),
        categories,
        groups: m
            .policies
            .iter()
            .enumerate()
            .map(|(i, p)| (p.clone(), color(p, i)))
            .collect(),
        panels: vec![BarPanel {
            title: format!("Share of patients per bin of {unit}"),
            y_label: "patients [%]".into(),
            values: share,
            decimals: 0,
            y_max: Some(100.0),
            band: None,
        }],
        width: 1400,
        panel_height: 420,
    }
}

fn trim(s: &str) -> String {
    let t = s.trim_end_matches('–');
    let dash = if t.len() < s.len() { "–" } else { "" };
    let t = if t.contains('.') {
        t.trim_end_matches('0').trim_end_matches('.')
    } else {
        t
    };
    format!("{t}{dash}")
}

fn subtitle(m: &Manifest) -> String {
    format!(
        "population {}, {} patients, seed {}, {} days, reference {}, {} doses; metrics from day 2",
        m.population,
        m.end_patient - m.first_patient,
        m.seed,
        m.days,
        m.reference,
        m.dose_model
    )
}

/// The last day's cortisol percentiles per policy (5–95 %, 25–75 %, median).
fn band_figure(m: &Manifest, agg: &Aggregate) -> StackFigure {
    let clocks = profile_clocks();
    let mut fig = StackFigure::new(
        "Cortisol on the last day: percentiles over the patients",
        TimeAxis::ClockHours,
        0.0,
        1440.0,
    );
    fig.subtitle = Some(subtitle(m));
    for (i, (name, a)) in m.policies.iter().zip(&agg.policies).enumerate() {
        let mut p = Panel::new(
            format!("({}) {name}", (b'a' + (i % 26) as u8) as char),
            "cortisol [µg/dL]",
            300,
        );
        p.range = Some(CORTISOL_RANGE_UG_DL);
        let c = color(name, i);
        let q = |q: f64| -> Vec<f64> {
            a.profile
                .iter()
                .map(|h| histogram_percentile(h, q))
                .collect()
        };
        if a.failures < (m.end_patient - m.first_patient) {
            p.lines.push(Line::new("median", c, clocks.clone(), q(0.5)));
            let mut l = Line::new("25th and 75th percentiles", c, clocks.clone(), q(0.25));
            l.width = 1;
            p.lines.push(l.clone());
            l.y = q(0.75);
            p.lines.push(l);
            let l = Line::new("5th and 95th percentiles", c, clocks.clone(), q(0.05)).dashed();
            p.lines.push(l.clone());
            let mut l = l;
            l.y = q(0.95);
            p.lines.push(l);
        }
        p.y_top_min = 25.0;
        fig.panels.push(p);
    }
    fig
}

/// The figures: name (without extension) and figure.
fn figures(m: &Manifest, agg: &Aggregate) -> Vec<(&'static str, Figure)> {
    let rmse_top = agg
        .policies
        .iter()
        .flat_map(|a| a.rmse_ug_dl.iter().copied())
        .fold(1.0f64, f64::max)
        .ceil();
    vec![
        (
            "fig_rmse",
            histogram(
                m,
                agg,
                "RMSE of cortisol against the reference",
                "RMSE [µg/dL]",
                |a| &a.rmse_ug_dl,
                1.0,
                rmse_top,
            )
            .into(),
        ),
        (
            "fig_time_in_range",
            histogram(
                m,
                agg,
                "Time with cortisol in 3–25 µg/dL",
                "time in range [%]",
                |a| &a.time_in_range,
                100.0,
                100.0,
            )
            .into(),
        ),
        (
            "fig_time_below_3",
            histogram(
                m,
                agg,
                "Time with cortisol below 3 µg/dL",
                "time below 3 µg/dL [%]",
                |a| &a.time_below_3,
                100.0,
                100.0,
            )
            .into(),
        ),
        ("fig_last_day_band", band_figure(m, agg).into()),
    ]
}

fn fmt_stats(s: Option<Stats>, scale: f64, decimals: usize) -> String {
    match s {
        Some(s) => format!(
            "{:.d$} ({:.d$}, {:.d$}, {:.d$})",
            s.mean * scale,
            s.p05 * scale,
            s.p50 * scale,
            s.p95 * scale,
            d = decimals
        ),
        None => "–".into(),
    }
}

/// report.md.
pub fn report(m: &Manifest, agg: &Aggregate) -> String {
    let mut r = String::new();
    let n = m.end_patient - m.first_patient;
    let _ = writeln!(r, "# In-silico trial\n");
    let _ = writeln!(
        r,
        "Population `{}` (preset `{}`), {n} patients, seed {}, {} days, reference `{}`, `{}` doses; limits {} mg per dose, {} mg per day, dose step {} mg. Metrics are over day 2 to the end (minute samples); the last-day band is over the patients whose run succeeded.\n",
        m.population,
        m.base_preset,
        m.seed,
        m.days,
        m.reference,
        m.dose_model,
        m.max_dose_mg,
        m.daily_max_mg,
        m.dose_step_mg
    );
    let _ = writeln!(r, "Drawn parameters (log-normal; median, CV):\n");
    for d in &m.drawn {
        let _ = writeln!(r, "- `{}`: {}, {}", d.name, d.median, d.cv);
    }
    let _ = writeln!(
        r,
        "\nEach cell: mean (5th, 50th, 95th percentile) over the patients.\n"
    );
    let _ = writeln!(
        r,
        "| policy | RMSE (µg/dL) | time in 3–25 µg/dL (%) | time below 3 µg/dL (%) | mean daily dose (mg) | limit violations | failed runs |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|---|---|");
    for (name, a) in m.policies.iter().zip(&agg.policies) {
        let _ = writeln!(
            r,
            "| {name} | {} | {} | {} | {} | {} | {} |",
            fmt_stats(stats(&a.rmse_ug_dl), 1.0, 2),
            fmt_stats(stats(&a.time_in_range), 100.0, 1),
            fmt_stats(stats(&a.time_below_3), 100.0, 1),
            fmt_stats(stats(&a.mean_daily_mg), 1.0, 1),
            a.limit_violations,
            a.failures
        );
    }
    let _ = writeln!(r);
    for name in FIGURES {
        let _ = writeln!(r, "![{name}]({name}.png)\n");
    }
    let _ = writeln!(
        r,
        "The patients are simulated by a model: the results compare policies on that model and its assumed between-patient variability, not on patients. A failed run (no equilibrium, solver failure) is listed in patients.csv with its reason."
    );
    r
}

/// The figures' file names (without `.png`), in the order of [`figures`].
pub const FIGURES: [&str; 4] = [
    "fig_rmse",
    "fig_time_in_range",
    "fig_time_below_3",
    "fig_last_day_band",
];

/// Write summary.json, the figures (PNG) and report.md into `dir`.
pub fn finish(m: &Manifest, agg: &Aggregate, dir: &Path) -> Result<()> {
    std::fs::write(
        dir.join("summary.json"),
        serde_json::to_string_pretty(&summary(m, agg))? + "\n",
    )?;
    for (name, fig) in figures(m, agg) {
        std::fs::write(dir.join(format!("{name}.png")), render(&fig, Format::Png)?)?;
    }
    std::fs::write(dir.join("report.md"), report(m, agg))?;
    Ok(())
}
