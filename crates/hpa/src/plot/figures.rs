//! The figures of hpa, built from run records: a run's hormones (with its doses and a reference),
//! comparisons of several runs of one patient, dose charts, the circadian drive.

use hpa_core::control::ControllerPreset;
use hpa_core::model::circadian::{Circadian, DAY_MIN};
use hpa_core::plant::simulate::Trajectory;

use super::stack::{Bars, Line, Marks, Panel, StackFigure, TimeAxis};
use super::style::{
    ACTH_RANGE_PG_ML, CIRCADIAN, CORTISOL_RANGE_UG_DL, CRH_RANGE_PG_ML, Case, REFERENCE,
};

/// One run as the figures see it: a trajectory, its doses and optionally a reference.
#[derive(Debug, Clone, Copy)]
pub struct RunView<'a> {
    pub case: Case,
    /// Legend label (defaults to the case's label when empty).
    pub label: &'a str,
    pub trajectory: &'a Trajectory,
    /// Reference cortisol at the trajectory's samples [µg/dL].
    pub reference: Option<&'a [f64]>,
    /// Dosing opportunities `(t_min, dose_mg)` (a 0 dose is an opportunity not taken).
    pub doses: &'a [(f64, f64)],
}

impl RunView<'_> {
    fn label(&self) -> String {
        if self.label.is_empty() {
            self.case.label().to_string()
        } else {
            self.label.to_string()
        }
    }
}

/// Column `i` (0 CRH, 1 ACTH, 2 cortisol) of a trajectory.
pub fn column(tr: &Trajectory, i: usize) -> Vec<f64> {
    tr.x.iter().map(|x| x[i]).collect()
}

/// The dose events of a trajectory (samples with a dose), as `(t_min, dose_mg)`.
pub fn doses_of(tr: &Trajectory) -> Vec<(f64, f64)> {
    tr.t_min
        .iter()
        .zip(&tr.dose_mg)
        .filter(|(_, d)| **d > 0.0)
        .map(|(t, d)| (*t, *d))
        .collect()
}

fn end_of(tr: &Trajectory) -> f64 {
    tr.t_min.last().copied().unwrap_or(DAY_MIN)
}

fn hormone_panels(runs: &[RunView], first_letter: u8, height: u32) -> Vec<Panel> {
    let names = [
        ("CRH", "CRH [pg/mL]", CRH_RANGE_PG_ML),
        ("ACTH", "ACTH [pg/mL]", ACTH_RANGE_PG_ML),
        ("Cortisol", "Cortisol [µg/dL]", CORTISOL_RANGE_UG_DL),
    ];
    let mut panels = Vec::new();
    for (i, (name, unit, range)) in names.iter().enumerate() {
        let mut p = Panel::new(
            format!("({}) {name}", (first_letter + i as u8) as char),
            *unit,
            height,
        );
        p.range = Some(*range);
        if i == 2 {
            // Cortisol: always show the whole normal range.
            p.y_top_min = range.1;
        }
        for r in runs {
            p.lines.push(Line::new(
                r.label(),
                r.case.color(),
                r.trajectory.t_min.clone(),
                column(r.trajectory, i),
            ));
        }
        if i == 2 {
            for r in runs {
                if let Some(reference) = r.reference {
                    let mut l = Line::new(
                        "reference",
                        REFERENCE,
                        r.trajectory.t_min.clone(),
                        reference.to_vec(),
                    )
                    .dashed();
                    l.width = 2;
                    p.lines.push(l);
                }
            }
        }
        // Dosing instants: marked once, on the cortisol panel the doses act on.
        for r in runs.iter().filter(|_| i == 2) {
            let given: Vec<f64> = r.doses.iter().filter(|d| d.1 > 0.0).map(|d| d.0).collect();
            if !given.is_empty() {
                p.marks.push(Marks {
                    label: "dose taken".into(),
                    color: r.case.color(),
                    t_min: given,
                });
            }
        }
        panels.push(p);
    }
    panels
}

/// A bar panel of doses.
fn dose_panel(title: &str, run: &RunView, height: u32) -> Panel {
    let mut p = Panel::new(title, "Hydrocortisone [mg]", height);
    p.bars.push(Bars {
        label: "hydrocortisone dose".into(),
        color: run.case.color(),
        t_min: run.doses.iter().map(|d| d.0).collect(),
        value: run.doses.iter().map(|d| d.1).collect(),
        annotate: true,
    });
    // Room above the largest single dose of the seed (15 mg) and its label for the daily
    // totals; the same scale in every dose chart, so they compare at a glance.
    p.y_top_min = 18.0;
    p
}

/// One run: (doses,) CRH, ACTH and cortisol with the reference over cortisol and the dosing
/// instants marked. Serves `hpa simulate --plot`, `hpa mpc --plot` and the reproduction.
pub fn run_figure(
    title: &str,
    subtitle: Option<String>,
    run: &RunView,
    with_doses: bool,
) -> StackFigure {
    let mut fig = StackFigure::new(title, TimeAxis::Days, 0.0, end_of(run.trajectory));
    fig.subtitle = subtitle;
    let mut letter = b'a';
    if with_doses && !run.doses.is_empty() {
        fig.panels.push(dose_panel("(a) Doses", run, 230));
        letter += 1;
    }
    fig.panels
        .extend(hormone_panels(std::slice::from_ref(run), letter, 280));
    fig
}

/// Several runs of one patient: (a) C(t), (b) CRH, (c) ACTH, (d) cortisol, one legend
/// (the seed's open-loop comparison figures).
pub fn comparison_figure(
    title: &str,
    subtitle: Option<String>,
    circadian: &Circadian,
    runs: &[RunView],
    log_crh_acth: bool,
) -> StackFigure {
    let t_end = runs.first().map_or(DAY_MIN, |r| end_of(r.trajectory));
    let mut fig = StackFigure::new(title, TimeAxis::Days, 0.0, t_end);
    fig.subtitle = subtitle;
    let t: Vec<f64> = (0..=(t_end as usize)).map(|m| m as f64).collect();
    let c: Vec<f64> = t.iter().map(|&m| circadian.value(m)).collect();
    let mut pc = Panel::new("(a) Circadian drive C(t)", "C(t) [–]", 190);
    pc.lines.push(Line::new("C(t)", CIRCADIAN, t, c));
    fig.panels.push(pc);
    let mut hormones = hormone_panels(runs, b'b', 260);
    if log_crh_acth {
        for p in hormones.iter_mut().take(2) {
            p.log_y = true;
            p.title.push_str(" (log scale)");
        }
    }
    // Every treated run here doses at the same instants: mark them once, neutrally.
    let mut instants: Vec<f64> = Vec::new();
    for p in &mut hormones {
        for m in p.marks.drain(..) {
            instants.extend(m.t_min);
        }
    }
    instants.sort_by(f64::total_cmp);
    instants.dedup();
    if !instants.is_empty() {
        for p in hormones.iter_mut().skip(2) {
            p.marks.push(Marks {
                label: "dosing instant".into(),
                color: plotters::style::RGBColor(110, 110, 110),
                t_min: instants.clone(),
            });
        }
    }
    fig.panels.extend(hormones);
    fig
}

/// A dose-versus-time chart of one schedule over `t_end_min`.
pub fn dose_figure(
    title: &str,
    subtitle: Option<String>,
    run: &RunView,
    t_end_min: f64,
) -> StackFigure {
    let mut fig = StackFigure::new(title, TimeAxis::Days, 0.0, t_end_min);
    fig.subtitle = subtitle;
    fig.panels.push(dose_panel("", run, 380));
    fig
}

/// The circadian drive over one day, on a clock axis.
pub fn circadian_figure(
    title: &str,
    subtitle: Option<String>,
    circadian: &Circadian,
) -> StackFigure {
    let mut fig = StackFigure::new(title, TimeAxis::ClockHours, 0.0, DAY_MIN);
    fig.subtitle = subtitle;
    let t: Vec<f64> = (0..=1440).map(f64::from).collect();
    let c: Vec<f64> = t.iter().map(|&m| circadian.value(m)).collect();
    let mut p = Panel::new("", "C(t) [–]", 460);
    p.lines.push(Line::new("C(t), seed eq. 4", CIRCADIAN, t, c));
    p.lines[0].width = 3;
    fig.panels.push(p);
    fig
}

/// How doses act and how cortisol is measured, for a subtitle: "bolus dose model, kappa = 1 µg/dL
/// per mg, no assay noise" (or "assay noise SD 0.5 µg/dL, seed 7").
pub fn dose_and_noise_text(
    dose_model: hpa_core::dosing::DoseModel,
    kappa: f64,
    noise_sd_ug_dl: f64,
    seed: u64,
) -> String {
    let noise = if noise_sd_ug_dl > 0.0 {
        format!("assay noise SD {noise_sd_ug_dl} µg/dL, seed {seed}")
    } else {
        "no assay noise".to_string()
    };
    format!(
        "{} dose model, kappa = {kappa} µg/dL per mg, {noise}",
        dose_model.name()
    )
}

/// The figure of one closed loop (`hpa mpc --plot`): doses, CRH, ACTH, cortisol with reference.
pub fn closed_loop_figure(
    r: &hpa_core::closed_loop::ClosedLoopResult,
    patient: &hpa_core::patient::Patient,
    reference: &str,
) -> StackFigure {
    let c = &r.settings;
    let case = match c.preset {
        ControllerPreset::Paper => Case::MpcPaper,
        ControllerPreset::Recommended => Case::MpcRecommended,
        ControllerPreset::Clinical => Case::MpcClinical,
    };
    let doses: Vec<(f64, f64)> = r.decisions.iter().map(|d| (d.t_min, d.dose_mg)).collect();
    let view = RunView {
        case,
        label: "",
        trajectory: &r.trajectory,
        reference: Some(&r.reference_ug_dl),
        doses: &doses,
    };
    let m = &r.metrics;
    let subtitle = format!(
        "patient {}, reference {reference}; {}; Ts {} min, Np {}, Nc {}, {} to {} mg, ≤ {} mg/dose, ≤ {} mg/day; from day 2: RMSE {:.2} µg/dL, {:.0} % in 3–25 µg/dL",
        patient.preset.name(),
        dose_and_noise_text(
            c.dose_model,
            patient.dose.kappa,
            r.scenario.assay_noise_sd_ug_dl,
            r.scenario.noise_seed
        ),
        c.ts_min,
        c.horizon,
        c.control_horizon,
        c.quantize.name(),
        c.dose_step_mg,
        c.max_dose_mg,
        c.daily_max_mg,
        m.rmse_ug_dl,
        100.0 * m.time_in_range
    );
    run_figure(
        &format!("hpa mpc: {} preset", c.preset.name()),
        Some(subtitle),
        &view,
        true,
    )
}

/// The curves of a fit over the measured day(s), on one time grid.
#[derive(Debug, Clone, Copy)]
pub struct FitView<'a> {
    /// Time grid [min from 00:00 of day 1].
    pub t_min: &'a [f64],
    /// Individual prediction of the fitted patient [µg/dL].
    pub fitted: &'a [f64],
    /// 5 % and 95 % posterior quantiles [µg/dL].
    pub band: (&'a [f64], &'a [f64]),
    /// Population prediction (the unfitted patient) [µg/dL].
    pub population: &'a [f64],
    /// Measurements `(t_min, cortisol_ug_dl)`.
    pub measured: &'a [(f64, f64)],
}

/// Colour of the fitted patient and its band.
const FITTED: plotters::style::RGBColor = plotters::style::RGBColor(0, 114, 178);
/// Colour of the measurements.
const MEASURED: plotters::style::RGBColor = plotters::style::RGBColor(213, 94, 0);
/// Colour of the population prediction.
const POPULATION: plotters::style::RGBColor = plotters::style::RGBColor(110, 110, 110);

/// The fit figure (`hpa fit`): measurements, the fitted prediction with its 90 % band and the
/// population prediction. One measured day is drawn on a clock axis.
pub fn fit_figure(title: &str, subtitle: Option<String>, v: &FitView) -> StackFigure {
    let (t0, t1) = (
        v.t_min.first().copied().unwrap_or(0.0),
        v.t_min.last().copied().unwrap_or(DAY_MIN),
    );
    // A single day: shift to clock time so the axis reads 00:00–24:00.
    let one_day = t1 - t0 <= DAY_MIN + 1e-9;
    let (axis, shift) = if one_day {
        (TimeAxis::ClockHours, t0)
    } else {
        (TimeAxis::Days, 0.0)
    };
    let t: Vec<f64> = v.t_min.iter().map(|x| x - shift).collect();
    let mut fig = StackFigure::new(title, axis, t0 - shift, t1 - shift);
    fig.subtitle = subtitle;
    let mut p = Panel::new("", "Cortisol [µg/dL]", 480);
    p.range = Some(CORTISOL_RANGE_UG_DL);
    p.bands.push(super::stack::Band {
        label: "fitted patient, 90 % band".into(),
        color: FITTED,
        t_min: t.clone(),
        lo: v.band.0.to_vec(),
        hi: v.band.1.to_vec(),
    });
    p.lines.push(
        Line::new(
            "population (unfitted)",
            POPULATION,
            t.clone(),
            v.population.to_vec(),
        )
        .dashed(),
    );
    p.lines
        .push(Line::new("fitted patient", FITTED, t, v.fitted.to_vec()));
    p.points.push(super::stack::Points {
        label: "measured".into(),
        color: MEASURED,
        t_min: v.measured.iter().map(|m| m.0 - shift).collect(),
        y: v.measured.iter().map(|m| m.1).collect(),
    });
    fig.panels.push(p);
    fig
}

/// Add a posterior 90 % band to the cortisol panel (the last) of a run figure.
pub fn add_cortisol_band(fig: &mut StackFigure, t_min: &[f64], lo: &[f64], hi: &[f64]) {
    if let Some(p) = fig.panels.last_mut() {
        p.bands.push(super::stack::Band {
            label: "posterior 90 % band".into(),
            color: FITTED,
            t_min: t_min.to_vec(),
            lo: lo.to_vec(),
            hi: hi.to_vec(),
        });
    }
}

/// The colour of each formulation's curve (Okabe–Ito, as the cases').
fn formulation_color(f: hpa_core::formulation::Formulation) -> plotters::style::RGBColor {
    use hpa_core::formulation::Formulation;
    use plotters::style::RGBColor;
    match f {
        Formulation::Ir => RGBColor(0, 114, 178),
        Formulation::Plenadren => RGBColor(230, 159, 0),
        Formulation::Efmody => RGBColor(0, 158, 115),
        Formulation::Pump => RGBColor(204, 121, 167),
    }
}

/// The last planned day of each formulation's plan over the clock, over the zone (the healthy
/// band by default), one panel.
pub fn formulations_figure(
    subtitle: Option<String>,
    r: &crate::app::formulations::FormulationsResult,
) -> StackFigure {
    use hpa_core::formulation_plan::PLAN_DAYS;
    let mut fig = StackFigure::new(
        "hpa compare: a clinical plan within each formulation",
        TimeAxis::ClockHours,
        0.0,
        DAY_MIN,
    );
    fig.subtitle = subtitle;
    let mut p = Panel::new("Cortisol on the last planned day", "cortisol [µg/dL]", 420);
    let t0 = f64::from(PLAN_DAYS - 1) * DAY_MIN;
    let t: Vec<f64> = (0..=DAY_MIN as usize).map(|m| m as f64).collect();
    let bounds: Vec<(f64, f64)> = t.iter().map(|&m| r.zone.bounds(m)).collect();
    p.bands.push(super::stack::Band {
        label: "zone (healthy band)".into(),
        color: super::style::RANGE_FILL,
        t_min: t.clone(),
        lo: bounds.iter().map(|b| b.0).collect(),
        hi: bounds.iter().map(|b| b.1).collect(),
    });
    for row in &r.rows {
        let y: Vec<f64> = t
            .iter()
            .map(|&m| row.trajectory.cortisol_at(t0 + m))
            .collect();
        let label = format!(
            "{} ({} mg/day)",
            row.plan.formulation.name(),
            hpa_core::num(row.plan.daily_mg)
        );
        p.lines.push(Line::new(
            label,
            formulation_color(row.plan.formulation),
            t.clone(),
            y,
        ));
    }
    fig.panels.push(p);
    fig
}
