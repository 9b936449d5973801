//! Clinical plans within a formulation: the daily plan of least clinical cost
//! ([`crate::control::clinical::objective`]) among those a formulation allows, judged on the
//! patient's own model.
//!
//! A plan is a vector of slot values: the doses [mg] at the formulation's usual times
//! ([`Formulation::usual_times_min`]) or, for the pump, the rates [mg/h] of its seven blocks
//! ([`PUMP_BLOCKS_MIN`]). The rules: immediate release — the guideline's day rules
//! ([`DayRules::broken`]: daily total, at least two doses, the largest first), doses in 2.5 mg
//! steps; Plenadren — one intake on waking, whole 5/20 mg tablets; Efmody — one at bedtime and
//! one on waking, whole capsules; the pump — block rates on its 0.1 mg/h resolution within its
//! limit. Every plan's daily total stays within the rules' daily limits.
//!
//! Candidates are screened by superposition: the cortisol of the last of [`PLAN_DAYS`] days
//! under the plan repeated daily, from the base plan's run plus each slot's change times its
//! response (a secant over [`RESPONSE_STEP`] of the slot's unit), on the cost grid. The best
//! screened candidates ([`VERIFIED`]) are then simulated on the full model and the least cost
//! there wins. The pump's rates are searched by coordinate descent on the screened cost,
//! re-linearized once around its result.

use crate::control::clinical::objective::{ClinicalWeights, GRID_MIN, ZoneDay, ZoneGrid};
use crate::control::clinical::stops::DayRules;
use crate::control::zone::Zone;
use crate::dosing::{DoseModel, Regimen};
use crate::error::{HpaError, Result};
use crate::formulation::{DepotInput, Formulation, PumpBlock, PumpProgram, strengths};
use crate::model::circadian::DAY_MIN;
use crate::patient::Patient;
use crate::plant::simulate::{Plant, PlantState, SimOptions, Trajectory, simulate_input};

/// Days a plan is run from the start; the last is costed (cortisol's half-life is about 2 h,
/// the axis settles within a day).
pub const PLAN_DAYS: u32 = 3;
/// Screened candidates simulated on the full model.
pub const VERIFIED: usize = 4;
/// Secant step of a slot's response, in the slot's units (mg or mg/h).
pub const RESPONSE_STEP: f64 = 2.0;
/// The pump's blocks (Hindmarsh & Geertsma 2017): 00–02, 02–04, 04–08, 08–12, 12–16, 16–19,
/// 19–24 h [min after midnight].
pub const PUMP_BLOCKS_MIN: [(f64, f64); 7] = [
    (0.0, 120.0),
    (120.0, 240.0),
    (240.0, 480.0),
    (480.0, 720.0),
    (720.0, 960.0),
    (960.0, 1140.0),
    (1140.0, 1440.0),
];

/// Integration of the planning runs: relative 1e-6 (the plans' costs to about 1e-5).
pub const PLAN_OPTIONS: SimOptions = SimOptions {
    method: crate::plant::simulate::Method::Dopri5,
    rtol: 1e-6,
    atol: 1e-9,
};

/// What a plan is judged on.
#[derive(Debug, Clone)]
pub struct PlanSetup<'a> {
    pub patient: &'a Patient,
    /// The state at 00:00 of day 1.
    pub x0: PlantState,
    pub zone: &'a Zone,
    pub weights: ClinicalWeights,
    pub rules: DayRules,
    /// Integration of the planning runs.
    pub options: SimOptions,
}

impl<'a> PlanSetup<'a> {
    /// `patient` from `x0` against `zone` with the clinical design's weights, the guideline's
    /// day rules and [`PLAN_OPTIONS`].
    pub fn guideline(patient: &'a Patient, x0: PlantState, zone: &'a Zone) -> Self {
        PlanSetup {
            patient,
            x0,
            zone,
            weights: ClinicalWeights::default(),
            rules: DayRules::guideline(),
            options: PLAN_OPTIONS,
        }
    }
}

/// A formulation's plan.
#[derive(Debug, Clone)]
pub struct FormulationPlan {
    pub formulation: Formulation,
    /// Intakes `(clock time [min after midnight], dose [mg])`, by time; none for the pump.
    pub intakes: Vec<(f64, f64)>,
    /// The pump's program.
    pub pump: Option<PumpProgram>,
    /// Hydrocortisone per day [mg].
    pub daily_mg: f64,
    /// Clinical cost of the last day on the full model.
    pub cost: f64,
    /// Candidates simulated on the full model.
    pub simulated: usize,
}

impl FormulationPlan {
    /// The plan's depot input on days 1..=days.
    pub fn depot_input(&self, days: u32) -> DepotInput {
        let intakes = Regimen {
            items: self.intakes.clone(),
        }
        .events(days);
        let input = self.formulation.depot_input(&intakes);
        match &self.pump {
            Some(p) => p.depot_input(days).merged(input),
            None => input,
        }
    }

    /// Intakes a day (the pump's infusion counts as none).
    pub fn intakes_per_day(&self) -> usize {
        self.intakes.iter().filter(|i| i.1 > 0.0).count()
    }
}

/// `rate_mg_per_h` on the pump's resolution, as the nearest double to its decimal (2.3, not
/// 23 × 0.1).
fn on_resolution(rate_mg_per_h: f64) -> f64 {
    let per_mg_h = (1.0 / strengths::PUMP_RATE_STEP_MG_PER_H).round();
    (rate_mg_per_h * per_mg_h).round() / per_mg_h
}

/// Slots of a formulation's plan: its usual times, or the pump's blocks.
fn slot_count(f: Formulation) -> usize {
    match f {
        Formulation::Pump => PUMP_BLOCKS_MIN.len(),
        _ => f.usual_times_min().len(),
    }
}

/// The plan of slot values `v`.
fn plan_of(f: Formulation, v: &[f64]) -> FormulationPlan {
    let (intakes, pump) = match f {
        Formulation::Pump => {
            let blocks = PUMP_BLOCKS_MIN
                .iter()
                .zip(v)
                .map(|(&(start_min, end_min), &rate)| PumpBlock {
                    start_min,
                    end_min,
                    rate_mg_per_h: on_resolution(rate),
                })
                .collect();
            (
                vec![],
                Some(PumpProgram {
                    blocks,
                    boluses: vec![],
                }),
            )
        }
        _ => {
            let mut i: Vec<(f64, f64)> = f
                .usual_times_min()
                .iter()
                .copied()
                .zip(v.iter().copied())
                .collect();
            i.sort_by(|a, b| a.0.total_cmp(&b.0));
            (i, None)
        }
    };
    let daily_mg = pump
        .as_ref()
        .map_or_else(|| v.iter().sum(), PumpProgram::daily_total_mg);
    FormulationPlan {
        formulation: f,
        intakes,
        pump,
        daily_mg,
        cost: f64::NAN,
        simulated: 0,
    }
}

/// Whether slot values `v` meet `f`'s rules under `rules`.
fn allowed(f: Formulation, v: &[f64], rules: &DayRules) -> bool {
    let plan = plan_of(f, v);
    let daily_ok =
        plan.daily_mg >= rules.daily_min_mg - 1e-9 && plan.daily_mg <= rules.daily_max_mg + 1e-9;
    daily_ok
        && match f {
            // On waking (07:00) the largest, as the guideline's day rules say.
            Formulation::Ir => rules.broken(&plan.intakes, None).is_empty(),
            Formulation::Plenadren => v[0] > 0.0,
            Formulation::Efmody => v.iter().all(|&d| d > 0.0),
            Formulation::Pump => v
                .iter()
                .all(|&r| (0.0..=strengths::PUMP_MAX_RATE_MG_PER_H).contains(&r)),
        }
}

/// Every allowed vector of whole-unit doses of a tablet or capsule formulation.
fn enumerate(f: Formulation, rules: &DayRules) -> Vec<Vec<f64>> {
    let step = f.dose_step_mg();
    let levels = (rules.daily_max_mg / step).floor() as usize;
    let n = slot_count(f);
    let mut out = Vec::new();
    let mut idx = vec![0usize; n];
    loop {
        let v: Vec<f64> = idx.iter().map(|&k| k as f64 * step).collect();
        if allowed(f, &v, rules) {
            out.push(v);
        }
        let mut i = 0;
        while i < n {
            idx[i] += 1;
            if idx[i] <= levels {
                break;
            }
            idx[i] = 0;
            i += 1;
        }
        if i == n {
            return out;
        }
    }
}

/// The planning problem of one formulation on a setup.
struct Problem<'s, 'a> {
    setup: &'s PlanSetup<'a>,
    formulation: Formulation,
    depot: Patient,
    grid: ZoneGrid,
}

impl<'s, 'a> Problem<'s, 'a> {
    fn new(setup: &'s PlanSetup<'a>, formulation: Formulation) -> Self {
        let depot = formulation.on_depot(setup.patient);
        let t0 = f64::from(PLAN_DAYS - 1) * DAY_MIN;
        Problem {
            setup,
            formulation,
            depot,
            grid: ZoneGrid::new(&ZoneDay::new(setup.zone), t0, t0 + DAY_MIN),
        }
    }

    /// Cortisol on the cost grid of the last day under slot values `v` (full model).
    fn cortisol(&self, v: &[f64]) -> Result<Vec<f64>> {
        let mut plant = Plant::new(&self.depot, DoseModel::Oral);
        plant.options = self.setup.options;
        let input = plan_of(self.formulation, v).depot_input(PLAN_DAYS);
        let t_end_min = f64::from(PLAN_DAYS) * DAY_MIN;
        let tr = simulate_input(&plant, self.setup.x0, &input, t_end_min, GRID_MIN)?;
        Ok(self.grid.t_min.iter().map(|&t| tr.cortisol_at(t)).collect())
    }

    fn cost(&self, cortisol: &[f64], v: &[f64]) -> f64 {
        let w = &self.setup.weights;
        self.grid.cost(cortisol, w) + w.dose_per_mg * plan_of(self.formulation, v).daily_mg
    }

    /// The base run and each slot's response per unit around `v0`.
    fn responses(&self, v0: &[f64]) -> Result<(Vec<f64>, Vec<Vec<f64>>)> {
        let base = self.cortisol(v0)?;
        let mut r = Vec::with_capacity(v0.len());
        for j in 0..v0.len() {
            let mut v = v0.to_vec();
            v[j] += RESPONSE_STEP;
            let c = self.cortisol(&v)?;
            r.push(
                c.iter()
                    .zip(&base)
                    .map(|(a, b)| (a - b) / RESPONSE_STEP)
                    .collect(),
            );
        }
        Ok((base, r))
    }

    /// The screened cost of `v` from the responses around `v0`.
    fn screened(&self, lin: &(Vec<f64>, Vec<Vec<f64>>), v0: &[f64], v: &[f64]) -> f64 {
        let (base, r) = lin;
        let mut c = base.clone();
        for (j, rj) in r.iter().enumerate() {
            let dv = v[j] - v0[j];
            if dv != 0.0 {
                for (ci, ri) in c.iter_mut().zip(rj) {
                    *ci += dv * ri;
                }
            }
        }
        self.cost(&c, v)
    }

    /// Simulate the best screened candidates of `ranked` (cost, v) and return the best.
    fn verify(&self, mut ranked: Vec<(f64, Vec<f64>)>) -> Result<(f64, Vec<f64>, usize)> {
        ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut best: Option<(f64, Vec<f64>)> = None;
        let n = ranked.len().min(VERIFIED);
        for (_, v) in ranked.into_iter().take(VERIFIED) {
            let j = self.cost(&self.cortisol(&v)?, &v);
            if best.as_ref().is_none_or(|b| j < b.0) {
                best = Some((j, v));
            }
        }
        let (j, v) = best.expect("at least one candidate");
        Ok((j, v, n))
    }

    /// Coordinate descent of the pump's rates on the screened cost from `v0`.
    fn descend(&self, v0: &[f64]) -> Result<Vec<f64>> {
        let lin = self.responses(v0)?;
        let step = strengths::PUMP_RATE_STEP_MG_PER_H;
        let mut v = v0.to_vec();
        let mut j_now = self.screened(&lin, v0, &v);
        for _ in 0..500 {
            let mut moved = false;
            for k in 0..v.len() {
                for d in [step, -step, 5.0 * step, -5.0 * step] {
                    let mut c = v.clone();
                    c[k] = on_resolution(c[k] + d);
                    if !allowed(self.formulation, &c, &self.setup.rules) {
                        continue;
                    }
                    let j = self.screened(&lin, v0, &c);
                    if j < j_now - 1e-12 {
                        (v, j_now, moved) = (c, j, true);
                    }
                }
            }
            if !moved {
                break;
            }
        }
        Ok(v)
    }
}

/// The clinical plan of `formulation` on `setup`.
pub fn plan_formulation(setup: &PlanSetup, formulation: Formulation) -> Result<FormulationPlan> {
    let p = Problem::new(setup, formulation);
    let (cost, v, simulated) = match formulation {
        Formulation::Pump => {
            let standard: Vec<f64> = PumpProgram::standard()
                .blocks
                .iter()
                .map(|b| b.rate_mg_per_h)
                .collect();
            let first = p.descend(&standard)?;
            let second = p.descend(&first)?;
            p.verify(vec![(0.0, second), (1.0, first), (2.0, standard)])?
        }
        f => {
            let candidates = enumerate(f, &setup.rules);
            if candidates.is_empty() {
                return Err(HpaError::input(
                    "formulation plan",
                    format!(
                        "no whole-unit plan of {} meets a daily total of {}–{} mg",
                        f.name(),
                        setup.rules.daily_min_mg,
                        setup.rules.daily_max_mg
                    ),
                ));
            }
            // The base: the middle candidate by daily total.
            let mut by_total = candidates.clone();
            by_total.sort_by(|a, b| a.iter().sum::<f64>().total_cmp(&b.iter().sum::<f64>()));
            let v0 = by_total[by_total.len() / 2].clone();
            let lin = p.responses(&v0)?;
            let ranked = candidates
                .into_iter()
                .map(|v| (p.screened(&lin, &v0, &v), v))
                .collect();
            p.verify(ranked)?
        }
    };
    let mut plan = plan_of(formulation, &v);
    plan.cost = cost;
    plan.simulated = simulated;
    Ok(plan)
}

/// The clinical cost of `plan` on the full model (the last of [`PLAN_DAYS`] days), as the
/// planner judges its candidates.
pub fn plan_cost(setup: &PlanSetup, plan: &FormulationPlan) -> Result<f64> {
    let p = Problem::new(setup, plan.formulation);
    let v = slots_of(plan);
    Ok(p.cost(&p.cortisol(&v)?, &v))
}

/// The slot values of `plan` (the inverse of `plan_of`).
fn slots_of(plan: &FormulationPlan) -> Vec<f64> {
    match &plan.pump {
        Some(p) => p.blocks.iter().map(|b| b.rate_mg_per_h).collect(),
        None => {
            let times = plan.formulation.usual_times_min();
            times
                .iter()
                .map(|t| plan.intakes.iter().filter(|i| i.0 == *t).map(|i| i.1).sum())
                .collect()
        }
    }
}

/// The full 1-min trajectory of `plan` on `setup` over [`PLAN_DAYS`] days (the pump's depot).
pub fn plan_trajectory(setup: &PlanSetup, plan: &FormulationPlan) -> Result<Trajectory> {
    let depot = plan.formulation.on_depot(setup.patient);
    let mut plant = Plant::new(&depot, DoseModel::Oral);
    plant.options = setup.options;
    let input = plan.depot_input(PLAN_DAYS);
    simulate_input(
        &plant,
        setup.x0,
        &input,
        f64::from(PLAN_DAYS) * DAY_MIN,
        1.0,
    )
}

/// Cortisol of a 1-min trajectory at a clock time of its last day [µg/dL].
pub fn last_day_cortisol_at(tr: &Trajectory, clock_min: f64) -> f64 {
    let t = f64::from(PLAN_DAYS - 1) * DAY_MIN + clock_min;
    tr.cortisol_at(t)
}
