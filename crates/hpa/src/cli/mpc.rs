//! `hpa mpc`: a closed-loop dose recommendation by MPC; writes `trajectory.csv`, `doses.csv` and
//! `summary.json` into `--out DIR`. Everything is computed before anything is written, and every
//! file is written atomically, so bad input leaves no output behind.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use hpa_core::closed_loop::{ClosedLoopResult, MAX_DAYS, run_closed_loop};
use hpa_core::control::{MpcConfig, Quantize};
use hpa_core::dosing::format_clock;
use hpa_core::metrics::METRICS_FROM_MIN;
use serde_json::json;

use super::flags::{cli_error, whole};
use super::patient_args::PatientArgs;
use crate::app::numbers::DoseDisplay;
use crate::app::parse;
use crate::app::settings::{Bounds, SettingsInput, SettingsView};
use crate::io::output::{Plan, Staged, create_folder, keep_created, remove_created};
use crate::io::reference::reference_arg;
use crate::io::table::trajectory_csv;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub patient: PatientArgs,
    /// Cortisol reference: a level in µg/dL (10), `sin` (10 + 5·cos(2π(t − 840)/1440), peak 15 at
    /// 14:00), or a CSV file `t_min,cortisol` (daily, interpolated linearly).
    #[arg(long, value_name = "R", allow_negative_numbers = true)]
    pub reference: String,
    /// Controller preset: `recommended` (default) or `paper` (the seed's MATLAB controller).
    #[arg(long, default_value = "recommended", value_name = "paper|recommended")]
    pub preset: String,
    /// Days to run from the untreated equilibrium (1–730).
    #[arg(long, default_value_t = 6, value_parser = whole::<u32>, allow_negative_numbers = true)]
    pub days: u32,
    /// Sample time Ts [min] (whole minutes dividing 1440); preset: 60.
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub ts_min: Option<f64>,
    /// Prediction horizon Np [samples]; presets: paper 10, recommended 30.
    #[arg(long, value_name = "NP", value_parser = whole::<usize>, allow_negative_numbers = true)]
    pub horizon: Option<usize>,
    /// Control horizon Nc [free dosing opportunities]; presets: paper 4, recommended 6.
    #[arg(long, value_name = "NC", value_parser = whole::<usize>, allow_negative_numbers = true)]
    pub control_horizon: Option<usize>,
    /// Quantization: round (paper), exact (recommended) or none.
    #[arg(long, value_name = "round|exact|none")]
    pub quantize: Option<String>,
    /// Dose step q [mg]; preset: 5.
    #[arg(long, value_name = "Q", allow_negative_numbers = true)]
    pub dose_step_mg: Option<f64>,
    /// Largest single dose [mg]; preset: 15.
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    pub max_dose_mg: Option<f64>,
    /// Largest total per calendar day [mg]; preset: 30.
    #[arg(long, value_name = "Y", allow_negative_numbers = true)]
    pub daily_max_mg: Option<f64>,
    /// Dosing clock times HH:MM,…, on the sample grid; preset: 08:00,14:00,20:00.
    #[arg(long, value_name = "HH:MM,…")]
    pub dose_times: Option<String>,
    /// Dose model: bolus (preset) or oral.
    #[arg(long, value_name = "bolus|oral")]
    pub dose_model: Option<String>,
    /// Measure cortisol only at these clock times HH:MM,… (default: every sample).
    #[arg(long, value_name = "HH:MM,…")]
    pub measure_times: Option<String>,
    /// Standard deviation of Gaussian assay noise [µg/dL] (default 0).
    #[arg(long, value_name = "SD", allow_negative_numbers = true)]
    pub noise_sd: Option<f64>,
    /// Seed of the assay noise.
    #[arg(long, value_name = "N", value_parser = whole::<u64>, allow_negative_numbers = true)]
    pub seed: Option<u64>,
    /// Weight on the squared output error [1/(µg/dL)²]; preset: 1.
    #[arg(long, value_name = "W", allow_negative_numbers = true)]
    pub w_y: Option<f64>,
    /// Weight on the squared dose [1/mg²]; preset: 0.
    #[arg(long, value_name = "W", allow_negative_numbers = true)]
    pub w_u: Option<f64>,
    /// Output folder (created; trajectory.csv, doses.csv, summary.json).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Also draw the run (doses, CRH, ACTH, cortisol with the reference) to a figure; the format
    /// follows the extension (.svg or .png).
    #[arg(long, value_name = "FILE.{svg,png}")]
    pub plot: Option<PathBuf>,
}

/// The settings as the command line gave them.
pub fn settings_input(a: &Args) -> SettingsInput {
    let list = |s: &Option<String>| {
        s.as_deref()
            .map(|t| parse::comma_list(t).into_iter().map(String::from).collect())
    };
    SettingsInput {
        preset: Some(a.preset.clone()),
        ts_min: a.ts_min,
        horizon: a.horizon,
        control_horizon: a.control_horizon,
        quantize: a.quantize.clone(),
        dose_step_mg: a.dose_step_mg,
        max_dose_mg: a.max_dose_mg,
        daily_max_mg: a.daily_max_mg,
        dose_times: list(&a.dose_times),
        dose_model: a.dose_model.clone(),
        measure_times: list(&a.measure_times),
        noise_sd_ug_dl: a.noise_sd,
        seed: a.seed,
        w_y: a.w_y,
        w_u: a.w_u,
    }
}

/// The configuration: the preset with every given flag applied.
pub fn config(a: &Args) -> Result<MpcConfig> {
    settings_input(a)
        .config(&Bounds::default())
        .map_err(cli_error)
}

/// How the doses of a run are shown: to the dose step's precision.
pub fn dose_display(c: &MpcConfig) -> DoseDisplay {
    DoseDisplay::new(c.dose_step_mg, c.quantize != Quantize::None)
}

/// `doses.csv`: `day,clock,dose_mg`, one row per dosing opportunity, doses to the dose step's
/// precision.
pub fn doses_csv(r: &ClosedLoopResult) -> String {
    let shown = dose_display(&r.config);
    let mut s = String::from("day,clock,dose_mg\n");
    for d in &r.decisions {
        s.push_str(&format!(
            "{},{},{}\n",
            d.day,
            format_clock(d.clock_min),
            shown.text(d.dose_mg)
        ));
    }
    s
}

/// `summary.json`.
pub fn summary_json(r: &ClosedLoopResult, patient: &str, reference: &str) -> serde_json::Value {
    let m = r.metrics;
    let c = &r.config;
    let s = &r.solver;
    json!({
        "preset": c.preset,
        "patient": patient,
        "reference": reference,
        "rmse_ug_dl": m.rmse_ug_dl,
        "mean_cortisol_ug_dl": m.mean_cortisol_ug_dl,
        "min_cortisol_ug_dl": m.min_cortisol_ug_dl,
        "max_cortisol_ug_dl": m.max_cortisol_ug_dl,
        "time_in_range": m.time_in_range,
        "metrics_from_min": METRICS_FROM_MIN,
        "daily_totals_mg": r.daily_totals_mg.iter().map(|t| dose_display(c).value(*t)).collect::<Vec<_>>(),
        "feasible": r.feasible,
        "highest_sustainable_ug_dl": r.highest_sustainable_ug_dl,
        "notes": r.notes,
        "solver": {
            "qp_solver": "clarabel",
            "solves": s.solves,
            "failures": s.failures,
            "fallbacks": s.fallbacks,
            "iterations": s.iterations,
            "solve_time_s": s.solve_time_s,
            "exact_nodes": s.exact_nodes,
            "exact_capped": s.exact_capped,
            "dare_residual": s.dare_residual,
            "dare_iterations": s.dare_iterations,
        },
        "operating_point": {"crh": r.operating_point[0], "acth": r.operating_point[1], "cortisol": r.operating_point[2]},
        "config": SettingsView::from(c),
    })
}

/// The files of a run written into `--out DIR`.
pub const OUT_FILES: [&str; 3] = ["trajectory.csv", "doses.csv", "summary.json"];

fn check_out(out: &Path) -> Result<()> {
    if let Ok(meta) = std::fs::symlink_metadata(out)
        && !meta.is_dir()
    {
        bail!(
            "--out {}: exists and is not a folder (hpa writes into a real folder, not through a \
             link); choose another --out",
            out.display()
        );
    }
    Ok(())
}

/// The files `hpa mpc` reads and writes.
fn output_plan(a: &Args) -> Plan {
    let mut plan = Plan::new();
    if let Some(p) = &a.patient.params {
        plan.input("--params", p);
    }
    let reference = Path::new(&a.reference);
    if reference.is_file() {
        plan.input("--reference", reference);
    }
    for name in OUT_FILES {
        plan.output(&format!("--out {}", a.out.display()), &a.out.join(name));
    }
    if let Some(p) = &a.plot {
        plan.output("--plot", p);
    }
    plan
}

pub fn run(a: Args) -> Result<()> {
    check_out(&a.out)?;
    output_plan(&a).check(Some(&a.out))?;
    if let Some(p) = &a.plot {
        crate::plot::Format::from_path(p)?;
    }
    parse::days(a.days, MAX_DAYS).map_err(cli_error)?;
    let patient = a.patient.build()?;
    let reference = reference_arg(&a.reference)?;
    let cfg = config(&a)?;
    let r =
        run_closed_loop(&patient, &cfg, &reference, a.days).map_err(|e| a.patient.explain(e))?;
    let files = [
        (
            OUT_FILES[0],
            trajectory_csv(
                &r.trajectory,
                "reference",
                &r.reference_ug_dl,
                Some(dose_display(&cfg)),
            ),
        ),
        (OUT_FILES[1], doses_csv(&r)),
        (
            OUT_FILES[2],
            serde_json::to_string_pretty(&summary_json(&r, patient.preset.name(), &a.reference))?
                + "\n",
        ),
    ];
    // The figure is rendered before anything is written, so a failure leaves no output folder.
    let figure = match &a.plot {
        Some(path) => {
            let fig =
                crate::plot::figures::closed_loop_figure(&r, patient.preset.name(), &a.reference);
            let bytes = crate::plot::render(&fig.into(), crate::plot::Format::from_path(path)?)?;
            Some((path, bytes))
        }
        None => None,
    };
    let created = create_folder(&a.out).with_context(|| format!("--out {}", a.out.display()))?;
    let written = (|| -> Result<()> {
        let mut staged = Staged::new();
        for (name, text) in files {
            staged.add(&a.out.join(name), text.as_bytes())?;
        }
        if let Some((path, bytes)) = figure {
            staged.add(path, &bytes)?;
        }
        staged.commit()
    })();
    if written.is_err() {
        remove_created(&created);
    } else {
        keep_created(&created);
    }
    written?;
    for n in &r.notes {
        eprintln!("hpa: note: {n}");
    }
    Ok(())
}
