//! The MPC: settings with the `paper` and `recommended` presets, and the QP of one decision.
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
use super::quantize::Quantize;
use crate::control::estimator::{EstimatorConfig, Kalman};
use crate::design::linearize::check_ts;
use crate::dosing::{DoseModel, MAX_INPUT_DOSE_MG, format_clock};
use crate::error::{HpaError, Result, Setting};
use crate::model::State;

/// Where the design model is linearized.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OperatingPointChoice {
    /// The untreated equilibrium of the circadian-averaged model (the paper).
    Untreated,
    /// The equilibrium of the averaged model under the constant input that holds the reference's
    /// daily mean cortisol (capped at the daily maximum spread over the day).
    ReferenceMean,
}

impl OperatingPointChoice {
    /// Name for summaries.
    pub fn name(self) -> &'static str {
        match self {
            OperatingPointChoice::Untreated => "untreated equilibrium",
            OperatingPointChoice::ReferenceMean => "treated equilibrium at the reference mean",
        }
    }
}

/// Everything the closed loop needs besides the patient, the reference and the number of days.
/// Build it from a preset and override any field.
#[derive(Debug, Clone, PartialEq)]
pub struct MpcConfig {
    /// Name of the preset it started from (`paper`, `recommended`).
    pub preset: String,
    /// Sample time Ts [min]; must divide 1440.
    pub ts_min: f64,
    /// Prediction horizon Np [samples].
    pub horizon: usize,
    /// Control horizon Nc [free dosing opportunities].
    pub control_horizon: usize,
    /// Weight on the squared output error [1/(µg/dL)²].
    pub w_y: f64,
    /// Weight on the squared doses [1/mg²].
    pub w_u: f64,
    pub quantize: Quantize,
    /// Tablet step q [mg].
    pub dose_step_mg: f64,
    /// Largest single dose [mg].
    pub max_dose_mg: f64,
    /// Largest total per calendar day [mg].
    pub daily_max_mg: f64,
    /// Dosing clock times [min after midnight], each a multiple of Ts.
    pub dose_times_min: Vec<f64>,
    pub dose_model: DoseModel,
    pub operating_point: OperatingPointChoice,
    /// Include f(x_op, C̄) in the prediction (needed off an untreated equilibrium).
    pub affine_term: bool,
    /// Include the known circadian deviation C(t) − C̄ in the prediction.
    pub circadian_feedforward: bool,
    pub estimator: EstimatorConfig,
    /// Clock times at which cortisol is measured [min]; `None` = every sample (the paper).
    pub measurement_times_min: Option<Vec<f64>>,
    /// Standard deviation of Gaussian assay noise [µg/dL] (0 = none).
    pub assay_noise_sd_ug_dl: f64,
    /// Seed of the assay noise.
    pub noise_seed: u64,
    /// Initial plant state; `None` = the untreated equilibrium (the paper).
    pub initial_state: Option<State>,
    /// Cap on the nodes of one `exact` search (beyond it: `round`, noted).
    pub max_exact_nodes: usize,
}

/// Longest prediction horizon accepted [min] (7 days).
pub const MAX_HORIZON_MIN: f64 = 7.0 * 1440.0;

impl MpcConfig {
    /// The seed's controller: Ts 60 min, Np 10, Nc 4, linearized at the untreated equilibrium,
    /// MATLAB-like estimator, w_y 1, w_u 0, `round` to 5 mg, 15 mg per dose, 30 mg per day,
    /// doses at 08:00/14:00/20:00, bolus dose model, start at the untreated equilibrium.
    pub fn paper() -> Self {
        MpcConfig {
            preset: "paper".into(),
            ts_min: 60.0,
            horizon: 10,
            control_horizon: 4,
            w_y: 1.0,
            w_u: 0.0,
            quantize: Quantize::Round,
            dose_step_mg: 5.0,
            max_dose_mg: 15.0,
            daily_max_mg: 30.0,
            dose_times_min: vec![480.0, 840.0, 1200.0],
            dose_model: DoseModel::Bolus,
            operating_point: OperatingPointChoice::Untreated,
            affine_term: false,
            circadian_feedforward: false,
            estimator: EstimatorConfig::default(),
            measurement_times_min: None,
            assay_noise_sd_ug_dl: 0.0,
            noise_seed: 1,
            initial_state: None,
            max_exact_nodes: 2_000_000,
        }
    }

    /// The recommended design (see docs/mpc.md for the measurements behind it): the paper's
    /// limits and timing, but linearized at the treated operating point with the affine and
    /// circadian terms in the prediction, a 30-hour horizon that sees the night, 6 free doses,
    /// and the exact quantized optimum.
    pub fn recommended() -> Self {
        MpcConfig {
            preset: "recommended".into(),
            horizon: 30,
            control_horizon: 6,
            quantize: Quantize::Exact,
            operating_point: OperatingPointChoice::ReferenceMean,
            affine_term: true,
            circadian_feedforward: true,
            ..MpcConfig::paper()
        }
    }

    /// A preset by name.
    pub fn preset(name: &str) -> Result<Self> {
        match name {
            "paper" => Ok(Self::paper()),
            "recommended" => Ok(Self::recommended()),
            _ => Err(HpaError::setting(
                Setting::Preset,
                format!("`{name}`; expected paper or recommended"),
            )),
        }
    }

    /// Check every field; the error names the setting ([`Setting`]).
    pub fn validate(&self) -> Result<()> {
        check_ts(self.ts_min)?;
        if self.horizon == 0 || self.horizon as f64 * self.ts_min > MAX_HORIZON_MIN {
            return Err(HpaError::setting(
                Setting::Horizon,
                format!(
                    "{} samples of {} min; expected 1 to {} samples (at most 7 days)",
                    self.horizon,
                    self.ts_min,
                    (MAX_HORIZON_MIN / self.ts_min) as usize
                ),
            ));
        }
        if self.control_horizon == 0 || self.control_horizon > 64 {
            return Err(HpaError::setting(
                Setting::ControlHorizon,
                format!("{}; expected 1 to 64 free doses", self.control_horizon),
            ));
        }
        if !(self.w_y.is_finite() && self.w_y > 0.0) {
            return Err(HpaError::setting(
                Setting::WY,
                format!("{}; expected a weight > 0", self.w_y),
            ));
        }
        if !(self.w_u.is_finite() && self.w_u >= 0.0) {
            return Err(HpaError::setting(
                Setting::WU,
                format!("{}; expected a weight >= 0", self.w_u),
            ));
        }
        if !(self.dose_step_mg.is_finite()
            && self.dose_step_mg > 0.0
            && self.dose_step_mg <= MAX_INPUT_DOSE_MG)
        {
            return Err(HpaError::setting(
                Setting::DoseStepMg,
                format!(
                    "{} mg; expected a step > 0 and at most {MAX_INPUT_DOSE_MG} mg",
                    self.dose_step_mg
                ),
            ));
        }
        for (flag, v) in [
            (Setting::MaxDoseMg, self.max_dose_mg),
            (Setting::DailyMaxMg, self.daily_max_mg),
        ] {
            if !(v.is_finite() && (0.0..=MAX_INPUT_DOSE_MG).contains(&v)) {
                return Err(HpaError::setting(
                    flag,
                    format!("{v} mg; expected 0 to {MAX_INPUT_DOSE_MG} mg"),
                ));
            }
        }
        check_clock_list(Setting::DoseTimes, &self.dose_times_min, self.ts_min)?;
        if self.dose_times_min.is_empty() {
            return Err(HpaError::setting(
                Setting::DoseTimes,
                "no dosing time; expected at least one HH:MM",
            ));
        }
        if let Some(m) = &self.measurement_times_min {
            check_clock_list(Setting::MeasureTimes, m, self.ts_min)?;
        }
        if !(self.assay_noise_sd_ug_dl.is_finite()
            && (0.0..=100.0).contains(&self.assay_noise_sd_ug_dl))
        {
            return Err(HpaError::setting(
                Setting::NoiseSd,
                format!("{} µg/dL; expected 0 to 100", self.assay_noise_sd_ug_dl),
            ));
        }
        if let Some(x) = self.initial_state
            && !x.iter().all(|v| v.is_finite() && *v >= 0.0)
        {
            return Err(HpaError::setting(
                Setting::Initial,
                format!("{x:?}; expected finite concentrations >= 0"),
            ));
        }
        Ok(())
    }
}

fn check_clock_list(flag: Setting, times: &[f64], ts_min: f64) -> Result<()> {
    for (i, &t) in times.iter().enumerate() {
        if !(t.is_finite() && (0.0..1440.0).contains(&t)) {
            return Err(HpaError::setting(
                flag,
                format!("{t} min; expected a clock time 00:00–23:59"),
            ));
        }
        if t % ts_min != 0.0 {
            return Err(HpaError::setting(
                flag,
                format!(
                    "{} is not on the {ts_min}-min sample grid; expected multiples of the sample time Ts",
                    format_clock(t)
                ),
            ));
        }
        if times[..i].contains(&t) {
            return Err(HpaError::setting(
                flag,
                format!("{} is given twice", format_clock(t)),
            ));
        }
    }
    Ok(())
}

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
}

/// Build the QP for the estimate in `kal` and the horizon data `h`.
pub fn build_problem(kal: &Kalman, cfg: &MpcConfig, h: &HorizonData) -> MpcProblem {
    let np = h.r_dev.len();
    // Free response.
    let mut z = kal.z.clone();
    let mut free = DVector::zeros(np);
    for j in 0..np {
        let mut zn = &kal.a * &z;
        zn.rows_mut(0, h.known[j].len()).add_assign(h.known[j]);
        z = zn;
        free[j] = kal.c.dot(&z);
    }
    // Markov parameters c A^l b.
    let mut markov = vec![0.0; np];
    let mut v = kal.b.clone();
    for m in markov.iter_mut() {
        *m = kal.c.dot(&v);
        v = &kal.a * v;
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
    // Constraints: −v ≤ 0, v ≤ max, day sums.
    let mut days: Vec<usize> = h.opportunity_days.clone();
    days.dedup();
    let m = 2 * nv + days.len();
    let mut a = DMatrix::zeros(m, nv);
    let mut b = DVector::zeros(m);
    for i in 0..nv {
        a[(i, i)] = -1.0;
        a[(nv + i, i)] = 1.0;
        b[nv + i] = cfg.max_dose_mg;
    }
    for (r, &d) in days.iter().enumerate() {
        for (o, &od) in h.opportunity_days.iter().enumerate() {
            if od == d {
                a[(2 * nv + r, blocking[o])] += 1.0;
            }
        }
        let given = if d == h.current_day {
            h.given_today_mg
        } else {
            0.0
        };
        b[2 * nv + r] = (cfg.daily_max_mg - given).max(0.0);
    }
    MpcProblem {
        qp: Qp { h: hmat, g, a, b },
        blocking,
        opportunity_offsets: h.opportunity_offsets.clone(),
        upper: vec![cfg.max_dose_mg; nv],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::equilibrium::equilibrium;
    use crate::design::linearize::{linearize_at, linearize_untreated, treated_operating_point};
    use crate::patient::{Patient, Preset};

    /// A horizon of 30 samples from 08:00 of day 1 with opportunities at 08, 14, 20 and 08 next
    /// day, 5 mg already given today, a reference of 10 µg/dL, known terms of the design model.
    fn setup(treated: bool) -> (Kalman, MpcConfig, Vec<DVector<f64>>, HorizonData<'static>) {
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
        let cfg = MpcConfig::recommended();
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

    #[test]
    fn paper_preset_is_the_seed_controller() {
        let c = MpcConfig::paper();
        assert_eq!((c.ts_min, c.horizon, c.control_horizon), (60.0, 10, 4));
        assert_eq!((c.w_y, c.w_u, c.quantize), (1.0, 0.0, Quantize::Round));
        assert_eq!(
            (c.dose_step_mg, c.max_dose_mg, c.daily_max_mg),
            (5.0, 15.0, 30.0)
        );
        assert_eq!(c.dose_times_min, vec![480.0, 840.0, 1200.0]);
        assert_eq!(
            (c.dose_model, c.operating_point),
            (DoseModel::Bolus, OperatingPointChoice::Untreated)
        );
        assert!(!c.affine_term && !c.circadian_feedforward && c.measurement_times_min.is_none());
        assert_eq!(c.estimator, EstimatorConfig::default());
        // Linearized at the untreated equilibrium.
        let p = Patient::preset(Preset::Secondary);
        let r = crate::closed_loop::run_closed_loop(
            &p,
            &c,
            &crate::control::reference::Reference::Constant(10.0),
            1,
        )
        .unwrap();
        assert_eq!(r.operating_point, equilibrium(&p).unwrap().state);
        assert_eq!(r.trajectory.x[0], equilibrium(&p).unwrap().state);
        assert!(c.validate().is_ok() && MpcConfig::recommended().validate().is_ok());
        assert!(
            MpcConfig::preset("fast")
                .unwrap_err()
                .to_string()
                .contains("`fast`")
        );
    }
}
