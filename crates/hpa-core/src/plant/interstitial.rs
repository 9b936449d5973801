//! A continuous interstitial cortisol sensor (microdialysis-like): every `sample_min` minutes it
//! reports tissue cortisol, a first-order lag of plasma cortisol (gain 1), with seeded
//! multiplicative noise, seeded dropouts and explicit outage windows.
//!
//! U-RHYTHM samples tissue cortisol every 10 min for 24 h or every 20 min for 72 h (Bhake et
//! al. 2019); its lag and gain behind plasma are not well published, so the defaults of lag,
//! noise and dropouts are assumptions (docs/formulations.md).

use crate::error::{HpaError, Result, num};
use crate::model::circadian::{DAY_MIN, clock_min};
use crate::plant::noise::{GaussianNoise, stream_seed};

/// Default sampling interval [min] (U-RHYTHM's 72-h mode).
pub const DEFAULT_SAMPLE_MIN: f64 = 20.0;
/// Default lag of tissue behind plasma cortisol [min] (assumed, within the 10–20 min usually
/// quoted for microdialysis; not well published).
pub const DEFAULT_LAG_MIN: f64 = 15.0;
/// Default coefficient of variation of the multiplicative noise [-] (assumed).
pub const DEFAULT_NOISE_CV: f64 = 0.10;
/// Default probability that a sample is lost [-] (assumed).
pub const DEFAULT_DROPOUT_P: f64 = 0.05;

/// An interval `[t0_min, t1_min)` without sensor data; `daily` repeats its clock times every
/// day.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outage {
    pub t0_min: f64,
    pub t1_min: f64,
    pub daily: bool,
}

impl Outage {
    /// Whether `t_min` lies in the outage.
    pub fn contains(&self, t_min: f64) -> bool {
        if self.daily {
            let c = clock_min(t_min);
            self.t0_min <= c && c < self.t1_min
        } else {
            self.t0_min <= t_min && t_min < self.t1_min
        }
    }
}

/// How the sensor samples and errs.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorSettings {
    /// Sampling interval [min], a whole number ≥ 1.
    pub sample_min: f64,
    /// Time constant of the tissue lag [min] (0: none).
    pub lag_min: f64,
    /// Coefficient of variation of the multiplicative noise [-].
    pub noise_cv: f64,
    /// Probability that a sample is lost [-].
    pub dropout_p: f64,
    pub outages: Vec<Outage>,
    /// Seed of noise and dropouts.
    pub seed: u64,
}

impl Default for SensorSettings {
    fn default() -> Self {
        SensorSettings {
            sample_min: DEFAULT_SAMPLE_MIN,
            lag_min: DEFAULT_LAG_MIN,
            noise_cv: DEFAULT_NOISE_CV,
            dropout_p: DEFAULT_DROPOUT_P,
            outages: vec![],
            seed: 1,
        }
    }
}

/// Why a sample brought no reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Missing {
    /// A lost sample of a running sensor.
    Dropout,
    /// An outage window: the sensor is off (removed, warming up, out of range).
    Outage,
}

/// One sample: the reading [µg/dL] or why there is none.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SensorSample {
    Reading(f64),
    Missing(Missing),
}

impl SensorSettings {
    /// Check the settings; the error names the setting at fault.
    pub fn check(&self) -> Result<()> {
        let bad = |what: &str, v: f64, want: &str| {
            Err(HpaError::input(
                what,
                format!("{}: expected {want}", num(v)),
            ))
        };
        let s = self.sample_min;
        if !(s.is_finite() && s >= 1.0 && s.fract() == 0.0 && (DAY_MIN % s) == 0.0) {
            return bad(
                "sensor sample interval",
                s,
                "whole minutes that divide a day (10, 20, 30, …)",
            );
        }
        if !(self.lag_min.is_finite() && (0.0..=240.0).contains(&self.lag_min)) {
            return bad("sensor lag", self.lag_min, "minutes from 0 to 240");
        }
        if !(self.noise_cv.is_finite() && (0.0..=1.0).contains(&self.noise_cv)) {
            return bad(
                "sensor noise",
                self.noise_cv,
                "a coefficient of variation from 0 to 1",
            );
        }
        if !(self.dropout_p.is_finite() && (0.0..=1.0).contains(&self.dropout_p)) {
            return bad(
                "sensor dropout",
                self.dropout_p,
                "a probability from 0 to 1",
            );
        }
        for o in &self.outages {
            if !(o.t0_min.is_finite()
                && o.t1_min.is_finite()
                && 0.0 <= o.t0_min
                && o.t0_min < o.t1_min)
            {
                return bad("sensor outage", o.t0_min, "a start >= 0 before its end");
            }
        }
        Ok(())
    }
}

/// The sensor's state: the tissue level and its random streams.
#[derive(Debug, Clone)]
pub struct InterstitialSensor {
    settings: SensorSettings,
    tissue_ug_dl: f64,
    last: Option<(f64, f64)>,
    noise: GaussianNoise,
    dropouts: GaussianNoise,
}

impl InterstitialSensor {
    /// A sensor in equilibrium with plasma cortisol `cortisol_ug_dl` at `t_min`.
    pub fn new(settings: SensorSettings, t_min: f64, cortisol_ug_dl: f64) -> Result<Self> {
        settings.check()?;
        let seed = settings.seed;
        Ok(InterstitialSensor {
            noise: GaussianNoise::new(stream_seed(seed, 0), settings.noise_cv),
            dropouts: GaussianNoise::new(stream_seed(seed, 1), 1.0),
            settings,
            tissue_ug_dl: cortisol_ug_dl,
            last: Some((t_min, cortisol_ug_dl)),
        })
    }

    /// The settings.
    pub fn settings(&self) -> &SensorSettings {
        &self.settings
    }

    /// Tissue cortisol now [µg/dL].
    pub fn tissue_ug_dl(&self) -> f64 {
        self.tissue_ug_dl
    }

    /// Follow plasma to `(t_min, cortisol_ug_dl)`: the lag solved exactly for plasma linear
    /// between the last point and this one.
    pub fn follow(&mut self, t_min: f64, cortisol_ug_dl: f64) {
        if let Some((t0, c0)) = self.last {
            self.tissue_ug_dl = lag_step(
                self.tissue_ug_dl,
                c0,
                cortisol_ug_dl,
                t_min - t0,
                self.settings.lag_min,
            );
        }
        self.last = Some((t_min, cortisol_ug_dl));
    }

    /// The sample at `t_min` (after [`InterstitialSensor::follow`] to it). Noise and dropout are
    /// drawn at every sample, so one seed gives the same errors whatever is lost.
    pub fn sample(&mut self, t_min: f64) -> SensorSample {
        let e = self.noise.sample();
        let lost = self.dropouts.uniform() <= self.settings.dropout_p;
        if self.settings.outages.iter().any(|o| o.contains(t_min)) {
            return SensorSample::Missing(Missing::Outage);
        }
        if lost && self.settings.dropout_p > 0.0 {
            return SensorSample::Missing(Missing::Dropout);
        }
        SensorSample::Reading((self.tissue_ug_dl * (1.0 + e)).max(0.0))
    }
}

/// The lag's level after `dt_min` from `l0`, plasma going linearly from `c0` to `c1`:
/// L(t) = C(t) − s·τ + (L0 − C0 + s·τ)·e^(−t/τ), s the slope.
pub fn lag_step(l0: f64, c0: f64, c1: f64, dt_min: f64, tau_min: f64) -> f64 {
    if tau_min <= 0.0 || dt_min <= 0.0 {
        return if dt_min > 0.0 { c1 } else { l0 };
    }
    let s = (c1 - c0) / dt_min;
    let a = (-dt_min / tau_min).exp();
    c1 - s * tau_min + (l0 - c0 + s * tau_min) * a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lag_follows_a_ramp_tau_behind_and_a_step_to_63_percent_in_tau() {
        // A ramp of 1 µg/dL per min, long after its start: tissue is τ minutes behind.
        let mut l = 0.0;
        for k in 0..600 {
            l = lag_step(l, k as f64, k as f64 + 1.0, 1.0, 15.0);
        }
        assert!((600.0 - l - 15.0).abs() < 1e-6, "{l}");
        let mut s = InterstitialSensor::new(SensorSettings::default(), 0.0, 0.0).unwrap();
        for t in 1..=15 {
            s.follow(f64::from(t), 10.0);
        }
        // A step at t = 0+ (linear over the first minute), then constant.
        let want = 10.0 * (1.0 - (-15.0f64 / 15.0).exp());
        assert!(
            (s.tissue_ug_dl() - want).abs() < 0.4,
            "{}",
            s.tissue_ug_dl()
        );
    }

    #[test]
    fn noise_dropouts_and_outages_are_seeded_and_named() {
        let run = |seed, p| {
            let settings = SensorSettings {
                dropout_p: p,
                seed,
                outages: vec![Outage {
                    t0_min: 0.0,
                    t1_min: 360.0,
                    daily: true,
                }],
                ..SensorSettings::default()
            };
            let mut s = InterstitialSensor::new(settings, 0.0, 10.0).unwrap();
            (0..216)
                .map(|k| s.sample(20.0 * f64::from(k)))
                .collect::<Vec<_>>()
        };
        let a = run(3, 0.2);
        assert_eq!(a, run(3, 0.2));
        assert_ne!(a, run(4, 0.2));
        for (k, x) in a.iter().enumerate() {
            let clock = (20 * k) % 1440;
            if clock < 360 {
                assert_eq!(*x, SensorSample::Missing(Missing::Outage), "{k}");
            }
        }
        let dropped = a
            .iter()
            .filter(|x| **x == SensorSample::Missing(Missing::Dropout))
            .count();
        assert!((15..45).contains(&dropped), "{dropped}");
        let readings: Vec<f64> = run(3, 0.0)
            .iter()
            .filter_map(|x| match x {
                SensorSample::Reading(v) => Some(*v),
                _ => None,
            })
            .collect();
        let m = readings.iter().sum::<f64>() / readings.len() as f64;
        let sd =
            (readings.iter().map(|v| (v - m).powi(2)).sum::<f64>() / readings.len() as f64).sqrt();
        assert!(
            (m - 10.0).abs() < 0.3 && (sd - 1.0).abs() < 0.25,
            "{m} {sd}"
        );
    }

    #[test]
    fn bad_settings_are_refused_by_name() {
        for (s, needle) in [
            (
                SensorSettings {
                    sample_min: 0.5,
                    ..SensorSettings::default()
                },
                "interval",
            ),
            (
                SensorSettings {
                    noise_cv: -0.1,
                    ..SensorSettings::default()
                },
                "noise",
            ),
            (
                SensorSettings {
                    dropout_p: f64::NAN,
                    ..SensorSettings::default()
                },
                "dropout",
            ),
        ] {
            let e = s.check().unwrap_err().to_string();
            assert!(e.contains(needle), "{e}");
        }
    }
}
