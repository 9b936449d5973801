//! What the controller is (its settings, from the `paper`, `recommended` and `clinical`
//! presets) and what it is run against in a simulation (the scenario: days, initial state, measurement times, assay
//! noise). The controller never reads the scenario: a real patient has none.

use super::clinical::ClinicalSettings;
use super::clinical::stops::{DayRules, Override};
use super::estimator::EstimatorConfig;
use super::quantize::{Quantize, ceil_to_step, floor_to_step};
use crate::design::linearize::check_ts;
use crate::dosing::{DoseModel, MAX_INPUT_DOSE_MG, format_clock};
use crate::error::{HpaError, Result, Setting, num};
use crate::model::State;
use crate::model::circadian::DAY_MIN;

/// Longest closed loop accepted [days].
pub const MAX_DAYS: u32 = 730;

/// Smallest and largest weights accepted (w_y; w_u may also be 0).
pub const MIN_WEIGHT: f64 = 1e-6;
pub const MAX_WEIGHT: f64 = 1e6;

/// Longest prediction horizon accepted [min] (7 days).
pub const MAX_HORIZON_MIN: f64 = 7.0 * 1440.0;

/// Smallest dose step [mg] (10 µg): finer than any tablet, granule or pump step, so a smaller
/// one is a slip of the keyboard; near 1e-308 the quantizer's levels would underflow to 0 mg.
pub const MIN_DOSE_STEP_MG: f64 = 0.01;

/// Where the design model is linearized.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OperatingPointChoice {
    /// The untreated equilibrium of the circadian-averaged model (the paper).
    Untreated,
    /// The equilibrium of the averaged model under the constant input that holds the reference's
    /// daily mean cortisol (capped at the daily maximum spread over the day).
    ReferenceMean,
}

impl OperatingPointChoice {
    /// Name for summaries.
    pub fn name(self) -> &'static str {
        match self {
            OperatingPointChoice::Untreated => "untreated equilibrium",
            OperatingPointChoice::ReferenceMean => "treated equilibrium at the reference mean",
        }
    }
}

/// The controller presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControllerPreset {
    /// The seed's controller.
    Paper,
    /// The recommended design (docs/mpc.md).
    Recommended,
    /// The clinical design: zone, hard stops, plans judged on the patient (docs/mpc.md).
    Clinical,
}

impl ControllerPreset {
    /// Every preset, the default of today's front ends first.
    pub const ALL: [ControllerPreset; 3] = [
        ControllerPreset::Recommended,
        ControllerPreset::Paper,
        ControllerPreset::Clinical,
    ];

    /// The name used on the command line and in the API.
    pub fn name(self) -> &'static str {
        match self {
            ControllerPreset::Paper => "paper",
            ControllerPreset::Recommended => "recommended",
            ControllerPreset::Clinical => "clinical",
        }
    }

    /// The preset's settings.
    pub fn settings(self) -> ControllerSettings {
        match self {
            ControllerPreset::Paper => ControllerSettings::paper(),
            ControllerPreset::Recommended => ControllerSettings::recommended(),
            ControllerPreset::Clinical => ControllerSettings::clinical(),
        }
    }
}

impl std::str::FromStr for ControllerPreset {
    type Err = HpaError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "paper" => Ok(ControllerPreset::Paper),
            "recommended" => Ok(ControllerPreset::Recommended),
            "clinical" => Ok(ControllerPreset::Clinical),
            _ => Err(HpaError::setting(
                Setting::Preset,
                format!("`{s}`; expected paper, recommended or clinical"),
            )),
        }
    }
}

/// Everything the controller is: design, estimator, QP, quantizer and limits. Build it from a
/// preset and override any field.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerSettings {
    /// The preset it started from.
    pub preset: ControllerPreset,
    /// Sample time Ts [min]; must divide 1440.
    pub ts_min: f64,
    /// Prediction horizon Np [samples].
    pub horizon: usize,
    /// Control horizon Nc [free dosing opportunities].
    pub control_horizon: usize,
    /// Weight on the squared output error [1/(µg/dL)²].
    pub w_y: f64,
    /// Weight on the squared doses [1/mg²].
    pub w_u: f64,
    pub quantize: Quantize,
    /// Tablet step q [mg].
    pub dose_step_mg: f64,
    /// Largest single dose [mg].
    pub max_dose_mg: f64,
    /// Largest total per calendar day [mg].
    pub daily_max_mg: f64,
    /// Smallest total per calendar day [mg] (0: none), honoured by the QP, the quantizer and
    /// the final guard as the maximum is.
    pub daily_min_mg: f64,
    /// Dosing clock times [min after midnight], each a multiple of Ts (the clinical design:
    /// any whole minute).
    pub dose_times_min: Vec<f64>,
    pub dose_model: DoseModel,
    pub operating_point: OperatingPointChoice,
    /// Include f(x_op, C̄) in the prediction (needed off an untreated equilibrium).
    pub affine_term: bool,
    /// Include the known circadian deviation C(t) − C̄ in the prediction.
    pub circadian_feedforward: bool,
    pub estimator: EstimatorConfig,
    /// Cap on the nodes of one `exact` search (beyond it: `round`, noted).
    pub max_exact_nodes: usize,
    /// The clinical design's settings (`Some` exactly for the `clinical` preset); it then
    /// plans in whole dose steps among the plans that meet its hard stops and does not use
    /// the QP's horizon, weights, operating point or estimator.
    pub clinical: Option<ClinicalSettings>,
}

impl ControllerSettings {
    /// The seed's controller: Ts 60 min, Np 10, Nc 4, linearized at the untreated equilibrium,
    /// MATLAB-like estimator, w_y 1, w_u 0, `round` to 5 mg, 15 mg per dose, 30 mg per day,
    /// doses at 08:00/14:00/20:00, bolus dose model.
    pub fn paper() -> Self {
        ControllerSettings {
            preset: ControllerPreset::Paper,
            ts_min: 60.0,
            horizon: 10,
            control_horizon: 4,
            w_y: 1.0,
            w_u: 0.0,
            quantize: Quantize::Round,
            dose_step_mg: 5.0,
            max_dose_mg: 15.0,
            daily_max_mg: 30.0,
            daily_min_mg: 0.0,
            dose_times_min: vec![480.0, 840.0, 1200.0],
            dose_model: DoseModel::Bolus,
            operating_point: OperatingPointChoice::Untreated,
            affine_term: false,
            circadian_feedforward: false,
            estimator: EstimatorConfig::default(),
            max_exact_nodes: 2_000_000,
            clinical: None,
        }
    }

    /// The recommended design (see docs/mpc.md for the measurements behind it): the paper's
    /// limits and timing, but linearized at the treated operating point with the affine and
    /// circadian terms in the prediction, a 30-hour horizon that sees the night, 6 free doses,
    /// and the exact quantized optimum.
    pub fn recommended() -> Self {
        ControllerSettings {
            preset: ControllerPreset::Recommended,
            horizon: 30,
            control_horizon: 6,
            quantize: Quantize::Exact,
            operating_point: OperatingPointChoice::ReferenceMean,
            affine_term: true,
            circadian_feedforward: true,
            ..ControllerSettings::paper()
        }
    }

    /// The clinical design (docs/mpc.md): the guideline's hard stops (15–25 mg/day, at least
    /// two doses, the largest first, none in the 4 h before a 23:00 bedtime, at most 5 mg/day
    /// of change), 2.5-mg steps (halves of the 5-mg tablet) up to 20 mg a dose, oral
    /// hydrocortisone at 07:30, 12:00 and 17:00 (on waking, lunch, late afternoon: the
    /// guideline's three doses, all before the bedtime limit), cortisol measured on the 60-min
    /// grid.
    pub fn clinical() -> Self {
        ControllerSettings {
            preset: ControllerPreset::Clinical,
            quantize: Quantize::Exact,
            dose_step_mg: 2.5,
            max_dose_mg: 20.0,
            daily_max_mg: crate::dosing::GUIDELINE_DAILY_MG[1],
            daily_min_mg: crate::dosing::GUIDELINE_DAILY_MG[0],
            dose_times_min: vec![450.0, 720.0, 1020.0],
            dose_model: DoseModel::Oral,
            clinical: Some(ClinicalSettings::default()),
            ..ControllerSettings::recommended()
        }
    }

    /// The rules of a day under these settings: the clinical hard stops, or for the other
    /// presets only their daily limits.
    pub fn day_rules(&self) -> DayRules {
        match &self.clinical {
            Some(c) => DayRules {
                daily_min_mg: self.daily_min_mg,
                daily_max_mg: self.daily_max_mg,
                min_doses_per_day: c.min_doses_per_day,
                largest_first: c.largest_first,
                latest_dose_min: c.latest_dose_min(),
                max_daily_change_mg: c.max_daily_change_mg,
            },
            None => DayRules {
                daily_min_mg: self.daily_min_mg,
                daily_max_mg: self.daily_max_mg,
                min_doses_per_day: 0,
                largest_first: false,
                latest_dose_min: DAY_MIN,
                max_daily_change_mg: f64::INFINITY,
            },
        }
    }

    /// The hard stops set beyond the guideline by explicit overrides (empty for the other
    /// presets).
    pub fn overrides(&self) -> Vec<Override> {
        self.clinical.as_ref().map_or(vec![], |c| {
            c.overrides_in_force(self.daily_min_mg, self.daily_max_mg)
        })
    }

    /// The dosing times a dose may be given at: all, or for the clinical design those the
    /// bedtime rule allows.
    pub fn usable_dose_times_min(&self) -> Vec<f64> {
        let rules = self.day_rules();
        self.dose_times_min
            .iter()
            .copied()
            .filter(|&t| rules.allows_time(t))
            .collect()
    }

    /// A preset by name.
    pub fn preset(name: &str) -> Result<Self> {
        Ok(name.parse::<ControllerPreset>()?.settings())
    }

    /// Samples per day, 1440 / Ts.
    pub fn samples_per_day(&self) -> usize {
        (DAY_MIN / self.ts_min).round() as usize
    }

    /// Check every field; the error names the setting ([`Setting`]).
    pub fn validate(&self) -> Result<()> {
        check_ts(self.ts_min)?;
        if self.horizon == 0 || self.horizon as f64 * self.ts_min > MAX_HORIZON_MIN {
            return Err(HpaError::setting(
                Setting::Horizon,
                format!(
                    "{} samples of {} min; expected 1 to {} samples (at most 7 days)",
                    self.horizon,
                    self.ts_min,
                    (MAX_HORIZON_MIN / self.ts_min) as usize
                ),
            ));
        }
        if self.control_horizon == 0 || self.control_horizon > 64 {
            return Err(HpaError::setting(
                Setting::ControlHorizon,
                format!("{}; expected 1 to 64 free doses", self.control_horizon),
            ));
        }
        self.validate_weights()?;
        self.validate_limits()?;
        // The clinical design doses at any whole minute; the QP designs on their Ts grid.
        let grid = if self.clinical.is_some() {
            1.0
        } else {
            self.ts_min
        };
        check_clock_list(Setting::DoseTimes, &self.dose_times_min, grid)?;
        if self.dose_times_min.is_empty() {
            return Err(HpaError::setting(
                Setting::DoseTimes,
                "no dosing time; expected at least one HH:MM",
            ));
        }
        if (self.preset == ControllerPreset::Clinical) != self.clinical.is_some() {
            return Err(HpaError::setting(
                Setting::Preset,
                format!(
                    "{}: the clinical settings belong to the clinical preset alone",
                    self.preset.name()
                ),
            ));
        }
        if let Some(c) = &self.clinical {
            if self.quantize == Quantize::None {
                return Err(HpaError::setting(
                    Setting::Quantize,
                    "none; the clinical design plans whole dose steps (round or exact)",
                ));
            }
            c.validate(self.daily_min_mg, self.daily_max_mg, &self.dose_times_min)?;
        }
        self.validate_minimum()
    }

    /// The daily minimum: from 0 to the daily maximum, and reachable (in whole steps) under
    /// every limit.
    fn validate_minimum(&self) -> Result<()> {
        let min = self.daily_min_mg;
        if !(min.is_finite() && (0.0..=self.daily_max_mg).contains(&min)) {
            return Err(HpaError::setting(
                Setting::DailyMinMg,
                format!(
                    "{} mg; expected 0 to the daily maximum of {} mg",
                    num(min),
                    self.daily_max_mg
                ),
            ));
        }
        let need = self.daily_min_reached_mg();
        let can = self.deliverable_daily_mg();
        if need > can + 1e-9 {
            return Err(HpaError::setting(
                Setting::DailyMinMg,
                format!(
                    "{min} mg cannot be given: at most {can} mg a day can ({} dosing time(s) of at most {} mg{})",
                    self.usable_dose_times_min().len(),
                    self.max_dose_mg,
                    if self.quantize == Quantize::None {
                        String::new()
                    } else {
                        format!(" in {}-mg steps", self.dose_step_mg)
                    }
                ),
            ));
        }
        Ok(())
    }

    /// The daily minimum as it is reached: in whole steps unless quantization is `none` [mg].
    pub fn daily_min_reached_mg(&self) -> f64 {
        match self.quantize {
            Quantize::None => self.daily_min_mg,
            _ => ceil_to_step(self.daily_min_mg, self.dose_step_mg),
        }
    }

    fn validate_weights(&self) -> Result<()> {
        // Only the ratio w_u/w_y shapes the answer (the QP's cost is scaled); beyond these
        // bounds the two terms differ by more than the solver's 1e-10 tolerances can resolve.
        if !(self.w_y.is_finite() && (MIN_WEIGHT..=MAX_WEIGHT).contains(&self.w_y)) {
            return Err(HpaError::setting(
                Setting::WY,
                format!(
                    "{}; expected a weight from {MIN_WEIGHT:e} to {MAX_WEIGHT:e}",
                    num(self.w_y)
                ),
            ));
        }
        if !(self.w_u.is_finite()
            && (self.w_u == 0.0 || (MIN_WEIGHT..=MAX_WEIGHT).contains(&self.w_u)))
        {
            return Err(HpaError::setting(
                Setting::WU,
                format!(
                    "{}; expected 0 or a weight from {MIN_WEIGHT:e} to {MAX_WEIGHT:e}",
                    num(self.w_u)
                ),
            ));
        }
        Ok(())
    }

    fn validate_limits(&self) -> Result<()> {
        if !(self.dose_step_mg.is_finite()
            && (MIN_DOSE_STEP_MG..=MAX_INPUT_DOSE_MG).contains(&self.dose_step_mg))
        {
            return Err(HpaError::setting(
                Setting::DoseStepMg,
                format!(
                    "{} mg; expected a step from {MIN_DOSE_STEP_MG} to {MAX_INPUT_DOSE_MG} mg",
                    num(self.dose_step_mg)
                ),
            ));
        }
        for (flag, v) in [
            (Setting::MaxDoseMg, self.max_dose_mg),
            (Setting::DailyMaxMg, self.daily_max_mg),
        ] {
            if !(v.is_finite() && (0.0..=MAX_INPUT_DOSE_MG).contains(&v)) {
                return Err(HpaError::setting(
                    flag,
                    format!("{v} mg; expected 0 to {MAX_INPUT_DOSE_MG} mg"),
                ));
            }
            // A limit between 0 and one step: no dose could ever be given, silently.
            let q = self.dose_step_mg;
            if self.quantize != Quantize::None && v > 0.0 && v < q * (1.0 - 1e-9) {
                return Err(HpaError::setting(
                    flag,
                    format!(
                        "{v} mg is below the dose step of {q} mg, so no dose could ever be \
                         given; expected 0 (no doses at all) or at least one step"
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The most that can be given per day under every limit [mg]: min(daily maximum, dosing
    /// times × per-dose maximum), each dose and the total in whole steps unless quantization is
    /// `none`.
    pub fn deliverable_daily_mg(&self) -> f64 {
        let n = self.usable_dose_times_min().len() as f64;
        match self.quantize {
            Quantize::None => self.daily_max_mg.min(n * self.max_dose_mg),
            _ => {
                let q = self.dose_step_mg;
                let per_dose = floor_to_step(self.max_dose_mg, q);
                floor_to_step(self.daily_max_mg.min(n * per_dose), q).min(self.daily_max_mg)
            }
        }
    }
}

/// What a simulated closed loop runs against besides the controller: the length, the simulated
/// patient's start and how its cortisol is measured.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Days to run, from 00:00 of day 1.
    pub days: u32,
    /// Initial plant state; `None` = the untreated equilibrium (the paper).
    pub initial_state: Option<State>,
    /// Clock times at which cortisol is measured [min]; `None` = every sample (the paper).
    pub measurement_times_min: Option<Vec<f64>>,
    /// Standard deviation of Gaussian assay noise [µg/dL] (0 = none).
    pub assay_noise_sd_ug_dl: f64,
    /// Seed of the assay noise.
    pub noise_seed: u64,
}

impl Scenario {
    /// The paper's scenario for `days` days: from the untreated equilibrium, cortisol measured
    /// at every sample without noise.
    pub fn paper(days: u32) -> Self {
        Scenario {
            days,
            initial_state: None,
            measurement_times_min: None,
            assay_noise_sd_ug_dl: 0.0,
            noise_seed: 1,
        }
    }

    /// Check every field against the controller's sample time `ts_min`.
    pub fn validate(&self, ts_min: f64) -> Result<()> {
        if let Some(m) = &self.measurement_times_min {
            check_clock_list(Setting::MeasureTimes, m, ts_min)?;
        }
        if !(self.assay_noise_sd_ug_dl.is_finite()
            && (0.0..=100.0).contains(&self.assay_noise_sd_ug_dl))
        {
            return Err(HpaError::setting(
                Setting::NoiseSd,
                format!("{} µg/dL; expected 0 to 100", self.assay_noise_sd_ug_dl),
            ));
        }
        if let Some(x) = self.initial_state
            && !x.iter().all(|v| v.is_finite() && *v >= 0.0)
        {
            return Err(HpaError::setting(
                Setting::Initial,
                format!("{x:?}; expected finite concentrations >= 0"),
            ));
        }
        if self.days == 0 || self.days > MAX_DAYS {
            return Err(HpaError::setting(
                Setting::Days,
                format!(
                    "{}; expected a whole number of days from 1 to {MAX_DAYS}",
                    self.days
                ),
            ));
        }
        Ok(())
    }
}

fn check_clock_list(flag: Setting, times: &[f64], ts_min: f64) -> Result<()> {
    for (i, &t) in times.iter().enumerate() {
        if !(t.is_finite() && (0.0..1440.0).contains(&t)) {
            return Err(HpaError::setting(
                flag,
                format!("{t} min; expected a clock time 00:00–23:59"),
            ));
        }
        if t % ts_min != 0.0 {
            return Err(HpaError::setting(
                flag,
                format!(
                    "{} is not on the {ts_min}-min sample grid; expected multiples of the sample time Ts",
                    format_clock(t)
                ),
            ));
        }
        if times[..i].contains(&t) {
            return Err(HpaError::setting(
                flag,
                format!("{} is given twice", format_clock(t)),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_preset_is_the_seed_controller() {
        let c = ControllerSettings::paper();
        assert_eq!((c.ts_min, c.horizon, c.control_horizon), (60.0, 10, 4));
        assert_eq!((c.w_y, c.w_u, c.quantize), (1.0, 0.0, Quantize::Round));
        assert_eq!(
            (c.dose_step_mg, c.max_dose_mg, c.daily_max_mg),
            (5.0, 15.0, 30.0)
        );
        assert_eq!(c.dose_times_min, vec![480.0, 840.0, 1200.0]);
        assert_eq!(
            (c.dose_model, c.operating_point),
            (DoseModel::Bolus, OperatingPointChoice::Untreated)
        );
        assert!(!c.affine_term && !c.circadian_feedforward);
        assert_eq!(c.estimator, EstimatorConfig::default());
        let s = Scenario::paper(6);
        assert!(s.initial_state.is_none() && s.measurement_times_min.is_none());
        assert_eq!(s.assay_noise_sd_ug_dl, 0.0);
        assert!(c.validate().is_ok() && ControllerSettings::recommended().validate().is_ok());
        assert!(s.validate(60.0).is_ok());
        assert!(
            ControllerSettings::preset("fast")
                .unwrap_err()
                .to_string()
                .contains("`fast`")
        );
        for p in ControllerPreset::ALL {
            assert_eq!(p.name().parse::<ControllerPreset>().unwrap(), p);
            assert_eq!(p.settings().preset, p);
        }
    }

    #[test]
    fn scenario_errors_name_the_setting() {
        let bad = |s: Scenario| match s.validate(60.0).unwrap_err() {
            HpaError::InvalidSetting { setting, .. } => setting,
            e => panic!("{e}"),
        };
        assert_eq!(bad(Scenario::paper(0)), Setting::Days);
        assert_eq!(bad(Scenario::paper(MAX_DAYS + 1)), Setting::Days);
        assert_eq!(
            bad(Scenario {
                measurement_times_min: Some(vec![30.0]),
                ..Scenario::paper(1)
            }),
            Setting::MeasureTimes
        );
        assert_eq!(
            bad(Scenario {
                assay_noise_sd_ug_dl: -1.0,
                ..Scenario::paper(1)
            }),
            Setting::NoiseSd
        );
        assert_eq!(
            bad(Scenario {
                initial_state: Some([1.0, f64::NAN, 1.0]),
                ..Scenario::paper(1)
            }),
            Setting::Initial
        );
    }
}
