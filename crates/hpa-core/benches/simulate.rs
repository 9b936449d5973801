//! Benchmark: a 6-day simulation of the seed's hc20 standard therapy (12/4/4 mg at
//! 08:00/14:00/20:00), 1-minute samples, default Dopri5 at rtol 1e-10.

use criterion::{Criterion, criterion_group, criterion_main};
use hpa_core::design::equilibrium::equilibrium;
use hpa_core::dosing::{DoseModel, Regimen};
use hpa_core::patient::{Patient, Preset};
use hpa_core::plant::simulate::{Plant, PlantState, simulate};

fn bench(c: &mut Criterion) {
    for preset in [Preset::Primary, Preset::Secondary, Preset::Normal] {
        let p = Patient::preset(preset);
        let x0 = PlantState::new(equilibrium(&p).unwrap().state);
        let events = Regimen::hc20().events(6);
        for dm in [DoseModel::Bolus, DoseModel::Oral] {
            let plant = Plant::new(&p, dm);
            c.bench_function(
                &format!("simulate_6d_hc20_{}_{}", preset.name(), dm.name()),
                |b| b.iter(|| simulate(&plant, x0, &events, 6.0 * 1440.0, 1.0).unwrap()),
            );
        }
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
