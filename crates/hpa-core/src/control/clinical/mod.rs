//! The `clinical` design: plans a clinician would sign.
//!
//! Instead of the paper's squared distance to one curve, each decision chooses among every
//! plan of whole dose steps that meets the guideline's hard stops ([`stops`], [`candidates`])
//! the one of least clinical cost ([`objective`]): time and depth below a zone by clock time
//! (the healthy range of Debono 2009, [`crate::control::zone`]) far above time above it, waking
//! cortisol below 3 µg/dL most of all, and a little per mg. Plans are judged on the patient's
//! own simulator ([`predict`]), corrected by what the measurements say the model misses
//! ([`disturbance`]), and optionally against posterior draws of a fit ([`risk`]). The stepping
//! controller is [`engine`]; the final guard there keeps every hard stop whatever the planner
//! returns, and a plan that cannot meet them falls back to the current regimen, never to zero.

pub mod candidates;
pub mod disturbance;
pub mod engine;
pub mod objective;
pub mod plan;
pub mod predict;
pub mod risk;
pub mod stops;

use crate::dosing::{GUIDELINE_DAILY_MG, Regimen, format_clock};
use crate::error::{HpaError, Result, Setting, num};

use super::zone::ClockWindow;
use disturbance::DisturbanceModel;
use objective::ClinicalWeights;
use stops::{
    DEFAULT_BEDTIME_MIN, GUIDELINE_LAST_DOSE_BEFORE_BED_H, GUIDELINE_MAX_DAILY_CHANGE_MG,
    GUIDELINE_MIN_DOSES_PER_DAY, HardStop, Override, StopValue,
};

/// How candidate plans are judged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Evaluation {
    /// Screen every candidate by the dose responses along the orbit, then simulate the best
    /// ones on the patient until no screened candidate can beat the best simulated one, and
    /// re-screen about the best simulated (at most `max_simulated` candidates simulated in all,
    /// besides one response simulation per remaining slot and re-screen).
    Screened { max_simulated: usize },
    /// Simulate every candidate on the patient (the reference design; slow).
    Exhaustive,
    /// The dose responses alone decide (the plant linearized along its orbit; no simulation of
    /// candidates).
    Linear,
}

/// Default posterior-draw risk limit: share of draws with any waking cortisol below 3 µg/dL.
pub const DEFAULT_MAX_LOW_RISK: f64 = 0.10;
/// Most dosing times the clinical design enumerates.
pub const MAX_CLINICAL_DOSE_TIMES: usize = 5;
/// Most combinations of dose levels over a day's slots.
pub const MAX_COMBINATIONS: usize = 200_000;

/// The settings of the clinical design besides the limits of [`super::ControllerSettings`]
/// (whose `daily_min_mg` and `daily_max_mg` are its daily hard stops).
#[derive(Debug, Clone, PartialEq)]
pub struct ClinicalSettings {
    /// Fewest doses a day (guideline 2).
    pub min_doses_per_day: usize,
    /// The first dose of the day the largest (guideline: on).
    pub largest_first: bool,
    /// Bedtime [min after midnight] (23:00).
    pub bedtime_min: f64,
    /// No dose later than this many hours before bedtime (4).
    pub last_dose_before_bed_h: f64,
    /// Largest change of the daily total from the day before (day 1: the current regimen) [mg]
    /// (5).
    pub max_daily_change_mg: f64,
    /// Hard stops the physician loosened beyond the guideline, explicitly. A setting beyond
    /// the guideline without its override here is an input error.
    pub overrides: Vec<HardStop>,
    /// The waking window (09:00–20:00).
    pub waking: ClockWindow,
    pub weights: ClinicalWeights,
    /// What the patient takes now: the taper's start, the fallback, and the state the
    /// controller assumes at the start. `None`: the standard 20 mg/day on the dosing times
    /// ([`candidates::standard_regimen`]).
    pub current_regimen: Option<Regimen>,
    pub disturbance: DisturbanceModel,
    pub evaluation: Evaluation,
    /// Relative tolerance of the planning simulations.
    pub plan_rtol: f64,
    /// With posterior draws: the largest share of draws with any waking cortisol below
    /// 3 µg/dL (0.10).
    pub max_low_risk: f64,
}

impl Default for ClinicalSettings {
    fn default() -> Self {
        ClinicalSettings {
            min_doses_per_day: GUIDELINE_MIN_DOSES_PER_DAY,
            largest_first: true,
            bedtime_min: DEFAULT_BEDTIME_MIN,
            last_dose_before_bed_h: GUIDELINE_LAST_DOSE_BEFORE_BED_H,
            max_daily_change_mg: GUIDELINE_MAX_DAILY_CHANGE_MG,
            overrides: vec![],
            waking: ClockWindow::WAKING,
            weights: ClinicalWeights::default(),
            current_regimen: None,
            disturbance: DisturbanceModel::default(),
            evaluation: Evaluation::Screened { max_simulated: 16 },
            plan_rtol: 1e-5,
            max_low_risk: DEFAULT_MAX_LOW_RISK,
        }
    }
}

impl ClinicalSettings {
    /// Latest clock time of a dose [min]: bedtime minus the set hours.
    pub fn latest_dose_min(&self) -> f64 {
        self.bedtime_min - 60.0 * self.last_dose_before_bed_h
    }

    /// The overrides in force: each overridden stop with the guideline's value and the value
    /// set (`daily_min_mg`, `daily_max_mg` from the controller's limits).
    pub fn overrides_in_force(&self, daily_min_mg: f64, daily_max_mg: f64) -> Vec<Override> {
        let mut v: Vec<HardStop> = self.overrides.clone();
        v.sort();
        v.dedup();
        v.into_iter()
            .map(|stop| {
                let (guideline, value) = match stop {
                    HardStop::DailyMin => (
                        StopValue::Mg(GUIDELINE_DAILY_MG[0]),
                        StopValue::Mg(daily_min_mg),
                    ),
                    HardStop::DailyMax => (
                        StopValue::Mg(GUIDELINE_DAILY_MG[1]),
                        StopValue::Mg(daily_max_mg),
                    ),
                    HardStop::MinDosesPerDay => (
                        StopValue::Doses(GUIDELINE_MIN_DOSES_PER_DAY),
                        StopValue::Doses(self.min_doses_per_day),
                    ),
                    HardStop::LargestFirst => {
                        (StopValue::On(true), StopValue::On(self.largest_first))
                    }
                    HardStop::LastDoseBeforeBed => (
                        StopValue::Hours(GUIDELINE_LAST_DOSE_BEFORE_BED_H),
                        StopValue::Hours(self.last_dose_before_bed_h),
                    ),
                    HardStop::MaxDailyChange => (
                        StopValue::Mg(GUIDELINE_MAX_DAILY_CHANGE_MG),
                        StopValue::Mg(self.max_daily_change_mg),
                    ),
                };
                Override {
                    stop,
                    guideline,
                    value,
                }
            })
            .collect()
    }

    /// Check every field against the controller's limits and dosing times; a stop set beyond
    /// the guideline needs its override. The error names the setting.
    pub fn validate(
        &self,
        daily_min_mg: f64,
        daily_max_mg: f64,
        dose_times_min: &[f64],
    ) -> Result<()> {
        let over = |s: HardStop| self.overrides.contains(&s);
        let beyond = |setting: Setting, stop: HardStop, what: String| -> Result<()> {
            if over(stop) {
                Ok(())
            } else {
                Err(HpaError::setting(
                    setting,
                    format!(
                        "{what}, beyond the guideline; a physician may set it only with an explicit override of `{}`",
                        stop.name()
                    ),
                ))
            }
        };
        let [lo, hi] = GUIDELINE_DAILY_MG;
        if daily_min_mg < lo - 1e-9 {
            beyond(
                Setting::DailyMinMg,
                HardStop::DailyMin,
                format!(
                    "{} mg is below the guideline's {lo} mg/day",
                    num(daily_min_mg)
                ),
            )?;
        }
        if daily_max_mg > hi + 1e-9 {
            beyond(
                Setting::DailyMaxMg,
                HardStop::DailyMax,
                format!(
                    "{} mg is above the guideline's {hi} mg/day",
                    num(daily_max_mg)
                ),
            )?;
        }
        if self.min_doses_per_day > MAX_CLINICAL_DOSE_TIMES {
            return Err(HpaError::setting(
                Setting::MinDosesPerDay,
                format!(
                    "{}; expected 0 to {MAX_CLINICAL_DOSE_TIMES}",
                    self.min_doses_per_day
                ),
            ));
        }
        if self.min_doses_per_day < GUIDELINE_MIN_DOSES_PER_DAY {
            beyond(
                Setting::MinDosesPerDay,
                HardStop::MinDosesPerDay,
                format!(
                    "{} dose(s) a day is fewer than the guideline's {GUIDELINE_MIN_DOSES_PER_DAY}",
                    self.min_doses_per_day
                ),
            )?;
        }
        if !self.largest_first {
            beyond(
                Setting::LargestFirst,
                HardStop::LargestFirst,
                "off (the guideline gives the largest dose on waking)".into(),
            )?;
        }
        let h = self.last_dose_before_bed_h;
        if !(h.is_finite() && (0.0..24.0).contains(&h)) {
            return Err(HpaError::setting(
                Setting::LastDoseBeforeBedH,
                format!("{} h; expected 0 to 24 hours", num(h)),
            ));
        }
        if h < GUIDELINE_LAST_DOSE_BEFORE_BED_H - 1e-9 {
            beyond(
                Setting::LastDoseBeforeBedH,
                HardStop::LastDoseBeforeBed,
                format!(
                    "{} h is less than {GUIDELINE_LAST_DOSE_BEFORE_BED_H} h",
                    num(h)
                ),
            )?;
        }
        let b = self.bedtime_min;
        if !(b.is_finite() && b.fract() == 0.0 && (0.0..1440.0).contains(&b))
            || self.latest_dose_min() < 0.0
        {
            return Err(HpaError::setting(
                Setting::Bedtime,
                format!(
                    "{} ({} h before it is before midnight); expected a bedtime HH:MM at least {} h after 00:00",
                    if b.is_finite() {
                        format_clock(b)
                    } else {
                        num(b)
                    },
                    num(h),
                    num(h)
                ),
            ));
        }
        let c = self.max_daily_change_mg;
        if !(c.is_finite() && c >= 0.0) {
            return Err(HpaError::setting(
                Setting::MaxDailyChangeMg,
                format!("{} mg; expected a change ≥ 0 mg", num(c)),
            ));
        }
        if c > GUIDELINE_MAX_DAILY_CHANGE_MG + 1e-9 {
            beyond(
                Setting::MaxDailyChangeMg,
                HardStop::MaxDailyChange,
                format!(
                    "{} mg/day is more than {GUIDELINE_MAX_DAILY_CHANGE_MG} mg/day",
                    num(c)
                ),
            )?;
        }
        let allowed = dose_times_min
            .iter()
            .filter(|&&t| t <= self.latest_dose_min() + 1e-9)
            .count();
        if dose_times_min.len() > MAX_CLINICAL_DOSE_TIMES {
            return Err(HpaError::setting(
                Setting::DoseTimes,
                format!(
                    "{} times; the clinical design plans at most {MAX_CLINICAL_DOSE_TIMES} dosing times a day",
                    dose_times_min.len()
                ),
            ));
        }
        if allowed < self.min_doses_per_day.max(1) {
            return Err(HpaError::setting(
                Setting::DoseTimes,
                format!(
                    "{allowed} of the dosing times lie at or before {} ({} h before bedtime {}); expected at least {} there",
                    format_clock(self.latest_dose_min()),
                    num(h),
                    format_clock(b),
                    self.min_doses_per_day.max(1)
                ),
            ));
        }
        if !self.weights.is_valid() {
            return Err(HpaError::setting(
                Setting::ClinicalWeight,
                format!(
                    "{:?}; expected finite weights ≥ 0, the one below the zone > 0",
                    self.weights
                ),
            ));
        }
        if !self.disturbance.is_valid() {
            return Err(HpaError::setting(
                Setting::ClinicalWeight,
                format!(
                    "disturbance model {:?}; expected finite values > 0",
                    self.disturbance
                ),
            ));
        }
        if !(self.plan_rtol.is_finite() && (1e-12..=1e-3).contains(&self.plan_rtol)) {
            return Err(HpaError::setting(
                Setting::ClinicalWeight,
                format!(
                    "planning tolerance {}; expected 1e-12 to 1e-3",
                    num(self.plan_rtol)
                ),
            ));
        }
        if let Evaluation::Screened { max_simulated: 0 } = self.evaluation {
            return Err(HpaError::setting(
                Setting::ClinicalWeight,
                "screened evaluation simulating 0 candidates; expected at least 1",
            ));
        }
        let r = self.max_low_risk;
        if !(r.is_finite() && (0.0..=1.0).contains(&r)) {
            return Err(HpaError::setting(
                Setting::MaxLowRisk,
                format!("{}; expected a share from 0 to 1", num(r)),
            ));
        }
        if let Some(r) = &self.current_regimen
            && !r
                .items
                .iter()
                .all(|&(t, mg)| (0.0..1440.0).contains(&t) && mg.is_finite() && mg >= 0.0)
        {
            return Err(HpaError::setting(
                Setting::CurrentRegimen,
                format!(
                    "{:?}; expected clock times 00:00–23:59 and doses ≥ 0 mg",
                    r.items
                ),
            ));
        }
        self.waking.validate()
    }
}

impl ClockWindow {
    /// The window checked as [`ClockWindow::new`] does.
    pub fn validate(&self) -> Result<()> {
        ClockWindow::new(self.start_min, self.end_min).map(|_| ())
    }
}
