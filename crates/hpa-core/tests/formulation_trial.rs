//! The pump's clinical plans in a trial meet the pump's rules on every patient: block rates from
//! 0 to 5 mg/h on its 0.1 mg/h resolution, accepted by `PumpProgram::new`, and a daily total
//! within the guideline's 15–25 mg; the trial's run of the plan counts no hard stop.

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
