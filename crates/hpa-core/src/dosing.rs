//! Dose events and daily regimens of hydrocortisone, and the two dose models.
//!
//! - `bolus`: a dose of D mg at time t raises cortisol at once by kappa·D µg/dL (the seed's u as
//!   an impulse).
//! - `oral`: first-order absorption from a gut compartment G [mg]: dG/dt = -ka·G, a dose adds
//!   F·D to G, and u = kappa·ka·G [µg/dL/min] enters the cortisol equation (seed eq. 3).
//!
//! The state at a dose time already includes that dose (right-continuous); doses at one instant
//! add up. Modified-release formulations and the pump release into the `oral` model's gut
//! compartment ([`crate::formulation`]).

use crate::error::{HpaError, Result};
use crate::model::circadian::DAY_MIN;
use crate::patient::DoseParams;

/// The Endocrine Society guideline's range of hydrocortisone per day in adrenal insufficiency
/// [mg/day] (Bornstein et al. 2016: 15–25 mg/day in two or three doses).
pub const GUIDELINE_DAILY_MG: [f64; 2] = [15.0, 25.0];

/// Largest single dose accepted as input [mg]; anything above is an input error, not a regimen.
pub const MAX_INPUT_DOSE_MG: f64 = 500.0;

/// One dose taken at an absolute time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DoseEvent {
    /// Minutes from 00:00 of day 1.
    pub t_min: f64,
    /// Hydrocortisone [mg].
    pub dose_mg: f64,
}

/// How a dose enters the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DoseModel {
    /// Instant rise of cortisol by kappa·D.
    #[default]
    Bolus,
    /// First-order gut absorption.
    Oral,
}

impl std::str::FromStr for DoseModel {
    type Err = HpaError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "bolus" => Ok(DoseModel::Bolus),
            "oral" => Ok(DoseModel::Oral),
            _ => Err(HpaError::input(
                "dose model",
                format!("`{s}`; expected bolus or oral"),
            )),
        }
    }
}

impl DoseModel {
    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            DoseModel::Bolus => "bolus",
            DoseModel::Oral => "oral",
        }
    }

    /// Whether the model has a gut compartment (a fourth state, G [mg]).
    pub fn has_gut(self) -> bool {
        self == DoseModel::Oral
    }

    /// States of the design model: the three hormones, plus G under `oral`.
    pub fn design_states(self) -> usize {
        if self.has_gut() { 4 } else { 3 }
    }

    /// What a dose of `dose_mg` adds at once: (cortisol [µg/dL], gut [mg]) — bolus
    /// (kappa·D, 0), oral (0, F·D).
    pub fn jump(self, p: &DoseParams, dose_mg: f64) -> (f64, f64) {
        match self {
            DoseModel::Bolus => (p.kappa * dose_mg, 0.0),
            DoseModel::Oral => (0.0, p.F * dose_mg),
        }
    }

    /// Fraction of a dose that reaches the circulation: 1 (bolus) or F (oral).
    pub fn absorbed_fraction(self, p: &DoseParams) -> f64 {
        if self.has_gut() { p.F } else { 1.0 }
    }

    /// Cortisol input u [µg/dL/min] from the gut content `gut_mg` (seed eq. 3): kappa·ka·G
    /// under `oral`, 0 under `bolus` (its doses are jumps).
    pub fn input_rate(self, p: &DoseParams, gut_mg: f64) -> f64 {
        if self.has_gut() {
            p.kappa * p.ka * gut_mg
        } else {
            0.0
        }
    }

    /// Average cortisol input [µg/dL/min] of `daily_mg` a day spread evenly:
    /// kappa·(absorbed fraction)·daily/1440.
    pub fn mean_input_rate(self, p: &DoseParams, daily_mg: f64) -> f64 {
        p.kappa * self.absorbed_fraction(p) * daily_mg / DAY_MIN
    }
}

/// Parse a clock time `HH:MM` (00:00–23:59) into minutes after midnight.
pub fn parse_clock(s: &str) -> Result<f64> {
    let bad = || {
        HpaError::input(
            "clock time",
            format!("`{s}`; expected HH:MM between 00:00 and 23:59"),
        )
    };
    let (h, m) = s.trim().split_once(':').ok_or_else(bad)?;
    // Digits only: `u32::from_str` would also take a sign (`+8:00`, `08:+5`).
    let digits = |x: &str| x.bytes().all(|c| c.is_ascii_digit());
    if h.is_empty() || h.len() > 2 || m.len() != 2 || !digits(h) || !digits(m) {
        return Err(bad());
    }
    let h: u32 = h.parse().map_err(|_| bad())?;
    let m: u32 = m.parse().map_err(|_| bad())?;
    if h > 23 || m > 59 {
        return Err(bad());
    }
    Ok(f64::from(h * 60 + m))
}

/// Format minutes after midnight as `HH:MM` (rounded to the minute, taken modulo a day).
pub fn format_clock(t_min: f64) -> String {
    let m = (t_min.round() as i64).rem_euclid(DAY_MIN as i64);
    format!("{:02}:{:02}", m / 60, m % 60)
}

/// Check a dose amount: finite, >= 0 and not absurd.
pub fn check_dose_mg(what: &str, dose_mg: f64) -> Result<f64> {
    if dose_mg.is_finite() && (0.0..=MAX_INPUT_DOSE_MG).contains(&dose_mg) {
        Ok(dose_mg)
    } else {
        Err(HpaError::input(
            what,
            format!(
                "dose {} mg; expected a number of mg in [0, {MAX_INPUT_DOSE_MG}]",
                crate::error::num(dose_mg)
            ),
        ))
    }
}

/// A daily regimen: the same doses at the same clock times every day.
#[derive(Debug, Clone, PartialEq)]
pub struct Regimen {
    /// `(clock time [min after midnight], dose [mg])`, sorted by time.
    pub items: Vec<(f64, f64)>,
}

impl Regimen {
    /// The seed's 20 mg/day standard therapy: 12/4/4 mg at 08:00/14:00/20:00.
    pub fn hc20() -> Self {
        Regimen {
            items: vec![(480.0, 12.0), (840.0, 4.0), (1200.0, 4.0)],
        }
    }

    /// The seed's 25 mg/day standard therapy: 15/5/5 mg at 08:00/14:00/20:00.
    pub fn hc25() -> Self {
        Regimen {
            items: vec![(480.0, 15.0), (840.0, 5.0), (1200.0, 5.0)],
        }
    }

    /// Parse `hc20`, `hc25`, `none`, or a list `HH:MM=mg,HH:MM=mg,…`.
    pub fn parse(spec: &str) -> Result<Self> {
        let spec = spec.trim();
        match spec {
            "hc20" => return Ok(Self::hc20()),
            "hc25" => return Ok(Self::hc25()),
            "none" | "" => return Ok(Regimen { items: vec![] }),
            _ => {}
        }
        let mut items = Vec::new();
        for part in spec.split(',') {
            let (clock, mg) = part.split_once('=').ok_or_else(|| {
                HpaError::input(
                    "regimen",
                    format!("item `{part}`; expected HH:MM=mg (or hc20, hc25, none)"),
                )
            })?;
            let t = parse_clock(clock)
                .map_err(|e| HpaError::input("regimen", format!("item `{part}`: {e}")))?;
            let mg: f64 = mg.trim().parse().map_err(|_| {
                HpaError::input(
                    "regimen",
                    format!("item `{part}`: `{mg}` is not a number of mg"),
                )
            })?;
            let mg = check_dose_mg(&format!("regimen item `{part}`"), mg)?;
            // Like every other list of clock times: a time twice is a slip, not a sum.
            if items.iter().any(|&(u, _)| u == t) {
                return Err(HpaError::input(
                    "regimen",
                    format!(
                        "item `{part}`: {} is listed twice; give each time once, with its whole dose",
                        format_clock(t)
                    ),
                ));
            }
            items.push((t, mg));
        }
        items.sort_by(|a, b| a.0.total_cmp(&b.0));
        Ok(Regimen { items })
    }

    /// Total per day [mg].
    pub fn daily_total_mg(&self) -> f64 {
        self.items.iter().map(|i| i.1).sum()
    }

    /// The dose events of this regimen on days 1..=days.
    pub fn events(&self, days: u32) -> Vec<DoseEvent> {
        (0..days)
            .flat_map(|d| {
                self.items.iter().map(move |&(clock, mg)| DoseEvent {
                    t_min: f64::from(d) * DAY_MIN + clock,
                    dose_mg: mg,
                })
            })
            .collect()
    }
}

/// Validate and sort a list of dose events for a run over `[0, t_end_min]`.
pub fn validate_events(events: &[DoseEvent], t_end_min: f64) -> Result<Vec<DoseEvent>> {
    let mut v = Vec::with_capacity(events.len());
    for (i, e) in events.iter().enumerate() {
        if !e.t_min.is_finite() || e.t_min < 0.0 || e.t_min > t_end_min {
            return Err(HpaError::input(
                "dose schedule",
                format!(
                    "dose {} at t = {} min lies outside the simulated time 0..{t_end_min} min",
                    i + 1,
                    e.t_min
                ),
            ));
        }
        check_dose_mg(&format!("dose {} at t = {} min", i + 1, e.t_min), e.dose_mg)?;
        v.push(*e);
    }
    v.sort_by(|a, b| a.t_min.total_cmp(&b.t_min));
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regimen_shortcuts_and_lists_parse() {
        assert_eq!(Regimen::parse("hc20").unwrap().daily_total_mg(), 20.0);
        assert_eq!(Regimen::parse("hc25").unwrap().daily_total_mg(), 25.0);
        let r = Regimen::parse("20:00=4, 08:00=12,14:00=4").unwrap();
        assert_eq!(r, Regimen::hc20());
        let ev = r.events(2);
        assert_eq!(ev.len(), 6);
        assert_eq!(
            ev[3],
            DoseEvent {
                t_min: 1440.0 + 480.0,
                dose_mg: 12.0
            }
        );
    }

    #[test]
    fn bad_regimens_name_the_item() {
        for (spec, needle) in [
            ("08:00", "08:00"),
            ("25:00=4", "25:00"),
            ("08:00=-3", "-3"),
            ("08:00=abc", "abc"),
            ("08:00=1e9", "1000000000"),
            ("8h=4", "8h"),
            ("08:00=5,14:00=2,8:00=5", "08:00 is listed twice"),
        ] {
            let e = Regimen::parse(spec).unwrap_err().to_string();
            assert!(e.contains(needle) && e.contains("regimen"), "{spec}: {e}");
        }
    }

    #[test]
    fn clock_round_trip() {
        assert_eq!(parse_clock("08:00").unwrap(), 480.0);
        assert_eq!(parse_clock("23:59").unwrap(), 1439.0);
        assert_eq!(format_clock(1200.0), "20:00");
        assert_eq!(format_clock(1440.0 + 480.0), "08:00");
        assert!(parse_clock("24:00").is_err());
        assert!(parse_clock("7:5").is_err());
        assert_eq!(parse_clock("7:05").unwrap(), 425.0);
        for signed in ["+8:00", "08:+5", "-0:00", "8: 5"] {
            assert!(parse_clock(signed).is_err(), "{signed}");
        }
    }

    #[test]
    fn events_outside_the_run_are_rejected() {
        let e = validate_events(
            &[DoseEvent {
                t_min: 9000.0,
                dose_mg: 5.0,
            }],
            8640.0,
        )
        .unwrap_err();
        assert!(e.to_string().contains("9000"));
        assert!(
            validate_events(
                &[DoseEvent {
                    t_min: f64::NAN,
                    dose_mg: 5.0
                }],
                8640.0
            )
            .is_err()
        );
    }
}
