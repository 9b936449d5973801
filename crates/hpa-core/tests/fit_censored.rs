//! Values below the limit of quantification (LOQ), against data made independently of the fit:
//! day curves of a tight 8th-order solve on a 2.5-minute grid with seeded log-normal assay
//! noise, whose troughs the assay reports as "< LOQ". Entering such a trough at the limit biases
//! the fit; Beal's M3 likelihood does not, and its 95 % intervals keep their coverage.

use hpa_core::design::equilibrium::equilibrium;
use hpa_core::dosing::{DoseModel, Regimen};
use hpa_core::fit::{FIT_OPTIONS, FitResult, FitSettings, Observation, Prior, Problem, Start, fit};
use hpa_core::kinetics::Kinetics;
use hpa_core::patient::{Patient, Preset};
use hpa_core::plant::noise::GaussianNoise;
use hpa_core::plant::simulate::{Method, Plant, PlantState, SimOptions, simulate};

const DAY: f64 = 1440.0;
/// The day curve: 07:30 before the morning dose, then 09:00 … 23:30 (the late evening trough).
const CLOCKS: [f64; 9] = [
    450.0, 540.0, 600.0, 720.0, 810.0, 900.0, 1080.0, 1260.0, 1410.0,
];
const TIGHT: SimOptions = SimOptions {
    method: Method::Dop853,
    rtol: 1e-13,
    atol: 1e-15,
};
const DAYS: u32 = 3;
const CV: f64 = 0.1;

/// True cortisol of `p` at the clocks of day 3 on hc20, from a tight solve on a 2.5-min grid.
fn truth_curve(p: &Patient) -> Vec<f64> {
    let mut plant = Plant::new(p, DoseModel::Bolus);
    plant.options = TIGHT;
    let x0 = PlantState::new(equilibrium(p).unwrap().state);
    let tr = simulate(
        &plant,
        x0,
        &Regimen::hc20().events(DAYS),
        f64::from(DAYS) * DAY,
        2.5,
    )
    .unwrap();
    CLOCKS
        .iter()
        .map(|c| {
            let t = f64::from(DAYS - 1) * DAY + c;
            let row = tr.t_min.iter().position(|x| (x - t).abs() < 1e-9).unwrap();
            tr.x[row][2]
        })
        .collect()
}

/// The fit of `obs` for the primary-hc preset with w3 and kappa free under priors of cv `cv`.
fn fit_of(obs: Vec<Observation>, cv: f64) -> FitResult {
    let pop = Patient::preset(Preset::PrimaryHc)
        .with_kinetics(Kinetics::Linear)
        .unwrap();
    let priors = ["w3", "kappa"]
        .iter()
        .map(|n| Prior {
            cv,
            ..Prior::default_for(&pop, n).unwrap()
        })
        .collect();
    let pr = Problem {
        patient: pop,
        dose_model: DoseModel::Bolus,
        start: Start::UntreatedEquilibrium,
        doses: Regimen::hc20().events(DAYS),
        observations: obs,
        priors,
        assay_cv: CV,
        options: FIT_OPTIONS,
    };
    fit(&pr, &FitSettings::default()).unwrap()
}

/// Measurements of the true curve with noise; those below `loq` reported censored (M3) or
/// entered at the limit.
fn observations(truth: &[f64], loq: f64, g: &mut GaussianNoise, censor: bool) -> Vec<Observation> {
    CLOCKS
        .iter()
        .zip(truth)
        .map(|(c, y)| {
            let t = f64::from(DAYS - 1) * DAY + c;
            let measured = y * g.sample().exp();
            match (measured < loq, censor) {
                (true, true) => Observation::below(t, loq),
                (true, false) => Observation::measured(t, loq),
                (false, _) => Observation::measured(t, measured),
            }
        })
        .collect()
}

fn patient(w3: f64, kappa: f64) -> Patient {
    let mut p = Patient::preset(Preset::PrimaryHc)
        .with_kinetics(Kinetics::Linear)
        .unwrap();
    p.set_param("w3", w3).unwrap();
    p.set_param("kappa", kappa).unwrap();
    p
}

#[test]
fn a_trough_below_the_limit_is_censored_not_taken_at_the_limit() {
    // A patient with a 1.5-h half-life and 2 µg/dL per mg: the morning and the late-evening
    // troughs lie below 14 nmol/L = 0.507 µg/dL.
    let truth_values = [std::f64::consts::LN_2 / 90.0, 2.0];
    let truth = patient(truth_values[0], truth_values[1]);
    let curve = truth_curve(&truth);
    let loq = 14.0 / 27.59;
    let below = curve.iter().filter(|y| **y < loq).count();
    assert!((1..=2).contains(&below), "{curve:?}");
    let seed = 4;
    let at_limit = fit_of(
        observations(&curve, loq, &mut GaussianNoise::new(seed, sigma()), false),
        1.0,
    );
    let m3 = fit_of(
        observations(&curve, loq, &mut GaussianNoise::new(seed, sigma()), true),
        1.0,
    );
    for (j, want) in truth_values.iter().enumerate() {
        let e = &m3.estimates[j];
        let (lo, hi) = e.ci95();
        assert!(
            lo < *want && *want < hi,
            "M3 {}: {lo}..{hi} vs {want}",
            e.prior.name
        );
    }
    // Entered at the limit, the troughs pull the fit: w3 further from the truth than M3's.
    let err = |f: &FitResult, j: usize| (f.estimates[j].estimate / truth_values[j]).ln();
    eprintln!(
        "at the limit: w3 {:+.0} %, kappa {:+.0} %; M3: w3 {:+.0} %, kappa {:+.0} %",
        100.0 * err(&at_limit, 0).exp_m1(),
        100.0 * err(&at_limit, 1).exp_m1(),
        100.0 * err(&m3, 0).exp_m1(),
        100.0 * err(&m3, 1).exp_m1()
    );
    assert!(err(&at_limit, 0).abs() > err(&m3, 0).abs());
    let (lo, hi) = at_limit.estimates[0].ci95();
    assert!(
        hi < truth_values[0],
        "at the limit, w3's interval {lo}..{hi} excludes the truth"
    );
}

fn sigma() -> f64 {
    (1.0 + CV * CV).ln().sqrt()
}

/// Truths drawn from the fit's own prior (cv 0.3 around primary-hc), so that the Laplace
/// posterior's 95 % intervals should cover the truth 95 % of the time; each curve's LOQ is the
/// true value at its second-lowest sample (fixed by the truth, not by the noise), so most curves
/// have one or two censored troughs. Counted over the curves with 1–2 censored values.
#[test]
fn intervals_keep_their_coverage_on_curves_with_censored_troughs() {
    let prior_cv = 0.3;
    let omega = (1.0f64 + prior_cv * prior_cv).ln().sqrt();
    let pop = Patient::preset(Preset::PrimaryHc)
        .with_kinetics(Kinetics::Linear)
        .unwrap();
    let medians: Vec<f64> = ["w3", "kappa"]
        .iter()
        .map(|n| Prior::default_for(&pop, n).unwrap().median)
        .collect();
    let mut draw = GaussianNoise::new(2024, 1.0);
    let mut noise = GaussianNoise::new(7, sigma());
    let (mut fits, mut covered, mut counts) = (0usize, [0usize; 2], [0usize; 4]);
    while fits < 120 {
        let truth_values = [
            medians[0] * (omega * draw.sample()).exp(),
            medians[1] * (omega * draw.sample()).exp(),
        ];
        let curve = truth_curve(&patient(truth_values[0], truth_values[1]));
        let mut sorted = curve.clone();
        sorted.sort_by(f64::total_cmp);
        let loq = sorted[1];
        let obs = observations(&curve, loq, &mut noise, true);
        let n_below = obs.iter().filter(|o| o.below_loq).count();
        counts[n_below.min(3)] += 1;
        if !(1..=2).contains(&n_below) {
            continue;
        }
        let f = fit_of(obs, prior_cv);
        fits += 1;
        for j in 0..2 {
            let (lo, hi) = f.estimates[j].ci95();
            covered[j] += usize::from(lo <= truth_values[j] && truth_values[j] <= hi);
        }
    }
    let share = |c: usize| c as f64 / fits as f64;
    eprintln!(
        "censored troughs per curve (0, 1, 2, 3+): {counts:?}; 95 % interval coverage over \
         {fits} fits: w3 {:.3}, kappa {:.3}",
        share(covered[0]),
        share(covered[1])
    );
    for (j, name) in ["w3", "kappa"].iter().enumerate() {
        let c = share(covered[j]);
        assert!((0.90..=0.98).contains(&c), "{name}: coverage {c}");
    }
}
