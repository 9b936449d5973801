//! The formulations workflow: one patient's clinical plan within each formulation
//! ([`hpa_core::formulation_plan`]), run on the patient's own model from the untreated
//! equilibrium, with the clinical measures of the plan's last day against the zone around the
//! goal (the healthy profile by default).

use hpa_core::control::clinical::stops::DayRules;
use hpa_core::control::zone::{ClockWindow, LOW_UG_DL, Zone};
use hpa_core::dosing::format_clock;
use hpa_core::formulation::Formulation;
use hpa_core::formulation_plan::{
    FormulationPlan, PLAN_DAYS, PlanSetup, last_day_cortisol_at, plan_formulation, plan_trajectory,
};
use hpa_core::metrics::{ClinicalMetrics, clinical_metrics};
use hpa_core::model::circadian::DAY_MIN;
use hpa_core::patient::Patient;
use hpa_core::plant::simulate::Trajectory;
use serde_json::json;

use super::error::{Error, Field, Result};
use super::parse::{self, Initial};
use super::patient::PatientSpec;
use super::reference::{Goal, ReferenceSpec};

/// What to plan and compare.
#[derive(Debug, Clone, PartialEq)]
pub struct FormulationsRequest {
    pub patient: PatientSpec,
    /// In output order, each once.
    pub formulations: Vec<Formulation>,
    /// The goal of the zone (default: the healthy profile).
    pub reference: ReferenceSpec,
    /// Waking hours of the clinical measures (09:00–20:00).
    pub waking: ClockWindow,
    /// Daily totals, hours and doses a plan must meet (the guideline's).
    pub rules: DayRules,
}

impl FormulationsRequest {
    /// `formulations` for `patient` against the healthy profile under the guideline's rules.
    pub fn new(patient: PatientSpec, formulations: Vec<Formulation>) -> Self {
        FormulationsRequest {
            patient,
            formulations,
            reference: ReferenceSpec::Healthy,
            waking: ClockWindow::WAKING,
            rules: DayRules::guideline(),
        }
    }
}

/// One formulation's plan and its run.
#[derive(Debug, Clone)]
pub struct FormulationRow {
    pub plan: FormulationPlan,
    /// [`PLAN_DAYS`] days at 1-min samples.
    pub trajectory: Trajectory,
    /// From day 2 on.
    pub clinical: ClinicalMetrics,
    /// Cortisol at 07:00 of the last day, before that day's waking dose acts [µg/dL].
    pub cortisol_0700_ug_dl: f64,
}

/// The plans side by side.
#[derive(Debug, Clone)]
pub struct FormulationsResult {
    pub patient: Patient,
    pub goal: Goal,
    pub zone: Zone,
    pub rows: Vec<FormulationRow>,
}

/// Plan every formulation of `req`.
pub fn compare_formulations(req: &FormulationsRequest) -> Result<FormulationsResult> {
    if req.formulations.is_empty() {
        return Err(Error::setting(
            Field::Formulations,
            "none given: expected one or more of ir, plenadren, efmody, pump",
        ));
    }
    if let Some((i, f)) = req
        .formulations
        .iter()
        .enumerate()
        .find(|(i, f)| req.formulations[..*i].contains(f))
    {
        return Err(Error::entry(
            Field::Formulations,
            i,
            None,
            format!("{} is named twice", f.name()),
        ));
    }
    let patient = req.patient.build()?;
    let (reference, goal) = req.reference.build()?;
    let zone = Zone::new(reference, req.waking);
    let x0 =
        parse::initial_state(&patient, Initial::Equilibrium).map_err(|e| req.patient.blame(e))?;
    let setup = PlanSetup {
        rules: req.rules,
        ..PlanSetup::guideline(&patient, x0, &zone)
    };
    let mut rows = Vec::with_capacity(req.formulations.len());
    for &f in &req.formulations {
        let plan = plan_formulation(&setup, f).map_err(|e| req.patient.explain(e))?;
        let trajectory = plan_trajectory(&setup, &plan).map_err(|e| req.patient.explain(e))?;
        rows.push(FormulationRow {
            clinical: clinical_metrics(&trajectory, &zone, PLAN_DAYS),
            cortisol_0700_ug_dl: last_day_cortisol_at(&trajectory, 420.0),
            plan,
            trajectory,
        });
    }
    Ok(FormulationsResult {
        patient,
        goal,
        zone,
        rows,
    })
}

impl FormulationsResult {
    /// The patient, the goal and the table of `hpa compare --formulations` (its columns, the
    /// numbers unrounded), each row with the plan's intakes and the pump's blocks.
    pub fn record(&self) -> serde_json::Value {
        let rows: Vec<serde_json::Value> = self
            .rows
            .iter()
            .map(|row| {
                let (p, c) = (&row.plan, &row.clinical);
                let intakes: Vec<_> = p
                    .intakes
                    .iter()
                    .filter(|i| i.1 > 0.0)
                    .map(|&(t, mg)| {
                        json!({
                            "clock": format_clock(t),
                            "dose_mg": mg,
                            "units": whole_units(p.formulation, mg).map(|u| {
                                u.iter()
                                    .map(|&(count, strength_mg)| {
                                        json!({"count": count, "strength_mg": strength_mg})
                                    })
                                    .collect::<Vec<_>>()
                            }),
                        })
                    })
                    .collect();
                let rates: Vec<_> = p
                    .pump
                    .iter()
                    .flat_map(|q| &q.blocks)
                    .map(|b| {
                        json!({
                            "start": format_clock(b.start_min),
                            "end": clock_or_midnight(b.end_min),
                            "mg_per_h": b.rate_mg_per_h,
                        })
                    })
                    .collect();
                json!({
                    "formulation": p.formulation.name(),
                    "plan": plan_text(p),
                    "daily_mg": p.daily_mg,
                    "intakes_per_day": p.intakes_per_day(),
                    "waking_time_below_3": c.waking_time_below_3,
                    "time_below_zone": c.time_below_zone,
                    "time_above_zone": c.time_above_zone,
                    "min_waking_cortisol_ug_dl": c.min_waking_cortisol_ug_dl,
                    "cortisol_0700_ug_dl": row.cortisol_0700_ug_dl,
                    "below_3_at_0700": row.cortisol_0700_ug_dl < LOW_UG_DL,
                    "cost": p.cost,
                    "intakes": intakes,
                    "rates": rates,
                })
            })
            .collect();
        json!({
            "patient": self.patient.preset.name(),
            "goal": {
                "kind": self.goal.kind,
                "description": self.goal.description,
                "daily_mean_ug_dl": self.goal.daily_mean_ug_dl,
            },
            "days": PLAN_DAYS,
            "rows": rows,
            "zone": super::compare::zone_json(&self.zone),
        })
    }
}

/// A dose as the fewest whole tablets or capsules of the formulation's strengths, largest
/// first: `(count, strength [mg])`; `None` for the pump, and when whole units do not make the
/// dose exactly (a halved immediate-release tablet).
pub fn whole_units(formulation: Formulation, dose_mg: f64) -> Option<Vec<(u32, f64)>> {
    let strengths = formulation.strengths_mg();
    if strengths.is_empty() || !dose_mg.is_finite() || dose_mg <= 0.0 {
        return None;
    }
    let mut by_size: Vec<f64> = strengths.to_vec();
    by_size.sort_by(|a, b| b.total_cmp(a));
    // The strengths on the market each divide the next larger (5 | 10 | 20, 5 | 20), so taking
    // the largest first gives the fewest units.
    let mut left = dose_mg;
    let mut units = Vec::new();
    for s in by_size {
        let n = ((left + 1e-9) / s).floor();
        if n >= 1.0 {
            units.push((n as u32, s));
            left -= n * s;
        }
    }
    (left.abs() < 1e-9).then_some(units)
}

/// A clock time, the day's end as `24:00`.
fn clock_or_midnight(t_min: f64) -> String {
    if t_min >= DAY_MIN {
        "24:00".to_string()
    } else {
        format_clock(t_min)
    }
}

/// A plan as text: `07:00=20;…` for intakes, `00:00-02:00@0.2;…` (mg/h) for the pump.
pub fn plan_text(plan: &hpa_core::formulation_plan::FormulationPlan) -> String {
    let mut parts: Vec<String> = plan
        .intakes
        .iter()
        .filter(|i| i.1 > 0.0)
        .map(|&(t, mg)| {
            format!(
                "{}={}",
                hpa_core::dosing::format_clock(t),
                hpa_core::num(mg)
            )
        })
        .collect();
    if let Some(p) = &plan.pump {
        parts.extend(p.blocks.iter().map(|b| {
            let end = clock_or_midnight(b.end_min);
            format!(
                "{}-{end}@{}",
                hpa_core::dosing::format_clock(b.start_min),
                hpa_core::num(b.rate_mg_per_h)
            )
        }));
    }
    parts.join(";")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn whole_units_are_the_fewest_tablets_or_capsules_of_the_strengths() {
        assert_eq!(
            whole_units(Formulation::Plenadren, 20.0),
            Some(vec![(1, 20.0)])
        );
        assert_eq!(
            whole_units(Formulation::Plenadren, 30.0),
            Some(vec![(1, 20.0), (2, 5.0)])
        );
        assert_eq!(
            whole_units(Formulation::Efmody, 15.0),
            Some(vec![(1, 10.0), (1, 5.0)])
        );
        assert_eq!(
            whole_units(Formulation::Ir, 25.0),
            Some(vec![(1, 20.0), (1, 5.0)])
        );
        // Half a tablet, a pump and no dose are not whole units.
        assert_eq!(whole_units(Formulation::Ir, 7.5), None);
        assert_eq!(whole_units(Formulation::Pump, 10.0), None);
        assert_eq!(whole_units(Formulation::Efmody, 0.0), None);
    }
}
