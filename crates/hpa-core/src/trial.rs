//! One virtual patient of an in-silico trial under one dosing policy: simulate (open loop for a
//! fixed regimen, closed loop for an MPC or the clinical design), then reduce the run to the
//! trial's per-patient metrics (tracking, the clinical outcome measures, hard-stop counts), the
//! doses given, cortisol at sample clocks and the last day's profile.
//!
//! The closed loop is reached through [`closed_loop_run`] only.

use crate::closed_loop::{TimedReadings, closed_loop_trajectory, drive};
use crate::control::Measurement;
use crate::control::clinical::stops::DayRules;
use crate::control::reference::Reference;
use crate::control::zone::{ClockWindow, Zone};
use crate::control::{ControllerSettings, Scenario};
use crate::day_curve::DayCurvePlan;
use crate::design::equilibrium::equilibrium_with_input;
use crate::dosing::{DoseEvent, check_dose_mg};
use crate::dosing::{DoseModel, Regimen};
use crate::error::{HpaError, Result};
use crate::formulation_trial::{self, Delivery};
use crate::metrics::{NORMAL_RANGE_UG_DL, clinical_and_tracking};
use crate::model::circadian::DAY_MIN;
use crate::model::{CORTISOL, State};
use crate::patient::Patient;
use crate::plant::sensor::Sensor;
use crate::plant::simulate::{Plant, PlantState, SimOptions, Trajectory, simulate};
use crate::plant::stepping::SteppingPlant;

/// Relative tolerance of the trial's integrator (see docs/trial.md for the error it costs on the
/// summary metrics against rtol 1e-10).
pub const TRIAL_RTOL: f64 = 1e-4;
/// Absolute tolerance of the trial's integrator.
pub const TRIAL_ATOL: f64 = 1e-7;

/// The trial's integration settings: Dopri5 at [`TRIAL_RTOL`], [`TRIAL_ATOL`].
pub fn trial_sim_options() -> SimOptions {
    SimOptions {
        rtol: TRIAL_RTOL,
        atol: TRIAL_ATOL,
        ..SimOptions::default()
    }
}

/// A dosing policy.
#[derive(Debug, Clone)]
pub enum Policy {
    /// The same doses every day (`hc20`, `hc25`, `regimen:SPEC`).
    Regimen(Regimen),
    /// A controller in closed loop (`paper`, `recommended`, `clinical`), limits already
    /// applied.
    Mpc(Box<ControllerSettings>),
    /// A policy stepped from outside (a researcher's controller): asked for the dose every
    /// [`STEP_POLICY_MIN`] minutes of the run, against the same simulated patient.
    Stepped(SteppedPolicy),
    /// A formulation's daily plan (`plenadren:SPEC`, `efmody:SPEC`, `pump:FILE`,
    /// `clinical:FORMULATION`), released through its depot ([`crate::formulation_trial`]).
    Formulation(Delivery),
}

/// How often a [`Policy::Stepped`] is asked for a dose [min]: every hour from 00:00 of day 1.
pub const STEP_POLICY_MIN: f64 = 60.0;

/// What a stepped policy is told at each step: the time, and what it has seen and given so far.
#[derive(Debug, Clone, Copy)]
pub struct StepState<'a> {
    /// The patient's number in the trial (from 1): calls of one patient come in time order,
    /// patients may be run in parallel.
    pub patient: u64,
    /// The step's index from 0 (t_min = step × [`STEP_POLICY_MIN`]).
    pub step: usize,
    /// Time from 00:00 of day 1 [min].
    pub t_min: f64,
    /// Day from 1.
    pub day: u32,
    /// Clock time [min after midnight].
    pub clock_min: f64,
    /// The cortisol it was given so far, this step's (taken before its dose) last [µg/dL].
    pub measured: &'a [crate::control::Measurement],
    /// The doses it gave at the earlier steps (0 mg included) [mg].
    pub doses: &'a [crate::dosing::DoseEvent],
}

impl StepState<'_> {
    /// `step K (day D, HH:MM)`, how errors name the step.
    pub fn label(&self) -> String {
        format!(
            "step {} (day {}, {})",
            self.step,
            self.day,
            crate::dosing::format_clock(self.clock_min)
        )
    }
}

/// A dosing policy outside hpa-core, stepped by the trial's plant.
pub trait StepPolicy: Send + Sync {
    /// The dose at `state.t_min` [mg], or why there is none (the patient's run stops with it).
    fn dose_mg(&self, state: &StepState) -> std::result::Result<f64, String>;
}

/// A shared [`StepPolicy`].
#[derive(Clone)]
pub struct SteppedPolicy(pub std::sync::Arc<dyn StepPolicy>);

impl std::fmt::Debug for SteppedPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SteppedPolicy")
    }
}

impl Policy {
    /// The `clinical` policy: the clinical design for `dose_model` with the patient's
    /// `current` regimen (the taper's start and the fallback).
    pub fn clinical(dose_model: DoseModel, current: Regimen) -> Self {
        let mut s = ControllerSettings::clinical();
        s.dose_model = dose_model;
        if let Some(c) = s.clinical.as_mut() {
            c.current_regimen = Some(current);
        }
        Policy::Mpc(Box::new(s))
    }
}

/// What the trial's clinical measures and hard-stop counts are taken against.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialClinical {
    /// The waking window of the measures.
    pub waking: ClockWindow,
    /// The rules every policy's days are counted against (default: the guideline's).
    pub rules: DayRules,
    /// The daily total before day 1 (the patients' current regimen) [mg], for the change rule.
    pub current_total_mg: f64,
}

impl Default for TrialClinical {
    /// 09:00–20:00, the guideline's rules, 20 mg/day before the trial.
    fn default() -> Self {
        TrialClinical {
            waking: ClockWindow::WAKING,
            rules: DayRules::guideline(),
            current_total_mg: 20.0,
        }
    }
}

/// Dose limits a policy is checked against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub max_dose_mg: f64,
    pub daily_max_mg: f64,
    pub dose_step_mg: f64,
}

/// What every patient run shares.
#[derive(Debug, Clone)]
pub struct TrialSetup {
    pub days: u32,
    pub reference: Reference,
    pub dose_model: DoseModel,
    pub limits: Limits,
    /// Clock times of the sampled cortisol [min after midnight], every day.
    pub sample_clock_min: Vec<f64>,
    /// Clock times of the last-day profile [min after midnight].
    pub profile_clock_min: Vec<f64>,
    pub sim: SimOptions,
    pub clinical: TrialClinical,
}

/// The trial's per-patient metrics (over t ≥ 1440 min, minute samples, as [`crate::metrics`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PatientMetrics {
    pub rmse_ug_dl: f64,
    /// Fractions of the samples within 3–25, below 3 and above 25 µg/dL.
    pub time_in_range: f64,
    pub time_below_3: f64,
    pub time_above_25: f64,
    pub min_cortisol_ug_dl: f64,
    pub max_cortisol_ug_dl: f64,
    /// Total dose over the run / days [mg].
    pub mean_daily_mg: f64,
    /// Doses above the per-dose maximum or off the dose step, plus days above the daily maximum.
    pub limit_violations: u32,
    /// Fraction of waking minutes below 3 µg/dL; of all minutes below and above the zone
    /// around the reference ([`crate::metrics::ClinicalMetrics`]).
    pub waking_time_below_3: f64,
    pub time_below_zone: f64,
    pub time_above_zone: f64,
    pub min_waking_cortisol_ug_dl: f64,
    /// Days from day 2 without any dose, and with exactly one dose.
    pub zero_dose_days: u32,
    pub once_daily_days: u32,
    /// Fewest and most doses on a day from day 2 on.
    pub min_doses_per_day: u32,
    pub max_doses_per_day: u32,
    /// Hard stops broken, summed over the days (day 1 on) of the run, against
    /// [`TrialClinical::rules`] (a formulation's days against its own rules,
    /// [`formulation_trial::count_days`]).
    pub hard_stop_violations: u32,
    /// Share of the days from day 2 on whose cortisol at 07:00 is below 3 µg/dL (the early
    /// morning a tablet on waking leaves uncovered).
    pub below_3_at_0700: f64,
    /// Cortisol at 07:00 of the last day [µg/dL].
    pub cortisol_0700_ug_dl: f64,
}

/// A dose given (> 0 mg).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GivenDose {
    /// Day from 1.
    pub day: u32,
    pub clock_min: f64,
    pub dose_mg: f64,
}

/// Cortisol at a sample clock (before a dose given at that instant), as the patient's clinic
/// assay reads it (the true serum value without one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub day: u32,
    pub clock_min: f64,
    pub cortisol_ug_dl: f64,
}

/// One patient's run under one policy.
#[derive(Debug, Clone, PartialEq)]
pub struct PatientRun {
    pub metrics: PatientMetrics,
    pub doses: Vec<GivenDose>,
    pub samples: Vec<Sample>,
    /// Cortisol on the last day at [`TrialSetup::profile_clock_min`] [µg/dL].
    pub last_day_ug_dl: Vec<f64>,
}

/// The untreated equilibrium every run of a patient starts from (computed once per patient).
pub fn untreated_state(patient: &Patient) -> Result<State> {
    Ok(equilibrium_with_input(patient, 0.0)?.state)
}

/// What the controller measures during a trial run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrialMeasure {
    /// Nothing: the controller follows its plan on its model alone.
    None,
    /// Noise-free cortisol at every sample of its grid (hourly for the presets).
    Hourly,
    /// The clinic's day curve (its clock times, assay error and limit) every so many days:
    /// on days N, 2N, … of the run.
    DayCurveEvery { days: u32 },
}

impl TrialMeasure {
    /// `none`, `hourly`, `day-curve-every N`.
    pub fn label(self) -> String {
        match self {
            TrialMeasure::None => "none".into(),
            TrialMeasure::Hourly => "hourly".into(),
            TrialMeasure::DayCurveEvery { days } => format!("day-curve-every {days}"),
        }
    }
}

/// The clinic's day curves read during a run ([`TrialMeasure::DayCurveEvery`]): the plan's
/// clock times, assay and limit, the assay error from stream `stream` of `seed` (the same
/// error sequence for every policy of a patient).
#[derive(Debug, Clone, Copy)]
pub struct RunCurves<'a> {
    pub plan: &'a DayCurvePlan,
    pub seed: u64,
    pub stream: u64,
}

/// What a controller policy knows of its patient: the patient it is designed on and what it
/// measures. Fixed regimens know nothing and need nothing.
#[derive(Debug, Clone, Copy)]
pub struct Knowledge<'a> {
    /// The patient the controller is designed on (the truth, a fit, the typical patient).
    pub design: &'a Patient,
    /// Draws of the fit's posterior the clinical design keeps its risk limit over
    /// ([`crate::control::clinical::risk`]); `None`: designed on `design` alone. The QP designs
    /// and the formulations' plans ignore them.
    pub draws: Option<&'a [Patient]>,
    pub measure: TrialMeasure,
    /// The day curves' plan and noise under [`TrialMeasure::DayCurveEvery`].
    pub curves: Option<RunCurves<'a>>,
    /// The patient's number in the trial (told to a stepped policy).
    pub patient: u64,
    /// The trial's seed: with `patient`, it draws a policy's own noise (the pump loop's
    /// sensor), the same for every thread count and shard.
    pub seed: u64,
}

/// Run `patient` under `policy` from its untreated equilibrium `x0` ([`untreated_state`]), a
/// controller designed on the patient itself and measuring it hourly (an oracle).
pub fn run_patient(
    patient: &Patient,
    x0: State,
    policy: &Policy,
    setup: &TrialSetup,
) -> Result<PatientRun> {
    let oracle = Knowledge {
        design: patient,
        draws: None,
        measure: TrialMeasure::Hourly,
        curves: None,
        patient: 1,
        seed: 1,
    };
    run_patient_knowing(patient, x0, policy, setup, oracle)
}

/// [`run_patient`] with a controller that knows what `knows` says of the patient.
pub fn run_patient_knowing(
    patient: &Patient,
    x0: State,
    policy: &Policy,
    setup: &TrialSetup,
    knows: Knowledge,
) -> Result<PatientRun> {
    // A controller is checked against its own limits, its doses against its dose step too.
    let (traj, limits, check_step) = match policy {
        Policy::Regimen(r) => (open_loop_run(patient, x0, r, setup)?, setup.limits, false),
        Policy::Mpc(settings) => {
            let traj = closed_loop_run(patient, settings, setup, x0, knows)?;
            let own = Limits {
                max_dose_mg: settings.max_dose_mg,
                daily_max_mg: settings.daily_max_mg,
                dose_step_mg: settings.dose_step_mg,
            };
            (traj, own, true)
        }
        Policy::Stepped(stepped) => (
            stepped_run(patient, x0, stepped, setup, knows)?,
            setup.limits,
            false,
        ),
        Policy::Formulation(delivery) => {
            return formulation_run(patient, x0, delivery, setup, knows);
        }
    };
    Ok(reduce(patient, &traj, setup, &limits, check_step))
}

/// A formulation's plan (designed on `knows.design` if it is a clinical plan) followed from
/// `x0`, its days counted against the formulation's own rules.
fn formulation_run(
    patient: &Patient,
    x0: State,
    delivery: &Delivery,
    setup: &TrialSetup,
    knows: Knowledge,
) -> Result<PatientRun> {
    let design_x0 = formulation_trial::design_start(patient, x0, knows.design)?;
    let plan = formulation_trial::daily_plan(delivery, knows.design, design_x0, setup)?;
    if let Delivery::PumpLoop(_) = delivery {
        let sensor = formulation_trial::loop_sensor(knows.seed, knows.patient);
        let result = formulation_trial::loop_run(
            patient,
            x0,
            knows.design,
            design_x0,
            &plan,
            sensor,
            setup,
        )?;
        let mut run = reduce(patient, &result.trajectory, setup, &setup.limits, false);
        formulation_trial::count_loop_days(&mut run, &result, setup);
        return Ok(run);
    }
    let traj = formulation_trial::plan_run(patient, x0, &plan, setup)?;
    let mut run = reduce(patient, &traj, setup, &setup.limits, false);
    formulation_trial::count_days(&mut run, &plan, setup);
    Ok(run)
}

/// A regimen from `x0` as the patient takes it (late doses, if drawn), minute samples.
fn open_loop_run(
    patient: &Patient,
    x0: State,
    r: &Regimen,
    setup: &TrialSetup,
) -> Result<Trajectory> {
    let plant = Plant {
        patient,
        dose_model: setup.dose_model,
        options: setup.sim,
    };
    let t_end = f64::from(setup.days) * DAY_MIN;
    let taken = patient.clinic.taken(&r.events(setup.days), t_end);
    simulate(&plant, PlantState::new(x0), &taken, t_end, 1.0)
}

/// The closed loop (the MPC, designed on `knows.design`, against the simulated patient) from
/// `x0`, minute samples: the one call into [`crate::closed_loop`].
fn closed_loop_run(
    patient: &Patient,
    settings: &ControllerSettings,
    setup: &TrialSetup,
    x0: State,
    knows: Knowledge,
) -> Result<Trajectory> {
    let scenario = Scenario {
        initial_state: Some(x0),
        measurement_times_min: sensor_times(knows.measure),
        ..Scenario::paper(setup.days)
    };
    let mut readings = run_readings(patient, setup, knows)?;
    // The trial measures the run itself (and reports no achieved risk over the draws).
    closed_loop_trajectory(
        patient,
        knows.design,
        settings,
        &scenario,
        &setup.reference,
        setup.sim,
        knows.draws,
        &mut readings,
    )
}

/// The clock times the sensor reads under `measure` (`None`: every sample).
fn sensor_times(measure: TrialMeasure) -> Option<Vec<f64>> {
    match measure {
        TrialMeasure::Hourly => None,
        TrialMeasure::None | TrialMeasure::DayCurveEvery { .. } => Some(vec![]),
    }
}

/// The day curves read during a run of `patient` (none unless [`TrialMeasure::DayCurveEvery`]).
fn run_readings<'a>(
    patient: &'a Patient,
    setup: &TrialSetup,
    knows: Knowledge<'a>,
) -> Result<TimedReadings<'a>> {
    let TrialMeasure::DayCurveEvery { days: every } = knows.measure else {
        return Ok(TimedReadings::none());
    };
    let Some(curves) = knows.curves else {
        return Err(HpaError::input(
            "measure",
            "day curves during the run need the clinic's day-curve plan; none was given",
        ));
    };
    if every == 0 || every > setup.days {
        return Err(HpaError::input(
            "measure",
            format!(
                "a day curve every {every} days; expected 1 to the run's {} days",
                setup.days
            ),
        ));
    }
    let mut assay = curves.plan.run_assay(curves.seed, curves.stream);
    Ok(TimedReadings {
        times_min: curves.plan.run_times_min(every, setup.days),
        // The controller needs measured values: a value below the limit is left out, as
        // `hpa next` asks.
        read: Box::new(move |t, serum| {
            let o = assay.read(patient, t, serum);
            (!o.below_loq).then_some(o.cortisol_ug_dl)
        }),
    })
}

/// A stepped policy against the simulated patient from `x0`, asked every [`STEP_POLICY_MIN`]
/// minutes, measuring what `knows.measure` says, minute samples: the closed loop's driver.
fn stepped_run(
    patient: &Patient,
    x0: State,
    stepped: &SteppedPolicy,
    setup: &TrialSetup,
    knows: Knowledge,
) -> Result<Trajectory> {
    let t_end = f64::from(setup.days) * DAY_MIN;
    let mut plant = SteppingPlant::new(patient, setup.dose_model, x0, t_end as usize + 1)?
        .with_options(setup.sim);
    let mut sensor = Sensor::new(
        STEP_POLICY_MIN,
        sensor_times(knows.measure).as_deref(),
        0.0,
        1,
    );
    let mut readings = run_readings(patient, setup, knows)?;
    let (mut measured, mut doses) = (vec![], vec![]);
    drive(
        &mut plant,
        &mut sensor,
        STEP_POLICY_MIN,
        &mut readings,
        t_end,
        false,
        |t_min, y| {
            measured.extend(y.map(|cortisol_ug_dl| Measurement {
                t_min,
                cortisol_ug_dl,
            }));
            let step = doses.len();
            let day = (t_min / DAY_MIN).floor();
            let state = StepState {
                patient: knows.patient,
                step,
                t_min,
                day: day as u32 + 1,
                clock_min: t_min - day * DAY_MIN,
                measured: &measured,
                doses: &doses,
            };
            let dose_mg = stepped.0.dose_mg(&state).map_err(|why| {
                HpaError::input(format!("stepped policy at {}", state.label()), why)
            })?;
            check_dose_mg(
                &format!("stepped policy's dose at {}", state.label()),
                dose_mg,
            )?;
            doses.push(DoseEvent { t_min, dose_mg });
            Ok((dose_mg, t_min + STEP_POLICY_MIN))
        },
    )?;
    Ok(plant.finish())
}

/// Metrics, doses, samples and last-day profile of a minute-sampled run, its doses checked
/// against `limits` (`check_step`: count doses off the dose step as violations, for the MPC,
/// whose doses are quantized to it).
fn reduce(
    patient: &Patient,
    traj: &Trajectory,
    setup: &TrialSetup,
    limits: &Limits,
    check_step: bool,
) -> PatientRun {
    let days = setup.days;
    let t_end = f64::from(days) * DAY_MIN;
    let doses: Vec<GivenDose> = traj
        .t_min
        .iter()
        .zip(&traj.dose_mg)
        .filter(|&(&t, &d)| d > 0.0 && t < t_end)
        .map(|(&t, &d)| GivenDose {
            day: (t / DAY_MIN) as u32 + 1,
            clock_min: t % DAY_MIN,
            dose_mg: d,
        })
        .collect();
    // The tracking measures in the clinical measures' pass, against the zone's reference: from
    // day 2 when the record reaches past day 1, which every run's record does, to its end.
    debug_assert_eq!(traj.t_min.last(), Some(&t_end));
    let zone = Zone::new(setup.reference.clone(), setup.clinical.waking);
    let (cm, sums) = clinical_and_tracking(traj, &zone, days);
    let at = |t: f64| (t.round() as usize).min(traj.t_min.len() - 1);
    let nf = sums.samples.max(1) as f64;
    let pre_dose = |i: usize| {
        let c = traj.x[i][CORTISOL];
        match setup.dose_model {
            DoseModel::Bolus => patient.cortisol_before_bolus(c, traj.dose_mg[i]),
            DoseModel::Oral => c,
        }
    };
    let mut samples = Vec::with_capacity(setup.sample_clock_min.len() * days as usize);
    for day in 0..days {
        for &clock in &setup.sample_clock_min {
            let i = at(f64::from(day) * DAY_MIN + clock);
            samples.push(Sample {
                day: day + 1,
                clock_min: clock,
                cortisol_ug_dl: patient.clinic.read_ug_dl(pre_dose(i)),
            });
        }
    }
    let last = f64::from(days - 1) * DAY_MIN;
    let last_day_ug_dl = setup
        .profile_clock_min
        .iter()
        .map(|&c| traj.x[at(last + c)][CORTISOL])
        .collect();
    let total: f64 = doses.iter().map(|d| d.dose_mg).sum();
    let (fewest, most) = cm.doses_per_day_range();
    PatientRun {
        metrics: PatientMetrics {
            rmse_ug_dl: (sums.squared_error / nf).sqrt(),
            time_in_range: sums.in_range as f64 / nf,
            time_below_3: sums.below_range as f64 / nf,
            time_above_25: sums.above_range() as f64 / nf,
            min_cortisol_ug_dl: sums.min_ug_dl,
            max_cortisol_ug_dl: sums.max_ug_dl,
            mean_daily_mg: total / f64::from(days),
            limit_violations: violations(&doses, days, limits, check_step),
            waking_time_below_3: cm.waking_time_below_3,
            time_below_zone: cm.time_below_zone,
            time_above_zone: cm.time_above_zone,
            min_waking_cortisol_ug_dl: cm.min_waking_cortisol_ug_dl,
            zero_dose_days: cm.zero_dose_days() as u32,
            once_daily_days: cm.once_daily_days() as u32,
            min_doses_per_day: fewest as u32,
            max_doses_per_day: most as u32,
            hard_stop_violations: hard_stop_violations(&doses, days, &setup.clinical),
            below_3_at_0700: below_3_at(traj, days, MORNING_CLOCK_MIN),
            cortisol_0700_ug_dl: traj.x[at(last + MORNING_CLOCK_MIN)][CORTISOL],
        },
        doses,
        samples,
        last_day_ug_dl,
    }
}

/// The clock time of the morning measure, 07:00 [min after midnight].
pub const MORNING_CLOCK_MIN: f64 = 420.0;

/// Share of the days from day 2 on (day 1 if the run is one day) whose cortisol at `clock_min`
/// is below 3 µg/dL (minute samples).
fn below_3_at(traj: &Trajectory, days: u32, clock_min: f64) -> f64 {
    let first = u32::from(days > 1);
    let low = (first..days)
        .filter(|&d| {
            let i = (f64::from(d) * DAY_MIN + clock_min).round() as usize;
            traj.x[i.min(traj.x.len() - 1)][CORTISOL] < NORMAL_RANGE_UG_DL.0
        })
        .count();
    low as f64 / f64::from(days - first)
}

/// Hard stops broken, summed over the days: each day's doses against `c.rules`, the change rule
/// from the day before (day 1: from `c.current_total_mg`).
pub fn hard_stop_violations(doses: &[GivenDose], days: u32, c: &TrialClinical) -> u32 {
    let mut previous = c.current_total_mg;
    let mut n = 0;
    for day in 1..=days {
        let of_day: Vec<(f64, f64)> = doses
            .iter()
            .filter(|d| d.day == day)
            .map(|d| (d.clock_min, d.dose_mg))
            .collect();
        n += c.rules.broken(&of_day, Some(previous)).len() as u32;
        previous = of_day.iter().map(|d| d.1).sum();
    }
    n
}

/// Doses above the maximum (or off the dose step, if `check_step`), plus days whose total exceeds
/// the daily maximum.
pub fn violations(doses: &[GivenDose], days: u32, l: &Limits, check_step: bool) -> u32 {
    let tol = 1e-9;
    let mut n = 0;
    let mut daily = vec![0.0; days as usize];
    for d in doses {
        let steps = d.dose_mg / l.dose_step_mg;
        let off_step = check_step && (steps - steps.round()).abs() > tol * steps.max(1.0);
        if d.dose_mg > l.max_dose_mg + tol || off_step {
            n += 1;
        }
        daily[(d.day - 1) as usize] += d.dose_mg;
    }
    n + daily.iter().filter(|&&t| t > l.daily_max_mg + tol).count() as u32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::patient::Preset;

    fn setup(days: u32) -> TrialSetup {
        TrialSetup {
            days,
            reference: Reference::constant(10.0).unwrap(),
            dose_model: DoseModel::Bolus,
            limits: Limits {
                max_dose_mg: 15.0,
                daily_max_mg: 30.0,
                dose_step_mg: 5.0,
            },
            sample_clock_min: vec![480.0, 600.0],
            profile_clock_min: vec![0.0, 720.0],
            sim: SimOptions::default(),
            clinical: TrialClinical::default(),
        }
    }

    #[test]
    fn regimen_run_matches_the_shared_metrics_and_samples_before_doses() {
        // Linear kinetics: a 12 mg bolus raises cortisol by 12 × kappa = 30 µg/dL at once.
        let p = Patient::preset(Preset::PrimaryHc)
            .with_kinetics(crate::kinetics::Kinetics::Linear)
            .unwrap();
        let s = setup(3);
        let x0 = untreated_state(&p).unwrap();
        let run = run_patient(&p, x0, &Policy::Regimen(Regimen::hc20()), &s).unwrap();
        let traj = open_loop_run(&p, x0, &Regimen::hc20(), &s).unwrap();
        let reference = vec![10.0; traj.t_min.len()];
        let m = crate::metrics::metrics(&traj, &reference);
        assert!((run.metrics.rmse_ug_dl - m.rmse_ug_dl).abs() < 1e-12);
        assert!((run.metrics.time_in_range - m.time_in_range).abs() < 1e-12);
        let below = run.metrics.time_below_3 + run.metrics.time_above_25;
        assert!((run.metrics.time_in_range + below - 1.0).abs() < 1e-12);
        assert_eq!(run.metrics.mean_daily_mg, 20.0);
        assert_eq!(run.doses.len(), 9);
        // A regimen is not checked against the MPC's dose step; 12 mg ≤ 15, 20 mg/day ≤ 30.
        assert_eq!(run.metrics.limit_violations, 0);
        let doses: Vec<GivenDose> = run.doses.clone();
        // 12, 4 and 4 mg are off a 5-mg step: 9 in 3 days.
        assert_eq!(violations(&doses, 3, &s.limits, true), 9);
        // The 08:00 sample is the pre-dose value: the left limit of the trajectory.
        let pre = traj.x[1440 + 479][CORTISOL];
        let s8 = run.samples[2].cortisol_ug_dl;
        assert_eq!((run.samples[2].day, run.samples[2].clock_min), (2, 480.0));
        assert!((s8 - pre).abs() < 0.01 * pre, "{s8} vs {pre}");
        assert!(traj.x[1440 + 480][CORTISOL] - s8 > 29.0);
    }

    #[test]
    fn the_trial_tolerance_keeps_doses_and_costs_under_1e_4_of_each_metric_against_rtol_1e_10() {
        use crate::population::Population;
        for dm in [DoseModel::Bolus, DoseModel::Oral] {
            let pop = Population::builtin("primary-hc", dm).unwrap();
            let mut loose = setup(3);
            loose.dose_model = dm;
            loose.sim = trial_sim_options();
            let tight = TrialSetup {
                sim: SimOptions::default(),
                ..loose.clone()
            };
            let mut mpc = ControllerSettings::recommended();
            mpc.dose_model = dm;
            for policy in [Policy::Regimen(Regimen::hc20()), Policy::Mpc(Box::new(mpc))] {
                for i in 1..=4 {
                    let (p, _) = pop.draw(5, i).unwrap();
                    let x0 = untreated_state(&p).unwrap();
                    let a = run_patient(&p, x0, &policy, &loose).unwrap();
                    let b = run_patient(&p, x0, &policy, &tight).unwrap();
                    assert_eq!(a.doses, b.doses, "{dm:?} patient {i}");
                    let (ma, mb) = (a.metrics, b.metrics);
                    // Shares of minutes within 1e-4 (no minute changes side: one is 3.5e-4 of
                    // the measured two days), concentrations within 1e-4 of their size
                    // [µg/dL]. A guard against a gross loosening (rtol 1e-2 fails it);
                    // docs/trial.md has the 200-patient study.
                    for (x, y) in [
                        (ma.time_in_range, mb.time_in_range),
                        (ma.time_below_3, mb.time_below_3),
                        (ma.time_above_25, mb.time_above_25),
                        (ma.waking_time_below_3, mb.waking_time_below_3),
                        (ma.time_below_zone, mb.time_below_zone),
                        (ma.time_above_zone, mb.time_above_zone),
                    ] {
                        assert!((x - y).abs() < 1e-4, "{dm:?} patient {i}: {x} vs {y}");
                    }
                    for (x, y) in [
                        (ma.rmse_ug_dl, mb.rmse_ug_dl),
                        (ma.min_cortisol_ug_dl, mb.min_cortisol_ug_dl),
                        (ma.max_cortisol_ug_dl, mb.max_cortisol_ug_dl),
                    ] {
                        let bound = 1e-4 * y.abs().max(1.0);
                        assert!((x - y).abs() < bound, "{dm:?} patient {i}: {x} vs {y}");
                    }
                }
            }
        }
    }

    const REFERENCE_UG_DL: f64 = 6.0;

    /// The mean daily dose of `truth` under `policy` designed on `design`, measuring `measure`.
    fn daily_mg(truth: &Patient, design: &Patient, policy: &Policy, measure: TrialMeasure) -> f64 {
        let s = TrialSetup {
            reference: Reference::constant(REFERENCE_UG_DL).unwrap(),
            ..setup(6)
        };
        let plan = DayCurvePlan::clinic_default();
        let knows = Knowledge {
            design,
            draws: None,
            measure,
            curves: Some(RunCurves {
                plan: &plan,
                seed: 3,
                stream: 1,
            }),
            patient: 1,
            seed: 3,
        };
        let x0 = untreated_state(truth).unwrap();
        let run = run_patient_knowing(truth, x0, policy, &s, knows).unwrap();
        let again = run_patient_knowing(truth, x0, policy, &s, knows).unwrap();
        assert_eq!(run, again, "deterministic");
        run.metrics.mean_daily_mg
    }

    #[test]
    fn day_curves_during_the_run_move_a_wrong_model_s_doses_toward_the_truth_s() {
        let truth = Patient::preset(Preset::PrimaryHc);
        let clearance = |p: &Patient| {
            p.specs()
                .iter()
                .find(|s| s.name == "cl_free")
                .unwrap()
                .value
        };
        let cl = clearance(&truth);
        let clinical = Policy::clinical(DoseModel::Bolus, Regimen::hc20());
        let recommended = Policy::Mpc(Box::new(ControllerSettings::recommended()));
        // A model clearing faster than the patient believes cortisol lower than it is and gives
        // too much (the clinical design: 25 mg/day against the truth's 17.5); one clearing
        // slower gives too little (recommended: 10 mg/day against 15).
        for (name, policy, factor) in [
            ("clinical", &clinical, 1.3),
            ("recommended", &recommended, 0.7),
        ] {
            let oracle = daily_mg(&truth, &truth, policy, TrialMeasure::None);
            let mut wrong = truth.clone();
            wrong.set_param("cl_free", cl * factor).unwrap();
            let blind = daily_mg(&truth, &wrong, policy, TrialMeasure::None);
            let every =
                |days| daily_mg(&truth, &wrong, policy, TrialMeasure::DayCurveEvery { days });
            let (daily, third) = (every(1), every(3));
            let why = format!(
                "{name}, cl_free × {factor}: truth {oracle}, blind {blind}, a day curve every day \
                 {daily}, every 3rd day {third} mg/day"
            );
            let toward = (oracle - blind).signum();
            assert!((oracle - blind).abs() > 2.0, "{why}");
            // Toward the truth's dose, measuring every day further than every third day.
            assert!(toward * (daily - blind) > 1.0, "{why}");
            assert!(toward * (third - blind) > 0.0, "{why}");
            assert!(toward * (daily - third) > 0.0, "{why}");
        }
    }

    /// hc20 as a stepped policy: 12/4/4 mg at 08:00/14:00/20:00, `bad` at 08:00 of day 2
    /// instead, recording what it was told.
    struct Hc20 {
        bad: Option<f64>,
        seen: std::sync::Mutex<Vec<(usize, usize, usize)>>,
    }

    impl StepPolicy for Hc20 {
        fn dose_mg(&self, s: &StepState) -> std::result::Result<f64, String> {
            self.seen
                .lock()
                .unwrap()
                .push((s.step, s.measured.len(), s.doses.len()));
            assert_eq!(s.t_min, s.step as f64 * STEP_POLICY_MIN);
            assert_eq!(f64::from(s.day - 1) * DAY_MIN + s.clock_min, s.t_min);
            if s.day == 2
                && s.clock_min == 480.0
                && let Some(b) = self.bad
            {
                return if b.is_nan() {
                    Err("no idea".into())
                } else {
                    Ok(b)
                };
            }
            Ok(match s.clock_min {
                480.0 => 12.0,
                840.0 | 1200.0 => 4.0,
                _ => 0.0,
            })
        }
    }

    #[test]
    fn a_stepped_policy_is_run_by_the_same_plant_and_its_bad_doses_are_refused_naming_the_step() {
        let p = Patient::preset(Preset::PrimaryHc);
        let x0 = untreated_state(&p).unwrap();
        let s = setup(3);
        let stepped = |bad| {
            std::sync::Arc::new(Hc20 {
                bad,
                seen: Default::default(),
            })
        };
        let ours = stepped(None);
        let knows = |measure| Knowledge {
            design: &p,
            draws: None,
            measure,
            curves: None,
            patient: 7,
            seed: 1,
        };
        let policy = Policy::Stepped(SteppedPolicy(ours.clone()));
        let run = run_patient_knowing(&p, x0, &policy, &s, knows(TrialMeasure::Hourly)).unwrap();
        let fixed = run_patient(&p, x0, &Policy::Regimen(Regimen::hc20()), &s).unwrap();
        assert_eq!(run.doses, fixed.doses);
        let (a, b) = (run.metrics, fixed.metrics);
        for (x, y) in [
            (a.rmse_ug_dl, b.rmse_ug_dl),
            (a.min_cortisol_ug_dl, b.min_cortisol_ug_dl),
            (a.max_cortisol_ug_dl, b.max_cortisol_ug_dl),
            (a.time_in_range, b.time_in_range),
        ] {
            assert!((x - y).abs() <= 1e-6 * y.abs().max(1.0), "{x} vs {y}");
        }
        for (x, y) in run.samples.iter().zip(&fixed.samples) {
            assert!((x.cortisol_ug_dl / y.cortisol_ug_dl - 1.0).abs() < 1e-6);
        }
        // Asked every hour, told every measurement so far (hourly: one a step) and its doses.
        let seen = ours.seen.lock().unwrap().clone();
        assert_eq!(seen.len(), 3 * 24);
        assert!(
            seen.iter().all(|&(k, m, d)| m == k + 1 && d == k),
            "{seen:?}"
        );
        let blind = stepped(None);
        run_patient_knowing(
            &p,
            x0,
            &Policy::Stepped(SteppedPolicy(blind.clone())),
            &s,
            knows(TrialMeasure::None),
        )
        .unwrap();
        assert!(blind.seen.lock().unwrap().iter().all(|&(_, m, _)| m == 0));
        for (bad, want) in [
            (
                -1.0,
                "stepped policy's dose at step 32 (day 2, 08:00): dose -1 mg; expected a number of mg in [0, 500]",
            ),
            (
                f64::INFINITY,
                "stepped policy's dose at step 32 (day 2, 08:00): dose inf mg",
            ),
            (
                f64::NAN,
                "stepped policy at step 32 (day 2, 08:00): no idea",
            ),
        ] {
            let policy = Policy::Stepped(SteppedPolicy(stepped(Some(bad))));
            let e =
                run_patient_knowing(&p, x0, &policy, &s, knows(TrialMeasure::None)).unwrap_err();
            assert!(e.to_string().contains(want), "{e}");
        }
    }

    #[test]
    fn a_day_curve_interval_outside_the_run_or_without_a_plan_is_refused() {
        let p = Patient::preset(Preset::PrimaryHc);
        let x0 = untreated_state(&p).unwrap();
        let plan = DayCurvePlan::clinic_default();
        let policy = Policy::clinical(DoseModel::Bolus, Regimen::hc20());
        let curves = Some(RunCurves {
            plan: &plan,
            seed: 1,
            stream: 1,
        });
        for (days, curves, want) in [
            (0, curves, "every 0 days; expected 1 to the run's 6 days"),
            (7, curves, "every 7 days; expected 1 to the run's 6 days"),
            (2, None, "need the clinic's day-curve plan"),
        ] {
            let knows = Knowledge {
                design: &p,
                draws: None,
                measure: TrialMeasure::DayCurveEvery { days },
                curves,
                patient: 1,
                seed: 1,
            };
            let e = run_patient_knowing(&p, x0, &policy, &setup(6), knows).unwrap_err();
            assert!(e.to_string().contains(want), "{e}");
        }
    }

    #[test]
    fn run_curves_are_on_days_n_2n_and_so_on_at_the_plan_s_clock() {
        let plan = DayCurvePlan {
            clock_min: vec![600.0, 480.0],
            ..DayCurvePlan::clinic_default()
        };
        assert_eq!(
            plan.run_times_min(2, 5),
            vec![
                1440.0 + 480.0,
                1440.0 + 600.0,
                3.0 * 1440.0 + 480.0,
                3.0 * 1440.0 + 600.0
            ]
        );
        assert_eq!(
            plan.run_times_min(6, 6),
            vec![5.0 * 1440.0 + 480.0, 5.0 * 1440.0 + 600.0]
        );
    }

    #[test]
    fn violations_count_doses_steps_and_days() {
        let l = Limits {
            max_dose_mg: 10.0,
            daily_max_mg: 20.0,
            dose_step_mg: 2.5,
        };
        let d = |day, dose_mg| GivenDose {
            day,
            clock_min: 0.0,
            dose_mg,
        };
        assert_eq!(
            violations(&[d(1, 10.0), d(1, 7.5), d(2, 2.5)], 2, &l, true),
            0
        );
        assert_eq!(violations(&[d(1, 12.5), d(1, 3.0)], 2, &l, true), 2);
        assert_eq!(violations(&[d(1, 12.5), d(1, 3.0)], 2, &l, false), 1);
        assert_eq!(
            violations(&[d(2, 10.0), d(2, 10.0), d(2, 2.5)], 2, &l, true),
            1
        );
    }
}
