//! The stepping controller: [`Controller`] runs the design its settings name — the QP-based
//! MPC of `paper` and `recommended` ([`QpController`]) or the clinical design
//! ([`crate::control::clinical::engine::ClinicalController`]) — behind one interface.
//!
//! The QP controller does all design once in [`QpController::new`] (operating point,
//! linearization, Kalman gain, known inputs, feasibility), then one [`QpController::step`] per
//! sample of the Ts grid.
//!
//! At sample k (t_k = k·Ts), `step(t_k, measured)`: (1) time update of the estimate from sample
//! k−1 with the dose taken there; (2) measurement update with the cortisol measured at t_k, if
//! any, taken before any dose at t_k; (3) if t_k is a dosing time, solve the MPC's QP, quantize
//! and pass the final guard; else no dose. The dose is assumed taken unless
//! [`Controller::record_dose`] says otherwise before the next step.
//!
//! Safety: whatever the inputs, every dose is clamped at the end to [0, min(max per dose, what is
//! left of the day's allowance)] and, unless quantization is `none`, lowered to a multiple of q.
//! If a QP fails, the fallback repeats the dose taken at the same clock time the day before
//! (0 on day 1), through the same guard, and says so ([`Event::QpFailed`]).

use nalgebra::DVector;

use super::clinical::engine::{ClinicalController, ClinicalDecision};
use super::estimator::Kalman;
use super::events::Event;
use super::mpc::{HorizonData, MpcProblem, build_problem};
use super::qp::{QpMethod, QpSolution, QpStatus};
use super::quantize::{Quantize, ceil_to_step, exact_search, floor_to_step, round_dose};
use super::reference::Reference;
use super::settings::{ControllerSettings, OperatingPointChoice};
use crate::design::feasibility::Feasibility;
use crate::design::linearize::{
    DesignModel, linearize_at, linearize_untreated, treated_operating_point,
};
use crate::dosing::{MAX_INPUT_DOSE_MG, check_dose_mg};
use crate::error::{HpaError, Result};
use crate::model::CORTISOL;
use crate::model::circadian::DAY_MIN;
use crate::patient::Patient;
use crate::plant::stepping::check_plausible;

/// One dosing opportunity and what the controller decided.
#[derive(Debug, Clone, PartialEq)]
pub struct DoseDecision {
    /// Calendar day, from 1.
    pub day: u32,
    /// Clock time [min after midnight].
    pub clock_min: f64,
    /// Absolute time [min].
    pub t_min: f64,
    /// Dose recommended [mg].
    pub dose_mg: f64,
    /// The QP's optimal first dose before quantization [mg] (NaN if the QP failed).
    pub continuous_mg: f64,
    /// True if the QP failed and the fallback decided.
    pub fallback: bool,
    /// How the QP's solve ended.
    pub qp_status: QpStatus,
    /// Its interior-point iterations (over both attempts when it took two).
    pub qp_iterations: u32,
    /// Solver attempts: 1, or 2 when the first setting failed (see [`crate::control::qp::Qp::solve`]);
    /// 0 for the clinical design, which solves no QP.
    pub qp_attempts: u8,
    /// What the clinical design planned (`None` for the QP designs).
    pub clinical: Option<ClinicalDecision>,
}

/// A cortisol measurement given to the controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    pub t_min: f64,
    /// Measured value, noise included [µg/dL].
    pub cortisol_ug_dl: f64,
}

/// The filter's estimate at a sample, after the measurement update (before the dose).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub t_min: f64,
    /// Estimated cortisol, c·x̂ + x_op,3 + d̂ [µg/dL] (what the controller believes it measured).
    pub cortisol_ug_dl: f64,
    /// Estimated output disturbance d̂ [µg/dL].
    pub disturbance_ug_dl: f64,
}

/// Solver statistics of a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SolverStats {
    /// QPs solved (one per dosing opportunity).
    pub solves: usize,
    /// QPs that failed (status not solved).
    pub failures: usize,
    /// QPs solved on the active set guessed from the unconstrained minimiser, confirmed by the
    /// KKT conditions (without Clarabel).
    pub active_set_solves: usize,
    /// QPs solved only at Clarabel's reduced tolerances (constraints verified).
    pub almost_solved: usize,
    /// QPs solved on the second attempt (with Clarabel's equilibration).
    pub retries: usize,
    /// Decisions made by the fallback.
    pub fallbacks: usize,
    /// Interior-point iterations, summed.
    pub iterations: u64,
    /// Clarabel's solve time, summed [s].
    pub solve_time_s: f64,
    /// Nodes visited by `exact` searches, summed.
    pub exact_nodes: usize,
    /// `exact` searches that hit the node cap (then `round` decided).
    pub exact_capped: usize,
    /// Relative residual of the Kalman DARE.
    pub dare_residual: f64,
    /// Iterations of the DARE solver.
    pub dare_iterations: usize,
}

/// What one step produced.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    pub t_min: f64,
    /// Recommended dose at t_min [mg] (0 when t_min is not a dosing time).
    pub dose_mg: f64,
    /// The decision, when t_min is a dosing time.
    pub decision: Option<DoseDecision>,
    /// The estimate after the measurement update, before the dose.
    pub estimate: Estimate,
    /// What this step must report.
    pub events: Vec<Event>,
}

/// The dose of the last stepped sample, not yet in the estimate.
#[derive(Debug, Clone, Copy)]
struct Pending {
    slot: usize,
    day: usize,
    /// Given that day before this dose [mg].
    day_before_mg: f64,
    dose_mg: f64,
}

/// The QP-based MPC with its estimator, stepped sample by sample (`paper`, `recommended`).
#[derive(Debug, Clone)]
pub struct QpController {
    settings: ControllerSettings,
    reference: Reference,
    design: DesignModel,
    kal: Kalman,
    /// Known term w of the design states for each sample slot of the day.
    known: Vec<DVector<f64>>,
    is_dose: Vec<bool>,
    per_day: usize,
    /// Index of the next sample to step.
    next_k: usize,
    pending: Option<Pending>,
    /// Taken per calendar day [mg], day 1 first, up to the current day.
    daily_mg: Vec<f64>,
    /// (day, dose [mg]) last taken at each slot: the fallback's "previous day".
    last_at_slot: Vec<Option<(usize, f64)>>,
    stats: SolverStats,
}

impl QpController {
    /// Design the controller for `patient` following `reference`, and say whether the limits
    /// can sustain it.
    pub fn new(
        patient: &Patient,
        settings: ControllerSettings,
        reference: Reference,
    ) -> Result<(QpController, Feasibility)> {
        settings.validate()?;
        let ts = settings.ts_min;
        let design = design_model(patient, &settings, &reference)?;
        check_plausible(patient, "controller design", 0.0, &design.x_op, 0.0)?;
        let kal = Kalman::new(&design, &settings.estimator)?;
        let per_day = settings.samples_per_day();
        let known = (0..per_day)
            .map(|s| {
                design.known_input(
                    patient,
                    s as f64 * ts,
                    settings.affine_term,
                    settings.circadian_feedforward,
                )
            })
            .collect();
        let mut is_dose = vec![false; per_day];
        for &t in &settings.dose_times_min {
            is_dose[((t / ts).round() as usize) % per_day] = true;
        }
        let feasibility = Feasibility::assess(
            patient,
            settings.dose_model,
            settings.deliverable_daily_mg(),
            reference.daily_mean(),
        )?;
        let stats = SolverStats {
            dare_residual: kal.dare.residual,
            dare_iterations: kal.dare.iterations,
            ..Default::default()
        };
        let ctl = QpController {
            settings,
            reference,
            design,
            kal,
            known,
            is_dose,
            per_day,
            next_k: 0,
            pending: None,
            daily_mg: vec![],
            last_at_slot: vec![None; per_day],
            stats,
        };
        Ok((ctl, feasibility))
    }

    /// The settings it was designed with.
    pub fn settings(&self) -> &ControllerSettings {
        &self.settings
    }

    /// Operating point of the design model `[CRH, ACTH, cortisol]`.
    pub fn operating_point(&self) -> [f64; 3] {
        self.design.x_op
    }

    /// Solver statistics so far.
    pub fn stats(&self) -> &SolverStats {
        &self.stats
    }

    /// Hydrocortisone taken per calendar day so far [mg], day 1 first.
    pub fn daily_totals_mg(&self) -> &[f64] {
        &self.daily_mg
    }

    /// Time of the next sample to step [min].
    pub fn next_t_min(&self) -> f64 {
        (self.next_k as f64) * self.settings.ts_min
    }

    /// Whether clock time `t_min` (any day) is a dosing time.
    pub fn is_dosing_time(&self, t_min: f64) -> bool {
        self.is_dose[self.slot(t_min)]
    }

    fn slot(&self, t_min: f64) -> usize {
        ((t_min / self.settings.ts_min).round() as usize) % self.per_day
    }

    /// Step to sample `t_min` (the next one of the Ts grid: 0, Ts, 2·Ts, …) with the cortisol
    /// measured there [µg/dL], if any, before any dose at `t_min`. Bad input (another time, a
    /// measurement that is not a finite number >= 0) is refused before anything changes: the
    /// controller stays at the same sample, so the step can be retried.
    pub fn step(&mut self, t_min: f64, measured_ug_dl: Option<f64>) -> Result<Step> {
        let want = self.next_t_min();
        if t_min.is_nan() || (t_min - want).abs() > 1e-6 {
            return Err(HpaError::input(
                "time",
                format!("{t_min} min; the controller's next sample is at {want} min"),
            ));
        }
        if let Some(y) = measured_ug_dl
            && !(y.is_finite() && y >= 0.0)
        {
            return Err(HpaError::input(
                "measured cortisol",
                format!(
                    "{y} µg/dL at t = {t_min} min; expected a finite value >= 0 (cortisol cannot \
                     be negative)"
                ),
            ));
        }
        self.time_update()?;
        let k = self.next_k;
        self.next_k += 1;
        let x_op_c = self.design.x_op[CORTISOL];
        if let Some(y) = measured_ug_dl {
            self.kal.measurement_update(y - x_op_c);
        }
        let estimate = Estimate {
            t_min,
            cortisol_ug_dl: self.kal.output() + x_op_c,
            disturbance_ug_dl: self.kal.z[self.kal.z.len() - 1],
        };
        let day = k / self.per_day;
        if self.daily_mg.len() <= day {
            self.daily_mg.resize(day + 1, 0.0);
        }
        let mut events = vec![];
        let decision = if self.is_dose[k % self.per_day] {
            Some(self.decide(k, &mut events))
        } else {
            None
        };
        let dose_mg = decision.as_ref().map_or(0.0, |d| d.dose_mg);
        self.pending = Some(Pending {
            slot: k % self.per_day,
            day,
            day_before_mg: self.daily_mg[day],
            dose_mg: 0.0,
        });
        self.take(dose_mg);
        Ok(Step {
            t_min,
            dose_mg,
            decision,
            estimate,
            events,
        })
    }

    /// Tell the controller that the dose actually taken at the last stepped sample was
    /// `dose_mg` (instead of the recommendation): the estimate and the day's total follow it.
    pub fn record_dose(&mut self, dose_mg: f64) -> Result<()> {
        check_dose_mg("dose taken", dose_mg)?;
        if self.pending.is_none() {
            return Err(HpaError::input(
                "dose taken",
                "before the first step; step to the dose's sample first",
            ));
        }
        self.take(dose_mg);
        Ok(())
    }

    fn take(&mut self, dose_mg: f64) {
        if let Some(p) = self.pending.as_mut() {
            p.dose_mg = dose_mg;
            self.daily_mg[p.day] = p.day_before_mg + dose_mg;
            if self.is_dose[p.slot] {
                self.last_at_slot[p.slot] = Some((p.day, dose_mg));
            }
        }
    }

    /// Time update with the pending dose, from the last stepped sample to the next.
    fn time_update(&mut self) -> Result<()> {
        let Some(p) = self.pending.take() else {
            return Ok(());
        };
        self.kal.time_update(p.dose_mg, &self.known[p.slot]);
        if !self.kal.z.iter().all(|v| v.is_finite()) {
            let t = (self.next_k - 1) as f64 * self.settings.ts_min;
            return Err(HpaError::numerical(
                "Kalman filter",
                format!("non-finite estimate at t = {t} min"),
            ));
        }
        Ok(())
    }

    /// The QP over the horizon from sample k.
    fn problem(&self, k: usize, with_minimums: bool) -> MpcProblem {
        let (ts, per_day, np) = (self.settings.ts_min, self.per_day, self.settings.horizon);
        let t_k = k as f64 * ts;
        let day = k / per_day;
        let mut h = HorizonData {
            known: (0..np).map(|i| &self.known[(k + i) % per_day]).collect(),
            r_dev: (1..=np)
                .map(|j| {
                    self.reference.value(t_k + (j * ts as usize) as f64)
                        - self.design.x_op[CORTISOL]
                })
                .collect(),
            opportunity_offsets: vec![],
            opportunity_days: vec![],
            current_day: day,
            given_today_mg: self.daily_mg[day],
            day_minimums: vec![],
        };
        for i in 0..np {
            if self.is_dose[(k + i) % per_day] {
                h.opportunity_offsets.push(i);
                h.opportunity_days.push((k + i) / per_day);
            }
        }
        if with_minimums {
            h.day_minimums = self.day_minimums(k, &h.opportunity_days);
        }
        build_problem(&self.kal, &self.settings, &h)
    }

    /// For a daily minimum: (day, what must still be given) for each day of the horizon from
    /// sample k whose remaining opportunities all lie in the horizon, capped at what those
    /// opportunities can give.
    fn day_minimums(&self, k: usize, opportunity_days: &[usize]) -> Vec<(usize, f64)> {
        let s = &self.settings;
        if s.daily_min_mg <= 0.0 {
            return vec![];
        }
        let last_slot = (0..self.per_day)
            .rev()
            .find(|&i| self.is_dose[i])
            .unwrap_or(0);
        let mut days = opportunity_days.to_vec();
        days.dedup();
        days.into_iter()
            .filter(|&d| d * self.per_day + last_slot < k + s.horizon)
            .map(|d| {
                let given = self.daily_mg.get(d).copied().unwrap_or(0.0);
                let n = opportunity_days.iter().filter(|&&od| od == d).count() as f64;
                let need = (s.daily_min_reached_mg() - given).max(0.0);
                (d, need.min(n * self.per_dose_cap_mg()))
            })
            .collect()
    }

    /// Largest dose one opportunity can give: the per-dose maximum, in whole steps unless
    /// quantization is `none` [mg].
    fn per_dose_cap_mg(&self) -> f64 {
        let s = &self.settings;
        match s.quantize {
            Quantize::None => s.max_dose_mg,
            _ => floor_to_step(s.max_dose_mg, s.dose_step_mg),
        }
    }

    /// The least dose at dosing sample k that still lets today reach the daily minimum with the
    /// day's later opportunities at their cap [mg] (a step multiple unless `none`).
    fn lower_bound_mg(&self, k: usize) -> f64 {
        let s = &self.settings;
        if s.daily_min_mg <= 0.0 {
            return 0.0;
        }
        let (day, slot) = (k / self.per_day, k % self.per_day);
        let later = ((slot + 1)..self.per_day)
            .filter(|&i| self.is_dose[i])
            .count() as f64;
        let need = s.daily_min_reached_mg() - self.daily_mg[day] - later * self.per_dose_cap_mg();
        match s.quantize {
            // The least r with given + r ≥ minimum in floating point, as the allowance is the
            // largest r with given + r ≤ maximum.
            Quantize::None if later == 0.0 => {
                let (min, given) = (s.daily_min_reached_mg(), self.daily_mg[day]);
                let mut r = need.max(0.0);
                while r < MAX_INPUT_DOSE_MG && given + r < min {
                    r = f64::from_bits(r.to_bits() + 1);
                }
                r
            }
            Quantize::None => need.max(0.0),
            _ => ceil_to_step(need, s.dose_step_mg),
        }
    }

    /// The decision at dosing sample k.
    fn decide(&mut self, k: usize, events: &mut Vec<Event>) -> DoseDecision {
        let t_k = k as f64 * self.settings.ts_min;
        let day = k / self.per_day;
        let mut problem = self.problem(k, true);
        let limit = self.settings.max_dose_mg.min(remaining_allowance_mg(
            self.settings.daily_max_mg,
            self.daily_mg[day],
        ));
        let clock = t_k % DAY_MIN;
        self.stats.solves += 1;
        let yesterday = match self.last_at_slot[k % self.per_day] {
            Some((d, dose)) if d + 1 == day => dose,
            _ => 0.0,
        };
        let ctx = DecisionContext {
            limit_mg: limit,
            yesterday_mg: yesterday,
            day: day as u32 + 1,
            clock_min: clock,
        };
        let lower = self.lower_bound_mg(k);
        if lower > limit {
            events.push(Event::DailyMinimumUnreachable {
                day: day as u32 + 1,
                daily_min_mg: self.settings.daily_min_mg,
                given_mg: self.daily_mg[day],
            });
        }
        let mut solved = problem.qp.solve();
        if solved.is_err() && self.settings.daily_min_mg > 0.0 {
            // Blocking ties doses of different days together, so the minimum of one day and the
            // maximum of another can leave no (or no interior) point; the QP then plans without
            // the minimums and the final guard keeps them.
            problem = self.problem(k, false);
            solved = problem.qp.solve();
        }
        let (status, iterations, attempts) = match &solved {
            Ok(s) => (s.status, s.iterations, s.attempts),
            Err(_) => (QpStatus::Failed, 0, 2),
        };
        let (raw, continuous, fallback) = decide(
            &self.settings,
            &problem,
            solved,
            &ctx,
            &mut self.stats,
            events,
        );
        DoseDecision {
            day: day as u32 + 1,
            clock_min: clock,
            t_min: t_k,
            dose_mg: guard(raw, lower, limit, &self.settings),
            continuous_mg: continuous,
            fallback,
            qp_status: status,
            qp_iterations: iterations,
            qp_attempts: attempts,
            clinical: None,
        }
    }
}

/// The stepping controller of any design.
#[derive(Debug, Clone)]
pub struct Controller(Design);

// One controller per loop: the unboxed QP design's size costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
enum Design {
    Qp(QpController),
    Clinical(Box<ClinicalController>),
}

impl Controller {
    /// Design the controller the settings name for `patient` following `reference` (the
    /// clinical design: the zone around it), and say whether the limits can sustain it.
    pub fn new(
        patient: &Patient,
        settings: ControllerSettings,
        reference: Reference,
    ) -> Result<(Controller, Feasibility)> {
        Controller::with_draws(patient, settings, reference, None)
    }

    /// As [`Controller::new`]; the clinical design with `draws` (posterior draws of a fit)
    /// keeps the share of draws with waking cortisol below 3 µg/dL within its risk limit.
    /// The QP designs ignore the draws.
    pub fn with_draws(
        patient: &Patient,
        settings: ControllerSettings,
        reference: Reference,
        draws: Option<&[Patient]>,
    ) -> Result<(Controller, Feasibility)> {
        if settings.clinical.is_some() {
            let (c, f) = ClinicalController::new(patient, settings, reference, draws)?;
            Ok((Controller(Design::Clinical(Box::new(c))), f))
        } else {
            let (c, f) = QpController::new(patient, settings, reference)?;
            Ok((Controller(Design::Qp(c)), f))
        }
    }

    /// The settings it was designed with.
    pub fn settings(&self) -> &ControllerSettings {
        match &self.0 {
            Design::Qp(c) => c.settings(),
            Design::Clinical(c) => c.settings(),
        }
    }

    /// Operating point of the design model `[CRH, ACTH, cortisol]` (the clinical design: the
    /// state it assumes at t = 0, on the current regimen).
    pub fn operating_point(&self) -> [f64; 3] {
        match &self.0 {
            Design::Qp(c) => c.operating_point(),
            Design::Clinical(c) => c.operating_point(),
        }
    }

    /// Solver statistics so far.
    pub fn stats(&self) -> &SolverStats {
        match &self.0 {
            Design::Qp(c) => c.stats(),
            Design::Clinical(c) => c.stats(),
        }
    }

    /// Hydrocortisone taken per calendar day so far [mg], day 1 first.
    pub fn daily_totals_mg(&self) -> &[f64] {
        match &self.0 {
            Design::Qp(c) => c.daily_totals_mg(),
            Design::Clinical(c) => c.daily_totals_mg(),
        }
    }

    /// Time of the next step [min]: the next sample of the Ts grid (the clinical design: or
    /// the next dosing time, whichever comes first).
    pub fn next_t_min(&self) -> f64 {
        match &self.0 {
            Design::Qp(c) => c.next_t_min(),
            Design::Clinical(c) => c.next_t_min(),
        }
    }

    /// Whether clock time `t_min` (any day) is a dosing time.
    pub fn is_dosing_time(&self, t_min: f64) -> bool {
        match &self.0 {
            Design::Qp(c) => c.is_dosing_time(t_min),
            Design::Clinical(c) => c.is_dosing_time(t_min),
        }
    }

    /// Whether steps may come at any minute (the clinical design: any time after the last step
    /// up to [`Controller::next_t_min`]) rather than only at `next_t_min`.
    pub fn steps_at_any_minute(&self) -> bool {
        matches!(self.0, Design::Clinical(_))
    }

    /// The clinical controller, when that is the design.
    pub fn clinical(&self) -> Option<&ClinicalController> {
        match &self.0 {
            Design::Qp(_) => None,
            Design::Clinical(c) => Some(c),
        }
    }

    /// Step to `t_min` with the cortisol measured there [µg/dL], if any, before any dose at
    /// `t_min` (the QP designs: the next sample of the Ts grid, 0, Ts, 2·Ts, …).
    pub fn step(&mut self, t_min: f64, measured_ug_dl: Option<f64>) -> Result<Step> {
        match &mut self.0 {
            Design::Qp(c) => c.step(t_min, measured_ug_dl),
            Design::Clinical(c) => c.step(t_min, measured_ug_dl),
        }
    }

    /// Tell the controller that the dose actually taken at the last stepped time was
    /// `dose_mg` (instead of the recommendation): the estimate and the day's total follow it.
    pub fn record_dose(&mut self, dose_mg: f64) -> Result<()> {
        match &mut self.0 {
            Design::Qp(c) => c.record_dose(dose_mg),
            Design::Clinical(c) => c.record_dose(dose_mg),
        }
    }
}

/// The design model the settings ask for.
fn design_model(
    patient: &Patient,
    s: &ControllerSettings,
    reference: &Reference,
) -> Result<DesignModel> {
    match s.operating_point {
        OperatingPointChoice::Untreated => linearize_untreated(patient, s.dose_model, s.ts_min),
        OperatingPointChoice::ReferenceMean => {
            let u_max = s
                .dose_model
                .mean_input_rate(&patient.dose, s.deliverable_daily_mg());
            let (x, u) = treated_operating_point(patient, reference.daily_mean(), u_max)?;
            linearize_at(patient, x, u, s.dose_model, s.ts_min)
        }
    }
}

/// What a decision needs besides the QP.
struct DecisionContext {
    /// min(max per dose, what is left of the day's allowance) [mg].
    limit_mg: f64,
    /// Dose taken at the same clock time the day before [mg] (0 on day 1).
    yesterday_mg: f64,
    /// Calendar day (from 1) and clock time [min] of the decision.
    day: u32,
    clock_min: f64,
}

/// Turn the QP's outcome into a dose before the final guard: (dose, continuous optimum, fallback).
/// A failed QP → the previous day's dose at this clock time (the guard then fits it to the limits).
fn decide(
    cfg: &ControllerSettings,
    problem: &MpcProblem,
    solved: Result<QpSolution>,
    ctx: &DecisionContext,
    stats: &mut SolverStats,
    events: &mut Vec<Event>,
) -> (f64, f64, bool) {
    let sol = match solved {
        Ok(sol) => sol,
        Err(error) => {
            stats.failures += 1;
            stats.fallbacks += 1;
            events.push(Event::QpFailed {
                day: ctx.day,
                clock_min: ctx.clock_min,
                error,
                fallback_mg: ctx.yesterday_mg,
            });
            return (ctx.yesterday_mg, f64::NAN, true);
        }
    };
    stats.iterations += u64::from(sol.iterations);
    stats.active_set_solves += usize::from(sol.method == QpMethod::ActiveSet);
    stats.solve_time_s += sol.solve_time_s;
    stats.almost_solved += usize::from(sol.status == QpStatus::AlmostSolved);
    stats.retries += usize::from(sol.attempts > 1);
    let c = sol.v[0];
    let q = cfg.dose_step_mg;
    let d = match cfg.quantize {
        Quantize::None => c,
        Quantize::Round => round_dose(c, q, ctx.limit_mg),
        Quantize::Exact => {
            match exact_search(&problem.qp, q, &problem.upper, cfg.max_exact_nodes) {
                Some(r) => {
                    stats.exact_nodes += r.nodes;
                    r.v[0]
                }
                None => {
                    stats.exact_capped += 1;
                    if stats.exact_capped == 1 {
                        events.push(Event::ExactCapped {
                            day: ctx.day,
                            clock_min: ctx.clock_min,
                            max_nodes: cfg.max_exact_nodes,
                        });
                    }
                    round_dose(c, q, ctx.limit_mg)
                }
            }
        }
    };
    (d, c, false)
}

/// What is left of the day's allowance [mg]: the largest r ≥ 0 with `given_mg + r ≤ daily_max_mg`
/// in floating point, so that a dose up to r keeps the day's running total (accumulated by
/// addition) within the maximum. With a step such as 0.1 mg, `daily_max − given` alone can round
/// so that `given + (daily_max − given)` exceeds the maximum by an ulp (a day total of
/// 30.000000000000004 mg under a 30-mg limit).
fn remaining_allowance_mg(daily_max_mg: f64, given_mg: f64) -> f64 {
    let mut r = (daily_max_mg - given_mg).max(0.0);
    while r > 0.0 && given_mg + r > daily_max_mg {
        // The next float below r (r is positive and finite here).
        r = f64::from_bits(r.to_bits() - 1);
    }
    r
}

/// The final guard: a dose in [lower, limit] (the limit wins when they cross: a maximum is never
/// broken for a minimum), a multiple of q unless quantization is `none` (to rounding: the
/// multiple is capped at `limit` itself when the two differ by an ulp). `lower` is 0 without a
/// daily minimum and a multiple of q otherwise.
fn guard(dose: f64, lower: f64, limit: f64, cfg: &ControllerSettings) -> f64 {
    let limit = limit.max(0.0);
    let d = if dose.is_finite() {
        dose.clamp(0.0, limit)
    } else {
        0.0
    };
    let d = match cfg.quantize {
        Quantize::None => d,
        _ => floor_to_step(d, cfg.dose_step_mg)
            .min(floor_to_step(limit, cfg.dose_step_mg))
            .min(limit),
    };
    if lower > d {
        let cap = match cfg.quantize {
            Quantize::None => limit,
            _ => floor_to_step(limit, cfg.dose_step_mg).min(limit),
        };
        d.max(lower.min(cap))
    } else {
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::qp::Qp;
    use crate::patient::Preset;
    use nalgebra::{DMatrix, DVector};

    fn tiny_problem() -> MpcProblem {
        MpcProblem {
            qp: Qp {
                h: DMatrix::identity(1, 1),
                g: DVector::from_element(1, -100.0),
                a: DMatrix::from_element(1, 1, 1.0),
                b: DVector::from_element(1, 15.0),
            },
            blocking: vec![0],
            opportunity_offsets: vec![0],
            upper: vec![15.0],
        }
    }

    #[test]
    fn failed_qp_falls_back_to_yesterday_within_the_limits_and_says_so() {
        let cfg = ControllerSettings::paper();
        let mut stats = SolverStats::default();
        let mut events = vec![];
        let ctx = DecisionContext {
            limit_mg: 7.0,
            yesterday_mg: 15.0,
            day: 2,
            clock_min: 480.0,
        };
        let failed = Err(HpaError::numerical(
            "QP (Clarabel)",
            "status NumericalError",
        ));
        let (raw, cont, fb) = decide(&cfg, &tiny_problem(), failed, &ctx, &mut stats, &mut events);
        assert!(fb && cont.is_nan() && raw == 15.0);
        assert_eq!(guard(raw, 0.0, ctx.limit_mg, &cfg), 5.0);
        assert_eq!((stats.failures, stats.fallbacks), (1, 1));
        let note = events[0].to_string();
        assert!(
            matches!(events[0], Event::QpFailed { day: 2, .. })
                && note.contains("day 2 08:00")
                && note.contains("fallback"),
            "{note}"
        );
    }

    #[test]
    fn guard_keeps_every_limit_whatever_the_raw_dose() {
        for q in [Quantize::Round, Quantize::Exact, Quantize::None] {
            let cfg = ControllerSettings {
                quantize: q,
                ..ControllerSettings::paper()
            };
            for raw in [
                f64::NAN,
                f64::INFINITY,
                f64::NEG_INFINITY,
                -3.0,
                0.0,
                4.9,
                7.5,
                14.99,
                15.0,
                1e9,
            ] {
                for limit in [-1.0, 0.0, 3.0, 12.0, 15.0] {
                    let d = guard(raw, 0.0, limit, &cfg);
                    assert!(
                        d.is_finite() && d >= 0.0 && d <= limit.max(0.0),
                        "{q:?} {raw} {limit} → {d}"
                    );
                    if q != Quantize::None {
                        assert_eq!(d % 5.0, 0.0, "{raw} {limit} → {d}");
                    }
                }
            }
        }
    }

    #[test]
    fn remaining_allowance_never_lets_the_sum_pass_the_maximum() {
        assert_eq!(remaining_allowance_mg(30.0, 10.0), 20.0);
        assert_eq!(remaining_allowance_mg(30.0, 35.0), 0.0);
        let given = 0.1 + 0.2; // 0.30000000000000004
        let r = remaining_allowance_mg(30.0, given);
        assert!(given + r <= 30.0 && 30.0 - (given + r) < 1e-14, "{r:?}");
        // Every running total of tenths that has not passed 30 mg.
        let mut given = 0.0;
        while given <= 30.0 {
            let r = remaining_allowance_mg(30.0, given);
            assert!(given + r <= 30.0 && r >= 0.0, "{given:?} + {r:?}");
            given += 0.1;
        }
    }

    #[test]
    fn steps_must_follow_the_sample_grid_and_recorded_doses_count() {
        let p = Patient::preset(Preset::Primary);
        let (mut c, f) = QpController::new(
            &p,
            ControllerSettings::recommended(),
            Reference::Constant(10.0),
        )
        .unwrap();
        assert!(f.feasible);
        assert!(c.record_dose(5.0).is_err(), "no sample stepped yet");
        assert!(c.step(60.0, None).is_err(), "the first sample is t = 0");
        for k in 0..8 {
            let s = c.step(60.0 * k as f64, Some(2.0)).unwrap();
            assert!(s.decision.is_none() && s.dose_mg == 0.0);
        }
        // 08:00: a dose is recommended; the patient takes 2.5 mg instead.
        let s = c.step(480.0, Some(2.0)).unwrap();
        assert!(s.dose_mg > 0.0, "{s:?}");
        c.record_dose(2.5).unwrap();
        assert_eq!(c.daily_totals_mg(), &[2.5]);
        assert!(c.record_dose(-1.0).is_err() && c.record_dose(f64::NAN).is_err());
        // An extra dose off the dosing times counts toward the day's total.
        c.step(540.0, None).unwrap();
        c.record_dose(20.0).unwrap();
        assert_eq!(c.daily_totals_mg(), &[22.5]);
        for k in 10..14 {
            c.step(60.0 * k as f64, None).unwrap();
        }
        // 14:00: at most 30 − 22.5 = 7.5 mg is left, as multiples of 5 mg: 5 at most.
        let s = c.step(840.0, None).unwrap();
        assert!(s.decision.is_some() && s.dose_mg <= 5.0, "{s:?}");
        assert!(c.step(f64::NAN, None).is_err());
        assert!(c.step(900.0, Some(f64::INFINITY)).is_err());
    }

    #[test]
    fn a_refused_measurement_leaves_the_controller_where_it_was() {
        let p = Patient::preset(Preset::Primary);
        let settings = ControllerSettings::recommended();
        let (mut c, _) = Controller::new(&p, settings.clone(), Reference::Constant(10.0)).unwrap();
        let (mut twin, _) = Controller::new(&p, settings, Reference::Constant(10.0)).unwrap();
        for bad in [f64::NAN, f64::INFINITY, -3.0] {
            let e = c.step(0.0, Some(bad)).unwrap_err().to_string();
            assert!(e.contains("measured cortisol"), "{e}");
            // Still at t = 0: the retry is accepted and nothing was stepped.
            assert_eq!(c.next_t_min(), 0.0);
            assert!(c.record_dose(1.0).is_err());
        }
        for k in 0..9 {
            let t = 60.0 * k as f64;
            let a = c.step(t, Some(2.0)).unwrap();
            let b = twin.step(t, Some(2.0)).unwrap();
            assert_eq!(a, b, "the refused steps left no trace");
            if k == 8 {
                assert!(c.step(540.0, Some(-0.5)).is_err());
                assert_eq!(c.next_t_min(), 540.0);
                c.record_dose(2.5).unwrap();
                twin.record_dose(2.5).unwrap();
            }
        }
        assert_eq!(c.daily_totals_mg(), twin.daily_totals_mg());
        // 0 µg/dL is a value (an assay at its floor), not an error.
        assert!(c.step(540.0, Some(0.0)).is_ok());
    }

    #[test]
    fn a_daily_minimum_out_of_reach_after_missed_doses_is_said_and_the_maximum_kept() {
        let p = Patient::preset(Preset::Primary);
        let s = ControllerSettings {
            daily_min_mg: 25.0,
            ..ControllerSettings::paper()
        };
        let (mut c, _) = QpController::new(&p, s, Reference::Constant(3.0)).unwrap();
        let mut last = None;
        for k in 0..=20 {
            let step = c.step(60.0 * k as f64, Some(3.0)).unwrap();
            if step.decision.is_some() && k < 20 {
                c.record_dose(0.0).unwrap(); // missed
            }
            last = Some(step);
        }
        let s = last.unwrap();
        assert_eq!(s.dose_mg, 15.0, "{s:?}");
        assert!(
            matches!(
                s.events[..],
                [Event::DailyMinimumUnreachable { day: 1, .. }]
            ),
            "{:?}",
            s.events
        );
    }

    #[test]
    fn the_estimate_follows_a_recorded_dose_not_the_recommendation() {
        // Two controllers fed the same measurements; one is told a 15-mg dose was taken at
        // 08:00. One sample later its estimate is higher by exactly the design model's
        // response c·Bd·15 (no measurement in between to correct it).
        let p = Patient::preset(Preset::Secondary);
        let make = || {
            QpController::new(&p, ControllerSettings::paper(), Reference::Constant(10.0))
                .unwrap()
                .0
        };
        let (mut a, mut b) = (make(), make());
        for k in 0..=8 {
            let t = 60.0 * k as f64;
            a.step(t, Some(1.0)).unwrap();
            b.step(t, Some(1.0)).unwrap();
        }
        a.record_dose(0.0).unwrap();
        b.record_dose(15.0).unwrap();
        let ea = a.step(540.0, None).unwrap().estimate;
        let eb = b.step(540.0, None).unwrap().estimate;
        let cb = b.kal.c.dot(&b.kal.b);
        assert!(
            ((eb.cortisol_ug_dl - ea.cortisol_ug_dl) - 15.0 * cb).abs() < 1e-9,
            "{ea:?} {eb:?} {cb}"
        );
        assert!(cb > 0.0);
    }
}
