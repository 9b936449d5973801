//! The pump loop on a continuous sensor: its hard limits over a long noisy run with dropouts
//! (recounted from the delivered record), the programmed basal through a sensor outage, a bad
//! reading's fallback, and its clinical measures against the open-loop program on patients the
//! controller's model does not match.

use hpa_core::control::reference::Reference;
use hpa_core::control::zone::{ClockWindow, Zone};
use hpa_core::design::equilibrium::equilibrium;
use hpa_core::formulation::{Formulation, PumpProgram};
use hpa_core::formulation_plan::{PlanSetup, plan_formulation};
use hpa_core::model::circadian::DAY_MIN;
use hpa_core::patient::{Patient, Preset};
use hpa_core::plant::interstitial::{Missing, Outage, SensorSample, SensorSettings};
use hpa_core::plant::simulate::PlantState;
use hpa_core::pump_loop::{
    FallbackCause, LoopLaw, Mode, PumpLimits, PumpLoopController, PumpLoopEvent, PumpLoopResult,
    PumpLoopSetup, basal_at, run_pump_loop,
};

fn zone() -> Zone {
    Zone::new(Reference::healthy(), ClockWindow::WAKING)
}

fn x0(p: &Patient) -> PlantState {
    PlantState::new(equilibrium(p).unwrap().state)
}

fn planned(model: &Patient, zone: &Zone) -> PumpProgram {
    let setup = PlanSetup::guideline(model, x0(model), zone);
    plan_formulation(&setup, Formulation::Pump)
        .unwrap()
        .pump
        .unwrap()
}

fn with_clearance(factor: f64) -> Patient {
    let mut p = Patient::preset(Preset::PrimaryHc);
    let cl = p
        .specs()
        .iter()
        .find(|s| s.name == "cl_free")
        .unwrap()
        .value;
    p.set_param("cl_free", cl * factor).unwrap();
    p
}

fn run(
    plant: &Patient,
    program: PumpProgram,
    sensor: SensorSettings,
    limits: PumpLimits,
    days: u32,
) -> PumpLoopResult {
    let model = Patient::preset(Preset::PrimaryHc);
    let zone = zone();
    run_pump_loop(&PumpLoopSetup {
        plant,
        model: &model,
        x0: x0(&model),
        model_x0: x0(&model),
        zone: &zone,
        program,
        limits,
        law: LoopLaw::default(),
        sensor,
        days,
    })
    .unwrap()
}

/// Delivered every minute, recounted from the samples' segments (independent of the result's
/// own counts): minutes above `max`, and windows of `w` minutes above `max_mg`.
fn recount(r: &PumpLoopResult, max: f64, w: usize, max_mg: f64) -> (usize, usize) {
    let mut mg = vec![];
    for s in &r.samples {
        for g in &s.decision.segments {
            for _ in g.t0_min as usize..g.t1_min as usize {
                mg.push(g.rate_mg_per_h / 60.0);
            }
        }
    }
    let above = r
        .samples
        .iter()
        .flat_map(|s| &s.decision.segments)
        .filter(|g| g.rate_mg_per_h > max)
        .count();
    let windows = (0..mg.len())
        .filter(|&i| mg[i.saturating_sub(w - 1)..=i].iter().sum::<f64>() > max_mg + 1e-9)
        .count();
    (above, windows)
}

#[test]
fn a_week_of_noise_and_dropouts_never_exceeds_the_rate_or_the_window() {
    // Tight limits that bind: the patient clears fast, so the loop wants more than they allow.
    let plant = with_clearance(1.6);
    let limits = PumpLimits {
        max_rate_mg_per_h: 1.5,
        window_min: DAY_MIN,
        // A little above the standard program's 18 mg a day (less than the program alone is
        // refused: the window must never cut the basal).
        window_max_mg: 19.5,
        stale_min: 45.0,
        // The day's band wide open, so that the rate and the window are what bind.
        daily_mg: [0.0, 1000.0],
        max_daily_change_mg: 1000.0,
        ..PumpLimits::default()
    };
    let sensor = SensorSettings {
        noise_cv: 0.2,
        dropout_p: 0.15,
        seed: 11,
        ..SensorSettings::default()
    };
    let r = run(&plant, PumpProgram::standard(), sensor, limits, 7);
    let (above, windows) = recount(&r, 1.5, DAY_MIN as usize, 19.5);
    assert_eq!((above, windows), (0, 0));
    assert_eq!(r.minutes_above_max_rate(), 0);
    assert_eq!(r.window_violations(), 0);
    // The window never cuts the basal (the program clipped to the maximum rate): it only
    // limits what the loop adds, so a fallback always gets its program.
    let program = hpa_core::pump_loop::clip_program(&PumpProgram::standard(), 1.5).0;
    for s in &r.samples {
        for g in &s.decision.segments {
            let basal = basal_at(&program, g.t0_min);
            if let Mode::Fallback(_) = s.decision.mode {
                assert!(
                    (g.rate_mg_per_h - basal).abs() < 1e-9,
                    "{g:?} basal {basal}"
                );
            }
            assert!(
                g.rate_mg_per_h >= 0.5 * basal - 1e-9,
                "{g:?} below half the basal {basal}"
            );
        }
    }
    // The limits did bind: the program's 1.6 mg/h block was clipped and the window cut rates.
    assert!(
        r.events
            .iter()
            .any(|e| matches!(e, PumpLoopEvent::ProgramClipped { .. }))
    );
    assert!(
        r.events
            .iter()
            .any(|e| matches!(e, PumpLoopEvent::WindowLimited { .. }))
    );
    assert!(r.fallback_minutes() > 0.0);
    // Every rate is on the pump's 0.1 mg/h resolution.
    for g in r.samples.iter().flat_map(|s| &s.decision.segments) {
        let k = g.rate_mg_per_h * 10.0;
        assert!((k - k.round()).abs() < 1e-9, "{g:?}");
    }
}

#[test]
fn six_hours_without_the_sensor_deliver_exactly_the_programmed_basal() {
    let model = Patient::preset(Preset::PrimaryHc);
    let program = planned(&model, &zone());
    let plant = with_clearance(1.3);
    // Day 2, 00:00–06:00.
    let outage = Outage {
        t0_min: 1440.0,
        t1_min: 1800.0,
        daily: false,
    };
    let sensor = SensorSettings {
        outages: vec![outage],
        ..SensorSettings::default()
    };
    let r = run(&plant, program.clone(), sensor, PumpLimits::default(), 3);
    let mut minutes = 0;
    for s in r.samples.iter().filter(|s| outage.contains(s.t_min)) {
        assert_eq!(s.decision.mode, Mode::Fallback(FallbackCause::Outage));
        for g in &s.decision.segments {
            assert_eq!(g.rate_mg_per_h, basal_at(&program, g.t0_min), "{g:?}");
            minutes += (g.t1_min - g.t0_min) as usize;
        }
    }
    assert_eq!(minutes, 360);
    // The loop did correct outside the outage, so the test can tell the two apart.
    assert!(r.samples.iter().any(|s| {
        !outage.contains(s.t_min)
            && s.decision
                .segments
                .iter()
                .any(|g| g.rate_mg_per_h != basal_at(&program, g.t0_min))
    }));
    assert!(r.events.iter().any(|e| matches!(
        e,
        PumpLoopEvent::Fallback {
            t_min,
            cause: FallbackCause::Outage
        } if *t_min == 1440.0
    )));
}

#[test]
fn an_implausible_or_stale_reading_falls_back_to_the_basal_and_says_why() {
    let model = Patient::preset(Preset::PrimaryHc);
    let program = PumpProgram::standard();
    let zone = zone();
    let mut c = PumpLoopController::new(
        &model,
        x0(&model),
        &program,
        PumpLimits::default(),
        LoopLaw::default(),
        &zone,
        &SensorSettings::default(),
        2,
    )
    .unwrap();
    let steps = [
        (
            SensorSample::Missing(Missing::Dropout),
            "no sensor reading yet",
        ),
        (SensorSample::Reading(4.0), ""),
        (SensorSample::Reading(500.0), "500 µg/dL is implausible"),
        (SensorSample::Reading(f64::NAN), "NaN µg/dL is implausible"),
        (SensorSample::Reading(-1.0), "-1 µg/dL is implausible"),
        (
            SensorSample::Missing(Missing::Dropout),
            "80 min old (stale)",
        ),
        (SensorSample::Missing(Missing::Outage), "outage"),
    ];
    for (k, (sample, why)) in steps.into_iter().enumerate() {
        let t = 20.0 * k as f64;
        let d = c.step(t, sample).unwrap();
        match d.mode {
            Mode::Fallback(cause) => {
                assert!(cause.to_string().contains(why), "{k}: {cause}");
                for g in &d.segments {
                    assert_eq!(g.rate_mg_per_h, basal_at(&program, g.t0_min));
                    assert!(g.rate_mg_per_h > 0.0);
                }
            }
            Mode::Control { .. } => assert!(why.is_empty(), "{k}"),
        }
    }
    let named: Vec<String> = c.events().iter().map(|e| e.to_string()).collect();
    assert!(named.iter().any(|e| e.contains("implausible")), "{named:?}");
    // Stepping out of order is refused.
    assert!(c.step(600.0, SensorSample::Reading(4.0)).is_err());
}

#[test]
fn with_noise_and_lag_the_loop_is_no_worse_than_the_program_when_waking() {
    let model = Patient::preset(Preset::PrimaryHc);
    let program = planned(&model, &zone());
    for (factor, seed) in [0.7, 1.0, 1.3]
        .into_iter()
        .flat_map(|f| (1..=3).map(move |s| (f, s)))
    {
        let plant = with_clearance(factor);
        let sensor = SensorSettings {
            seed,
            ..SensorSettings::default()
        };
        let r = run(&plant, program.clone(), sensor, PumpLimits::default(), 6);
        let (l, o) = (&r.clinical, &r.open_loop_clinical);
        eprintln!(
            "clearance x{factor} seed {seed}: waking below 3 loop {:.4} open {:.4}; below zone {:.4} / {:.4}; \
             above zone {:.4} / {:.4}; min waking {:.2} / {:.2}; fallback {} min",
            l.waking_time_below_3,
            o.waking_time_below_3,
            l.time_below_zone,
            o.time_below_zone,
            l.time_above_zone,
            o.time_above_zone,
            l.min_waking_cortisol_ug_dl,
            o.min_waking_cortisol_ug_dl,
            r.fallback_minutes()
        );
        assert!(
            l.waking_time_below_3 <= o.waking_time_below_3,
            "x{factor} seed {seed}: {} > {}",
            l.waking_time_below_3,
            o.waking_time_below_3
        );
        assert!(
            l.time_below_zone <= o.time_below_zone,
            "x{factor} seed {seed}"
        );
        assert!(
            l.time_above_zone <= o.time_above_zone,
            "x{factor} seed {seed}"
        );
        assert_eq!((r.minutes_above_max_rate(), r.window_violations()), (0, 0));
    }
}

#[test]
fn every_day_delivered_stays_within_the_daily_band_and_the_change_rule() {
    // A patient who clears twice as fast as the model and one who clears at half: the loop
    // wants far more (or far less) than the program, and the rate and window limits are
    // generous, so only the day's band can hold it. Every calendar day's delivered total —
    // summed here from the minute record — stays within 15–25 mg and within 5 mg of the day
    // before (day 1: of the program's total), and the held corrections are recorded.
    for factor in [2.0, 0.5] {
        let plant = with_clearance(factor);
        let limits = PumpLimits {
            max_rate_mg_per_h: 5.0,
            window_max_mg: 100.0,
            ..PumpLimits::default()
        };
        let program = planned(&Patient::preset(Preset::PrimaryHc), &zone());
        let program_mg = program.daily_total_mg();
        let r = run(&plant, program, SensorSettings::default(), limits, 6);
        let per_min = r.rate_per_minute();
        let days: Vec<f64> = per_min
            .chunks(1440)
            .filter(|d| d.len() == 1440)
            .map(|d| d.iter().sum::<f64>() / 60.0)
            .collect();
        assert_eq!(days.len(), 6, "clearance x{factor}");
        let mut previous = program_mg;
        for (i, &t) in days.iter().enumerate() {
            assert!(
                (15.0 - 1e-6..=25.0 + 1e-6).contains(&t) && (t - previous).abs() <= 5.0 + 1e-6,
                "clearance x{factor}, day {}: {t} mg after {previous} mg ({days:?})",
                i + 1
            );
            previous = t;
        }
        assert!(
            r.events
                .iter()
                .any(|e| matches!(e, PumpLoopEvent::DayLimited { .. })),
            "clearance x{factor}: the band never held the loop ({days:?})"
        );
    }
}
