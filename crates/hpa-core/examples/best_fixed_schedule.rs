//! The open-loop yardstick of docs/mpc.md: the best fixed daily schedule of 5-mg multiples at
//! 08:00/14:00/20:00 (≤ 15 mg each, ≤ 30 mg/day), by enumeration, for the six seed cases (RMSE
//! of minute samples, days 2–6 of 6, from the untreated equilibrium, bolus dose model).
//! `cargo run --release -p hpa-core --example best_fixed_schedule`

use hpa_core::control::reference::Reference;
use hpa_core::design::equilibrium::equilibrium;
use hpa_core::dosing::{DoseEvent, DoseModel};
use hpa_core::metrics::metrics;
use hpa_core::patient::{Patient, Preset};
use hpa_core::plant::simulate::{Plant, PlantState, simulate};
fn main() {
    for preset in [Preset::Primary, Preset::Secondary] {
        let p = Patient::preset(preset);
        let plant = Plant::new(&p, DoseModel::Bolus);
        let x0 = PlantState::new(equilibrium(&p).unwrap().state);
        for r in [
            Reference::Constant(10.0),
            Reference::Constant(15.0),
            Reference::Sin,
        ] {
            let mut best = (f64::INFINITY, [0.0; 3]);
            for a in 0..4 {
                for b in 0..4 {
                    for c in 0..4 {
                        let d = [a as f64 * 5.0, b as f64 * 5.0, c as f64 * 5.0];
                        if d.iter().sum::<f64>() > 30.0 {
                            continue;
                        }
                        let mut ev = vec![];
                        for day in 0..6 {
                            for (i, t) in [480.0, 840.0, 1200.0].iter().enumerate() {
                                if d[i] > 0.0 {
                                    ev.push(DoseEvent {
                                        t_min: day as f64 * 1440.0 + t,
                                        dose_mg: d[i],
                                    });
                                }
                            }
                        }
                        let tr = simulate(&plant, x0, &ev, 6.0 * 1440.0, 1.0).unwrap();
                        let rr: Vec<f64> = tr.t_min.iter().map(|&t| r.value(t)).collect();
                        let m = metrics(&tr, &rr);
                        if m.rmse_ug_dl < best.0 {
                            best = (m.rmse_ug_dl, d);
                        }
                    }
                }
            }
            println!(
                "{:?} {} best fixed schedule {:?} rmse {:.3}",
                preset,
                r.label(),
                best.1,
                best.0
            );
        }
    }
}
