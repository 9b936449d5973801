//! The error the trial's integrator tolerance costs: every patient of a population run under
//! hc20, the recommended MPC and the clinical design by Dopri5 at candidate tolerances and by
//! Dop853 at rtol 1e-12 (the reference); the
//! largest per-patient difference of each metric, the difference of the cohort means, and the
//! time per run. `cargo run --release -p hpa-core --example trial_tolerance [N]`

use std::time::Instant;

use hpa_core::control::ControllerSettings;
use hpa_core::control::reference::Reference;
use hpa_core::dosing::{DoseModel, Regimen};
use hpa_core::plant::simulate::{Method, SimOptions};
use hpa_core::population::Population;
use hpa_core::trial::{Limits, PatientMetrics, Policy, TrialSetup, run_patient, untreated_state};

fn setup(dose_model: DoseModel, method: Method, rtol: f64, atol: f64) -> TrialSetup {
    TrialSetup {
        days: 6,
        reference: Reference::constant(10.0).unwrap(),
        dose_model,
        limits: Limits {
            max_dose_mg: 15.0,
            daily_max_mg: 30.0,
            dose_step_mg: 5.0,
        },
        sample_clock_min: vec![],
        profile_clock_min: vec![],
        sim: SimOptions { method, rtol, atol },
        clinical: Default::default(),
    }
}

fn fields(m: &PatientMetrics) -> [f64; 8] {
    [
        m.rmse_ug_dl,
        m.time_in_range,
        m.time_below_3,
        m.mean_daily_mg,
        m.waking_time_below_3,
        m.time_below_zone,
        m.time_above_zone,
        m.time_above_25,
    ]
}

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(100);
    for dm in [DoseModel::Bolus, DoseModel::Oral] {
        println!("{} doses:", dm.name());
        study(n, dm);
    }
}

fn study(n: u64, dm: DoseModel) {
    let pop = Population::builtin("primary-hc", dm).unwrap();
    let mut mpc = ControllerSettings::recommended();
    mpc.dose_model = dm;
    let policies = [
        ("hc20", Policy::Regimen(Regimen::hc20())),
        ("recommended", Policy::Mpc(Box::new(mpc))),
        ("clinical", Policy::clinical(dm, Regimen::hc20())),
    ];
    // The reference first: Dop853 at rtol 1e-12, then Dopri5 (the trial's method).
    let tols = [
        (Method::Dop853, 1e-12, 1e-14),
        (Method::Dopri5, 1e-10, 1e-12),
        (Method::Dopri5, 1e-8, 1e-10),
        (Method::Dopri5, 1e-6, 1e-9),
        (Method::Dopri5, 1e-5, 1e-8),
        (Method::Dopri5, 1e-4, 1e-7),
    ];
    for (name, policy) in &policies {
        let mut runs: Vec<Vec<[f64; 8]>> = Vec::new();
        let mut doses_differ = vec![0usize; tols.len()];
        let mut reference_doses = Vec::new();
        for (j, (method, rtol, atol)) in tols.iter().enumerate() {
            let s = setup(dm, *method, *rtol, *atol);
            let start = Instant::now();
            let mut v = Vec::new();
            for i in 1..=n {
                let (p, _) = pop.draw(1, i).unwrap();
                let x0 = untreated_state(&p).unwrap();
                let r = run_patient(&p, x0, policy, &s).unwrap();
                v.push(fields(&r.metrics));
                if j == 0 {
                    reference_doses.push(r.doses.clone());
                } else if r.doses != reference_doses[(i - 1) as usize] {
                    doses_differ[j] += 1;
                }
            }
            let ms = start.elapsed().as_secs_f64() * 1e3 / n as f64;
            let reference = runs.first().unwrap_or(&v);
            let mut max_d = [0.0f64; 8];
            let mut mean_d = [0.0f64; 8];
            for (a, b) in v.iter().zip(reference) {
                for k in 0..8 {
                    max_d[k] = max_d[k].max((a[k] - b[k]).abs());
                    mean_d[k] += (a[k] - b[k]) / n as f64;
                }
            }
            println!(
                "{name:12} {method:?} rtol {rtol:.0e}: {ms:6.2} ms/patient; max |d| rmse {:.1e} µg/dL, TIR {:.1e}, below-3 {:.1e}, daily {:.1e} mg, waking below-3 {:.1e}, below zone {:.1e}, above zone {:.1e}, above 25 {:.1e}; |d mean| rmse {:.1e}, TIR {:.1e}; dose schedules differing {}/{n}",
                max_d[0],
                max_d[1],
                max_d[2],
                max_d[3],
                max_d[4],
                max_d[5],
                max_d[6],
                max_d[7],
                mean_d[0].abs(),
                mean_d[1].abs(),
                doses_differ[j]
            );
            runs.push(v);
        }
    }
}
