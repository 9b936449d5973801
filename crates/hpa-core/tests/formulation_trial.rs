//! The pump's clinical plans in a trial meet the pump's rules on every patient: block rates from
//! 0 to 5 mg/h on its 0.1 mg/h resolution, accepted by `PumpProgram::new`, and a daily total
//! within the guideline's 15–25 mg; the trial's run of the plan counts no hard stop. A pump
//! loop's controller models the patient the arm knows, its sensor drawn from seed and patient.

use hpa_core::control::reference::Reference;
use hpa_core::dosing::DoseModel;
use hpa_core::formulation::{Formulation, PumpProgram, strengths};
use hpa_core::formulation_trial::{Delivery, daily_plan};
use hpa_core::population::Population;
use hpa_core::trial::{
    Knowledge, Limits, Policy, TrialMeasure, TrialSetup, run_patient_knowing, trial_sim_options,
    untreated_state,
};

fn setup() -> TrialSetup {
    TrialSetup {
        days: 3,
        reference: Reference::constant(10.0).unwrap(),
        dose_model: DoseModel::Oral,
        limits: Limits {
            max_dose_mg: 15.0,
            daily_max_mg: 30.0,
            dose_step_mg: 5.0,
        },
        sample_clock_min: vec![],
        profile_clock_min: vec![420.0],
        sim: trial_sim_options(),
        clinical: Default::default(),
    }
}

#[test]
fn clinical_pump_plans_meet_the_pump_s_rules_on_every_patient() {
    let pop = Population::builtin("primary-hc", DoseModel::Oral).unwrap();
    let s = setup();
    let delivery = Delivery::Clinical(Formulation::Pump);
    for i in 1..=25 {
        let (p, _) = pop.draw(11, i).unwrap();
        let x0 = untreated_state(&p).unwrap();
        let plan = daily_plan(&delivery, &p, x0, &s).unwrap();
        let program = plan.pump.clone().expect("a pump program");
        assert!(plan.intakes.is_empty(), "patient {i}");
        for b in &program.blocks {
            let r = b.rate_mg_per_h;
            assert!(
                (0.0..=strengths::PUMP_MAX_RATE_MG_PER_H).contains(&r),
                "patient {i}: {r}"
            );
            let steps = r / strengths::PUMP_RATE_STEP_MG_PER_H;
            assert!(
                (steps - steps.round()).abs() < 1e-9,
                "patient {i}: {r} mg/h"
            );
        }
        PumpProgram::new(program.blocks.clone(), vec![]).unwrap();
        let total = program.daily_total_mg();
        assert!(
            (15.0 - 1e-9..=25.0 + 1e-9).contains(&total),
            "patient {i}: {total} mg/day"
        );
        let knows = Knowledge {
            design: &p,
            draws: None,
            measure: TrialMeasure::None,
            curves: None,
            patient: i,
            seed: 1,
        };
        let run =
            run_patient_knowing(&p, x0, &Policy::Formulation(delivery.clone()), &s, knows).unwrap();
        assert!(
            (run.metrics.mean_daily_mg - total).abs() < 1e-9,
            "patient {i}"
        );
        assert_eq!(run.metrics.hard_stop_violations, 0, "patient {i}");
        assert_eq!(run.metrics.limit_violations, 0, "patient {i}");
        assert!(run.doses.is_empty(), "patient {i}");
    }
}

/// A pump loop's run in the trial: its controller models the patient the arm knows (another
/// model gives another run), its sensor is drawn from (trial seed, patient) alone, and its
/// delivered record keeps the limits.
#[test]
fn a_pump_loop_models_what_the_arm_knows_and_draws_its_sensor_from_seed_and_patient() {
    use hpa_core::formulation_trial::LoopProgram;
    use hpa_core::patient::{Patient, Preset};
    let pop = Population::builtin("primary-hc", DoseModel::Oral).unwrap();
    let s = setup();
    let policy = Policy::Formulation(Delivery::PumpLoop(LoopProgram::Program(
        PumpProgram::standard(),
    )));
    let typical = Patient::preset(Preset::PrimaryHc);
    let (p, _) = pop.draw(11, 2).unwrap();
    let x0 = untreated_state(&p).unwrap();
    let run = |design: &Patient, patient: u64, seed: u64| {
        let knows = Knowledge {
            design,
            draws: None,
            measure: TrialMeasure::None,
            curves: None,
            patient,
            seed,
        };
        run_patient_knowing(&p, x0, &policy, &s, knows).unwrap()
    };
    let oracle = run(&p, 2, 1);
    assert_eq!(oracle, run(&p, 2, 1));
    assert_ne!(oracle, run(&typical, 2, 1));
    assert_ne!(oracle, run(&p, 3, 1));
    assert_ne!(oracle, run(&p, 2, 2));
    assert_eq!(oracle.metrics.limit_violations, 0);
    assert!(oracle.doses.is_empty());
    // The loop corrects the 18 mg/day program: its delivered total differs from it.
    assert!((oracle.metrics.mean_daily_mg - 18.0).abs() > 1e-6);
}
