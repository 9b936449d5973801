//! Dose quantization to multiples of a tablet step q [mg].
//!
//! - `round` (the paper): round the first optimal continuous dose to the nearest multiple of q,
//!   then lower it to the largest multiple of q that fits the per-dose limit and what is left of
//!   the day's allowance.
//! - `exact`: the best sequence of multiples of q for the same QP (same cost, same constraints),
//!   by depth-first enumeration with feasibility pruning and a cap on the nodes visited.
//! - `none`: the continuous dose, only clamped to the limits.

use nalgebra::{DMatrix, DVector};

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

/// Smallest multiple of `q` not below `x` (with the same 1e-9 tolerance); 0 for x ≤ 0.
pub fn ceil_to_step(x: f64, q: f64) -> f64 {
    if x.is_nan() || x <= 0.0 {
        return 0.0;
    }
    (x / q - 1e-9).ceil() * q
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

/// Lower bounds for the branch and bound: with v₀..v_{j−1} fixed, the minimum of the cost over
/// the remaining variables without any constraint (a relaxation, so a valid lower bound), from
/// the eigendecomposition of the trailing block H[j.., j..]; −∞ when that block is singular in a
/// direction the linear term points along.
struct SuffixBounds {
    /// For each depth j: eigenvalues and eigenvectors of H[j.., j..].
    blocks: Vec<(DVector<f64>, DMatrix<f64>)>,
}

impl SuffixBounds {
    fn new(h: &DMatrix<f64>) -> Self {
        let n = h.nrows();
        let blocks = (0..n)
            .map(|j| {
                let hs = h.view((j, j), (n - j, n - j)).into_owned();
                // Bounded: the unbounded `SymmetricEigen::new` never ends on a NaN block. A
                // block it cannot decompose gets no curvature (a −∞ bound: no pruning there).
                let m = (&hs + hs.transpose()) * 0.5;
                match nalgebra::SymmetricEigen::try_new(m, f64::EPSILON, 10_000) {
                    Some(e) => (e.eigenvalues, e.eigenvectors),
                    None => (DVector::zeros(n - j), DMatrix::identity(n - j, n - j)),
                }
            })
            .collect();
        SuffixBounds { blocks }
    }

    /// (lower bound, relaxed optimum of v_j) with v[..j] fixed; `scratch` (of v's length) holds
    /// the products, so that a node allocates nothing.
    fn bound(&self, qp: &Qp, v: &DVector<f64>, j: usize, scratch: &mut DVector<f64>) -> (f64, f64) {
        let n = v.len();
        let vf = v.rows(0, j);
        let hff = qp.h.view((0, 0), (j, j));
        let fixed = {
            let mut hv = scratch.rows_mut(0, j);
            hff.mul_to(&vf, &mut hv);
            0.5 * vf.dot(&hv) + qp.g.rows(0, j).dot(&vf)
        };
        let mut b = scratch.rows_mut(0, n - j);
        qp.h.view((j, 0), (n - j, j)).mul_to(&vf, &mut b);
        b += qp.g.rows(j, n - j);
        let (lam, vecs) = &self.blocks[j];
        let lmax = lam.iter().fold(0.0f64, |m, l| m.max(l.abs()));
        let bnorm = b.amax();
        let mut acc = 0.0;
        let mut x0 = 0.0;
        for (i, &l) in lam.iter().enumerate() {
            let qi = vecs.column(i);
            let beta = qi.dot(&b);
            if l > 1e-10 * lmax.max(1e-300) {
                acc -= 0.5 * beta * beta / l;
                x0 -= qi[0] * beta / l;
            } else if beta.abs() > 1e-9 * (1.0 + bnorm) {
                return (f64::NEG_INFINITY, x0);
            }
        }
        (fixed + acc, x0)
    }
}

/// The levels 0..=max in order of the distance of l·q from `x0`, the lower level first on a tie
/// (the order of a stable sort by distance), generated lazily by walking down and up from `x0`:
/// the search may stop after a few children, and a tiny q must not make it allocate max + 1
/// levels per node. A non-finite `x0` gives 0, 1, …, max (every distance is then the same).
struct NearestFirst {
    q: f64,
    x0: f64,
    /// Next candidate at or below x0 (walking down), if any.
    down: Option<usize>,
    /// Next candidate above x0 (walking up), if any (≤ max).
    up: Option<usize>,
    max: usize,
    /// Whether the last level given came from the upward walk.
    last_up: bool,
}

impl NearestFirst {
    fn new(max: usize, q: f64, x0: f64) -> Self {
        let (down, up) = if x0.is_finite() {
            let below = (x0 / q).floor();
            if below < 0.0 {
                (None, Some(0))
            } else if below >= max as f64 {
                (Some(max), None)
            } else {
                let l = below as usize;
                (Some(l), Some(l + 1))
            }
        } else {
            (None, Some(0))
        };
        NearestFirst {
            q,
            x0,
            down,
            up,
            max,
            last_up: false,
        }
    }

    /// Give no more levels on the side (up or down) the last one came from.
    fn stop_last_side(&mut self) {
        if self.last_up {
            self.up = None;
        } else {
            self.down = None;
        }
    }

    /// Skip the downward walk to levels ≤ `level` (a real number; only ever lowers the walk).
    fn lower_down_to(&mut self, level: f64) {
        if let Some(cur) = self.down {
            self.down = if level < 0.0 {
                None
            } else if level < cur as f64 {
                Some(level as usize)
            } else {
                Some(cur)
            };
        }
    }

    /// Skip the upward walk to levels ≥ `level` (a real number; only ever raises the walk).
    fn raise_up_to(&mut self, level: f64) {
        if let Some(cur) = self.up {
            self.up = if level > self.max as f64 {
                None
            } else if level > cur as f64 {
                Some(level as usize)
            } else {
                Some(cur)
            };
        }
    }

    fn distance(&self, l: usize) -> f64 {
        (l as f64 * self.q - self.x0).abs()
    }
}

impl Iterator for NearestFirst {
    type Item = usize;
    fn next(&mut self) -> Option<usize> {
        let take_down = match (self.down, self.up) {
            (Some(d), Some(u)) => self.distance(d) <= self.distance(u),
            (Some(_), None) => true,
            (None, Some(_)) => false,
            (None, None) => return None,
        };
        self.last_up = !take_down;
        if take_down {
            let d = self.down?;
            self.down = d.checked_sub(1);
            Some(d)
        } else {
            let u = self.up?;
            self.up = u.checked_add(1).filter(|&next| next <= self.max);
            Some(u)
        }
    }
}

/// Best `v` with each vᵢ ∈ {0, q, 2q, …, ≤ upperᵢ} and A v ≤ b (1e-9 tolerance), for `qp`'s cost,
/// by depth-first branch and bound: children in order of distance from the relaxed optimum,
/// pruned by feasibility (each row's partial sum plus the smallest the rest can add) and by the
/// unconstrained lower bound of [`SuffixBounds`]. `None` if the search would visit more than
/// `max_nodes` nodes (the caller falls back).
pub fn exact_search(qp: &Qp, q: f64, upper: &[f64], max_nodes: usize) -> Option<ExactResult> {
    let n = qp.g.len();
    let levels: Vec<usize> = upper
        .iter()
        .map(|&u| (floor_to_step(u, q) / q).round() as usize)
        .collect();
    let m = qp.b.len();
    // For pruning: the smallest contribution row i can still get from variables j.. (each in [0, uⱼ]).
    let mut tail_min = vec![vec![0.0; n + 1]; m];
    for (i, row) in tail_min.iter_mut().enumerate() {
        for j in (0..n).rev() {
            let u = levels[j] as f64 * q;
            row[j] = row[j + 1] + (qp.a[(i, j)] * u).min(0.0);
        }
    }
    struct Search<'a> {
        qp: &'a Qp,
        q: f64,
        levels: Vec<usize>,
        tail_min: Vec<Vec<f64>>,
        bounds: SuffixBounds,
        v: DVector<f64>,
        scratch: DVector<f64>,
        row_val: Vec<f64>,
        best: Option<(f64, DVector<f64>)>,
        nodes: usize,
        max_nodes: usize,
    }
    impl Search<'_> {
        /// false when the node cap is hit.
        fn dfs(&mut self, j: usize) -> bool {
            self.nodes += 1;
            if self.nodes > self.max_nodes {
                return false;
            }
            let n = self.v.len();
            if j == n {
                let f = self.qp.objective_into(&self.v, &mut self.scratch);
                if self.best.as_ref().is_none_or(|(bf, _)| f < *bf) {
                    self.best = Some((f, self.v.clone()));
                }
                return true;
            }
            let (lb, x0) = self.bounds.bound(self.qp, &self.v, j, &mut self.scratch);
            if let Some((bf, _)) = &self.best
                && lb > *bf + 1e-9 * (1.0 + bf.abs())
            {
                return true;
            }
            let mut order = NearestFirst::new(self.levels[j], self.q, x0);
            while let Some(l) = order.next() {
                let x = l as f64 * self.q;
                // Row sums are monotone in x, so a tiny q must not make the search step through
                // every infeasible level (uncounted by the node cap): a violated row whose
                // coefficient has the walk's sign stays violated along it (that side is done);
                // one of the other sign is skipped to one level short of its boundary (the slack
                // covers the rounding of the division); one without x has no feasible child.
                let (mut feasible, mut stop_side) = (true, false);
                for (i, rv) in self.row_val.iter().enumerate() {
                    let a = self.qp.a[(i, j)];
                    let rest = rv + self.tail_min[i][j + 1];
                    if rest + a * x > self.qp.b[i] + 1e-9 {
                        feasible = false;
                        if a == 0.0 {
                            return true;
                        }
                        if (a > 0.0) == order.last_up {
                            stop_side = true;
                        } else {
                            let boundary = (self.qp.b[i] + 1e-9 - rest) / a / self.q;
                            if a > 0.0 {
                                order.lower_down_to(boundary.floor() + 1.0);
                            } else {
                                order.raise_up_to(boundary.ceil() - 1.0);
                            }
                        }
                    }
                }
                if !feasible {
                    if stop_side {
                        order.stop_last_side();
                    }
                    continue;
                }
                self.v[j] = x;
                for (i, rv) in self.row_val.iter_mut().enumerate() {
                    *rv += self.qp.a[(i, j)] * x;
                }
                let cont = self.dfs(j + 1);
                for (i, rv) in self.row_val.iter_mut().enumerate() {
                    *rv -= self.qp.a[(i, j)] * x;
                }
                self.v[j] = 0.0;
                if !cont {
                    return false;
                }
            }
            true
        }
    }
    let mut s = Search {
        qp,
        q,
        levels,
        tail_min,
        bounds: SuffixBounds::new(&qp.h),
        v: DVector::zeros(n),
        scratch: DVector::zeros(n),
        row_val: vec![0.0; m],
        best: None,
        nodes: 0,
        max_nodes,
    };
    if !s.dfs(0) {
        return None;
    }
    let nodes = s.nodes;
    s.best.map(|(objective, v)| ExactResult {
        v,
        objective,
        nodes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suffix_bounds_of_a_nan_hessian_end_instead_of_iterating_forever() {
        let h = DMatrix::from_element(3, 3, f64::NAN);
        let b = SuffixBounds::new(&h);
        assert_eq!(b.blocks.len(), 3);
    }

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
        for case in 0..60 {
            let n = 4;
            // Half the cases with a rank-2 (singular) Hessian, as with w_u = 0 and few outputs;
            // among those, every other one with g in the range of H (a finite relaxed minimum).
            let rank = if case % 2 == 0 { 5 } else { 2 };
            let gm = DMatrix::from_fn(rank, n, |_, _| rnd());
            let h = gm.transpose() * &gm * 2.0;
            let g = if case % 4 == 3 {
                gm.transpose() * DVector::from_fn(rank, |_, _| rnd() * 30.0)
            } else {
                DVector::from_fn(n, |_, _| rnd() * 60.0)
            };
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
            assert!(r.nodes <= 1 + 4 + 16 + 64 + 256);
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
    fn children_come_nearest_first_like_a_stable_sort_by_distance() {
        for (max, q, x0) in [
            (3, 5.0, 7.4),
            (3, 5.0, 7.5),
            (3, 5.0, 10.0),
            (3, 5.0, -2.0),
            (3, 5.0, 40.0),
            (6, 2.5, 6.25),
            (0, 5.0, 3.0),
            (30, 0.5, 14.999_999_999),
            (4, 5.0, f64::NAN),
            (4, 5.0, f64::INFINITY),
        ] {
            // Independent: sort all levels by distance (stable, so ties keep the lower level).
            let mut want: Vec<usize> = (0..=max).collect();
            want.sort_by(|a, b| {
                let da = (*a as f64 * q - x0).abs();
                let db = (*b as f64 * q - x0).abs();
                da.total_cmp(&db)
            });
            let got: Vec<usize> = NearestFirst::new(max, q, x0).collect();
            assert_eq!(got, want, "max {max} q {q} x0 {x0}");
        }
    }

    #[test]
    fn a_tiny_dose_step_hits_the_node_cap_instead_of_allocating_every_level() {
        // 15 mg in steps of 1e-12 mg is 1.5e13 levels per dose: listing them per node (as an
        // earlier version did) aborts on allocation; the search must just give up at the cap.
        let n = 3;
        let mut a = DMatrix::zeros(2 * n, n);
        let mut b = DVector::zeros(2 * n);
        for i in 0..n {
            a[(i, i)] = -1.0;
            a[(n + i, i)] = 1.0;
            b[n + i] = 15.0;
        }
        let qp = Qp {
            h: DMatrix::identity(n, n) * 2.0,
            g: DVector::from_element(n, -20.0),
            a,
            b,
        };
        assert!(exact_search(&qp, 1e-12, &[15.0; 3], 10_000).is_none());
        // With a day limit below the optimum most levels are infeasible; skipping them must
        // neither loop over 1e13 levels nor change the answer for an ordinary step.
        let mut day = qp.clone();
        day.a = day.a.insert_row(2 * n, 1.0);
        day.b = day.b.insert_row(2 * n, 12.0);
        let t0 = std::time::Instant::now();
        assert!(exact_search(&day, 1e-12, &[15.0; 3], 10_000).is_none());
        assert!(t0.elapsed().as_secs_f64() < 5.0, "{:?}", t0.elapsed());
        let r = exact_search(&day, 1.0, &[15.0; 3], 1_000_000).unwrap();
        assert_eq!(r.v.as_slice(), &[4.0, 4.0, 4.0]);
    }

    #[test]
    fn exact_gives_up_past_the_node_cap() {
        let n = 6;
        // A flat cost: no bound prunes, so the search has to enumerate.
        let qp = Qp {
            h: DMatrix::zeros(n, n),
            g: DVector::zeros(n),
            a: DMatrix::zeros(1, n),
            b: DVector::zeros(1),
        };
        assert!(exact_search(&qp, 1.0, &[15.0; 6], 1000).is_none());
        assert!(exact_search(&qp, 5.0, &[15.0; 6], 100_000).is_some());
    }
}
