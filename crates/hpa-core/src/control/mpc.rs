//! The QP of one MPC decision.
//!
//! At sample k, with the filtered estimate z(k|k), the prediction over j = 1..Np is
//! ŷ(k+j) = c·A^j·z + Σ_{i<j} c·A^{j−1−i}·(B·D(k+i) + w(k+i)). The decision variables are the
//! doses at the dosing opportunities among samples k..k+Np−1; the first Nc are free and later
//! ones repeat the last free one (MATLAB-style blocking). Cost: Σ_j w_y·(ŷ(k+j) − r(t_{k+j}))²
//! plus w_u·Σ D². Constraints: 0 ≤ D ≤ max per dose, and for every calendar day in the horizon the
//! doses already given that day plus the planned ones ≤ the daily maximum.

use std::ops::AddAssign;

use nalgebra::{DMatrix, DVector};

use super::qp::Qp;
use super::settings::ControllerSettings;
use crate::control::estimator::Kalman;

/// The QP of one decision with the bookkeeping to read it back.
#[derive(Debug, Clone)]
pub struct MpcProblem {
    pub qp: Qp,
    /// Decision index used by each dosing opportunity in the horizon (blocking).
    pub blocking: Vec<usize>,
    /// Offsets (samples from k) of the opportunities.
    pub opportunity_offsets: Vec<usize>,
    /// Upper bound of each decision variable [mg].
    pub upper: Vec<f64>,
}

/// What one decision needs to know about the horizon.
#[derive(Debug, Clone)]
pub struct HorizonData<'a> {
    /// Known term w(k+i) of the design states, i = 0..Np−1.
    pub known: Vec<&'a DVector<f64>>,
    /// Reference minus x_op cortisol at k+j, j = 1..Np.
    pub r_dev: Vec<f64>,
    /// Offsets i in 0..Np of dosing opportunities (0 first: the current sample).
    pub opportunity_offsets: Vec<usize>,
    /// Calendar day (0-based) of each opportunity.
    pub opportunity_days: Vec<usize>,
    /// Calendar day of sample k and the doses already given on it [mg].
    pub current_day: usize,
    pub given_today_mg: f64,
    /// (calendar day, what must still be given that day [mg]) for the days with a daily minimum
    /// whose remaining opportunities all lie in the horizon.
    pub day_minimums: Vec<(usize, f64)>,
}

/// Build the QP for the estimate in `kal` and the horizon data `h`.
pub fn build_problem(kal: &Kalman, cfg: &ControllerSettings, h: &HorizonData) -> MpcProblem {
    let np = h.r_dev.len();
    // Free response, and the Markov parameters c A^l b: each product into the other of two
    // vectors, without a new one per step of the horizon.
    let (mut z, mut next) = (kal.z.clone(), kal.z.clone());
    let mut free = DVector::zeros(np);
    for j in 0..np {
        kal.a.mul_to(&z, &mut next);
        std::mem::swap(&mut z, &mut next);
        z.rows_mut(0, h.known[j].len()).add_assign(h.known[j]);
        free[j] = kal.c.dot(&z);
    }
    let mut markov = vec![0.0; np];
    let (mut v, mut next) = (kal.b.clone(), kal.b.clone());
    for m in markov.iter_mut() {
        *m = kal.c.dot(&v);
        kal.a.mul_to(&v, &mut next);
        std::mem::swap(&mut v, &mut next);
    }
    let n_opp = h.opportunity_offsets.len();
    let nv = n_opp.min(cfg.control_horizon).max(1);
    let blocking: Vec<usize> = (0..n_opp).map(|o| o.min(nv - 1)).collect();
    // Response of the outputs to the decision variables: Gv (np × nv).
    let mut gv = DMatrix::zeros(np, nv);
    for (o, &i) in h.opportunity_offsets.iter().enumerate() {
        for j in (i + 1)..=np {
            gv[(j - 1, blocking[o])] += markov[j - 1 - i];
        }
    }
    let mut mtm = DMatrix::zeros(nv, nv);
    for &b in &blocking {
        mtm[(b, b)] += 1.0;
    }
    let e = &free - DVector::from_column_slice(&h.r_dev);
    let hmat = (gv.transpose() * &gv * cfg.w_y + mtm * cfg.w_u) * 2.0;
    let g = gv.transpose() * e * (2.0 * cfg.w_y);
    let (a, b) = constraints(cfg, h, &blocking, nv);
    MpcProblem {
        qp: Qp { h: hmat, g, a, b },
        blocking,
        opportunity_offsets: h.opportunity_offsets.clone(),
        upper: vec![cfg.max_dose_mg; nv],
    }
}

/// Constraints `A v ≤ b`: −v ≤ 0, v ≤ max per dose, and one row per calendar day in the horizon
/// (given that day + planned ≤ daily max) unless the per-dose bounds already imply it. Such a
/// row is redundant, and one that coincides with a bound (a day with one free dose, `2·v ≤ 30`
/// beside `v ≤ 15`) makes the optimum degenerate: Clarabel then stalled at its iteration limit.
fn constraints(
    cfg: &ControllerSettings,
    h: &HorizonData,
    blocking: &[usize],
    nv: usize,
) -> (DMatrix<f64>, DVector<f64>) {
    let mut days: Vec<usize> = h.opportunity_days.clone();
    days.dedup();
    let mut rows: Vec<(Vec<f64>, f64)> = vec![];
    for &d in &days {
        let mut row = vec![0.0; nv];
        for (o, &od) in h.opportunity_days.iter().enumerate() {
            if od == d {
                row[blocking[o]] += 1.0;
            }
        }
        let given = if d == h.current_day {
            h.given_today_mg
        } else {
            0.0
        };
        // What rounding leaves of a used-up allowance (1e-11 mg) is nothing.
        let left = cfg.daily_max_mg - given;
        let bound = if left < 1e-6 { 0.0 } else { left };
        if row.iter().sum::<f64>() * cfg.max_dose_mg > bound {
            rows.push((row, bound));
        }
    }
    // Daily minimums: −(given that day + planned) ≤ −minimum.
    for &(d, need) in &h.day_minimums {
        if need > 0.0 {
            let mut row = vec![0.0; nv];
            for (o, &od) in h.opportunity_days.iter().enumerate() {
                if od == d {
                    row[blocking[o]] -= 1.0;
                }
            }
            rows.push((row, -need));
        }
    }
    let m = 2 * nv + rows.len();
    let mut a = DMatrix::zeros(m, nv);
    let mut b = DVector::zeros(m);
    for i in 0..nv {
        a[(i, i)] = -1.0;
        a[(nv + i, i)] = 1.0;
        b[nv + i] = cfg.max_dose_mg;
    }
    for (r, (row, bound)) in rows.into_iter().enumerate() {
        for (j, v) in row.into_iter().enumerate() {
            a[(2 * nv + r, j)] = v;
        }
        b[2 * nv + r] = bound;
    }
    (a, b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::estimator::EstimatorConfig;
    use crate::design::linearize::{linearize_at, linearize_untreated, treated_operating_point};
    use crate::dosing::DoseModel;
    use crate::patient::{Patient, Preset};

    /// A horizon of 30 samples from 08:00 of day 1 with opportunities at 08, 14, 20 and 08 next
    /// day, 5 mg already given today, a reference of 10 µg/dL, known terms of the design model.
    fn setup(
        treated: bool,
    ) -> (
        Kalman,
        ControllerSettings,
        Vec<DVector<f64>>,
        HorizonData<'static>,
    ) {
        let p = Patient::preset(Preset::Primary);
        let design = if treated {
            let (x, u) = treated_operating_point(&p, 10.0, 30.0 / 1440.0).unwrap();
            linearize_at(&p, x, u, DoseModel::Bolus, 60.0).unwrap()
        } else {
            linearize_untreated(&p, DoseModel::Bolus, 60.0).unwrap()
        };
        let mut kal = Kalman::new(&design, &EstimatorConfig::default()).unwrap();
        kal.z[2] = -3.0; // cortisol 3 µg/dL below the operating point
        kal.z[3] = 0.4; // and a disturbance
        let cfg = ControllerSettings::recommended();
        let known: Vec<DVector<f64>> = (0..30)
            .map(|i| design.known_input(&p, 480.0 + 60.0 * i as f64, treated, treated))
            .collect();
        let h = HorizonData {
            known: vec![],
            r_dev: (1..=30).map(|_| 10.0 - design.x_op[2]).collect(),
            opportunity_offsets: vec![0, 6, 12, 24],
            opportunity_days: vec![0, 0, 0, 1],
            current_day: 0,
            given_today_mg: 5.0,
            day_minimums: vec![],
        };
        (kal, cfg, known, h)
    }

    #[test]
    fn qp_cost_equals_the_simulated_linear_prediction() {
        for treated in [false, true] {
            let (kal, cfg, known, mut h) = setup(treated);
            h.known = known.iter().collect();
            let pr = build_problem(&kal, &cfg, &h);
            // Independent: step the augmented model with the doses and sum the squared errors.
            let cost = |doses: &[f64]| {
                let mut z = kal.z.clone();
                let mut c = 0.0;
                for j in 0..30 {
                    let d = h
                        .opportunity_offsets
                        .iter()
                        .position(|&o| o == j)
                        .map_or(0.0, |o| doses[o]);
                    let mut zn = &kal.a * &z + &kal.b * d;
                    for i in 0..known[j].len() {
                        zn[i] += known[j][i];
                    }
                    z = zn;
                    let e = kal.c.dot(&z) - h.r_dev[j];
                    c += e * e;
                }
                c + cfg.w_u * doses.iter().map(|d| d * d).sum::<f64>()
            };
            let base = cost(&[0.0; 4]);
            for v in [
                [5.0, 0.0, 10.0, 2.0],
                [15.0, 7.5, 2.5, 1.0],
                [1.0, 2.0, 3.0, 4.0],
            ] {
                // Nc = 6 ≥ 4 opportunities: no blocking, decision i = opportunity i.
                let vv = DVector::from_column_slice(&v);
                let want = cost(&v) - base;
                let got = pr.qp.objective(&vv);
                assert!(
                    (got - want).abs() < 1e-9 * (1.0 + want.abs()),
                    "treated={treated}: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn mpc_qp_optimum_meets_kkt_and_the_day_limits() {
        let (kal, cfg, known, mut h) = setup(true);
        h.known = known.iter().collect();
        let pr = build_problem(&kal, &cfg, &h);
        let s = pr.qp.solve().unwrap();
        let (stat, viol, comp, neg) = pr.qp.kkt_errors(&s.v, &s.dual);
        let scale = pr.qp.g.amax().max(1.0);
        assert!(
            stat < 1e-6 * scale && viol < 1e-7 && comp < 1e-6 * scale && neg < 1e-9,
            "{stat} {viol} {comp} {neg}"
        );
        // Today: 5 mg given + doses at 08, 14, 20 ≤ 30; tomorrow's 08:00 ≤ 30 on its own.
        assert!(s.v[0] + s.v[1] + s.v[2] <= 25.0 + 1e-7);
        assert!(s.v.iter().all(|d| *d >= -1e-9 && *d <= 15.0 + 1e-9));
    }

    #[test]
    fn blocking_repeats_the_last_free_dose_in_both_cost_and_day_sums() {
        let (kal, mut cfg, known, mut h) = setup(false);
        h.known = known.iter().collect();
        cfg.control_horizon = 2;
        let pr = build_problem(&kal, &cfg, &h);
        assert_eq!(pr.blocking, vec![0, 1, 1, 1]);
        assert_eq!(pr.qp.g.len(), 2);
        // Day 1 row: v0 + 2·v1 ≤ 25 (the 14:00 and 20:00 doses are both v1).
        let day1 = (0..pr.qp.b.len()).find(|&r| pr.qp.b[r] == 25.0).unwrap();
        assert_eq!((pr.qp.a[(day1, 0)], pr.qp.a[(day1, 1)]), (1.0, 2.0));
    }
}
