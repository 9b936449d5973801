//! The closed loop of the virtual assistant: the simulated patient (a [`SteppingPlant`]) read by
//! a [`Sensor`] and dosed by the [`Controller`].
//!
//! At each step t (t_k = k·Ts; the clinical design also steps at its dosing times between
//! samples): the sensor measures cortisol before any dose at t (if t is a measurement time of
//! the Ts grid; with optional seeded assay noise), the controller steps (measurement update,
//! decision at a dosing time), and the plant takes the dose and is integrated to the next step,
//! recording every minute. See [`crate::control::controller`] for the timing and the safety
//! guard.

use crate::control::clinical::risk::{LowRisk, allowed_low_draws, low_risk_on_draws};
use crate::control::controller::Controller;
pub use crate::control::controller::{DoseDecision, Estimate, Measurement, SolverStats};
use crate::control::events::Event;
use crate::control::reference::Reference;
pub use crate::control::settings::MAX_DAYS;
use crate::control::settings::{ControllerSettings, Scenario};
use crate::control::zone::{ClockWindow, Zone};
use crate::design::equilibrium::equilibrium_with_input;
pub use crate::design::feasibility::highest_sustainable_cortisol;
use crate::dosing::DoseEvent;
use crate::error::Result;
use crate::metrics::{ClinicalMetrics, Metrics, clinical_metrics, metrics};
use crate::patient::Patient;
use crate::plant::sensor::Sensor;
use crate::plant::simulate::{SimOptions, Trajectory};
use crate::plant::stepping::SteppingPlant;

/// The record of one closed-loop run: what every output (CSV, JSON, plots, web) reads.
#[derive(Debug, Clone)]
pub struct ClosedLoopResult {
    /// 1-minute samples; `dose_mg` = dose given at that minute.
    pub trajectory: Trajectory,
    /// Reference at each trajectory sample [µg/dL].
    pub reference_ug_dl: Vec<f64>,
    /// One per dosing opportunity.
    pub decisions: Vec<DoseDecision>,
    /// Dose given per calendar day [mg], day 1 first.
    pub daily_totals_mg: Vec<f64>,
    /// False if the reference cannot be sustained under the limits (see `events`).
    pub feasible: bool,
    /// What the run must report, in order (design first, then by decision).
    pub events: Vec<Event>,
    pub solver: SolverStats,
    /// Tracking metrics from t ≥ 1440 min.
    pub metrics: Metrics,
    /// Clinical outcome measures from t ≥ 1440 min, against the zone around the reference in
    /// the waking window (the clinical design's own, the default 09:00–20:00 otherwise).
    pub clinical: ClinicalMetrics,
    /// With posterior draws (clinical design): the run's doses on the planning draws.
    pub posterior_risk: Option<LowRisk>,
    /// The clinical design's current regimen: its dosing slots [min after midnight] and the
    /// dose at each [mg] (where the draws' risk is measured from; `None` for the QP presets).
    pub current_on_slots: Option<(Vec<f64>, Vec<f64>)>,
    /// Highest daily-mean cortisol sustainable under the limits [µg/dL] (see
    /// [`highest_sustainable_cortisol`]).
    pub highest_sustainable_ug_dl: f64,
    /// The most the limits let be given per day [mg] (see
    /// [`ControllerSettings::deliverable_daily_mg`]).
    pub deliverable_daily_mg: f64,
    /// Measurements used by the filter.
    pub measurements: Vec<Measurement>,
    /// The filter's estimate at every sample (after any measurement update).
    pub estimates: Vec<Estimate>,
    /// Operating point of the design model `[CRH, ACTH, cortisol]`.
    pub operating_point: [f64; 3],
    /// The controller that ran.
    pub settings: ControllerSettings,
    /// What it ran against.
    pub scenario: Scenario,
}

impl ClosedLoopResult {
    /// The events as text, for summaries.
    pub fn notes(&self) -> Vec<String> {
        self.events.iter().map(|e| e.to_string()).collect()
    }

    /// The run's doses on posterior `draws` not used in planning (the clinical design's check
    /// of its risk limit on fresh draws): the share with waking cortisol below 3 µg/dL from
    /// day 2 on, each draw from its own state on the current regimen. `None` for the QP
    /// presets.
    pub fn risk_on_draws(&self, draws: &[Patient]) -> Option<Result<LowRisk>> {
        let (slots, current) = self.current_on_slots.as_ref()?;
        let t_end = f64::from(self.scenario.days) * crate::model::circadian::DAY_MIN;
        Some(draws_risk(
            draws,
            &self.settings,
            slots,
            current,
            &self.decisions,
            t_end,
        ))
    }

    /// The doses the run gave (zero decisions left out), to replay its schedule on another
    /// patient with the open-loop simulator.
    pub fn dose_events(&self) -> Vec<DoseEvent> {
        self.decisions
            .iter()
            .filter(|d| d.dose_mg > 0.0)
            .map(|d| DoseEvent {
                t_min: d.t_min,
                dose_mg: d.dose_mg,
            })
            .collect()
    }
}

/// The waking window of a run's clinical measures: the clinical design's, else the default.
pub fn waking_window(settings: &ControllerSettings) -> ClockWindow {
    settings
        .clinical
        .as_ref()
        .map_or(ClockWindow::WAKING, |c| c.waking)
}

/// Run the closed loop of `scenario` under the controller `settings`.
pub fn run_closed_loop(
    patient: &Patient,
    settings: &ControllerSettings,
    scenario: &Scenario,
    reference: &Reference,
) -> Result<ClosedLoopResult> {
    run_closed_loop_with(
        patient,
        settings,
        scenario,
        reference,
        SimOptions::default(),
    )
}

/// [`run_closed_loop`] with the plant integrated at `sim` (an in-silico trial's looser
/// tolerance; see `crate::trial`).
pub fn run_closed_loop_with(
    patient: &Patient,
    settings: &ControllerSettings,
    scenario: &Scenario,
    reference: &Reference,
    sim: SimOptions,
) -> Result<ClosedLoopResult> {
    run_closed_loop_on_draws(patient, settings, scenario, reference, sim, None)
}

/// [`run_closed_loop_with`] for the clinical design planning over posterior `draws` (its risk
/// limit); the result's `posterior_risk` is the run's doses on those draws, each from its own
/// state on the current regimen.
pub fn run_closed_loop_on_draws(
    patient: &Patient,
    settings: &ControllerSettings,
    scenario: &Scenario,
    reference: &Reference,
    sim: SimOptions,
    draws: Option<&[Patient]>,
) -> Result<ClosedLoopResult> {
    run_closed_loop_designed(patient, patient, settings, scenario, reference, sim, draws)
}

/// [`run_closed_loop_on_draws`] with the controller designed on `design` (what it knows of the
/// patient: a fit, the population's typical patient) while the plant is `patient`; the
/// scenario's default start is `patient`'s untreated equilibrium.
pub fn run_closed_loop_designed(
    patient: &Patient,
    design: &Patient,
    settings: &ControllerSettings,
    scenario: &Scenario,
    reference: &Reference,
    sim: SimOptions,
    draws: Option<&[Patient]>,
) -> Result<ClosedLoopResult> {
    let none = &mut TimedReadings::none();
    run_closed_loop_reading(
        patient, design, settings, scenario, reference, sim, draws, none,
    )
}

/// Cortisol read at set times of a run beside the scenario's sensor (a clinic's day curves
/// during a trial): the times [min from 00:00 of day 1, whole minutes, increasing] and what is
/// reported at each of them for the true serum value [µg/dL] (`None`: nothing the controller
/// can use, such as a value below the assay's limit, which `hpa next` refuses too).
///
/// A reading at a step's time is given to that step, before its dose. A reading between two
/// steps (a controller on the Ts grid, a time off it) is given to the next step, as the lab's
/// result arrives after the sample; the clinical design, which steps at any minute, steps at
/// each reading's time. Several readings given to one step are averaged, as `hpa next` averages
/// the measurements of one sample.
pub struct TimedReadings<'a> {
    pub times_min: Vec<f64>,
    pub read: Box<dyn FnMut(f64, f64) -> Option<f64> + 'a>,
}

impl TimedReadings<'_> {
    /// No reading.
    pub fn none() -> Self {
        TimedReadings {
            times_min: vec![],
            read: Box::new(|_, _| None),
        }
    }
}

/// The loop every closed-loop run goes through: at each step time t (from 0 up to `t_end`),
/// the cortisol measured at t (the sensor's on the `ts_min` grid, the readings given to t),
/// then `policy(t, measured)` gives the dose at t and the time it wants its next step; the
/// plant takes the dose and is integrated to that time (or to the next reading's, when
/// `any_minute`). Returns the measurements given to the policy.
pub(crate) fn drive(
    plant: &mut SteppingPlant,
    sensor: &mut Sensor,
    ts_min: f64,
    readings: &mut TimedReadings,
    t_end: f64,
    any_minute: bool,
    mut policy: impl FnMut(f64, Option<f64>) -> Result<(f64, f64)>,
) -> Result<Vec<Measurement>> {
    let mut measurements = vec![];
    let (mut next_reading, mut held) = (0usize, (0.0, 0usize));
    fn hold(held: &mut (f64, usize), y: Option<f64>) {
        if let Some(y) = y {
            *held = (held.0 + y, held.1 + 1);
        }
    }
    let mut t_min = 0.0;
    while t_min < t_end {
        let mut given = std::mem::take(&mut held);
        // The sensor reads the Ts grid only (the clinical design's dosing times may lie between).
        if (t_min / ts_min).fract() == 0.0 {
            hold(&mut given, sensor.measure(t_min, plant.cortisol_ug_dl()));
        }
        while let Some(&tr) = readings.times_min.get(next_reading)
            && tr <= t_min
        {
            hold(&mut given, (readings.read)(tr, plant.cortisol_ug_dl()));
            next_reading += 1;
        }
        let y = (given.1 > 0).then(|| given.0 / given.1 as f64);
        measurements.extend(y.map(|cortisol_ug_dl| Measurement {
            t_min,
            cortisol_ug_dl,
        }));
        let (dose_mg, wanted_t_min) = policy(t_min, y)?;
        let mut t_next = wanted_t_min.min(t_end);
        if any_minute && let Some(&tr) = readings.times_min.get(next_reading) {
            t_next = t_next.min(tr);
        }
        let mut dose_mg = dose_mg;
        while let Some(&tr) = readings.times_min.get(next_reading)
            && tr < t_next
        {
            plant.step(dose_mg, tr)?;
            dose_mg = 0.0;
            hold(&mut held, (readings.read)(tr, plant.cortisol_ug_dl()));
            next_reading += 1;
        }
        plant.step(dose_mg, t_next)?;
        t_min = t_next;
    }
    Ok(measurements)
}

/// What a closed-loop run leaves before it is summarised: the controller after its last step,
/// its design's feasibility, and the records of the run.
struct LoopRun {
    ctl: Controller,
    feas: crate::design::feasibility::Feasibility,
    trajectory: Trajectory,
    decisions: Vec<DoseDecision>,
    estimates: Vec<Estimate>,
    events: Vec<Event>,
    measurements: Vec<Measurement>,
    /// End of the run [min].
    t_end_min: f64,
}

/// The run itself: the controller designed on `design`, planning over `draws` if given, steps
/// the plant `patient` over the scenario, reading the sensor and `readings`.
#[allow(clippy::too_many_arguments)]
fn run_loop(
    patient: &Patient,
    design: &Patient,
    settings: &ControllerSettings,
    scenario: &Scenario,
    reference: &Reference,
    sim: SimOptions,
    draws: Option<&[Patient]>,
    readings: &mut TimedReadings,
) -> Result<LoopRun> {
    settings.validate()?;
    scenario.validate(settings.ts_min)?;
    let (mut ctl, feas) =
        Controller::with_draws(design, settings.clone(), reference.clone(), draws)?;
    let ts = settings.ts_min;
    let n_steps = scenario.days as usize * settings.samples_per_day();
    let t_end = n_steps as f64 * ts;
    let x0 = match scenario.initial_state {
        Some(x) => x,
        None => equilibrium_with_input(patient, 0.0)?.state,
    };
    let mut plant =
        SteppingPlant::new(patient, settings.dose_model, x0, n_steps * ts as usize + 1)?
            .with_options(sim);
    let s = scenario;
    let mut sensor = Sensor::new(
        ts,
        s.measurement_times_min.as_deref(),
        s.assay_noise_sd_ug_dl,
        s.noise_seed,
    );
    let (mut decisions, mut estimates) = (vec![], vec![]);
    let mut events = Event::of_design(&feas, settings);
    let any_minute = ctl.steps_at_any_minute();
    let measurements = drive(
        &mut plant,
        &mut sensor,
        ts,
        readings,
        t_end,
        any_minute,
        |t_min, y| {
            let step = ctl.step(t_min, y)?;
            estimates.push(step.estimate);
            decisions.extend(step.decision);
            events.extend(step.events);
            Ok((step.dose_mg, ctl.next_t_min()))
        },
    )?;
    Ok(LoopRun {
        ctl,
        feas,
        trajectory: plant.finish(),
        decisions,
        estimates,
        events,
        measurements,
        t_end_min: t_end,
    })
}

/// The minute-sampled trajectory of [`run_closed_loop_reading`] alone, without the summary a
/// caller that measures the run itself (a trial) does not read.
#[allow(clippy::too_many_arguments)]
pub fn closed_loop_trajectory(
    patient: &Patient,
    design: &Patient,
    settings: &ControllerSettings,
    scenario: &Scenario,
    reference: &Reference,
    sim: SimOptions,
    draws: Option<&[Patient]>,
    readings: &mut TimedReadings,
) -> Result<Trajectory> {
    let run = run_loop(
        patient, design, settings, scenario, reference, sim, draws, readings,
    )?;
    Ok(run.trajectory)
}

/// [`run_closed_loop_designed`] with `readings` given to the controller beside the scenario's
/// sensor.
#[allow(clippy::too_many_arguments)]
pub fn run_closed_loop_reading(
    patient: &Patient,
    design: &Patient,
    settings: &ControllerSettings,
    scenario: &Scenario,
    reference: &Reference,
    sim: SimOptions,
    draws: Option<&[Patient]>,
    readings: &mut TimedReadings,
) -> Result<ClosedLoopResult> {
    let LoopRun {
        ctl,
        feas,
        trajectory,
        decisions,
        estimates,
        mut events,
        measurements,
        t_end_min: t_end,
    } = run_loop(
        patient, design, settings, scenario, reference, sim, draws, readings,
    )?;
    let totals = ctl.daily_totals_mg();
    let continuous: Vec<(u32, f64)> = decisions.iter().map(|d| (d.day, d.continuous_mg)).collect();
    events.extend(Event::no_dose_days(totals, &continuous, &feas, settings));
    events.extend(Event::outside_guideline(totals));
    let reference_ug_dl: Vec<f64> = trajectory
        .t_min
        .iter()
        .map(|&t| reference.value(t))
        .collect();
    let zone = Zone::new(reference.clone(), waking_window(settings));
    let current_on_slots = ctl.clinical().map(|c| {
        let (slots, current) = c.current_regimen();
        (slots.to_vec(), current.to_vec())
    });
    let posterior_risk = match (ctl.clinical(), draws) {
        (Some(c), Some(d)) => {
            let (slots, current) = c.current_regimen();
            let risk = draws_risk(d, settings, slots, current, &decisions, t_end)?;
            let allowed = allowed_low_draws(
                risk.draws,
                settings.clinical.as_ref().map_or(0.0, |c| c.max_low_risk),
            );
            events.push(Event::PosteriorRisk {
                low_draws: risk.low,
                draws: risk.draws,
                limit: settings.clinical.as_ref().map_or(0.0, |c| c.max_low_risk),
                met: allowed.is_some_and(|a| risk.low <= a),
            });
            Some(risk)
        }
        _ => None,
    };
    Ok(ClosedLoopResult {
        clinical: clinical_metrics(&trajectory, &zone, scenario.days),
        posterior_risk,
        current_on_slots,
        metrics: metrics(&trajectory, &reference_ug_dl),
        trajectory,
        reference_ug_dl,
        decisions,
        daily_totals_mg: ctl.daily_totals_mg().to_vec(),
        feasible: feas.feasible,
        events,
        solver: ctl.stats().clone(),
        highest_sustainable_ug_dl: feas.highest_sustainable_ug_dl,
        deliverable_daily_mg: feas.deliverable_daily_mg,
        measurements,
        estimates,
        operating_point: ctl.operating_point(),
        settings: settings.clone(),
        scenario: scenario.clone(),
    })
}

/// Integration of the achieved-risk check on the planning draws: rtol 1e-8 (a share of draws
/// below a threshold; a tighter solve changes no draw's side in the tests).
const RISK_CHECK_RTOL: f64 = 1e-8;

/// The run's doses on posterior `draws`, each from its own state after two days of the current
/// regimen (`current` on `slots`).
fn draws_risk(
    draws: &[Patient],
    settings: &ControllerSettings,
    slots: &[f64],
    current: &[f64],
    decisions: &[DoseDecision],
    t_end: f64,
) -> Result<LowRisk> {
    let doses: Vec<DoseEvent> = decisions
        .iter()
        .filter(|d| d.dose_mg > 0.0)
        .map(|d| DoseEvent {
            t_min: d.t_min,
            dose_mg: d.dose_mg,
        })
        .collect();
    let options = SimOptions {
        rtol: RISK_CHECK_RTOL,
        ..SimOptions::default()
    };
    let start = |p: &Patient| {
        crate::control::clinical::predict::Model {
            patient: p.clone(),
            dose_model: settings.dose_model,
            options,
        }
        .on_regimen(slots, current, 2)
    };
    low_risk_on_draws(
        draws,
        settings.dose_model,
        start,
        &doses,
        t_end,
        waking_window(settings),
        options,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::quantize::Quantize;
    use crate::design::equilibrium::equilibrium;
    use crate::model::CORTISOL;
    use crate::patient::Preset;

    fn run(p: &Patient, s: &ControllerSettings, r: &Reference, days: u32) -> ClosedLoopResult {
        run_closed_loop(p, s, &Scenario::paper(days), r).unwrap()
    }

    #[test]
    fn a_reading_between_samples_reaches_the_grid_s_next_step_and_the_clinical_design_at_its_time()
    {
        let p = Patient::preset(Preset::PrimaryHc);
        let r = Reference::Constant(10.0);
        let scenario = Scenario {
            measurement_times_min: Some(vec![]),
            ..Scenario::paper(2)
        };
        for (settings, given_at) in [
            (ControllerSettings::recommended(), 540.0),
            (ControllerSettings::clinical(), 510.0),
        ] {
            let mut seen = vec![];
            let mut readings = TimedReadings {
                times_min: vec![510.0, 1440.0 + 510.0],
                read: Box::new(|t, serum| {
                    seen.push((t, serum));
                    Some(serum)
                }),
            };
            let res = run_closed_loop_reading(
                &p,
                &p,
                &settings,
                &scenario,
                &r,
                SimOptions::default(),
                None,
                &mut readings,
            )
            .unwrap();
            drop(readings);
            let at_0830 = res.trajectory.x[510][CORTISOL];
            assert_eq!(seen.len(), 2);
            assert_eq!(seen[0].0, 510.0);
            assert!(
                (seen[0].1 / at_0830 - 1.0).abs() < 1e-12,
                "{seen:?} {at_0830}"
            );
            let got: Vec<(f64, f64)> = res
                .measurements
                .iter()
                .map(|m| (m.t_min, m.cortisol_ug_dl))
                .collect();
            assert_eq!(
                got,
                vec![(given_at, seen[0].1), (1440.0 + given_at, seen[1].1)],
                "{:?}",
                settings.preset
            );
        }
    }

    #[test]
    fn day_totals_stay_within_the_maximum_with_a_decimal_dose_step() {
        // 0.1 mg is not a binary fraction: before the allowance was computed in floating point,
        // these runs had day totals of 30.000000000000004 mg and 29.900000000000002 mg.
        for (preset, r, max_dose, daily_max) in [
            (Preset::Primary, 15.0, 15.0, 30.0),
            (Preset::Secondary, 10.0, 15.0, 30.0),
            (Preset::Primary, 15.0, 13.3, 29.9),
        ] {
            for quantize in [Quantize::Round, Quantize::Exact] {
                let cfg = ControllerSettings {
                    quantize,
                    dose_step_mg: 0.1,
                    max_dose_mg: max_dose,
                    daily_max_mg: daily_max,
                    max_exact_nodes: 20_000,
                    ..ControllerSettings::recommended()
                };
                let res = run(&Patient::preset(preset), &cfg, &Reference::Constant(r), 3);
                for (day, total) in res.daily_totals_mg.iter().enumerate() {
                    assert!(
                        *total <= daily_max,
                        "{preset:?} {quantize:?} day {}: {total:?} > {daily_max}",
                        day + 1
                    );
                }
                for d in &res.decisions {
                    let k = d.dose_mg / 0.1;
                    assert!(
                        d.dose_mg <= max_dose && (k - k.round()).abs() < 1e-9,
                        "{d:?}"
                    );
                }
                // The limit is reached, not given away to rounding.
                assert!(
                    res.daily_totals_mg.iter().any(|t| daily_max - t < 1e-9),
                    "{:?}",
                    res.daily_totals_mg
                );
            }
        }
    }

    #[test]
    fn recommended_beats_paper_in_the_six_seed_cases() {
        for preset in [Preset::Primary, Preset::Secondary] {
            let p = Patient::preset(preset);
            for r in [
                Reference::Constant(10.0),
                Reference::Constant(15.0),
                Reference::Sin,
            ] {
                let a = run(&p, &ControllerSettings::paper(), &r, 6);
                let b = run(&p, &ControllerSettings::recommended(), &r, 6);
                assert!(
                    b.metrics.rmse_ug_dl < a.metrics.rmse_ug_dl,
                    "{preset:?} {r:?}: recommended {} vs paper {}",
                    b.metrics.rmse_ug_dl,
                    a.metrics.rmse_ug_dl
                );
                for res in [&a, &b] {
                    assert!(res.daily_totals_mg.iter().all(|d| *d <= 30.0));
                    assert!(
                        res.decisions
                            .iter()
                            .all(|d| d.dose_mg <= 15.0 && d.dose_mg % 5.0 == 0.0)
                    );
                    assert_eq!(res.solver.fallbacks, 0);
                }
            }
        }
    }

    #[test]
    fn unsustainable_reference_is_reported_with_the_highest_level() {
        let p = Patient::preset(Preset::Primary);
        let r = run(
            &p,
            &ControllerSettings::paper(),
            &Reference::Constant(15.0),
            6,
        );
        assert!(!r.feasible);
        // 30 mg/day as a constant input: about 11.1 µg/dL at equilibrium; the run itself gives
        // 30 mg every day and its mean over days 2–6 (from the nonlinear plant) is close to it.
        assert!(
            (r.highest_sustainable_ug_dl - 11.14).abs() < 0.05,
            "{}",
            r.highest_sustainable_ug_dl
        );
        assert!(
            (r.metrics.mean_cortisol_ug_dl - r.highest_sustainable_ug_dl).abs() < 0.1,
            "{} vs {} ({:?})",
            r.metrics.mean_cortisol_ug_dl,
            r.highest_sustainable_ug_dl,
            r.daily_totals_mg
        );
        assert!(
            r.notes()
                .iter()
                .any(|n| n.contains("infeasible") && n.contains("11.1")),
            "{:?}",
            r.events
        );
        let ok = run(
            &p,
            &ControllerSettings::paper(),
            &Reference::Constant(10.0),
            2,
        );
        assert!(ok.feasible && ok.events.is_empty());
    }

    #[test]
    fn timing_convention_doses_only_at_dosing_samples_and_measures_before_them() {
        let p = Patient::preset(Preset::Secondary);
        let r = run(&p, &ControllerSettings::recommended(), &Reference::Sin, 2);
        assert_eq!(r.trajectory.t_min.len(), 2 * 1440 + 1);
        assert_eq!(r.decisions.len(), 6);
        assert_eq!(r.measurements.len(), 48);
        assert_eq!(r.estimates.len(), 48);
        // The filtered estimate follows the measurements: within 0.5 µg/dL on day 2.
        for (e, m) in r.estimates.iter().zip(&r.measurements).skip(24) {
            assert!(
                (e.cortisol_ug_dl - m.cortisol_ug_dl).abs() < 0.5,
                "{e:?} {m:?}"
            );
        }
        for (i, t) in r.trajectory.t_min.iter().enumerate() {
            assert_eq!(*t, i as f64);
            if r.trajectory.dose_mg[i] > 0.0 {
                assert!(
                    [480.0, 840.0, 1200.0].contains(&(t % 1440.0)),
                    "dose at {t}"
                );
            }
        }
        // The measurement at a dosing time is the cortisol before the dose (the minute before
        // it, continued by the dynamics), not after the jump. Doses are given (else the checks
        // here would pass vacuously).
        let given: Vec<&DoseDecision> = r.decisions.iter().filter(|d| d.dose_mg > 0.0).collect();
        assert!(given.len() >= 4, "{:?}", r.decisions);
        for d in given {
            let m = r.measurements.iter().find(|m| m.t_min == d.t_min).unwrap();
            let i = d.t_min as usize;
            let after = r.trajectory.x[i][CORTISOL];
            assert!((after - m.cortisol_ug_dl - p.dose.kappa * d.dose_mg).abs() < 1e-9);
        }
    }

    #[test]
    fn the_paper_preset_is_linearized_at_the_untreated_equilibrium_and_starts_there() {
        let p = Patient::preset(Preset::Secondary);
        let r = run(
            &p,
            &ControllerSettings::paper(),
            &Reference::Constant(10.0),
            1,
        );
        assert_eq!(r.operating_point, equilibrium(&p).unwrap().state);
        assert_eq!(r.trajectory.x[0], equilibrium(&p).unwrap().state);
    }

    #[test]
    fn the_noise_seed_changes_a_noisy_run_and_repeats_it() {
        let p = Patient::preset(Preset::Primary);
        let s = ControllerSettings::recommended();
        let run = |seed| {
            let scenario = Scenario {
                measurement_times_min: Some(vec![420.0, 780.0, 1140.0]),
                assay_noise_sd_ug_dl: 1.0,
                noise_seed: seed,
                ..Scenario::paper(3)
            };
            run_closed_loop(&p, &s, &scenario, &Reference::Sin).unwrap()
        };
        let (a, b, c) = (run(1), run(1), run(2));
        assert_eq!(a.measurements, b.measurements);
        assert_eq!(a.decisions, b.decisions);
        assert_eq!(a.measurements.len(), 9);
        for (x, y) in a.measurements.iter().zip(&c.measurements) {
            assert_eq!(x.t_min, y.t_min);
            assert_ne!(x.cortisol_ug_dl, y.cortisol_ug_dl, "{x:?} {y:?}");
        }
        assert_ne!(a.estimates, c.estimates);
    }

    #[test]
    fn a_daily_minimum_is_kept_like_the_maximum_and_totals_outside_the_guideline_are_said() {
        // A low reference wants about 10 mg/day; a 20-mg minimum lifts every day to it.
        let p = Patient::preset(Preset::Primary);
        let r = Reference::Constant(4.0);
        let free = run(&p, &ControllerSettings::recommended(), &r, 3);
        assert!(
            free.daily_totals_mg[1..].iter().all(|t| *t < 15.0),
            "{:?}",
            free.daily_totals_mg
        );
        let guideline = free.events.iter().find_map(|e| match e {
            Event::OutsideGuideline { days } => Some(days.clone()),
            _ => None,
        });
        assert_eq!(guideline.unwrap()[0].0, 2, "{:?}", free.events);
        for base in [
            ControllerSettings::paper(),
            ControllerSettings::recommended(),
        ] {
            for quantize in [Quantize::Round, Quantize::Exact, Quantize::None] {
                let s = ControllerSettings {
                    daily_min_mg: 20.0,
                    quantize,
                    ..base.clone()
                };
                let res = run(&p, &s, &r, 3);
                for t in &res.daily_totals_mg {
                    assert!(
                        *t >= 20.0 && *t <= 30.0,
                        "{quantize:?}: {:?}",
                        res.daily_totals_mg
                    );
                }
                assert_eq!(res.solver.fallbacks, 0);
                assert!(res.decisions.iter().all(|d| d.dose_mg <= 15.0));
            }
        }
        // 22 mg in 5-mg steps is reached as 25; a minimum the limits cannot give is refused.
        let s = ControllerSettings {
            daily_min_mg: 22.0,
            ..ControllerSettings::recommended()
        };
        assert!(
            run(&p, &s, &r, 2)
                .daily_totals_mg
                .iter()
                .all(|t| *t >= 25.0)
        );
        let two = ControllerSettings {
            daily_min_mg: 30.0,
            dose_times_min: vec![480.0],
            ..ControllerSettings::recommended()
        };
        let e = run_closed_loop(&p, &two, &Scenario::paper(1), &r).unwrap_err();
        assert!(e.to_string().contains("at most 15 mg a day"), "{e}");
    }
}
