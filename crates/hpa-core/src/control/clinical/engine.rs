//! The clinical controller, stepped at any minute: the model state and the disturbance
//! estimate follow the doses and the measurements; at a dosing time it chooses a plan
//! ([`super::plan`]) among the candidates ([`super::candidates`]) and passes the final guard.
//!
//! Timing: `step(t, measured)` at any t after the last step and not past the next scheduled
//! event (`next_t_min`: the next multiple of Ts or the next dosing time, whichever is first).
//! The measurement at t is taken before the dose at t (a value below 0, assay noise around 0,
//! weighs as one at the assay's floor: [`super::disturbance`]); the dose is assumed taken unless
//! `record_dose` says otherwise before the next step.
//!
//! The final guard: a dose is a multiple of q within the per-dose maximum and what is left of
//! the day's maximum, 0 at a dosing time the bedtime rule blocks, and the rest of the day must
//! still be able to meet every hard stop with it. When no candidate meets them (doses taken
//! off the plan, a current regimen outside the rules), or the planner fails, the dose is the
//! current regimen's at this slot, kept within the maxima — never zero for want of a plan —
//! and the decision says so ([`crate::control::Event::ClinicalFallback`]).

use super::candidates::{Candidate, DayState, candidates, levels, project, standard_regimen};
use super::disturbance::DisturbanceFilter;
use super::objective::{ZoneDay, ZoneGrid};
use super::plan::Judge;
use super::predict::Model;
use super::risk::ScenarioRisk;
use super::stops::{DayRules, HardStop};
use super::{ClinicalSettings, MAX_COMBINATIONS};
use crate::control::controller::{DoseDecision, Estimate, SolverStats, Step};
use crate::control::events::{Event, FallbackCause};
use crate::control::qp::QpStatus;
use crate::control::quantize::floor_to_step;
use crate::control::reference::Reference;
use crate::control::settings::ControllerSettings;
use crate::control::zone::Zone;
use crate::design::feasibility::Feasibility;
use crate::dosing::check_dose_mg;
use crate::error::{HpaError, Result, Setting};
use crate::model::CORTISOL;
use crate::model::circadian::{DAY_MIN, clock_min};
use crate::patient::Patient;
use crate::plant::simulate::{PlantState, SimOptions};

/// Why a clinical decision gave its dose.
#[derive(Debug, Clone, PartialEq)]
pub enum DecisionReason {
    /// The chosen plan's dose.
    Planned,
    /// The dosing time lies after the latest dose the bedtime rule allows: no dose.
    AfterBedtimeLimit,
    /// No plan met the hard stops, or planning failed: the current regimen's dose.
    Fallback {
        /// The hard stops in conflict (relaxing any one admits a plan; empty if planning
        /// failed).
        broken: Vec<HardStop>,
        /// The planner's error, if it failed.
        error: Option<HpaError>,
    },
}

/// What a clinical decision planned, for the edges to show.
#[derive(Debug, Clone, PartialEq)]
pub struct ClinicalDecision {
    pub reason: DecisionReason,
    /// The plan's regimen for the next day [mg per slot] (empty when no plan was chosen).
    pub regimen_mg: Vec<f64>,
    /// Candidates that met every hard stop (and the risk limit), screened, and simulated.
    pub candidates: usize,
    pub simulated: usize,
    /// Cost of the chosen plan ([`super::objective`]).
    pub cost: f64,
    /// Predicted minutes of waking cortisol below 3 µg/dL over the plan's horizon.
    pub predicted_waking_low_min: f64,
    /// With posterior draws: the draws (of those simulated) below 3 µg/dL on the plan's
    /// regimen, and whether the risk limit could be met.
    pub low_draws: Option<usize>,
    pub risk_met: Option<bool>,
}

/// The clinical controller.
#[derive(Debug, Clone)]
pub struct ClinicalController {
    settings: ControllerSettings,
    cs: ClinicalSettings,
    zone: ZoneDay,
    rules: DayRules,
    /// Every dosing time (clock, ascending) and those the bedtime rule allows.
    dose_times: Vec<f64>,
    slots: Vec<f64>,
    levels: Vec<f64>,
    model: Model,
    responses: Vec<Vec<f64>>,
    /// The current regimen on the slots, and its daily total [mg].
    current: Vec<f64>,
    current_total_mg: f64,
    start: PlantState,
    state: PlantState,
    t_state: f64,
    filter: DisturbanceFilter,
    last_t: Option<f64>,
    /// The dose of the last step, not yet in the model state: (time, mg, day, index in its day).
    pending: Option<(f64, f64, usize, usize)>,
    /// Doses taken per calendar day: (clock, mg).
    days: Vec<Vec<(f64, f64)>>,
    totals: Vec<f64>,
    stats: SolverStats,
    risk: Option<ScenarioRisk>,
    /// Whether an unreachable risk limit was said.
    risk_said: bool,
    /// The last plan's simulated cortisol, while the patient follows it (screening's base).
    followed: Option<Followed>,
}

/// A plan the patient is following: its decision time and day, the doses it planned from its
/// slot on, and the model's cortisol on its grid (without the offset).
#[derive(Debug, Clone)]
struct Followed {
    t_min: f64,
    day: usize,
    slot: usize,
    today: Vec<f64>,
    raw: Vec<f64>,
}

impl ClinicalController {
    /// Design for `patient` with the zone around `reference`; with `draws`, plan under the
    /// risk limit over them.
    pub fn new(
        patient: &Patient,
        settings: ControllerSettings,
        reference: Reference,
        draws: Option<&[Patient]>,
    ) -> Result<(Self, Feasibility)> {
        settings.validate()?;
        let cs = settings
            .clinical
            .clone()
            .ok_or_else(|| HpaError::setting(Setting::Preset, "not the clinical design"))?;
        let rules = settings.day_rules();
        let mut dose_times = settings.dose_times_min.clone();
        dose_times.sort_by(f64::total_cmp);
        let slots: Vec<f64> = dose_times
            .iter()
            .copied()
            .filter(|&t| rules.allows_time(t))
            .collect();
        let levels = levels(settings.dose_step_mg, settings.max_dose_mg);
        let combinations = (levels.len() as f64).powi(slots.len() as i32);
        if combinations > MAX_COMBINATIONS as f64 {
            return Err(HpaError::setting(
                Setting::DoseStepMg,
                format!(
                    "{} mg steps up to {} mg at {} dosing times give {combinations:.0} combinations a day; expected at most {MAX_COMBINATIONS} (a larger step or fewer dosing times)",
                    settings.dose_step_mg,
                    settings.max_dose_mg,
                    slots.len()
                ),
            ));
        }
        let (current, current_total_mg) = match &cs.current_regimen {
            Some(r) => (project(r, &slots), r.daily_total_mg()),
            None => {
                let s = standard_regimen(&slots, settings.dose_step_mg);
                let t = s.iter().sum();
                (s, t)
            }
        };
        let model = Model {
            patient: patient.clone(),
            dose_model: settings.dose_model,
            options: SimOptions {
                rtol: cs.plan_rtol,
                atol: 1e-8,
                ..SimOptions::default()
            },
        };
        let start = model.on_regimen(&slots, &current, 2)?;
        let minutes = (DAY_MIN + cs.waking.start_min - slots[0]).ceil() as usize + 1;
        let responses = model.slot_responses(start, &slots, &current, minutes)?;
        let risk = match draws {
            Some(d) => Some(ScenarioRisk::new(
                d,
                settings.dose_model,
                &slots,
                &current,
                cs.waking,
                cs.plan_rtol,
                cs.max_low_risk,
            )?),
            None => None,
        };
        let feasibility = Feasibility::assess(
            patient,
            settings.dose_model,
            settings.deliverable_daily_mg(),
            reference.daily_mean(),
        )?;
        let ctl = ClinicalController {
            zone: ZoneDay::new(&Zone::new(reference, cs.waking)),
            filter: DisturbanceFilter::new(cs.disturbance),
            rules,
            dose_times,
            slots,
            levels,
            model,
            responses,
            current,
            current_total_mg,
            start,
            state: start,
            t_state: 0.0,
            last_t: None,
            pending: None,
            days: vec![],
            totals: vec![],
            stats: SolverStats::default(),
            risk,
            risk_said: false,
            followed: None,
            cs,
            settings,
        };
        Ok((ctl, feasibility))
    }

    pub fn settings(&self) -> &ControllerSettings {
        &self.settings
    }

    /// The state the model assumes at t = 0 (on the current regimen) `[CRH, ACTH, cortisol]`.
    pub fn operating_point(&self) -> [f64; 3] {
        self.start.x
    }

    pub fn stats(&self) -> &SolverStats {
        &self.stats
    }

    pub fn daily_totals_mg(&self) -> &[f64] {
        &self.totals
    }

    /// The posterior draws' risk model, when planning over draws.
    pub fn risk(&self) -> Option<&ScenarioRisk> {
        self.risk.as_ref()
    }

    /// The current regimen on the dosing slots [mg per slot] and the slots' clock times.
    pub fn current_regimen(&self) -> (&[f64], &[f64]) {
        (&self.slots, &self.current)
    }

    /// Whether clock time `t_min` (any day) is a dosing time.
    pub fn is_dosing_time(&self, t_min: f64) -> bool {
        let c = clock_min(t_min);
        self.dose_times.iter().any(|&d| (d - c).abs() < 1e-6)
    }

    /// The next scheduled event after the last step: a multiple of Ts or a dosing time.
    pub fn next_t_min(&self) -> f64 {
        let Some(last) = self.last_t else {
            return 0.0;
        };
        let ts = self.settings.ts_min;
        let grid = ((last / ts).floor() + 1.0) * ts;
        let day = (last / DAY_MIN).floor() * DAY_MIN;
        let dose = [day, day + DAY_MIN]
            .iter()
            .flat_map(|d| self.dose_times.iter().map(move |c| d + c))
            .find(|&t| t > last + 1e-9)
            .unwrap_or(f64::INFINITY);
        grid.min(dose)
    }

    /// Step to `t_min` with the cortisol measured there [µg/dL], if any.
    pub fn step(&mut self, t_min: f64, measured_ug_dl: Option<f64>) -> Result<Step> {
        let next = self.next_t_min();
        let after_last = self.last_t.is_none_or(|l| t_min > l + 1e-9);
        if !(t_min.is_finite() && t_min >= 0.0 && after_last && t_min <= next + 1e-9) {
            return Err(HpaError::input(
                "time",
                format!(
                    "{t_min} min; expected a time after the last step and not past the next event at {next} min"
                ),
            ));
        }
        if let Some(y) = measured_ug_dl
            && !y.is_finite()
        {
            return Err(HpaError::input(
                "measured cortisol",
                format!("{y} µg/dL at t = {t_min} min; expected a finite value"),
            ));
        }
        let dose_then = self.pending.map_or(0.0, |p| p.1);
        let state = self
            .model
            .advance(self.state, self.t_state, dose_then, t_min)?;
        self.state = state;
        self.t_state = t_min;
        self.pending = None;
        self.last_t = Some(t_min);
        self.filter.predict_to(t_min);
        let model_c = self.state.x[CORTISOL];
        if let Some(y) = measured_ug_dl {
            self.filter.update(y, model_c);
        }
        let est = model_c * self.filter.offset_at(t_min).exp();
        let estimate = Estimate {
            t_min,
            cortisol_ug_dl: est,
            disturbance_ug_dl: est - model_c,
        };
        let day = (t_min / DAY_MIN).floor() as usize;
        if self.days.len() <= day {
            self.days.resize(day + 1, vec![]);
            self.totals.resize(day + 1, 0.0);
        }
        let mut events = vec![];
        let decision = if self.is_dosing_time(t_min) {
            Some(self.decide(t_min, day, &mut events))
        } else {
            None
        };
        let dose_mg = decision.as_ref().map_or(0.0, |d| d.dose_mg);
        let clock = t_min - day as f64 * DAY_MIN;
        self.days[day].push((clock, dose_mg));
        self.totals[day] += dose_mg;
        self.pending = Some((t_min, dose_mg, day, self.days[day].len() - 1));
        Ok(Step {
            t_min,
            dose_mg,
            decision,
            estimate,
            events,
        })
    }

    /// The dose actually taken at the last step was `dose_mg`.
    pub fn record_dose(&mut self, dose_mg: f64) -> Result<()> {
        check_dose_mg("dose taken", dose_mg)?;
        let Some((t, old, day, i)) = self.pending else {
            return Err(HpaError::input(
                "dose taken",
                "before the first step; step to the dose's time first",
            ));
        };
        self.days[day][i].1 = dose_mg;
        self.totals[day] += dose_mg - old;
        if dose_mg != old {
            self.followed = None;
        }
        self.pending = Some((t, dose_mg, day, i));
        Ok(())
    }

    fn previous_total(&self, day: usize) -> f64 {
        if day == 0 {
            self.current_total_mg
        } else {
            self.totals[day - 1]
        }
    }

    /// The decision at dosing time `t_min` of `day`.
    fn decide(&mut self, t_min: f64, day: usize, events: &mut Vec<Event>) -> DoseDecision {
        let clock = t_min - day as f64 * DAY_MIN;
        self.stats.solves += 1;
        let mut d = DoseDecision {
            day: day as u32 + 1,
            clock_min: clock,
            t_min,
            dose_mg: 0.0,
            continuous_mg: 0.0,
            fallback: false,
            qp_status: QpStatus::Solved,
            qp_iterations: 0,
            qp_attempts: 0,
            clinical: None,
        };
        let Some(slot) = self.slots.iter().position(|&s| (s - clock).abs() < 1e-6) else {
            d.clinical = Some(ClinicalDecision {
                reason: DecisionReason::AfterBedtimeLimit,
                regimen_mg: vec![],
                candidates: 0,
                simulated: 0,
                cost: 0.0,
                predicted_waking_low_min: 0.0,
                low_draws: None,
                risk_met: None,
            });
            return d;
        };
        let taken = self.days[day].clone();
        let ds = DayState {
            slots: &self.slots,
            slot,
            taken: &taken,
            previous_total_mg: Some(self.previous_total(day)),
        };
        let mut cands = candidates(&ds, &self.levels, &self.rules, true);
        if cands.is_empty() {
            cands = candidates(&ds, &self.levels, &self.rules, false);
        }
        let (cands, low, risk_met) = self.within_risk(cands);
        let grid = self.grid(t_min, day);
        if risk_met == Some(false) && !self.risk_said {
            self.risk_said = true;
            let r = self
                .risk
                .as_ref()
                .expect("risk is set when it is met or not");
            events.push(Event::RiskLimitUnreachable {
                day: d.day,
                clock_min: clock,
                least_low_draws: low.unwrap_or(r.draws()),
                draws: r.draws(),
                limit: r.limit,
            });
        }
        let planned = if cands.is_empty() {
            Err(None)
        } else {
            self.plan(t_min, day, slot, &cands, &grid).map_err(Some)
        };
        match planned {
            Ok((c, choice)) => {
                self.stats.exact_nodes += choice.simulated;
                self.followed = Some(Followed {
                    t_min,
                    day,
                    slot,
                    today: c.today.clone(),
                    raw: choice.raw.clone(),
                });
                d.dose_mg = self.guard(c.today[0], &ds);
                d.continuous_mg = d.dose_mg;
                let waking_low = grid.waking_low_minutes(&choice.cortisol);
                d.clinical = Some(ClinicalDecision {
                    reason: DecisionReason::Planned,
                    low_draws: low
                        .map(|_| self.risk.as_ref().map_or(0, |r| r.low_draws(&c.regimen))),
                    risk_met,
                    regimen_mg: c.regimen.clone(),
                    candidates: choice.screened,
                    simulated: choice.simulated,
                    cost: choice.cost,
                    predicted_waking_low_min: waking_low,
                });
                if d.dose_mg != c.today[0] {
                    // The guard changed a planned dose: the planner broke a rule it must keep.
                    self.followed = None;
                    d.fallback = true;
                    d.continuous_mg = f64::NAN;
                    self.stats.fallbacks += 1;
                    events.push(Event::ClinicalFallback {
                        day: d.day,
                        clock_min: clock,
                        dose_mg: d.dose_mg,
                        broken: vec![],
                        cause: FallbackCause::GuardChanged,
                    });
                }
            }
            Err(error) => {
                self.followed = None;
                let fallback = self.current[slot];
                let broken = if error.is_none() {
                    self.conflicting(&ds)
                } else {
                    vec![]
                };
                d.dose_mg = self.clamp_to_maxima(fallback, day);
                d.continuous_mg = f64::NAN;
                d.fallback = true;
                d.qp_status = QpStatus::Failed;
                self.stats.fallbacks += 1;
                self.stats.failures += usize::from(error.is_some());
                events.push(Event::ClinicalFallback {
                    day: d.day,
                    clock_min: clock,
                    dose_mg: d.dose_mg,
                    broken: broken.clone(),
                    cause: match &error {
                        Some(e) => FallbackCause::PlanningFailed(e.clone()),
                        None => FallbackCause::NoPlan,
                    },
                });
                d.clinical = Some(ClinicalDecision {
                    reason: DecisionReason::Fallback { broken, error },
                    regimen_mg: vec![],
                    candidates: 0,
                    simulated: 0,
                    cost: f64::NAN,
                    predicted_waking_low_min: f64::NAN,
                    low_draws: None,
                    risk_met,
                });
            }
        }
        d
    }

    /// With posterior draws: the candidates within the risk limit, or (none within it) those
    /// of the lowest risk; the lowest count of low draws and whether the limit was met.
    fn within_risk(&self, cands: Vec<Candidate>) -> (Vec<Candidate>, Option<usize>, Option<bool>) {
        let Some(risk) = &self.risk else {
            return (cands, None, None);
        };
        if cands.is_empty() {
            return (cands, None, Some(false));
        }
        let low: Vec<usize> = cands.iter().map(|c| risk.low_draws(&c.regimen)).collect();
        let least = *low.iter().min().expect("not empty");
        let (cap, met) = match risk.allowed {
            Some(a) if least <= a => (a, true),
            _ => (least, false),
        };
        let kept = cands
            .into_iter()
            .zip(&low)
            .filter(|(_, l)| **l <= cap)
            .map(|(c, _)| c)
            .collect();
        (kept, Some(least), Some(met))
    }

    /// The horizon's grid from `t_min` to the start of the next day's waking window, when the
    /// next day's first dose has taken over.
    fn grid(&self, t_min: f64, day: usize) -> ZoneGrid {
        let end = (day + 1) as f64 * DAY_MIN + self.cs.waking.start_min;
        ZoneGrid::new(&self.zone, t_min, end)
    }

    fn plan(
        &self,
        t_min: f64,
        day: usize,
        slot: usize,
        cands: &[Candidate],
        grid: &ZoneGrid,
    ) -> Result<(Candidate, super::plan::Choice)> {
        let multiplier: Vec<f64> = grid
            .t_min
            .iter()
            .map(|&t| self.filter.offset_at(t).exp())
            .collect();
        let base = self.followed_base(t_min, day, slot);
        let judge = Judge {
            model: &self.model,
            state: self.state,
            t_min,
            day,
            slots: &self.slots,
            slot,
            responses: &self.responses,
            grid,
            multiplier: &multiplier,
            weights: &self.cs.weights,
            evaluation: self.cs.evaluation,
        };
        let choice = judge.choose(cands, base)?;
        Ok((cands[choice.index].clone(), choice))
    }

    /// The followed plan's cortisol from `t_min` on, when the patient followed it to this slot
    /// of the same day and its grid passes through `t_min`.
    fn followed_base(&self, t_min: f64, day: usize, slot: usize) -> Option<super::plan::Base> {
        let f = self.followed.as_ref()?;
        let lag = t_min - f.t_min;
        let skip = lag / super::objective::GRID_MIN;
        if f.day != day || slot <= f.slot || skip.fract() != 0.0 || skip < 1.0 {
            return None;
        }
        let raw = f.raw.get(skip as usize..)?.to_vec();
        Some(super::plan::Base {
            raw,
            doses_mg: f.today[slot - f.slot..].to_vec(),
        })
    }

    /// A dose within the maxima: a multiple of q, at most the per-dose maximum and what is
    /// left of the day's maximum.
    fn clamp_to_maxima(&self, dose_mg: f64, day: usize) -> f64 {
        let s = &self.settings;
        let left = s.daily_max_mg - self.totals[day];
        let d = if dose_mg.is_finite() { dose_mg } else { 0.0 };
        floor_to_step(d.min(s.max_dose_mg).min(left).max(0.0), s.dose_step_mg)
    }

    /// The final guard: the planned dose within the maxima, and only if the rest of the day
    /// can still meet every hard stop with it; otherwise the current regimen's dose (within
    /// the maxima).
    fn guard(&self, dose_mg: f64, ds: &DayState) -> f64 {
        let day = self.days.len() - 1;
        let d = self.clamp_to_maxima(dose_mg, day);
        if self.completable(d, ds) {
            d
        } else {
            self.clamp_to_maxima(self.current[ds.slot], day)
        }
    }

    /// The hard stops in conflict for this day: those whose relaxing alone admits a plan.
    fn conflicting(&self, ds: &DayState) -> Vec<HardStop> {
        HardStop::ALL
            .into_iter()
            .filter(|&stop| {
                let mut r = self.rules;
                match stop {
                    HardStop::DailyMin => r.daily_min_mg = 0.0,
                    HardStop::DailyMax => r.daily_max_mg = f64::INFINITY,
                    HardStop::MinDosesPerDay => r.min_doses_per_day = 0,
                    HardStop::LargestFirst => r.largest_first = false,
                    HardStop::LastDoseBeforeBed => r.latest_dose_min = DAY_MIN,
                    HardStop::MaxDailyChange => r.max_daily_change_mg = f64::INFINITY,
                }
                !candidates(ds, &self.levels, &r, false).is_empty()
            })
            .collect()
    }

    /// Whether a day with `dose_mg` at the decision's slot can still meet every hard stop.
    fn completable(&self, dose_mg: f64, ds: &DayState) -> bool {
        let mut taken = ds.taken.to_vec();
        taken.push((self.slots[ds.slot], dose_mg));
        if ds.slot + 1 == self.slots.len() {
            return self.rules.broken(&taken, ds.previous_total_mg).is_empty();
        }
        let rest = DayState {
            slots: ds.slots,
            slot: ds.slot + 1,
            taken: &taken,
            previous_total_mg: ds.previous_total_mg,
        };
        !candidates(&rest, &self.levels, &self.rules, false).is_empty()
    }
}
