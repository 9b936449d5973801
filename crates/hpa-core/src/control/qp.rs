//! Dense convex QPs `min ½ vᵀHv + gᵀv  s.t.  A v ≤ b`, solved by Clarabel (an interior-point
//! conic solver). The status is always checked; a solution is returned only when Clarabel says
//! `Solved` (or `AlmostSolved` with the constraints verified to 1e-7).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
use nalgebra::{DMatrix, DVector};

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

/// A solved QP.
#[derive(Debug, Clone)]
pub struct QpSolution {
    pub v: DVector<f64>,
    /// Multipliers of `A v ≤ b` (≥ 0).
    pub dual: DVector<f64>,
    pub iterations: u32,
    pub solve_time_s: f64,
}

impl Qp {
    /// ½ vᵀHv + gᵀv.
    pub fn objective(&self, v: &DVector<f64>) -> f64 {
        0.5 * v.dot(&(&self.h * v)) + self.g.dot(v)
    }

    /// Largest violation max(0, A v − b).
    pub fn max_violation(&self, v: &DVector<f64>) -> f64 {
        (&self.a * v - &self.b)
            .iter()
            .fold(0.0f64, |m, x| m.max(*x))
    }

    /// KKT errors at (v, λ): (‖Hv + g + Aᵀλ‖∞, max violation, max|λᵢ·(bᵢ − Aᵢv)|, max(−λ)).
    pub fn kkt_errors(&self, v: &DVector<f64>, lambda: &DVector<f64>) -> (f64, f64, f64, f64) {
        let stat = (&self.h * v + &self.g + self.a.transpose() * lambda).amax();
        let slack = &self.b - &self.a * v;
        let comp = lambda
            .iter()
            .zip(slack.iter())
            .fold(0.0f64, |m, (l, s)| m.max((l * s).abs()));
        let neg = lambda.iter().fold(0.0f64, |m, l| m.max(-l));
        (stat, self.max_violation(v), comp, neg)
    }

    /// Solve with Clarabel.
    pub fn solve(&self) -> Result<QpSolution> {
        let n = self.g.len();
        let m = self.b.len();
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
        let (mut pi, mut pj, mut pv) = (vec![], vec![], vec![]);
        for j in 0..n {
            for i in 0..=j {
                let x = 0.5 * (self.h[(i, j)] + self.h[(j, i)]);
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
                    av.push(self.a[(i, j)]);
                }
            }
        }
        let a = CscMatrix::new_from_triplets(m, n, ai, aj, av);
        let settings = DefaultSettings::<f64> {
            verbose: false,
            ..DefaultSettings::default()
        };
        let cones = [NonnegativeConeT(m)];
        let mut solver = DefaultSolver::new(
            &p,
            self.g.as_slice(),
            &a,
            self.b.as_slice(),
            &cones,
            settings,
        )
        .map_err(|e| HpaError::numerical("QP (Clarabel)", format!("setup: {e}")))?;
        solver.solve();
        let sol = &solver.solution;
        let v = DVector::from_vec(sol.x.clone());
        let ok = match sol.status {
            SolverStatus::Solved => true,
            SolverStatus::AlmostSolved => self.max_violation(&v) <= 1e-7,
            _ => false,
        };
        if !ok || !v.iter().all(|x| x.is_finite()) {
            return Err(HpaError::numerical(
                "QP (Clarabel)",
                format!(
                    "status {:?} after {} iterations",
                    sol.status, sol.iterations
                ),
            ));
        }
        Ok(QpSolution {
            v,
            dual: DVector::from_vec(sol.z.clone()),
            iterations: sol.iterations,
            solve_time_s: sol.solve_time,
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
        for seed in 0..20 {
            let qp = sample_qp(seed);
            let s = qp.solve().unwrap();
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
    }

    #[test]
    fn non_finite_data_is_an_error_not_a_solution() {
        let mut qp = sample_qp(1);
        qp.g[0] = f64::NAN;
        assert!(qp.solve().is_err());
    }
}
