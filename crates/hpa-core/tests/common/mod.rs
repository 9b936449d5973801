//! Helpers shared by the property tests of the core.

#![allow(dead_code)] // each test file uses its own subset

use hpa_core::control::reference::Reference;
use hpa_core::patient::{Patient, Preset};
use proptest::prelude::*;

/// The preset with its model parameters scaled by `scales` (cycled over the parameters in the
/// model's order), or only those named in `only`. psi stays 1 (full MR inhibition is what bounds
/// the seed model: with psi < 1 CRH production grows linearly with cortisol and the model can
/// lose its equilibrium); rho stays a fraction. Under binding kinetics (the `-hc` presets) the
/// model's w3 is not a parameter of the patient and is left alone.
pub fn scaled_patient(preset: Preset, scales: &[f64], only: Option<&[&str]>) -> Patient {
    let mut p = Patient::preset(preset);
    let replaced = p.kinetics.replaced(p.model.as_ref());
    let specs: Vec<_> = p
        .model
        .specs()
        .into_iter()
        .filter(|s| s.name != "psi" && only.is_none_or(|o| o.contains(&s.name)))
        .filter(|s| !replaced.contains(&s.name))
        .collect();
    for (s, f) in specs.iter().zip(scales.iter().cycle()) {
        let v = match s.name {
            "rho" => (s.value * f).min(1.0),
            _ => s.value * f,
        };
        p.set_param(s.name, v).unwrap();
    }
    p
}

/// A random cortisol reference: a constant from 0 to `max_constant_ug_dl` µg/dL, the paper's
/// sinusoid, or a daily table of 1–5 evenly spaced levels from 0 to 25 µg/dL.
pub fn random_reference(max_constant_ug_dl: f64) -> impl Strategy<Value = Reference> {
    prop_oneof![
        (0.0f64..max_constant_ug_dl).prop_map(Reference::Constant),
        Just(Reference::Sin),
        prop::collection::vec(0.0f64..25.0, 1..6).prop_map(|c| {
            let n = c.len();
            Reference::table(
                c.into_iter()
                    .enumerate()
                    .map(|(i, v)| (i as f64 * 1440.0 / n as f64, v))
                    .collect(),
            )
            .unwrap()
        }),
    ]
}
