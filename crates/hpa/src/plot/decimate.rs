//! Reduce a long series to what a figure can show: per pixel-wide bucket keep the first, lowest,
//! highest and last sample, so peaks (a bolus dose's jump) survive and files stay small.

/// `(t, y)` points of `t`/`y` inside `[t0, t1]`, at most about `4 * buckets` of them.
pub fn decimate(t: &[f64], y: &[f64], t0: f64, t1: f64, buckets: usize) -> Vec<(f64, f64)> {
    let n = t.len().min(y.len());
    let buckets = buckets.max(1);
    if n <= 4 * buckets || t1 <= t0 {
        return (0..n)
            .filter(|&i| t[i] >= t0 && t[i] <= t1 && y[i].is_finite())
            .map(|i| (t[i], y[i]))
            .collect();
    }
    let width = (t1 - t0) / buckets as f64;
    let mut out = Vec::with_capacity(4 * buckets + 4);
    let mut i = 0;
    while i < n && t[i] < t0 {
        i += 1;
    }
    while i < n && t[i] <= t1 {
        let b = (((t[i] - t0) / width) as usize).min(buckets - 1);
        let start = i;
        let (mut lo, mut hi) = (i, i);
        while i < n && t[i] <= t1 && (((t[i] - t0) / width) as usize).min(buckets - 1) == b {
            if y[i] < y[lo] {
                lo = i;
            }
            if y[i] > y[hi] {
                hi = i;
            }
            i += 1;
        }
        let end = i - 1;
        let mut keep = [start, lo, hi, end];
        keep.sort_unstable();
        let mut last = usize::MAX;
        for k in keep {
            if k != last && y[k].is_finite() {
                out.push((t[k], y[k]));
                last = k;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_every_peak_and_trough_and_shrinks() {
        let t: Vec<f64> = (0..10_000).map(f64::from).collect();
        let mut y: Vec<f64> = t.iter().map(|x| (x / 500.0).sin()).collect();
        y[4321] = 50.0;
        y[777] = -50.0;
        let d = decimate(&t, &y, 0.0, 9999.0, 200);
        assert!(d.len() <= 800, "{}", d.len());
        assert!(d.contains(&(4321.0, 50.0)) && d.contains(&(777.0, -50.0)));
        assert_eq!(d.first(), Some(&(0.0, 0.0)));
        assert_eq!(d.last().unwrap().0, 9999.0);
        assert!(d.windows(2).all(|w| w[0].0 < w[1].0));
    }
}
