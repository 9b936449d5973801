//! The guideline's hard stops for immediate-release hydrocortisone in adults, as rules over one
//! calendar day of doses, and the explicit overrides that loosen them.
//!
//! Bornstein et al. 2016 (Endocrine Society): 15–25 mg/day in two or three doses, the largest
//! on waking. Practice adds: no dose in the last hours before bed (evening cortisol must fall
//! for sleep) and changes of the daily total in steps (a taper, not a cliff). The defaults of
//! those two, 4 h before 23:00 and 5 mg/day, are settings chosen here, not published numbers.

use std::fmt;

use crate::dosing::{GUIDELINE_DAILY_MG, format_clock};
use crate::error::num;

/// Fewest doses a day (Bornstein 2016: two or three).
pub const GUIDELINE_MIN_DOSES_PER_DAY: usize = 2;
/// Hours between the last dose of the day and bedtime (default).
pub const GUIDELINE_LAST_DOSE_BEFORE_BED_H: f64 = 4.0;
/// Largest change of the daily total from one day to the next [mg] (default).
pub const GUIDELINE_MAX_DAILY_CHANGE_MG: f64 = 5.0;
/// Default bedtime [min after midnight]: 23:00.
pub const DEFAULT_BEDTIME_MIN: f64 = 1380.0;

/// One hard stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum HardStop {
    /// The daily total at least the daily minimum.
    DailyMin,
    /// The daily total at most the daily maximum.
    DailyMax,
    /// At least the fewest doses per day.
    MinDosesPerDay,
    /// The first dose of the day the largest.
    LargestFirst,
    /// No dose later than the set hours before bedtime.
    LastDoseBeforeBed,
    /// The daily total changes from the previous day (day 1: the current regimen) by at most
    /// the largest daily change.
    MaxDailyChange,
}

impl HardStop {
    /// Every hard stop.
    pub const ALL: [HardStop; 6] = [
        HardStop::DailyMin,
        HardStop::DailyMax,
        HardStop::MinDosesPerDay,
        HardStop::LargestFirst,
        HardStop::LastDoseBeforeBed,
        HardStop::MaxDailyChange,
    ];

    /// A short name (`daily-min`, …), as the edges spell an override.
    pub fn name(self) -> &'static str {
        match self {
            HardStop::DailyMin => "daily-min",
            HardStop::DailyMax => "daily-max",
            HardStop::MinDosesPerDay => "min-doses-per-day",
            HardStop::LargestFirst => "largest-first",
            HardStop::LastDoseBeforeBed => "last-dose-before-bed",
            HardStop::MaxDailyChange => "max-daily-change",
        }
    }
}

impl std::str::FromStr for HardStop {
    type Err = crate::error::HpaError;
    fn from_str(s: &str) -> crate::error::Result<Self> {
        HardStop::ALL
            .into_iter()
            .find(|h| h.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = HardStop::ALL.iter().map(|h| h.name()).collect();
                crate::error::HpaError::setting(
                    crate::error::Setting::Override,
                    format!("`{s}`; expected one of {}", names.join(", ")),
                )
            })
    }
}

/// The value of a hard stop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopValue {
    Mg(f64),
    Doses(usize),
    On(bool),
    Hours(f64),
}

impl fmt::Display for StopValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StopValue::Mg(v) => write!(f, "{} mg", num(*v)),
            StopValue::Doses(n) => write!(f, "{n} doses"),
            StopValue::On(b) => write!(f, "{}", if *b { "on" } else { "off" }),
            StopValue::Hours(h) => write!(f, "{} h", num(*h)),
        }
    }
}

/// A hard stop set beyond the guideline by an explicit override: what the guideline says and
/// what was set (summary.json, the page and the handout show it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Override {
    pub stop: HardStop,
    pub guideline: StopValue,
    pub value: StopValue,
}

impl fmt::Display for Override {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "OVERRIDE of the guideline: {} set to {} (guideline {})",
            self.stop.name(),
            self.value,
            self.guideline
        )
    }
}

/// Every rule a day of doses must meet: the hard stops with the per-dose limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DayRules {
    pub daily_min_mg: f64,
    pub daily_max_mg: f64,
    pub min_doses_per_day: usize,
    pub largest_first: bool,
    /// Latest clock time of a dose [min after midnight]: bedtime minus the set hours.
    pub latest_dose_min: f64,
    pub max_daily_change_mg: f64,
}

impl DayRules {
    /// The guideline's rules with bedtime 23:00.
    pub fn guideline() -> Self {
        DayRules {
            daily_min_mg: GUIDELINE_DAILY_MG[0],
            daily_max_mg: GUIDELINE_DAILY_MG[1],
            min_doses_per_day: GUIDELINE_MIN_DOSES_PER_DAY,
            largest_first: true,
            latest_dose_min: DEFAULT_BEDTIME_MIN - 60.0 * GUIDELINE_LAST_DOSE_BEFORE_BED_H,
            max_daily_change_mg: GUIDELINE_MAX_DAILY_CHANGE_MG,
        }
    }

    /// The hard stops a day breaks: `doses` are (clock time [min], dose [mg]) of one calendar
    /// day in time order (zero doses allowed), `previous_total_mg` the total of the day before
    /// (day 1: the current regimen's; `None`: no change rule).
    pub fn broken(&self, doses: &[(f64, f64)], previous_total_mg: Option<f64>) -> Vec<HardStop> {
        const TOL: f64 = 1e-9;
        let given: Vec<(f64, f64)> = doses.iter().copied().filter(|d| d.1 > 0.0).collect();
        let total: f64 = given.iter().map(|d| d.1).sum();
        let largest = given.iter().fold(0.0f64, |m, d| m.max(d.1));
        let mut out = vec![];
        if total < self.daily_min_mg - TOL {
            out.push(HardStop::DailyMin);
        }
        if total > self.daily_max_mg + TOL {
            out.push(HardStop::DailyMax);
        }
        if given.len() < self.min_doses_per_day {
            out.push(HardStop::MinDosesPerDay);
        }
        if self.largest_first && given.first().is_some_and(|d| d.1 < largest - TOL) {
            out.push(HardStop::LargestFirst);
        }
        if given.iter().any(|d| d.0 > self.latest_dose_min + TOL) {
            out.push(HardStop::LastDoseBeforeBed);
        }
        if previous_total_mg.is_some_and(|p| !self.change_allows(p, total)) {
            out.push(HardStop::MaxDailyChange);
        }
        out
    }

    /// Whether a day of `total_mg` may follow a day of `previous_mg` under the change rule: by
    /// at most the largest change from the day before brought into the daily band, so the rule
    /// never keeps a day outside it — a patient on nothing, or on too little, gets the band's
    /// dose on day 1 (15–20 mg under the guideline), one on 40 mg/day 20–25 mg.
    pub fn change_allows(&self, previous_mg: f64, total_mg: f64) -> bool {
        const TOL: f64 = 1e-9;
        let from = previous_mg.max(self.daily_min_mg).min(self.daily_max_mg);
        (total_mg - from).abs() <= self.max_daily_change_mg + TOL
    }

    /// Whether a dose may be given at clock time `clock_min` at all.
    pub fn allows_time(&self, clock_min: f64) -> bool {
        clock_min <= self.latest_dose_min + 1e-9
    }

    /// `HH:MM` of the latest dose.
    pub fn latest_label(&self) -> String {
        format_clock(self.latest_dose_min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_change_rule_never_keeps_a_day_outside_the_band() {
        let r = DayRules::guideline();
        // Within the band: at most 5 mg a day either way.
        assert!(r.change_allows(20.0, 25.0) && r.change_allows(20.0, 15.0));
        assert!(!r.change_allows(20.0, 25.5) && !r.change_allows(20.0, 14.5));
        // From nothing or too little: measured from the band's 15 mg, so 15–20 mg on day 1.
        assert!(r.change_allows(0.0, 15.0) && r.change_allows(0.0, 20.0));
        assert!(!r.change_allows(0.0, 22.5) && r.change_allows(7.5, 17.5));
        assert!(r.change_allows(12.5, 20.0) && !r.change_allows(12.5, 22.5));
        // From too much: measured from the band's 25 mg, so 20–25 mg.
        assert!(r.change_allows(40.0, 25.0) && r.change_allows(40.0, 20.0));
        assert!(!r.change_allows(40.0, 17.5));
        // A daily minimum off the dose step is still reachable from nothing (17.5 after 0 with
        // a minimum of 16.98).
        let odd = DayRules {
            daily_min_mg: 16.98,
            ..DayRules::guideline()
        };
        assert!(odd.change_allows(0.0, 17.5));
        let day = [(450.0, 10.0), (720.0, 5.0)];
        assert!(r.broken(&day, Some(0.0)).is_empty());
    }

    #[test]
    fn each_rule_is_found_broken_on_its_own() {
        let r = DayRules::guideline();
        let ok = [(450.0, 10.0), (720.0, 5.0), (1020.0, 5.0)];
        assert!(r.broken(&ok, Some(20.0)).is_empty());
        assert!(r.broken(&ok, None).is_empty());
        type Case<'a> = (&'a [(f64, f64)], Option<f64>, HardStop);
        let cases: [Case; 7] = [
            (&[(450.0, 10.0), (720.0, 2.5)], None, HardStop::DailyMin),
            (&[(450.0, 15.0), (720.0, 15.0)], None, HardStop::DailyMax),
            (&[(450.0, 20.0)], None, HardStop::MinDosesPerDay),
            (&[(450.0, 5.0), (720.0, 10.0)], None, HardStop::LargestFirst),
            (
                &[(450.0, 10.0), (1200.0, 5.0)],
                None,
                HardStop::LastDoseBeforeBed,
            ),
            (
                &[(450.0, 12.5), (720.0, 10.0)],
                Some(12.5),
                HardStop::MaxDailyChange,
            ),
            (
                &[(450.0, 10.0), (720.0, 7.5)],
                Some(27.5),
                HardStop::MaxDailyChange,
            ),
        ];
        for (day, prev, stop) in cases {
            assert_eq!(r.broken(day, prev), vec![stop], "{day:?}");
        }
        // Zero doses do not count as doses, and a zero first slot is not the first dose.
        assert!(
            r.broken(&[(450.0, 0.0), (720.0, 10.0), (1020.0, 5.0)], None)
                .is_empty()
        );
        // A day of nothing breaks the minimum and the dose count.
        assert_eq!(
            r.broken(&[(450.0, 0.0)], None),
            vec![HardStop::DailyMin, HardStop::MinDosesPerDay]
        );
        assert!(r.allows_time(1140.0) && !r.allows_time(1141.0));
        assert_eq!(r.latest_label(), "19:00");
    }

    #[test]
    fn stops_parse_by_name_and_overrides_say_both_values() {
        for s in HardStop::ALL {
            assert_eq!(s.name().parse::<HardStop>().unwrap(), s);
        }
        assert!(
            "never"
                .parse::<HardStop>()
                .unwrap_err()
                .to_string()
                .contains("daily-min")
        );
        let o = Override {
            stop: HardStop::DailyMax,
            guideline: StopValue::Mg(25.0),
            value: StopValue::Mg(30.0),
        };
        assert_eq!(
            o.to_string(),
            "OVERRIDE of the guideline: daily-max set to 30 mg (guideline 25 mg)"
        );
    }
}
