//! `hpa reproduce`: every experiment of the seed paper on the embedded defaults, as CSV data,
//! SVG and PNG figures and one `report.md`.
//!
//! Everything is computed and rendered in memory first (in parallel), then written into a
//! temporary sibling folder that is renamed into place, so a failure never leaves half a report.

pub mod csvs;
pub mod experiments;
pub mod report;

use std::collections::VecDeque;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use hpa_core::closed_loop::run_closed_loop;
use hpa_core::control::{ControllerSettings, Scenario};
use hpa_core::dosing::Regimen;
use hpa_core::model::circadian::DAY_MIN;
use hpa_core::patient::{Patient, Preset};

use crate::io::output::{create_staging_folder, forget_temp_tree, while_committing};
use crate::plot::figures::{
    RunView, circadian_figure, comparison_figure, dose_and_noise_text, dose_figure, run_figure,
};
use crate::plot::style::Case;
use crate::plot::{BarFigure, Figure, Format, render};
pub use experiments::Setup;
use experiments::{Metrics, OpenLoop, RefCase, Run, ai_name, mean_daily_dose_mg, metrics};

/// First line of every report, used to recognise a folder this command may replace.
pub const REPORT_MARK: &str = "<!-- written by hpa reproduce -->";

/// One row of the results table.
#[derive(Debug, Clone)]
pub struct Row {
    pub patient: Preset,
    pub reference: Option<RefCase>,
    /// `normal`, `untreated`, `hc20`, `hc25`, `paper`, `recommended`.
    pub strategy: &'static str,
    pub case: Case,
    pub daily_dose_mg: f64,
    pub metrics: Metrics,
    /// The CSV the row was computed from (relative to the report).
    pub data: String,
}

/// A closed loop of the MPC for one patient, reference and preset.
#[derive(Debug, Clone)]
pub struct MpcRun {
    pub preset: Preset,
    pub reference: RefCase,
    /// `paper` or `recommended`.
    pub config: &'static str,
    pub run: Run,
    pub reference_ug_dl: Vec<f64>,
    pub daily_totals_mg: Vec<f64>,
    pub feasible: bool,
    pub notes: Vec<String>,
    /// Highest daily-mean cortisol sustainable under the daily maximum [µg/dL].
    pub highest_sustainable_ug_dl: f64,
    /// Decisions taken by the fallback instead of the QP.
    pub fallbacks: usize,
    /// The patient's dose gain [µg/dL per mg].
    pub kappa: f64,
}

impl MpcRun {
    /// File stem, e.g. `fig5_primary_ref10_paper`.
    pub fn stem(&self) -> String {
        format!(
            "fig5_{}_ref{}_{}",
            self.preset.name(),
            self.reference.spec(),
            self.config
        )
    }
}

/// Everything the report is made of.
pub struct Results {
    pub secondary: OpenLoop,
    pub primary: OpenLoop,
    pub mpc: Vec<MpcRun>,
    /// Why the MPC cases are missing, if they are.
    pub mpc_missing: Option<String>,
    pub rows: Vec<Row>,
    pub compute_s: f64,
    /// What the experiments ran with.
    pub setup: Setup,
}

/// Progress lines on stderr.
pub struct Progress {
    start: Instant,
    quiet: bool,
}

impl Progress {
    pub fn new(quiet: bool) -> Self {
        Progress {
            start: Instant::now(),
            quiet,
        }
    }

    pub fn say(&self, msg: &str) {
        if !self.quiet {
            crate::note!("[{:6.2} s] {msg}", self.start.elapsed().as_secs_f64());
        }
    }

    pub fn elapsed_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }
}

/// Map `f` over `items` on every core, keeping the order.
pub fn par_map<T: Send, R: Send>(items: Vec<T>, f: impl Fn(T) -> R + Sync) -> Vec<R> {
    let n = items.len();
    let workers = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(n.max(1));
    let queue = Mutex::new(items.into_iter().enumerate().collect::<VecDeque<_>>());
    let out: Mutex<Vec<Option<R>>> = Mutex::new((0..n).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| {
                loop {
                    let next = queue.lock().expect("queue lock").pop_front();
                    let Some((i, item)) = next else { break };
                    let r = f(item);
                    out.lock().expect("result lock")[i] = Some(r);
                }
            });
        }
    });
    out.into_inner()
        .expect("result lock")
        .into_iter()
        .map(|r| r.expect("every job ran"))
        .collect()
}

enum Job {
    OpenLoop(Preset),
    Mpc(Preset, RefCase, &'static str),
}

enum Done {
    OpenLoop(Box<OpenLoop>),
    Mpc(Box<MpcRun>),
}

/// The MPC closed loop of one case, from the untreated equilibrium, on the preset's settings
/// (with the setup's dose model).
fn mpc_case(
    preset: Preset,
    reference: RefCase,
    config: &'static str,
    setup: &Setup,
) -> Result<MpcRun> {
    let patient = setup.patient(preset)?;
    let mut cfg = ControllerSettings::preset(config)?;
    cfg.dose_model = setup.dose_model;
    let r = run_closed_loop(
        &patient,
        &cfg,
        &Scenario::paper(setup.days),
        &reference.reference(),
    )
    .with_context(|| {
        format!(
            "MPC {config}, {}, reference {}",
            ai_name(preset),
            reference.describe()
        )
    })?;
    let doses = r.decisions.iter().map(|d| (d.t_min, d.dose_mg)).collect();
    let notes = r.notes();
    Ok(MpcRun {
        preset,
        reference,
        config,
        run: Run {
            case: if config == "paper" {
                Case::MpcPaper
            } else {
                Case::MpcRecommended
            },
            trajectory: r.trajectory,
            doses,
        },
        reference_ug_dl: r.reference_ug_dl,
        daily_totals_mg: r.daily_totals_mg,
        feasible: r.feasible,
        notes,
        highest_sustainable_ug_dl: r.highest_sustainable_ug_dl,
        fallbacks: r.solver.fallbacks,
        kappa: patient.dose.kappa,
    })
}

/// Whether this build has the MPC.
pub const MPC_AVAILABLE: bool = true;

/// Run every experiment.
pub fn compute(progress: &Progress, setup: &Setup) -> Result<Results> {
    let days = setup.days;
    let mut jobs = vec![
        Job::OpenLoop(Preset::Secondary),
        Job::OpenLoop(Preset::Primary),
    ];
    if MPC_AVAILABLE {
        for p in [Preset::Primary, Preset::Secondary] {
            for r in RefCase::ALL {
                for c in ["paper", "recommended"] {
                    jobs.push(Job::Mpc(p, r, c));
                }
            }
        }
    }
    let total = jobs.len();
    let done_count = Mutex::new(0usize);
    let t0 = Instant::now();
    let results = par_map(jobs, |job| {
        let started = Instant::now();
        let (label, r) = match job {
            Job::OpenLoop(p) => (
                format!(
                    "{}: normal, untreated, HC 20 and 25 mg/day over {days} days",
                    ai_name(p)
                ),
                experiments::open_loop(p, setup).map(|o| Done::OpenLoop(Box::new(o))),
            ),
            Job::Mpc(p, r, c) => (
                format!("MPC {c}, {}, reference {}", ai_name(p), r.describe()),
                mpc_case(p, r, c, setup).map(|m| Done::Mpc(Box::new(m))),
            ),
        };
        let mut n = done_count.lock().expect("counter lock");
        *n += 1;
        progress.say(&format!(
            "computed {:2}/{total}  {label} ({:.2} s)",
            *n,
            started.elapsed().as_secs_f64()
        ));
        r
    });
    let mut secondary = None;
    let mut primary = None;
    let mut mpc = Vec::new();
    for r in results {
        match r? {
            Done::OpenLoop(o) if o.preset == Preset::Secondary => secondary = Some(*o),
            Done::OpenLoop(o) => primary = Some(*o),
            Done::Mpc(m) => mpc.push(*m),
        }
    }
    let secondary = secondary.context("secondary AI experiment missing")?;
    let primary = primary.context("primary AI experiment missing")?;
    let rows = rows(&secondary, &primary, &mpc, days);
    Ok(Results {
        secondary,
        primary,
        mpc,
        mpc_missing: (!MPC_AVAILABLE).then(|| "the MPC is not in this build".to_string()),
        rows,
        compute_s: t0.elapsed().as_secs_f64(),
        setup: setup.clone(),
    })
}

/// File stem of an open-loop figure.
pub fn open_loop_stem(p: Preset) -> String {
    match p {
        Preset::Secondary => "fig3_secondary_open_loop".into(),
        _ => "fig4_primary_open_loop".into(),
    }
}

fn rows(secondary: &OpenLoop, primary: &OpenLoop, mpc: &[MpcRun], days: u32) -> Vec<Row> {
    let mut rows = Vec::new();
    for ol in [primary, secondary] {
        let data = format!("{}.csv", open_loop_stem(ol.preset));
        for run in &ol.runs {
            let key = csvs::key(run);
            let refs: Vec<Option<RefCase>> = match run.case {
                Case::Normal | Case::Untreated => vec![None],
                _ => RefCase::ALL.iter().copied().map(Some).collect(),
            };
            for rc in refs {
                let reference = rc.map_or_else(
                    || vec![f64::NAN; run.trajectory.t_min.len()],
                    |r| r.series(&run.trajectory),
                );
                rows.push(Row {
                    patient: ol.preset,
                    reference: rc,
                    strategy: key,
                    case: run.case,
                    daily_dose_mg: mean_daily_dose_mg(&run.doses, days),
                    metrics: metrics(&run.trajectory, &reference),
                    data: data.clone(),
                });
            }
        }
        for m in mpc.iter().filter(|m| m.preset == ol.preset) {
            rows.push(Row {
                patient: m.preset,
                reference: Some(m.reference),
                strategy: m.config,
                case: m.run.case,
                daily_dose_mg: mean_daily_dose_mg(&m.run.doses, days),
                metrics: metrics(&m.run.trajectory, &m.reference_ug_dl),
                data: format!("{}_trajectory.csv", m.stem()),
            });
        }
    }
    // Order: patient, then reference (none first), then strategy as listed.
    let order = |r: &Row| {
        let p = if r.patient == Preset::Primary { 0 } else { 1 };
        let rf = match r.reference {
            None => 0,
            Some(RefCase::C10) => 1,
            Some(RefCase::C15) => 2,
            Some(RefCase::Sin) => 3,
        };
        let s = [
            "normal",
            "untreated",
            "hc20",
            "hc25",
            "paper",
            "recommended",
        ]
        .iter()
        .position(|k| *k == r.strategy)
        .unwrap_or(9);
        (p, rf, s)
    };
    rows.sort_by_key(order);
    rows
}

fn ai_subtitle(p: &Patient, x0: [f64; 3], setup: &Setup) -> String {
    format!(
        "{} (seed Table 2), {} days from the untreated equilibrium ({:.3}, {:.3}, {:.3}); {}",
        ai_name(p.preset),
        setup.days,
        x0[0],
        x0[1],
        x0[2],
        dose_and_noise_text(setup.dose_model, p.dose.kappa, 0.0, 0)
    )
}

/// Every figure of the reproduction with its file stem.
pub fn figures(res: &Results) -> Vec<(String, Figure)> {
    let days = res.setup.days;
    let mut figs: Vec<(String, Figure)> = Vec::new();
    let circ = hpa_core::model::circadian::Circadian::default();
    figs.push((
        "fig1_circadian".into(),
        circadian_figure(
            "Circadian drive C(t) over one day",
            Some("seed eq. 4 with Table 1: delta = 83.8 min, alpha1 = 300 min, beta = 950 min, k = 5, l = 6, eps = 0.01, Nc = 0.5217".into()),
            &circ,
        )
        .into(),
    ));
    let t_end = f64::from(days) * DAY_MIN;
    for (stem, case, reg, title) in [
        (
            "fig2a_schedule_hc20",
            Case::Hc20,
            Regimen::hc20(),
            "Standard therapy: 20 mg/day hydrocortisone",
        ),
        (
            "fig2b_schedule_hc25",
            Case::Hc25,
            Regimen::hc25(),
            "Standard therapy: 25 mg/day hydrocortisone",
        ),
    ] {
        let doses: Vec<(f64, f64)> = reg
            .events(days)
            .iter()
            .map(|e| (e.t_min, e.dose_mg))
            .collect();
        let empty = hpa_core::plant::simulate::Trajectory::default();
        let run = RunView {
            case,
            label: "",
            trajectory: &empty,
            reference: None,
            doses: &doses,
        };
        let sub = format!(
            "doses at 08:00, 14:00 and 20:00 (60 % / 20 % / 20 % of the daily total), every day for {days} days"
        );
        figs.push((
            stem.into(),
            dose_figure(title, Some(sub), &run, t_end).into(),
        ));
    }
    for ol in [&res.secondary, &res.primary] {
        let views: Vec<RunView> = ol
            .runs
            .iter()
            .map(|r| RunView {
                case: r.case,
                label: "",
                trajectory: &r.trajectory,
                reference: None,
                doses: &r.doses,
            })
            .collect();
        let title = match ol.preset {
            Preset::Secondary => "Secondary AI: normal individual, untreated, and standard therapy",
            _ => "Primary AI: normal individual, untreated, and standard therapy",
        };
        figs.push((
            open_loop_stem(ol.preset),
            comparison_figure(
                title,
                Some(ai_subtitle(&ol.patient, ol.x0_ai, &res.setup)),
                &ol.patient.circadian,
                &views,
                // Secondary AI's CRH and ACTH lie two decades below the normal individual's.
                ol.preset == Preset::Secondary,
            )
            .into(),
        ));
    }
    for m in &res.mpc {
        let view = RunView {
            case: m.run.case,
            label: "",
            trajectory: &m.run.trajectory,
            reference: Some(&m.reference_ug_dl),
            doses: &m.run.doses,
        };
        let name = format!(
            "MPC ({} preset), {}, reference {}",
            m.config,
            ai_name(m.preset),
            m.reference.describe()
        );
        let sub = format!(
            "{days} days from the untreated equilibrium · doses at 08:00/14:00/20:00 in 5-mg steps, ≤ 15 mg per dose, ≤ 30 mg per day · {}",
            dose_and_noise_text(res.setup.dose_model, m.kappa, 0.0, 0)
        );
        figs.push((
            format!("{}_doses", m.stem()),
            dose_figure(&format!("Doses: {name}"), Some(sub.clone()), &view, t_end).into(),
        ));
        figs.push((
            format!("{}_hormones", m.stem()),
            run_figure(&format!("Hormones: {name}"), Some(sub), &view, false).into(),
        ));
    }
    figs.push(("fig6_summary".into(), summary_figure(res).into()));
    figs
}

/// The summary: per case (AI type × reference), standard therapy and the two MPC presets.
pub fn summary_figure(res: &Results) -> BarFigure {
    let days = res.setup.days;
    let strategies: Vec<(&str, Case)> = {
        let mut v = vec![("hc20", Case::Hc20), ("hc25", Case::Hc25)];
        if !res.mpc.is_empty() {
            v.push(("paper", Case::MpcPaper));
            v.push(("recommended", Case::MpcRecommended));
        }
        v
    };
    let mut categories = Vec::new();
    let mut cells: Vec<Vec<Option<&Row>>> = Vec::new();
    for p in [Preset::Primary, Preset::Secondary] {
        for rc in RefCase::ALL {
            categories.push((
                ai_name(p).to_string(),
                format!("reference {}", rc.describe()),
            ));
            cells.push(
                strategies
                    .iter()
                    .map(|(k, _)| {
                        res.rows
                            .iter()
                            .find(|r| r.patient == p && r.reference == Some(rc) && r.strategy == *k)
                    })
                    .collect(),
            );
        }
    }
    let panel = |title: &str, y: &str, f: &dyn Fn(&Row) -> f64, decimals, y_max, band| {
        crate::plot::bars::BarPanel {
            title: title.into(),
            y_label: y.into(),
            values: cells
                .iter()
                .map(|row| row.iter().map(|c| c.map(f)).collect())
                .collect(),
            decimals,
            y_max,
            band,
        }
    };
    BarFigure {
        title: "Summary: standard therapy and MPC, per case".into(),
        subtitle: Some(format!(
            "days 2–{days}; daily dose = mean daily total (MPC limits: ≤ 15 mg per dose, ≤ 30 mg per day); time in range = share of minutes with cortisol in 3–25 µg/dL"
        )),
        categories,
        groups: strategies
            .iter()
            .map(|(_, c)| (c.short().to_string(), c.color()))
            .collect(),
        panels: vec![
            panel(
                "(a) Daily dose",
                "Dose [mg/day]",
                &|r| r.daily_dose_mg,
                1,
                Some(36.0),
                None,
            ),
            panel(
                "(b) Time in the normal range",
                "Time in 3–25 µg/dL [%]",
                &|r| 100.0 * r.metrics.time_in_range,
                0,
                Some(115.0),
                None,
            ),
            panel(
                "(c) Tracking error",
                "RMSE vs reference [µg/dL]",
                &|r| r.metrics.rmse_ug_dl,
                2,
                None,
                None,
            ),
        ],
        width: 1400,
        panel_height: 300,
    }
}

/// Check that `out` may be (re)written: absent, empty, or an earlier report of this command.
fn check_out(out: &Path) -> Result<()> {
    // Checked here, before the work, rather than when the finished report is moved into place.
    if out.file_name().is_none() {
        bail!(
            "--out {}: expected a folder name such as results (not `.`, `..` or `/`)",
            out.display()
        );
    }
    crate::io::output::check_result_folder(out, "--out")?;
    if out.exists() {
        if !out.is_dir() {
            bail!(
                "--out {}: exists and is not a folder; choose another --out",
                out.display()
            );
        }
        let empty = fs::read_dir(out)
            .with_context(|| format!("cannot read --out {}", out.display()))?
            .next()
            .is_none();
        let ours = fs::read_to_string(out.join("report.md"))
            .map(|s| s.starts_with(REPORT_MARK))
            .unwrap_or(false);
        if !empty && !ours {
            bail!(
                "--out {}: the folder exists and does not hold an earlier `hpa reproduce` report; choose a new or empty folder",
                out.display()
            );
        }
    }
    Ok(())
}

/// Refuse to replace an earlier report that holds anything this command does not write now (a
/// file added by hand, a folder, a link): those would be lost with the folder.
fn check_only_ours(out: &Path, files: &[(String, Vec<u8>)]) -> Result<()> {
    let Ok(entries) = fs::read_dir(out) else {
        return Ok(());
    };
    let mut foreign = Vec::new();
    for e in entries {
        let e = e.with_context(|| format!("cannot read --out {}", out.display()))?;
        let name = e.file_name().to_string_lossy().to_string();
        let regular = e.file_type().is_ok_and(|t| t.is_file());
        if !regular || !files.iter().any(|(rel, _)| *rel == name) {
            foreign.push(name);
        }
    }
    if foreign.is_empty() {
        return Ok(());
    }
    foreign.sort();
    bail!(
        "--out {}: the earlier report folder also holds {} that `hpa reproduce` does not write \
         ({}); it replaces only its own files — move those away or choose another --out",
        out.display(),
        if foreign.len() == 1 {
            "an entry"
        } else {
            "entries"
        },
        foreign.join(", ")
    );
}

/// Write `files` into a temporary sibling of `out`, then move it into place.
fn write_tree(out: &Path, files: &[(String, Vec<u8>)]) -> Result<()> {
    let parent = crate::io::output::parent_folder(out);
    fs::create_dir_all(&parent)
        .with_context(|| format!("cannot create folder {}", parent.display()))?;
    check_only_ours(out, files)?;
    let tmp = create_staging_folder(out, "--out")?;
    let old = PathBuf::from(format!("{}.old", tmp.display()));
    let result = (|| -> Result<()> {
        for (rel, bytes) in files {
            let path = tmp.join(rel);
            fs::write(&path, bytes).with_context(|| format!("cannot write {}", path.display()))?;
        }
        while_committing(|| -> Result<()> {
            if out.exists() {
                fs::rename(out, &old)
                    .with_context(|| format!("cannot move the earlier {} aside", out.display()))?;
            }
            fs::rename(&tmp, out)
                .with_context(|| format!("cannot move the report into {}", out.display()))
        })
    })();
    forget_temp_tree(&tmp);
    if result.is_err() {
        let _ = fs::remove_dir_all(&tmp);
        if old.exists() && !out.exists() {
            let _ = fs::rename(&old, out);
        }
    }
    // The earlier report goes only once the new one is in place; if it could not be moved
    // back, it stays in `old` rather than being lost.
    if out.exists() {
        let _ = fs::remove_dir_all(&old);
    }
    result
}

/// `hpa reproduce`: compute, render, report, write.
pub fn run(out: &Path, quiet: bool, setup: &Setup) -> Result<()> {
    let progress = Progress::new(quiet);
    let out = &crate::io::output::result_folder(out);
    check_out(out)?;
    progress.say(&format!(
        "hpa reproduce: every experiment of the seed paper → {}",
        out.display()
    ));
    for change in setup.changes() {
        progress.say(&format!("changed from the paper's defaults: {change}"));
    }
    let res = compute(&progress, setup)?;
    if let Some(why) = &res.mpc_missing {
        progress.say(&format!("MPC cases skipped: {why}"));
    }
    let figs = figures(&res);
    let jobs: Vec<(String, &Figure, Format)> = figs
        .iter()
        .flat_map(|(stem, f)| {
            [Format::Svg, Format::Png]
                .into_iter()
                .map(move |fmt| (format!("{stem}.{}", fmt.ext()), f, fmt))
        })
        .collect();
    let n = jobs.len();
    let done = Mutex::new(0usize);
    let rendered = par_map(jobs, |(name, fig, fmt)| {
        let r = render(fig, fmt).with_context(|| format!("rendering {name}"));
        let mut k = done.lock().expect("counter lock");
        *k += 1;
        // A line at every quarter of the work.
        if (*k * 4) / n != ((*k - 1) * 4) / n {
            progress.say(&format!("rendered {:2}/{n} figure files", *k));
        }
        r.map(|b| (name, b))
    });
    let mut files: Vec<(String, Vec<u8>)> = Vec::new();
    for r in rendered {
        files.push(r?);
    }
    files.extend(data_files(&res));
    let report = report::markdown(&res, &figs, progress.elapsed_s());
    files.push(("report.md".into(), report.into_bytes()));
    write_tree(out, &files)?;
    progress.say(&format!(
        "wrote {} files into {} ({:.1} s in all)",
        files.len(),
        out.display(),
        progress.elapsed_s()
    ));
    Ok(())
}

/// The CSV files.
fn data_files(res: &Results) -> Vec<(String, Vec<u8>)> {
    let days = res.setup.days;
    let mut v: Vec<(String, Vec<u8>)> = Vec::new();
    let circ = hpa_core::model::circadian::Circadian::default();
    v.push((
        "fig1_circadian.csv".into(),
        csvs::circadian(&circ).into_bytes(),
    ));
    for (stem, reg) in [
        ("fig2a_schedule_hc20", Regimen::hc20()),
        ("fig2b_schedule_hc25", Regimen::hc25()),
    ] {
        let d: Vec<(f64, f64)> = reg
            .events(days)
            .iter()
            .map(|e| (e.t_min, e.dose_mg))
            .collect();
        v.push((format!("{stem}.csv"), csvs::doses(&d).into_bytes()));
    }
    for ol in [&res.secondary, &res.primary] {
        v.push((
            format!("{}.csv", open_loop_stem(ol.preset)),
            csvs::open_loop(ol).into_bytes(),
        ));
    }
    for m in &res.mpc {
        v.push((
            format!("{}_trajectory.csv", m.stem()),
            crate::io::table::trajectory_csv(
                &m.run.trajectory,
                "reference",
                &m.reference_ug_dl,
                None,
            )
            .into_bytes(),
        ));
        v.push((
            format!("{}_doses.csv", m.stem()),
            csvs::doses(&m.run.doses).into_bytes(),
        ));
    }
    v.push((
        "fig6_summary.csv".into(),
        csvs::rows(&res.rows).into_bytes(),
    ));
    v
}
