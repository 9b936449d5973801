//! Formulations as trial policies ([`crate::trial::Policy::Formulation`]): a formulation's daily
//! plan — fixed intakes of Plenadren or Efmody, a pump program, or the formulation's clinical
//! plan ([`plan_formulation`]) designed on the patient the arm knows — followed every day of the
//! run through the formulation's release ([`simulate_input`] on its depot), and its days counted
//! against the formulation's own rules. A pump loop ([`Delivery::PumpLoop`]) corrects its program
//! each sample of a continuous sensor on the simulated patient ([`run_pump_loop`]), its
//! controller's model the patient the arm knows.

use crate::control::zone::Zone;
use crate::dosing::{DoseModel, Regimen, format_clock};
use crate::error::{HpaError, Result, num};
use crate::formulation::{Formulation, PumpProgram};
use crate::formulation_plan::{FormulationPlan, PlanSetup, plan_formulation};
use crate::model::State;
use crate::model::circadian::DAY_MIN;
use crate::patient::Patient;
use crate::plant::interstitial::SensorSettings;
use crate::plant::noise::stream_seed;
use crate::plant::simulate::{Plant, PlantState, Trajectory, simulate_input};
use crate::pump_loop::{LoopLaw, PumpLimits, PumpLoopResult, PumpLoopSetup, run_pump_loop};
use crate::trial::{GivenDose, PatientRun, TrialSetup, untreated_state};

/// Clock times of an intake "on waking" [min after midnight]: 05:00–10:00.
pub const WAKING_INTAKE_MIN: (f64, f64) = (300.0, 600.0);
/// Clock times of an intake "at bedtime" [min after midnight]: 20:00–24:00.
pub const BEDTIME_INTAKE_MIN: (f64, f64) = (1200.0, DAY_MIN);

/// A formulation's daily plan in a trial.
#[derive(Debug, Clone, PartialEq)]
pub enum Delivery {
    /// The same intakes of Plenadren or Efmody every day, checked by [`Delivery::intakes`].
    Intakes {
        formulation: Formulation,
        regimen: Regimen,
    },
    /// A pump's daily program.
    Pump(PumpProgram),
    /// The formulation's clinical plan, designed per patient on the patient the arm knows
    /// (from its untreated state, against the trial's zone and rules), then followed.
    Clinical(Formulation),
    /// A pump loop on a continuous interstitial sensor: the program is the basal, the
    /// controller's model the patient the arm knows, the sensor and limits the defaults.
    PumpLoop(LoopProgram),
}

/// The programmed basal of a pump loop.
#[derive(Debug, Clone, PartialEq)]
pub enum LoopProgram {
    /// A given program.
    Program(PumpProgram),
    /// The pump's clinical plan, designed per patient on the patient the arm knows.
    Clinical,
}

impl Delivery {
    /// Fixed intakes of `formulation` (Plenadren or Efmody) under its rules: whole units;
    /// Plenadren once a day on waking; Efmody once at bedtime and once on waking.
    pub fn intakes(formulation: Formulation, regimen: Regimen) -> Result<Self> {
        check_units(formulation, &regimen)?;
        let times: Vec<f64> = regimen.items.iter().map(|i| i.0).collect();
        let on_waking = |t: f64| (WAKING_INTAKE_MIN.0..=WAKING_INTAKE_MIN.1).contains(&t);
        let at_bedtime = |t: f64| (BEDTIME_INTAKE_MIN.0..BEDTIME_INTAKE_MIN.1).contains(&t);
        let ok = match formulation {
            Formulation::Plenadren => times.len() == 1 && on_waking(times[0]),
            Formulation::Efmody => {
                times.len() == 2
                    && times.iter().any(|&t| on_waking(t))
                    && times.iter().any(|&t| at_bedtime(t))
            }
            Formulation::Ir | Formulation::Pump => {
                return Err(HpaError::input(
                    formulation.name(),
                    "fixed intakes are for plenadren and efmody (ir is regimen:SPEC, the pump a \
                     program of rates)",
                ));
            }
        };
        if !ok {
            return Err(HpaError::input(
                formulation.name(),
                format!(
                    "intakes at {}: {}",
                    clock_list(&times),
                    schedule_rule(formulation)
                ),
            ));
        }
        Ok(Delivery::Intakes {
            formulation,
            regimen,
        })
    }

    /// The formulation delivered.
    pub fn formulation(&self) -> Formulation {
        match self {
            Delivery::Intakes { formulation, .. } => *formulation,
            Delivery::Pump(_) | Delivery::PumpLoop(_) => Formulation::Pump,
            Delivery::Clinical(f) => *f,
        }
    }

    /// Whether the plan is designed on the patient, or its loop's controller models one (and so
    /// depends on what the arm knows).
    pub fn is_designed(&self) -> bool {
        matches!(self, Delivery::Clinical(_) | Delivery::PumpLoop(_))
    }
}

/// The schedule rule of a formulation, as errors state it.
fn schedule_rule(f: Formulation) -> &'static str {
    match f {
        Formulation::Plenadren => {
            "plenadren is taken once a day, on waking (one intake from 05:00 to 10:00)"
        }
        Formulation::Efmody => {
            "efmody is taken twice a day, at bedtime and on waking (one intake from 20:00 to \
             24:00, one from 05:00 to 10:00)"
        }
        Formulation::Ir | Formulation::Pump => "",
    }
}

fn clock_list(times: &[f64]) -> String {
    let t: Vec<String> = times.iter().map(|&t| format_clock(t)).collect();
    if t.is_empty() {
        "none".into()
    } else {
        t.join(", ")
    }
}

/// Every intake a sum of the formulation's whole units (multiples of its dose step), > 0.
fn check_units(f: Formulation, regimen: &Regimen) -> Result<()> {
    let step = f.dose_step_mg();
    for &(t, mg) in &regimen.items {
        if !(mg > 0.0 && f.is_whole_units(mg)) {
            let units: Vec<String> = f.strengths_mg().iter().map(|s| num(*s)).collect();
            return Err(HpaError::input(
                f.name(),
                format!(
                    "{} mg at {} is not made of whole {} mg units (they are not split); use a \
                     multiple of {} mg",
                    num(mg),
                    format_clock(t),
                    units.join(", "),
                    num(step)
                ),
            ));
        }
    }
    Ok(())
}

/// The daily plan of `delivery` for a patient whose arm knows `design` (starting from
/// `design_x0`), against the trial's zone and rules.
pub fn daily_plan(
    delivery: &Delivery,
    design: &Patient,
    design_x0: State,
    setup: &TrialSetup,
) -> Result<FormulationPlan> {
    let fixed = |formulation, intakes: Vec<(f64, f64)>, pump: Option<PumpProgram>| {
        let daily_mg = intakes.iter().map(|i| i.1).sum::<f64>()
            + pump.as_ref().map_or(0.0, PumpProgram::daily_total_mg);
        FormulationPlan {
            formulation,
            intakes,
            pump,
            daily_mg,
            cost: f64::NAN,
            simulated: 0,
        }
    };
    match delivery {
        Delivery::Intakes {
            formulation,
            regimen,
        } => Ok(fixed(*formulation, regimen.items.clone(), None)),
        Delivery::Pump(p) | Delivery::PumpLoop(LoopProgram::Program(p)) => {
            Ok(fixed(Formulation::Pump, vec![], Some(p.clone())))
        }
        Delivery::PumpLoop(LoopProgram::Clinical) => daily_plan(
            &Delivery::Clinical(Formulation::Pump),
            design,
            design_x0,
            setup,
        ),
        Delivery::Clinical(f) => {
            let zone = Zone::new(setup.reference.clone(), setup.clinical.waking);
            let mut ps = PlanSetup::guideline(design, PlantState::new(design_x0), &zone);
            ps.rules = setup.clinical.rules;
            plan_formulation(&ps, *f)
        }
    }
}

/// The run of `patient` from `x0` under `plan` every day: intakes as the patient takes them
/// (late, if drawn), the formulation's release on its depot, minute samples.
pub fn plan_run(
    patient: &Patient,
    x0: State,
    plan: &FormulationPlan,
    setup: &TrialSetup,
) -> Result<Trajectory> {
    check_oral(plan.formulation, setup)?;
    let t_end = f64::from(setup.days) * DAY_MIN;
    let events = Regimen {
        items: plan.intakes.clone(),
    }
    .events(setup.days);
    let taken = patient.clinic.taken(&events, t_end);
    let input = plan.formulation.depot_input(&taken);
    let input = match &plan.pump {
        Some(p) => p.depot_input(setup.days).merged(input),
        None => input,
    };
    let depot = plan.formulation.on_depot(patient);
    let plant = Plant {
        patient: &depot,
        dose_model: DoseModel::Oral,
        options: setup.sim,
    };
    simulate_input(&plant, PlantState::new(x0), &input, t_end, 1.0)
}

/// A formulation releases into the depot of the oral dose model only.
fn check_oral(formulation: Formulation, setup: &TrialSetup) -> Result<()> {
    if setup.dose_model == DoseModel::Oral {
        return Ok(());
    }
    Err(HpaError::input(
        "dose model",
        format!(
            "{}: the {} formulation releases into the depot of the oral dose model",
            setup.dose_model.name(),
            formulation.name()
        ),
    ))
}

/// Stream of the trial seed's per-patient stream that draws the pump loop's sensor.
const LOOP_SENSOR_STREAM: u64 = 0x5345_4e53;

/// The pump loop's sensor for patient `number` of a trial of `seed`: the defaults of
/// `hpa mpc --sensor interstitial`, seeded from (seed, number) alone.
pub fn loop_sensor(seed: u64, number: u64) -> SensorSettings {
    SensorSettings {
        seed: stream_seed(stream_seed(seed, number), LOOP_SENSOR_STREAM),
        ..SensorSettings::default()
    }
}

/// The pump loop of `plan`'s program on `patient` from `x0`, its controller modelling `design`
/// from `design_x0`, reading `sensor`, under the default limits and law, against the trial's
/// zone.
pub fn loop_run(
    patient: &Patient,
    x0: State,
    design: &Patient,
    design_x0: State,
    plan: &FormulationPlan,
    sensor: SensorSettings,
    setup: &TrialSetup,
) -> Result<PumpLoopResult> {
    check_oral(Formulation::Pump, setup)?;
    let program = plan.pump.clone().ok_or_else(|| {
        HpaError::input(
            "pump loop",
            format!("the {} plan has no pump program", plan.formulation.name()),
        )
    })?;
    let zone = Zone::new(setup.reference.clone(), setup.clinical.waking);
    run_pump_loop(&PumpLoopSetup {
        plant: patient,
        model: design,
        x0: PlantState::new(x0),
        model_x0: PlantState::new(design_x0),
        zone: &zone,
        program,
        limits: loop_limits(setup),
        law: LoopLaw::default(),
        sensor,
        days: setup.days,
    })
}

/// The loop's limits in a trial: the defaults, with the day's band and change rule those the
/// trial counts its days against (the rules, `--daily-max-mg`, the total before day 1).
fn loop_limits(setup: &TrialSetup) -> PumpLimits {
    let rules = &setup.clinical.rules;
    PumpLimits {
        daily_mg: [
            rules.daily_min_mg,
            rules
                .daily_max_mg
                .min(setup.limits.daily_max_mg)
                .max(rules.daily_min_mg),
        ],
        max_daily_change_mg: rules.max_daily_change_mg,
        before_day1_mg: Some(setup.clinical.current_total_mg),
        ..PumpLimits::default()
    }
}

/// The design patient's start: `x0` when the arm knows the patient itself.
pub fn design_start(patient: &Patient, x0: State, design: &Patient) -> Result<State> {
    if std::ptr::eq(patient, design) {
        Ok(x0)
    } else {
        untreated_state(design)
    }
}

/// Infused by the pump per day [mg] (its boluses are intakes).
fn infused_mg_per_day(plan: &FormulationPlan) -> f64 {
    plan.pump.as_ref().map_or(0.0, |p| {
        p.daily_total_mg() - p.boluses.iter().map(|b| b.1).sum::<f64>()
    })
}

/// Each day's total [mg]: its intakes and the pump's infusion that day.
fn daily_totals_mg(doses: &[GivenDose], infused_mg: &[f64]) -> Vec<f64> {
    let mut t = infused_mg.to_vec();
    for d in doses {
        t[(d.day - 1) as usize] += d.dose_mg;
    }
    t
}

/// Count `run`'s days against the formulation's own rules: the daily dose includes the pump's
/// infusion; `limit_violations` are intakes off the formulation's whole units plus days above
/// the trial's daily maximum (one intake may be the day's dose: no per-dose maximum);
/// `hard_stop_violations` are days outside the rules' daily band plus days changed by more than
/// the change rule allows (day 1 from the current total). The schedule rules (Plenadren once on
/// waking, Efmody at bedtime and on waking, the pump's rates) hold by construction.
pub fn count_days(run: &mut PatientRun, plan: &FormulationPlan, setup: &TrialSetup) {
    let infused = vec![infused_mg_per_day(plan); setup.days as usize];
    count_totals(run, plan.formulation, &infused, 0, setup);
}

/// [`count_days`] of a pump loop's run: each day's total is what the loop delivered, and
/// `limit_violations` adds the minutes above the maximum rate and the windows above their
/// maximum, recounted from the delivered record.
pub fn count_loop_days(run: &mut PatientRun, result: &PumpLoopResult, setup: &TrialSetup) {
    let rates = result.rate_per_minute();
    let infused: Vec<f64> = (0..setup.days as usize)
        .map(|d| {
            let day = rates
                .iter()
                .skip(d * DAY_MIN as usize)
                .take(DAY_MIN as usize);
            day.sum::<f64>() / 60.0
        })
        .collect();
    let breaches = result.minutes_above_max_rate() + result.window_violations();
    count_totals(run, Formulation::Pump, &infused, breaches, setup);
}

/// Count the days whose infusions are `infused_mg` (one a day) plus the run's doses, with
/// `breaches` more limit violations.
fn count_totals(
    run: &mut PatientRun,
    formulation: Formulation,
    infused_mg: &[f64],
    breaches: usize,
    setup: &TrialSetup,
) {
    let days = setup.days;
    let totals = daily_totals_mg(&run.doses, infused_mg);
    let step = formulation.dose_step_mg();
    let off_unit = run
        .doses
        .iter()
        .filter(|d| {
            let n = d.dose_mg / step;
            (n - n.round()).abs() > 1e-9 * n.max(1.0)
        })
        .count();
    let tol = 1e-9;
    let above = totals
        .iter()
        .filter(|&&t| t > setup.limits.daily_max_mg + tol)
        .count();
    let rules = &setup.clinical.rules;
    let mut previous = setup.clinical.current_total_mg;
    let mut stops = 0;
    for &t in &totals {
        let outside = t < rules.daily_min_mg - tol || t > rules.daily_max_mg + tol;
        stops += u32::from(outside) + u32::from(!rules.change_allows(previous, t));
        previous = t;
    }
    let m = &mut run.metrics;
    m.mean_daily_mg = totals.iter().sum::<f64>() / f64::from(days);
    m.limit_violations = (off_unit + above + breaches) as u32;
    m.hard_stop_violations = stops;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn intakes(f: Formulation, spec: &str) -> Result<Delivery> {
        Delivery::intakes(f, Regimen::parse(spec).unwrap())
    }

    #[test]
    fn fixed_intakes_follow_the_formulation_s_rules() {
        assert!(intakes(Formulation::Plenadren, "07:00=20").is_ok());
        assert!(intakes(Formulation::Plenadren, "07:00=25").is_ok());
        assert!(intakes(Formulation::Efmody, "23:00=20,07:00=10").is_ok());
        for (f, spec, needle) in [
            (
                Formulation::Plenadren,
                "07:00=7.5",
                "7.5 mg at 07:00 is not made of whole 5, 20 mg",
            ),
            (
                Formulation::Plenadren,
                "07:00=15,14:00=5",
                "once a day, on waking",
            ),
            (Formulation::Plenadren, "14:00=20", "intakes at 14:00"),
            (Formulation::Efmody, "07:00=20", "at bedtime and on waking"),
            (Formulation::Efmody, "23:00=12,07:00=10", "12 mg at 23:00"),
            (
                Formulation::Pump,
                "07:00=20",
                "fixed intakes are for plenadren and efmody",
            ),
        ] {
            let e = intakes(f, spec).unwrap_err().to_string();
            assert!(e.contains(needle), "{spec}: {e}");
        }
    }

    #[test]
    fn the_pump_s_infusion_is_in_the_daily_totals() {
        let plan = FormulationPlan {
            formulation: Formulation::Pump,
            intakes: vec![],
            pump: Some(PumpProgram::standard()),
            daily_mg: 18.0,
            cost: f64::NAN,
            simulated: 0,
        };
        let t = daily_totals_mg(&[], &[infused_mg_per_day(&plan); 3]);
        assert!(t.iter().all(|&d| (d - 18.0).abs() < 1e-9), "{t:?}");
    }
}
