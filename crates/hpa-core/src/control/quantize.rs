//! Dose quantization to multiples of a tablet step q [mg].
//!
//! - `round` (the paper): round the first optimal continuous dose to the nearest multiple of q,
//!   then lower it to the largest multiple of q that fits the per-dose limit and what is left of
//!   the day's allowance.
//! - `exact`: the best sequence of multiples of q for the same QP (same cost, same constraints),
//!   by depth-first enumeration with feasibility pruning and a cap on the nodes visited.
//! - `none`: the continuous dose, only clamped to the limits.

use nalgebra::DVector;

use super::qp::Qp;
use crate::error::{HpaError, Result};

/// How the continuous optimum becomes a dose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Quantize {
    /// The paper's rounding of the first dose.
    Round,
    /// Best sequence of multiples of q.
    #[default]
    Exact,
    /// No quantization.
    None,
}

impl std::str::FromStr for Quantize {
    type Err = HpaError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "round" => Ok(Quantize::Round),
            "exact" => Ok(Quantize::Exact),
            "none" => Ok(Quantize::None),
            _ => Err(HpaError::input(
                "quantize",
                format!("`{s}`; expected round, exact or none"),
            )),
        }
    }
}

impl Quantize {
    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Quantize::Round => "round",
            Quantize::Exact => "exact",
            Quantize::None => "none",
        }
    }
}

/// Largest multiple of `q` not above `x` (with a 1e-9 tolerance so 15 − 1e-12 counts as 15).
pub fn floor_to_step(x: f64, q: f64) -> f64 {
    if x.is_nan() || x <= 0.0 {
        return 0.0;
    }
    (x / q + 1e-9).floor() * q
}

/// The paper's rounding: nearest multiple of q, lowered to fit `limit_mg` (per dose and the
/// day's remaining allowance).
pub fn round_dose(continuous_mg: f64, q: f64, limit_mg: f64) -> f64 {
    let c = if continuous_mg.is_finite() {
        continuous_mg.max(0.0)
    } else {
        0.0
    };
    let r = (c / q).round() * q;
    r.min(floor_to_step(limit_mg, q)).max(0.0)
}

/// Result of the exact search.
#[derive(Debug, Clone)]
pub struct ExactResult {
    /// Best feasible sequence (multiples of q).
    pub v: DVector<f64>,
    pub objective: f64,
    /// Nodes visited.
    pub nodes: usize,
}

/// Best `v` with each vᵢ ∈ {0, q, 2q, …, ≤ upperᵢ} and A v ≤ b (1e-9 tolerance), for `qp`'s cost.
/// `None` if the search would visit more than `max_nodes` nodes (the caller falls back).
pub fn exact_search(qp: &Qp, q: f64, upper: &[f64], max_nodes: usize) -> Option<ExactResult> {
    let n = qp.g.len();
    let levels: Vec<usize> = upper
        .iter()
        .map(|&u| (floor_to_step(u, q) / q).round() as usize)
        .collect();
    // Worst-case size check before starting.
    let mut total: f64 = 1.0;
    for l in &levels {
        total *= (*l + 1) as f64;
    }
    let m = qp.b.len();
    // For pruning: the smallest contribution row i can still get from variables j.. (each in [0, uⱼ]).
    let mut tail_min = vec![vec![0.0; n + 1]; m];
    for (i, row) in tail_min.iter_mut().enumerate() {
        for j in (0..n).rev() {
            let u = levels[j] as f64 * q;
            row[j] = row[j + 1] + (qp.a[(i, j)] * u).min(0.0);
        }
    }
    let mut best: Option<(f64, DVector<f64>)> = None;
    let mut v = DVector::zeros(n);
    let mut row_val = vec![0.0; m];
    let mut nodes = 0usize;
    #[allow(clippy::too_many_arguments)]
    fn dfs(
        j: usize,
        qp: &Qp,
        q: f64,
        levels: &[usize],
        tail_min: &[Vec<f64>],
        v: &mut DVector<f64>,
        row_val: &mut [f64],
        best: &mut Option<(f64, DVector<f64>)>,
        nodes: &mut usize,
        max_nodes: usize,
    ) -> bool {
        *nodes += 1;
        if *nodes > max_nodes {
            return false;
        }
        let n = v.len();
        if j == n {
            let f = qp.objective(v);
            if best.as_ref().is_none_or(|(bf, _)| f < *bf) {
                *best = Some((f, v.clone()));
            }
            return true;
        }
        for l in 0..=levels[j] {
            let x = l as f64 * q;
            let mut ok = true;
            for (i, rv) in row_val.iter().enumerate() {
                if rv + qp.a[(i, j)] * x + tail_min[i][j + 1] > qp.b[i] + 1e-9 {
                    ok = false;
                    break;
                }
            }
            if !ok {
                continue;
            }
            v[j] = x;
            for (i, rv) in row_val.iter_mut().enumerate() {
                *rv += qp.a[(i, j)] * x;
            }
            let cont = dfs(
                j + 1,
                qp,
                q,
                levels,
                tail_min,
                v,
                row_val,
                best,
                nodes,
                max_nodes,
            );
            for (i, rv) in row_val.iter_mut().enumerate() {
                *rv -= qp.a[(i, j)] * x;
            }
            v[j] = 0.0;
            if !cont {
                return false;
            }
        }
        true
    }
    if total > 1e12 {
        return None;
    }
    let finished = dfs(
        0,
        qp,
        q,
        &levels,
        &tail_min,
        &mut v,
        &mut row_val,
        &mut best,
        &mut nodes,
        max_nodes,
    );
    if !finished {
        return None;
    }
    best.map(|(objective, v)| ExactResult {
        v,
        objective,
        nodes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    #[test]
    fn round_follows_the_paper() {
        assert_eq!(round_dose(7.4, 5.0, 15.0), 5.0);
        assert_eq!(round_dose(7.6, 5.0, 15.0), 10.0);
        assert_eq!(round_dose(14.0, 5.0, 12.0), 10.0);
        assert_eq!(round_dose(40.0, 5.0, 15.0), 15.0);
        assert_eq!(round_dose(-3.0, 5.0, 15.0), 0.0);
        assert_eq!(round_dose(f64::NAN, 5.0, 15.0), 0.0);
        assert_eq!(round_dose(9.0, 5.0, 4.0), 0.0);
    }

    #[test]
    fn exact_matches_brute_force_enumeration() {
        let mut s = 7u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        for _case in 0..30 {
            let n = 4;
            let gm = DMatrix::from_fn(5, n, |_, _| rnd());
            let h = gm.transpose() * &gm * 2.0;
            let g = DVector::from_fn(n, |_, _| rnd() * 60.0);
            // bounds 0..15 and two daily sums (≤ 20 on doses 0–1, ≤ 25 on doses 2–3)
            let mut a = DMatrix::zeros(2 * n + 2, n);
            let mut b = DVector::zeros(2 * n + 2);
            for i in 0..n {
                a[(i, i)] = -1.0;
                a[(n + i, i)] = 1.0;
                b[n + i] = 15.0;
            }
            a[(2 * n, 0)] = 1.0;
            a[(2 * n, 1)] = 1.0;
            b[2 * n] = 20.0;
            a[(2 * n + 1, 2)] = 1.0;
            a[(2 * n + 1, 3)] = 1.0;
            b[2 * n + 1] = 25.0;
            let qp = Qp { h, g, a, b };
            let r = exact_search(&qp, 5.0, &[15.0; 4], 1_000_000).unwrap();
            // Brute force: all 4^4 sequences.
            let mut best = f64::INFINITY;
            for code in 0..256usize {
                let v = DVector::from_fn(n, |i, _| ((code >> (2 * i)) & 3) as f64 * 5.0);
                if qp.max_violation(&v) <= 1e-12 {
                    best = best.min(qp.objective(&v));
                }
            }
            assert!(
                (r.objective - best).abs() <= 1e-9 * (1.0 + best.abs()),
                "{} vs {best}",
                r.objective
            );
            assert!(qp.max_violation(&r.v) <= 1e-9);
        }
    }

    #[test]
    fn exact_gives_up_past_the_node_cap() {
        let n = 6;
        let qp = Qp {
            h: DMatrix::identity(n, n),
            g: DVector::zeros(n),
            a: DMatrix::zeros(1, n),
            b: DVector::zeros(1),
        };
        assert!(exact_search(&qp, 1.0, &[15.0; 6], 1000).is_none());
        assert!(exact_search(&qp, 5.0, &[15.0; 6], 100_000).is_some());
    }
}
