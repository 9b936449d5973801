//! The formulations' single-dose profiles against their published numbers (docs/formulations.md
//! states the tolerances and why), and their depot input against independent computations: the
//! analytic depot content of a zero-order release and a tight-tolerance 8th-order solve.

use hpa_core::design::equilibrium::equilibrium;
use hpa_core::dosing::{DoseEvent, DoseModel};
use hpa_core::formulation::{
    DepotInput, DoseProfile, Formulation, PumpProgram, dose_profile, subcutaneous,
};
use hpa_core::kinetics::NMOL_L_PER_UG_DL;
use hpa_core::patient::{Patient, Preset};
use hpa_core::plant::simulate::{
    Method, Plant, PlantState, SimOptions, Trajectory, simulate_input,
};

const AT_08_MIN: f64 = 480.0;
const AT_23_MIN: f64 = 1380.0;

fn intake(t_min: f64, dose_mg: f64) -> DoseEvent {
    DoseEvent { t_min, dose_mg }
}

/// `formulation`'s `input` on the `primary-hc` patient from its untreated equilibrium.
fn run(formulation: Formulation, input: &DepotInput, days: f64, opts: SimOptions) -> Trajectory {
    let oral = Patient::preset(Preset::PrimaryHc);
    let x0 = PlantState::new(equilibrium(&oral).unwrap().state);
    let patient = formulation.on_depot(&oral);
    let mut plant = Plant::new(&patient, DoseModel::Oral);
    plant.options = opts;
    simulate_input(&plant, x0, input, days * 1440.0, 1.0).unwrap()
}

fn single(formulation: Formulation, t_min: f64, dose_mg: f64) -> (DoseProfile, Trajectory) {
    let input = formulation.depot_input(&[intake(t_min, dose_mg)]);
    let tr = run(formulation, &input, 2.0, SimOptions::default());
    (dose_profile(&tr, t_min), tr)
}

#[test]
fn plenadren_20_mg_meets_johannsson_2009() {
    let (p, _) = single(Formulation::Plenadren, AT_08_MIN, 20.0);
    // Peak 431 (SD 126) nmol/L: within one SD.
    assert!((p.peak_nmol_l - 431.0).abs() <= 126.0, "{p:?}");
    // Above 200 nmol/L within 20 min and for about 6 h (± 1 h).
    assert!(p.first_above_min.is_some_and(|t| t <= 20.0), "{p:?}");
    assert!((p.above_h - 6.0).abs() <= 1.0, "{p:?}");
    // Below 50 nmol/L at 18–24 h: the model stays within 10 % of it.
    assert!(p.max_18_24h_nmol_l <= 55.0, "{p:?}");
    // Peak within 50 min published; the patient's gut absorption (ka 1.4 /h) puts the model's
    // earliest possible peak at about 80 min, so the bound is 90 min.
    assert!(p.t_peak_min <= 90.0, "{p:?}");
}

#[test]
fn plenadren_peaks_rise_less_than_the_dose_as_binding_saturates() {
    let (p5, _) = single(Formulation::Plenadren, AT_08_MIN, 5.0);
    let (p20, _) = single(Formulation::Plenadren, AT_08_MIN, 20.0);
    let cmax = p20.peak_nmol_l / p5.peak_nmol_l;
    let auc = p20.auc_24h_nmol_h_l / p5.auc_24h_nmol_h_l;
    // Johannsson 2016: Cmax 178.1/82.0 = 2.17, AUC 1180.8/562.8 = 2.10 for 4 times the dose.
    // The model is less than proportional, but by less than published (about 3.0 and 3.1).
    assert!(cmax > 2.17 && cmax < 3.5, "Cmax ratio {cmax}");
    assert!(auc > 2.10 && auc < 3.5, "AUC ratio {auc}");
}

#[test]
fn efmody_20_mg_at_bedtime_rises_in_the_early_morning_and_peaks_8_h_later() {
    let (p, tr) = single(Formulation::Efmody, AT_23_MIN, 20.0);
    // Tmax about 8 h after the night dose (± 30 min).
    assert!((p.t_peak_min - 480.0).abs() <= 30.0, "{p:?}");
    // The rise above the nadir (50 nmol/L) between 02:00 and 04:00 (Debono 2009).
    let rise = tr
        .t_min
        .iter()
        .zip(&tr.x)
        .find(|(t, x)| **t > AT_23_MIN && x[2] * NMOL_L_PER_UG_DL > 50.0)
        .map(|(t, _)| t - 1440.0)
        .unwrap();
    assert!(
        (120.0..=240.0).contains(&rise),
        "rise at {rise} min after midnight"
    );
    // With 10 mg at 07:00 the day's peak is in the morning, 06:00–10:00 (healthy: 08:30).
    let input =
        Formulation::Efmody.depot_input(&[intake(AT_23_MIN, 20.0), intake(1440.0 + 420.0, 10.0)]);
    let tr = run(Formulation::Efmody, &input, 3.0, SimOptions::default());
    let p = dose_profile(&tr, AT_23_MIN);
    let peak_clock_min = (AT_23_MIN + p.t_peak_min) % 1440.0;
    assert!((360.0..=600.0).contains(&peak_clock_min), "{p:?}");
}

#[test]
fn a_100_mg_subcutaneous_bolus_peaks_as_published() {
    let (p, _) = single(Formulation::Pump, AT_08_MIN, 100.0);
    // 91 ± 34 min: within one SD.
    assert!((p.t_peak_min - 91.0).abs() <= 34.0, "{p:?}");
    // 97 ± 28 µg/dL: within two SD (the model's binding spreads the bolus further, F <= 1).
    let peak_ug_dl = p.peak_nmol_l / NMOL_L_PER_UG_DL;
    assert!((peak_ug_dl - 97.0).abs() <= 56.0, "{peak_ug_dl}");
}

#[test]
fn the_standard_pump_program_is_high_at_8_and_low_at_bedtime() {
    let input = PumpProgram::standard().depot_input(3);
    let tr = run(Formulation::Pump, &input, 3.0, SimOptions::default());
    let at_8 = tr.cortisol_at(2.0 * 1440.0 + 480.0);
    let at_23 = tr.cortisol_at(2.0 * 1440.0 + 1380.0);
    // Published (titrated): about 20 µg/dL at 08:00 and 2 µg/dL at bedtime. At 18 mg/day the
    // model gives about 9.4 and 4.1 µg/dL (its clearance is Toothaker's adult one; the titrated
    // programs were not 18 mg/day in adults): the test holds the shape, the morning level more
    // than twice the bedtime one, and the model's own numbers to 10 %.
    assert!(at_8 > 2.0 * at_23, "08:00 {at_8}, 23:00 {at_23}");
    assert!(
        (at_8 - 9.4).abs() < 0.94 && (at_23 - 4.1).abs() < 0.41,
        "{at_8} {at_23}"
    );
}

#[test]
fn the_depot_content_matches_the_analytic_zero_order_release() {
    // Jump J at t0, then rate r over [t1, t2): G(t) = F·J·e^{−ka(t−t0)} for the jump plus
    // F·r/ka·(1 − e^{−ka(t−t1)}) during the release and its decay after it.
    let input = Formulation::Plenadren.depot_input(&[intake(AT_08_MIN, 20.0)]);
    let tr = run(Formulation::Plenadren, &input, 2.0, SimOptions::default());
    let p = Patient::preset(Preset::PrimaryHc).dose;
    let (j, b) = (input.jumps[0], input.blocks[0]);
    let g = |t: f64| {
        let jump = if t >= j.t_min {
            p.F * j.dose_mg * (-p.ka * (t - j.t_min)).exp()
        } else {
            0.0
        };
        let plateau = p.F * b.rate_mg_per_min / p.ka;
        let slow = if t < b.t0_min {
            0.0
        } else if t < b.t1_min {
            plateau * (1.0 - (-p.ka * (t - b.t0_min)).exp())
        } else {
            plateau * (1.0 - (-p.ka * (b.t1_min - b.t0_min)).exp()) * (-p.ka * (t - b.t1_min)).exp()
        };
        jump + slow
    };
    let mut worst: f64 = 0.0;
    for (t, gut) in tr.t_min.iter().zip(&tr.gut_mg) {
        worst = worst.max((gut - g(*t)).abs());
    }
    assert!(worst < 1e-8, "largest error {worst} mg");
    // The pump's program through its subcutaneous depot.
    let input = PumpProgram::standard().depot_input(1);
    let tr = run(Formulation::Pump, &input, 1.0, SimOptions::default());
    let ka = subcutaneous::KA_PER_MIN;
    // Superpose each block's response.
    let g = |t: f64| -> f64 {
        input
            .blocks
            .iter()
            .map(|b| {
                let plateau = subcutaneous::F * b.rate_mg_per_min / ka;
                if t < b.t0_min {
                    0.0
                } else if t < b.t1_min {
                    plateau * (1.0 - (-ka * (t - b.t0_min)).exp())
                } else {
                    plateau
                        * (1.0 - (-ka * (b.t1_min - b.t0_min)).exp())
                        * (-ka * (t - b.t1_min)).exp()
                }
            })
            .sum()
    };
    let worst = tr
        .t_min
        .iter()
        .zip(&tr.gut_mg)
        .map(|(t, gut)| (gut - g(*t)).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-8, "pump: largest error {worst} mg");
}

#[test]
fn modified_release_runs_agree_with_a_tight_dop853_solve() {
    let tight = SimOptions {
        method: Method::Dop853,
        rtol: 1e-13,
        atol: 1e-15,
    };
    let efmody =
        Formulation::Efmody.depot_input(&[intake(AT_23_MIN, 20.0), intake(1440.0 + 420.0, 10.0)]);
    for (f, input) in [
        (Formulation::Efmody, efmody),
        (Formulation::Pump, PumpProgram::standard().depot_input(2)),
    ] {
        let a = run(f, &input, 2.0, SimOptions::default());
        let b = run(f, &input, 2.0, tight);
        let scale = b.x.iter().map(|x| x[2]).fold(0.0, f64::max);
        let worst =
            a.x.iter()
                .zip(&b.x)
                .map(|(xa, xb)| (xa[2] - xb[2]).abs() / xb[2].abs().max(1e-3 * scale))
                .fold(0.0, f64::max);
        assert!(worst < 1e-6, "{f:?}: relative error {worst:e}");
    }
}

mod plans {
    use super::*;
    use hpa_core::control::reference::Reference;
    use hpa_core::control::zone::{ClockWindow, Zone};
    use hpa_core::formulation::strengths;
    use hpa_core::formulation_plan::{PlanSetup, plan_cost, plan_formulation, plan_trajectory};

    fn healthy() -> Zone {
        Zone::new(Reference::healthy(), ClockWindow::WAKING)
    }

    #[test]
    fn each_formulation_plans_within_its_rules_and_no_rival_beats_it_on_the_full_model() {
        let patient = Patient::preset(Preset::PrimaryHc);
        let zone = healthy();
        let x0 = PlantState::new(equilibrium(&patient).unwrap().state);
        let setup = PlanSetup::guideline(&patient, x0, &zone);
        for f in Formulation::ALL {
            let plan = plan_formulation(&setup, f).unwrap();
            assert!(
                (15.0..=25.0 + 1e-9).contains(&plan.daily_mg),
                "{f:?} {}",
                plan.daily_mg
            );
            match f {
                Formulation::Plenadren => {
                    assert_eq!(plan.intakes.len(), 1);
                    assert_eq!(plan.intakes[0].0, 420.0);
                }
                Formulation::Efmody => {
                    let times: Vec<f64> = plan.intakes.iter().map(|i| i.0).collect();
                    assert_eq!(times, [420.0, 1380.0]);
                    assert!(plan.intakes.iter().all(|i| i.1 > 0.0));
                }
                Formulation::Pump => {
                    for b in &plan.pump.as_ref().unwrap().blocks {
                        let n = b.rate_mg_per_h / strengths::PUMP_RATE_STEP_MG_PER_H;
                        assert!((n - n.round()).abs() < 1e-9, "{b:?}");
                    }
                    // No worse on the full model than the standard program it starts from.
                    let mut standard = plan.clone();
                    standard.pump = Some(hpa_core::formulation::PumpProgram::standard());
                    assert!(plan.cost <= plan_cost(&setup, &standard).unwrap());
                }
                Formulation::Ir => assert!(plan.intakes.len() >= 2),
            }
            for (_, mg) in &plan.intakes {
                let n = mg / f.dose_step_mg();
                assert!((n - n.round()).abs() < 1e-9, "{f:?} {mg}");
            }
            assert!((plan_cost(&setup, &plan).unwrap() - plan.cost).abs() < 1e-12);
            let tr = plan_trajectory(&setup, &plan).unwrap();
            assert_eq!(tr.t_min.len(), 3 * 1440 + 1);
        }
        // Every whole-unit rival of the modified-release plans, simulated on the full model,
        // costs no less than the plan (the screening by superposition missed none).
        for (f, rivals) in [
            (
                Formulation::Plenadren,
                vec![
                    vec![(420.0, 15.0)],
                    vec![(420.0, 20.0)],
                    vec![(420.0, 25.0)],
                ],
            ),
            (
                Formulation::Efmody,
                [
                    (5.0, 10.0),
                    (5.0, 15.0),
                    (5.0, 20.0),
                    (10.0, 5.0),
                    (10.0, 10.0),
                    (10.0, 15.0),
                    (15.0, 5.0),
                    (15.0, 10.0),
                    (20.0, 5.0),
                ]
                .iter()
                .map(|&(a, b)| vec![(420.0, a), (1380.0, b)])
                .collect(),
            ),
        ] {
            let plan = plan_formulation(&setup, f).unwrap();
            for intakes in rivals {
                let mut rival = plan.clone();
                rival.intakes = intakes;
                rival.daily_mg = rival.intakes.iter().map(|i| i.1).sum();
                let j = plan_cost(&setup, &rival).unwrap();
                assert!(
                    plan.cost <= j + 1e-12,
                    "{f:?}: {:?} {} beats {:?} {}",
                    rival.intakes,
                    j,
                    plan.intakes,
                    plan.cost
                );
            }
        }
    }
}
