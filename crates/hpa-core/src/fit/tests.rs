//! The fit against independent computations: data made by a tighter 8th-order solver on another
//! grid with seeded log-normal noise; sensitivities against an analytic solution and against
//! Richardson-extrapolated differences of a tight solve; the Laplace covariance against an
//! exactly linear-Gaussian case and a finite-difference Hessian.

use nalgebra::DMatrix;

use super::*;
use crate::dosing::{DoseEvent, DoseModel, Regimen};
use crate::kinetics::Kinetics;
use crate::model::CORTISOL;
use crate::patient::Preset;
use crate::plant::noise::GaussianNoise;
use crate::plant::simulate::{Method, Plant, PlantState, SimOptions, simulate};
use objective::FIT_OPTIONS;

const DAY: f64 = 1440.0;
const TIGHT: SimOptions = SimOptions {
    method: Method::Dop853,
    rtol: 1e-13,
    atol: 1e-15,
};

/// A day curve on the last day (clock minutes), before the 08:00 dose and after it.
const CLOCKS: [f64; 9] = [
    450.0, 540.0, 600.0, 720.0, 810.0, 900.0, 1020.0, 1170.0, 1320.0,
];

/// Measurements of `truth` on day `days` of `regimen`: a 2.5-minute grid of a tight Dop853
/// solve, with log-normal noise of cv `cv` (seeded).
fn day_curve(
    truth: &Patient,
    dm: DoseModel,
    regimen: &Regimen,
    days: u32,
    cv: f64,
    seed: u64,
) -> Vec<Observation> {
    let mut plant = Plant::new(truth, dm);
    plant.options = TIGHT;
    let x0 = PlantState::new(
        crate::design::equilibrium::equilibrium(truth)
            .unwrap()
            .state,
    );
    let t_end = f64::from(days) * DAY;
    let tr = simulate(&plant, x0, &regimen.events(days), t_end, 2.5).unwrap();
    let sigma = (1.0 + cv * cv).ln().sqrt();
    let mut noise = GaussianNoise::new(seed, sigma);
    CLOCKS
        .iter()
        .map(|c| {
            let t = f64::from(days - 1) * DAY + c;
            let row = tr.t_min.iter().position(|x| (x - t).abs() < 1e-9).unwrap();
            Observation {
                t_min: t,
                cortisol_ug_dl: tr.x[row][CORTISOL] * noise.sample().exp(),
                kind: crate::assay::MeasurementKind::SerumTotal,
                below_loq: false,
            }
        })
        .collect()
}

fn problem(
    population: &Patient,
    dm: DoseModel,
    regimen: &Regimen,
    days: u32,
    obs: Vec<Observation>,
) -> Problem {
    Problem {
        patient: population.clone(),
        dose_model: dm,
        start: Start::UntreatedEquilibrium,
        doses: regimen.events(days),
        observations: obs,
        priors: prior::default_free(dm)
            .iter()
            .map(|n| Prior::default_for(population, n).unwrap())
            .collect(),
        assay_cv: 0.1,
        options: FIT_OPTIONS,
    }
}

/// Real hydrocortisone around the seed's primary AI: half-life 1.6 h, 2 µg/dL per mg.
fn hydrocortisone_patient() -> Patient {
    let mut p = Patient::preset(Preset::Primary);
    p.set_param("w3", std::f64::consts::LN_2 / 96.0).unwrap();
    p.set_param("kappa", 2.0).unwrap();
    p
}

#[test]
fn recovers_real_hydrocortisone_kinetics_from_a_noisy_day_curve() {
    let truth = hydrocortisone_patient();
    let r = Regimen::hc20();
    let obs = day_curve(&truth, DoseModel::Bolus, &r, 3, 0.1, 11);
    let pop = Patient::preset(Preset::Primary);
    let pr = problem(&pop, DoseModel::Bolus, &r, 3, obs);
    let fit = fit(&pr, &FitSettings::default()).unwrap();
    assert!(fit.converged, "{fit:?}");
    for (e, want) in fit
        .estimates
        .iter()
        .zip([truth.model.specs()[5].value, 2.0])
    {
        let z = (e.estimate / want).ln() / e.sd_log;
        assert!(
            z.abs() < 3.0,
            "{}: {} vs {want}, sd {}",
            e.prior.name,
            e.estimate,
            e.sd_log
        );
        assert!(e.rse_percent() < 25.0, "{e:?}");
    }
    let hl = half_life_min(&fit.patient).unwrap();
    assert!((hl / 96.0 - 1.0).abs() < 0.2, "half-life {hl} min");
    assert!(fit.rmse_ug_dl < 0.3 * fit.population_rmse_ug_dl, "{fit:?}");
    assert!(fit.warnings.is_empty(), "{:?}", fit.warnings);
}

#[test]
fn the_oral_fit_stays_off_the_flip_flop_branch() {
    let mut truth = hydrocortisone_patient();
    truth.set_param("ka", 0.025).unwrap();
    truth.set_param("kappa", 2.4).unwrap();
    let r = Regimen::hc20();
    let obs = day_curve(&truth, DoseModel::Oral, &r, 2, 0.05, 5);
    let pr = problem(
        &Patient::preset(Preset::Primary),
        DoseModel::Oral,
        &r,
        2,
        obs,
    );
    let fit = fit(&pr, &FitSettings::default()).unwrap();
    // The mirror start was tried, and the estimate keeps absorption faster than elimination.
    assert_eq!(fit.starts, 3);
    let w3 = fit.estimates[0].estimate;
    let ka = fit.estimates[2].estimate;
    assert!(ka > 2.0 * w3, "ka {ka} w3 {w3}");
    assert!((ka / 0.025).ln().abs() < 0.4, "ka {ka}");
    assert!(
        !fit.warnings
            .iter()
            .any(|w| matches!(w, FitWarning::FlipFlop { .. }))
    );
}

/// Primary AI without ACTH-driven cortisol (k2 = 0): cortisol decays as e^(−w3 t) and each
/// bolus adds kappa·D, so cortisol and its sensitivities are known in closed form.
fn linear_case() -> (Patient, Vec<DoseEvent>) {
    let mut p = Patient::preset(Preset::Primary);
    p.set_param("k2", 0.0).unwrap();
    p.set_param("w3", 0.006).unwrap();
    p.set_param("kappa", 1.7).unwrap();
    (p, Regimen::hc20().events(1))
}

#[test]
fn sensitivities_match_the_closed_form_solution() {
    let (p, doses) = linear_case();
    let obs: Vec<Observation> = CLOCKS
        .iter()
        .map(|&t| Observation {
            t_min: t,
            cortisol_ug_dl: 1.0,
            kind: crate::assay::MeasurementKind::SerumTotal,
            below_loq: false,
        })
        .collect();
    let mut pr = problem(&p, DoseModel::Bolus, &Regimen::hc20(), 1, obs);
    pr.start = Start::State(PlantState::new([1.0, 1.0, 2.0]));
    pr.doses = doses.clone();
    let phi = pr.phi_median();
    let s = pr.log_sensitivities(&phi, objective::FD_STEP).unwrap();
    let (w3, kappa) = (0.006, 1.7);
    let mut worst: f64 = 0.0;
    for (i, o) in pr.observations.iter().enumerate() {
        let t = o.t_min;
        // x3 = 2 e^(−w3 t) + Σ_{td < t} kappa D e^(−w3 (t − td)).
        let mut x3 = 2.0 * (-w3 * t).exp();
        let mut dx_dw3 = -2.0 * t * (-w3 * t).exp();
        let mut dose_part = 0.0;
        for d in doses.iter().filter(|d| d.t_min < t) {
            let e = kappa * d.dose_mg * (-w3 * (t - d.t_min)).exp();
            x3 += e;
            dose_part += e;
            dx_dw3 -= (t - d.t_min) * e;
        }
        let exact = [w3 * dx_dw3 / x3, dose_part / x3];
        for j in 0..2 {
            let err = (s[(i, j)] - exact[j]).abs();
            worst = worst.max(err / exact[j].abs().max(1e-3));
            assert!(
                err < 1e-6 * exact[j].abs().max(1e-3),
                "t {t} j {j}: {} vs {}",
                s[(i, j)],
                exact[j]
            );
        }
    }
    eprintln!("sensitivities vs the closed form: {worst:.1e} relative");
}

#[test]
fn sensitivities_match_richardson_differences_of_a_tight_solve() {
    let truth = hydrocortisone_patient();
    let r = Regimen::hc20();
    let obs = day_curve(&truth, DoseModel::Oral, &r, 2, 0.1, 3);
    let pr = problem(
        &Patient::preset(Preset::Primary),
        DoseModel::Oral,
        &r,
        2,
        obs,
    );
    let phi = pr.phi_median().add_scalar(0.2);
    let fast = pr.log_sensitivities(&phi, objective::FD_STEP).unwrap();
    let mut tight = pr.clone();
    tight.options = TIGHT;
    let d1 = tight.log_sensitivities(&phi, 2e-2).unwrap();
    let d2 = tight.log_sensitivities(&phi, 1e-2).unwrap();
    let rich = (&d2 * 4.0 - &d1) / 3.0;
    let err = (&fast - &rich).amax() / rich.amax();
    eprintln!("sensitivities vs Richardson of a tight solve: {err:.1e} relative");
    assert!(err < 1e-5, "relative error {err:e}\n{fast}\n{rich}");
}

#[test]
fn laplace_is_exact_in_a_linear_gaussian_case() {
    // With k2 = 0 and no cortisol before the first dose, ln f = ln kappa + ln S(t): the
    // posterior of ln kappa is exactly normal with precision n/σ² + 1/ω².
    let (p, doses) = linear_case();
    let mut g = GaussianNoise::new(2, 1.0);
    let obs: Vec<Observation> = CLOCKS[1..]
        .iter()
        .map(|&t| Observation {
            t_min: t,
            cortisol_ug_dl: 5.0 * (0.3 * g.sample()).exp(),
            kind: crate::assay::MeasurementKind::SerumTotal,
            below_loq: false,
        })
        .collect();
    let mut pr = problem(&p, DoseModel::Bolus, &Regimen::hc20(), 1, obs.clone());
    pr.start = Start::State(PlantState::new([1.0, 1.0, 0.0]));
    pr.doses = doses.clone();
    pr.priors.truncate(0);
    pr.priors.push(Prior::default_for(&p, "kappa").unwrap());
    let fit = fit(&pr, &FitSettings::default()).unwrap();
    let (s, w) = (pr.sigma(), pr.priors[0].omega());
    let precision = obs.len() as f64 / (s * s) + 1.0 / (w * w);
    // ln S(t) = ln f(t) − ln kappa at the prior median kappa = 1.7.
    let lf = pr.log_prediction(&pr.phi_median()).unwrap();
    let data: f64 = obs
        .iter()
        .zip(lf.iter())
        .map(|(o, l)| o.cortisol_ug_dl.ln() - (l - 1.7f64.ln()))
        .sum();
    let mean = (data / (s * s) + 1.7f64.ln() / (w * w)) / precision;
    assert!((fit.phi[0] - mean).abs() < 1e-6, "{} vs {mean}", fit.phi[0]);
    let sd = precision.sqrt().recip();
    assert!(
        (fit.estimates[0].sd_log / sd - 1.0).abs() < 1e-5,
        "{:?} vs {sd}",
        fit.estimates[0]
    );
}

#[test]
fn the_gauss_newton_hessian_matches_a_finite_difference_hessian() {
    let truth = hydrocortisone_patient();
    let r = Regimen::hc20();
    let obs = day_curve(&truth, DoseModel::Bolus, &r, 2, 0.1, 4);
    let pr = problem(
        &Patient::preset(Preset::Primary),
        DoseModel::Bolus,
        &r,
        2,
        obs,
    );
    let fit = fit(&pr, &FitSettings::default()).unwrap();
    let gn = fit.covariance.clone().try_inverse().unwrap();
    // ½ J(φ) has Hessian JᵀJ + Σ rᵢ ∇²rᵢ; central second differences with h = 0.02.
    let h = 0.02;
    let f = |d: &[(usize, f64)]| {
        let mut x = fit.phi.clone();
        for (j, v) in d {
            x[*j] += v;
        }
        0.5 * pr.objective(&x).unwrap()
    };
    let p = fit.phi.len();
    let mut fd = DMatrix::zeros(p, p);
    for i in 0..p {
        for j in 0..p {
            fd[(i, j)] = (f(&[(i, h), (j, h)]) - f(&[(i, h), (j, -h)]) - f(&[(i, -h), (j, h)])
                + f(&[(i, -h), (j, -h)]))
                / (4.0 * h * h);
        }
    }
    let rel = (&gn - &fd).norm() / fd.norm();
    eprintln!("Gauss-Newton vs finite-difference Hessian: {rel:.1e} relative");
    assert!(rel < 0.1, "relative difference {rel}\nGN {gn}\nFD {fd}");
}

#[test]
fn nmol_per_litre_values_fitted_as_micrograms_are_flagged() {
    let truth = hydrocortisone_patient();
    let r = Regimen::hc20();
    let mut obs = day_curve(&truth, DoseModel::Bolus, &r, 2, 0.1, 8);
    for o in &mut obs {
        o.cortisol_ug_dl *= 27.59;
    }
    let pr = problem(
        &Patient::preset(Preset::Primary),
        DoseModel::Bolus,
        &r,
        2,
        obs,
    );
    let fit = fit(&pr, &FitSettings::default()).unwrap();
    // The curve's shape fits (kappa absorbs the factor 27.59), but kappa is implausible.
    assert!(
        fit.warnings
            .iter()
            .any(|w| matches!(w, FitWarning::FarFromPrior { name, .. } if name == "kappa")),
        "{:?}",
        fit.warnings
    );
}

#[test]
fn too_few_measurements_and_bad_values_are_input_errors() {
    let p = Patient::preset(Preset::Primary);
    let obs = vec![
        Observation {
            t_min: 600.0,
            cortisol_ug_dl: 5.0,
            kind: crate::assay::MeasurementKind::SerumTotal,
            below_loq: false,
        },
        Observation {
            t_min: 700.0,
            cortisol_ug_dl: 4.0,
            kind: crate::assay::MeasurementKind::SerumTotal,
            below_loq: false,
        },
    ];
    let pr = problem(&p, DoseModel::Bolus, &Regimen::hc20(), 1, obs.clone());
    let e = fit(&pr, &FitSettings::default()).unwrap_err().to_string();
    assert!(e.contains("at least 3"), "{e}");
    let mut pr = problem(&p, DoseModel::Bolus, &Regimen::hc20(), 1, obs);
    pr.observations.push(Observation {
        t_min: 800.0,
        cortisol_ug_dl: -1.0,
        kind: crate::assay::MeasurementKind::SerumTotal,
        below_loq: false,
    });
    assert!(fit(&pr, &FitSettings::default()).is_err());
    pr.observations[2].cortisol_ug_dl = 3.0;
    pr.priors.push(pr.priors[0].clone());
    assert!(
        fit(&pr, &FitSettings::default())
            .unwrap_err()
            .to_string()
            .contains("twice")
    );
}

/// A `problem` of `preset` with the free parameters `names` (default priors) and its day
/// curve on day 2 of hc20.
fn hc_problem(names: &[&str], dm: DoseModel, obs: Vec<Observation>) -> Problem {
    let pop = Patient::preset(Preset::PrimaryHc)
        .with_kinetics(Kinetics::Linear)
        .unwrap();
    let mut pr = problem(&pop, dm, &Regimen::hc20(), 2, obs);
    pr.priors = names
        .iter()
        .map(|n| Prior::default_for(&pop, n).unwrap())
        .collect();
    pr
}

#[test]
fn a_flat_curve_warns_that_w3_and_kappa_are_not_identifiable() {
    // 5 µg/dL all day on 20 mg/day: only the mean level is seen, which a long half-life with a
    // small kappa gives as well as any other pair on one curve.
    let obs: Vec<Observation> = CLOCKS
        .iter()
        .map(|c| Observation::measured(DAY + c, 5.0))
        .collect();
    let pr = hc_problem(&["w3", "kappa"], DoseModel::Bolus, obs);
    let f = fit(&pr, &FitSettings::default()).unwrap();
    let r = f.correlation[(0, 1)];
    assert!(r.abs() >= CORRELATION_LIMIT, "correlation {r}");
    assert!(
        f.warnings
            .iter()
            .any(|w| matches!(w, FitWarning::Correlated { a, b, .. }
            if a == "w3" && b == "kappa")),
        "{:?}",
        f.warnings
    );
    let text = f
        .warnings
        .iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join("\n");
    assert!(text.contains("not identifiable separately"), "{text}");
    // Numbers as a person reads them: no exponent form of ordinary values.
    assert!(!text.contains("e-1") && !text.contains("e0"), "{text}");
}

#[test]
fn the_interval_of_a_bounded_parameter_stays_inside_its_domain() {
    // kappa and F enter only as their product: the data cannot split them, and F's interval
    // on the log scale would pass F's upper end 1.5.
    let truth = Patient::preset(Preset::PrimaryHc)
        .with_kinetics(Kinetics::Linear)
        .unwrap();
    let obs = day_curve(&truth, DoseModel::Oral, &Regimen::hc20(), 2, 0.1, 21);
    let pr = hc_problem(&["w3", "kappa", "F"], DoseModel::Oral, obs);
    let f = fit(&pr, &FitSettings::default()).unwrap();
    let e = &f.estimates[2];
    assert_eq!(e.domain_upper, Some(1.5));
    let (lo, hi) = e.ci95();
    assert!(
        lo > 0.0 && lo < e.estimate && e.estimate < hi && hi < 1.5,
        "{lo} {hi} {e:?}"
    );
    // The plain log-normal interval would have left the domain.
    let plain = e.estimate * (uncertainty::Z95 * e.sd_log).exp();
    assert!(plain > 1.5, "{plain}");
    assert!(
        f.warnings
            .iter()
            .any(|w| matches!(w, FitWarning::Correlated { a, b, .. }
            if a == "kappa" && b == "F")),
        "{:?}",
        f.warnings
    );
}

#[test]
fn errors_name_the_parameter_or_setting_at_fault() {
    let truth = Patient::preset(Preset::PrimaryHc)
        .with_kinetics(Kinetics::Linear)
        .unwrap();
    let obs = day_curve(&truth, DoseModel::Bolus, &Regimen::hc20(), 2, 0.1, 22);
    // psi = 1 sits at the top of its domain [0, 1]: a prior centred there cannot be fitted.
    let e = fit(
        &hc_problem(&["psi"], DoseModel::Bolus, obs.clone()),
        &FitSettings::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("`psi`") && e.contains("end of its search range"),
        "{e}"
    );
    // An assay far more precise than any: named, with the accepted range.
    let mut pr = hc_problem(&["w3", "kappa"], DoseModel::Bolus, obs.clone());
    pr.assay_cv = 1e-9;
    let e = fit(&pr, &FitSettings::default()).unwrap_err().to_string();
    assert!(
        e.contains("assay cv") && e.contains("1e-9") && e.contains("0.005"),
        "{e}"
    );
    // Too many free parameters: refused before any work.
    let names: Vec<&str> = ["w3", "kappa", "k0", "k1", "k2", "w1", "w2"].to_vec();
    let pr = hc_problem(&names, DoseModel::Bolus, obs.clone());
    let e = fit(&pr, &FitSettings::default()).unwrap_err().to_string();
    assert!(e.contains("7 named") && e.contains("at most 6"), "{e}");
    // A fixed parameter so extreme that nothing can be simulated: the failure says where.
    let mut pr = hc_problem(&["w3", "kappa"], DoseModel::Bolus, obs);
    pr.patient.set_param("w1", 1e12).unwrap();
    let e = fit(&pr, &FitSettings::default()).unwrap_err().to_string();
    assert!(
        e.contains("w3, kappa") && e.contains("could not be simulated") && e.contains("presets"),
        "{e}"
    );
}

#[test]
fn a_cancelled_fit_stops_with_cancelled() {
    let truth = Patient::preset(Preset::PrimaryHc)
        .with_kinetics(Kinetics::Linear)
        .unwrap();
    let obs = day_curve(&truth, DoseModel::Bolus, &Regimen::hc20(), 2, 0.1, 23);
    let pr = hc_problem(&["w3", "kappa"], DoseModel::Bolus, obs);
    let token = crate::Cancel::new();
    token.cancel();
    assert_eq!(
        token.run(|| fit(&pr, &FitSettings::default())).unwrap_err(),
        HpaError::Cancelled
    );
    // The same fit outside the token succeeds.
    assert!(fit(&pr, &FitSettings::default()).is_ok());
}

/// The search's loose integration ([`objective::SEARCH_OPTIONS`]) does not move the estimate: the
/// same noisy day curves fitted with a search at Dop853 rtol 1e-10 give estimates within 1 % of
/// their posterior sd and the same objective, under binding kinetics with oral doses (three
/// free parameters) and linear kinetics with bolus doses.
#[test]
fn the_loose_search_finds_the_estimate_of_a_tight_search() {
    let tight_search = FitSettings {
        search: SimOptions {
            method: Method::Dop853,
            rtol: 1e-10,
            atol: 1e-12,
        },
        ..FitSettings::default()
    };
    let mut binding = Patient::preset(Preset::PrimaryHc);
    binding.set_param("cl_free", 260.0).unwrap();
    binding.set_param("ka", 0.03).unwrap();
    let cases = [
        (binding, Patient::preset(Preset::PrimaryHc), DoseModel::Oral),
        (
            hydrocortisone_patient(),
            Patient::preset(Preset::Primary),
            DoseModel::Bolus,
        ),
    ];
    for (truth, population, dm) in cases {
        let r = Regimen::hc20();
        for seed in [5, 6] {
            let obs = day_curve(&truth, dm, &r, 3, 0.1, seed);
            let pr = Problem {
                priors: prior::default_free_for(&population.kinetics, dm)
                    .iter()
                    .map(|n| Prior::default_for(&population, n).unwrap())
                    .collect(),
                ..problem(&Patient::preset(Preset::Primary), dm, &r, 3, obs)
            };
            let pr = Problem {
                patient: population.clone(),
                ..pr
            };
            let loose = fit(&pr, &FitSettings::default()).unwrap();
            let tight = fit(&pr, &tight_search).unwrap();
            for (j, e) in tight.estimates.iter().enumerate() {
                let shift = (loose.phi[j] - tight.phi[j]).abs() / e.sd_log;
                assert!(shift < 0.01, "{dm:?} seed {seed} {}: {shift}", e.prior.name);
            }
            assert!(
                (loose.objective - tight.objective).abs() < 1e-4,
                "{dm:?} seed {seed}: {} vs {}",
                loose.objective,
                tight.objective
            );
            // The same verdicts: converged, and the same kinds of warning.
            assert_eq!(loose.converged, tight.converged, "{dm:?} seed {seed}");
            let kinds = |f: &FitResult| {
                f.warnings
                    .iter()
                    .map(std::mem::discriminant)
                    .collect::<Vec<_>>()
            };
            assert_eq!(kinds(&loose), kinds(&tight), "{dm:?} seed {seed}");
        }
    }
}
