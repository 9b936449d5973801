//! The `fitted` information of `hpa trial`, patient by patient on one thread: each patient of a
//! population drawn, its day curve simulated (a week of hc20, the 7-point curve, 10 % assay
//! error, LOQ 14 nmol/L), fitted as `hpa fit` fits, and the recommended and clinical
//! controllers designed on the fit. Prints the median relative error of the fitted clearance
//! (w3, or cl_free under binding kinetics) against the truth (and of the population median, for
//! scale), the fits that failed, and the time per patient of each step (median and mean).
//!
//! `cargo run --release -p hpa-core --example fitted_arm [N] [bolus|oral] [POPULATION]`

use std::time::Instant;

use hpa_core::control::reference::Reference;
use hpa_core::control::{Controller, ControllerSettings};
use hpa_core::day_curve::{DayCurvePlan, day_curve_problem, draw_day_curve};
use hpa_core::dosing::{DoseModel, Regimen};
use hpa_core::fit::{FitSettings, fit};
use hpa_core::population::Population;
use hpa_core::trial::{Policy, trial_sim_options};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: u64 = args.get(1).map_or(100, |s| s.parse().expect("N"));
    let dm = match args.get(2).map(String::as_str) {
        Some("oral") => DoseModel::Oral,
        _ => DoseModel::Bolus,
    };
    let name = args.get(3).map_or("primary-hc", String::as_str);
    let pop = Population::builtin(name, dm).unwrap();
    let typical = pop.typical().unwrap();
    let plan = DayCurvePlan::clinic_default();
    let reference = Reference::constant(10.0).unwrap();
    let mut recommended = ControllerSettings::recommended();
    recommended.dose_model = dm;
    let Policy::Mpc(clinical) = Policy::clinical(dm, Regimen::hc20()) else {
        unreachable!()
    };
    let (mut t_curve, mut t_fit, mut t_design) = (vec![], vec![], vec![]);
    let (mut err, mut err_typical, mut failed) = (vec![], vec![], 0);
    // The clearance the kinetics draw: w3 [1/min] (linear) or cl_free [L/h] (binding).
    let clearance = if typical.specs().iter().any(|s| s.name == "w3") {
        "w3"
    } else {
        "cl_free"
    };
    let value = |p: &hpa_core::patient::Patient| {
        p.specs()
            .iter()
            .find(|s| s.name == clearance)
            .unwrap()
            .value
    };
    let seed = 1;
    for i in 1..=n {
        let (p, _) = pop.draw(seed, i).unwrap();
        let t0 = Instant::now();
        let obs = draw_day_curve(&p, dm, &plan, seed, i, trial_sim_options()).unwrap();
        let t1 = Instant::now();
        let problem = day_curve_problem(&typical, dm, &plan, obs).unwrap();
        let result = fit(&problem, &FitSettings::default());
        let t2 = Instant::now();
        let Ok(result) = result else {
            failed += 1;
            continue;
        };
        let _ = Controller::new(&result.patient, recommended.clone(), reference.clone()).unwrap();
        let _ = Controller::new(&result.patient, (*clinical).clone(), reference.clone()).unwrap();
        let t3 = Instant::now();
        t_curve.push((t1 - t0).as_secs_f64() * 1e3);
        t_fit.push((t2 - t1).as_secs_f64() * 1e3);
        t_design.push((t3 - t2).as_secs_f64() * 1e3);
        let truth = value(&p);
        err.push(((value(&result.patient) - truth) / truth).abs());
        err_typical.push(((value(&typical) - truth) / truth).abs());
    }
    println!(
        "{name}, {} doses, {n} patients (seed {seed}), {failed} fits failed",
        dm.name()
    );
    println!(
        "median |{clearance} fit - truth| / truth = {:.2} % (population median: {:.2} %)",
        100.0 * median(err),
        100.0 * median(err_typical)
    );
    let total: Vec<f64> = (0..t_fit.len())
        .map(|k| t_curve[k] + t_fit[k] + t_design[k])
        .collect();
    for (what, t) in [
        ("day curve", &t_curve),
        ("fit", &t_fit),
        ("design (recommended + clinical)", &t_design),
        ("total", &total),
    ] {
        println!(
            "{what:>32}: median {:.1} ms, mean {:.1} ms per patient",
            median(t.clone()),
            mean(t)
        );
    }
}
