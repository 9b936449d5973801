//! Equilibria against an independent computation: each 3-state model reduces to one scalar
//! equation in cortisol, whose roots are bracketed on a fine grid and refined by bisection.
//! Under binding kinetics (the `-hc` presets) the cortisol balance is the body's: the secretion
//! k2·x2 counted in V = 1000/kappa dL equals the clearance of free cortisol, cl_free·F(x3).

use hpa_core::design::equilibrium::{eigenvalues, equilibrium};
use hpa_core::model::SeedModel;
use hpa_core::patient::{Patient, Preset};

/// All positive roots of `g` on (lo, hi) by sign changes on a log grid and bisection.
fn roots(g: impl Fn(f64) -> f64, lo: f64, hi: f64) -> Vec<f64> {
    let n = 20_000;
    let xs: Vec<f64> = (0..=n)
        .map(|i| lo * (hi / lo).powf(i as f64 / n as f64))
        .collect();
    let mut out = Vec::new();
    for w in xs.windows(2) {
        let (mut a, mut b) = (w[0], w[1]);
        if g(a).signum() == g(b).signum() {
            continue;
        }
        for _ in 0..200 {
            let m = 0.5 * (a + b);
            if g(m).signum() == g(a).signum() {
                a = m
            } else {
                b = m
            }
        }
        out.push(0.5 * (a + b));
    }
    out
}

fn cortisol_roots(preset: Preset) -> Vec<f64> {
    let p = Patient::preset(preset);
    let c = p.circadian.daily_mean();
    // Eliminate CRH and ACTH with dACTH/dt = 0 and dcort/dt = 0, leaving dCRH/dt as g(cort).
    let sp: std::collections::HashMap<&str, f64> =
        p.specs().iter().map(|s| (s.name, s.value)).collect();
    match preset {
        Preset::Normal => {
            let (a0, a1, a2, a3, a4, a5, mu) = (
                sp["a0"], sp["a1"], sp["a2"], sp["a3"], sp["a4"], sp["a5"], sp["mu"],
            );
            let (w1, w2, w3) = (sp["w1"], sp["w2"], sp["w3"]);
            roots(
                |x3| {
                    let acth = (w3 * x3 / a5).sqrt();
                    let crh = w2 * acth * (1.0 + a4 * x3) / a3;
                    a0 + c * a1 / (1.0 + a2 * x3 * x3) * crh / (mu + crh) - w1 * crh
                },
                1e-6,
                1e3,
            )
        }
        _ => {
            let (k0, k1, k2, w1, w2) = (sp["k0"], sp["k1"], sp["k2"], sp["w1"], sp["w2"]);
            // ACTH at which the cortisol equation balances at x3.
            let acth: Box<dyn Fn(f64) -> f64> = match sp.get("w3") {
                Some(&w3) => Box::new(move |x3| w3 * x3 / k2),
                None => {
                    let (cbg, kd) = (sp["cbg"] / 27.59, sp["kd_cbg"] / 27.59);
                    let (a, cl_dl_min) = (1.0 + sp["n_alb"], sp["cl_free"] * 10.0 / 60.0);
                    let v_dl = 1000.0 / p.dose.kappa;
                    Box::new(move |x3| {
                        // Free cortisol: the positive root of a·F² + (a·kd + cbg − x3)·F − x3·kd.
                        let b = a * kd + cbg - x3;
                        let free = 2.0 * x3 * kd / (b + (b * b + 4.0 * a * x3 * kd).sqrt());
                        cl_dl_min * free / (v_dl * k2)
                    })
                }
            };
            let (rho, psi, alpha, gamma, cc, c3) = (
                sp["rho"],
                sp["psi"],
                sp["alpha"],
                sp["gamma"],
                sp["c"],
                sp["c3"],
            );
            roots(
                |x3| {
                    let x2 = acth(x3);
                    let x1 = w2 * x2
                        / (k1 * (1.0 - rho * x3.powf(alpha) / (x3.powf(alpha) + cc.powf(alpha))));
                    k0 * (1.0 - psi * x3.powf(gamma) / (x3.powf(gamma) + c3.powf(gamma))) * x3 + c
                        - w1 * x1
                },
                1e-6,
                1e3,
            )
        }
    }
}

#[test]
fn newton_finds_the_unique_positive_root_with_tiny_residual() {
    for preset in Preset::ALL {
        let p = Patient::preset(preset);
        let eq = equilibrium(&p).unwrap();
        assert!(eq.residual < 1e-10, "{preset:?}: residual {}", eq.residual);
        assert!(eq.state.iter().all(|v| *v > 0.0));
        let r = cortisol_roots(preset);
        assert_eq!(r.len(), 1, "{preset:?}: positive roots {r:?}");
        let rel = (eq.state[2] - r[0]).abs() / r[0];
        assert!(
            rel < 1e-9,
            "{preset:?}: Newton {} vs bisection {}",
            eq.state[2],
            r[0]
        );
    }
}

#[test]
fn untreated_equilibria_are_stable() {
    for preset in Preset::ALL {
        let eq = equilibrium(&Patient::preset(preset)).unwrap();
        for (re, _) in eigenvalues(&eq.jacobian).unwrap() {
            assert!(re < 0.0, "{preset:?}: eigenvalue real part {re}");
        }
    }
}

#[test]
fn eigenvalues_of_a_known_matrix() {
    // Block-triangular: eigenvalues -1 and -2 ± 3i.
    let j = [[-2.0, -3.0, 7.0], [3.0, -2.0, 1.0], [0.0, 0.0, -1.0]];
    let ev = eigenvalues(&j).unwrap();
    let expected = [(-2.0, -3.0), (-2.0, 3.0), (-1.0, 0.0)];
    for (a, b) in ev.iter().zip(expected) {
        assert!(
            (a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12,
            "{ev:?}"
        );
    }
}

#[test]
fn treated_equilibrium_next_to_the_domain_edge_is_found() {
    // Primary AI with a constant input equal to 30 mg/day of bolus doses (kappa = 1): cortisol
    // sits 0.002 µg/dL above u/w3, where ACTH (and so the reduced equation) starts to exist.
    let p = Patient::preset(Preset::Primary);
    let u = 30.0 / 1440.0;
    let eq = hpa_core::design::equilibrium::equilibrium_with_input(&p, u).unwrap();
    assert!(eq.residual < 1e-10, "residual {}", eq.residual);
    let edge = u / 0.001871;
    assert!(
        eq.state[2] > edge && eq.state[2] - edge < 0.01,
        "{:?} edge {edge}",
        eq.state
    );
    // Independent check of the cortisol balance: k2·ACTH = w3·cortisol − u.
    assert!((0.00001 * eq.state[1] - (0.001871 * eq.state[2] - u)).abs() < 1e-14);
}

#[test]
fn eigenvalues_of_a_non_finite_matrix_are_an_error_not_a_hang() {
    let j = [[f64::NAN, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];
    let e = eigenvalues(&j).unwrap_err().to_string();
    assert!(e.contains("non-finite"), "{e}");
    let j = [
        [f64::INFINITY, 0.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, -1.0],
    ];
    assert!(eigenvalues(&j).is_err());
}

#[test]
fn eigenvalues_of_a_huge_matrix_scale_with_it() {
    // The block-triangular matrix of `eigenvalues_of_a_known_matrix` times 1e300: eigenvalues
    // -1e300 and (-2 ± 3i)·1e300, whose squares would overflow without scaling.
    let s = 1e300;
    let j = [
        [-2.0 * s, -3.0 * s, 7.0 * s],
        [3.0 * s, -2.0 * s, s],
        [0.0, 0.0, -s],
    ];
    let ev = eigenvalues(&j).unwrap();
    let expected = [(-2.0, -3.0), (-2.0, 3.0), (-1.0, 0.0)];
    for (a, b) in ev.iter().zip(expected) {
        assert!(
            (a.0 / s - b.0).abs() < 1e-12 && (a.1 / s - b.1).abs() < 1e-12,
            "{ev:?}"
        );
    }
}

#[test]
fn hill_exponents_far_beyond_the_domain_end_quickly() {
    // Built past the parameter check (which stops at 20): gamma or alpha = 1000 made the
    // Jacobian NaN (∞/∞ in the Hill derivative) and the eigenvalue iteration spin forever.
    for (gamma, alpha) in [(1000.0, 1.0), (5.0, 1000.0), (1000.0, 1000.0)] {
        let mut p = Patient::preset(Preset::Primary);
        p.model = Box::new(SeedModel {
            gamma,
            alpha,
            ..SeedModel::primary()
        });
        if let Ok(eq) = equilibrium(&p) {
            assert!(eq.state.iter().all(|v| v.is_finite() && *v > 0.0));
            assert!(eq.jacobian.iter().flatten().all(|v| v.is_finite()));
            assert!(eq.residual < 1e-8, "gamma {gamma}, alpha {alpha}: {eq:?}");
        }
    }
}

#[test]
fn hill_exponents_above_twenty_are_refused_by_name() {
    for key in ["gamma", "alpha", "k", "l"] {
        let mut p = Patient::preset(Preset::Primary);
        let e = p.set_param(key, 1000.0).unwrap_err().to_string();
        assert!(
            e.contains(&format!("`{key}`")) && e.contains("(0, 20]"),
            "{e}"
        );
        p.set_param(key, 20.0).unwrap();
    }
}

/// The equilibria kept per thread change no number: after the base patient's equilibrium is
/// kept, a patient differing in any one parameter gets what a fresh thread (nothing kept)
/// computes for it, and a patient differing only in ka or F (which the averaged model with a
/// constant input never reads) gets exactly the base's.
#[test]
fn kept_equilibria_are_the_fresh_solves_for_every_parameter_changed() {
    let fresh = |p: &Patient| {
        let p = p.clone();
        std::thread::spawn(move || equilibrium(&p).unwrap())
            .join()
            .unwrap()
    };
    for preset in [Preset::PrimaryHc, Preset::Primary, Preset::Normal] {
        let base = Patient::preset(preset);
        let kept = equilibrium(&base).unwrap();
        for spec in base.specs() {
            let mut p = base.clone();
            let value = if spec.value == 0.0 {
                0.1
            } else {
                spec.value * 1.1
            };
            if p.set_param(spec.name, value).is_err() {
                continue;
            }
            let here = equilibrium(&p).unwrap();
            assert_eq!(here, fresh(&p), "{preset:?} {}", spec.name);
            if matches!(spec.name, "ka" | "F") {
                assert_eq!(here, kept, "{preset:?} {}", spec.name);
            }
        }
    }
}
