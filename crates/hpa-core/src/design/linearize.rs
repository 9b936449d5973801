//! The design model of the controller (seed section 4.1, eqs. 5–6): the circadian-averaged model
//! linearized at an operating point and discretized exactly with a zero-order hold.
//!
//! Deviation variables δx = x − x_op (CRH, ACTH pg/mL, cortisol µg/dL), plus the gut content g
//! [mg] under the oral dose model (a fourth design state). Over one sample interval of Ts min
//!
//! δx(k+1) = Ad·(δx(k) + b_imp·D(k)) + w(k),   y(k) = c·δx(k)   (measured cortisol − x_op,3)
//!
//! with Ad = e^{A·Ts} and a dose of D mg given at the start of the interval entering as an impulse
//! b_imp (bolus: kappa·e3; oral: F·e_gut), so Bd = Ad·b_imp. The known term w(k) = Γ·v(k),
//! Γ = ∫₀^Ts e^{Aτ}dτ, comes from the exact ZOH of the augmented matrix
//! `expm([A I; 0 0]·Ts) = [Ad Γ; 0 I]` and holds what the paper leaves out: f(x_op, C̄) when the
//! operating point is not an equilibrium of the untreated patient, and the circadian deviation
//! C(t) − C̄ on the CRH equation (averaged over the interval). The paper linearizes at the
//! untreated equilibrium, where f(x_op, C̄) = 0, and ignores C(t) − C̄: w(k) = 0.

use std::cell::RefCell;
use std::collections::HashMap;

use nalgebra::{DMatrix, DVector};

use crate::design::equilibrium::equilibrium_with_input;
use crate::dosing::DoseModel;
use crate::error::{HpaError, Result, Setting};
use crate::model::circadian::{Circadian, DAY_MIN};
use crate::model::{CORTISOL, CRH, State};
use crate::patient::Patient;

/// The discrete design model at one operating point.
#[derive(Debug, Clone)]
pub struct DesignModel {
    /// Dose model the design model was built for (3 states bolus, 4 oral).
    pub dose_model: DoseModel,
    /// Sample time Ts [min].
    pub ts_min: f64,
    /// Operating point `[CRH, ACTH, cortisol]`.
    pub x_op: State,
    /// Constant cortisol input [µg/dL/min] that makes `x_op` an equilibrium (0 if untreated).
    pub u_op_ug_dl_per_min: f64,
    /// Daily mean C̄ of the circadian drive used for the averaged model.
    pub circadian_mean: f64,
    /// Continuous Jacobian A of the design states [1/min].
    pub a: DMatrix<f64>,
    /// Ad = e^{A·Ts}.
    pub ad: DMatrix<f64>,
    /// Γ = ∫₀^Ts e^{Aτ}dτ [min].
    pub gamma: DMatrix<f64>,
    /// Bd = Ad·b_imp: deviation at the next sample per mg given at this sample.
    pub bd: DVector<f64>,
    /// Output row c (cortisol).
    pub c: DVector<f64>,
    /// f(x_op, C̄) of the design states [units per min] (0 at an untreated equilibrium).
    pub f_op: DVector<f64>,
}

impl DesignModel {
    /// Number of design states (3 bolus, 4 oral).
    pub fn n(&self) -> usize {
        self.ad.nrows()
    }

    /// Known term w for the interval starting at `t0_min`: Γ·(f(x_op) [if `affine`] +
    /// e_CRH·(mean of C over the interval − C̄) [if `circadian`]).
    pub fn known_input(
        &self,
        patient: &Patient,
        t0_min: f64,
        affine: bool,
        circadian: bool,
    ) -> DVector<f64> {
        let mut v = DVector::zeros(self.n());
        if affine {
            v += &self.f_op;
        }
        if circadian {
            v[CRH] +=
                circadian_mean_over(&patient.circadian, t0_min, self.ts_min) - self.circadian_mean;
        }
        &self.gamma * v
    }
}

/// Mean of the drive `c` over `[t0, t0 + len]` [min] ([`interval_mean`]). The means of the
/// last drive and length are kept per thread by their start, up to [`KEPT_MEANS`] of them: a
/// population shares one drive, and every controller designed on it asks for the same hours.
fn circadian_mean_over(c: &Circadian, t0_min: f64, len_min: f64) -> f64 {
    type Kept = Option<(Circadian, u64, HashMap<u64, f64>)>;
    thread_local! {
        static KEPT: RefCell<Kept> = const { RefCell::new(None) };
    }
    let (len, t0) = (len_min.to_bits(), t0_min.to_bits());
    KEPT.with_borrow_mut(|kept| {
        let means = match kept {
            Some((kc, kl, means)) if kc == c && *kl == len => means,
            _ => &mut kept.insert((c.clone(), len, HashMap::new())).2,
        };
        if let Some(&m) = means.get(&t0) {
            return m;
        }
        let m = interval_mean(|t| c.value(t), t0_min, len_min);
        if means.len() == KEPT_MEANS {
            means.clear();
        }
        means.insert(t0, m);
        m
    })
}

/// The most interval means of the drive [`circadian_mean_over`] keeps: two days of 1-minute
/// samples, so that a design at any sample time asks only for means it has kept.
const KEPT_MEANS: usize = 2 * DAY_MIN as usize;

/// Mean of `f` over `[t0, t0 + len]` by composite Simpson with about one node per minute.
pub(crate) fn interval_mean(f: impl Fn(f64) -> f64, t0: f64, len: f64) -> f64 {
    let n = 2 * ((len / 2.0).ceil() as usize).max(1);
    let h = len / n as f64;
    let mut s = f(t0) + f(t0 + len);
    for i in 1..n {
        s += f(t0 + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    s * h / 3.0 / len
}

/// Continuous Jacobian of the design states at `x_op` (circadian-averaged, an empty gut: the
/// input between doses is the gut's absorption, itself a design state), 3×3 or 4×4.
pub fn continuous_jacobian(patient: &Patient, x_op: &State, dose_model: DoseModel) -> DMatrix<f64> {
    let j = patient.jacobian_at(x_op, patient.circadian.daily_mean(), 0.0);
    let n = dose_model.design_states();
    let mut a = DMatrix::zeros(n, n);
    for r in 0..3 {
        for c in 0..3 {
            a[(r, c)] = j[r][c];
        }
    }
    if dose_model.has_gut() {
        let ka = patient.dose.ka;
        a[(CORTISOL, 3)] = patient.dose.kappa * ka * patient.input_sensitivity(x_op[CORTISOL]);
        a[(3, 3)] = -ka;
    }
    a
}

/// Exact zero-order-hold discretization: `expm([A I; 0 0]·Ts) = [Ad Γ; 0 I]`, returns (Ad, Γ).
/// Refuses an `A·Ts` whose 1-norm exceeds [`MAX_ZOH_NORM`]: the matrix exponential's scaling
/// and squaring would take about log2 of it squarings, without end once its powers overflow.
pub fn zoh(a: &DMatrix<f64>, ts_min: f64) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    let n = a.nrows();
    let mut m = DMatrix::zeros(2 * n, 2 * n);
    m.view_mut((0, 0), (n, n)).copy_from(&(a * ts_min));
    m.view_mut((0, n), (n, n))
        .copy_from(&(DMatrix::identity(n, n) * ts_min));
    let norm = m.column_iter().map(|c| c.abs().sum()).fold(0.0, f64::max);
    if !(norm <= MAX_ZOH_NORM && m.iter().all(|v| v.is_finite())) {
        return Err(HpaError::numerical(
            "ZOH discretization",
            format!(
                "the rates times Ts = {ts_min} min reach {norm:e} (at most {MAX_ZOH_NORM:e}): the \
                 patient's parameters are outside the range the model can be linearized in"
            ),
        ));
    }
    let e = m.exp();
    Ok((
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, n)).into_owned(),
    ))
}

/// Largest 1-norm of `[A I; 0 0]·Ts` [`zoh`] takes: rates of 10^12 per sample, some 40
/// squarings, far beyond any patient's (the fastest, CRH's decay, is 0.127 /min).
pub const MAX_ZOH_NORM: f64 = 1e12;

/// Check a sample time: it must divide the day so that sample k falls at the same clock every day.
pub fn check_ts(ts_min: f64) -> Result<f64> {
    let ok = ts_min.is_finite()
        && (1.0..=DAY_MIN).contains(&ts_min)
        && ts_min.fract() == 0.0
        && (DAY_MIN % ts_min) == 0.0;
    if ok {
        Ok(ts_min)
    } else {
        Err(HpaError::setting(
            Setting::TsMin,
            format!(
                "{ts_min} min; expected a whole number of minutes that divides 1440 (e.g. 15, 30, 60, 120)"
            ),
        ))
    }
}

/// Linearize at `x_op` (with constant input `u_op` that the operating point assumes) and
/// discretize at `ts_min`.
pub fn linearize_at(
    patient: &Patient,
    x_op: State,
    u_op_ug_dl_per_min: f64,
    dose_model: DoseModel,
    ts_min: f64,
) -> Result<DesignModel> {
    let ts_min = check_ts(ts_min)?;
    if !x_op.iter().all(|v| v.is_finite()) {
        return Err(HpaError::input(
            "operating point",
            format!("{x_op:?}; expected finite concentrations"),
        ));
    }
    let a = continuous_jacobian(patient, &x_op, dose_model);
    // A matrix exponential of a non-finite matrix may not end: check before.
    if !a.iter().all(|v| v.is_finite()) {
        return Err(HpaError::numerical(
            "linearization",
            format!(
                "the Jacobian at the operating point {x_op:?} has a non-finite entry; the \
                 patient's parameters are outside the range the model can be linearized in"
            ),
        ));
    }
    let (ad, gamma) = zoh(&a, ts_min)?;
    let n = a.nrows();
    let mut b_imp = DVector::zeros(n);
    if dose_model.has_gut() {
        b_imp[3] = dose_model.jump(&patient.dose, 1.0).1;
    } else {
        b_imp[CORTISOL] = patient.bolus_gain(x_op[CORTISOL]);
    }
    let bd = &ad * b_imp;
    let mut c = DVector::zeros(n);
    c[CORTISOL] = 1.0;
    let c_mean = patient.circadian.daily_mean();
    let f = patient.rhs_at(&x_op, c_mean, 0.0);
    let mut f_op = DVector::zeros(n);
    for i in 0..3 {
        f_op[i] = f[i];
    }
    if !ad.iter().chain(gamma.iter()).all(|v| v.is_finite()) {
        return Err(HpaError::numerical(
            "ZOH discretization",
            format!("non-finite Ad at Ts = {ts_min} min"),
        ));
    }
    Ok(DesignModel {
        dose_model,
        ts_min,
        x_op,
        u_op_ug_dl_per_min,
        circadian_mean: c_mean,
        a,
        ad,
        gamma,
        bd,
        c,
        f_op,
    })
}

/// The paper's design model: linearized at the untreated equilibrium (seed eq. 5).
pub fn linearize_untreated(
    patient: &Patient,
    dose_model: DoseModel,
    ts_min: f64,
) -> Result<DesignModel> {
    let eq = equilibrium_with_input(patient, 0.0)?;
    linearize_at(patient, eq.state, 0.0, dose_model, ts_min)
}

/// CRH, ACTH and the constant input u that hold cortisol at `x3` in the averaged model:
/// Newton on f(x1, x2, x3; C̄) + u·e3 = 0 in (x1, x2, u) from `start`. `None` if it does not
/// converge to positive hormones.
fn hold_cortisol(patient: &Patient, x3: f64, start: State) -> Option<(State, f64)> {
    let cm = patient.circadian.daily_mean();
    let (mut x1, mut x2, mut u) = (start[0], start[1], 0.0);
    for _ in 0..50 {
        let x = [x1, x2, x3];
        let f = patient.rhs_at(&x, cm, u);
        let j = patient.jacobian_at(&x, cm, u);
        let du = patient.input_sensitivity(x3);
        let m = nalgebra::Matrix3::new(
            j[0][0], j[0][1], 0.0, j[1][0], j[1][1], 0.0, j[2][0], j[2][1], du,
        );
        let step = m.lu().solve(&nalgebra::Vector3::new(-f[0], -f[1], -f[2]))?;
        x1 += step[0];
        x2 += step[1];
        u += step[2];
        if !(x1 > 0.0 && x2 > 0.0 && u.is_finite()) {
            return None;
        }
        if step[0].abs() <= 1e-14 * x1 && step[1].abs() <= 1e-14 * x2 {
            return Some(([x1, x2, x3], u));
        }
    }
    None
}

/// The treated operating point that holds a mean cortisol of `cortisol_ug_dl`: the equilibrium of
/// the averaged model under the constant input u that holds it (Newton in CRH, ACTH and u; by
/// bisection on u over equilibria if that fails), u capped at `u_max`.
/// Returns the equilibrium state and u [µg/dL/min].
pub fn treated_operating_point(
    patient: &Patient,
    cortisol_ug_dl: f64,
    u_max: f64,
) -> Result<(State, f64)> {
    let cort = |u: f64| equilibrium_with_input(patient, u).map(|e| (e.state, e.state[CORTISOL]));
    let (x0, c0) = cort(0.0)?;
    if cortisol_ug_dl <= c0 {
        return Ok((x0, 0.0));
    }
    if let Some((x, u)) = hold_cortisol(patient, cortisol_ug_dl, x0)
        && (0.0..=u_max).contains(&u)
    {
        return Ok((x, u));
    }
    let (xm, cm) = cort(u_max)?;
    if cortisol_ug_dl >= cm {
        return Ok((xm, u_max));
    }
    let (mut lo, mut hi) = (0.0, u_max);
    let mut best = (xm, u_max);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        let (x, c) = cort(mid)?;
        best = (x, mid);
        if c < cortisol_ug_dl {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-12 * u_max.max(1e-12) {
            break;
        }
    }
    Ok(best)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::patient::Preset;

    #[test]
    fn the_kept_drive_means_are_the_quadrature_bit_for_bit() {
        // Two drives and two lengths in turn, each hour asked twice, and more starts than are
        // kept: every answer is the quadrature's own, and a changed drive is not served another's.
        let a = Circadian::default();
        let mut b = Circadian::default();
        b.set("delta", 120.0).unwrap();
        for round in 0..2 {
            for (c, len) in [(&a, 60.0), (&b, 60.0), (&a, 30.0)] {
                for i in 0..(KEPT_MEANS + 10) {
                    let t0 = 7.5 * i as f64 + f64::from(round);
                    let want = interval_mean(|t| c.value(t), t0, len);
                    assert_eq!(circadian_mean_over(c, t0, len).to_bits(), want.to_bits());
                    assert_eq!(circadian_mean_over(c, t0, len).to_bits(), want.to_bits());
                }
            }
        }
        assert_ne!(
            circadian_mean_over(&a, 0.0, 60.0),
            circadian_mean_over(&b, 0.0, 60.0)
        );
    }

    #[test]
    fn rates_too_fast_to_discretize_are_an_error_not_an_endless_squaring() {
        // Powers of A overflow: the exponential's scaling would ask for 2^64 squarings.
        let huge = DMatrix::from_diagonal_element(3, 3, -1e300);
        let e = zoh(&huge, 60.0).unwrap_err().to_string();
        assert!(e.contains("outside the range"), "{e}");
        assert!(zoh(&DMatrix::from_element(3, 3, f64::NAN), 60.0).is_err());
        // Just inside the bound: a fast decay is discretized, to e^{-a·Ts} = 0 and Γ = 1/a.
        let a = -1e12 / 60.0 + 1.0;
        let (ad, gamma) = zoh(&DMatrix::from_diagonal_element(1, 1, a), 60.0).unwrap();
        assert_eq!(ad[(0, 0)], 0.0);
        assert!((gamma[(0, 0)] * -a - 1.0).abs() < 1e-9, "{}", gamma[(0, 0)]);
    }

    /// e^{A t} v by classical RK4 with many tiny steps: independent of Padé and series.
    fn rk4_expm_apply(a: &DMatrix<f64>, v: &DVector<f64>, t: f64, steps: usize) -> DVector<f64> {
        let h = t / steps as f64;
        let mut x = v.clone();
        for _ in 0..steps {
            let k1 = a * &x;
            let k2 = a * (&x + &k1 * (h / 2.0));
            let k3 = a * (&x + &k2 * (h / 2.0));
            let k4 = a * (&x + &k3 * h);
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        x
    }

    #[test]
    fn ad_matches_rk4_integration_of_the_linear_ode() {
        for preset in [Preset::Primary, Preset::Secondary] {
            let p = Patient::preset(preset);
            for dm in [DoseModel::Bolus, DoseModel::Oral] {
                let d = linearize_untreated(&p, dm, 60.0).unwrap();
                let n = d.n();
                for col in 0..n {
                    let e = DVector::from_fn(n, |i, _| if i == col { 1.0 } else { 0.0 });
                    let x = rk4_expm_apply(&d.a, &e, 60.0, 60_000);
                    for row in 0..n {
                        let err = (d.ad[(row, col)] - x[row]).abs();
                        assert!(
                            err < 1e-9 * (1.0 + x.amax()),
                            "{preset:?} {dm:?} Ad[{row}][{col}] {} vs {}",
                            d.ad[(row, col)],
                            x[row]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn gamma_matches_integral_of_the_linear_ode_with_constant_input() {
        // Γ e_j is the state after Ts of δx' = A δx + e_j from 0: integrate the augmented ODE.
        let p = Patient::preset(Preset::Secondary);
        let d = linearize_untreated(&p, DoseModel::Oral, 60.0).unwrap();
        let n = d.n();
        let mut aug = DMatrix::zeros(n + 1, n + 1);
        aug.view_mut((0, 0), (n, n)).copy_from(&d.a);
        for col in 0..n {
            let mut aug_c = aug.clone();
            aug_c[(col, n)] = 1.0;
            let mut v = DVector::zeros(n + 1);
            v[n] = 1.0;
            let x = rk4_expm_apply(&aug_c, &v, 60.0, 60_000);
            for row in 0..n {
                assert!(
                    (d.gamma[(row, col)] - x[row]).abs() < 1e-8 * (1.0 + x.amax()),
                    "Γ[{row}][{col}]"
                );
            }
        }
    }

    #[test]
    fn bd_is_ad_times_kappa_e3_for_bolus() {
        let mut p = Patient::preset(Preset::Primary);
        p.set_param("kappa", 0.7).unwrap();
        let d = linearize_untreated(&p, DoseModel::Bolus, 60.0).unwrap();
        for i in 0..3 {
            assert!((d.bd[i] - 0.7 * d.ad[(i, CORTISOL)]).abs() < 1e-15);
        }
        assert!(
            d.f_op.amax() < 1e-9,
            "untreated equilibrium: f(x_op) = {}",
            d.f_op.amax()
        );
    }

    #[test]
    fn treated_operating_point_holds_the_asked_cortisol() {
        let p = Patient::preset(Preset::Primary);
        let (x, u) = treated_operating_point(&p, 10.0, 30.0 / 1440.0).unwrap();
        // Independent: the equilibrium solver with that input returns the same state.
        let e = equilibrium_with_input(&p, u).unwrap().state;
        for i in 0..3 {
            assert!(
                (e[i] - x[i]).abs() < 1e-8 * x[i].abs().max(1.0),
                "{e:?} vs {x:?}"
            );
        }
        // Above the daily maximum the input is capped and cortisol stays below the target.
        let (xc, uc) = treated_operating_point(&p, 15.0, 30.0 / 1440.0).unwrap();
        assert!(uc == 30.0 / 1440.0 && xc[CORTISOL] < 11.2);
        assert!((x[CORTISOL] - 10.0).abs() < 1e-8, "{x:?}");
        let fm = p.model.rhs(&x, p.circadian.daily_mean());
        assert!((fm[CORTISOL] + u).abs() < 1e-10);
    }

    #[test]
    fn design_model_exists_for_a_patient_far_from_the_presets() {
        // A primary-AI patient with scaled parameters (found by the property tests) where an
        // earlier equilibrium solver had failed.
        let mut p = Patient::preset(Preset::Primary);
        let scales = [0.663, 1.362, 0.892, 0.783, 1.251, 0.602, 0.986, 0.837];
        for (n, s) in ["k0", "k1", "k2", "w1", "w2", "w3", "c", "c3"]
            .iter()
            .zip(scales)
        {
            let v = p.specs().iter().find(|x| x.name == *n).unwrap().value;
            p.set_param(n, v * s).unwrap();
        }
        let x = linearize_untreated(&p, DoseModel::Bolus, 60.0)
            .unwrap()
            .x_op;
        let f = p.model.rhs(&x, p.circadian.daily_mean());
        assert!(f.iter().all(|v| v.abs() < 1e-9), "{x:?} {f:?}");
        assert!(x.iter().all(|v| *v > 0.0));
    }

    #[test]
    fn treated_operating_point_at_the_daily_maximum_is_found() {
        // The root sits 0.002 µg/dL from the edge u/w3 of the reduced equation's domain.
        let p = Patient::preset(Preset::Primary);
        let u = 30.0 / 1440.0;
        let (x, uc) = treated_operating_point(&p, 20.0, u).unwrap();
        assert_eq!(uc, u);
        let fm = p.model.rhs(&x, p.circadian.daily_mean());
        assert!((fm[CORTISOL] + u).abs() < 1e-12 && fm[0].abs() < 1e-9 && fm[1].abs() < 1e-9);
        assert!((x[CORTISOL] - 11.136).abs() < 1e-3, "{x:?}");
    }

    #[test]
    fn bad_sample_time_is_rejected_as_the_sample_time_setting() {
        for ts in [0.0, -5.0, 7.0, 45.5, f64::NAN, 2000.0] {
            let e = check_ts(ts).unwrap_err();
            assert!(
                matches!(
                    e,
                    HpaError::InvalidSetting {
                        setting: Setting::TsMin,
                        ..
                    }
                ),
                "{e}"
            );
        }
        assert!(check_ts(60.0).is_ok());
    }
}
