//! The end of a run or a merge: `summary.json` (per-policy statistics, the paired comparisons
//! against the baseline, the subgroup tables, provenance and the data files' digests), the
//! figures and `report.md`, all computed from the aggregate alone (so a merge writes the same
//! bytes).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use plotters::style::RGBColor;
use serde_json::{Map, Value, json};

use super::aggregate::{Aggregate, PolicyAggregate, histogram_percentile, profile_clocks};
use super::compare::{self, Comparisons, PolicyComparison, SUBGROUPS};
use super::files::FileDigest;
use super::manifest::Manifest;
use super::metrics::{Better, METRICS, Metric, metric_index};
use super::stats::{Stats, stats};
use crate::plot::bars::{BarFigure, BarPanel};
use crate::plot::stack::{Line, Panel, StackFigure, TimeAxis};
use crate::plot::style::{CORTISOL_RANGE_UG_DL, Case};
use crate::plot::{Figure, Format, render};

fn stats_json(values: &[f64]) -> Value {
    match stats(values) {
        Some(s) => json!({"mean": s.mean, "p05": s.p05, "p50": s.p50, "p95": s.p95}),
        None => Value::Null,
    }
}

/// summary.json.
pub fn summary(
    m: &Manifest,
    agg: &Aggregate,
    c: &Comparisons,
    files: &[(String, FileDigest)],
) -> Value {
    let mut policies = Map::new();
    for (name, a) in m.policies.iter().zip(&agg.policies) {
        let mut p = Map::new();
        for (k, metric) in METRICS.iter().enumerate() {
            p.insert(metric.key.into(), stats_json(&a.column(k)));
        }
        p.insert("limit_violations".into(), a.limit_violations.into());
        p.insert("failures".into(), a.failures.into());
        policies.insert(name.clone(), Value::Object(p));
    }
    let (comparisons, subgroups) = compare::to_json(&m.policies, c);
    let files: Map<String, Value> = files
        .iter()
        .map(|(name, d)| (name.clone(), json!(d)))
        .collect();
    json!({
        "hpa_version": m.hpa_version,
        "command_line": m.command_line,
        "patients": m.end_patient - m.first_patient,
        "seed": m.seed,
        "population": m.population,
        "population_sha256": m.population_sha256,
        "days": m.days,
        "reference": m.reference,
        "reference_sha256": m.reference_sha256,
        "policy_files": m.policy_files,
        "dose_model": m.dose_model,
        "information": information_json(m),
        "limits": {
            "max_dose_mg": m.max_dose_mg,
            "daily_max_mg": m.daily_max_mg,
            "dose_step_mg": m.dose_step_mg,
        },
        "metrics": compare::metrics_json(),
        "policies": Value::Object(policies),
        "baseline": m.baseline,
        "comparison_method": compare::method_json(),
        "comparisons": comparisons,
        "subgroups": subgroups,
        "files": Value::Object(files),
    })
}

/// What the controller policies knew: the information, what they measured, the day curve.
fn information_json(m: &Manifest) -> Value {
    json!({
        "information": m.information,
        "measure": m.measure,
        "day_curve": m.day_curve,
        "fit_parameters": m.fit_parameters,
    })
}

/// What the controller policies knew, as a sentence of report.md.
pub fn information_text(m: &Manifest) -> String {
    let measured = match m.measure.as_str() {
        "hourly" => "and measured noise-free cortisol every hour of the run".to_string(),
        other => match other.strip_prefix("day-curve-every ") {
            Some("1") => "and read a new day curve (the same times, assay and limit) every day \
                          of the run, as `hpa next` reads measurements"
                .to_string(),
            Some(n) => format!(
                "and read a new day curve (the same times, assay and limit) every {n} days of \
                 the run (days {n}, 2 × {n}, …), as `hpa next` reads measurements"
            ),
            None => "and measured nothing during the run (each followed its plan)".to_string(),
        },
    };
    let knew = match (m.information.as_str(), &m.day_curve) {
        ("oracle", _) => "**oracle**: designed on each virtual patient's true parameters, which \
                          no clinic knows (an upper bound, not a clinic's result),"
            .to_string(),
        ("population", _) => "**population**: designed on the population's typical patient \
                              (its median parameters),"
            .to_string(),
        (_, Some(d)) => format!(
            "**fitted**: designed on each patient fitted (`{}`, as `hpa fit`) to a day curve \
             drawn on day {} of `{}` at {} with a {} % assay error and censored below {} nmol/L,",
            m.fit_parameters.join(", "),
            d.days,
            d.start_regimen,
            d.clock.join(", "),
            d.assay_cv * 100.0,
            d.assay_loq_nmol_l
        ),
        (other, None) => format!("`{other}`,"),
    };
    let risk = match m
        .day_curve
        .as_ref()
        .and_then(|d| d.posterior_draws.zip(d.max_low_risk))
    {
        Some((n, r)) => format!(
            " The `clinical` policy planned over {n} draws of each fit's posterior: a plan whose \
             one-sided 95 % bound on the share of draws with waking cortisol below 3 µg/dL is \
             at most {} %, or the plan with the fewest such draws when none is \
             (docs/clinical.md).",
            (r * 1e4).round() / 1e2
        ),
        None => String::new(),
    };
    format!(
        "What the controller policies knew: {knew} {measured}.{risk} Fixed regimens need no \
         knowledge."
    )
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
    values: impl Fn(&PolicyAggregate) -> Vec<f64>,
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
        for x in &v {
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

/// The days the metrics are over: from day 2 (day 1 is the start), or day 1 of a one-day run.
fn measured_days(days: u32) -> &'static str {
    if days > 1 {
        "day 2 to the end"
    } else {
        "day 1 (a one-day run has no day to leave out for the start)"
    }
}

fn subtitle(m: &Manifest) -> String {
    format!(
        "population {}, {} patients, seed {}, {} days, reference {}, {} doses; metrics over {}",
        m.population,
        m.end_patient - m.first_patient,
        m.seed,
        m.days,
        m.reference,
        m.dose_model,
        measured_days(m.days)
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

/// Metric `key`'s successful values of a policy.
fn column(a: &PolicyAggregate, key: &str) -> Vec<f64> {
    metric_index(key).map_or_else(Vec::new, |k| a.column(k))
}

/// The figures: name (without extension) and figure.
fn figures(m: &Manifest, agg: &Aggregate) -> Vec<(&'static str, Figure)> {
    let rmse_top = agg
        .policies
        .iter()
        .flat_map(|a| column(a, "rmse_ug_dl"))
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
                |a| column(a, "rmse_ug_dl"),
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
                |a| column(a, "time_in_range"),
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
                |a| column(a, "time_below_3"),
                100.0,
                100.0,
            )
            .into(),
        ),
        ("fig_last_day_band", band_figure(m, agg).into()),
    ]
}

fn fmt_stats(s: Option<Stats>, metric: &Metric) -> String {
    let (scale, d) = (metric.scale, metric.decimals);
    match s {
        Some(s) => format!(
            "{} ({}, {}, {})",
            fmt(s.mean * scale, d),
            fmt(s.p05 * scale, d),
            fmt(s.p50 * scale, d),
            fmt(s.p95 * scale, d)
        ),
        None => "–".into(),
    }
}

/// A number to `d` decimals, without a minus sign on zero.
fn fmt(x: f64, d: usize) -> String {
    let s = format!("{x:.d$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => s,
    }
}

/// A share in % to the nearest whole percent.
fn pct(x: f64) -> String {
    format!("{:.0} %", 100.0 * x)
}

/// "mean [lo, hi]" of a difference in the report's unit.
fn fmt_difference(metric: &Metric, d: &super::stats::Difference) -> String {
    let (s, k) = (metric.scale, metric.decimals);
    let ci = match d.ci95 {
        Some((lo, hi)) => format!(" [{}, {}]", fmt(lo * s, k), fmt(hi * s, k)),
        None => String::new(),
    };
    format!("{}{ci}", fmt(d.mean * s, k))
}

/// The table of one comparison over all patients: per metric the mean difference with its
/// interval and the shares of patients.
fn comparison_table(r: &mut String, names: &[String], baseline: &str, c: &PolicyComparison) {
    let name = &names[c.policy];
    let _ = writeln!(
        r,
        "\n### `{name}` − `{baseline}`\n\n{} patients ran under both.\n",
        c.patients
    );
    let Some(diffs) = &c.metrics else {
        let _ = writeln!(r, "No patient ran under both policies.");
        return;
    };
    let _ = writeln!(r, "| metric | mean difference [95 % CI] | patients |");
    let _ = writeln!(r, "|---|---|---|");
    for (metric, d) in METRICS.iter().zip(diffs) {
        let sh = d.shares;
        let patients = match metric.better {
            Better::Lower => format!(
                "{} better, {} tied, {} worse",
                pct(sh.lower),
                pct(sh.tie),
                pct(sh.higher)
            ),
            Better::Higher => format!(
                "{} better, {} tied, {} worse",
                pct(sh.higher),
                pct(sh.tie),
                pct(sh.lower)
            ),
            Better::Neither => format!(
                "{} lower, {} tied, {} higher",
                pct(sh.lower),
                pct(sh.tie),
                pct(sh.higher)
            ),
        };
        let _ = writeln!(
            r,
            "| {} ({}) | {} | {patients} |",
            metric.label,
            metric.unit,
            fmt_difference(metric, d),
        );
    }
}

/// A table row of a metric: its label and unit, then the cells.
fn metric_row(r: &mut String, metric: &Metric, cells: &[String]) {
    let _ = writeln!(
        r,
        "| {} ({}) | {} |",
        metric.label,
        metric.unit,
        cells.join(" | ")
    );
}

/// The subgroup tables: per comparison, the mean difference [CI] of every metric per tertile.
fn subgroup_tables(r: &mut String, names: &[String], baseline: &str, c: &Comparisons) {
    for t in &c.subgroups {
        let s = &SUBGROUPS[t.subgroup];
        let _ = writeln!(r, "\n## Subgroups: tertiles of the {}\n", s.label);
        let heads: Vec<String> = s
            .tertile_names
            .iter()
            .zip(&t.tertiles)
            .map(|(which, g)| match g.range {
                Some((lo, hi)) => format!(
                    "{which}: {}–{} {}, {} patients",
                    fmt(lo, s.decimals),
                    fmt(hi, s.decimals),
                    s.unit,
                    g.patients
                ),
                None => format!("{which}: no patients"),
            })
            .collect();
        for (i, _) in c.overall.iter().enumerate() {
            let policy = names[c.overall[i].policy].as_str();
            let _ = writeln!(
                r,
                "`{policy}` − `{baseline}`, mean difference [95 % CI] per tertile:\n"
            );
            let _ = writeln!(r, "| metric | {} |", heads.join(" | "));
            let _ = writeln!(r, "|---|---|---|---|");
            for (k, metric) in METRICS.iter().enumerate() {
                let cells: Vec<String> = t
                    .tertiles
                    .iter()
                    .map(|g| match &g.comparisons[i].metrics {
                        Some(d) => fmt_difference(metric, &d[k]),
                        None => "–".into(),
                    })
                    .collect();
                metric_row(r, metric, &cells);
            }
            let _ = writeln!(r);
        }
    }
}

/// report.md.
pub fn report(m: &Manifest, agg: &Aggregate, c: &Comparisons) -> String {
    let mut r = String::new();
    let n = m.end_patient - m.first_patient;
    let _ = writeln!(r, "# In-silico trial\n");
    let _ = writeln!(
        r,
        "Population `{}` (preset `{}`), {n} patients, seed {}, {} days, reference `{}`, `{}` doses; limits of the fixed regimens and the QP presets {} mg per dose, {} mg per day, dose step {} mg (the `clinical` policy keeps its guideline limits unless they are set: 20 mg per dose, 15–25 mg per day, 2.5-mg steps). Metrics are over {} (minute samples); the last-day band is over the patients whose run succeeded.\n",
        m.population,
        m.base_preset,
        m.seed,
        m.days,
        m.reference,
        m.dose_model,
        m.max_dose_mg,
        m.daily_max_mg,
        m.dose_step_mg,
        measured_days(m.days)
    );
    let _ = writeln!(r, "{}\n", information_text(m));
    let _ = writeln!(r, "Made by hpa {} with\n", m.hpa_version);
    let _ = writeln!(r, "```\n{}\n```\n", shell_words(&m.command_line));
    for (what, sha) in [
        ("population file", &m.population_sha256),
        ("reference file", &m.reference_sha256),
    ] {
        if let Some(sha) = sha {
            let _ = writeln!(r, "SHA-256 of the {what}: `{sha}`\n");
        }
    }
    for f in &m.policy_files {
        let _ = writeln!(r, "SHA-256 of the file of `{}`: `{}`\n", f.policy, f.sha256);
    }
    let _ = writeln!(r, "Drawn parameters (log-normal; median, CV):\n");
    for d in &m.drawn {
        let _ = writeln!(r, "- `{}`: {}, {}", d.name, d.median, d.cv);
    }
    let _ = writeln!(
        r,
        "\n## Policies\n\nEach cell: mean (5th, 50th, 95th percentile) over the patients whose run succeeded.\n"
    );
    let _ = writeln!(r, "| metric | {} |", m.policies.join(" | "));
    let _ = writeln!(r, "|---|{}", "---|".repeat(m.policies.len()));
    for (k, metric) in METRICS.iter().enumerate() {
        let cells: Vec<String> = agg
            .policies
            .iter()
            .map(|a| fmt_stats(stats(&a.column(k)), metric))
            .collect();
        metric_row(&mut r, metric, &cells);
    }
    let violations: Vec<String> = agg
        .policies
        .iter()
        .map(|a| a.limit_violations.to_string())
        .collect();
    let failures: Vec<String> = agg
        .policies
        .iter()
        .map(|a| a.failures.to_string())
        .collect();
    let _ = writeln!(r, "| limit violations | {} |", violations.join(" | "));
    let _ = writeln!(r, "| failed runs | {} |", failures.join(" | "));
    let baseline = m.baseline.as_str();
    if !c.overall.is_empty() {
        let _ = writeln!(
            r,
            "\n## Paired comparisons against `{baseline}`\n\nThe same virtual patients under each policy: per patient the difference policy − `{baseline}`, its mean with a 95 % interval (BCa bootstrap: patients resampled, {} resamples, seeded from the trial's seed), and the shares of patients better, tied and worse under the policy (a tie: the difference prints as zero at the table's precision; for a metric without a better direction, lower and higher).",
            super::stats::RESAMPLES
        );
        for pc in &c.overall {
            comparison_table(&mut r, &m.policies, baseline, pc);
        }
        subgroup_tables(&mut r, &m.policies, baseline, c);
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

/// The command line as a shell would take it back (arguments quoted where needed).
fn shell_words(args: &[String]) -> String {
    args.iter()
        .map(|a| {
            if !a.is_empty()
                && a.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_=:,./+@%".contains(c))
            {
                a.clone()
            } else {
                format!("'{}'", a.replace('\'', "'\\''"))
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// The figures' file names (without `.png`), in the order of [`figures`].
pub const FIGURES: [&str; 4] = [
    "fig_rmse",
    "fig_time_in_range",
    "fig_time_below_3",
    "fig_last_day_band",
];

/// Write summary.json, the figures (PNG) and report.md into `dir`.
pub fn finish(
    m: &Manifest,
    agg: &Aggregate,
    files: &[(String, FileDigest)],
    dir: &Path,
) -> Result<()> {
    let c = compare::comparisons(m, agg);
    std::fs::write(
        dir.join("summary.json"),
        serde_json::to_string_pretty(&summary(m, agg, &c, files))? + "\n",
    )?;
    for (name, fig) in figures(m, agg) {
        std::fs::write(dir.join(format!("{name}.png")), render(&fig, Format::Png)?)?;
    }
    std::fs::write(dir.join("report.md"), report(m, agg, &c))?;
    Ok(())
}
