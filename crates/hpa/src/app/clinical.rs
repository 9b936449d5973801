//! The clinical design's settings a request may set (`None` = the guideline's), applied to the
//! `clinical` preset and checked there by the library (a stop beyond the guideline needs its
//! explicit override), and the view of them a run reports.

use hpa_core::control::ControllerSettings;
use hpa_core::control::clinical::ClinicalSettings;
use hpa_core::control::clinical::stops::HardStop;
use hpa_core::control::zone::ClockWindow;
use hpa_core::dosing::{Regimen, format_clock};
use serde::Serialize;

use super::error::{Error, Field, Result};

/// The hard stops and the clinical objective's settings of a request.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ClinicalInput {
    /// Waking hours, where cortisol below 3 µg/dL costs most (09:00–20:00).
    pub waking: Option<ClockWindow>,
    /// Fewest doses a day (2).
    pub min_doses_per_day: Option<usize>,
    /// The first dose of the day the largest (on).
    pub largest_first: Option<bool>,
    /// Bedtime [min after midnight] (23:00).
    pub bedtime_min: Option<f64>,
    /// No dose later than this many hours before bedtime (4).
    pub last_dose_before_bed_h: Option<f64>,
    /// Largest change of the daily total from the day before [mg] (5).
    pub max_daily_change_mg: Option<f64>,
    /// Hard stops the physician loosens beyond the guideline, explicitly.
    pub overrides: Vec<HardStop>,
    /// Largest share of a fit's posterior draws with waking cortisol below 3 µg/dL (0.10).
    pub max_low_risk: Option<f64>,
    /// What the patient takes now (the taper's start and the fallback); `None`: the
    /// workflow's (the start regimen of a plan, the last day of a history).
    pub current_regimen: Option<Regimen>,
}

impl ClinicalInput {
    /// The first setting given, if any (a setting of the clinical preset alone).
    fn first_given(&self) -> Option<Field> {
        [
            (self.waking.is_some(), Field::Waking),
            (self.min_doses_per_day.is_some(), Field::MinDosesPerDay),
            (self.largest_first.is_some(), Field::LargestFirst),
            (self.bedtime_min.is_some(), Field::Bedtime),
            (
                self.last_dose_before_bed_h.is_some(),
                Field::LastDoseBeforeBedH,
            ),
            (self.max_daily_change_mg.is_some(), Field::MaxDailyChangeMg),
            (!self.overrides.is_empty(), Field::Override),
            (self.max_low_risk.is_some(), Field::MaxLowRisk),
        ]
        .into_iter()
        .find_map(|(given, f)| given.then_some(f))
    }

    /// Apply to `c`: to its clinical settings, or, for another preset, refuse any clinical
    /// setting (naming it) rather than ignore it.
    pub fn apply(&self, c: &mut ControllerSettings) -> Result<()> {
        let Some(cs) = c.clinical.as_mut() else {
            return match self.first_given() {
                Some(f) => Err(Error::setting(
                    f,
                    format!(
                        "a setting of the clinical preset; the `{}` preset has no hard stops \
                         (choose preset clinical, or leave it out)",
                        c.preset.name()
                    ),
                )),
                None => Ok(()),
            };
        };
        self.apply_to(cs);
        Ok(())
    }

    fn apply_to(&self, cs: &mut ClinicalSettings) {
        if let Some(w) = self.waking {
            cs.waking = w;
        }
        if let Some(v) = self.min_doses_per_day {
            cs.min_doses_per_day = v;
        }
        if let Some(v) = self.largest_first {
            cs.largest_first = v;
        }
        if let Some(v) = self.bedtime_min {
            cs.bedtime_min = v;
        }
        if let Some(v) = self.last_dose_before_bed_h {
            cs.last_dose_before_bed_h = v;
        }
        if let Some(v) = self.max_daily_change_mg {
            cs.max_daily_change_mg = v;
        }
        cs.overrides.extend(self.overrides.iter().copied());
        if let Some(v) = self.max_low_risk {
            cs.max_low_risk = v;
        }
        if self.current_regimen.is_some() {
            cs.current_regimen = self.current_regimen.clone();
        }
    }
}

/// One hard stop loosened beyond the guideline, as a run records it.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct OverrideView {
    pub stop: &'static str,
    pub guideline: String,
    pub value: String,
}

/// The clinical settings a run reports (summary.json `config.clinical`, the API's
/// `settings.clinical`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ClinicalView {
    pub waking: String,
    pub min_doses_per_day: usize,
    pub largest_first: bool,
    pub bedtime: String,
    pub last_dose_before_bed_h: f64,
    /// The latest clock time a dose may be given.
    pub latest_dose: String,
    pub max_daily_change_mg: f64,
    pub max_low_risk: f64,
    /// `HH:MM=mg,…`; `None`: the standard 20 mg/day on the dosing times.
    pub current_regimen: Option<String>,
    pub overrides: Vec<OverrideView>,
}

impl ClinicalView {
    /// The view of `c`'s clinical settings (`None` for the other presets).
    pub fn of(c: &ControllerSettings) -> Option<Self> {
        let cs = c.clinical.as_ref()?;
        Some(ClinicalView {
            waking: cs.waking.label(),
            min_doses_per_day: cs.min_doses_per_day,
            largest_first: cs.largest_first,
            bedtime: format_clock(cs.bedtime_min),
            last_dose_before_bed_h: cs.last_dose_before_bed_h,
            latest_dose: format_clock(cs.latest_dose_min()),
            max_daily_change_mg: cs.max_daily_change_mg,
            max_low_risk: cs.max_low_risk,
            current_regimen: cs.current_regimen.as_ref().map(regimen_label),
            overrides: c
                .overrides()
                .into_iter()
                .map(|o| OverrideView {
                    stop: o.stop.name(),
                    guideline: o.guideline.to_string(),
                    value: o.value.to_string(),
                })
                .collect(),
        })
    }
}

/// `HH:MM=mg,…`.
pub fn regimen_label(r: &Regimen) -> String {
    r.items
        .iter()
        .map(|&(t, mg)| format!("{}={}", format_clock(t), hpa_core::num(mg)))
        .collect::<Vec<_>>()
        .join(",")
}
