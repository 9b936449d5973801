//! The simulator against independent computations: a tight-tolerance 8th-order solve, the
//! matrix-exponential solution of a linear model with dose jumps, and the analytic gut
//! absorption of the oral dose model.

use hpa_core::ParamSpec;
use hpa_core::design::equilibrium::equilibrium;
use hpa_core::dosing::{DoseEvent, DoseModel, Regimen};
use hpa_core::model::{HpaModel, Mat3, State};
use hpa_core::patient::{Patient, Preset};
use hpa_core::plant::simulate::{Method, Plant, PlantState, SimOptions, Trajectory, simulate};
use nalgebra::{Matrix3, Vector3};

const SIX_DAYS_MIN: f64 = 6.0 * 1440.0;

fn run(
    p: &Patient,
    dm: DoseModel,
    opts: SimOptions,
    events: &[DoseEvent],
    x0: State,
    t_end: f64,
) -> Trajectory {
    let mut plant = Plant::new(p, dm);
    plant.options = opts;
    simulate(&plant, PlantState::new(x0), events, t_end, 1.0).unwrap()
}

/// Largest error relative to each component's magnitude over the run.
fn max_rel_err(a: &Trajectory, b: &Trajectory) -> f64 {
    assert_eq!(a.t_min, b.t_min);
    let mut worst: f64 = 0.0;
    for c in 0..3 {
        let scale = b.x.iter().map(|x| x[c].abs()).fold(0.0, f64::max);
        for (xa, xb) in a.x.iter().zip(&b.x) {
            let denom = xb[c].abs().max(1e-3 * scale);
            worst = worst.max((xa[c] - xb[c]).abs() / denom);
        }
    }
    worst
}

#[test]
fn default_dopri5_agrees_with_tight_dop853_to_1e6_relative() {
    let tight = SimOptions {
        method: Method::Dop853,
        rtol: 1e-13,
        atol: 1e-15,
    };
    for preset in Preset::ALL {
        let p = Patient::preset(preset);
        let x0 = equilibrium(&p).unwrap().state;
        for dm in [DoseModel::Bolus, DoseModel::Oral] {
            let ev = Regimen::hc20().events(6);
            let a = run(&p, dm, SimOptions::default(), &ev, x0, SIX_DAYS_MIN);
            let b = run(&p, dm, tight, &ev, x0, SIX_DAYS_MIN);
            let e = max_rel_err(&a, &b);
            assert!(e < 1e-6, "{preset:?} {dm:?}: relative error {e:e}");
        }
    }
}

#[test]
fn stiff_kvaerno745_agrees_with_tight_dop853_to_1e6_relative() {
    let tight = SimOptions {
        method: Method::Dop853,
        rtol: 1e-13,
        atol: 1e-15,
    };
    let stiff = SimOptions {
        method: Method::Kvaerno745,
        rtol: 1e-10,
        atol: 1e-12,
    };
    for preset in [Preset::Primary, Preset::Secondary] {
        let p = Patient::preset(preset);
        let x0 = equilibrium(&p).unwrap().state;
        let ev = Regimen::hc25().events(2);
        let a = run(&p, DoseModel::Bolus, stiff, &ev, x0, 2.0 * 1440.0);
        let b = run(&p, DoseModel::Bolus, tight, &ev, x0, 2.0 * 1440.0);
        let e = max_rel_err(&a, &b);
        assert!(e < 1e-6, "{preset:?}: relative error {e:e}");
    }
}

/// A linear test model dx/dt = A x + b (ignores C(t)), whose solution is known in closed form.
#[derive(Debug, Clone)]
struct Linear {
    a: Mat3,
    b: State,
}

impl HpaModel for Linear {
    fn name(&self) -> &'static str {
        "linear test model"
    }
    fn rhs(&self, x: &State, _c: f64) -> State {
        let mut f = self.b;
        for r in 0..3 {
            for c in 0..3 {
                f[r] += self.a[r][c] * x[c];
            }
        }
        f
    }
    fn jacobian(&self, _x: &State, _c: f64) -> Mat3 {
        self.a
    }
    fn specs(&self) -> Vec<ParamSpec> {
        vec![]
    }
    fn set(&mut self, _k: &str, _v: f64) -> hpa_core::Result<bool> {
        Ok(false)
    }
    fn equilibrium_guess(&self) -> State {
        [1.0, 1.0, 1.0]
    }
    fn balance_at_cortisol(&self, _x3: f64, _c: f64, _u: f64) -> Option<[f64; 2]> {
        None
    }
    fn boxed_clone(&self) -> Box<dyn HpaModel> {
        Box::new(self.clone())
    }
}

#[test]
fn linear_model_with_bolus_jumps_matches_matrix_exponential() {
    let lin = Linear {
        a: [[-0.1, 0.0, -0.05], [0.02, -0.03, 0.0], [0.0, 0.004, -0.002]],
        b: [1.0, 0.0, 0.0],
    };
    let mut p = Patient::preset(Preset::Primary);
    p.model = Box::new(lin.clone());
    p.dose.kappa = 0.8;
    let doses = [
        DoseEvent {
            t_min: 0.0,
            dose_mg: 5.0,
        },
        DoseEvent {
            t_min: 480.0,
            dose_mg: 12.0,
        },
        DoseEvent {
            t_min: 1000.5,
            dose_mg: 3.0,
        },
    ];
    let x0 = [2.0, 1.0, 0.5];
    let tr = run(
        &p,
        DoseModel::Bolus,
        SimOptions::default(),
        &doses,
        x0,
        1440.0,
    );

    let a = Matrix3::from_fn(|r, c| lin.a[r][c]);
    let b = Vector3::from(lin.b);
    let xeq = -a.lu().solve(&b).unwrap();
    // Closed form between jumps: x(t) = xeq + e^{A(t - t0)} (x(t0) - xeq).
    let exact = |t: f64| {
        let mut x = Vector3::from(x0);
        let mut t0 = 0.0;
        for d in doses.iter().filter(|d| d.t_min <= t) {
            x = xeq + (a * (d.t_min - t0)).exp() * (x - xeq);
            x[2] += 0.8 * d.dose_mg;
            t0 = d.t_min;
        }
        xeq + (a * (t - t0)).exp() * (x - xeq)
    };
    for (i, t) in tr.t_min.iter().enumerate() {
        let e = exact(*t);
        for c in 0..3 {
            let err = (tr.x[i][c] - e[c]).abs() / e[c].abs().max(1e-3);
            assert!(err < 1e-7, "t={t} c={c}: {} vs {}", tr.x[i][c], e[c]);
        }
    }
}

#[test]
fn oral_gut_follows_first_order_absorption() {
    let p = Patient::preset(Preset::Secondary);
    let x0 = equilibrium(&p).unwrap().state;
    let doses = [DoseEvent {
        t_min: 480.0,
        dose_mg: 10.0,
    }];
    let tr = run(
        &p,
        DoseModel::Oral,
        SimOptions::default(),
        &doses,
        x0,
        1440.0,
    );
    for (i, t) in tr.t_min.iter().enumerate() {
        let expected = if *t < 480.0 {
            0.0
        } else {
            10.0 * (-0.06 * (t - 480.0)).exp()
        };
        assert!(
            (tr.gut_mg[i] - expected).abs() < 1e-8 * 10.0,
            "t={t}: {} vs {expected}",
            tr.gut_mg[i]
        );
    }
    // The dose shows at its instant, and cortisol has not jumped there (absorption is gradual).
    assert_eq!(tr.dose_mg[480], 10.0);
    assert!((tr.x[480][2] - tr.x[479][2]).abs() < 1e-3);
}

#[test]
fn dose_at_time_zero_is_in_the_first_row() {
    let p = Patient::preset(Preset::Primary);
    let x0 = [10.0, 5.0, 1.0];
    let tr = run(
        &p,
        DoseModel::Bolus,
        SimOptions::default(),
        &[DoseEvent {
            t_min: 0.0,
            dose_mg: 12.0,
        }],
        x0,
        60.0,
    );
    assert_eq!(tr.dose_mg[0], 12.0);
    assert!((tr.x[0][2] - 13.0).abs() < 1e-12);
    assert_eq!(tr.x[0][0], 10.0);
}

#[test]
fn simultaneous_doses_add_up() {
    let p = Patient::preset(Preset::Secondary);
    let x0 = equilibrium(&p).unwrap().state;
    let two = [
        DoseEvent {
            t_min: 480.0,
            dose_mg: 4.0,
        },
        DoseEvent {
            t_min: 480.0,
            dose_mg: 6.0,
        },
    ];
    let one = [DoseEvent {
        t_min: 480.0,
        dose_mg: 10.0,
    }];
    let a = run(
        &p,
        DoseModel::Bolus,
        SimOptions::default(),
        &two,
        x0,
        1440.0,
    );
    let b = run(
        &p,
        DoseModel::Bolus,
        SimOptions::default(),
        &one,
        x0,
        1440.0,
    );
    assert_eq!(a.dose_mg[480], 10.0);
    assert_eq!(a.x, b.x);
    assert!((a.x[480][2] - a.x[479][2] - 10.0).abs() < 1e-2);
}

#[test]
fn dose_at_the_last_sample_is_applied_and_shown() {
    let p = Patient::preset(Preset::Primary);
    let x0 = equilibrium(&p).unwrap().state;
    let tr = run(
        &p,
        DoseModel::Bolus,
        SimOptions::default(),
        &[DoseEvent {
            t_min: 1440.0,
            dose_mg: 5.0,
        }],
        x0,
        1440.0,
    );
    let n = tr.t_min.len();
    assert_eq!(n, 1441);
    assert_eq!(tr.t_min[n - 1], 1440.0);
    assert_eq!(tr.dose_mg[n - 1], 5.0);
    assert!((tr.x[n - 1][2] - tr.x[n - 2][2] - 5.0).abs() < 1e-2);
}

#[test]
fn coarse_sampling_ends_exactly_at_the_end() {
    let p = Patient::preset(Preset::Primary);
    let x0 = equilibrium(&p).unwrap().state;
    let mut plant = Plant::new(&p, DoseModel::Bolus);
    plant.options = SimOptions::default();
    let tr = simulate(&plant, PlantState::new(x0), &[], 1000.0, 60.0).unwrap();
    assert_eq!(tr.t_min.len(), 18); // 0, 60, …, 960, then 1000
    assert_eq!(*tr.t_min.last().unwrap(), 1000.0);
    assert!(simulate(&plant, PlantState::new(x0), &[], 1000.0, -1.0).is_err());
    assert!(simulate(&plant, PlantState::new(x0), &[], 1000.0, f64::NAN).is_err());
}

#[test]
fn a_tiny_sample_interval_is_an_input_error_not_a_panic() {
    // 1e-300 min: the sample count overflows usize (it used to panic with a capacity overflow).
    let p = Patient::preset(Preset::Primary);
    let plant = Plant::new(&p, DoseModel::Bolus);
    let x0 = PlantState::new(equilibrium(&p).unwrap().state);
    for sample_min in [1e-300, f64::MIN_POSITIVE, 1e-6] {
        let e = simulate(&plant, x0, &[], SIX_DAYS_MIN, sample_min).unwrap_err();
        assert!(e.to_string().contains("sample interval"), "{e}");
    }
    // The largest grid allowed still works at its limit: 1 100 000 samples.
    let ok = hpa_core::plant::simulate::sample_grid(1_099_999.0, 1.0).unwrap();
    assert_eq!(ok.len(), 1_100_000);
    assert!(hpa_core::plant::simulate::sample_grid(1_100_000.0, 1.0).is_err());
}

#[test]
fn long_dose_free_runs_integrate_in_day_long_pieces() {
    // 30 days of the healthy model without doses (its ultradian ripples need many steps) and of
    // primary AI; the first 6 days agree with a 6-day run.
    for preset in [Preset::Normal, Preset::Primary] {
        let p = Patient::preset(preset);
        let x0 = equilibrium(&p).unwrap().state;
        let plant = Plant::new(&p, DoseModel::Bolus);
        let long = simulate(&plant, PlantState::new(x0), &[], 30.0 * 1440.0, 60.0).unwrap();
        let short = simulate(&plant, PlantState::new(x0), &[], SIX_DAYS_MIN, 60.0).unwrap();
        assert_eq!(long.t_min.len(), 30 * 24 + 1);
        for (a, b) in long.x.iter().zip(&short.x) {
            for c in 0..3 {
                assert!(
                    (a[c] - b[c]).abs() <= 1e-6 * b[c].abs().max(1e-3),
                    "{preset:?}: {a:?} vs {b:?}"
                );
            }
        }
    }
}

#[test]
fn states_at_match_the_trajectory_and_a_sample_at_a_dose_is_taken_before_it() {
    let p = Patient::preset(Preset::Primary);
    let x0 = PlantState::new(equilibrium(&p).unwrap().state);
    let ev = Regimen::hc20().events(2);
    for dm in [DoseModel::Bolus, DoseModel::Oral] {
        let plant = Plant::new(&p, dm);
        let tr = simulate(&plant, x0, &ev, 2.0 * 1440.0, 1.0).unwrap();
        // Unsorted, off-dose and on-dose instants (08:00 of day 2 is a 12 mg dose).
        let times = [2000.0, 610.0, 1920.0, 0.0, 1919.0];
        let got = hpa_core::plant::simulate::states_at(&plant, x0, &ev, &times).unwrap();
        for (t, s) in times.iter().zip(&got) {
            let row = tr.t_min.iter().position(|x| x == t).unwrap();
            let mut expect = tr.x[row];
            if dm == DoseModel::Bolus && *t == 1920.0 {
                expect[2] -= p.dose.kappa * 12.0; // the row shows the state after the dose
            }
            for c in 0..3 {
                let rel = (s.x[c] - expect[c]).abs() / expect[c].abs().max(1e-9);
                assert!(
                    rel < 1e-7,
                    "{dm:?} t {t} state {c}: {} vs {}",
                    s.x[c],
                    expect[c]
                );
            }
        }
        if dm == DoseModel::Oral {
            // Before the dose the gut holds only what is left of the day-1 doses.
            let at = got[2].gut_mg;
            let row = tr.t_min.iter().position(|x| *x == 1920.0).unwrap();
            assert!((tr.gut_mg[row] - at - 12.0).abs() < 1e-9, "{at}");
        }
    }
}
