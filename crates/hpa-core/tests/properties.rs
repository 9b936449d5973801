//! Property tests: over random patients (model parameters scaled 0.5–1.5×) and random dose
//! lists, simulations stay finite and non-negative, show every dose at its minute, and the
//! equilibrium stays a positive root with a tiny residual.

use hpa_core::design::equilibrium::equilibrium;
use hpa_core::dosing::{DoseEvent, DoseModel};
use hpa_core::patient::{Patient, Preset};
use hpa_core::plant::simulate::{Plant, PlantState, simulate};
use proptest::prelude::*;

mod common;

use common::scaled_patient;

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
        let p = scaled_patient(preset, &scales, None);
        let eq = equilibrium(&p).unwrap_or_else(|e| panic!("{e}: {:?}", p.specs().iter().map(|s| (s.name, s.value)).collect::<Vec<_>>()));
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

#[test]
fn an_unbounded_seed_model_reports_that_it_has_no_equilibrium() {
    // psi = 0.5 with these rates: CRH production 0.5·k0·x3 outgrows elimination, g(x3) > 0 for
    // every cortisol level, so there is no equilibrium and the error must say so.
    let mut p = Patient::preset(Preset::Primary);
    for (k, v) in [
        ("psi", 0.5),
        ("k0", 54.2),
        ("w2", 0.0174),
        ("w3", 0.0009355),
        ("rho", 0.25),
    ] {
        p.set_param(k, v).unwrap();
    }
    let e = equilibrium(&p).unwrap_err().to_string();
    assert!(
        e.contains("no positive equilibrium") && e.contains("psi"),
        "{e}"
    );
}
