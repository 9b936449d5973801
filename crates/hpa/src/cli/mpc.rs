//! `hpa mpc`: a closed-loop dose recommendation by MPC; writes `trajectory.csv`, `doses.csv` and
//! `summary.json` into `--out DIR`. Everything is computed before anything is written, and every
//! file is written atomically, so bad input leaves no output behind.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use hpa_core::closed_loop::{ClosedLoopResult, DoseDecision, MAX_DAYS, run_closed_loop};
use hpa_core::control::Scenario;
use hpa_core::dosing::format_clock;
use hpa_core::metrics::METRICS_FROM_MIN;
use hpa_core::patient::Patient;
use serde_json::json;

use super::controller_args::{ControllerArgs, as_flag, clock_list};
use super::patient_args::PatientArgs;
use super::simulate::check_days;
use crate::io::output::{check_output_path, write_atomic};
use crate::io::reference::reference_arg;
use crate::io::table::trajectory_csv;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub patient: PatientArgs,
    #[command(flatten)]
    pub controller: ControllerArgs,
    /// Days to run from the untreated equilibrium (1–730).
    #[arg(long, default_value_t = 6)]
    pub days: u32,
    /// Measure cortisol only at these clock times HH:MM,… (default: every sample).
    #[arg(long, value_name = "HH:MM,…")]
    pub measure_times: Option<String>,
    /// Standard deviation of Gaussian assay noise [µg/dL] (default 0).
    #[arg(long, value_name = "SD", allow_negative_numbers = true)]
    pub noise_sd: Option<f64>,
    /// Seed of the assay noise.
    #[arg(long, value_name = "N")]
    pub seed: Option<u64>,
    /// Output folder (created; trajectory.csv, doses.csv, summary.json).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Also draw the run (doses, CRH, ACTH, cortisol with the reference) to a figure; the format
    /// follows the extension (.svg or .png).
    #[arg(long, value_name = "FILE.{svg,png}")]
    pub plot: Option<PathBuf>,
}

/// The simulated scenario: `--days` from the untreated equilibrium, measured at
/// `--measure-times` with `--noise-sd` from `--seed`.
pub fn scenario(a: &Args, ts_min: f64) -> Result<Scenario> {
    let mut s = Scenario::paper(a.days);
    if let Some(m) = &a.measure_times {
        s.measurement_times_min = Some(clock_list("measure-times", m)?);
    }
    if let Some(v) = a.noise_sd {
        s.assay_noise_sd_ug_dl = v;
    }
    if let Some(v) = a.seed {
        s.noise_seed = v;
    }
    s.validate(ts_min).map_err(as_flag)?;
    Ok(s)
}

/// `doses.csv`: `day,clock,dose_mg`, one row per dosing opportunity.
pub fn doses_csv(r: &ClosedLoopResult) -> String {
    decisions_csv(&r.decisions)
}

/// Decisions as CSV `day,clock,dose_mg`, one row each.
pub fn decisions_csv(decisions: &[DoseDecision]) -> String {
    let mut s = String::from("day,clock,dose_mg\n");
    for d in decisions {
        s.push_str(&format!(
            "{},{},{}\n",
            d.day,
            format_clock(d.clock_min),
            d.dose_mg
        ));
    }
    s
}

/// `summary.json`.
pub fn summary_json(r: &ClosedLoopResult, patient: &str, reference: &str) -> serde_json::Value {
    let m = r.metrics;
    let c = &r.settings;
    let sc = &r.scenario;
    let s = &r.solver;
    json!({
        "preset": c.preset.name(),
        "patient": patient,
        "reference": reference,
        "rmse_ug_dl": m.rmse_ug_dl,
        "mean_cortisol_ug_dl": m.mean_cortisol_ug_dl,
        "min_cortisol_ug_dl": m.min_cortisol_ug_dl,
        "max_cortisol_ug_dl": m.max_cortisol_ug_dl,
        "time_in_range": m.time_in_range,
        "metrics_from_min": METRICS_FROM_MIN,
        "daily_totals_mg": r.daily_totals_mg,
        "feasible": r.feasible,
        "highest_sustainable_ug_dl": r.highest_sustainable_ug_dl,
        "notes": r.notes(),
        "solver": {
            "qp_solver": "clarabel",
            "solves": s.solves,
            "failures": s.failures,
            "almost_solved": s.almost_solved,
            "retries": s.retries,
            "fallbacks": s.fallbacks,
            "iterations": s.iterations,
            "solve_time_s": s.solve_time_s,
            "exact_nodes": s.exact_nodes,
            "exact_capped": s.exact_capped,
            "dare_residual": s.dare_residual,
            "dare_iterations": s.dare_iterations,
        },
        "decisions": r.decisions.iter().map(|d| json!({
            "day": d.day,
            "clock": format_clock(d.clock_min),
            "dose_mg": d.dose_mg,
            "continuous_mg": d.continuous_mg.is_finite().then_some(d.continuous_mg),
            "fallback": d.fallback,
            "qp_status": d.qp_status.name(),
            "qp_iterations": d.qp_iterations,
            "qp_attempts": d.qp_attempts,
        })).collect::<Vec<_>>(),
        "operating_point": {"crh": r.operating_point[0], "acth": r.operating_point[1], "cortisol": r.operating_point[2]},
        "config": {
            "ts_min": c.ts_min,
            "horizon": c.horizon,
            "control_horizon": c.control_horizon,
            "w_y": c.w_y,
            "w_u": c.w_u,
            "quantize": c.quantize.name(),
            "dose_step_mg": c.dose_step_mg,
            "max_dose_mg": c.max_dose_mg,
            "daily_max_mg": c.daily_max_mg,
            "dose_times": c.dose_times_min.iter().map(|t| format_clock(*t)).collect::<Vec<_>>(),
            "dose_model": c.dose_model.name(),
            "operating_point": c.operating_point.name(),
            "affine_term": c.affine_term,
            "circadian_feedforward": c.circadian_feedforward,
            "measure_times": sc.measurement_times_min.as_ref().map(|v| v.iter().map(|t| format_clock(*t)).collect::<Vec<_>>()),
            "noise_sd_ug_dl": sc.assay_noise_sd_ug_dl,
            "seed": sc.noise_seed,
        },
    })
}

fn check_out(out: &Path) -> Result<()> {
    if out.exists() && !out.is_dir() {
        bail!("--out {}: exists and is not a folder", out.display());
    }
    Ok(())
}

/// The closed loop `a` asks for, of `patient` (built from `a.patient` by the CLI).
pub fn closed_loop(a: &Args, patient: &Patient) -> Result<ClosedLoopResult> {
    check_days(a.days, MAX_DAYS)?;
    let reference = reference_arg(&a.controller.reference)?;
    let cfg = a.controller.settings()?;
    let scenario = scenario(a, cfg.ts_min)?;
    run_closed_loop(patient, &cfg, &scenario, &reference).map_err(as_flag)
}

pub fn run(a: Args) -> Result<()> {
    check_out(&a.out)?;
    if let Some(p) = &a.plot {
        crate::plot::Format::from_path(p)?;
        check_output_path(p, Some(&a.out)).context("--plot")?;
    }
    check_days(a.days, MAX_DAYS)?;
    let patient = a.patient.build()?;
    let r = closed_loop(&a, &patient)?;
    let files = [
        (
            "trajectory.csv",
            trajectory_csv(&r.trajectory, "reference", &r.reference_ug_dl),
        ),
        ("doses.csv", doses_csv(&r)),
        (
            "summary.json",
            serde_json::to_string_pretty(&summary_json(
                &r,
                patient.preset.name(),
                &a.controller.reference,
            ))? + "\n",
        ),
    ];
    // The figure is rendered before anything is written, so a failure leaves no output folder.
    let figure = match &a.plot {
        Some(path) => {
            let fig = crate::plot::figures::closed_loop_figure(
                &r,
                patient.preset.name(),
                &a.controller.reference,
            );
            let bytes = crate::plot::render(&fig.into(), crate::plot::Format::from_path(path)?)?;
            Some((path, bytes))
        }
        None => None,
    };
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("--out {}: cannot create the folder", a.out.display()))?;
    for (name, text) in files {
        write_atomic(&a.out.join(name), text.as_bytes())?;
    }
    if let Some((path, bytes)) = figure {
        write_atomic(path, &bytes)?;
    }
    for n in r.notes() {
        eprintln!("hpa: note: {n}");
    }
    Ok(())
}
