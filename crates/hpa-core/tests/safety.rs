//! Safety properties of the closed loop over random patients (presets, model parameters scaled
//! 0.5–1.5×), limits, dosing times, horizons, weights, references and assay noise: no limit is
//! ever broken, a plan that gives nothing says why, outputs are finite, and preset patients
//! with sane settings never need the QP fallback. The fallback rate over the whole random domain
//! is measured and bounded (docs/mpc.md gives the numbers).

use hpa_core::closed_loop::{ClosedLoopResult, run_closed_loop};
use hpa_core::control::reference::Reference;
use hpa_core::control::{ControllerSettings, Event, Quantize, Scenario};
use hpa_core::design::equilibrium::equilibrium;
use hpa_core::dosing::DoseModel;
use hpa_core::patient::{Patient, Preset};
use hpa_core::{HpaError, Setting};
use proptest::prelude::*;

mod common;

use common::{random_reference, scaled_patient};

const AI: [Preset; 4] = [
    Preset::Primary,
    Preset::Secondary,
    Preset::PrimaryHc,
    Preset::SecondaryHc,
];

/// Dosing times: the hours set in `mask` (at least one).
fn hours(mask: u32) -> Vec<f64> {
    (0..24)
        .filter(|h| mask & (1 << h) != 0)
        .map(|h| 60.0 * h as f64)
        .collect()
}

/// Every limit of `s` holds in `r`; every output is finite.
fn check_limits(r: &ClosedLoopResult, s: &ControllerSettings) -> Result<(), TestCaseError> {
    let tr = &r.trajectory;
    prop_assert!(
        tr.x.iter().flatten().all(|v| v.is_finite()),
        "non-finite state"
    );
    prop_assert!(r.estimates.iter().all(|e| e.cortisol_ug_dl.is_finite()));
    let m = r.metrics;
    for v in [
        m.rmse_ug_dl,
        m.mean_cortisol_ug_dl,
        m.min_cortisol_ug_dl,
        m.max_cortisol_ug_dl,
    ] {
        prop_assert!(v.is_finite(), "{:?}", m);
    }
    for d in &r.decisions {
        prop_assert!(
            d.dose_mg.is_finite() && d.dose_mg >= 0.0 && d.dose_mg <= s.max_dose_mg,
            "{:?}",
            d
        );
        if s.quantize != Quantize::None {
            let k = d.dose_mg / s.dose_step_mg;
            prop_assert!(
                (k - k.round()).abs() < 1e-9,
                "{:?} not a multiple of {}",
                d,
                s.dose_step_mg
            );
        }
        prop_assert!(s.dose_times_min.contains(&d.clock_min));
        prop_assert_eq!(d.fallback, d.continuous_mg.is_nan());
    }
    for (day, total) in r.daily_totals_mg.iter().enumerate() {
        prop_assert!(
            *total <= s.daily_max_mg,
            "day {} total {} > {}",
            day + 1,
            total,
            s.daily_max_mg
        );
    }
    // Every fallback is said.
    let said = r
        .events
        .iter()
        .filter(|e| matches!(e, Event::QpFailed { .. }))
        .count();
    prop_assert_eq!(said, r.solver.fallbacks);
    Ok(())
}

/// No silent zero-dose plan: a run that gives nothing while its reference lies well above the
/// untreated patient's cortisol must say that no dose can be given or that the reference cannot
/// be sustained.
fn check_not_silently_empty(
    r: &ClosedLoopResult,
    p: &Patient,
    reference: &Reference,
) -> Result<(), TestCaseError> {
    let untreated = equilibrium(p).unwrap().state[2];
    let nothing = r.decisions.iter().all(|d| d.dose_mg == 0.0);
    if nothing && reference.daily_mean() > 2.0 * untreated + 1.0 {
        let said = r.events.iter().any(|e| {
            matches!(
                e,
                Event::NoDosePossible { .. }
                    | Event::InfeasibleReference { .. }
                    | Event::NoDoseDays { .. }
            )
        });
        prop_assert!(
            said,
            "no dose for a daily mean of {} µg/dL and nothing said: {:?}",
            reference.daily_mean(),
            r.events
        );
    }
    Ok(())
}

/// A random closed loop: settings and scenario from the draws.
#[allow(clippy::too_many_arguments)]
fn settings(
    paper: bool,
    quantize: Quantize,
    q: f64,
    max_dose: f64,
    daily_max: f64,
    mask: u32,
    horizon_h: usize,
    nc: usize,
    w_u: f64,
    oral: bool,
) -> ControllerSettings {
    let mut s = if paper {
        ControllerSettings::paper()
    } else {
        ControllerSettings::recommended()
    };
    s.quantize = quantize;
    s.dose_step_mg = q;
    s.max_dose_mg = max_dose;
    s.daily_max_mg = daily_max;
    s.dose_times_min = hours(mask);
    s.horizon = horizon_h;
    s.control_horizon = nc;
    s.w_u = w_u;
    s.max_exact_nodes = 50_000;
    if oral {
        s.dose_model = DoseModel::Oral;
    }
    s
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn closed_loops_keep_every_limit_stay_finite_and_say_why_they_do_not_dose(
        preset in prop::sample::select(AI.to_vec()),
        scales in prop::option::of(prop::collection::vec(0.5f64..1.5, 8)),
        r in random_reference(25.0),
        paper in any::<bool>(),
        quantize in prop_oneof![Just(Quantize::Round), Just(Quantize::Exact), Just(Quantize::None)],
        q in prop_oneof![Just(2.5f64), Just(5.0)],
        max_dose in prop_oneof![Just(0.0f64), 0.0f64..25.0],
        daily_max in prop_oneof![Just(0.0f64), 0.0f64..50.0],
        daily_min in prop_oneof![Just(0.0f64), 0.0f64..40.0],
        mask in 1u32..(1 << 24),
        horizon_h in 1usize..48,
        nc in 1usize..8,
        w_u in prop_oneof![Just(0.0f64), 1e-3f64..1.0],
        noise in prop_oneof![Just(0.0f64), 0.0f64..2.0],
        seed in any::<u64>(),
        oral in any::<bool>(),
    ) {
        let p = match &scales {
            Some(s) => scaled_patient(preset, s, Some(&["k0", "k1", "k2", "w1", "w2", "w3", "c", "c3"])),
            None => Patient::preset(preset),
        };
        let mut s = settings(paper, quantize, q, max_dose, daily_max, mask, horizon_h, nc, w_u, oral);
        s.daily_min_mg = daily_min;
        let scenario = Scenario { assay_noise_sd_ug_dl: noise, noise_seed: seed, ..Scenario::paper(2) };
        let below_step = |v: f64| v > 0.0 && v < q;
        match run_closed_loop(&p, &s, &scenario, &r) {
            Err(HpaError::InvalidSetting { setting: Setting::DailyMinMg, .. }) => {
                // Refused only when the limits cannot give it.
                let out_of_reach = daily_min > daily_max || s.daily_min_reached_mg() > s.deliverable_daily_mg() + 1e-9;
                prop_assert!(out_of_reach, "{daily_min} refused under {:?}", s);
            }
            Err(HpaError::InvalidSetting { setting, .. }) => {
                prop_assert!(quantize != Quantize::None && (below_step(max_dose) || below_step(daily_max)), "{setting:?}");
            }
            Err(e) => prop_assert!(false, "{e}"),
            Ok(res) => {
                check_limits(&res, &s)?;
                for t in &res.daily_totals_mg {
                    prop_assert!(*t >= s.daily_min_reached_mg() - 1e-9, "total {} below the minimum {}", t, daily_min);
                }
                check_not_silently_empty(&res, &p, &r)?;
            }
        }
    }

    #[test]
    fn preset_patients_with_sane_settings_never_fall_back(
        preset in prop::sample::select(AI.to_vec()),
        paper in any::<bool>(),
        level in 3.0f64..14.0,
        sin in any::<bool>(),
        mask in 1u32..(1 << 16),
        noise in prop_oneof![Just(0.0f64), 0.0f64..1.5],
        seed in any::<u64>(),
    ) {
        // Dosing times between 06:00 and 21:00, the preset's limits, horizons and weights.
        let p = Patient::preset(preset);
        let mut s = if paper { ControllerSettings::paper() } else { ControllerSettings::recommended() };
        s.dose_times_min = hours(mask << 6);
        let r = if sin { Reference::Sin } else { Reference::Constant(level) };
        let scenario = Scenario { assay_noise_sd_ug_dl: noise, noise_seed: seed, ..Scenario::paper(3) };
        let res = run_closed_loop(&p, &s, &scenario, &r).unwrap();
        check_limits(&res, &s)?;
        prop_assert_eq!(res.solver.failures, 0, "{:?}", res.events);
        prop_assert_eq!(res.solver.fallbacks, 0);
        check_not_silently_empty(&res, &p, &r)?;
    }
}

/// A small deterministic generator (SplitMix64) for the fallback-rate measurement.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() * n as f64) as usize
    }
}

#[test]
fn qp_fallbacks_are_rare_over_the_whole_random_domain() {
    // HPA_SAFETY_RUNS raises the number of runs (docs/mpc.md: 2 000).
    let runs: usize = std::env::var("HPA_SAFETY_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(120);
    let mut rng = Rng(2026);
    let (mut decisions, mut fallbacks, mut retries, mut failed_runs) =
        (0usize, 0usize, 0usize, 0usize);
    for _ in 0..runs {
        let preset = AI[rng.below(4)];
        let scales: Vec<f64> = (0..8).map(|_| 0.5 + rng.next()).collect();
        let p = if rng.next() < 0.5 {
            Patient::preset(preset)
        } else {
            scaled_patient(
                preset,
                &scales,
                Some(&["k0", "k1", "k2", "w1", "w2", "w3", "c", "c3"]),
            )
        };
        let q = if rng.next() < 0.5 { 2.5 } else { 5.0 };
        let quantize = [Quantize::Round, Quantize::Exact, Quantize::None][rng.below(3)];
        let s = settings(
            rng.next() < 0.5,
            quantize,
            q,
            q + rng.next() * 20.0,
            q + rng.next() * 45.0,
            1 + rng.below((1 << 24) - 1) as u32,
            1 + rng.below(72),
            1 + rng.below(8),
            if rng.next() < 0.5 { 0.0 } else { rng.next() },
            rng.next() < 0.3,
        );
        let mut s = s;
        if rng.next() < 0.3 {
            s.daily_min_mg = rng.next() * s.deliverable_daily_mg();
        }
        let r = match rng.below(3) {
            0 => Reference::Constant(rng.next() * 25.0),
            1 => Reference::Sin,
            _ => Reference::Constant(5.0 + rng.next() * 10.0),
        };
        let scenario = Scenario {
            assay_noise_sd_ug_dl: rng.next() * 2.0,
            noise_seed: rng.below(1000) as u64,
            ..Scenario::paper(2)
        };
        let res = run_closed_loop(&p, &s, &scenario, &r).unwrap();
        decisions += res.decisions.len();
        fallbacks += res.solver.fallbacks;
        retries += res.solver.retries;
        failed_runs += usize::from(res.solver.fallbacks > 0);
    }
    let rate = fallbacks as f64 / decisions as f64;
    eprintln!(
        "{runs} runs, {decisions} decisions: {fallbacks} fallbacks ({:.3} %), {failed_runs} runs with one, {retries} solves needed the second attempt",
        100.0 * rate
    );
    assert!(rate < 1e-3, "fallback rate {rate}");
}
