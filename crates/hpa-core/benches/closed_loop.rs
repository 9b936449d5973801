//! Benchmark: one 6-day closed loop per controller preset (primary AI, reference 10 µg/dL,
//! bolus doses), 1-minute plant samples; the numbers are in docs/mpc.md.

use criterion::{Criterion, criterion_group, criterion_main};
use hpa_core::closed_loop::run_closed_loop;
use hpa_core::control::reference::Reference;
use hpa_core::control::{ControllerSettings, Scenario};
use hpa_core::patient::{Patient, Preset};

fn bench(c: &mut Criterion) {
    let p = Patient::preset(Preset::Primary);
    let r = Reference::Constant(10.0);
    let six_days = Scenario::paper(6);
    for cfg in [
        ControllerSettings::paper(),
        ControllerSettings::recommended(),
    ] {
        c.bench_function(
            &format!("closed_loop_6d_primary_ref10_{}", cfg.preset.name()),
            |b| b.iter(|| run_closed_loop(&p, &cfg, &six_days, &r).unwrap()),
        );
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
