//! Binding kinetics against published numbers (docs/facts.md, "Binding"): free fractions,
//! the dose dependence of IV and oral hydrocortisone, the peak of a 20 mg tablet. Each test
//! simulates the population's median binding patient (the `primary-hc` preset with binding
//! kinetics and no adrenal secretion) by Dop853 at rtol 1e-12 on a 1-minute grid.

use hpa_core::design::equilibrium::equilibrium;
use hpa_core::dosing::{DoseEvent, DoseModel};
use hpa_core::kinetics::{BindingParams, Kinetics, NMOL_L_PER_UG_DL};
use hpa_core::patient::{Patient, Preset};
use hpa_core::plant::simulate::{Method, Plant, PlantState, SimOptions, simulate};

const TIGHT: SimOptions = SimOptions {
    method: Method::Dop853,
    rtol: 1e-12,
    atol: 1e-14,
};

/// The median binding patient with adrenals that secrete nothing (k2 = 0), as the
/// dexamethasone-suppressed subjects of Toothaker and the patients with primary AI of
/// Johannsson: the seed's primary AI keeps a little secretion (k2 = 1e-5), whose feedback-driven
/// rise as cortisol falls through 1–3 µg/dL would add about 6 % to a 5 mg dose's exposure.
fn binding_patient() -> (Patient, PlantState) {
    let mut p = Patient::preset(Preset::PrimaryHc)
        .with_kinetics(Kinetics::binding())
        .unwrap();
    let [crh, acth, _] = equilibrium(&p).unwrap().state;
    p.set_param("k2", 0.0).unwrap();
    (p, PlantState::new([crh, acth, 0.0]))
}

/// What a single dose does over 24 h: peak [nmol/L], its time [h], AUCs of total and free
/// cortisol above the untreated level [nmol·h/L].
struct Single {
    cmax_nmol_l: f64,
    tmax_h: f64,
    auc_nmol_h_l: f64,
    free_auc_nmol_h_l: f64,
}

fn single_dose((p, x0): &(Patient, PlantState), dm: DoseModel, dose_mg: f64) -> Single {
    let mut plant = Plant::new(p, dm);
    plant.options = TIGHT;
    let x0 = *x0;
    let dose = [DoseEvent {
        t_min: 60.0,
        dose_mg,
    }];
    let tr = simulate(&plant, x0, &dose, 25.0 * 60.0, 1.0).unwrap();
    let base = x0.x[2];
    let free_base = p.free_cortisol_ug_dl(base).unwrap();
    let (mut auc, mut free_auc, mut cmax, mut tmax) = (0.0, 0.0, 0.0, 0.0);
    for (i, (&t, x)) in tr.t_min.iter().zip(&tr.x).enumerate() {
        let w = if i == 0 || i + 1 == tr.t_min.len() {
            0.5
        } else {
            1.0
        };
        let c = x[2] - base;
        auc += w * c / 60.0;
        free_auc += w * (p.free_cortisol_ug_dl(x[2]).unwrap() - free_base) / 60.0;
        if x[2] > cmax {
            (cmax, tmax) = (x[2], (t - 60.0) / 60.0);
        }
    }
    Single {
        cmax_nmol_l: cmax * NMOL_L_PER_UG_DL,
        tmax_h: tmax,
        auc_nmol_h_l: auc * NMOL_L_PER_UG_DL,
        free_auc_nmol_h_l: free_auc * NMOL_L_PER_UG_DL,
    }
}

/// Apparent total clearance dose/AUC [L/h] (362.46 g/mol).
fn clearance_l_h(dose_mg: f64, auc_nmol_h_l: f64) -> f64 {
    dose_mg * 1e6 / 362.46 / auc_nmol_h_l
}

#[test]
fn the_plant_agrees_with_a_fixed_step_solve_of_the_amount_balance() {
    // The plant integrates total cortisol, dC/dt = (inflow − CL·F)/A'(C); here the amount
    // itself, dA/dt = 1000·ka·G − CL·F(C(A)), dG/dt = −ka·G, by classical RK4 with 0.25-min steps.
    let (p, x0) = binding_patient();
    let b = BindingParams::default();
    let (ka, cl) = (p.dose.ka, b.cl_free * 10.0 / 60.0);
    let f = |a: f64, g: f64| {
        let free = b.free_ug_dl(b.total_from_amount_ug(a));
        (1000.0 * ka * g - cl * free, -ka * g)
    };
    let (mut a, mut g, h) = (0.0, 0.96 * 20.0, 0.25);
    let mut reference = vec![0.0];
    for step in 1..=(24 * 60 * 4) {
        let k1 = f(a, g);
        let k2 = f(a + 0.5 * h * k1.0, g + 0.5 * h * k1.1);
        let k3 = f(a + 0.5 * h * k2.0, g + 0.5 * h * k2.1);
        let k4 = f(a + h * k3.0, g + h * k3.1);
        a += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
        g += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
        if step % 4 == 0 {
            reference.push(b.total_from_amount_ug(a));
        }
    }
    let mut plant = Plant::new(&p, DoseModel::Oral);
    plant.options = TIGHT;
    let dose = [DoseEvent {
        t_min: 0.0,
        dose_mg: 20.0,
    }];
    let tr = simulate(&plant, x0, &dose, 24.0 * 60.0, 1.0).unwrap();
    let peak = reference.iter().copied().fold(0.0, f64::max);
    for (x, r) in tr.x.iter().zip(&reference) {
        assert!((x[2] - r).abs() <= 1e-7 * peak, "{} vs {r}", x[2]);
    }
}

#[test]
fn free_fractions_match_clin_biochem_2002_and_lewis_2005() {
    let b = BindingParams::default();
    // 6.1 % at 312 nmol/L, 10.6 % at 686 nmol/L (Clin Biochem 2002;35:539): ±25 %.
    for (total, published) in [(312.0, 0.061), (686.0, 0.106)] {
        let fu = b.free_fraction(total);
        eprintln!("free fraction at {total} nmol/L: {fu:.4} (published {published})");
        assert!(
            (fu / published - 1.0).abs() <= 0.25,
            "{total} nmol/L: model {fu:.4} vs {published}"
        );
    }
    // Without functional CBG: 25 % (heat-inactivated) to 32 % (congenital deficiency), Lewis 2005.
    let no_cbg = BindingParams { cbg: 0.0, ..b };
    for total in [50.0, 312.0, 686.0] {
        let fu = no_cbg.free_fraction(total);
        assert!(fu > 0.20 && fu <= 0.32, "{total}: {fu}");
    }
    // The free fraction rises with the level (CBG saturates).
    assert!(b.free_fraction(686.0) > 1.25 * b.free_fraction(312.0));
}

#[test]
fn iv_clearance_rises_with_the_dose_as_toothaker_found() {
    let p = binding_patient();
    let five = single_dose(&p, DoseModel::Bolus, 5.0);
    let forty = single_dose(&p, DoseModel::Bolus, 40.0);
    let (cl5, cl40) = (
        clearance_l_h(5.0, five.auc_nmol_h_l),
        clearance_l_h(40.0, forty.auc_nmol_h_l),
    );
    // Toothaker et al.: 12.5 and 17.6 L/h, ratio 1.41; the band 1.2–1.6.
    let ratio = cl40 / cl5;
    eprintln!("IV 5 / 40 mg: CL {cl5:.2} / {cl40:.2} L/h, ratio {ratio:.3}");
    assert!((1.2..=1.6).contains(&ratio), "{cl5} → {cl40} L/h: {ratio}");
    assert!((cl5 / 12.5 - 1.0).abs() < 0.1, "5 mg IV: {cl5} L/h vs 12.5");
    assert!(
        (cl40 / 17.6 - 1.0).abs() < 0.2,
        "40 mg IV: {cl40} L/h vs 17.6"
    );
}

#[test]
fn oral_exposure_is_less_than_dose_proportional_except_for_free_cortisol() {
    let p = binding_patient();
    let five = single_dose(&p, DoseModel::Oral, 5.0);
    let twenty = single_dose(&p, DoseModel::Oral, 20.0);
    // Johannsson 2016 (5 vs 20 mg): Cmax ×2.17, AUC ×2.10; bands < 3 and < 3.2.
    let cmax_ratio = twenty.cmax_nmol_l / five.cmax_nmol_l;
    let auc_ratio = twenty.auc_nmol_h_l / five.auc_nmol_h_l;
    assert!(cmax_ratio < 3.0, "Cmax ratio {cmax_ratio}");
    assert!(auc_ratio < 3.2, "AUC ratio {auc_ratio}");
    // Werumeus Buning 2017: only free cortisol is dose-proportional: 4 ± 0.4.
    let free_ratio = twenty.free_auc_nmol_h_l / five.free_auc_nmol_h_l;
    eprintln!(
        "oral 5 / 20 mg: Cmax {:.0} / {:.0} nmol/L (×{cmax_ratio:.3}), AUC {:.0} / {:.0} \
         nmol·h/L (×{auc_ratio:.3}), free AUC ×{free_ratio:.3}, CL/F {:.2} / {:.2} L/h",
        five.cmax_nmol_l,
        twenty.cmax_nmol_l,
        five.auc_nmol_h_l,
        twenty.auc_nmol_h_l,
        clearance_l_h(5.0 * 0.96, five.auc_nmol_h_l),
        clearance_l_h(20.0 * 0.96, twenty.auc_nmol_h_l)
    );
    assert!(
        (free_ratio - 4.0).abs() <= 0.4,
        "free AUC ratio {free_ratio}"
    );
}

#[test]
fn a_20_mg_tablet_peaks_where_derendorf_and_thomson_found() {
    let p = binding_patient();
    let s = single_dose(&p, DoseModel::Oral, 20.0);
    eprintln!(
        "20 mg oral: Cmax {:.0} nmol/L at {:.2} h",
        s.cmax_nmol_l, s.tmax_h
    );
    // 500–1000 nmol/L 0.5–2 h after the dose (Derendorf 1991: 764 nmol/L; Thomson 2007:
    // 422–1554 nmol/L).
    assert!(
        (500.0..=1000.0).contains(&s.cmax_nmol_l),
        "Cmax {} nmol/L",
        s.cmax_nmol_l
    );
    assert!((0.5..=2.0).contains(&s.tmax_h), "tmax {} h", s.tmax_h);
}

// ---- The binding patient through the simulator, the equilibrium, the design and the loop ----

use hpa_core::closed_loop::run_closed_loop;
use hpa_core::control::reference::Reference;
use hpa_core::control::{ControllerSettings, Scenario};
use hpa_core::design::equilibrium::equilibrium_with_input;
use hpa_core::design::linearize::linearize_untreated;
use hpa_core::dosing::Regimen;
use hpa_core::plant::steady_state::{one_day, periodic_steady_state};

fn hc_binding(preset: Preset) -> Patient {
    Patient::preset(preset)
        .with_kinetics(Kinetics::binding())
        .unwrap()
}

#[test]
fn the_patient_jacobian_under_binding_matches_finite_differences_of_its_rhs() {
    for preset in [Preset::PrimaryHc, Preset::SecondaryHc] {
        let p = hc_binding(preset);
        for (x, u) in [([1.0, 0.6, 3.0], 0.0), ([0.8, 0.2, 20.0], 0.01)] {
            let c = 0.3;
            let j = p.jacobian_at(&x, c, u);
            for col in 0..3 {
                let h = 1e-6 * x[col];
                let (mut xp, mut xm) = (x, x);
                xp[col] += h;
                xm[col] -= h;
                let (fp, fm) = (p.rhs_at(&xp, c, u), p.rhs_at(&xm, c, u));
                for row in 0..3 {
                    let fd = (fp[row] - fm[row]) / (2.0 * h);
                    let scale = j[row].iter().fold(0.0f64, |s, v| s.max(v.abs()));
                    assert!(
                        (j[row][col] - fd).abs() <= 1e-6 * scale,
                        "{preset:?} J[{row}][{col}] {} vs {fd}",
                        j[row][col]
                    );
                }
            }
        }
    }
}

#[test]
fn the_treated_binding_equilibrium_clears_what_it_receives() {
    // At a constant input u the free cortisol satisfies cl_free·F = V·(k2·ACTH + u) (V = 40 L):
    // total cortisol follows in closed form from the equilibrium's ACTH.
    let p = hc_binding(Preset::PrimaryHc);
    let b = BindingParams::default();
    let k2 = p.specs().iter().find(|s| s.name == "k2").unwrap().value;
    for daily_mg in [10.0, 20.0, 30.0] {
        let u = DoseModel::Oral.mean_input_rate(&p.dose, daily_mg);
        let eq = equilibrium_with_input(&p, u).unwrap();
        let f = p.rhs_at(&eq.state, p.circadian.daily_mean(), u);
        assert!(f.iter().all(|v| v.abs() < 1e-12), "{f:?}");
        // µg/min over dL/min → free µg/dL.
        let inflow = 400.0 * (k2 * eq.state[1] + u);
        let free = inflow / (b.cl_free * 10.0 / 60.0);
        let total = b.total_nmol_l(free * NMOL_L_PER_UG_DL) / NMOL_L_PER_UG_DL;
        assert!(
            (eq.state[2] / total - 1.0).abs() < 1e-9,
            "{daily_mg} mg/day: {} vs {total}",
            eq.state[2]
        );
        // The input alone (0.96·daily) accounts for all but the seed's small secretion.
        let dose_only = 0.96 * daily_mg * 1000.0 / 1440.0 / (b.cl_free * 10.0 / 60.0);
        assert!(free > dose_only && free < 1.01 * dose_only);
    }
}

#[test]
fn stiff_and_explicit_solvers_agree_on_a_binding_patient() {
    let p = hc_binding(Preset::SecondaryHc);
    let x0 = PlantState::new(equilibrium(&p).unwrap().state);
    let run = |method, rtol| {
        let mut plant = Plant::new(&p, DoseModel::Oral);
        plant.options = SimOptions {
            method,
            rtol,
            atol: rtol * 1e-2,
        };
        simulate(&plant, x0, &Regimen::hc20().events(3), 3.0 * 1440.0, 5.0).unwrap()
    };
    let (a, b) = (run(Method::Kvaerno745, 1e-10), run(Method::Dop853, 1e-13));
    for (xa, xb) in a.x.iter().zip(&b.x) {
        assert!(
            (xa[2] - xb[2]).abs() <= 1e-6 * xb[2].max(0.1),
            "{xa:?} {xb:?}"
        );
    }
}

#[test]
fn a_bolus_moves_the_body_amount_by_the_dose_and_back() {
    let p = hc_binding(Preset::PrimaryHc);
    let b = BindingParams::default();
    for (c, d) in [(0.5, 5.0), (10.0, 20.0), (30.0, 2.5)] {
        let after = p.cortisol_after_bolus(c, d);
        assert!(
            (b.amount_ug(after) - b.amount_ug(c) - 1000.0 * d).abs() < 1e-9 * b.amount_ug(after)
        );
        assert!((p.cortisol_before_bolus(after, d) - c).abs() < 1e-12 * c.max(1.0));
        // Less than proportional: the second 5 mg raises total cortisol less than the first.
        let one = p.cortisol_after_bolus(c, 5.0) - c;
        let two = p.cortisol_after_bolus(c, 10.0) - c;
        assert!(two < 2.0 * one);
    }
}

#[test]
fn the_design_model_takes_the_binding_patient_s_dose_gains() {
    // Bolus: b_imp = d(cortisol after a bolus)/dD at the operating point; oral: the gut enters
    // the cortisol equation with kappa·ka·∂f3/∂u. Both against finite differences.
    let p = hc_binding(Preset::SecondaryHc);
    let bolus = linearize_untreated(&p, DoseModel::Bolus, 60.0).unwrap();
    let c = bolus.x_op[2];
    let h = 1e-6;
    let gain = (p.cortisol_after_bolus(c, h) - p.cortisol_after_bolus(c, 0.0)) / h;
    let expected = bolus.ad.column(2) * gain;
    for i in 0..3 {
        assert!((bolus.bd[i] - expected[i]).abs() <= 1e-6 * expected[i].abs().max(1e-12));
    }
    // The binding patient's 1000/A'(C) at low cortisol: about 31.8 L hold the first mg (the
    // 40-L linear -hc patient: kappa = 2.5), and far more once CBG saturates.
    assert!((gain - 1000.0 / 318.0).abs() < 0.01, "{gain}");
    assert!(p.bolus_gain(30.0) < 0.5 * gain);
    let oral = linearize_untreated(&p, DoseModel::Oral, 60.0).unwrap();
    let cm = p.circadian.daily_mean();
    let du = (p.rhs_at(&oral.x_op, cm, 1e-7)[2] - p.rhs_at(&oral.x_op, cm, -1e-7)[2]) / 2e-7;
    let coupling = p.dose.kappa * p.dose.ka * du;
    assert!((oral.a[(2, 3)] - coupling).abs() <= 1e-6 * coupling);
}

#[test]
fn the_periodic_state_of_a_binding_patient_repeats_itself() {
    let p = hc_binding(Preset::PrimaryHc);
    let plant = Plant::new(&p, DoseModel::Oral);
    let r = Regimen::hc20();
    let s = periodic_steady_state(&plant, &r).unwrap();
    let day = one_day(&plant, &r, s).unwrap();
    assert!((day.x[2] - s.x[2]).abs() <= 1e-8 * s.x[2]);
    assert!(s.x[2] > 0.01, "{s:?}");
}

#[test]
fn the_recommended_mpc_doses_a_binding_patient_within_its_limits() {
    let p = hc_binding(Preset::PrimaryHc);
    let mut cfg = ControllerSettings::recommended();
    cfg.dose_model = DoseModel::Oral;
    let r = run_closed_loop(
        &p,
        &cfg,
        &Scenario::paper(3),
        &Reference::constant(8.0).unwrap(),
    )
    .unwrap();
    for d in &r.decisions {
        assert!(d.dose_mg <= cfg.max_dose_mg + 1e-9, "{d:?}");
    }
    for t in &r.daily_totals_mg {
        assert!(*t <= cfg.daily_max_mg + 1e-9);
    }
    assert!(r.daily_totals_mg[1] > 5.0, "{:?}", r.daily_totals_mg);
    let last_day = &r.trajectory.x[2 * 1440..];
    let mean = last_day.iter().map(|x| x[2]).sum::<f64>() / last_day.len() as f64;
    assert!(mean > 3.0 && mean < 20.0, "mean cortisol on day 3: {mean}");
}

// ---- The binding population against published between-patient variability ----

use hpa_core::population::Population;

/// CV of `v` (sample sd over mean).
fn cv(v: &[f64]) -> f64 {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0)).sqrt() / m
}

fn quantile(v: &[f64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[((s.len() - 1) as f64 * q).round() as usize]
}

#[test]
fn the_binding_population_varies_as_published_after_a_fixed_10_mg() {
    let pop = Population::builtin_with("primary-hc", DoseModel::Oral, Kinetics::binding()).unwrap();
    let (mut cmax, mut auc, mut cl_f) = (vec![], vec![], vec![]);
    for i in 0..400 {
        let (p, _) = pop.draw(2026, i).unwrap();
        let x0 = PlantState::new(equilibrium(&p).unwrap().state);
        let s = single_dose(&(p, x0), DoseModel::Oral, 10.0);
        cmax.push(s.cmax_nmol_l);
        auc.push(s.auc_nmol_h_l);
        cl_f.push(clearance_l_h(10.0, s.auc_nmol_h_l));
    }
    let (cv_cmax, cv_auc) = (cv(&cmax), cv(&auc));
    let (median_cl, p025, p975) = (
        quantile(&cl_f, 0.5),
        quantile(&cl_f, 0.025),
        quantile(&cl_f, 0.975),
    );
    eprintln!(
        "10 mg oral, 400 patients: Cmax CV {cv_cmax:.3}, AUC CV {cv_auc:.3}; CL/F median \
         {median_cl:.1} L/h (2.5–97.5 %: {p025:.1}–{p975:.1}); Cmax 2.5–97.5 %: {:.0}–{:.0} \
         nmol/L; AUC 97.5/2.5 % {:.1}",
        quantile(&cmax, 0.025),
        quantile(&cmax, 0.975),
        quantile(&auc, 0.975) / quantile(&auc, 0.025)
    );
    // Mah et al. 2004, fixed 10 mg: Cmax CV 31 %, AUC CV 50 %.
    assert!((cv_cmax - 0.31).abs() < 0.06, "Cmax CV {cv_cmax}");
    assert!((cv_auc - 0.50).abs() < 0.08, "AUC CV {cv_auc}");
    // Thomson et al. 2007: CL/F median 0.267 L/h/kg (0.081–0.363) in 27 patients: 18.7 L/h
    // at 70 kg, 5.7–25.4 L/h; Werumeus Buning 2017: 12.85 L/h.
    assert!(
        (12.0..=19.0).contains(&median_cl),
        "CL/F median {median_cl}"
    );
    assert!(p025 > 4.0 && p975 < 40.0, "{p025}–{p975}");
    // Werumeus Buning 2017: exposure varies more than 10-fold between 46 patients (on doses
    // that differ too); here on one dose: more than 5-fold over the central 95 %, and the
    // first 46 patients' range.
    assert!(quantile(&auc, 0.975) / quantile(&auc, 0.025) > 5.0);
    let first = &auc[..46];
    let range = first.iter().copied().fold(0.0, f64::max)
        / first.iter().copied().fold(f64::INFINITY, f64::min);
    eprintln!("AUC max/min over the first 46 patients: {range:.1}");
    assert!(range > 4.0);
}

#[test]
fn each_clinic_component_raises_the_pre_dose_cortisol_of_a_day_curve() {
    use hpa_core::clinic::{AssayBias, ClinicReality, LateDoses, ResidualSecretion};
    use hpa_core::trial::{Limits, Policy, TrialSetup, run_patient, untreated_state};
    let base =
        Population::builtin_with("primary-hc", DoseModel::Oral, Kinetics::binding()).unwrap();
    let setup = TrialSetup {
        days: 4,
        reference: Reference::constant(8.0).unwrap(),
        dose_model: DoseModel::Oral,
        limits: Limits {
            max_dose_mg: 20.0,
            daily_max_mg: 30.0,
            dose_step_mg: 2.5,
        },
        sample_clock_min: vec![420.0],
        profile_clock_min: vec![],
        sim: SimOptions::default(),
        clinical: Default::default(),
    };
    // Mean 07:00 cortisol (before the 08:00 dose of hc20) on days 2–4 over 40 patients.
    let pre_dose = |pop: &Population| {
        let mut sum = 0.0;
        for i in 0..40 {
            let (p, _) = pop.draw(9, i).unwrap();
            let x0 = untreated_state(&p).unwrap();
            let run = run_patient(&p, x0, &Policy::Regimen(Regimen::hc20()), &setup).unwrap();
            sum += run.samples[1..]
                .iter()
                .map(|s| s.cortisol_ug_dl)
                .sum::<f64>()
                / 3.0;
        }
        sum / 40.0 * NMOL_L_PER_UG_DL
    };
    let none = pre_dose(&base);
    let with = |clinic: ClinicReality| pre_dose(&base.clone().with_clinic(clinic).unwrap());
    let residual = with(ClinicReality {
        residual: Some(ResidualSecretion::default()),
        ..Default::default()
    });
    let late = with(ClinicReality {
        late_doses: Some(LateDoses::default()),
        ..Default::default()
    });
    let assay = with(ClinicReality {
        assay: Some(AssayBias::default()),
        ..Default::default()
    });
    eprintln!(
        "07:00 cortisol, nmol/L: model {none:.1}; with residual secretion {residual:.1}, late \
         doses {late:.1}, immunoassay {assay:.1}"
    );
    // Residual secretion adds about its median baseline of 15.7 nmol/L.
    assert!(residual > none + 8.0 && residual < none + 20.0);
    // A late evening dose leaves more at 07:00.
    assert!(late > none + 1.0);
    // The assay's 4.47 nmol/L intercept and 2 % slope.
    assert!((assay - (1.02 * none + 4.473)).abs() < 1e-6 * assay);
    // Off by default: the parameters drawn are the same with or without the components.
    let on = base.clone().with_clinic(ClinicReality {
        residual: Some(ResidualSecretion::default()),
        late_doses: Some(LateDoses::default()),
        assay: Some(AssayBias::default()),
    });
    assert_eq!(
        on.unwrap().draw(9, 3).unwrap().1,
        base.draw(9, 3).unwrap().1
    );
}

// ---- The fit of a binding patient (another solver and grid, 10 % noise) ----

use hpa_core::assay::MeasurementKind;
use hpa_core::fit::prior::{default_free, default_free_for};
use hpa_core::fit::{FIT_OPTIONS, FitSettings, Observation, Prior, Problem, Start, fit};
use hpa_core::plant::noise::GaussianNoise;

/// A day curve of `truth` on day 3 of hc20 (9 samples) of `kind`, by Dop853 at rtol 1e-13 on a
/// 2.5-minute grid, with 10 % log-normal noise.
fn day_curve(truth: &Patient, kind: MeasurementKind, g: &mut GaussianNoise) -> Vec<Observation> {
    let mut plant = Plant::new(truth, DoseModel::Oral);
    plant.options = SimOptions {
        method: Method::Dop853,
        rtol: 1e-13,
        atol: 1e-15,
    };
    let x0 = PlantState::new(equilibrium(truth).unwrap().state);
    let tr = simulate(&plant, x0, &Regimen::hc20().events(3), 3.0 * 1440.0, 2.5).unwrap();
    let sigma = 1.01f64.ln().sqrt();
    [
        450.0, 540.0, 600.0, 720.0, 810.0, 900.0, 1020.0, 1170.0, 1320.0,
    ]
    .iter()
    .map(|c| {
        let t = 2.0 * 1440.0 + c;
        let row = tr.t_min.iter().position(|x| (x - t).abs() < 1e-9).unwrap();
        // Before the dose at that instant, as a clinic samples.
        let c = if tr.dose_mg[row] > 0.0 {
            tr.x[row - 1][2]
        } else {
            tr.x[row][2]
        };
        Observation {
            t_min: t,
            cortisol_ug_dl: kind.of(truth, c).unwrap() * (sigma * g.sample()).exp(),
            kind,
            below_loq: false,
        }
    })
    .collect()
}

fn problem(patient: &Patient, obs: Vec<Observation>, names: &[&str]) -> Problem {
    Problem {
        patient: patient.clone(),
        dose_model: DoseModel::Oral,
        start: Start::UntreatedEquilibrium,
        doses: Regimen::hc20().events(3),
        observations: obs,
        priors: names
            .iter()
            .map(|n| Prior::default_for(patient, n).unwrap())
            .collect(),
        assay_cv: 0.1,
        options: FIT_OPTIONS,
    }
}

fn param(p: &Patient, name: &str) -> f64 {
    p.specs().iter().find(|s| s.name == name).unwrap().value
}

/// Total cortisol of `p` under 10/10 mg at 07:00/15:00 for 3 days from the hc20 steady state,
/// every 10 minutes of days 2–3.
fn held_out(p: &Patient) -> Vec<f64> {
    let plant = Plant::new(p, DoseModel::Oral);
    let x0 = periodic_steady_state(&plant, &Regimen::hc20()).unwrap();
    let doses = Regimen::parse("07:00=10,15:00=10").unwrap().events(3);
    let tr = simulate(&plant, x0, &doses, 3.0 * 1440.0, 10.0).unwrap();
    tr.x[144..].iter().map(|x| x[2]).collect()
}

fn rms(a: &[f64], b: &[f64]) -> f64 {
    (a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>() / a.len() as f64).sqrt()
}

/// Patient `i` of the binding population (seed 5) with the preset's HPA feedback gains: as in
/// the linear fit study, the truths differ in their kinetics (cl_free, v_free, ka, F, CBG), the
/// parameters a day curve can tell, not in the seed's feedback.
fn kinetic_truth(pop: &Population, i: u64) -> Patient {
    let (mut truth, _) = pop.draw(5, i).unwrap();
    let preset = Patient::preset(Preset::PrimaryHc);
    for k in ["k0", "k1", "k2"] {
        truth.set_param(k, param(&preset, k)).unwrap();
    }
    truth
}

#[test]
fn the_fit_learns_a_binding_patient_from_serum_or_saliva_and_predicts_better_than_linear() {
    let pop = Population::builtin_with("primary-hc", DoseModel::Oral, Kinetics::binding()).unwrap();
    let population = hc_binding(Preset::PrimaryHc);
    let linear = Patient::preset(Preset::PrimaryHc)
        .with_kinetics(Kinetics::Linear)
        .unwrap();
    let bound = default_free_for(&population.kinetics, DoseModel::Oral);
    let mut g = GaussianNoise::new(31, 1.0);
    let (mut serum_err, mut saliva_err) = (vec![], vec![]);
    let (mut rmse_bound, mut rmse_linear) = (vec![], vec![]);
    let n = 6;
    for i in 0..n {
        let truth = kinetic_truth(&pop, i);
        // CBG held at the true patient's value, as if measured.
        let mut measured = population.clone();
        measured.set_param("cbg", param(&truth, "cbg")).unwrap();
        let serum = day_curve(&truth, MeasurementKind::SerumTotal, &mut g);
        let fb = fit(
            &problem(&measured, serum.clone(), &bound),
            &FitSettings::default(),
        )
        .unwrap();
        let cl = param(&truth, "cl_free");
        serum_err.push((fb.estimates[0].estimate / cl - 1.0).abs());
        let saliva = day_curve(&truth, MeasurementKind::Saliva, &mut g);
        let fs = fit(&problem(&measured, saliva, &bound), &FitSettings::default()).unwrap();
        saliva_err.push((fs.estimates[0].estimate / cl - 1.0).abs());
        let fl = fit(
            &problem(&linear, serum, &default_free(DoseModel::Oral)),
            &FitSettings::default(),
        )
        .unwrap();
        let t = held_out(&truth);
        let (eb, el) = (
            rms(&held_out(&fb.patient), &t),
            rms(&held_out(&fl.patient), &t),
        );
        eprintln!(
            "patient {i}: cl_free {cl:.0} L/h, serum fit {:.0}, saliva fit {:.0}; held-out RMSE \
             binding {eb:.2} / linear {el:.2} µg/dL",
            fb.estimates[0].estimate, fs.estimates[0].estimate
        );
        rmse_bound.push(eb);
        rmse_linear.push(el);
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        0.5 * (v[v.len() / 2 - 1] + v[v.len() / 2])
    };
    assert!(median(&mut serum_err) < 0.10, "{serum_err:?}");
    assert!(median(&mut saliva_err) < 0.10, "{saliva_err:?}");
    // The held-out prediction error pooled over the patients, and patient by patient.
    let pooled = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let (pb, pl) = (pooled(&rmse_bound), pooled(&rmse_linear));
    assert!(
        pb < 0.8 * pl,
        "held-out RMSE, pooled: binding {pb} / linear {pl}"
    );
    let better = rmse_bound
        .iter()
        .zip(&rmse_linear)
        .filter(|(b, l)| b < l)
        .count();
    assert!(2 * better as u64 >= n, "binding better for {better} of {n}");
    // A salivary curve cannot be fitted with linear kinetics: they have no free cortisol.
    let saliva = day_curve(&kinetic_truth(&pop, 0), MeasurementKind::Saliva, &mut g);
    let e = fit(
        &problem(&linear, saliva, &default_free(DoseModel::Oral)),
        &FitSettings::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("binding") && e.contains("saliva"), "{e}");
}
