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

use std::cell::RefCell;
use std::sync::Arc;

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
        ZoneAt::around(self.reference.value(t_min), self.waking.contains(t_min))
    }

    /// This zone with [`MinuteZone`]'s table. The last zone's table is kept per thread: a
    /// trial's runs share one zone.
    pub fn minutes(&self) -> MinuteZone<'_> {
        thread_local! {
            static LAST: RefCell<Option<(Zone, DayTable)>> =
                const { RefCell::new(None) };
        }
        let day = match self.reference {
            Reference::Sin => None,
            Reference::Constant(_) | Reference::Table(_) => {
                Some(LAST.with_borrow_mut(|last| match last {
                    Some((z, day)) if z == self => day.clone(),
                    _ => {
                        let day: DayTable =
                            (0..DAY_MIN as u32).map(|m| self.at(f64::from(m))).collect();
                        *last = Some((self.clone(), day.clone()));
                        day
                    }
                }))
            }
        };
        MinuteZone {
            zone: self,
            day,
            next_min: f64::NAN,
            next_row: 0,
        }
    }
}

/// The zone at minutes 0–1439 of a day.
type DayTable = Arc<[ZoneAt]>;

/// Whole minutes below which [`MinuteZone`] reads its table (2^40 min, two million years): there
/// `clock_min` of a whole minute is its rest of 1440 exactly.
const TABLE_BELOW_MIN: i64 = 1 << 40;

/// [`Zone::at`] read from a table of one day's whole minutes, for the passes over minute
/// records (every run's metrics): at a whole minute t ≥ 0 the table and constant references and
/// the waking window read only `clock_min(t)`, exactly t mod 1440, so minute m of any day has
/// the zone of minute m — bit for bit. Other times, and the sinusoidal reference (whose cosine
/// reads t itself), evaluate [`Zone::at`]. It remembers the minute after the last one read, so
/// that a pass over consecutive minutes finds each in the table without a division.
pub struct MinuteZone<'a> {
    zone: &'a Zone,
    day: Option<DayTable>,
    /// The minute after the last one read from the table (NaN before) and its row.
    next_min: f64,
    next_row: usize,
}

impl MinuteZone<'_> {
    /// The zone at `t_min`, as [`Zone::at`].
    #[inline]
    pub fn at(&mut self, t_min: f64) -> ZoneAt {
        let Some(day) = &self.day else {
            return self.zone.at(t_min);
        };
        let row = if t_min == self.next_min {
            self.next_row
        } else {
            // The whole-number test by a round trip through an integer: `fract` would call
            // the library's `trunc` on the baseline x86-64 target.
            let m = t_min as i64;
            if !(m as f64 == t_min && (0..TABLE_BELOW_MIN).contains(&m)) {
                return self.zone.at(t_min);
            }
            (m % DAY_MIN as i64) as usize
        };
        self.next_min = t_min + 1.0;
        self.next_row = if row + 1 == day.len() { 0 } else { row + 1 };
        day[row]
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

impl ZoneAt {
    /// The zone around reference `r` [µg/dL], in or out of the waking window.
    #[inline]
    fn around(r: f64, waking: bool) -> Self {
        ZoneAt {
            reference_ug_dl: r,
            lower_ug_dl: if waking { ZONE_LOW_FACTOR * r } else { 0.0 },
            upper_ug_dl: ZONE_HIGH_FACTOR * r,
            waking,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::reference::{HEALTHY_NADIR, HEALTHY_PEAK};

    #[test]
    fn the_minute_table_is_the_zone_bit_for_bit() {
        // Every whole minute of nine days in turn, times between minutes, before 0 and far out,
        // then back in time; the table, constant and sinusoidal references; a window that ends
        // at midnight.
        let table = Reference::table(vec![(0.0, 2.0), (450.0, 16.0), (1000.0, 7.5)]).unwrap();
        let windows = [
            ClockWindow::WAKING,
            ClockWindow::new(300.0, DAY_MIN).unwrap(),
        ];
        let mut times: Vec<f64> = (0..9 * 1440).map(f64::from).collect();
        times.extend([
            -1.0,
            -0.0,
            -1439.5,
            0.25,
            539.999,
            1199.5,
            4.4e6 + 0.5,
            1e13,
            2e15,
            1439.0,
            1440.0,
            1441.0,
            700.0,
            701.0,
            700.0,
        ]);
        for reference in [
            table,
            Reference::healthy(),
            Reference::constant(10.0).unwrap(),
        ] {
            for waking in windows {
                let zone = Zone::new(reference.clone(), waking);
                let mut minutes = zone.minutes();
                assert!(minutes.day.is_some());
                for &t in &times {
                    assert_eq!(minutes.at(t), zone.at(t), "{t} min");
                }
            }
        }
        let sin = Zone::new(Reference::Sin, ClockWindow::WAKING);
        assert!(sin.minutes().day.is_none());
        assert_eq!(sin.minutes().at(1441.0), sin.at(1441.0));
    }

    #[test]
    fn the_minute_table_follows_a_new_zone_on_the_same_thread() {
        // The kept table belongs to the last zone asked for: a second zone gets its own.
        let a = Zone::new(Reference::constant(10.0).unwrap(), ClockWindow::WAKING);
        let b = Zone::new(Reference::constant(4.0).unwrap(), ClockWindow::WAKING);
        assert_eq!(a.minutes().at(600.0).reference_ug_dl, 10.0);
        assert_eq!(b.minutes().at(600.0).reference_ug_dl, 4.0);
        assert_eq!(a.minutes().at(2040.0).reference_ug_dl, 10.0);
    }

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
