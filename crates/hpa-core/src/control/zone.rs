//! The clinical goal: a zone by clock time around the reference, and the waking window.
//!
//! Debono et al. 2009 (33 healthy subjects, 20-min sampling) report the healthy peak as
//! 15.5 µg/dL with a 95 % range of 11.7–20.6 at 08:30, and a nadir below 2 µg/dL (1.5–2.5) near
//! midnight. The zone scales the reference by the same ratios: lower band
//! [`ZONE_LOW_FACTOR`]·r(t), upper band [`ZONE_HIGH_FACTOR`]·r(t). On the healthy reference
//! ([`crate::control::reference::Reference::healthy`]) that is 11.7–20.6 µg/dL at the peak and
//! 1.36–2.39 at the nadir (the published nadir range is 1.5–2.5). The lower band holds only in
//! the waking window: a low night is healthy (the nadir is "below 2 µg/dL"), while a high night
//! is over-replacement, so the upper band holds all day.

use crate::dosing::{format_clock, parse_clock};
use crate::error::{HpaError, Result, Setting};
use crate::model::circadian::{DAY_MIN, clock_min};

use super::reference::Reference;

/// Lower band of the zone as a fraction of the reference: 11.7 / 15.5 (Debono 2009).
pub const ZONE_LOW_FACTOR: f64 = 11.7 / 15.5;
/// Upper band of the zone as a fraction of the reference: 20.6 / 15.5 (Debono 2009).
pub const ZONE_HIGH_FACTOR: f64 = 20.6 / 15.5;
/// Cortisol below which waking hours count as dangerously low [µg/dL] (the seed's normal range
/// starts at 3 µg/dL; clinics read troughs against about 3.6, FACTS.md).
pub const LOW_UG_DL: f64 = 3.0;

/// A window of clock time [start, end) within one day [min after midnight]; start < end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockWindow {
    pub start_min: f64,
    pub end_min: f64,
}

impl ClockWindow {
    /// The default waking window, 09:00–20:00: after the first dose of the day can act, before
    /// the physiological evening fall (the healthy profile is below 3 µg/dL from about 19:30).
    pub const WAKING: ClockWindow = ClockWindow {
        start_min: 540.0,
        end_min: 1200.0,
    };

    /// A window, checked: whole minutes, 00:00 ≤ start < end ≤ 24:00.
    pub fn new(start_min: f64, end_min: f64) -> Result<Self> {
        let whole = |t: f64| t.is_finite() && t.fract() == 0.0;
        if !(whole(start_min) && whole(end_min) && 0.0 <= start_min && start_min < end_min)
            || end_min > DAY_MIN
        {
            return Err(HpaError::setting(
                Setting::Waking,
                format!(
                    "{start_min}–{end_min} min; expected HH:MM-HH:MM with the start before the end, within one day"
                ),
            ));
        }
        Ok(ClockWindow { start_min, end_min })
    }

    /// Parse `HH:MM-HH:MM` (the end may be 24:00).
    pub fn parse(spec: &str) -> Result<Self> {
        let bad = |why: String| HpaError::setting(Setting::Waking, format!("`{spec}`: {why}"));
        let (a, b) = spec
            .trim()
            .split_once('-')
            .ok_or_else(|| bad("expected HH:MM-HH:MM (e.g. 09:00-20:00)".into()))?;
        let start = parse_clock(a).map_err(|e| bad(e.to_string()))?;
        let end = match b.trim() {
            "24:00" => DAY_MIN,
            b => parse_clock(b).map_err(|e| bad(e.to_string()))?,
        };
        ClockWindow::new(start, end).map_err(|_| bad("expected the start before the end".into()))
    }

    /// Whether clock time `t_min` (any day) lies in the window.
    pub fn contains(&self, t_min: f64) -> bool {
        let c = clock_min(t_min);
        self.start_min <= c && c < self.end_min
    }

    /// Length of the window [min].
    pub fn minutes(&self) -> f64 {
        self.end_min - self.start_min
    }

    /// `HH:MM-HH:MM`.
    pub fn label(&self) -> String {
        let end = if self.end_min == DAY_MIN {
            "24:00".to_string()
        } else {
            format_clock(self.end_min)
        };
        format!("{}-{end}", format_clock(self.start_min))
    }
}

/// The zone around a reference with its waking window.
#[derive(Debug, Clone, PartialEq)]
pub struct Zone {
    pub reference: Reference,
    pub waking: ClockWindow,
}

impl Zone {
    /// The zone of `reference` with lower band in `waking`.
    pub fn new(reference: Reference, waking: ClockWindow) -> Self {
        Zone { reference, waking }
    }

    /// (lower, upper) band at `t_min` [µg/dL]; the lower band is 0 outside the waking window.
    pub fn bounds(&self, t_min: f64) -> (f64, f64) {
        let z = self.at(t_min);
        (z.lower_ug_dl, z.upper_ug_dl)
    }

    /// The reference, the bands and the waking window at `t_min`, each evaluated once.
    pub fn at(&self, t_min: f64) -> ZoneAt {
        let r = self.reference.value(t_min);
        let waking = self.waking.contains(t_min);
        ZoneAt {
            reference_ug_dl: r,
            lower_ug_dl: if waking { ZONE_LOW_FACTOR * r } else { 0.0 },
            upper_ug_dl: ZONE_HIGH_FACTOR * r,
            waking,
        }
    }
}

/// The zone at one time ([`Zone::at`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZoneAt {
    pub reference_ug_dl: f64,
    /// The lower band (0 outside the waking window) and the upper band [µg/dL].
    pub lower_ug_dl: f64,
    pub upper_ug_dl: f64,
    pub waking: bool,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::reference::{HEALTHY_NADIR, HEALTHY_PEAK};

    #[test]
    fn the_healthy_zone_is_debonos_range_at_the_peak_and_near_the_nadir() {
        let z = Zone::new(Reference::healthy(), ClockWindow::WAKING);
        let (lo, hi) = z.bounds(HEALTHY_PEAK.0 + 60.0);
        let r = Reference::healthy().value(HEALTHY_PEAK.0 + 60.0);
        assert!((lo / r - 11.7 / 15.5).abs() < 1e-12 && (hi / r - 20.6 / 15.5).abs() < 1e-12);
        // At the peak itself (08:30, before the waking window) only the upper band holds.
        let (lo, hi) = z.bounds(HEALTHY_PEAK.0);
        assert_eq!(lo, 0.0);
        assert!((hi - 20.6).abs() < 0.02, "{hi}");
        // The nadir's upper band lies inside the published nadir range 1.5–2.5 µg/dL.
        let (lo, hi) = z.bounds(HEALTHY_NADIR.0);
        assert_eq!(lo, 0.0);
        assert!((1.5..=2.5).contains(&hi), "{hi}");
        assert!((ZONE_LOW_FACTOR * HEALTHY_NADIR.1 - 1.5).abs() < 0.2);
    }

    #[test]
    fn windows_parse_contain_and_refuse_by_name() {
        let w = ClockWindow::parse("09:00-20:00").unwrap();
        assert_eq!(w, ClockWindow::WAKING);
        assert!(w.contains(540.0) && w.contains(1199.0) && !w.contains(1200.0));
        assert!(w.contains(1440.0 + 600.0) && !w.contains(1440.0 + 100.0));
        assert_eq!(w.label(), "09:00-20:00");
        assert_eq!(ClockWindow::parse("07:00-24:00").unwrap().end_min, 1440.0);
        for bad in ["20:00-09:00", "09:00", "9-20", "09:00-09:00", "25:00-26:00"] {
            match ClockWindow::parse(bad).unwrap_err() {
                HpaError::InvalidSetting { setting, detail } => {
                    assert_eq!(setting, Setting::Waking);
                    assert!(detail.contains(bad), "{detail}");
                }
                e => panic!("{e}"),
            }
        }
    }
}
