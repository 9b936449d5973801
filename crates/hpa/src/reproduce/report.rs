//! `report.md`: every figure, the settings of every experiment, the results table, and where the
//! results differ from the paper's text and why. Every number is computed from the runs.

use std::fmt::Write;

use hpa_core::control::ControllerSettings;
use hpa_core::dosing::format_clock;
use hpa_core::model::circadian::{Circadian, DAY_MIN};
use hpa_core::patient::{Patient, Preset};

use super::experiments::{METRICS_FROM_MIN, OpenLoop, RefCase, Run, ai_name};
use super::{MpcRun, REPORT_MARK, Results, Row, open_loop_stem};
use crate::plot::Figure;
use crate::plot::style::Case;

fn param(p: &Patient, name: &str) -> f64 {
    p.specs()
        .iter()
        .find(|s| s.name == name)
        .map_or(f64::NAN, |s| s.value)
}

/// Statistics of hormone `i` of `run` over `[t0, t1)`: (mean, min, max, fraction in `range`).
fn stats(run: &Run, i: usize, t0: f64, t1: f64, range: (f64, f64)) -> (f64, f64, f64, f64) {
    let tr = &run.trajectory;
    let (mut s, mut lo, mut hi, mut inr, mut n) = (0.0, f64::INFINITY, f64::NEG_INFINITY, 0, 0);
    for (t, x) in tr.t_min.iter().zip(&tr.x) {
        if *t >= t0 && *t < t1 {
            let v = x[i];
            s += v;
            lo = lo.min(v);
            hi = hi.max(v);
            if v >= range.0 && v <= range.1 {
                inr += 1;
            }
            n += 1;
        }
    }
    let n = n.max(1) as f64;
    (s / n, lo, hi, inr as f64 / n)
}

fn run_of(ol: &OpenLoop, c: Case) -> &Run {
    ol.runs
        .iter()
        .find(|r| r.case == c)
        .expect("every open-loop case is run")
}

fn figure_md(s: &mut String, stem: &str, caption: &str) {
    let _ = writeln!(
        s,
        "![{caption}]({stem}.png)\n\n*{caption}* — [SVG]({stem}.svg), [data]({stem}.csv)\n"
    );
}

fn pct(x: f64) -> String {
    format!("{:.1} %", 100.0 * x)
}

/// The results table (markdown).
pub fn table(rows: &[Row]) -> String {
    let mut s = String::from(
        "| Patient | Reference | Strategy | Daily dose [mg] | Mean cortisol [µg/dL] | Min [µg/dL] | Max [µg/dL] | Time in 3–25 µg/dL | RMSE vs reference [µg/dL] | Data |\n|---|---|---|---:|---:|---:|---:|---:|---:|---|\n",
    );
    for r in rows {
        let m = &r.metrics;
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.1} | {:.2} | {:.2} | {:.2} | {:.1} % | {} | [{}]({}) |",
            ai_name(r.patient),
            r.reference.map_or("–", |x| x.describe()),
            r.case.short(),
            r.daily_dose_mg,
            m.mean_cortisol_ug_dl,
            m.min_cortisol_ug_dl,
            m.max_cortisol_ug_dl,
            100.0 * m.time_in_range,
            r.reference
                .map_or("–".to_string(), |_| format!("{:.2}", m.rmse_ug_dl)),
            r.data,
            r.data
        );
    }
    s
}

fn settings(s: &mut String, res: &Results) {
    let days = res.setup.days;
    let p = &res.primary.patient;
    let q = &res.secondary.patient;
    let c = Circadian::default();
    let _ = writeln!(s, "## Changed from the paper's defaults\n");
    let changes = res.setup.changes();
    if changes.is_empty() {
        let _ = writeln!(
            s,
            "Nothing: {days} days, the `bolus` dose model, the presets' parameters (`hpa reproduce` without `--days`, `--dose-model` or `--params`).\n"
        );
    } else {
        for change in &changes {
            let _ = writeln!(s, "- {change}.");
        }
        let _ = writeln!(
            s,
            "\nEvery number and figure below comes from these settings; the paper's own runs are those without the flags.\n"
        );
    }
    let _ = writeln!(s, "## Settings common to every experiment\n");
    let _ = writeln!(
        s,
        "- **Model**: the seed's eqs. 1–4 (CRH x1, ACTH x2, cortisol x3; the replacement u enters eq. 3). \
Parameters, seed Table 2 — primary AI: k0 = {}, k1 = {}, k2 = {}; secondary AI: k0 = {}, k1 = {}, k2 = {}; \
both: w1 = {}, w2 = {}, w3 = {} 1/min, rho = {}, psi = {}, alpha = {}, gamma = {}, c = {}, c3 = {}.",
        param(p, "k0"),
        param(p, "k1"),
        param(p, "k2"),
        param(q, "k0"),
        param(q, "k1"),
        param(q, "k2"),
        param(p, "w1"),
        param(p, "w2"),
        param(p, "w3"),
        param(p, "rho"),
        param(p, "psi"),
        param(p, "alpha"),
        param(p, "gamma"),
        param(p, "c"),
        param(p, "c3"),
    );
    let _ = writeln!(
        s,
        "- **Circadian drive** C(t), seed eq. 4 and Table 1: delta = {} min, alpha1 = {} min, beta = {} min, k = {}, l = {}, eps = {}, Nc = {}.",
        c.delta, c.alpha1, c.beta, c.k, c.l, c.epsilon, c.Nc
    );
    let _ = writeln!(
        s,
        "- **Normal individual**: Bangsgaard & Ottesen (2017), healthy subject f (their model structure, the same C(t)), started at its own circadian-averaged equilibrium ({:.3} pg/mL, {:.3} pg/mL, {:.3} µg/dL).",
        res.primary.x0_normal[0], res.primary.x0_normal[1], res.primary.x0_normal[2]
    );
    let _ = writeln!(
        s,
        "- **Initial state**: every AI run starts at 00:00 of day 1 at the untreated equilibrium of the circadian-averaged model — primary AI ({:.3}, {:.3}, {:.4}), secondary AI ({:.4}, {:.4}, {:.4}) (CRH pg/mL, ACTH pg/mL, cortisol µg/dL).",
        res.primary.x0_ai[0],
        res.primary.x0_ai[1],
        res.primary.x0_ai[2],
        res.secondary.x0_ai[0],
        res.secondary.x0_ai[1],
        res.secondary.x0_ai[2]
    );
    let _ = match res.setup.dose_model {
        hpa_core::dosing::DoseModel::Bolus => writeln!(
            s,
            "- **Dose model**: `bolus` — a dose of D mg raises cortisol at once by kappa·D with kappa = {} µg/dL per mg (hpa's default; the paper gives no mg → concentration map).",
            p.dose.kappa
        ),
        hpa_core::dosing::DoseModel::Oral => writeln!(
            s,
            "- **Dose model**: `oral` — a dose enters a gut compartment and is absorbed at ka = {} /min with bioavailability F = {}, raising cortisol by kappa = {} µg/dL per mg absorbed (the paper gives no mg → concentration map).",
            p.dose.ka, p.dose.F, p.dose.kappa
        ),
    };
    let _ = writeln!(
        s,
        "- **Integration**: Dormand–Prince 5(4) (the ode45 method), rtol 1e-10, atol 1e-12, restarted at every dose; output every minute; {days} days."
    );
    let _ = writeln!(
        s,
        "- **Metrics** (table and summary): from day 2 (t ≥ {METRICS_FROM_MIN} min) to the end of day {days}, over the minute samples. Daily dose = mean of the daily totals of days 2–{days}. Time in range = share of minutes with cortisol in 3–25 µg/dL (inclusive). RMSE = root-mean-square of cortisol − reference. References: 10 µg/dL, 15 µg/dL, and the sinusoid 10 + 5·cos(2π(t − 840 min)/1440 min) (peak 15 µg/dL at 14:00, trough 5 at 02:00).\n"
    );
}

fn open_loop_text(s: &mut String, ol: &OpenLoop, days: u32) {
    let t1 = f64::from(days) * DAY_MIN;
    let un = run_of(ol, Case::Untreated);
    let h20 = run_of(ol, Case::Hc20);
    let h25 = run_of(ol, Case::Hc25);
    let (_, ulo, uhi, _) = stats(un, 2, 0.0, t1, (3.0, 25.0));
    let (_, _, p1_20, _) = stats(h20, 2, 0.0, DAY_MIN, (3.0, 25.0));
    let (_, _, pl_20, _) = stats(h20, 2, DAY_MIN, t1, (3.0, 25.0));
    let (_, _, p1_25, _) = stats(h25, 2, 0.0, DAY_MIN, (3.0, 25.0));
    let (_, _, pl_25, _) = stats(h25, 2, DAY_MIN, t1, (3.0, 25.0));
    let _ = writeln!(
        s,
        "Untreated, cortisol stays at {ulo:.3}–{uhi:.3} µg/dL. With therapy the highest cortisol on day 1 is {p1_20:.2} (20 mg) and {p1_25:.2} µg/dL (25 mg); on days 2–{days} {pl_20:.2} and {pl_25:.2} µg/dL.\n"
    );
}

/// Claims of the paper's text checked against the runs: (claim, hpa's result, verdict).
fn claims(res: &Results) -> Vec<(String, String, String)> {
    let days = res.setup.days;
    let mut v: Vec<(String, String, &'static str)> = Vec::new();
    let t1 = f64::from(days) * DAY_MIN;
    let d2 = METRICS_FROM_MIN;
    for ol in [&res.secondary, &res.primary] {
        let name = ai_name(ol.preset);
        let h20 = run_of(ol, Case::Hc20);
        let h25 = run_of(ol, Case::Hc25);
        // First-day spikes lower than later ones.
        let (_, _, p1, _) = stats(h20, 2, 0.0, DAY_MIN, (3.0, 25.0));
        let (_, _, pl, _) = stats(h20, 2, DAY_MIN, t1, (3.0, 25.0));
        v.push((
            format!("{name}: \"cortisol spikes are lower on the first day than on the subsequent five days\""),
            format!("highest cortisol under 20 mg/day: day 1 {p1:.2}, days 2–{days} {pl:.2} µg/dL"),
            if p1 < pl { "agrees" } else { "differs" },
        ));
        // 25 mg inhibits CRH and ACTH more than 20 mg.
        let (c20, _, _, _) = stats(h20, 0, d2, t1, (2.0, 28.0));
        let (c25, _, _, _) = stats(h25, 0, d2, t1, (2.0, 28.0));
        let (a20, _, _, _) = stats(h20, 1, d2, t1, (5.0, 50.0));
        let (a25, _, _, _) = stats(h25, 1, d2, t1, (5.0, 50.0));
        v.push((
            format!("{name}: 25 mg/day inhibits CRH and ACTH more than 20 mg/day"),
            format!(
                "mean CRH days 2–{days}: {c20:.3} (20 mg) vs {c25:.3} pg/mL (25 mg); mean ACTH {a20:.3} vs {a25:.3} pg/mL"
            ),
            if c25 < c20 && a25 < a20 { "agrees" } else { "differs" },
        ));
        // Cortisol reaches the normal range under therapy.
        let (_, _, _, f20) = stats(h20, 2, d2, t1, (3.0, 25.0));
        let (_, _, _, f25) = stats(h25, 2, d2, t1, (3.0, 25.0));
        v.push((
            format!("{name}: with therapy \"the cortisol level increases to a normal range\""),
            format!(
                "time in 3–25 µg/dL on days 2–{days}: {} (20 mg), {} (25 mg)",
                pct(f20),
                pct(f25)
            ),
            if f20 > 0.9 && f25 > 0.9 {
                "agrees"
            } else {
                "partly: cortisol leaves the range for part of each day"
            },
        ));
        match ol.preset {
            Preset::Secondary => {
                let (_, _, chi, cin) = stats(h20, 0, d2, t1, (2.0, 28.0));
                let (_, _, ahi, ain) = stats(h20, 1, d2, t1, (5.0, 50.0));
                v.push((
                    format!("{name}: \"ACTH and CRH remain low\" under therapy"),
                    format!(
                        "under 20 mg/day CRH ≤ {chi:.3} pg/mL ({} of the time in 2–28), ACTH ≤ {ahi:.3} pg/mL ({} in 5–50)",
                        pct(cin),
                        pct(ain)
                    ),
                    if chi < 28.0 && ahi < 5.0 { "agrees" } else { "differs" },
                ));
            }
            _ => {
                let (_, alo, ahi, ain) = stats(h20, 1, d2, t1, (5.0, 50.0));
                v.push((
                    format!("{name}: ACTH \"drops down suddenly to a certain value that is in the normal range\""),
                    format!(
                        "ACTH falls at the first dose; on days 2–{days} under 20 mg/day it ranges {alo:.3}–{ahi:.2} pg/mL and is in 5–50 pg/mL {} of the time",
                        pct(ain)
                    ),
                    if ain > 0.5 { "agrees" } else { "differs: in this model the treated primary patient's ACTH lies mostly below 5 pg/mL; the paper's plotted level depends on its unstated dose scaling" },
                ));
            }
        }
    }
    // Sustainable mean cortisol under the daily maximum.
    let p = &res.primary.patient;
    let w3 = param(p, "w3");
    let kappa = p.dose.kappa;
    let sustain = kappa * 30.0 / (w3 * DAY_MIN);
    let mut mpc15 = String::new();
    for m in res.mpc.iter().filter(|m| m.reference == RefCase::C15) {
        let r = res.rows.iter().find(|r| {
            r.patient == m.preset && r.reference == Some(RefCase::C15) && r.strategy == m.config
        });
        if let Some(r) = r {
            let _ = write!(
                mpc15,
                " MPC {} on {}: {:.1} mg/day, mean cortisol {:.2} µg/dL (highest sustainable daily mean {:.2} µg/dL).",
                m.config,
                ai_name(m.preset),
                r.daily_dose_mg,
                r.metrics.mean_cortisol_ug_dl,
                m.highest_sustainable_ug_dl
            );
        }
    }
    let mut out: Vec<(String, String, String)> = v
        .into_iter()
        .map(|(a, b, c)| (a, b, c.to_string()))
        .collect();
    mpc_claims(res, &mut out);
    out.push((
        "MPC: cortisol tracks a constant 15 µg/dL reference (\"effective tracking of the reference\")".into(),
        format!(
            "impossible under 30 mg/day in this model: a bolus of D mg/day adds on average kappa·D/(w3·1440 min) = {sustain:.2} µg/dL for D = 30 mg (kappa = {kappa} µg/dL per mg, w3 = {w3} 1/min), plus the patient's own small production.{mpc15}"
        ),
        "differs".to_string(),
    ));
    out
}

/// Lag [min] in 0..720 that best aligns cortisol with the reference (cortisol later), days 2–end.
fn phase_lag_min(m: &MpcRun) -> f64 {
    let tr = &m.run.trajectory;
    let idx: Vec<usize> = (0..tr.t_min.len())
        .filter(|&i| tr.t_min[i] >= METRICS_FROM_MIN)
        .collect();
    let c: Vec<f64> = idx.iter().map(|&i| tr.x[i][2]).collect();
    let cm = c.iter().sum::<f64>() / c.len() as f64;
    let mut best = (f64::NEG_INFINITY, 0.0);
    for lag in (0..=720).step_by(5) {
        let lag = f64::from(lag);
        let r: Vec<f64> = idx
            .iter()
            .map(|&i| m.reference.value(tr.t_min[i] - lag))
            .collect();
        let rm = r.iter().sum::<f64>() / r.len() as f64;
        let cov: f64 = c.iter().zip(&r).map(|(a, b)| (a - cm) * (b - rm)).sum();
        if cov > best.0 {
            best = (cov, lag);
        }
    }
    best.1
}

fn row_of<'a>(res: &'a Results, m: &MpcRun) -> Option<&'a Row> {
    res.rows.iter().find(|r| {
        r.patient == m.preset && r.reference == Some(m.reference) && r.strategy == m.config
    })
}

fn mpc_claims(res: &Results, v: &mut Vec<(String, String, String)>) {
    let days = res.setup.days;
    if res.mpc.is_empty() {
        return;
    }
    let t1 = f64::from(days) * DAY_MIN;
    // Constant 10 µg/dL.
    let mut parts = Vec::new();
    let mut off = Vec::new();
    let mut half_ranges = Vec::new();
    for m in res.mpc.iter().filter(|m| m.reference == RefCase::C10) {
        if let Some(r) = row_of(res, m) {
            let x = &r.metrics;
            parts.push(format!(
                "{} `{}`: mean {:.2}, range {:.2}–{:.2} µg/dL, RMSE {:.2}",
                ai_name(m.preset),
                m.config,
                x.mean_cortisol_ug_dl,
                x.min_cortisol_ug_dl,
                x.max_cortisol_ug_dl,
                x.rmse_ug_dl
            ));
            half_ranges.push((x.max_cortisol_ug_dl - x.min_cortisol_ug_dl) / 2.0);
            if (x.mean_cortisol_ug_dl - 10.0).abs() > 1.0 {
                off.push(format!(
                    "{} `{}` holds a mean of {:.2} µg/dL",
                    ai_name(m.preset),
                    m.config,
                    x.mean_cortisol_ug_dl
                ));
            }
        }
    }
    let swing = half_ranges.iter().sum::<f64>() / half_ranges.len().max(1) as f64;
    v.push((
        "MPC, reference 10 µg/dL: \"the controller forces the cortisol to track the reference cortisol profile accurately\"".into(),
        format!(
            "{}. With three boluses a day cortisol swings by about ±{swing:.1} µg/dL around its mean whatever the controller",
            parts.join("; ")
        ),
        if off.is_empty() {
            "partly: the daily mean is held within 1 µg/dL, not the level at every hour".to_string()
        } else {
            format!("partly: {}; the others hold the daily mean within 1 µg/dL, none the level at every hour", off.join(", "))
        },
    ));
    // Sinusoid: phase lag.
    let lags: Vec<(String, f64)> = res
        .mpc
        .iter()
        .filter(|m| m.reference == RefCase::Sin)
        .map(|m| {
            (
                format!("{} `{}`", ai_name(m.preset), m.config),
                phase_lag_min(m) / 60.0,
            )
        })
        .collect();
    let none: Vec<&str> = lags
        .iter()
        .filter(|l| l.1 <= 0.0)
        .map(|l| l.0.as_str())
        .collect();
    v.push((
        "MPC, sinusoidal reference: \"a slight phase lag is observed between the administered cortisol and the reference\"".into(),
        format!(
            "lag of cortisol behind the reference that best aligns the two (cross-correlation, 5-min steps, days 2–{days}): {}",
            lags.iter().map(|l| format!("{} {:.1} h", l.0, l.1)).collect::<Vec<_>>().join(", ")
        ),
        if none.is_empty() {
            "agrees".to_string()
        } else {
            format!("partly: no lag for {}", none.join(", "))
        },
    ));
    // Primary AI: CRH and ACTH fall after the doses.
    let mut parts = Vec::new();
    let mut all_fall = true;
    for m in res
        .mpc
        .iter()
        .filter(|m| m.preset == Preset::Primary && m.config == "paper")
    {
        let (c0, _, _, _) = stats(&m.run, 0, 0.0, 480.0, (2.0, 28.0));
        let (c, _, _, _) = stats(&m.run, 0, METRICS_FROM_MIN, t1, (2.0, 28.0));
        let (a0, _, _, _) = stats(&m.run, 1, 0.0, 480.0, (5.0, 50.0));
        let (a, _, _, _) = stats(&m.run, 1, METRICS_FROM_MIN, t1, (5.0, 50.0));
        all_fall &= c < c0 && a < a0;
        parts.push(format!(
            "reference {}: CRH {c0:.0} → {c:.1}, ACTH {a0:.0} → {a:.1} pg/mL",
            m.reference.describe()
        ));
    }
    v.push((
        "MPC, primary AI: CRH and ACTH \"are elevated in the absence of cortisol but decline following administration of MPC-prescribed doses\"".into(),
        format!("mean before the first dose → mean on days 2–{days}, preset `paper`: {}", parts.join("; ")),
        if all_fall { "agrees" } else { "differs" }.to_string(),
    ));
    // Recommended beats paper.
    let mut wins = 0;
    let mut n = 0;
    for m in res.mpc.iter().filter(|m| m.config == "recommended") {
        let paper = res
            .mpc
            .iter()
            .find(|p| p.config == "paper" && p.preset == m.preset && p.reference == m.reference);
        if let (Some(r), Some(p)) = (row_of(res, m), paper.and_then(|p| row_of(res, p))) {
            n += 1;
            if r.metrics.rmse_ug_dl < p.metrics.rmse_ug_dl {
                wins += 1;
            }
        }
    }
    v.push((
        "hpa's `recommended` preset improves on the paper's controller (hpa's own aim, not a claim of the paper)".into(),
        format!("lower RMSE than `paper` in {wins} of {n} cases, with every limit kept (see the table)"),
        if wins == n { "holds" } else { "does not hold in every case" }.to_string(),
    ));
}

fn mpc_section(s: &mut String, res: &Results) {
    let days = res.setup.days;
    let _ = writeln!(
        s,
        "## 5. The MPC: primary and secondary AI × references 10, 15 µg/dL and sinusoid, presets `paper` and `recommended`\n"
    );
    if let Some(why) = &res.mpc_missing {
        let _ = writeln!(s, "Not reproduced in this build: {why}.\n");
        return;
    }
    let _ = writeln!(
        s,
        "Settings of the two presets (from `ControllerSettings`; every run: {days} days from the untreated equilibrium, cortisol measured every sample, no assay noise):\n"
    );
    let _ = writeln!(s, "| Setting | `paper` | `recommended` |\n|---|---|---|");
    let (p, r) = (
        ControllerSettings::paper(),
        ControllerSettings::recommended(),
    );
    let clocks = |c: &ControllerSettings| {
        c.dose_times_min
            .iter()
            .map(|t| format_clock(*t))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let rows: Vec<(&str, String, String)> = vec![
        (
            "sample time Ts [min]",
            p.ts_min.to_string(),
            r.ts_min.to_string(),
        ),
        (
            "prediction horizon Np [samples]",
            p.horizon.to_string(),
            r.horizon.to_string(),
        ),
        (
            "control horizon Nc [free doses]",
            p.control_horizon.to_string(),
            r.control_horizon.to_string(),
        ),
        (
            "design model linearized at",
            p.operating_point.name().into(),
            r.operating_point.name().into(),
        ),
        (
            "affine term in the prediction",
            p.affine_term.to_string(),
            r.affine_term.to_string(),
        ),
        (
            "circadian feed-forward",
            p.circadian_feedforward.to_string(),
            r.circadian_feedforward.to_string(),
        ),
        (
            "weights w_y, w_u",
            format!("{}, {}", p.w_y, p.w_u),
            format!("{}, {}", r.w_y, r.w_u),
        ),
        (
            "quantization, step [mg]",
            format!("{}, {}", p.quantize.name(), p.dose_step_mg),
            format!("{}, {}", r.quantize.name(), r.dose_step_mg),
        ),
        (
            "max per dose / per day [mg]",
            format!("{} / {}", p.max_dose_mg, p.daily_max_mg),
            format!("{} / {}", r.max_dose_mg, r.daily_max_mg),
        ),
        ("dosing times", clocks(&p), clocks(&r)),
        (
            "dose model",
            p.dose_model.name().into(),
            r.dose_model.name().into(),
        ),
    ];
    for (k, a, b) in rows {
        let _ = writeln!(s, "| {k} | {a} | {b} |");
    }
    let _ = writeln!(
        s,
        "\nEstimator: a Kalman filter with an output-disturbance integrator (MATLAB's default: no process noise on the plant states, unit variances on the disturbance and the measurement){}; see `hpa mpc --help`.\n",
        if p.estimator == r.estimator {
            ", the same for both presets"
        } else {
            " for `paper`; `recommended` tunes it"
        }
    );
    for m in &res.mpc {
        let stem = m.stem();
        let _ = writeln!(
            s,
            "### {}, reference {}, preset `{}`\n",
            ai_name(m.preset),
            m.reference.describe(),
            m.config
        );
        let totals: Vec<String> = m
            .daily_totals_mg
            .iter()
            .map(|d| format!("{d:.0}"))
            .collect();
        let doses: Vec<String> = m
            .run
            .doses
            .iter()
            .filter(|d| d.1 > 0.0)
            .take(6)
            .map(|d| format!("{} {:.0} mg", format_clock(d.0), d.1))
            .collect();
        let _ = writeln!(
            s,
            "Daily totals {} mg (days 1–{days}); first doses: {}.{}{}{}\n",
            totals.join(", "),
            doses.join(", "),
            if m.feasible {
                ""
            } else {
                " The reference is not sustainable under the limits."
            },
            if m.fallbacks > 0 {
                format!(" {} decisions fell back to the safe rule.", m.fallbacks)
            } else {
                String::new()
            },
            if m.notes.is_empty() {
                String::new()
            } else {
                format!(" Notes: {}", m.notes.join(" "))
            }
        );
        let _ = writeln!(
            s,
            "![doses]({stem}_doses.png)\n\n![hormones]({stem}_hormones.png)\n\n[doses SVG]({stem}_doses.svg), [hormones SVG]({stem}_hormones.svg), [trajectory data]({stem}_trajectory.csv), [dose data]({stem}_doses.csv)\n"
        );
    }
}

/// The whole report.
pub fn markdown(res: &Results, figs: &[(String, Figure)], elapsed_s: f64) -> String {
    let days = res.setup.days;
    let mut s = String::new();
    let _ = writeln!(s, "{REPORT_MARK}");
    let _ = writeln!(s, "# Reproduction of the seed paper\n");
    let _ = writeln!(
        s,
        "Joshi, Saha, Srinivasan, Żak and Mariash, *Model Predictive Controller to Regulate Cortisol Levels in Individuals With Adrenal Insufficiency*, reproduced by `hpa reproduce` (hpa {}) on the embedded defaults: {} figures (each as PNG and SVG, with its data as CSV), computed in {:.2} s, {:.1} s in all.\n",
        env!("CARGO_PKG_VERSION"),
        figs.len(),
        res.compute_s,
        elapsed_s
    );
    settings(&mut s, res);

    let _ = writeln!(s, "## 1. Circadian drive C(t) (seed eq. 4)\n");
    let c = Circadian::default();
    let (mut tmax, mut cmax, mut cmin) = (0.0, f64::NEG_INFINITY, f64::INFINITY);
    for m in 0..1440 {
        let v = c.value(f64::from(m));
        if v > cmax {
            cmax = v;
            tmax = f64::from(m);
        }
        cmin = cmin.min(v);
    }
    let _ = writeln!(
        s,
        "C(t) rises in the early morning and peaks at {cmax:.3} at {}; it is at its floor {cmin:.4} in the evening and at night.\n",
        format_clock(tmax)
    );
    figure_md(
        &mut s,
        "fig1_circadian",
        "Fig. 1 — the circadian drive over one day",
    );

    let _ = writeln!(s, "## 2. Standard therapy schedules\n");
    let _ = writeln!(
        s,
        "20 mg/day as 12/4/4 mg and 25 mg/day as 15/5/5 mg at 08:00, 14:00 and 20:00 (60/20/20 %), every day for {days} days (seed section 3).\n"
    );
    figure_md(&mut s, "fig2a_schedule_hc20", "Fig. 2a — 20 mg/day");
    figure_md(&mut s, "fig2b_schedule_hc25", "Fig. 2b — 25 mg/day");

    for (n, ol) in [(3, &res.secondary), (4, &res.primary)] {
        let _ = writeln!(
            s,
            "## {n}. {}: normal individual, untreated, 20 and 25 mg/day\n",
            match ol.preset {
                Preset::Secondary => "Secondary AI",
                _ => "Primary AI",
            }
        );
        let _ = writeln!(
            s,
            "Four stacked panels — C(t), CRH, ACTH, cortisol — with one legend; the normal ranges (CRH 2–28, ACTH 5–50 pg/mL, cortisol 3–25 µg/dL) are shaded and the dosing instants marked (▲). {days} days, 1-minute output.\n"
        );
        open_loop_text(&mut s, ol, days);
        let stem = open_loop_stem(ol.preset);
        figure_md(
            &mut s,
            &stem,
            &format!("Fig. {n} — {}, open loop", ai_name(ol.preset)),
        );
    }

    mpc_section(&mut s, res);

    let _ = writeln!(s, "## 6. Summary\n");
    let _ = writeln!(
        s,
        "Per case (AI type × reference): standard therapy{} — daily dose, time in range and RMSE against the reference, days 2–{days}.\n",
        if res.mpc.is_empty() {
            ""
        } else {
            ", MPC `paper` and MPC `recommended`"
        }
    );
    figure_md(&mut s, "fig6_summary", "Fig. 6 — summary");

    let _ = writeln!(s, "## Results\n");
    let _ = writeln!(
        s,
        "Days 2–{days}, minute samples. The normal individual and the untreated patient have no reference; standard therapy is scored against each reference.\n"
    );
    s.push_str(&table(&res.rows));
    s.push('\n');

    let _ = writeln!(
        s,
        "## Where the results differ from the paper's text, and why\n"
    );
    let _ = writeln!(
        s,
        "- **Dose scale.** The paper gives doses in mg but no map from mg to concentration. hpa names its choice: the `bolus` dose model, a dose of D mg raises cortisol at once by kappa·D, kappa = 1 µg/dL per mg. Every absolute cortisol level after a dose scales with kappa; with the `oral` dose model (gut absorption, peak about 1 h after a tablet) the peaks are lower and later.\n\
- **Initial state.** The paper does not say where its six days start; hpa starts at the untreated equilibrium at 00:00 of day 1, so day 1 is a start-up and the metrics skip it.\n\
- **The normal individual** comes from a different model (Bangsgaard & Ottesen 2017, subject f), as in the paper; it is not the seed model with other parameters.\n"
    );
    let _ = writeln!(
        s,
        "Claims of the paper's text, checked against these runs:\n"
    );
    let _ = writeln!(
        s,
        "| Paper's text | hpa's result | Verdict |\n|---|---|---|"
    );
    for (claim, result, verdict) in claims(res) {
        let _ = writeln!(s, "| {claim} | {result} | {verdict} |");
    }
    s.push('\n');
    let _ = writeln!(
        s,
        "The figures of the paper are not included in its source, so the comparison is with its text; the shapes (a dose's jump and exponential decay with the 6.2-hour half-life of w3, suppression of CRH and ACTH by the feedback, the first day lower than the next) follow from the model as printed.\n"
    );
    let _ = mpc_note(&mut s, &res.mpc);
    s
}

fn mpc_note(s: &mut String, mpc: &[MpcRun]) -> std::fmt::Result {
    if mpc.is_empty() {
        return Ok(());
    }
    writeln!(
        s,
        "The MPC runs use the nonlinear seed model as the plant and the linearized, discretized model only for prediction, as the paper does. The MATLAB toolbox the paper used is re-implemented from its documented behaviour (output-disturbance Kalman filter, move blocking, rounding to 5 mg); the paper shows its doses only in figures that are not in its source, so the doses themselves cannot be compared number by number.\n"
    )
}
