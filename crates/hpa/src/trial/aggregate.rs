//! What the summary, report and figures need from the patients, accumulated in patient order:
//! the four summary metrics per policy (for exact percentiles: 32 bytes per patient and policy),
//! violation and failure counts, and a histogram of last-day cortisol per clock time (fixed
//! size, so shards add up exactly).

use hpa_core::model::circadian::DAY_MIN;

/// Clock times of the last-day profile: every 20 min from 00:00 to 24:00 [min].
pub fn profile_clocks() -> Vec<f64> {
    (0..=72).map(|i| f64::from(i) * DAY_MIN / 72.0).collect()
}

/// Width of a cortisol bin of the profile histogram [µg/dL].
pub const BIN_UG_DL: f64 = 0.1;
/// Bins per clock time; the last one holds everything from 99.9 µg/dL up.
pub const BINS: usize = 1000;

/// The bin of a cortisol value.
pub fn bin_of(c_ug_dl: f64) -> usize {
    if c_ug_dl.is_nan() || c_ug_dl <= 0.0 {
        0
    } else {
        ((c_ug_dl / BIN_UG_DL).floor() as usize).min(BINS - 1)
    }
}

/// One policy's accumulation.
#[derive(Debug, Clone, Default)]
pub struct PolicyAggregate {
    pub rmse_ug_dl: Vec<f64>,
    pub time_in_range: Vec<f64>,
    pub time_below_3: Vec<f64>,
    pub mean_daily_mg: Vec<f64>,
    pub limit_violations: u64,
    pub failures: u64,
    /// `counts[clock][bin]`.
    pub profile: Vec<Vec<u64>>,
}

/// The summary metrics of one successful patient run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RowMetrics {
    pub rmse_ug_dl: f64,
    pub time_in_range: f64,
    pub time_below_3: f64,
    pub mean_daily_mg: f64,
    pub limit_violations: u64,
}

/// Every policy's accumulation, in the policies' order.
#[derive(Debug, Clone)]
pub struct Aggregate {
    pub policies: Vec<PolicyAggregate>,
}

impl Aggregate {
    /// Empty accumulations for `n` policies.
    pub fn new(n: usize) -> Self {
        let clocks = profile_clocks().len();
        Aggregate {
            policies: (0..n)
                .map(|_| PolicyAggregate {
                    profile: vec![vec![0; BINS]; clocks],
                    ..Default::default()
                })
                .collect(),
        }
    }

    /// One patients.csv row of policy `p`: its metrics, or `None` for a failed run.
    pub fn add_row(&mut self, p: usize, m: Option<RowMetrics>) {
        let a = &mut self.policies[p];
        match m {
            Some(m) => {
                a.rmse_ug_dl.push(m.rmse_ug_dl);
                a.time_in_range.push(m.time_in_range);
                a.time_below_3.push(m.time_below_3);
                a.mean_daily_mg.push(m.mean_daily_mg);
                a.limit_violations += m.limit_violations;
            }
            None => a.failures += 1,
        }
    }

    /// A last-day profile of policy `p` (one value per [`profile_clocks`] entry).
    pub fn add_profile(&mut self, p: usize, cortisol_ug_dl: &[f64]) {
        for (row, c) in self.policies[p].profile.iter_mut().zip(cortisol_ug_dl) {
            row[bin_of(*c)] += 1;
        }
    }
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

/// Percentile `q` of a histogram of [`BIN_UG_DL`]-wide bins (linear within the bin) [µg/dL].
pub fn histogram_percentile(counts: &[u64], q: f64) -> f64 {
    let n: u64 = counts.iter().sum();
    if n == 0 {
        return f64::NAN;
    }
    let target = q * n as f64;
    let mut below = 0u64;
    for (b, &c) in counts.iter().enumerate() {
        if c > 0 && (below + c) as f64 >= target {
            let frac = ((target - below as f64) / c as f64).clamp(0.0, 1.0);
            return (b as f64 + frac) * BIN_UG_DL;
        }
        below += c;
    }
    BINS as f64 * BIN_UG_DL
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_match_hand_values() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(percentile(&v, 0.5), 3.0);
        assert_eq!(percentile(&v, 0.05), 1.2);
        assert_eq!(percentile(&v, 0.95), 4.8);
        // 10 values in the 5.0–5.1 bin and 10 in 7.0–7.1: the median is the top of the first.
        let mut h = vec![0; BINS];
        h[50] = 10;
        h[70] = 10;
        assert!((histogram_percentile(&h, 0.5) - 5.1).abs() < 1e-12);
        assert!((histogram_percentile(&h, 0.75) - 7.05).abs() < 1e-12);
        assert_eq!(bin_of(99_999.0), BINS - 1);
        assert_eq!(bin_of(0.25), 2);
    }
}
