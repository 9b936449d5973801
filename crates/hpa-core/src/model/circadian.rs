//! The circadian drive C(t) of the seed's eq. 4 (Table 1, from Bangsgaard & Ottesen 2017):
//!
//! C(t) = Nc · ( tm^k / (tm^k + alpha1^k) · (T - tm)^l / ((T - tm)^l + beta^l) + epsilon ),
//! tm = (t - delta) mod T, T = 1440 min.
//!
//! The product of the rising and the falling Hill function lies in [0, 1), so C(t) lies in
//! [Nc·epsilon, Nc·(1 + epsilon)). It is periodic with period T for any t (also negative).

use crate::model::hill_ratio;
use crate::params::{Domain, MAX_HILL_EXPONENT, param_struct};

/// Length of the day [min].
pub const DAY_MIN: f64 = 1440.0;

/// The time of day [min, in [0, 1440)] of `t_min` [min from 00:00 of day 1, also negative]:
/// `t_min.rem_euclid(1440)`, computed by a floor instead of libm's software `fmod` (a tenth of
/// a fit's time when the integrator's right-hand side called it), with the same value while
/// 1440·⌊t/1440⌋ is exact (|t| below about 2.9e17 min): the rest t − 1440·n is exact
/// (Sterbenz). Below that bound t/1440 never rounds up to the next whole day (an ulp of t over
/// 1440 is more than half an ulp of the quotient); the branch for a negative rest, which adds
/// the day back exactly, guards larger times. A remainder that rounds to 1440 itself (a tiny
/// negative t) is 0; a non-finite t gives NaN. A test checks it against `rem_euclid` on
/// 600,000 times a few doubles from midnights and from 00:01, up to 1e12 min.
pub fn clock_min(t_min: f64) -> f64 {
    let c = t_min - DAY_MIN * floor(t_min / DAY_MIN);
    if c < 0.0 {
        c + DAY_MIN
    } else if c >= DAY_MIN {
        0.0
    } else {
        c
    }
}

/// `t_min − start_min` where it lies in [0, 1440): then [`clock_min`] of `t_min` bit for bit
/// when `start_min` is a whole number of days, being the same expression as the clock's rest
/// with the same whole days (Sterbenz makes it exact wherever the clock's is).
fn rest_in_day(t_min: f64, start_min: f64) -> Option<f64> {
    Some(t_min - start_min).filter(|c| (0.0..DAY_MIN).contains(c))
}

param_struct! {
    /// Parameters of the circadian drive (seed Table 1).
    pub struct Circadian {
        delta: "min", Domain::Finite, "time shift of the circadian drive";
        alpha1: "min", Domain::Positive, "half-saturation time of the rising Hill function";
        beta: "min", Domain::Positive, "half-saturation time (from the end of the day) of the falling Hill function";
        k: "-", Domain::LeftOpen(0.0, MAX_HILL_EXPONENT), "steepness of the rising Hill function";
        l: "-", Domain::LeftOpen(0.0, MAX_HILL_EXPONENT), "steepness of the falling Hill function";
        epsilon: "-", Domain::NonNegative, "floor of the drive";
        Nc: "-", Domain::Positive, "normalization constant";
    }
}

impl Default for Circadian {
    /// The seed's Table 1.
    fn default() -> Self {
        Circadian {
            delta: 83.8,
            alpha1: 300.0,
            beta: 950.0,
            k: 5.0,
            l: 6.0,
            epsilon: 0.01,
            Nc: 0.5217,
        }
    }
}

/// ⌊q⌋ by the processor's truncating conversion (`f64::floor` is a library call on the
/// baseline x86-64 target, without SSE4.1); from 2^52 on every double is whole, and NaN and
/// ±∞ stay as they are.
fn floor(q: f64) -> f64 {
    if q.is_nan() || q.abs() >= 4_503_599_627_370_496.0 {
        return q;
    }
    let t = q as i64 as f64;
    if t > q { t - 1.0 } else { t }
}

impl Circadian {
    /// The shifted time of day tm = (t - delta) mod T in [0, T) [min].
    pub fn shifted_time_min(&self, t_min: f64) -> f64 {
        clock_min(t_min - self.delta)
    }

    /// C as a function of the shifted time tm in [0, T] [dimensionless].
    pub fn of_shifted(&self, tm: f64) -> f64 {
        // rise · fall = 1/(1 + r_rise) · 1/(1 + r_fall), with one division.
        let r_rise = hill_ratio(tm, self.alpha1, self.k);
        let r_fall = hill_ratio(DAY_MIN - tm, self.beta, self.l);
        self.Nc * (1.0 / ((1.0 + r_rise) * (1.0 + r_fall)) + self.epsilon)
    }

    /// C(t) at absolute time `t_min` (minutes from 00:00 of day 1), seed eq. 4.
    pub fn value(&self, t_min: f64) -> f64 {
        self.of_shifted(self.shifted_time_min(t_min))
    }

    /// The start [min] of the drive's day (in shifted time t − delta) that holds `t_min`: the
    /// `start` of [`Self::value_from`] for an integration that starts at `t_min`.
    pub fn day_start(&self, t_min: f64) -> f64 {
        DAY_MIN * floor((t_min - self.delta) / DAY_MIN)
    }

    /// [`Self::value`] bit for bit, for `t_min` in the drive's day that begins at `start_min`
    /// ([`Self::day_start`]) or in the day after, without the clock's division
    /// ([`rest_in_day`]); other times take the clock. An integration of at most a day
    /// evaluates the drive this way, without a division at every right-hand side.
    pub fn value_from(&self, start_min: f64, t_min: f64) -> f64 {
        let shifted = t_min - self.delta;
        let tm = rest_in_day(shifted, start_min)
            .or_else(|| rest_in_day(shifted, start_min + DAY_MIN))
            .unwrap_or_else(|| clock_min(shifted));
        self.of_shifted(tm)
    }

    /// The daily mean (1/T) ∫_0^T C(t) dt, by composite 8-point Gauss–Legendre quadrature over
    /// 144 ten-minute panels in tm (C is smooth on [0, T]; the error is below 1e-14). The last
    /// drive's mean is kept per thread: every design of a patient asks for it again, and a
    /// population shares one drive.
    pub fn daily_mean(&self) -> f64 {
        thread_local! {
            static LAST: std::cell::RefCell<Option<(Circadian, f64)>> =
                const { std::cell::RefCell::new(None) };
        }
        LAST.with_borrow_mut(|last| match last {
            Some((c, mean)) if c == self => *mean,
            _ => {
                let mean = self.quadrature_mean();
                *last = Some((self.clone(), mean));
                mean
            }
        })
    }

    fn quadrature_mean(&self) -> f64 {
        const PANELS: usize = 144;
        let h = DAY_MIN / PANELS as f64;
        let mut sum = 0.0;
        for p in 0..PANELS {
            let mid = (p as f64 + 0.5) * h;
            for (x, w) in GL8_NODES.iter().zip(GL8_WEIGHTS.iter()) {
                sum += w * self.of_shifted(mid + 0.5 * h * x);
            }
        }
        sum * 0.5 * h / DAY_MIN
    }
}

/// Nodes of the 8-point Gauss–Legendre rule on [-1, 1].
const GL8_NODES: [f64; 8] = [
    -0.960_289_856_497_536_3,
    -0.796_666_477_413_626_7,
    -0.525_532_409_916_329,
    -0.183_434_642_495_649_8,
    0.183_434_642_495_649_8,
    0.525_532_409_916_329,
    0.796_666_477_413_626_7,
    0.960_289_856_497_536_3,
];
/// Weights of the 8-point Gauss–Legendre rule on [-1, 1].
const GL8_WEIGHTS: [f64; 8] = [
    0.101_228_536_290_376_3,
    0.222_381_034_453_374_5,
    0.313_706_645_877_887_3,
    0.362_683_783_378_362,
    0.362_683_783_378_362,
    0.313_706_645_877_887_3,
    0.222_381_034_453_374_5,
    0.101_228_536_290_376_3,
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_is_the_euclidean_remainder_exactly() {
        let mut ts = vec![
            0.0, -0.0, 1e-300, -1e-300, -1e-20, 1440.0, -1440.0, 1e7, -1e7, 1e17, -1e17,
        ];
        for k in [-3i32, -1, 0, 1, 2, 7, 365, 100_000] {
            let day = 1440.0 * f64::from(k);
            for c in [0.0, 1e-9, 0.5, 480.0, 719.999_999, 1439.5] {
                ts.extend([day + c, day - c]);
            }
            // The doubles next to each midnight.
            ts.extend([
                f64::from_bits(day.to_bits().wrapping_add(1)),
                f64::from_bits(day.to_bits().wrapping_sub(1)),
            ]);
        }
        for t in ts.into_iter().filter(|t: &f64| t.is_finite()) {
            let r = t.rem_euclid(DAY_MIN);
            let expected = if r >= DAY_MIN { 0.0 } else { r };
            assert_eq!(clock_min(t), expected, "t = {t:e}");
            let q = t / DAY_MIN;
            assert_eq!(floor(q), q.floor(), "q = {q:e}");
            assert!((0.0..DAY_MIN).contains(&clock_min(t)), "t = {t:e}");
        }
        // Times a few doubles and a few hundred doubles from a midnight and from the 00:01
        // after it, for days up to 1e12 / 1440 (a simple LCG picks the day).
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        for _ in 0..50_000 {
            seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            let day = 1440.0
                * ((seed >> 24) % 700_000_000) as f64
                * if seed & 1 == 0 { 1.0 } else { -1.0 };
            for steps in [-300i64, -3, -1, 1, 2, 300] {
                for base in [day, day + 1.0] {
                    let t = f64::from_bits((base.to_bits() as i64 + steps) as u64);
                    if !t.is_finite() {
                        continue;
                    }
                    let r = t.rem_euclid(DAY_MIN);
                    let expected = if r >= DAY_MIN { 0.0 } else { r };
                    assert_eq!(clock_min(t), expected, "t = {t:e}");
                }
            }
        }
        for q in [1e16, -1e16, 1e300, -1e300, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(floor(q), q.floor(), "q = {q:e}");
        }
        for t in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert!(clock_min(t).is_nan(), "t = {t}");
        }
    }

    #[test]
    fn the_drive_from_its_day_start_is_the_drive_bit_for_bit() {
        // Integrations starting anywhere (near midnights and the shifted day's start, negative
        // and far times), evaluated over the day and a half after their start and just before
        // it, against the clock's value.
        let c = Circadian::default();
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut starts = vec![
            0.0,
            c.delta,
            -c.delta,
            1440.0,
            1440.0 + c.delta,
            8640.0,
            1e9,
        ];
        for _ in 0..2000 {
            starts.push((next() - 0.2) * 20.0 * DAY_MIN);
        }
        for t0 in starts {
            let start = c.day_start(t0);
            let mut ts = vec![t0, start + c.delta, start + c.delta + DAY_MIN];
            ts.extend((0..200).map(|_| t0 - 5.0 + next() * 2200.0));
            for t in ts {
                for t in [
                    t,
                    f64::from_bits(t.to_bits() + 1),
                    f64::from_bits(t.to_bits() - 1),
                ] {
                    let (a, b) = (c.value_from(start, t), c.value(t));
                    assert_eq!(a.to_bits(), b.to_bits(), "t0 {t0}, t {t}: {a} vs {b}");
                }
            }
        }
    }

    #[test]
    fn period_holds_for_negative_and_far_times() {
        let c = Circadian::default();
        for &t in &[0.0, 83.8, 500.0, 1000.0, 1439.9] {
            for d in [-3.0, -1.0, 1.0, 5.0, 100.0] {
                let a = c.value(t);
                let b = c.value(t + d * DAY_MIN);
                assert!((a - b).abs() < 1e-12, "t={t} d={d}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn bounds_hold_on_a_fine_grid() {
        let c = Circadian::default();
        let lo = c.Nc * c.epsilon;
        let hi = c.Nc * (1.0 + c.epsilon);
        for i in 0..=14_400 {
            let v = c.value(i as f64 * 0.1 - 1440.0);
            assert!(v >= lo - 1e-15 && v < hi, "C out of bounds: {v}");
        }
        // At tm = 0 the drive is at its floor.
        assert!((c.value(c.delta) - lo).abs() < 1e-15);
    }

    #[test]
    fn hand_computed_value_at_noon() {
        // tm = 720 - 83.8 = 636.2; rise = 1/(1+(300/636.2)^5), fall = 1/(1+(950/803.8)^6).
        let c = Circadian::default();
        let rise = 1.0 / (1.0 + (300.0f64 / 636.2).powi(5));
        let fall = 1.0 / (1.0 + (950.0f64 / 803.8).powi(6));
        let expected = 0.5217 * (rise * fall + 0.01);
        assert!((c.value(720.0) - expected).abs() < 1e-14);
    }

    #[test]
    fn peak_is_where_the_derivative_vanishes() {
        // Locate the maximum by golden-section search on the analytic form, then check that a
        // central finite-difference derivative vanishes there and that it is the global maximum
        // on a 0.01-min grid.
        let c = Circadian::default();
        let (mut a, mut b) = (0.0, DAY_MIN);
        let g = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..200 {
            let x1 = b - g * (b - a);
            let x2 = a + g * (b - a);
            if c.value(x1) < c.value(x2) {
                a = x1
            } else {
                b = x2
            }
        }
        let t_peak = 0.5 * (a + b);
        let h = 1e-3;
        let deriv = (c.value(t_peak + h) - c.value(t_peak - h)) / (2.0 * h);
        assert!(deriv.abs() < 1e-9, "derivative at the peak {deriv}");
        let grid_max = (0..144_000)
            .map(|i| c.value(i as f64 * 0.01))
            .fold(f64::MIN, f64::max);
        assert!(grid_max <= c.value(t_peak) + 1e-12);
        // The drive peaks in the morning-to-midday window (Bangsgaard's C).
        assert!(
            t_peak > 6.0 * 60.0 && t_peak < 13.0 * 60.0,
            "peak at {t_peak} min"
        );
    }

    #[test]
    fn daily_mean_agrees_with_a_fine_trapezoid_rule() {
        // For a smooth periodic function the trapezoid rule converges fast: an independent method.
        let c = Circadian::default();
        let n = 200_000;
        let h = DAY_MIN / n as f64;
        let trap: f64 = (0..n).map(|i| c.value(i as f64 * h)).sum::<f64>() * h / DAY_MIN;
        assert!(
            (c.daily_mean() - trap).abs() < 1e-12,
            "{} vs {}",
            c.daily_mean(),
            trap
        );
    }

    #[test]
    fn a_kept_mean_is_the_quadrature_of_the_drive_asked_for() {
        // Every parameter changed in turn, back and forth: the kept mean never serves another
        // drive.
        let base = Circadian::default();
        let changed = |k: usize| {
            let mut c = base.clone();
            match k {
                0 => c.delta += 30.0,
                1 => c.alpha1 *= 1.1,
                2 => c.beta *= 0.9,
                3 => c.k = 4.0,
                4 => c.l = 7.0,
                5 => c.epsilon = 0.02,
                _ => c.Nc *= 1.5,
            }
            c
        };
        for k in 0..7 {
            for c in [base.clone(), changed(k), changed(k), base.clone()] {
                assert_eq!(
                    c.daily_mean().to_bits(),
                    c.quadrature_mean().to_bits(),
                    "parameter {k}"
                );
            }
            // A shift leaves the mean of a periodic drive as it is (to rounding).
            if k > 0 {
                assert_ne!(changed(k).daily_mean(), base.daily_mean(), "parameter {k}");
            }
        }
    }
}
