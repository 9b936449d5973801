//! The pump loop on a continuous sensor: a temp-basal controller that adjusts a subcutaneous
//! pump's programmed basal each sensor sample toward the clinical zone, under hard limits.
//!
//! The law (one move, receding horizon): the controller's model runs the programmed basal once
//! ([`PumpLoopController::new`]) and knows the linear response of cortisol to one minute of
//! extra rate; its prediction is that run plus the responses of every deviation delivered so
//! far, passed through the sensor's lag. The reading minus that predicted reading, smoothed, is
//! an output disturbance. The cortisol predicted [`LoopLaw::horizon_min`] ahead (disturbance
//! included, the program from now on) is compared with the zone there; outside the zone's
//! inner band the correction that would bring it back, held to the horizon, is added to the
//! program for the next interval, limited to [`LoopLaw::max_change_mg_per_h`] and to no less
//! than [`LoopLaw::min_basal_fraction`] of the program.
//!
//! Safety (oref0's max basal and max insulin on board become a maximum rate and a maximum
//! delivered in a rolling window): every rate is on the pump's resolution, at most
//! [`PumpLimits::max_rate_mg_per_h`], and no window of [`PumpLimits::window_min`] delivers more
//! than [`PumpLimits::window_max_mg`]. Unlike insulin, stopping hydrocortisone risks adrenal
//! crisis: on missing, stale or implausible data the pump falls back to its programmed basal,
//! never to zero, and records why ([`FallbackCause`]). The limits bind the fallback too; a
//! program above them is clipped and the clip recorded ([`PumpLoopEvent::ProgramClipped`]).

use crate::control::zone::Zone;
use crate::dosing::{DoseModel, format_clock};
use crate::error::{HpaError, Result, num};
use crate::formulation::{Formulation, PumpBlock, PumpProgram, ReleaseBlock, strengths};
use crate::formulation_plan::PLAN_OPTIONS;
use crate::metrics::{ClinicalMetrics, clinical_metrics};
use crate::model::CORTISOL;
use crate::model::circadian::{DAY_MIN, clock_min};
use crate::patient::Patient;
use crate::plant::interstitial::{
    InterstitialSensor, Missing, SensorSample, SensorSettings, lag_step,
};
use crate::plant::simulate::{Plant, PlantState, Trajectory, simulate_input};
use crate::plant::stepping::SteppingPlant;

/// Readings taken as physiology [µg/dL]: from 0 to the highest measured serum cortisol, about
/// 100 µg/dL ([`crate::plant::stepping::PLAUSIBLE_MAX`] is the model's far wider bound).
pub const PLAUSIBLE_READING_UG_DL: (f64, f64) = (0.0, 100.0);
/// Minutes of the model's response to one minute of extra rate (cortisol's half-life is about
/// 2 h and the depot's about 40 min; the response has faded by then).
pub const RESPONSE_MIN: usize = 720;

/// The pump's hard limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PumpLimits {
    /// Highest rate [mg/h], on the pump's resolution (oref0's max basal).
    pub max_rate_mg_per_h: f64,
    /// Length of the rolling window [min], a whole multiple of the sample interval.
    pub window_min: f64,
    /// Most delivered in any window [mg] (oref0's max insulin on board, as a delivered total).
    pub window_max_mg: f64,
    /// A reading older than this is stale [min].
    pub stale_min: f64,
    /// The calendar day's delivered total [mg], 00:00–24:00: the loop keeps it within
    /// [min, max] — or, for a program whose own total is outside, no further out than the
    /// program's (the guideline's 15–25 mg/day, as the clinical design's hard stops).
    pub daily_mg: [f64; 2],
    /// Largest change of the day's total from the day before [mg] (the guideline's 5; day 1
    /// from the program's total). A day of fallback runs the program whatever the change.
    pub max_daily_change_mg: f64,
    /// The total of the day before day 1 [mg], for the change rule (`None`: the program's).
    pub before_day1_mg: Option<f64>,
}

impl Default for PumpLimits {
    /// 3 mg/h, 30 mg in any 24 h (the guideline's 25 mg/day upper total and a fifth more),
    /// stale after 45 min (two missed 20-min samples); assumed.
    fn default() -> Self {
        PumpLimits {
            max_rate_mg_per_h: 3.0,
            window_min: DAY_MIN,
            window_max_mg: 30.0,
            stale_min: 45.0,
            daily_mg: crate::dosing::GUIDELINE_DAILY_MG,
            max_daily_change_mg: crate::control::clinical::stops::GUIDELINE_MAX_DAILY_CHANGE_MG,
            before_day1_mg: None,
        }
    }
}

impl PumpLimits {
    /// Check the limits against the sample interval; errors name the limit.
    pub fn check(&self, sample_min: f64) -> Result<()> {
        let step = strengths::PUMP_RATE_STEP_MG_PER_H;
        let r = self.max_rate_mg_per_h;
        if !(r.is_finite() && r >= step && r <= strengths::PUMP_MAX_RATE_MG_PER_H && on_step(r)) {
            return Err(HpaError::input(
                "pump maximum rate",
                format!(
                    "{} mg/h: expected {step} to {} mg/h on the pump's {step} mg/h resolution",
                    num(r),
                    strengths::PUMP_MAX_RATE_MG_PER_H
                ),
            ));
        }
        let w = self.window_min;
        let k = w / sample_min;
        if !(w.is_finite() && w >= sample_min && w <= 7.0 * DAY_MIN && k.fract() == 0.0) {
            return Err(HpaError::input(
                "pump window",
                format!(
                    "{} min: expected a whole multiple of the {} min sample interval, at most 7 days",
                    num(w),
                    num(sample_min)
                ),
            ));
        }
        if !(self.window_max_mg.is_finite() && self.window_max_mg > 0.0) {
            return Err(HpaError::input(
                "pump window maximum",
                format!("{} mg: expected a number > 0", num(self.window_max_mg)),
            ));
        }
        let [lo, hi] = self.daily_mg;
        if !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi) {
            return Err(HpaError::input(
                "pump daily total",
                format!("{}–{} mg: expected 0 ≤ min ≤ max", num(lo), num(hi)),
            ));
        }
        if !(self.max_daily_change_mg.is_finite() && self.max_daily_change_mg >= 0.0) {
            return Err(HpaError::input(
                "pump daily change",
                format!(
                    "{} mg: expected a number ≥ 0",
                    num(self.max_daily_change_mg)
                ),
            ));
        }
        if !(self.stale_min.is_finite() && self.stale_min >= sample_min) {
            return Err(HpaError::input(
                "stale limit",
                format!(
                    "{} min: expected at least the {} min sample interval",
                    num(self.stale_min),
                    num(sample_min)
                ),
            ));
        }
        Ok(())
    }
}

/// The control law's tuning (assumed values, docs/formulations.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopLaw {
    /// How far ahead the zone is aimed at [min].
    pub horizon_min: f64,
    /// Largest correction of the program [mg/h], up or down.
    pub max_change_mg_per_h: f64,
    /// The correction never lowers the program below this share of it [-].
    pub min_basal_fraction: f64,
    /// Weight of a new residual in the smoothed disturbance [-].
    pub smoothing: f64,
    /// Share of the zone's width kept inside each band as the target [-].
    pub margin: f64,
}

impl Default for LoopLaw {
    fn default() -> Self {
        LoopLaw {
            horizon_min: 120.0,
            max_change_mg_per_h: 1.0,
            min_basal_fraction: 0.5,
            smoothing: 0.3,
            margin: 0.1,
        }
    }
}

/// Why the pump runs its programmed basal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FallbackCause {
    /// No reading yet.
    NoReading,
    /// The sensor is off (an outage window).
    Outage,
    /// The last reading is older than the stale limit [min].
    Stale { age_min: f64 },
    /// The reading is outside [`PLAUSIBLE_READING_UG_DL`] or not a number [µg/dL].
    Implausible { reading_ug_dl: f64 },
}

impl FallbackCause {
    /// A short name for tables.
    pub fn name(self) -> &'static str {
        match self {
            FallbackCause::NoReading => "no-reading",
            FallbackCause::Outage => "outage",
            FallbackCause::Stale { .. } => "stale",
            FallbackCause::Implausible { .. } => "implausible",
        }
    }
}

impl std::fmt::Display for FallbackCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FallbackCause::NoReading => write!(f, "no sensor reading yet"),
            FallbackCause::Outage => write!(f, "the sensor is off (outage)"),
            FallbackCause::Stale { age_min } => {
                write!(f, "the last reading is {} min old (stale)", num(*age_min))
            }
            FallbackCause::Implausible { reading_ug_dl } => write!(
                f,
                "the reading {} µg/dL is implausible (expected {}–{} µg/dL)",
                num(*reading_ug_dl),
                PLAUSIBLE_READING_UG_DL.0,
                PLAUSIBLE_READING_UG_DL.1
            ),
        }
    }
}

/// What the pump ran for one sample interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mode {
    /// The law's correction of the program.
    Control { correction_mg_per_h: f64 },
    /// The programmed basal.
    Fallback(FallbackCause),
}

/// What a run must report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PumpLoopEvent {
    /// A block of the program above the maximum rate, run at the maximum.
    ProgramClipped {
        start_min: f64,
        end_min: f64,
        rate_mg_per_h: f64,
        max_rate_mg_per_h: f64,
    },
    /// From `t_min`, the pump ran its basal.
    Fallback { t_min: f64, cause: FallbackCause },
    /// At `t_min` the day's band (its total and its change from the day before) held the
    /// correction to `correction_mg_per_h` instead of the law's `wanted_mg_per_h`.
    DayLimited {
        t_min: f64,
        wanted_mg_per_h: f64,
        correction_mg_per_h: f64,
    },
    /// At `t_min` the rolling window cut the rate below what was wanted.
    WindowLimited {
        t_min: f64,
        wanted_mg_per_h: f64,
        rate_mg_per_h: f64,
    },
}

impl std::fmt::Display for PumpLoopEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PumpLoopEvent::ProgramClipped {
                start_min,
                end_min,
                rate_mg_per_h,
                max_rate_mg_per_h,
            } => write!(
                f,
                "the program's block {}–{} at {} mg/h is above the maximum rate; it runs at {} mg/h",
                format_clock(*start_min),
                if *end_min >= DAY_MIN {
                    "24:00".to_string()
                } else {
                    format_clock(*end_min)
                },
                num(*rate_mg_per_h),
                num(*max_rate_mg_per_h)
            ),
            PumpLoopEvent::Fallback { t_min, cause } => write!(
                f,
                "day {} {}: programmed basal, {cause}",
                day_of(*t_min),
                format_clock(*t_min)
            ),
            PumpLoopEvent::DayLimited {
                t_min,
                wanted_mg_per_h,
                correction_mg_per_h,
            } => write!(
                f,
                "day {} {}: the day's total limits held the correction of {} mg/h to {} mg/h",
                day_of(*t_min),
                format_clock(*t_min),
                num(*wanted_mg_per_h),
                num(*correction_mg_per_h)
            ),
            PumpLoopEvent::WindowLimited {
                t_min,
                wanted_mg_per_h,
                rate_mg_per_h,
            } => write!(
                f,
                "day {} {}: the rolling-window limit cut {} mg/h to {} mg/h",
                day_of(*t_min),
                format_clock(*t_min),
                num(*wanted_mg_per_h),
                num(*rate_mg_per_h)
            ),
        }
    }
}

fn day_of(t_min: f64) -> u32 {
    (t_min / DAY_MIN).floor() as u32 + 1
}

/// One constant rate over `[t0_min, t1_min)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateSegment {
    pub t0_min: f64,
    pub t1_min: f64,
    pub rate_mg_per_h: f64,
}

/// The pump's decision for one sample interval.
#[derive(Debug, Clone, PartialEq)]
pub struct PumpDecision {
    pub t_min: f64,
    pub mode: Mode,
    /// The rates over the interval (split at the program's block boundaries).
    pub segments: Vec<RateSegment>,
    /// Delivered over the window ending at the interval's end [mg].
    pub window_mg: f64,
}

impl PumpDecision {
    /// Delivered over the interval [mg].
    pub fn delivered_mg(&self) -> f64 {
        self.segments
            .iter()
            .map(|s| s.rate_mg_per_h * (s.t1_min - s.t0_min) / 60.0)
            .sum()
    }
}

fn on_step(rate_mg_per_h: f64) -> bool {
    let k = rate_mg_per_h / strengths::PUMP_RATE_STEP_MG_PER_H;
    (k - k.round()).abs() < 1e-6
}

/// Steps per mg/h of the pump's resolution.
fn steps_per_mg_h() -> f64 {
    (1.0 / strengths::PUMP_RATE_STEP_MG_PER_H).round()
}

/// The nearest rate on the resolution (as the double nearest its decimal).
fn round_rate(r: f64) -> f64 {
    (r * steps_per_mg_h()).round() / steps_per_mg_h()
}

/// The lowest rate on the resolution not below `r` (negative rates allowed: a correction).
fn ceil_rate(r: f64) -> f64 {
    (r * steps_per_mg_h() - 1e-9).ceil() / steps_per_mg_h()
}

/// The highest rate on the resolution not above `r`.
fn floor_rate(r: f64) -> f64 {
    ((r * steps_per_mg_h() + 1e-9).floor() / steps_per_mg_h()).max(0.0)
}

/// The program with every block at most `max_rate_mg_per_h`, and the clips.
pub fn clip_program(
    program: &PumpProgram,
    max_rate_mg_per_h: f64,
) -> (PumpProgram, Vec<PumpLoopEvent>) {
    let mut events = vec![];
    let blocks = program
        .blocks
        .iter()
        .map(|b| {
            if b.rate_mg_per_h > max_rate_mg_per_h {
                events.push(PumpLoopEvent::ProgramClipped {
                    start_min: b.start_min,
                    end_min: b.end_min,
                    rate_mg_per_h: b.rate_mg_per_h,
                    max_rate_mg_per_h,
                });
            }
            PumpBlock {
                rate_mg_per_h: b.rate_mg_per_h.min(max_rate_mg_per_h),
                ..*b
            }
        })
        .collect();
    let clipped = PumpProgram {
        blocks,
        boluses: program.boluses.clone(),
    };
    (clipped, events)
}

/// The program's rate at `t_min` [mg/h] (0 outside every block).
pub fn basal_at(program: &PumpProgram, t_min: f64) -> f64 {
    let c = clock_min(t_min);
    program
        .blocks
        .iter()
        .find(|b| b.start_min <= c && c < b.end_min)
        .map_or(0.0, |b| b.rate_mg_per_h)
}

/// The program's constant pieces over `[t0_min, t1_min)` (whole minutes).
fn basal_segments(program: &PumpProgram, t0_min: f64, t1_min: f64) -> Vec<RateSegment> {
    let day0 = (t0_min / DAY_MIN).floor() * DAY_MIN;
    let mut cuts: Vec<f64> = program
        .blocks
        .iter()
        .flat_map(|b| [b.start_min, b.end_min])
        .flat_map(|c| [day0 + c, day0 + DAY_MIN + c])
        .filter(|&c| c > t0_min && c < t1_min)
        .collect();
    cuts.push(t1_min);
    cuts.sort_by(f64::total_cmp);
    cuts.dedup();
    let mut t = t0_min;
    cuts.into_iter()
        .map(|c| {
            let s = RateSegment {
                t0_min: t,
                t1_min: c,
                rate_mg_per_h: basal_at(program, t),
            };
            t = c;
            s
        })
        .collect()
}

/// The stepping pump controller.
#[derive(Debug, Clone)]
pub struct PumpLoopController {
    program: PumpProgram,
    limits: PumpLimits,
    law: LoopLaw,
    zone: Zone,
    sample_min: f64,
    lag_min: f64,
    /// The model's cortisol under the program, every minute [µg/dL].
    programmed_ug_dl: Vec<f64>,
    /// Cortisol per mg of extra release in one minute, by minutes after it [µg/dL/mg].
    response: Vec<f64>,
    /// Rate above the program, every minute delivered [mg/h].
    deviation_mg_per_h: Vec<f64>,
    /// The program's running sum over one day, minute by minute (1441 entries) [mg].
    program_day_sum_mg: Vec<f64>,
    /// Delivered every minute [mg], and its running sum (one more entry).
    delivered_mg: Vec<f64>,
    delivered_sum_mg: Vec<f64>,
    model_tissue_ug_dl: f64,
    model_t_min: usize,
    disturbance_ug_dl: Option<f64>,
    last_reading_t_min: Option<f64>,
    fallback: Option<FallbackCause>,
    events: Vec<PumpLoopEvent>,
}

impl PumpLoopController {
    /// The controller of `program` on the `model` patient (its depot is the pump's) from `x0`
    /// at t = 0, for runs of up to `days` days, with the sensor's sampling and lag.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        model: &Patient,
        x0: PlantState,
        program: &PumpProgram,
        limits: PumpLimits,
        law: LoopLaw,
        zone: &Zone,
        sensor: &SensorSettings,
        days: u32,
    ) -> Result<Self> {
        sensor.check()?;
        limits.check(sensor.sample_min)?;
        check_law(&law)?;
        if let Some(b) = program
            .blocks
            .iter()
            .find(|b| b.start_min.fract() != 0.0 || b.end_min.fract() != 0.0)
        {
            return Err(HpaError::input(
                "pump program",
                format!(
                    "block {}–{} min: the loop needs whole minutes",
                    num(b.start_min),
                    num(b.end_min)
                ),
            ));
        }
        let (program, events) = clip_program(program, limits.max_rate_mg_per_h);
        let program_day_sum_mg = program_day_sum(&program);
        check_window_fits(&program_day_sum_mg, &limits)?;
        let (programmed_ug_dl, response) = model_runs(model, x0, &program, days, law.horizon_min)?;
        Ok(PumpLoopController {
            model_tissue_ug_dl: programmed_ug_dl[0],
            program,
            limits,
            law,
            zone: zone.clone(),
            sample_min: sensor.sample_min,
            lag_min: sensor.lag_min,
            deviation_mg_per_h: Vec::with_capacity(programmed_ug_dl.len()),
            delivered_mg: Vec::with_capacity(programmed_ug_dl.len()),
            delivered_sum_mg: vec![0.0],
            program_day_sum_mg,
            programmed_ug_dl,
            response,
            model_t_min: 0,
            disturbance_ug_dl: None,
            last_reading_t_min: None,
            fallback: None,
            events,
        })
    }

    /// The program run (clipped to the limits).
    pub fn program(&self) -> &PumpProgram {
        &self.program
    }

    /// What the run must report so far.
    pub fn events(&self) -> &[PumpLoopEvent] {
        &self.events
    }

    /// Step at sample time `t_min` (k × the sample interval) with the sensor's sample: the
    /// rates for the interval up to the next sample.
    pub fn step(&mut self, t_min: f64, sample: SensorSample) -> Result<PumpDecision> {
        let k = t_min / self.sample_min;
        if !(k.fract() == 0.0 && t_min as usize == self.delivered_mg.len()) {
            return Err(HpaError::input(
                "pump loop step",
                format!(
                    "{} min: expected the next sample time, {} min",
                    num(t_min),
                    self.delivered_mg.len()
                ),
            ));
        }
        let t_end = t_min + self.sample_min;
        if t_end as usize + self.law.horizon_min as usize >= self.programmed_ug_dl.len() {
            return Err(HpaError::input(
                "pump loop step",
                format!(
                    "{} min: past the days the controller was made for",
                    num(t_min)
                ),
            ));
        }
        self.follow_model(t_min as usize);
        let mode = self.mode(t_min, sample);
        self.note_fallback(t_min, mode);
        let correction = match mode {
            Mode::Control {
                correction_mg_per_h,
            } => self.within_day(t_min, t_end, correction_mg_per_h),
            Mode::Fallback(_) => 0.0,
        };
        let mode = match mode {
            Mode::Control { .. } => Mode::Control {
                correction_mg_per_h: correction,
            },
            m => m,
        };
        let wanted: Vec<RateSegment> = basal_segments(&self.program, t_min, t_end)
            .into_iter()
            .map(|s| RateSegment {
                rate_mg_per_h: s.rate_mg_per_h + correction,
                ..s
            })
            .collect();
        let segments = self.deliver(t_min, &wanted);
        let window_mg = self.window_mg_ending(t_end as usize);
        Ok(PumpDecision {
            t_min,
            mode,
            segments,
            window_mg,
        })
    }

    /// Record a fallback once when it starts or changes cause.
    fn note_fallback(&mut self, t_min: f64, mode: Mode) {
        let now = match mode {
            Mode::Fallback(c) => Some(c),
            Mode::Control { .. } => None,
        };
        let same = |a: Option<FallbackCause>, b: Option<FallbackCause>| {
            a.map(FallbackCause::name) == b.map(FallbackCause::name)
        };
        if let Some(cause) = now
            && !same(self.fallback, now)
        {
            self.events.push(PumpLoopEvent::Fallback { t_min, cause });
        }
        self.fallback = now;
    }

    /// Control or fallback, from the sample (updating the disturbance on a good reading).
    fn mode(&mut self, t_min: f64, sample: SensorSample) -> Mode {
        match sample {
            SensorSample::Reading(v) => {
                let (lo, hi) = PLAUSIBLE_READING_UG_DL;
                if !(v.is_finite() && (lo..=hi).contains(&v)) {
                    return Mode::Fallback(FallbackCause::Implausible { reading_ug_dl: v });
                }
                let raw = v - self.model_tissue_ug_dl;
                let a = self.law.smoothing;
                self.disturbance_ug_dl = Some(match self.disturbance_ug_dl {
                    Some(d) => d + a * (raw - d),
                    None => raw,
                });
                self.last_reading_t_min = Some(t_min);
            }
            SensorSample::Missing(Missing::Outage) => {
                return Mode::Fallback(FallbackCause::Outage);
            }
            SensorSample::Missing(Missing::Dropout) => match self.last_reading_t_min {
                None => return Mode::Fallback(FallbackCause::NoReading),
                Some(t) if t_min - t > self.limits.stale_min => {
                    return Mode::Fallback(FallbackCause::Stale { age_min: t_min - t });
                }
                Some(_) => {}
            },
        }
        if self.last_reading_t_min.is_none() {
            return Mode::Fallback(FallbackCause::NoReading);
        }
        Mode::Control {
            correction_mg_per_h: self.correction(t_min),
        }
    }

    /// The law's correction of the program at `t_min` [mg/h, on the resolution].
    fn correction(&self, t_min: f64) -> f64 {
        let h = self.law.horizon_min;
        let at = t_min + h;
        let predicted = self.model_ug_dl(at as usize) + self.disturbance_ug_dl.unwrap_or(0.0);
        let (lo, hi) = self.zone.bounds(at);
        let m = self.law.margin * (hi - lo);
        let target = predicted.max(lo + m).min(hi - m);
        let gain = self.step_gain(h as usize);
        if gain <= 0.0 || target == predicted {
            return 0.0;
        }
        let c = self.law.max_change_mg_per_h;
        // The lowest basal of the interval, so that no segment goes below its share of the
        // program; rounded toward zero onto the resolution.
        let lowest = basal_segments(&self.program, t_min, t_min + self.sample_min)
            .iter()
            .map(|s| s.rate_mg_per_h)
            .fold(f64::INFINITY, f64::min);
        let floor = ceil_rate(-(1.0 - self.law.min_basal_fraction) * lowest);
        round_rate(((target - predicted) / gain).clamp(-c, c)).max(floor)
    }

    /// `correction` [mg/h] over `[t_min, t_end)`, held so that the day's total — delivered so
    /// far, this interval, and the program for the rest of the day — stays within the day's
    /// band ([`PumpLimits::daily_mg`] and the change from the day before, widened to take in
    /// the program's own total): by induction every day ends inside it, and a fallback (the
    /// program) never leaves it.
    fn within_day(&mut self, t_min: f64, t_end: f64, correction: f64) -> f64 {
        let day0 = (t_min / DAY_MIN).floor() * DAY_MIN;
        let programmed = |a: f64, b: f64| -> f64 {
            basal_segments(&self.program, a, b)
                .iter()
                .map(|s| s.rate_mg_per_h * (s.t1_min - s.t0_min) / 60.0)
                .sum()
        };
        let program_day_mg = programmed(day0, day0 + DAY_MIN);
        let done = self.delivered_sum_mg[t_min as usize] - self.delivered_sum_mg[day0 as usize];
        let projected = done + programmed(t_min, day0 + DAY_MIN);
        let previous = if day0 >= DAY_MIN {
            self.delivered_sum_mg[day0 as usize] - self.delivered_sum_mg[(day0 - DAY_MIN) as usize]
        } else {
            self.limits.before_day1_mg.unwrap_or(program_day_mg)
        };
        let [lo, hi] = self.limits.daily_mg;
        let d = self.limits.max_daily_change_mg;
        let lo = lo.max(previous - d).min(program_day_mg);
        let hi = hi.min(previous + d).max(program_day_mg).max(lo);
        let hours = (t_end - t_min) / 60.0;
        let step = strengths::PUMP_RATE_STEP_MG_PER_H;
        // Within the band, on the resolution, rounded toward its inside.
        let c_lo = ((lo - projected) / hours / step - 1e-9).ceil() * step;
        let c_hi = ((hi - projected) / hours / step + 1e-9).floor() * step;
        let held = if c_lo > c_hi {
            0.0
        } else {
            correction.clamp(c_lo, c_hi)
        };
        if held != correction {
            self.events.push(PumpLoopEvent::DayLimited {
                t_min,
                wanted_mg_per_h: correction,
                correction_mg_per_h: held,
            });
        }
        held
    }

    /// Cortisol `h` minutes after a step of 1 mg/h held for those minutes [µg/dL].
    fn step_gain(&self, h: usize) -> f64 {
        (1..=h.min(RESPONSE_MIN - 1))
            .map(|j| self.response[j] / 60.0)
            .sum()
    }

    /// The model's cortisol at minute `t` with the deviations delivered so far [µg/dL].
    fn model_ug_dl(&self, t: usize) -> f64 {
        let n = self.deviation_mg_per_h.len();
        let first = t.saturating_sub(RESPONSE_MIN - 1);
        let extra: f64 = (first..n.min(t))
            .map(|m| self.deviation_mg_per_h[m] / 60.0 * self.response[t - m])
            .sum();
        self.programmed_ug_dl[t] + extra
    }

    /// The model's sensor lag followed to minute `t`.
    fn follow_model(&mut self, t: usize) {
        while self.model_t_min < t {
            let m = self.model_t_min;
            let (c0, c1) = (self.model_ug_dl(m), self.model_ug_dl(m + 1));
            self.model_tissue_ug_dl = lag_step(self.model_tissue_ug_dl, c0, c1, 1.0, self.lag_min);
            self.model_t_min += 1;
        }
    }

    /// Deliver `wanted` within the limits; record and return what is delivered.
    fn deliver(&mut self, t_min: f64, wanted: &[RateSegment]) -> Vec<RateSegment> {
        let mut out = Vec::with_capacity(wanted.len());
        for s in wanted {
            let want = round_rate(s.rate_mg_per_h.max(0.0));
            let capped = want.min(self.limits.max_rate_mg_per_h);
            let allowed = floor_rate(self.window_allowance(s.t0_min as usize, s.t1_min as usize));
            let rate = capped.min(allowed);
            if rate < capped {
                self.events.push(PumpLoopEvent::WindowLimited {
                    t_min,
                    wanted_mg_per_h: capped,
                    rate_mg_per_h: rate,
                });
            }
            let basal = basal_at(&self.program, s.t0_min);
            for _ in s.t0_min as usize..s.t1_min as usize {
                self.deviation_mg_per_h.push(rate - basal);
                self.delivered_mg.push(rate / 60.0);
                let last = *self.delivered_sum_mg.last().expect("starts with 0");
                self.delivered_sum_mg.push(last + rate / 60.0);
            }
            out.push(RateSegment {
                rate_mg_per_h: rate,
                ..*s
            });
        }
        out
    }

    /// The highest constant rate over minutes `[a, b)` that keeps every window overlapping it
    /// within its maximum with the program delivered after `b` [mg/h]. Each interval keeping
    /// this leaves the program deliverable from then on (the program alone fits every window,
    /// [`PumpLoopController::new`] checks), so the window never cuts the basal.
    fn window_allowance(&self, a: usize, b: usize) -> f64 {
        let w = self.limits.window_min as usize;
        (a + 1..=b + w)
            .map(|end| {
                let start = end.saturating_sub(w);
                let past = if start < a {
                    self.delivered_sum_mg[a] - self.delivered_sum_mg[start]
                } else {
                    0.0
                };
                let future = if end > b {
                    self.programmed_mg(start.max(b), end)
                } else {
                    0.0
                };
                let overlap = end.min(b) - start.max(a).min(end.min(b));
                if overlap == 0 {
                    return f64::INFINITY;
                }
                (self.limits.window_max_mg - past - future).max(0.0) * 60.0 / overlap as f64
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// The program's delivery over minutes `[a, b)` [mg].
    fn programmed_mg(&self, a: usize, b: usize) -> f64 {
        let day = DAY_MIN as usize;
        let at = |t: usize| {
            (t / day) as f64 * self.program_day_sum_mg[day] + self.program_day_sum_mg[t % day]
        };
        at(b) - at(a)
    }

    /// Delivered over the window ending at minute `end` [mg].
    fn window_mg_ending(&self, end: usize) -> f64 {
        let start = end.saturating_sub(self.limits.window_min as usize);
        self.delivered_sum_mg[end] - self.delivered_sum_mg[start]
    }
}

/// The running sum of `program`'s delivery over one day, minute by minute [mg].
fn program_day_sum(program: &PumpProgram) -> Vec<f64> {
    let mut sum = Vec::with_capacity(DAY_MIN as usize + 1);
    sum.push(0.0);
    for m in 0..DAY_MIN as usize {
        let last = *sum.last().expect("starts with 0");
        sum.push(last + basal_at(program, m as f64) / 60.0);
    }
    sum
}

/// What a window maximum below the program's own delivery is refused as.
pub const WINDOW_BELOW_PROGRAM: &str = "pump window maximum";

/// The program alone must fit every window: otherwise the window limit would have to cut the
/// basal, and the basal is what the pump falls back to.
fn check_window_fits(day_sum_mg: &[f64], limits: &PumpLimits) -> Result<()> {
    let day = DAY_MIN as usize;
    let w = limits.window_min as usize;
    let at = |t: usize| (t / day) as f64 * day_sum_mg[day] + day_sum_mg[t % day];
    let most = (0..day).map(|s| at(s + w) - at(s)).fold(0.0_f64, f64::max);
    if most > limits.window_max_mg + 1e-9 {
        return Err(HpaError::input(
            WINDOW_BELOW_PROGRAM,
            format!(
                "{} mg in {} h: the program alone delivers {} mg in such a window, and the \
                 window must never cut the basal; expected at least that",
                num(limits.window_max_mg),
                num(limits.window_min / 60.0),
                num((most * 100.0).ceil() / 100.0)
            ),
        ));
    }
    Ok(())
}

fn check_law(law: &LoopLaw) -> Result<()> {
    let ok = law.horizon_min.is_finite()
        && law.horizon_min >= 1.0
        && law.horizon_min.fract() == 0.0
        && (law.horizon_min as usize) < RESPONSE_MIN
        && law.max_change_mg_per_h.is_finite()
        && law.max_change_mg_per_h >= 0.0
        && (0.0..=1.0).contains(&law.min_basal_fraction)
        && (0.0..=1.0).contains(&law.smoothing)
        && law.smoothing > 0.0
        && (0.0..0.5).contains(&law.margin);
    if ok {
        Ok(())
    } else {
        Err(HpaError::input(
            "pump loop law",
            format!("{law:?}: out of range"),
        ))
    }
}

/// The model's cortisol every minute under `program` for `days` days and a horizon, and its
/// response per mg released in one minute (a secant of 1 mg at 08:00 of day 2).
fn model_runs(
    model: &Patient,
    x0: PlantState,
    program: &PumpProgram,
    days: u32,
    horizon_min: f64,
) -> Result<(Vec<f64>, Vec<f64>)> {
    let depot = Formulation::Pump.on_depot(model);
    let mut plant = Plant::new(&depot, DoseModel::Oral);
    plant.options = PLAN_OPTIONS;
    let run_days = days + 1 + (horizon_min / DAY_MIN).ceil() as u32;
    let t_end = f64::from(run_days) * DAY_MIN;
    let input = program.depot_input(run_days);
    let base = simulate_input(&plant, x0, &input, t_end, 1.0)?;
    let t_pulse = DAY_MIN + 480.0;
    let pulse = input.clone().merged(crate::formulation::DepotInput {
        blocks: vec![ReleaseBlock {
            t0_min: t_pulse,
            t1_min: t_pulse + 1.0,
            rate_mg_per_min: 1.0,
        }],
        ..Default::default()
    });
    let t_pulse_end = t_pulse + RESPONSE_MIN as f64;
    let pulsed = simulate_input(&plant, x0, &pulse, t_pulse_end, 1.0)?;
    let c = |tr: &Trajectory, t: usize| tr.x[t][CORTISOL];
    let response = (0..RESPONSE_MIN)
        .map(|j| {
            let t = t_pulse as usize + j;
            c(&pulsed, t) - c(&base, t)
        })
        .collect();
    Ok((base.x.iter().map(|x| x[CORTISOL]).collect(), response))
}

/// What a pump loop runs on.
#[derive(Debug, Clone)]
pub struct PumpLoopSetup<'a> {
    /// The simulated patient (its oral absorption; the pump's depot is applied).
    pub plant: &'a Patient,
    /// The controller's model of the patient.
    pub model: &'a Patient,
    /// The simulated patient's state at t = 0.
    pub x0: PlantState,
    /// The model's state at t = 0 (`x0` when the model is the patient).
    pub model_x0: PlantState,
    pub zone: &'a Zone,
    /// The programmed basal (its boluses are not given by the loop).
    pub program: PumpProgram,
    pub limits: PumpLimits,
    pub law: LoopLaw,
    pub sensor: SensorSettings,
    pub days: u32,
}

/// One sample interval of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct PumpSample {
    pub t_min: f64,
    /// Plasma cortisol at the sample [µg/dL].
    pub cortisol_ug_dl: f64,
    /// The sensor's sample.
    pub sample: SensorSample,
    pub decision: PumpDecision,
}

/// The record of a run, with the open-loop program on the same patient.
#[derive(Debug, Clone)]
pub struct PumpLoopResult {
    pub samples: Vec<PumpSample>,
    /// 1-min trajectory of the loop.
    pub trajectory: Trajectory,
    /// 1-min trajectory of the (clipped) program alone.
    pub open_loop: Trajectory,
    pub clinical: ClinicalMetrics,
    pub open_loop_clinical: ClinicalMetrics,
    /// The program run (clipped to the limits).
    pub program: PumpProgram,
    pub events: Vec<PumpLoopEvent>,
    pub limits: PumpLimits,
    pub sample_min: f64,
}

impl PumpLoopResult {
    /// Delivered every minute [mg/h], from the samples' segments.
    pub fn rate_per_minute(&self) -> Vec<f64> {
        let mut r = vec![];
        for s in &self.samples {
            for g in &s.decision.segments {
                r.extend(std::iter::repeat_n(
                    g.rate_mg_per_h,
                    (g.t1_min - g.t0_min) as usize,
                ));
            }
        }
        r
    }

    /// Minutes at a rate above the maximum.
    pub fn minutes_above_max_rate(&self) -> usize {
        let max = self.limits.max_rate_mg_per_h;
        self.rate_per_minute()
            .iter()
            .filter(|&&r| r > max + 1e-9)
            .count()
    }

    /// Windows (starting at every minute) that deliver more than the maximum.
    pub fn window_violations(&self) -> usize {
        window_violations(&self.rate_per_minute(), &self.limits)
    }

    /// Minutes the pump ran its programmed basal on a fallback.
    pub fn fallback_minutes(&self) -> f64 {
        let n = self
            .samples
            .iter()
            .filter(|s| matches!(s.decision.mode, Mode::Fallback(_)))
            .count();
        n as f64 * self.sample_min
    }
}

/// Windows of `limits.window_min` starting at every minute of a per-minute rate record that
/// deliver more than `limits.window_max_mg` (rates constant within minutes, so no window
/// between minutes delivers more than both its neighbours).
pub fn window_violations(rate_per_minute_mg_per_h: &[f64], limits: &PumpLimits) -> usize {
    let w = limits.window_min as usize;
    let mut sum = 0.0;
    let mut count = 0;
    for (i, r) in rate_per_minute_mg_per_h.iter().enumerate() {
        sum += r / 60.0;
        if i >= w {
            sum -= rate_per_minute_mg_per_h[i - w] / 60.0;
        }
        count += usize::from(sum > limits.window_max_mg + 1e-9);
    }
    count
}

/// Run the pump loop of `setup`: every sample interval the sensor samples, the controller steps
/// and the plant runs the delivered rates.
pub fn run_pump_loop(setup: &PumpLoopSetup) -> Result<PumpLoopResult> {
    let zone = setup.zone;
    let mut controller = PumpLoopController::new(
        setup.model,
        setup.model_x0,
        &setup.program,
        setup.limits,
        setup.law,
        zone,
        &setup.sensor,
        setup.days,
    )?;
    let depot = Formulation::Pump.on_depot(setup.plant);
    let t_end = f64::from(setup.days) * DAY_MIN;
    let mut plant = SteppingPlant::new(&depot, DoseModel::Oral, setup.x0.x, t_end as usize + 1)?;
    let mut sensor = InterstitialSensor::new(setup.sensor.clone(), 0.0, plant.cortisol_ug_dl())?;
    let ts = setup.sensor.sample_min;
    let mut samples = vec![];
    let mut t = 0.0;
    while t < t_end {
        let cortisol_ug_dl = plant.cortisol_ug_dl();
        let sample = sensor.sample(t);
        let decision = controller.step(t, sample)?;
        for g in &decision.segments {
            let t1 = g.t1_min.min(t_end);
            if t1 > g.t0_min {
                plant.step_released(0.0, g.rate_mg_per_h / 60.0, t1)?;
            }
        }
        follow_sensor(&mut sensor, &plant, t);
        samples.push(PumpSample {
            t_min: t,
            cortisol_ug_dl,
            sample,
            decision,
        });
        t += ts;
    }
    let trajectory = plant.finish();
    let program = controller.program().clone();
    let open_loop = open_loop_run(&depot, setup.x0, &program, setup.days)?;
    Ok(PumpLoopResult {
        clinical: clinical_metrics(&trajectory, zone, setup.days),
        open_loop_clinical: clinical_metrics(&open_loop, zone, setup.days),
        samples,
        trajectory,
        open_loop,
        program,
        events: controller.events().to_vec(),
        limits: setup.limits,
        sample_min: ts,
    })
}

/// The sensor followed along the plant's minutes from `t0_min` to now.
fn follow_sensor(sensor: &mut InterstitialSensor, plant: &SteppingPlant, t0_min: f64) {
    let tr = plant.trajectory();
    let from = tr.t_min.partition_point(|&t| t <= t0_min);
    for (t, x) in tr.t_min[from..].iter().zip(&tr.x[from..]) {
        sensor.follow(*t, x[CORTISOL]);
    }
    sensor.follow(plant.t_min(), plant.cortisol_ug_dl());
}

/// The program alone on the patient's pump depot, every minute.
fn open_loop_run(
    depot: &Patient,
    x0: PlantState,
    program: &PumpProgram,
    days: u32,
) -> Result<Trajectory> {
    let plant = Plant::new(depot, DoseModel::Oral);
    let input = PumpProgram {
        blocks: program.blocks.clone(),
        boluses: vec![],
    }
    .depot_input(days);
    simulate_input(&plant, x0, &input, f64::from(days) * DAY_MIN, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_round_and_floor_on_the_resolution() {
        assert_eq!(round_rate(1.04), 1.0);
        assert_eq!(round_rate(1.06), 1.1);
        assert_eq!(floor_rate(1.09), 1.0);
        assert_eq!(floor_rate(1.1), 1.1);
        assert_eq!(floor_rate(-0.3), 0.0);
    }

    #[test]
    fn a_program_above_the_maximum_is_clipped_and_named() {
        let p = PumpProgram::standard();
        let (c, ev) = clip_program(&p, 1.0);
        assert_eq!(ev.len(), 1);
        let (_, late) = clip_program(&p, 0.3);
        assert!(
            late.last().unwrap().to_string().contains("19:00–24:00"),
            "{late:?}"
        );
        assert!(c.blocks.iter().all(|b| b.rate_mg_per_h <= 1.0));
        assert!(
            ev[0].to_string().contains("04:00–08:00 at 1.6 mg/h"),
            "{}",
            ev[0]
        );
        let segs = basal_segments(&p, 1420.0, 1460.0);
        assert_eq!(segs.len(), 2);
        assert_eq!((segs[0].rate_mg_per_h, segs[1].rate_mg_per_h), (0.4, 0.2));
    }

    #[test]
    fn the_window_count_sees_a_window_over_its_maximum() {
        let limits = PumpLimits {
            window_min: 60.0,
            window_max_mg: 1.0,
            ..PumpLimits::default()
        };
        let mut r = vec![1.0; 180];
        assert_eq!(window_violations(&r, &limits), 0);
        r[100] = 2.0;
        // Windows ending at minutes 100..=159 hold 61/60 mg.
        assert_eq!(window_violations(&r, &limits), 60);
    }
}
