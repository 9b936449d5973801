//! The statistics of a trial, on per-patient values in patient order: percentiles, the paired
//! comparison of two policies (mean difference, a seeded bias-corrected and accelerated (BCa)
//! bootstrap 95 % interval resampling patients, shares of patients lower / tied / higher) and
//! tertile cut points.
//!
//! Everything depends on the values and the seed alone, not on threads or shards, so a merge
//! recomputes the same numbers bit for bit.

use hpa_core::plant::noise::{SplitMix64, stream_seed};
use rayon::prelude::*;

/// Mean and 5th, 50th, 95th percentiles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stats {
    pub mean: f64,
    pub p05: f64,
    pub p50: f64,
    pub p95: f64,
}

/// Percentile `q` in [0, 1] of sorted values, linear between order statistics (R's type 7).
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        1 => sorted[0],
        n => {
            let h = q * (n - 1) as f64;
            let (lo, frac) = (h.floor() as usize, h - h.floor());
            let hi = (lo + 1).min(n - 1);
            sorted[lo] + frac * (sorted[hi] - sorted[lo])
        }
    }
}

/// The mean, summed in the given order.
pub fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
}

/// Statistics of values in patient order; `None` for no values.
pub fn stats(values: &[f64]) -> Option<Stats> {
    if values.is_empty() {
        return None;
    }
    let mut s = values.to_vec();
    s.sort_by(f64::total_cmp);
    Some(Stats {
        mean: mean(values),
        p05: percentile(&s, 0.05),
        p50: percentile(&s, 0.5),
        p95: percentile(&s, 0.95),
    })
}

/// Bootstrap resamples per interval.
pub const RESAMPLES: usize = 2000;
/// Coverage of the intervals.
pub const CONFIDENCE: f64 = 0.95;

/// The standard normal distribution function Φ, by the complementary error function of
/// Numerical Recipes (Chebyshev fit, relative error below 1.2e-7).
pub fn normal_cdf(x: f64) -> f64 {
    let z = x.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = [
        -1.265_512_23,
        1.000_023_68,
        0.374_091_96,
        0.096_784_18,
        -0.186_288_06,
        0.278_868_07,
        -1.135_203_98,
        1.488_515_87,
        -0.822_152_23,
        0.170_872_77,
    ]
    .iter()
    .rev()
    .fold(0.0, |acc, c| acc * t + c);
    let erfc = t * (-z * z + poly).exp();
    if x >= 0.0 {
        1.0 - 0.5 * erfc
    } else {
        0.5 * erfc
    }
}

/// The standard normal quantile Φ⁻¹(p), 0 < p < 1, by Acklam's rational approximation
/// (relative error below 1.2e-9).
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let horner = |c: &[f64], x: f64| c.iter().fold(0.0, |acc, k| acc * x + k);
    let tail = |q: f64| {
        let r = (-2.0 * q.ln()).sqrt();
        horner(&C, r) / (horner(&D, r) * r + 1.0)
    };
    if p < 0.024_25 {
        tail(p)
    } else if p > 1.0 - 0.024_25 {
        -tail(1.0 - p)
    } else {
        let q = p - 0.5;
        let r = q * q;
        horner(&A, r) * q / (horner(&B, r) * r + 1.0)
    }
}

/// The BCa interval (Efron 1987) of a mean `estimate` of `values` from its sorted bootstrap
/// replicates: the percentiles at Φ(z₀ + (z₀ + z)/(1 − a(z₀ + z))) for z = ±1.96, with the bias
/// correction z₀ = Φ⁻¹(share of replicates below the estimate, ties counted half) and the
/// acceleration a of the jackknife, which for a mean is Σd³ / (6 (Σd²)^{3/2}), d = x − mean.
fn bca(sorted: &[f64], estimate: f64, values: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let b = sorted.len() as f64;
    let below = sorted.iter().filter(|x| **x < estimate).count() as f64;
    let ties = sorted.iter().filter(|x| **x == estimate).count() as f64;
    let share = ((below + 0.5 * ties) / b).clamp(0.5 / b, 1.0 - 0.5 / b);
    let z0 = normal_quantile(share);
    let (s2, s3) = values
        .map(|x| x - estimate)
        .fold((0.0, 0.0), |(s2, s3), d| (s2 + d * d, s3 + d * d * d));
    let a = if s2 > 0.0 {
        s3 / (6.0 * s2.powf(1.5))
    } else {
        0.0
    };
    let level = |z: f64| {
        let w = z0 + z;
        normal_cdf(z0 + w / (1.0 - a * w))
    };
    let z = normal_quantile(1.0 - (1.0 - CONFIDENCE) / 2.0);
    (percentile(sorted, level(-z)), percentile(sorted, level(z)))
}

/// BCa bootstrap [`CONFIDENCE`] intervals of the means of `K` paired columns: each of
/// [`RESAMPLES`] resamples draws `n` patients with replacement (SplitMix64, stream r of `seed`)
/// and takes every column's mean over the same patients; the interval is [`bca`] of those
/// means. `None` for fewer than 2 patients.
pub fn bootstrap_means<const K: usize>(rows: &[[f64; K]], seed: u64) -> [Option<(f64, f64)>; K] {
    let n = rows.len();
    if n < 2 {
        return [None; K];
    }
    // The resamples on the worker threads, each from its own stream: the same means in the
    // same order for any number of threads.
    let resampled: Vec<[f64; K]> = (0..RESAMPLES)
        .into_par_iter()
        .map(|r| {
            let mut rng = SplitMix64::new(stream_seed(seed, r as u64));
            let mut sums = [0.0; K];
            for _ in 0..n {
                let row = &rows[rng.below(n as u64) as usize];
                for (s, x) in sums.iter_mut().zip(row) {
                    *s += x;
                }
            }
            sums.map(|s| s / n as f64)
        })
        .collect();
    let means: Vec<Vec<f64>> = (0..K)
        .map(|k| resampled.iter().map(|m| m[k]).collect())
        .collect();
    let mut out = [None; K];
    for (k, (o, mut m)) in out.iter_mut().zip(means).enumerate() {
        m.sort_by(f64::total_cmp);
        let column = rows.iter().map(move |r| r[k]);
        let estimate = column.clone().sum::<f64>() / n as f64;
        *o = Some(bca(&m, estimate, column));
    }
    out
}

/// Shares of patients whose difference is below −margin, within ±margin (a tie) and above.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shares {
    pub lower: f64,
    pub tie: f64,
    pub higher: f64,
}

/// The [`Shares`] of differences; a tie is |d| < `margin`.
pub fn shares(diffs: impl ExactSizeIterator<Item = f64>, margin: f64) -> Shares {
    let n = diffs.len().max(1) as f64;
    let (mut lower, mut tie, mut higher) = (0usize, 0usize, 0usize);
    for d in diffs {
        if d.abs() < margin {
            tie += 1;
        } else if d < 0.0 {
            lower += 1;
        } else {
            higher += 1;
        }
    }
    Shares {
        lower: lower as f64 / n,
        tie: tie as f64 / n,
        higher: higher as f64 / n,
    }
}

/// One metric of a paired comparison: policy − baseline over the patients both ran.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Difference {
    pub mean: f64,
    /// The BCa bootstrap interval of the mean ([`bootstrap_means`]).
    pub ci95: Option<(f64, f64)>,
    pub shares: Shares,
}

/// The paired differences `rows` (one row per patient, one column per metric) summarised: the
/// mean, its bootstrap interval (seeded by `seed`) and the shares with the columns' tie margins.
pub fn differences<const K: usize>(
    rows: &[[f64; K]],
    margins: &[f64; K],
    seed: u64,
) -> Option<[Difference; K]> {
    if rows.is_empty() {
        return None;
    }
    let ci = bootstrap_means(rows, seed);
    Some(std::array::from_fn(|k| {
        let column = || rows.iter().map(|r| r[k]);
        Difference {
            mean: column().sum::<f64>() / rows.len() as f64,
            ci95: ci[k],
            shares: shares(column(), margins[k]),
        }
    }))
}

/// The tertile of each value: 0 up to the 1/3 percentile, 1 up to the 2/3 percentile, 2 above
/// (percentiles of the values themselves, [`percentile`]); `None` where a value is missing
/// (NaN). Returns the groups and the cut points.
pub fn tertiles(values: &[f64]) -> (Vec<Option<u8>>, Option<(f64, f64)>) {
    let mut s: Vec<f64> = values.iter().copied().filter(|v| !v.is_nan()).collect();
    if s.is_empty() {
        return (vec![None; values.len()], None);
    }
    s.sort_by(f64::total_cmp);
    let (a, b) = (percentile(&s, 1.0 / 3.0), percentile(&s, 2.0 / 3.0));
    let group = values
        .iter()
        .map(|&v| match v {
            v if v.is_nan() => None,
            v if v <= a => Some(0),
            v if v <= b => Some(1),
            _ => Some(2),
        })
        .collect();
    (group, Some((a, b)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use hpa_core::plant::noise::GaussianNoise;

    /// Reference values of Φ from Python's math.erfc (an independent implementation).
    #[test]
    fn the_normal_distribution_and_quantile_match_reference_values() {
        for (x, p) in [
            (-3.0, 0.001_349_898_031_630_095_7),
            (-1.959_963_984_540_054, 0.025),
            (0.0, 0.5),
            (0.5, 0.691_462_461_274_013_1),
            (1.959_963_984_540_054, 0.975),
            (2.5, 0.993_790_334_674_223_8),
        ] {
            assert!(
                (normal_cdf(x) - p).abs() < 1.2e-7 * p.max(1.0 - p),
                "Φ({x})"
            );
            if p > 0.0 && p < 1.0 {
                assert!(
                    (normal_quantile(p) - x).abs() < 1e-8 * (1.0 + x.abs()),
                    "Φ⁻¹({p})"
                );
            }
        }
        for i in 1..1000 {
            let p = f64::from(i) / 1000.0;
            assert!((normal_cdf(normal_quantile(p)) - p).abs() < 2e-7, "{p}");
        }
    }

    #[test]
    fn percentiles_match_hand_values() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(percentile(&v, 0.5), 3.0);
        assert_eq!(percentile(&v, 0.05), 1.2);
        assert_eq!(percentile(&v, 0.95), 4.8);
        let s = stats(&[5.0, 1.0, 3.0, 2.0, 4.0]).unwrap();
        assert_eq!((s.mean, s.p50), (3.0, 3.0));
        assert!(stats(&[]).is_none());
    }

    /// The bootstrap interval of a mean of n normal values is, for large n, the normal-theory
    /// interval mean ± 1.96 s/√n (an independent formula); within the resampling error.
    #[test]
    fn the_bootstrap_interval_matches_the_normal_interval_for_a_large_sample() {
        let mut g = GaussianNoise::new(11, 2.0);
        let rows: Vec<[f64; 2]> = (0..5000).map(|_| [g.sample() + 1.0, 3.0]).collect();
        let n = rows.len() as f64;
        let m = rows.iter().map(|r| r[0]).sum::<f64>() / n;
        let sd = (rows.iter().map(|r| (r[0] - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        let half = 1.959_964 * sd / n.sqrt();
        let [ci, constant] = bootstrap_means(&rows, 3);
        let (lo, hi) = ci.unwrap();
        // Resampling error of a 2.5 % quantile from 2000 resamples: about 4 % of the half-width.
        assert!((lo - (m - half)).abs() < 0.1 * half, "{lo} vs {}", m - half);
        assert!((hi - (m + half)).abs() < 0.1 * half, "{hi} vs {}", m + half);
        // A column without spread has a zero-width interval at its value.
        assert_eq!(constant, Some((3.0, 3.0)));
        // The same seed gives the same interval; another seed another one.
        assert_eq!(bootstrap_means(&rows, 3)[0], ci);
        assert_ne!(bootstrap_means(&rows, 4)[0], ci);
        assert_eq!(bootstrap_means(&rows[..1], 3), [None, None]);
    }

    /// Coverage of the intervals over `reps` samples of 100 zero-inflated, skewed differences
    /// like a trial's (most patients tied, the others spread): d = 0 with probability 0.55,
    /// else exp(σ·z) − 1.3 with z ~ N(0, 1); the true mean is 0.45 (e^{σ²/2} − 1.3).
    fn zero_inflated_coverage(sigma: f64, reps: u64) -> f64 {
        let truth = 0.45 * ((sigma * sigma / 2.0).exp() - 1.3);
        let mut covered = 0;
        for rep in 0..reps {
            let mut g = GaussianNoise::new(stream_seed(99, rep), 1.0);
            let mut u = SplitMix64::new(stream_seed(98, rep));
            let rows: Vec<[f64; 1]> = (0..100)
                .map(|_| {
                    let z = g.sample();
                    if u.below(100) < 55 {
                        [0.0]
                    } else {
                        [(sigma * z).exp() - 1.3]
                    }
                })
                .collect();
            let (lo, hi) = bootstrap_means(&rows, rep)[0].unwrap();
            covered += usize::from(lo <= truth && truth <= hi);
        }
        covered as f64 / reps as f64
    }

    /// Moderately skewed differences (skewness of the spread part 1.8): measured 0.925, a
    /// little short of 95 % as bootstrap intervals of a skewed mean are at n = 100 (400
    /// samples: ±1.3 %).
    #[test]
    fn the_interval_covers_a_known_mean_of_zero_inflated_differences() {
        let coverage = zero_inflated_coverage(0.5, 400);
        assert!((0.90..=0.98).contains(&coverage), "coverage {coverage}");
    }

    /// Heavily skewed differences (skewness 6.2, a log-normal with σ = 1, among 45 of 100
    /// patients): every bootstrap interval of a mean falls short here; measured 0.89–0.90 with
    /// this BCa interval and with the plain percentile one (and 0.89–0.90 by an independent
    /// Python implementation of both), as docs/trial.md says.
    #[test]
    fn heavily_skewed_differences_are_covered_in_about_89_percent() {
        let coverage = zero_inflated_coverage(1.0, 400);
        assert!((0.85..=0.93).contains(&coverage), "coverage {coverage}");
    }

    #[test]
    fn shares_count_ties_within_the_margin() {
        let s = shares([-1.0, -0.004, 0.0, 0.004, 0.2].into_iter(), 0.005);
        assert_eq!((s.lower, s.tie, s.higher), (0.2, 0.6, 0.2));
        let d = differences(&[[1.0], [3.0]], &[0.1], 1).unwrap();
        assert_eq!(d[0].mean, 2.0);
        assert_eq!(d[0].shares.higher, 1.0);
    }

    #[test]
    fn tertiles_split_at_the_thirds() {
        let v: Vec<f64> = (1..=9).map(f64::from).chain([f64::NAN]).collect();
        let (g, cuts) = tertiles(&v);
        let (a, b) = cuts.unwrap();
        assert!((a - 11.0 / 3.0).abs() < 1e-12 && (b - 19.0 / 3.0).abs() < 1e-12);
        let count = |k| g.iter().filter(|x| **x == Some(k)).count();
        assert_eq!((count(0), count(1), count(2)), (3, 3, 3));
        assert_eq!(g[9], None);
    }
}
