//! Fit the release constants of the formulations (hpa_core::formulation) to their published
//! single-dose profiles on the `primary-hc` patient, by a grid search refined twice around its
//! best point, and print the model's numbers next to the published ones
//! (docs/formulations.md).
//!
//!     cargo run --release -p hpa-core --example fit_formulations

use hpa_core::design::equilibrium::equilibrium;
use hpa_core::dosing::{DoseEvent, DoseModel};
use hpa_core::formulation::{
    DepotInput, DoseProfile, EFMODY, Formulation, PLENADREN, ReleaseProfile, dose_profile,
    subcutaneous,
};
use hpa_core::kinetics::NMOL_L_PER_UG_DL;
use hpa_core::patient::{Patient, Preset};
use hpa_core::plant::simulate::{Plant, PlantState, simulate_input};

/// The profile of `input` on `patient` from its untreated equilibrium at 00:00, over 2 days.
fn profile(patient: &Patient, input: &DepotInput, t_intake_min: f64) -> DoseProfile {
    let x0 = PlantState::new(equilibrium(patient).unwrap().state);
    let plant = Plant::new(patient, DoseModel::Oral);
    let tr = simulate_input(&plant, x0, input, 2.0 * 1440.0, 1.0).unwrap();
    dose_profile(&tr, t_intake_min)
}

/// The point of least `cost` on a grid of `n` points per axis over `[lo, hi]`, refined twice
/// around the best point to a grid a tenth as wide.
fn grid_fit(
    mut lo: [f64; 2],
    mut hi: [f64; 2],
    n: usize,
    cost: impl Fn([f64; 2]) -> f64,
) -> [f64; 2] {
    let mut best = (f64::INFINITY, lo);
    for _ in 0..3 {
        for i in 0..n {
            for j in 0..n {
                let at = |k: usize, m| lo[k] + (hi[k] - lo[k]) * m as f64 / (n - 1) as f64;
                let x = [at(0, i), at(1, j)];
                let c = cost(x);
                if c < best.0 {
                    best = (c, x);
                }
            }
        }
        for k in 0..2 {
            let w = (hi[k] - lo[k]) / (n - 1) as f64;
            (lo[k], hi[k]) = (best.1[k] - w, best.1[k] + w);
        }
    }
    best.1
}

fn intake(t_min: f64, dose_mg: f64) -> DoseEvent {
    DoseEvent { t_min, dose_mg }
}

fn show(name: &str, p: &DoseProfile) {
    println!(
        "{name}: peak {:.0} nmol/L at {:.0} min, above 200 nmol/L from {} min for {:.2} h, \
         max 18–24 h {:.1} nmol/L, AUC24 {:.0} h·nmol/L",
        p.peak_nmol_l,
        p.t_peak_min,
        p.first_above_min.map_or("-".into(), |t| format!("{t:.0}")),
        p.above_h,
        p.max_18_24h_nmol_l,
        p.auc_24h_nmol_h_l
    );
}

fn main() {
    let patient = Patient::preset(Preset::PrimaryHc);
    let at8 = 480.0;

    // Plenadren 20 mg: peak 431 (SD 126) nmol/L, above 200 nmol/L for about 6 h, below
    // 50 nmol/L at 18–24 h (a one-sided cost).
    let plen = |x: [f64; 2]| ReleaseProfile {
        immediate_fraction: x[0],
        lag_min: 0.0,
        duration_min: x[1],
    };
    let x = grid_fit([0.1, 120.0], [0.9, 900.0], 9, |x| {
        let p = profile(&patient, &plen(x).depot_input(&[intake(at8, 20.0)]), at8);
        ((p.peak_nmol_l - 431.0) / 126.0).powi(2)
            + ((p.above_h - 6.0) / 0.5).powi(2)
            + ((p.max_18_24h_nmol_l - 50.0).max(0.0) / 10.0).powi(2)
    });
    println!(
        "plenadren fit: immediate_fraction {:.3}, duration_min {:.0}",
        x[0], x[1]
    );
    for (mg, name) in [
        (20.0, "plenadren 20 mg (fit)"),
        (5.0, "plenadren 5 mg (fit)"),
    ] {
        show(
            name,
            &profile(&patient, &plen(x).depot_input(&[intake(at8, mg)]), at8),
        );
    }
    for mg in [20.0, 5.0] {
        let input = Formulation::Plenadren.depot_input(&[intake(at8, mg)]);
        show(
            &format!("plenadren {mg} mg (constants {PLENADREN:?})"),
            &profile(&patient, &input, at8),
        );
    }
    for mg in [20.0, 5.0] {
        let input = Formulation::Ir.depot_input(&[intake(at8, mg)]);
        show(&format!("ir {mg} mg"), &profile(&patient, &input, at8));
    }

    // Efmody 20 mg at 23:00: the rise (above 50 nmol/L, the nadir of Debono 2009) at 03:00,
    // between its 02:00 and 04:00, and the peak 8 h after the dose.
    let at23 = 1380.0;
    let efm = |x: [f64; 2]| ReleaseProfile {
        immediate_fraction: 0.0,
        lag_min: x[0],
        duration_min: x[1],
    };
    let onset = |input: &DepotInput| {
        let x0 = PlantState::new(equilibrium(&patient).unwrap().state);
        let plant = Plant::new(&patient, DoseModel::Oral);
        let tr = simulate_input(&plant, x0, input, 2.0 * 1440.0, 1.0).unwrap();
        tr.t_min
            .iter()
            .zip(&tr.x)
            .find(|(t, x)| **t > at23 && x[2] * NMOL_L_PER_UG_DL > 50.0)
            .map_or(f64::INFINITY, |(t, _)| t - at23)
    };
    let x = grid_fit([30.0, 60.0], [330.0, 600.0], 9, |x| {
        let input = efm(x).depot_input(&[intake(at23, 20.0)]);
        let p = profile(&patient, &input, at23);
        ((onset(&input) - 240.0) / 30.0).powi(2) + ((p.t_peak_min - 480.0) / 30.0).powi(2)
    });
    println!("efmody fit: lag_min {:.0}, duration_min {:.0}", x[0], x[1]);
    let input = efm(x).depot_input(&[intake(at23, 20.0)]);
    show(
        "efmody 20 mg at 23:00 (fit)",
        &profile(&patient, &input, at23),
    );
    println!(
        "  rise above 50 nmol/L {:.0} min after the dose",
        onset(&input)
    );
    let input = Formulation::Efmody.depot_input(&[intake(at23, 20.0)]);
    show(
        &format!("efmody 20 mg (constants {EFMODY:?})"),
        &profile(&patient, &input, at23),
    );
    println!(
        "  rise above 50 nmol/L {:.0} min after the dose",
        onset(&input)
    );

    // Pump: a 100 mg s.c. bolus peaks at 91 ± 34 min at 97 ± 28 µg/dL; F is held at 1 (the
    // model cannot reach the published peak with F <= 1, docs/formulations.md), ka fitted to
    // the time of the peak alone.
    let sc = |x: [f64; 2]| {
        let mut p = patient.clone();
        p.dose.ka = x[0];
        p.dose.F = x[1];
        p
    };
    let bolus = Formulation::Pump.depot_input(&[intake(at8, 100.0)]);
    let x = grid_fit([0.005, 1.0], [0.06, 1.0], 9, |x| {
        let p = profile(&sc(x), &bolus, at8);
        ((p.t_peak_min - 91.0) / 34.0).powi(2)
    });
    println!("pump fit: ka_per_min {:.4}, F {:.3}", x[0], x[1]);
    let p = profile(&sc(x), &bolus, at8);
    show("pump 100 mg s.c. bolus (fit)", &p);
    println!("  peak {:.1} µg/dL", p.peak_nmol_l / NMOL_L_PER_UG_DL);
    let mut pc = patient.clone();
    pc.dose = Formulation::Pump.depot(&patient.dose);
    let p = profile(&pc, &bolus, at8);
    println!(
        "pump 100 mg (constants ka {} /min, F {}): peak {:.1} µg/dL at {:.0} min",
        subcutaneous::KA_PER_MIN,
        subcutaneous::F,
        p.peak_nmol_l / NMOL_L_PER_UG_DL,
        p.t_peak_min
    );
}
