//! Property tests of the closed loop: over random patients (model parameters scaled 0.5–1.5×),
//! references, dose limits, quantization, assay noise and missing measurements, every
//! recommendation keeps every limit: doses are multiples of q (unless `none`), within
//! [0, max per dose], only at dosing times, every day's total ≤ the daily maximum, no NaN.

use hpa_core::closed_loop::run_closed_loop;
use hpa_core::control::{ControllerSettings, Quantize, Scenario};
use hpa_core::dosing::DoseModel;
use hpa_core::patient::Preset;
use hpa_core::{HpaError, Setting};
use proptest::prelude::*;

mod common;

use common::{random_reference, scaled_patient};

const SCALED: [&str; 8] = ["k0", "k1", "k2", "w1", "w2", "w3", "c", "c3"];

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn recommendations_keep_every_limit(
        secondary in any::<bool>(),
        scales in prop::collection::vec(0.5f64..1.5, 8),
        kappa in 0.5f64..1.5,
        r in random_reference(30.0),
        paper in any::<bool>(),
        quantize in prop_oneof![Just(Quantize::Round), Just(Quantize::Exact), Just(Quantize::None)],
        q in prop_oneof![Just(2.5f64), Just(5.0)],
        max_dose in 0.0f64..20.0,
        daily_max in 0.0f64..40.0,
        dose_mask in 1u32..(1 << 6),
        meas_mask in prop::option::of(0u32..(1 << 24)),
        noise in prop_oneof![Just(0.0f64), 0.0f64..3.0],
        seed in any::<u64>(),
        oral in any::<bool>(),
    ) {
        let preset = if secondary { Preset::Secondary } else { Preset::Primary };
        let mut p = scaled_patient(preset, &scales, Some(&SCALED));
        p.set_param("kappa", kappa).unwrap();
        let mut cfg = if paper { ControllerSettings::paper() } else { ControllerSettings::recommended() };
        let mut scenario = Scenario::paper(2);
        cfg.quantize = quantize;
        cfg.dose_step_mg = q;
        cfg.max_dose_mg = max_dose;
        cfg.daily_max_mg = daily_max;
        cfg.dose_times_min = (0..6).filter(|i| dose_mask & (1 << i) != 0).map(|i| 360.0 + 180.0 * i as f64).collect();
        scenario.measurement_times_min = meas_mask.map(|m| (0..24).filter(|i| m & (1 << i) != 0).map(|i| 60.0 * i as f64).collect());
        scenario.assay_noise_sd_ug_dl = noise;
        scenario.noise_seed = seed;
        if oral {
            cfg.dose_model = DoseModel::Oral;
        }
        let below_step = |v: f64| v > 0.0 && v < q;
        if quantize != Quantize::None && (below_step(max_dose) || below_step(daily_max)) {
            // No dose could ever be given: an input error naming the limit, not a silent plan.
            let e = run_closed_loop(&p, &cfg, &scenario, &r).unwrap_err();
            prop_assert!(matches!(&e, HpaError::InvalidSetting { setting: Setting::MaxDoseMg | Setting::DailyMaxMg, .. }), "{e}");
            return Ok(());
        }
        let res = run_closed_loop(&p, &cfg, &scenario, &r).unwrap();
        let tr = &res.trajectory;
        prop_assert_eq!(tr.t_min.len(), 2 * 1440 + 1);
        prop_assert!(tr.x.iter().all(|x| x.iter().all(|v| v.is_finite())), "NaN in the trajectory");
        prop_assert_eq!(res.decisions.len(), 2 * cfg.dose_times_min.len());
        for d in &res.decisions {
            prop_assert!(d.dose_mg.is_finite() && d.dose_mg >= 0.0 && d.dose_mg <= max_dose + 1e-12, "{:?}", d);
            if quantize != Quantize::None {
                let k = d.dose_mg / q;
                prop_assert!((k - k.round()).abs() < 1e-9, "dose {} is not a multiple of {}", d.dose_mg, q);
            }
            prop_assert!(cfg.dose_times_min.contains(&d.clock_min));
        }
        for (i, &dose) in tr.dose_mg.iter().enumerate() {
            if dose != 0.0 {
                prop_assert!(cfg.dose_times_min.contains(&(tr.t_min[i] % 1440.0)), "dose at t = {}", tr.t_min[i]);
            }
        }
        for (day, total) in res.daily_totals_mg.iter().enumerate() {
            prop_assert!(*total <= daily_max + 1e-9, "day {} total {} > {}", day + 1, total, daily_max);
            let from_traj: f64 = tr.t_min.iter().zip(&tr.dose_mg)
                .filter(|(t, _)| (**t / 1440.0).floor() as usize == day)
                .map(|(_, d)| d).sum();
            prop_assert!((from_traj - total).abs() < 1e-9);
        }
        prop_assert!(res.metrics.rmse_ug_dl.is_finite());
        // A reference far above the untreated patient with limits that allow a step: the
        // controller doses (a run that never doses passes every check above).
        if r.daily_mean() >= 5.0 && max_dose >= q && daily_max >= q {
            prop_assert!(
                res.decisions.iter().any(|d| d.dose_mg > 0.0),
                "no dose in 2 days for a daily mean of {} µg/dL: {:?}", r.daily_mean(), res.daily_totals_mg
            );
        }
    }
}
