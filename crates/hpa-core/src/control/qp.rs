//! Dense convex QPs `min ½ vᵀHv + gᵀv  s.t.  A v ≤ b`, solved by Clarabel (an interior-point
//! conic solver). The status is always checked; a solution is returned only when Clarabel says
//! `Solved` (or `AlmostSolved` with the constraints verified to 1e-7). Before that, when H has a
//! Cholesky factor, the constraints the unconstrained minimiser −H⁻¹g breaks are taken as the
//! active set and the equality-constrained optimum on it is returned if the KKT conditions hold
//! on the computed point (most of the MPC's decisions: no limit, or one, binds); Clarabel is
//! not asked.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
use nalgebra::{Cholesky, DMatrix, DVector};

use crate::error::{HpaError, Result};

/// A QP with inequality constraints only.
#[derive(Debug, Clone)]
pub struct Qp {
    /// Symmetric positive semi-definite Hessian.
    pub h: DMatrix<f64>,
    pub g: DVector<f64>,
    pub a: DMatrix<f64>,
    pub b: DVector<f64>,
}

/// How a QP solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpStatus {
    /// Clarabel's `Solved`: optimal to its tolerances.
    Solved,
    /// Clarabel's `AlmostSolved` (reduced tolerances), the constraints verified to 1e-7.
    AlmostSolved,
    /// Neither, on every attempt.
    Failed,
}

impl QpStatus {
    /// The name used in summaries.
    pub fn name(self) -> &'static str {
        match self {
            QpStatus::Solved => "solved",
            QpStatus::AlmostSolved => "almost_solved",
            QpStatus::Failed => "failed",
        }
    }
}

/// A solved QP.
#[derive(Debug, Clone)]
pub struct QpSolution {
    pub v: DVector<f64>,
    /// Multipliers of `A v ≤ b` (≥ 0).
    pub dual: DVector<f64>,
    /// Interior-point iterations, summed over the attempts (0: no interior-point solve).
    pub iterations: u32,
    pub solve_time_s: f64,
    pub status: QpStatus,
    /// Attempts it took: 1, or 2 when the first setting failed (see [`Qp::solve`]).
    pub attempts: u8,
    /// How it was found.
    pub method: QpMethod,
}

/// How a QP's optimum was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpMethod {
    /// On the active set the unconstrained minimiser suggests, confirmed by the KKT conditions
    /// ([`Qp::solve_on_guessed_active_set`]).
    ActiveSet,
    /// Every dose fixed at 0 by a used-up allowance: nothing left to solve.
    AllFixed,
    /// By Clarabel.
    InteriorPoint,
}

/// Gap and feasibility tolerance of the scaled problem (Clarabel's default is 1e-8; the scaled
/// variables are fractions of the per-dose maximum, so 1e-10 keeps doses to about 1e-8 mg).
const TOL: f64 = 1e-10;

/// How far a row of the guessed active set may miss its bound by rounding, relative to
/// |bᵢ| + Σⱼ|aᵢⱼvⱼ| (the size of the row's terms).
const ACTIVE_TOL: f64 = 1e-10;

/// Largest stationarity residual ‖Hv + g + Aᵀλ‖∞ of an accepted active-set point, relative to
/// ‖g‖∞ + ‖H‖∞‖v‖∞ + ‖Aᵀλ‖∞: an ill-conditioned H can make v = v₀ − H⁻¹A_Wᵀλ lose its digits
/// to cancellation while the signs and the rows still look right.
const STATIONARITY_TOL: f64 = 1e-9;

/// Diagonal scaling of a QP: v = D·x, rows multiplied by R, the cost by c.
struct Scaling {
    /// D [units of v per unit of x]: the variable's upper bound where a row gives one.
    d: Vec<f64>,
    /// R: 1 / the largest coefficient of each row of A·D.
    r: Vec<f64>,
    /// c: 1 / the largest entry of D·H·D and D·g.
    c: f64,
}

impl Scaling {
    fn new(qp: &Qp) -> Self {
        let (m, n) = qp.a.shape();
        let mut d = vec![f64::INFINITY; n];
        for i in 0..m {
            let row = qp.a.row(i);
            let nz: Vec<usize> = (0..n).filter(|&j| row[j] != 0.0).collect();
            if let [j] = nz[..]
                && row[j] > 0.0
                && qp.b[i] > 0.0
            {
                d[j] = d[j].min(qp.b[i] / row[j]);
            }
        }
        let d: Vec<f64> = d
            .into_iter()
            .map(|x| if x.is_finite() { x } else { 1.0 })
            .collect();
        let r = (0..m)
            .map(|i| {
                let big = (0..n).fold(0.0f64, |acc, j| acc.max((qp.a[(i, j)] * d[j]).abs()));
                if big > 0.0 { 1.0 / big } else { 1.0 }
            })
            .collect();
        let mut big = 0.0f64;
        for j in 0..n {
            big = big.max((qp.g[j] * d[j]).abs());
            for i in 0..n {
                big = big.max((qp.h[(i, j)] * d[i] * d[j]).abs());
            }
        }
        let c = if big > 0.0 && big.is_finite() {
            1.0 / big
        } else {
            1.0
        };
        Scaling { d, r, c }
    }
}

impl Qp {
    /// ½ vᵀHv + gᵀv.
    pub fn objective(&self, v: &DVector<f64>) -> f64 {
        self.objective_into(v, &mut DVector::zeros(v.len()))
    }

    /// [`Self::objective`] with H·v in `hv` (of v's length): no allocation.
    pub fn objective_into(&self, v: &DVector<f64>, hv: &mut DVector<f64>) -> f64 {
        self.h.mul_to(v, hv);
        0.5 * v.dot(hv) + self.g.dot(v)
    }

    /// Largest violation max(0, A v − b).
    pub fn max_violation(&self, v: &DVector<f64>) -> f64 {
        (&self.a * v - &self.b)
            .iter()
            .fold(0.0f64, |m, x| m.max(*x))
    }

    /// KKT errors at (v, λ): (‖Hv + g + Aᵀλ‖∞, max violation, max|λᵢ·(bᵢ − Aᵢv)|, max(−λ)),
    /// with H's symmetric part (the gradient of ½vᵀHv).
    pub fn kkt_errors(&self, v: &DVector<f64>, lambda: &DVector<f64>) -> (f64, f64, f64, f64) {
        let sym = (&self.h + self.h.transpose()) * 0.5;
        let stat = (sym * v + &self.g + self.a.transpose() * lambda).amax();
        let slack = &self.b - &self.a * v;
        let comp = lambda
            .iter()
            .zip(slack.iter())
            .fold(0.0f64, |m, (l, s)| m.max((l * s).abs()));
        let neg = lambda.iter().fold(0.0f64, |m, l| m.max(-l));
        (stat, self.max_violation(v), comp, neg)
    }

    /// The optimum: on the active set guessed from the unconstrained minimiser when the KKT
    /// conditions confirm it ([`Qp::solve_on_guessed_active_set`]), else by Clarabel
    /// ([`Qp::solve_constrained`]); doses a used-up allowance forces to 0 are fixed first.
    /// Non-finite data is an error.
    pub fn solve(&self) -> Result<QpSolution> {
        if !self
            .h
            .iter()
            .chain(self.g.iter())
            .chain(self.a.iter())
            .chain(self.b.iter())
            .all(|x| x.is_finite())
        {
            return Err(HpaError::numerical(
                "QP (Clarabel)",
                "non-finite problem data",
            ));
        }
        let fixed = self.fixed_at_zero();
        if fixed.iter().any(|f| *f) {
            return self.solve_reduced(&fixed, Qp::solve);
        }
        match self.solve_on_guessed_active_set() {
            Some(sol) => Ok(sol),
            None => self.solve_interior_point(),
        }
    }

    /// The optimum when the constraints that bind are exactly those the unconstrained minimiser
    /// v₀ = −H⁻¹g breaks (none when v₀ is feasible), if the symmetric part of H has a Cholesky
    /// factor. On that set W the equality-constrained optimum is v = v₀ − H⁻¹A_Wᵀλ with
    /// (A_W H⁻¹A_Wᵀ)λ = A_W v₀ − b_W (both by Cholesky). It is returned only when the KKT
    /// conditions hold on the computed point: λ ≥ 0, every other row met exactly as computed,
    /// the rows of W to [`ACTIVE_TOL`], stationarity to [`STATIONARITY_TOL`]; for a convex QP
    /// that makes it the optimum. `None` otherwise (then the interior-point solve decides).
    pub fn solve_on_guessed_active_set(&self) -> Option<QpSolution> {
        let chol = Cholesky::new((&self.h + self.h.transpose()) * 0.5)?;
        let v0 = chol.solve(&(-&self.g));
        let av0 = &self.a * &v0;
        let w: Vec<usize> = (0..self.b.len()).filter(|&i| av0[i] > self.b[i]).collect();
        let mut dual = DVector::zeros(self.b.len());
        let v = if w.is_empty() {
            v0
        } else {
            let aw = self.a.select_rows(&w);
            let hinv_awt = chol.solve(&aw.transpose());
            let excess = DVector::from_fn(w.len(), |k, _| av0[w[k]] - self.b[w[k]]);
            let lambda = Cholesky::new(&aw * &hinv_awt)?.solve(&excess);
            if !lambda.iter().all(|l| *l >= 0.0) {
                return None;
            }
            for (k, &i) in w.iter().enumerate() {
                dual[i] = lambda[k];
            }
            v0 - hinv_awt * lambda
        };
        let accepted =
            v.iter().all(|x| x.is_finite()) && self.rows_hold(&v, &w) && self.stationary(&v, &dual);
        accepted.then_some(QpSolution {
            v,
            dual,
            iterations: 0,
            solve_time_s: 0.0,
            status: QpStatus::Solved,
            attempts: 1,
            method: QpMethod::ActiveSet,
        })
    }

    /// Every row not in `w` met exactly as computed; each row of `w` met to [`ACTIVE_TOL`]
    /// relative to |bᵢ| + Σⱼ|aᵢⱼvⱼ| (so that a row's scale does not matter).
    fn rows_hold(&self, v: &DVector<f64>, w: &[usize]) -> bool {
        let av = &self.a * v;
        (0..self.b.len()).all(|i| {
            if !w.contains(&i) {
                return av[i] <= self.b[i];
            }
            let size: f64 = (0..v.len()).map(|j| (self.a[(i, j)] * v[j]).abs()).sum();
            (av[i] - self.b[i]).abs() <= ACTIVE_TOL * (self.b[i].abs() + size)
        })
    }

    /// The stationarity error of [`Qp::kkt_errors`] within [`STATIONARITY_TOL`] of the size of
    /// its terms, ‖g‖∞ + ‖H‖∞‖v‖∞ + ‖Aᵀλ‖∞.
    fn stationary(&self, v: &DVector<f64>, dual: &DVector<f64>) -> bool {
        let (residual, ..) = self.kkt_errors(v, dual);
        let h_norm = (0..self.h.nrows())
            .map(|i| self.h.row(i).iter().map(|x| x.abs()).sum::<f64>())
            .fold(0.0, f64::max);
        let size = self.g.amax() + h_norm * v.amax() + (self.a.transpose() * dual).amax();
        residual <= STATIONARITY_TOL * size
    }

    /// Solve with Clarabel, scaled: each variable by its upper bound (doses in units of the
    /// per-dose maximum), each constraint row to a largest coefficient of 1 and the cost to a
    /// largest coefficient of 1, so that the units, the weights and the horizon do not reach
    /// the solver. First without Clarabel's own equilibration (on these small, already scaled
    /// problems its Ruiz iterations made the interior-point method cycle at its iteration limit,
    /// e.g. primary AI, paper preset, doses at 16:00/18:00/22:00, Np 46), then, if that fails,
    /// with it and a higher iteration limit. Gap and feasibility tolerances 1e-10. The data must
    /// be finite ([`Qp::solve`] checks).
    pub fn solve_constrained(&self) -> Result<QpSolution> {
        let fixed = self.fixed_at_zero();
        if fixed.iter().any(|f| *f) {
            return self.solve_reduced(&fixed, Qp::solve_constrained);
        }
        self.solve_interior_point()
    }

    /// The two Clarabel attempts of [`Qp::solve_constrained`] on a problem without fixed doses.
    fn solve_interior_point(&self) -> Result<QpSolution> {
        let sc = Scaling::new(self);
        let first = DefaultSettings::<f64> {
            verbose: false,
            equilibrate_enable: false,
            max_iter: 200,
            tol_gap_abs: TOL,
            tol_gap_rel: TOL,
            tol_feas: TOL,
            ..DefaultSettings::default()
        };
        let second = DefaultSettings::<f64> {
            verbose: false,
            equilibrate_enable: true,
            max_iter: 500,
            tol_gap_abs: TOL,
            tol_gap_rel: TOL,
            tol_feas: TOL,
            ..DefaultSettings::default()
        };
        let a = self.solve_scaled(&sc, first)?;
        if a.status != QpStatus::Failed {
            return Ok(a);
        }
        let mut b = self.solve_scaled(&sc, second)?;
        b.iterations += a.iterations;
        b.solve_time_s += a.solve_time_s;
        b.attempts = 2;
        if b.status == QpStatus::Failed {
            return Err(HpaError::numerical(
                "QP (Clarabel)",
                format!(
                    "no solution after {} iterations in two attempts (scaled, then equilibrated too)",
                    b.iterations
                ),
            ));
        }
        Ok(b)
    }

    /// Variables the constraints force to 0 (or, to 1e-9 of the largest bound, nearly so):
    /// those of a row `Σ aᵢⱼ·vⱼ ≤ bᵢ` with bᵢ ≤ 0 and every aᵢⱼ > 0 on variables that are
    /// ≥ 0 (a day whose allowance is used up). Such a
    /// feasible set has no interior, and one of width 1e-11 mg (an allowance left over by
    /// rounding) made both attempts fail.
    fn fixed_at_zero(&self) -> Vec<bool> {
        let (m, n) = self.a.shape();
        let nonzeros = |i: usize| (0..n).filter(move |&j| self.a[(i, j)] != 0.0);
        let mut nonneg = vec![false; n];
        for i in 0..m {
            if let [j] = nonzeros(i).collect::<Vec<_>>()[..]
                && self.a[(i, j)] < 0.0
                && self.b[i] >= 0.0
            {
                nonneg[j] = nonneg[j] || self.b[i] == 0.0;
            }
        }
        // A bound within 1e-9 of the largest is 0 for this purpose (fixing at 0 stays feasible).
        let tiny = 1e-9 * self.b.amax().max(1.0);
        let mut fixed = vec![false; n];
        for i in 0..m {
            let cols: Vec<usize> = nonzeros(i).collect();
            if self.b[i] <= tiny
                && !cols.is_empty()
                && cols.iter().all(|&j| self.a[(i, j)] > 0.0 && nonneg[j])
            {
                for j in cols {
                    fixed[j] = true;
                }
            }
        }
        fixed
    }

    /// Solve over the variables not fixed at 0, by `solve` (they are 0 in the answer; the
    /// multipliers of the rows that only held fixed variables are reported as 0).
    fn solve_reduced(
        &self,
        fixed: &[bool],
        solve: fn(&Qp) -> Result<QpSolution>,
    ) -> Result<QpSolution> {
        let free: Vec<usize> = (0..fixed.len()).filter(|&j| !fixed[j]).collect();
        let rows: Vec<usize> = (0..self.b.len())
            .filter(|&i| free.iter().any(|&j| self.a[(i, j)] != 0.0))
            .collect();
        let mut v = DVector::zeros(fixed.len());
        let mut dual = DVector::zeros(self.b.len());
        if free.is_empty() {
            return Ok(QpSolution {
                v,
                dual,
                iterations: 0,
                solve_time_s: 0.0,
                status: QpStatus::Solved,
                attempts: 1,
                method: QpMethod::AllFixed,
            });
        }
        let reduced = Qp {
            h: DMatrix::from_fn(free.len(), free.len(), |r, c| self.h[(free[r], free[c])]),
            g: DVector::from_fn(free.len(), |r, _| self.g[free[r]]),
            a: DMatrix::from_fn(rows.len(), free.len(), |r, c| self.a[(rows[r], free[c])]),
            b: DVector::from_fn(rows.len(), |r, _| self.b[rows[r]]),
        };
        let sol = solve(&reduced)?;
        for (k, &j) in free.iter().enumerate() {
            v[j] = sol.v[k];
        }
        for (k, &i) in rows.iter().enumerate() {
            dual[i] = sol.dual[k];
        }
        Ok(QpSolution { v, dual, ..sol })
    }

    /// One Clarabel solve of the scaled problem, mapped back.
    fn solve_scaled(&self, sc: &Scaling, settings: DefaultSettings<f64>) -> Result<QpSolution> {
        let n = self.g.len();
        let m = self.b.len();
        let (mut pi, mut pj, mut pv) = (vec![], vec![], vec![]);
        for j in 0..n {
            for i in 0..=j {
                let x = 0.5 * (self.h[(i, j)] + self.h[(j, i)]) * sc.d[i] * sc.d[j] * sc.c;
                if x != 0.0 {
                    pi.push(i);
                    pj.push(j);
                    pv.push(x);
                }
            }
        }
        let p = CscMatrix::new_from_triplets(n, n, pi, pj, pv);
        let (mut ai, mut aj, mut av) = (vec![], vec![], vec![]);
        for j in 0..n {
            for i in 0..m {
                if self.a[(i, j)] != 0.0 {
                    ai.push(i);
                    aj.push(j);
                    av.push(self.a[(i, j)] * sc.d[j] * sc.r[i]);
                }
            }
        }
        let a = CscMatrix::new_from_triplets(m, n, ai, aj, av);
        let q: Vec<f64> = (0..n).map(|j| self.g[j] * sc.d[j] * sc.c).collect();
        let b: Vec<f64> = (0..m).map(|i| self.b[i] * sc.r[i]).collect();
        let cones = [NonnegativeConeT(m)];
        let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
            .map_err(|e| HpaError::numerical("QP (Clarabel)", format!("setup: {e}")))?;
        solver.solve();
        let sol = &solver.solution;
        let v = DVector::from_fn(n, |j, _| sol.x[j] * sc.d[j]);
        let finite = v.iter().all(|x| x.is_finite());
        let status = match sol.status {
            SolverStatus::Solved if finite => QpStatus::Solved,
            SolverStatus::AlmostSolved if finite && self.max_violation(&v) <= 1e-7 => {
                QpStatus::AlmostSolved
            }
            _ => QpStatus::Failed,
        };
        Ok(QpSolution {
            v,
            dual: DVector::from_fn(m, |i, _| sol.z[i] * sc.r[i] / sc.c),
            iterations: sol.iterations,
            solve_time_s: sol.solve_time,
            status,
            attempts: 1,
            method: QpMethod::InteriorPoint,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A random-ish PSD QP with box and sum constraints like the MPC's.
    fn sample_qp(seed: u64) -> Qp {
        let mut s = seed;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let n = 4;
        let gm = DMatrix::from_fn(6, n, |_, _| rnd());
        let h = gm.transpose() * &gm * 2.0;
        let g = DVector::from_fn(n, |_, _| rnd() * 40.0);
        let mut a = DMatrix::zeros(2 * n + 2, n);
        let mut b = DVector::zeros(2 * n + 2);
        for i in 0..n {
            a[(i, i)] = -1.0;
            a[(n + i, i)] = 1.0;
            b[n + i] = 15.0;
        }
        for j in 0..3 {
            a[(2 * n, j)] = 1.0;
        }
        b[2 * n] = 20.0;
        a[(2 * n + 1, 3)] = 1.0;
        b[2 * n + 1] = 30.0;
        Qp { h, g, a, b }
    }

    #[test]
    fn qp_optimum_satisfies_kkt_conditions() {
        let mut worst = [0.0f64; 4];
        let mut paths = [0; 2];
        for (seed, clarabel) in (0..20).flat_map(|s| [(s, false), (s, true)]) {
            // Odd seeds with loose bounds, so that some optima are interior.
            let mut qp = sample_qp(seed);
            if seed % 2 == 1 {
                qp.b.iter_mut().for_each(|b| *b += 40.0);
            }
            let s = if clarabel {
                qp.solve_constrained().unwrap()
            } else {
                qp.solve().unwrap()
            };
            paths[usize::from(s.method == QpMethod::ActiveSet)] += 1;
            let e = qp.kkt_errors(&s.v, &s.dual);
            for (w, x) in worst.iter_mut().zip([e.0, e.1, e.2, e.3]) {
                *w = w.max(x);
            }
            // And no feasible grid point does better (independent of the duals).
            let f = qp.objective(&s.v);
            for i in 0..=15 {
                for j in 0..=15 {
                    let v = DVector::from_vec(vec![i as f64, j as f64 * 0.3, 2.0, 7.0]);
                    if qp.max_violation(&v) <= 0.0 {
                        assert!(qp.objective(&v) >= f - 1e-6 * (1.0 + f.abs()));
                    }
                }
            }
        }
        assert!(
            worst[0] < 1e-6 && worst[1] < 1e-7 && worst[2] < 1e-6 && worst[3] < 1e-9,
            "KKT errors {worst:?}"
        );
        // Both ways were taken.
        assert!(paths[0] >= 20 && paths[1] > 0, "{paths:?}");
    }

    /// `sample_qp` with bounds so wide that nothing binds (10 times the minimiser's largest
    /// entry), then one row moved to cut off the unconstrained minimiser by `cut` (relative).
    fn interior_qp(seed: u64, cut: f64) -> (Qp, DVector<f64>) {
        let mut qp = sample_qp(seed);
        let exact = qp.h.clone().lu().solve(&(-&qp.g)).unwrap();
        let wide = 10.0 * exact.amax();
        qp.b.iter_mut().for_each(|b| *b = wide);
        // Row 4 is v0 ≤ b.
        qp.b[4] = exact[0] - cut * exact[0].abs();
        (qp, exact)
    }

    #[test]
    fn an_optimum_on_the_guessed_active_set_is_clarabels_and_a_wrong_guess_goes_to_clarabel() {
        let mut bound = 0;
        for seed in 0..10 {
            // Row 4 just clear of the minimiser: the minimiser, exactly; Clarabel agrees.
            let (qp, exact) = interior_qp(seed, -1e-9);
            let s = qp.solve().unwrap();
            assert!(
                (s.method == QpMethod::ActiveSet) && s.status == QpStatus::Solved,
                "{s:?}"
            );
            let off = (&s.v - &exact).amax();
            assert!(off < 1e-12 * exact.amax(), "{} {exact}", s.v);
            // Row 4 cutting the minimiser by 1e-12, then by 30 %: whichever way it is solved,
            // it is Clarabel's optimum, no worse, and the KKT conditions hold.
            for cut in [1e-12, 0.3] {
                let (qp, _) = interior_qp(seed, cut);
                let s = qp.solve().unwrap();
                let c = qp.solve_constrained().unwrap();
                assert!(c.iterations > 0 && qp.max_violation(&s.v) < 1e-9);
                let (fs, fc) = (qp.objective(&s.v), qp.objective(&c.v));
                assert!(fs <= fc + 1e-12 * fs.abs(), "{fs} {fc}");
                assert!(fc - fs < 1e-6 * fs.abs() && (&s.v - &c.v).amax() < 1e-4 * qp.b.amax());
                let (stat, _, comp, neg) = qp.kkt_errors(&s.v, &s.dual);
                assert!(
                    stat < 1e-6 && comp < 1e-6 && neg <= 0.0,
                    "{stat} {comp} {neg}"
                );
                bound += usize::from((s.method == QpMethod::ActiveSet) && s.dual[4] > 0.0);
            }
        }
        assert!(
            bound >= 10,
            "{bound} of 20 cut optima solved on the guessed set"
        );
        // min ½|v − (3, 3)|²: both rows v0 + v1 ≤ 2 and v0 ≤ 2.9 are broken at (3, 3), but only
        // the first binds (λ of the second would be −3.8); then v0 ≤ 1 alone is broken, and
        // v1 − v0 ≤ 1.5 binds too at the optimum (1, 2.5). Both guesses are refused.
        let circle = |a: &[f64], b: &[f64]| Qp {
            h: DMatrix::identity(2, 2),
            g: DVector::from_column_slice(&[-3.0, -3.0]),
            a: DMatrix::from_row_slice(b.len(), 2, a),
            b: DVector::from_column_slice(b),
        };
        for (qp, optimum) in [
            (circle(&[1.0, 1.0, 1.0, 0.0], &[2.0, 2.9]), [1.0, 1.0]),
            (circle(&[1.0, 0.0, -1.0, 1.0], &[1.0, 1.5]), [1.0, 2.5]),
        ] {
            assert!(qp.solve_on_guessed_active_set().is_none());
            let s = qp.solve().unwrap();
            assert!(
                s.iterations > 0 && (s.v[0] - optimum[0]).abs() < 1e-8,
                "{}",
                s.v
            );
            assert!((s.v[1] - optimum[1]).abs() < 1e-8, "{}", s.v);
        }
        // A singular H (a dose the cost does not see) has no unique minimiser: Clarabel.
        let (mut qp, _) = interior_qp(3, -0.5);
        qp.h.row_mut(3).fill(0.0);
        qp.h.column_mut(3).fill(0.0);
        assert!(qp.solve_on_guessed_active_set().is_none());
        assert!(qp.solve().unwrap().iterations > 0);
    }

    #[test]
    fn an_ill_conditioned_hessian_whose_guess_loses_its_digits_goes_to_clarabel() {
        // Positive definite (det 2.25e-13; eigenvalues 50 and 2.9e-15), so Cholesky succeeds,
        // but v = v₀ − H⁻¹A_Wᵀλ cancels to (0, 0) with λ ≥ 0 and every row met; the gradient
        // there is g, so stationarity fails by 200 and the optimum is (0, 2.75), f = −91.9.
        let h = DMatrix::from_row_slice(
            2,
            2,
            &[
                25.7326333082906,
                -24.98926266290352,
                -24.98926266290352,
                24.26736669170944,
            ],
        );
        let g = DVector::from_column_slice(&[238.5250171230969, -66.79218193846847]);
        let a = DMatrix::from_row_slice(5, 2, &[-1., 0., 0., -1., 1., 0., 0., 1., 1., 1.]);
        let b = DVector::from_column_slice(&[0.0, 0.0, 15.0, 15.0, 12.546832326551817]);
        let qp = Qp { h, g, a, b };
        assert!(qp.solve_on_guessed_active_set().is_none());
        let s = qp.solve().unwrap();
        assert_eq!(s.method, QpMethod::InteriorPoint);
        assert!(
            qp.objective(&s.v) < -91.0 && (s.v[1] - 2.7523).abs() < 1e-3,
            "{}",
            s.v
        );
    }

    #[test]
    fn a_row_scaled_by_1e_minus_12_is_held_as_well_as_at_its_own_scale() {
        // The cut optima of `interior_qp` with every row multiplied by 1e-12: whatever is
        // accepted meets its rows to 1e-9 in the units of the variables, and is Clarabel's.
        for seed in 0..10 {
            let (mut qp, _) = interior_qp(seed, 0.3);
            let unscaled = qp.clone();
            qp.a *= 1e-12;
            qp.b *= 1e-12;
            let s = qp.solve().unwrap();
            assert!(unscaled.max_violation(&s.v) < 1e-9 * unscaled.b.amax());
            let c = unscaled.solve().unwrap();
            assert!(
                (&s.v - &c.v).amax() < 1e-6 * unscaled.b.amax(),
                "{} {}",
                s.v,
                c.v
            );
        }
    }

    #[test]
    fn the_qp_that_stalled_clarabel_is_solved_to_its_unconstrained_optimum() {
        // A decision of `hpa mpc --patient primary --reference 10 --preset paper --dose-times
        // 16:00,18:00,22:00 --horizon 46`: Clarabel with its default equilibration cycled to
        // its iteration limit. Its optimum is interior: H v = −g (no constraint active).
        let h = DMatrix::from_column_slice(
            4,
            4,
            &[
                53.19122086672294,
                48.28588052128332,
                27.083895481981756,
                45.025877102916816,
                48.28588052128332,
                50.223228220248714,
                28.162329246265973,
                46.818729470354185,
                27.083895481981756,
                28.162329246265973,
                33.58667790204647,
                55.81223727195163,
                45.025877102916816,
                46.818729470354185,
                55.81223727195163,
                109.11226922157257,
            ],
        );
        let g = DVector::from_column_slice(&[
            -198.48009144061825,
            -195.87490744772788,
            -150.13620109722996,
            -263.93683781896186,
        ]);
        let mut a = DMatrix::zeros(10, 4);
        let mut b = DVector::zeros(10);
        for i in 0..4 {
            a[(i, i)] = -1.0;
            a[(4 + i, i)] = 1.0;
            b[4 + i] = 15.0;
        }
        (a[(8, 0)], a[(8, 1)], b[8]) = (1.0, 1.0, 20.0);
        (a[(9, 2)], a[(9, 3)], b[9]) = (1.0, 2.0, 30.0);
        let qp = Qp { h, g, a, b };
        let exact = qp.h.clone().lu().solve(&(-&qp.g)).unwrap();
        assert!(qp.max_violation(&exact) < 0.0 || qp.max_violation(&exact) == 0.0);
        assert!(qp.solve().unwrap().method == QpMethod::ActiveSet);
        // Clarabel itself, as set here, finds it too.
        let s = qp.solve_constrained().unwrap();
        assert!((&s.v - &exact).amax() < 1e-6, "{} vs {}", s.v, exact);
        assert_eq!((s.status, s.attempts), (QpStatus::Solved, 1));
        // Clarabel's own default settings on the unscaled problem still fail on it.
        let failed = DefaultSettings::<f64> {
            verbose: false,
            ..DefaultSettings::default()
        };
        let unit = Scaling {
            d: vec![1.0; 4],
            r: vec![1.0; 10],
            c: 1.0,
        };
        assert_eq!(
            qp.solve_scaled(&unit, failed).unwrap().status,
            QpStatus::Failed
        );
    }

    #[test]
    fn a_used_up_allowance_fixes_its_doses_at_zero_and_the_rest_is_solved() {
        // Two doses, a box of 15 mg each, and a day row v0 ≤ 2.9e-11 (what rounding left of
        // the day's allowance): both attempts failed on this before the presolve.
        let h = DMatrix::from_row_slice(2, 2, &[9.4, 2.0, 2.0, 8.0]);
        let g = DVector::from_column_slice(&[-35.5, -40.0]);
        let mut a = DMatrix::zeros(5, 2);
        let mut b = DVector::zeros(5);
        for i in 0..2 {
            a[(i, i)] = -1.0;
            a[(2 + i, i)] = 1.0;
            b[2 + i] = 15.0;
        }
        a[(4, 0)] = 1.0;
        b[4] = 2.9e-11;
        let qp = Qp { h, g, a, b };
        let s = qp.solve().unwrap();
        // v0 = 0; v1 minimizes 4·v1² − 40·v1: 5 mg.
        assert_eq!(s.v[0], 0.0);
        assert!((s.v[1] - 5.0).abs() < 1e-8, "{}", s.v);
        assert_eq!(s.status, QpStatus::Solved);
        // Everything fixed: the zero answer without a solve.
        let mut all = qp.clone();
        all.a[(4, 1)] = 1.0;
        let s = all.solve().unwrap();
        assert_eq!((s.v.amax(), s.iterations), (0.0, 0));
    }

    #[test]
    fn non_finite_data_is_an_error_not_a_solution() {
        let mut qp = sample_qp(1);
        qp.g[0] = f64::NAN;
        assert!(qp.solve().is_err());
    }
}
