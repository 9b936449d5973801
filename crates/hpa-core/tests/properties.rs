//! Property tests: over random patients (every model parameter scaled 0.5–1.5×) and random dose
//! lists, simulations stay finite and non-negative, show every dose at its minute, and the
//! equilibrium stays a positive root with a tiny residual.

use hpa_core::dosing::{DoseEvent, DoseModel};
use hpa_core::equilibrium::equilibrium;
use hpa_core::patient::{Patient, Preset};
use hpa_core::simulate::{Plant, PlantState, simulate};
use proptest::prelude::*;

fn scaled_patient(preset: Preset, scales: &[f64]) -> Patient {
    let mut p = Patient::preset(preset);
    let specs = p.model.specs();
    for (s, f) in specs.iter().zip(scales.iter().cycle()) {
        // Fractions stay in [0, 1]; everything else scales freely.
        let v = if matches!(s.name, "rho" | "psi") {
            (s.value * f).min(1.0)
        } else {
            s.value * f
        };
        p.set_param(s.name, v).unwrap();
    }
    p
}

fn preset_strategy() -> impl Strategy<Value = Preset> {
    prop_oneof![
        Just(Preset::Primary),
        Just(Preset::Secondary),
        Just(Preset::Normal)
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, .. ProptestConfig::default() })]

    #[test]
    fn simulations_stay_finite_nonnegative_and_show_doses(
        preset in preset_strategy(),
        scales in prop::collection::vec(0.5f64..1.5, 12),
        doses in prop::collection::vec((0u32..2880, 0.0f64..30.0), 0..8),
        oral in any::<bool>(),
    ) {
        let p = scaled_patient(preset, &scales);
        let eq = equilibrium(&p).unwrap();
        prop_assert!(eq.residual < 1e-10 * eq.state.iter().fold(1.0f64, |s, v| s.max(v.abs())));
        let events: Vec<DoseEvent> =
            doses.iter().map(|&(t, mg)| DoseEvent { t_min: f64::from(t), dose_mg: mg }).collect();
        let dm = if oral { DoseModel::Oral } else { DoseModel::Bolus };
        let plant = Plant::new(&p, dm);
        let tr = simulate(&plant, PlantState::new(eq.state), &events, 2880.0, 1.0).unwrap();
        prop_assert_eq!(tr.t_min.len(), 2881);
        for x in &tr.x {
            prop_assert!(x.iter().all(|v| v.is_finite() && *v >= 0.0), "{:?}", x);
        }
        let shown: f64 = tr.dose_mg.iter().sum();
        let given: f64 = events.iter().map(|e| e.dose_mg).sum();
        prop_assert!((shown - given).abs() < 1e-9);
        for e in &events {
            prop_assert!(tr.dose_mg[e.t_min as usize] >= e.dose_mg - 1e-12);
        }
    }
}
