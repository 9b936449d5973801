//! The clinical design's promises over random patients, limits, dosing times and histories:
//! every hard stop holds on every day (or a fallback to the current regimen says why), the
//! maxima are never broken, a patient with AI never gets a day without hydrocortisone unless a
//! daily minimum of 0 was set explicitly, one reading never stops hydrocortisone, a plan
//! replays exactly through the history path, and the risk limit over posterior draws holds on
//! fresh draws whenever it is said to be met.

use hpa_core::closed_loop::{ClosedLoopResult, run_closed_loop, run_closed_loop_on_draws};
use hpa_core::control::clinical::predict::Model;
use hpa_core::control::clinical::risk::low_risk_on_draws;
use hpa_core::control::clinical::stops::DayRules;
use hpa_core::control::reference::Reference;
use hpa_core::control::zone::ClockWindow;
use hpa_core::control::{
    ControllerSettings, DoseDecision, Event, HardStop, Measurement, Scenario, next_doses,
};
use hpa_core::dosing::{DoseEvent, DoseModel, Regimen};
use hpa_core::fit::Posterior;
use hpa_core::patient::{Patient, Preset};
use hpa_core::plant::simulate::SimOptions;
use hpa_core::{HpaError, Setting};
use nalgebra::DMatrix;
use proptest::prelude::*;

mod common;

use common::scaled_patient;

const AI: [Preset; 4] = [
    Preset::Primary,
    Preset::Secondary,
    Preset::PrimaryHc,
    Preset::SecondaryHc,
];

/// The doses of each calendar day as (clock, mg), in time order.
fn days_of(decisions: &[DoseDecision], days: usize) -> Vec<Vec<(f64, f64)>> {
    let mut out = vec![vec![]; days];
    for d in decisions {
        out[(d.day - 1) as usize].push((d.clock_min, d.dose_mg));
    }
    out
}

/// The days on which the run fell back to the current regimen.
fn fallback_days(r: &ClosedLoopResult) -> Vec<u32> {
    r.events
        .iter()
        .filter_map(|e| match e {
            Event::ClinicalFallback { day, .. } => Some(*day),
            _ => None,
        })
        .collect()
}

/// Every hard stop and limit of `s` on every day of `r`, a fallback excepted (and said).
fn check_stops(
    r: &ClosedLoopResult,
    s: &ControllerSettings,
    current_total_mg: f64,
) -> Result<(), TestCaseError> {
    let rules = s.day_rules();
    let days = days_of(&r.decisions, r.daily_totals_mg.len());
    let fell_back = fallback_days(r);
    let mut previous = current_total_mg;
    for (i, day) in days.iter().enumerate() {
        let broken = rules.broken(day, Some(previous));
        prop_assert!(
            broken.is_empty() || fell_back.contains(&(i as u32 + 1)),
            "day {} breaks {:?} without a fallback: {:?} (previous {previous}) {:?}",
            i + 1,
            broken,
            day,
            r.events
        );
        // The maxima are never broken, even by a fallback.
        let total: f64 = day.iter().map(|d| d.1).sum();
        prop_assert!(
            total <= s.daily_max_mg + 1e-9,
            "day {} total {total}",
            i + 1
        );
        for &(clock, mg) in day {
            let k = mg / s.dose_step_mg;
            prop_assert!(
                mg <= s.max_dose_mg + 1e-9 && (k - k.round()).abs() < 1e-9,
                "{mg}"
            );
            prop_assert!(
                mg == 0.0 || rules.allows_time(clock),
                "dose at {clock} after the bedtime limit"
            );
        }
        previous = total;
    }
    // Doses only at dosing minutes; no dose on a day without a decision's dose.
    for (t, d) in r.trajectory.t_min.iter().zip(&r.trajectory.dose_mg) {
        if *d > 0.0 {
            prop_assert!(s.dose_times_min.contains(&(t % 1440.0)), "dose at {t}");
        }
    }
    prop_assert!(r.trajectory.x.iter().flatten().all(|v| v.is_finite()));
    Ok(())
}

/// `n` distinct dosing minutes between 06:00 and 20:00, sorted.
fn dose_minutes() -> impl Strategy<Value = Vec<f64>> {
    prop::collection::btree_set(360u32..1200, 2..5)
        .prop_map(|s| s.into_iter().map(f64::from).collect())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, failure_persistence: None, ..ProptestConfig::default() })]

    /// Random AI patients, limits, dosing minutes, current regimens and assay noise through
    /// 3-day closed loops: every hard stop holds every day (each is checked on its own in
    /// `DayRules::broken`), or the day fell back to the current regimen and said so; a primary-
    /// or secondary-AI patient never has a day without a dose.
    #[test]
    fn every_hard_stop_holds_over_random_patients_and_limits(
        preset in prop::sample::select(AI.to_vec()),
        scales in prop::collection::vec(0.5f64..1.5, 8),
        kappa in 0.6f64..1.6,
        daily_min in prop_oneof![Just(15.0f64), 15.0f64..20.0],
        daily_max in prop_oneof![Just(25.0f64), 20.0f64..25.0],
        min_doses in 2usize..4,
        step in prop_oneof![Just(2.5f64), Just(5.0)],
        max_dose in 10.0f64..20.0,
        bedtime_h in 21u32..24,
        before_bed_h in 4.0f64..6.0,
        change in prop_oneof![Just(5.0f64), 2.5f64..5.0],
        times in dose_minutes(),
        current in prop::option::of(prop::collection::vec(0u32..5, 3)),
        healthy in any::<bool>(),
        noise in prop_oneof![Just(0.0f64), 0.0f64..1.5],
        seed in any::<u64>(),
    ) {
        let mut p = scaled_patient(preset, &scales, Some(&["k0", "k1", "k2", "w1", "w2", "w3"]));
        // The dose's reach: kappa under linear kinetics, the free-cortisol clearance under
        // binding (the -hc presets).
        let reach = if p.kinetics.binding_params().is_some() { "cl_free" } else { "kappa" };
        let v = p.specs().iter().find(|s| s.name == reach).unwrap().value;
        p.set_param(reach, v * kappa).unwrap();
        let mut s = ControllerSettings::clinical();
        s.daily_min_mg = daily_min;
        s.daily_max_mg = daily_max.max(daily_min);
        s.dose_step_mg = step;
        s.max_dose_mg = max_dose;
        s.dose_times_min = times.clone();
        let c = s.clinical.as_mut().unwrap();
        c.min_doses_per_day = min_doses;
        c.bedtime_min = f64::from(bedtime_h * 60);
        c.last_dose_before_bed_h = before_bed_h;
        c.max_daily_change_mg = change;
        c.current_regimen = current.map(|v| Regimen {
            items: v.iter().zip([450.0, 750.0, 1050.0]).map(|(&k, t)| (t, 2.5 * f64::from(k) * 2.0)).filter(|x| x.1 > 0.0).collect(),
        });
        let current_total = c.current_regimen.as_ref().map_or(20.0, Regimen::daily_total_mg);
        let r = if healthy { Reference::healthy() } else { Reference::Constant(8.0) };
        let scenario = Scenario { assay_noise_sd_ug_dl: noise, noise_seed: seed, ..Scenario::paper(3) };
        match run_closed_loop(&p, &s, &scenario, &r) {
            Err(HpaError::InvalidSetting { setting, detail }) => {
                // Refused only when the limits cannot give the minimum, or too few dosing
                // times lie before the bedtime limit for the dose count.
                let usable = s.usable_dose_times_min().len();
                prop_assert!(
                    (setting == Setting::DailyMinMg && s.daily_min_reached_mg() > s.deliverable_daily_mg() + 1e-9)
                        || (setting == Setting::DoseTimes && usable < min_doses),
                    "{setting:?}: {detail}"
                );
            }
            Err(e) => prop_assert!(false, "{e}"),
            Ok(res) => {
                check_stops(&res, &s, current_total)?;
                // The standard day of at least two doses and the minimum: never a zero-dose day.
                prop_assert!(res.clinical.doses_per_day.iter().all(|&n| n >= 1), "{:?}", res.clinical.doses_per_day);
                prop_assert!(res.daily_totals_mg.iter().all(|&t| t > 0.0), "{:?}", res.daily_totals_mg);
                prop_assert_eq!(fallback_days(&res).len(), res.solver.fallbacks);
            }
        }
    }

    /// One measurement within 0.5–40 µg/dL at a random minute of day 1 or 2, after a day of
    /// 10/5/5 mg, and `next` for 30 days (issue: "one plausible reading stops hydrocortisone for
    /// a month"): never a day without hydrocortisone, every planned day within the guideline;
    /// the QP presets, which can still stop, say every stretch without a dose and every day
    /// below the guideline loudly.
    #[test]
    fn one_reading_never_stops_hydrocortisone_and_any_low_plan_is_said(
        preset in prop::sample::select(AI.to_vec()),
        scales in prop::collection::vec(0.6f64..1.4, 6),
        value in 0.5f64..40.0,
        minute in 480u32..2880,
        qp in any::<bool>(),
    ) {
        let p = scaled_patient(preset, &scales, Some(&["k0", "k1", "k2", "w1", "w2", "w3"]));
        let taken: Vec<DoseEvent> = [(450.0, 10.0), (720.0, 5.0), (1020.0, 5.0)]
            .iter()
            .map(|&(t_min, dose_mg)| DoseEvent { t_min, dose_mg })
            .collect();
        let m = [Measurement { t_min: f64::from(minute), cortisol_ug_dl: value }];
        let (s, r) = if qp {
            (ControllerSettings::recommended(), Reference::Constant(10.0))
        } else {
            (ControllerSettings::clinical(), Reference::healthy())
        };
        let next = next_doses(&p, s.clone(), r, &taken, &m, None, 30).unwrap();
        let mut totals = std::collections::BTreeMap::<u32, f64>::new();
        for d in &next.doses {
            *totals.entry(d.day).or_default() += d.dose_mg;
        }
        let first = next.doses.first().map_or(0, |d| d.day);
        let last = next.doses.last().map_or(0, |d| d.day);
        let whole: Vec<f64> = totals.iter().filter(|(d, _)| **d > first && **d < last).map(|(_, t)| *t).collect();
        let said_none = next.events.iter().any(|e| matches!(e, Event::NoDosePlanned { .. } | Event::NoDoseDays { .. }));
        let said_low = next.events.iter().any(|e| e.to_string().starts_with("DAILY TOTAL BELOW THE GUIDELINE"));
        // Every day below the guideline is said, the first day (with the history's doses)
        // included; every stretch without a dose too.
        let below: Vec<u32> = next.events.iter().filter_map(|e| match e {
            Event::OutsideGuideline { days } => Some(days.iter().filter(|d| d.1 < 15.0).map(|d| d.0).collect::<Vec<u32>>()),
            _ => None,
        }).flatten().collect();
        for (day, t) in &totals {
            if *day > first && *day < last && *t < 15.0 {
                prop_assert!(below.contains(day) && said_low, "day {day}: {t} mg, {:?}", next.events);
            }
        }
        if next.doses.iter().all(|d| d.dose_mg == 0.0) || whole.contains(&0.0) {
            prop_assert!(said_none, "{:?}", next.events);
        }
        if !qp {
            // The clinical design: every whole day within the guideline, no stretch without a dose.
            prop_assert!(whole.len() >= 28);
            prop_assert!(whole.iter().all(|t| (15.0..=25.0).contains(t)), "{whole:?} {:?}", next.events);
            // (A day the history left without a dose is said too, but is no plan's.)
            prop_assert!(!next.events.iter().any(|e| matches!(e, Event::NoDosePlanned { .. })), "{:?}", next.events);
        }
    }
}

#[test]
fn one_high_reading_is_weighed_and_forgotten_not_kept_for_a_month() {
    // 10/5/5 mg on day 1 and a single 20 µg/dL at 22:00 (about five times what the model
    // expects then). The QP presets' integrating disturbance keeps the offset for good: with
    // `recommended` the month's plan stops hydrocortisone, and says so. The clinical design
    // weighs the reading against the assay and a transient part, moves the persistent part by
    // about a quarter of it, and forgets that over weeks: days 25–30 plan as if the reading had
    // never been taken, and no day falls below the guideline.
    let p = Patient::preset(Preset::PrimaryHc);
    let taken: Vec<DoseEvent> = [(450.0, 10.0), (720.0, 5.0), (1020.0, 5.0)]
        .iter()
        .map(|&(t_min, dose_mg)| DoseEvent { t_min, dose_mg })
        .collect();
    let high = [Measurement {
        t_min: 1320.0,
        cortisol_ug_dl: 20.0,
    }];
    let rec = next_doses(
        &p,
        ControllerSettings::recommended(),
        Reference::Constant(10.0),
        &taken,
        &high,
        None,
        30,
    )
    .unwrap();
    let rec_zero = rec.doses.iter().filter(|d| d.dose_mg == 0.0).count();
    assert!(
        rec_zero > 60,
        "{rec_zero} of {} rows at 0 mg",
        rec.doses.len()
    );
    assert!(
        rec.events
            .iter()
            .any(|e| matches!(e, Event::NoDosePlanned { .. })
                && e.to_string().starts_with("NO DOSE")),
        "{:?}",
        rec.events
    );
    let s = ControllerSettings::clinical();
    let with = next_doses(&p, s.clone(), Reference::healthy(), &taken, &high, None, 30).unwrap();
    let without = next_doses(&p, s, Reference::healthy(), &taken, &[], Some(1320.0), 30).unwrap();
    assert_eq!(with.doses.len(), without.doses.len());
    let total = |n: &hpa_core::control::NextDoses, day: u32| -> f64 {
        n.doses
            .iter()
            .filter(|d| d.day == day)
            .map(|d| d.dose_mg)
            .sum()
    };
    for day in 2..=30 {
        assert!((15.0..=25.0).contains(&total(&with, day)), "day {day}");
    }
    // A month later the reading is mostly forgotten: the last week's totals are within one
    // step of the plan without it.
    for day in 24..=30 {
        assert!(
            (total(&with, day) - total(&without, day)).abs() <= 2.5 + 1e-9,
            "day {day}"
        );
    }
    // The reading did change the first days (it is not ignored either).
    let early: Vec<f64> = with.doses.iter().take(6).map(|d| d.dose_mg).collect();
    let plain: Vec<f64> = without.doses.iter().take(6).map(|d| d.dose_mg).collect();
    assert!(
        early.iter().sum::<f64>() < plain.iter().sum::<f64>(),
        "{early:?} {plain:?}"
    );
}

#[test]
fn a_plan_of_only_zero_rows_is_said_loudly() {
    // Doses 1,08:00,10 and one measurement 1,13:00,20 µg/dL, `next` for a day with the
    // recommended preset: every row is 0 mg, and the plan says so.
    let p = Patient::preset(Preset::PrimaryHc);
    let next = next_doses(
        &p,
        ControllerSettings::recommended(),
        Reference::Constant(10.0),
        &[DoseEvent {
            t_min: 480.0,
            dose_mg: 10.0,
        }],
        &[Measurement {
            t_min: 780.0,
            cortisol_ug_dl: 20.0,
        }],
        None,
        1,
    )
    .unwrap();
    assert!(
        next.doses.iter().all(|d| d.dose_mg == 0.0),
        "{:?}",
        next.doses
    );
    let said: Vec<String> = next.events.iter().map(|e| e.to_string()).collect();
    assert!(
        said.iter()
            .any(|n| n == "NO DOSE from day 1 14:00 to day 2 08:00 (3 dosing time(s) in a row without hydrocortisone)"),
        "{said:?}"
    );
    assert!(
        said.iter()
            .any(|n| n.starts_with("DAILY TOTAL BELOW THE GUIDELINE") && n.contains("day 1 10 mg")),
        "{said:?}"
    );
}

#[test]
fn dosing_at_0730_replays_exactly_through_the_history_path() {
    // A noisy, sparse closed loop at 07:30/12:15/17:05 (off the 60-min grid); stepped to each
    // opportunity through `next_doses` with the doses it gave and the measurements so far, the
    // controller recommends exactly what the loop gave there.
    let p = Patient::preset(Preset::PrimaryHc);
    let mut s = ControllerSettings::clinical();
    s.dose_times_min = vec![450.0, 735.0, 1025.0];
    let scenario = Scenario {
        measurement_times_min: Some(vec![420.0, 600.0, 840.0, 1200.0]),
        assay_noise_sd_ug_dl: 0.8,
        noise_seed: 5,
        ..Scenario::paper(3)
    };
    let r = run_closed_loop(&p, &s, &scenario, &Reference::healthy()).unwrap();
    assert_eq!(r.decisions[0].clock_min, 450.0);
    assert!(r.trajectory.dose_mg[450] > 0.0 && r.trajectory.dose_mg[450 + 1440] > 0.0);
    for i in [0, 1, 2, 3, 5, 8] {
        let t_opp = r.decisions[i].t_min;
        let doses: Vec<DoseEvent> = r.decisions[..i]
            .iter()
            .map(|d| DoseEvent {
                t_min: d.t_min,
                dose_mg: d.dose_mg,
            })
            .collect();
        let meas: Vec<Measurement> = r
            .measurements
            .iter()
            .filter(|m| m.t_min <= t_opp)
            .copied()
            .collect();
        let next = next_doses(
            &p,
            s.clone(),
            Reference::healthy(),
            &doses,
            &meas,
            Some(t_opp),
            1,
        )
        .unwrap();
        assert_eq!(next.now_t_min, t_opp);
        assert_eq!(next.doses[0], r.decisions[i], "opportunity {i}");
    }
}

#[test]
fn a_current_regimen_outside_the_band_is_brought_into_it_on_day_1() {
    // The change rule never keeps a day outside 15–25 mg: it is measured from the day before
    // brought into the band, so on 40 mg/day (20/10/10) day 1 gives 20–25 mg, on nothing or on
    // 7.5 mg/day 15–20 mg — never a day without hydrocortisone. Every stop is kept from day 1.
    let p = Patient::preset(Preset::PrimaryHc);
    for (current, total, day1) in [
        ("07:30=20,12:00=10,17:00=10", 40.0, (20.0, 25.0)),
        ("none", 0.0, (15.0, 20.0)),
        ("07:30=5,12:00=2.5", 7.5, (15.0, 20.0)),
    ] {
        let mut s = ControllerSettings::clinical();
        s.clinical.as_mut().unwrap().current_regimen = Some(Regimen::parse(current).unwrap());
        let r = run_closed_loop(&p, &s, &Scenario::paper(3), &Reference::healthy()).unwrap();
        let t1 = r.daily_totals_mg[0];
        assert!(
            (day1.0..=day1.1).contains(&t1),
            "{current}: {:?} {:?}",
            r.daily_totals_mg,
            r.notes()
        );
        assert!(r.decisions.iter().all(|d| !d.fallback), "{:?}", r.notes());
        check_stops(&r, &s, total).unwrap();
        for t in &r.daily_totals_mg {
            assert!(
                (15.0..=25.0).contains(t),
                "{current}: {:?}",
                r.daily_totals_mg
            );
        }
    }
}

#[test]
fn settings_beyond_the_guideline_need_an_explicit_override_that_is_recorded() {
    let p = Patient::preset(Preset::PrimaryHc);
    let run =
        |s: &ControllerSettings| run_closed_loop(&p, s, &Scenario::paper(2), &Reference::healthy());
    let named = |e: HpaError| match e {
        HpaError::InvalidSetting { setting, detail } => (setting, detail),
        e => panic!("{e}"),
    };
    type Case = (fn(&mut ControllerSettings), Setting, HardStop);
    let cases: [Case; 6] = [
        (
            |s| s.daily_max_mg = 30.0,
            Setting::DailyMaxMg,
            HardStop::DailyMax,
        ),
        (
            |s| s.daily_min_mg = 0.0,
            Setting::DailyMinMg,
            HardStop::DailyMin,
        ),
        (
            |s| s.clinical.as_mut().unwrap().min_doses_per_day = 1,
            Setting::MinDosesPerDay,
            HardStop::MinDosesPerDay,
        ),
        (
            |s| s.clinical.as_mut().unwrap().largest_first = false,
            Setting::LargestFirst,
            HardStop::LargestFirst,
        ),
        (
            |s| s.clinical.as_mut().unwrap().last_dose_before_bed_h = 2.0,
            Setting::LastDoseBeforeBedH,
            HardStop::LastDoseBeforeBed,
        ),
        (
            |s| s.clinical.as_mut().unwrap().max_daily_change_mg = 10.0,
            Setting::MaxDailyChangeMg,
            HardStop::MaxDailyChange,
        ),
    ];
    for (change, setting, stop) in cases {
        let mut s = ControllerSettings::clinical();
        change(&mut s);
        let (got, detail) = named(run(&s).unwrap_err());
        assert_eq!(got, setting, "{detail}");
        assert!(
            detail.contains("override") && detail.contains(stop.name()),
            "{detail}"
        );
        s.clinical.as_mut().unwrap().overrides.push(stop);
        let r = run(&s).unwrap();
        let o = s.overrides();
        assert_eq!(o.len(), 1);
        assert_eq!(o[0].stop, stop);
        assert!(
            r.events.contains(&Event::HardStopOverridden(o[0])),
            "{:?}",
            r.events
        );
        assert!(r.notes()[0].starts_with("OVERRIDE of the guideline"));
    }
    // A tighter setting needs none; a dosing time after the bedtime limit is never dosed, said.
    let mut s = ControllerSettings::clinical();
    s.daily_max_mg = 20.0;
    s.dose_times_min = vec![480.0, 840.0, 1200.0];
    let r = run(&s).unwrap();
    assert!(s.overrides().is_empty());
    assert!(r.events.contains(&Event::DoseTimeAfterBedtimeLimit {
        clock_min: 1200.0,
        latest_min: 1140.0
    }));
    assert!(
        r.decisions
            .iter()
            .filter(|d| d.clock_min == 1200.0)
            .all(|d| d.dose_mg == 0.0)
    );
    assert!(r.daily_totals_mg.iter().all(|t| (15.0..=20.0).contains(t)));
}

#[test]
fn with_an_explicit_daily_minimum_of_zero_a_day_may_go_without() {
    // The minimum of 0 set with its override (and no dose count), waking cortisol below
    // 3 µg/dL not costed (a researcher's setting), a goal of 0 µg/dL: the plan gives nothing
    // from day 2 on, and the overrides are said at design.
    let p = Patient::preset(Preset::PrimaryHc);
    let mut s = ControllerSettings::clinical();
    s.daily_min_mg = 0.0;
    let c = s.clinical.as_mut().unwrap();
    c.min_doses_per_day = 0;
    c.overrides = vec![
        HardStop::DailyMin,
        HardStop::MinDosesPerDay,
        HardStop::MaxDailyChange,
    ];
    c.max_daily_change_mg = 25.0;
    c.weights.waking_low = 0.0;
    let r = run_closed_loop(&p, &s, &Scenario::paper(3), &Reference::Constant(0.0)).unwrap();
    assert!(
        r.daily_totals_mg[1..].iter().all(|t| *t == 0.0),
        "{:?}",
        r.daily_totals_mg
    );
    assert!(
        r.notes()
            .iter()
            .filter(|n| n.starts_with("OVERRIDE"))
            .count()
            == 3
    );
}

#[test]
fn the_risk_limit_holds_on_fresh_draws_whenever_it_is_said_met() {
    // The physician's case (binding kinetics) with a posterior of the free-cortisol clearance
    // and volume, what the binding fit learns: planned over 100 draws, the run's doses checked
    // on 400 fresh ones. When the limit is said met, the fresh share is within it; a posterior
    // too wide for any plan is said, and the lowest-risk plan is given.
    let p = Patient::preset(Preset::PrimaryHc);
    let (cl, v) = (200.0, 550.0);
    let corr = DMatrix::from_row_slice(2, 2, &[1.0, -0.5, -0.5, 1.0]);
    let mut s = ControllerSettings::clinical();
    s.clinical.as_mut().unwrap().current_regimen =
        Some(Regimen::parse("07:30=10,12:00=5,17:00=5").unwrap());
    let slots = [450.0, 720.0, 1020.0];
    let start = |d: &Patient| {
        Model {
            patient: d.clone(),
            dose_model: DoseModel::Oral,
            options: SimOptions::default(),
        }
        .on_regimen(&slots, &[10.0, 5.0, 5.0], 2)
    };
    for (sd, expect_met) in [([0.12, 0.10], true), ([0.9, 0.9], false)] {
        let post = Posterior::from_summary(
            vec!["cl_free".into(), "v_free".into()],
            &[cl, v],
            &sd,
            &corr,
        )
        .unwrap();
        let planning = post.draws(&p, 100, 1).unwrap();
        let fresh = post.draws(&p, 400, 2).unwrap();
        let r = run_closed_loop_on_draws(
            &p,
            &s,
            &Scenario::paper(3),
            &Reference::healthy(),
            SimOptions::default(),
            Some(&planning),
        )
        .unwrap();
        let met = r.events.iter().find_map(|e| match e {
            Event::PosteriorRisk { met, .. } => Some(*met),
            _ => None,
        });
        assert_eq!(met, Some(expect_met), "{:?}", r.notes());
        let f = low_risk_on_draws(
            &fresh,
            DoseModel::Oral,
            start,
            &r.dose_events(),
            3.0 * 1440.0,
            ClockWindow::WAKING,
            hpa_core::plant::simulate::SimOptions::default(),
        )
        .unwrap();
        if expect_met {
            assert!(
                f.share() <= 0.10,
                "fresh share {} ({:?})",
                f.share(),
                r.daily_totals_mg
            );
        } else {
            assert!(
                r.events
                    .iter()
                    .any(|e| matches!(e, Event::RiskLimitUnreachable { .. })),
                "{:?}",
                r.notes()
            );
            // The lowest-risk plans lie at the top of the range.
            assert!(
                r.daily_totals_mg[1..].iter().all(|t| *t >= 20.0),
                "{:?}",
                r.daily_totals_mg
            );
        }
        let _ = DayRules::guideline();
    }
}

#[test]
fn under_binding_kinetics_the_screened_plan_is_the_exhaustive_one() {
    // Under CBG binding cortisol is not linear in the doses. Responses taken along the
    // current regimen's orbit alone once ranked 20 + 2.5 + 2.5 mg first for a patient on
    // 10/5/5 at 07:00/12:00/16:00, where simulating every candidate settles on 15 + 2.5 +
    // 2.5 mg. The re-screen about the best simulated plan must find the exhaustive plan's
    // days, here and for other regimens and patients.
    use hpa_core::control::clinical::Evaluation;
    let patients = [
        Patient::preset(Preset::PrimaryHc),
        scaled_patient(Preset::PrimaryHc, &[0.8, 1.25], None),
        scaled_patient(Preset::SecondaryHc, &[1.2, 0.85], None),
    ];
    for (pi, p) in patients.iter().enumerate() {
        for current in [
            "07:00=10,12:00=5,16:00=5",
            "07:00=15,12:00=5",
            "07:00=10,12:00=5,16:00=2.5",
        ] {
            let mut s = ControllerSettings::clinical();
            s.dose_times_min = Regimen::parse(current)
                .unwrap()
                .items
                .iter()
                .map(|d| d.0)
                .collect();
            s.clinical.as_mut().unwrap().current_regimen = Some(Regimen::parse(current).unwrap());
            let mut exhaustive = s.clone();
            exhaustive.clinical.as_mut().unwrap().evaluation = Evaluation::Exhaustive;
            let run = |s: &ControllerSettings| {
                run_closed_loop(p, s, &Scenario::paper(4), &Reference::healthy()).unwrap()
            };
            let (screened, reference) = (run(&s), run(&exhaustive));
            assert_eq!(
                screened.daily_totals_mg, reference.daily_totals_mg,
                "patient {pi} on {current}"
            );
            if pi == 0 && current.starts_with("07:00=10,12:00=5,16:00=5") {
                assert!(
                    screened.daily_totals_mg[2..].iter().all(|t| *t <= 20.0),
                    "{:?}",
                    screened.daily_totals_mg
                );
            }
        }
    }
}
