//! The state estimator of the controller: a steady-state Kalman filter on the design model
//! ([`crate::design::linearize`]) augmented with an integrating output disturbance, as MATLAB's MPC
//! Toolbox builds by default (seed section 4.2, FACTS "MATLAB MPC Toolbox behaviour"):
//!
//! z = [δx; d],  z(k+1) = [Ad 0; 0 1]·z(k) + [Bd; 0]·D(k) + [w(k); 0] + noise,
//! y(k) = [c 1]·z(k) + v(k),
//!
//! with process noise covariance diag(σ²_x·I, σ²_d) (defaults 0 and 1: no plant noise, unit
//! variance on the disturbance integrator) and measurement variance σ²_v (default 1). The a-priori
//! covariance P solves the filter DARE P = A P Aᵀ − A P cᵀ(c P cᵀ + R)⁻¹ c P Aᵀ + Q; the
//! measurement update is z(k|k) = z(k|k−1) + M·(y − ŷ) with M = P cᵀ(c P cᵀ + R)⁻¹, and the time
//! update z(k+1|k) = A z(k|k) + B D(k) + w(k).

use std::ops::AddAssign;

use nalgebra::{DMatrix, DVector};

use crate::design::linearize::DesignModel;
use crate::error::{HpaError, Result};

/// Noise model of the estimator (all variances, in squared units of the state or µg/dL²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorConfig {
    /// Process noise variance on each plant design state (MATLAB default 0).
    pub process_var: f64,
    /// Variance of the white noise driving the output-disturbance integrator (MATLAB default 1).
    pub disturbance_var: f64,
    /// Measurement noise variance (MATLAB default 1).
    pub measurement_var: f64,
}

impl Default for EstimatorConfig {
    /// MATLAB-like defaults: 0, 1, 1.
    fn default() -> Self {
        EstimatorConfig {
            process_var: 0.0,
            disturbance_var: 1.0,
            measurement_var: 1.0,
        }
    }
}

/// A solution of the filter DARE.
#[derive(Debug, Clone)]
pub struct DareSolution {
    /// The stabilizing a-priori covariance.
    pub p: DMatrix<f64>,
    /// Iterations of the doubling algorithm (or of the Riccati recursion if it was needed).
    pub iterations: usize,
    /// max|residual| / max(1, max|P|).
    pub residual: f64,
}

/// Residual of the filter DARE at `p`, relative to max(1, max|P|).
pub fn filter_dare_residual(
    a: &DMatrix<f64>,
    c: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> f64 {
    let s = c * p * c.transpose() + r;
    let Some(si) = s.clone().try_inverse() else {
        return f64::INFINITY;
    };
    let apc = a * p * c.transpose();
    let res = a * p * a.transpose() - &apc * si * apc.transpose() + q - p;
    res.amax() / p.amax().max(1.0)
}

/// Solve the filter DARE P = A P Aᵀ − A P Cᵀ(C P Cᵀ + R)⁻¹ C P Aᵀ + Q by the structure-preserving
/// doubling algorithm (Chu, Fan & Lin 2005) applied to the dual control DARE; falls back to the
/// Riccati recursion from P = Q. The residual is checked: an error if it exceeds 1e-8.
pub fn solve_filter_dare(
    a: &DMatrix<f64>,
    c: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DareSolution> {
    let n = a.nrows();
    let rinv = r.clone().try_inverse().ok_or_else(|| {
        HpaError::numerical("Riccati equation", "measurement covariance R is singular")
    })?;
    let eye = DMatrix::<f64>::identity(n, n);
    // Dual control form: X = Ãᵀ X (I + G X)⁻¹ Ã + H with Ã = Aᵀ, G = Cᵀ R⁻¹ C, H = Q.
    let (mut ak, mut gk, mut hk) = (a.transpose(), c.transpose() * rinv * c, q.clone());
    let mut sda: Option<(DMatrix<f64>, usize)> = None;
    for it in 1..=60 {
        let Some(wi) = (&eye + &gk * &hk).try_inverse() else {
            break;
        };
        let a1 = &ak * &wi * &ak;
        let g1 = &gk + &ak * &wi * &gk * ak.transpose();
        let h1 = &hk + ak.transpose() * &hk * &wi * &ak;
        let change = (&h1 - &hk).amax();
        let scale = h1.amax().max(1e-300);
        ak = a1;
        gk = g1;
        hk = h1;
        if !hk.iter().all(|v| v.is_finite()) {
            break;
        }
        if change <= 1e-14 * scale {
            sda = Some((hk.clone(), it));
            break;
        }
    }
    let check = |p: DMatrix<f64>, iterations: usize| {
        let p = (&p + p.transpose()) * 0.5;
        let residual = filter_dare_residual(a, c, q, r, &p);
        DareSolution {
            p,
            iterations,
            residual,
        }
    };
    if let Some((p, it)) = sda {
        let s = check(p, it);
        if s.residual <= 1e-8 {
            return Ok(s);
        }
    }
    // Riccati recursion from Q (converges for a detectable, stabilizable pair).
    let mut p = q.clone();
    for it in 1..=200_000 {
        let s = c * &p * c.transpose() + r;
        let si = s.try_inverse().ok_or_else(|| {
            HpaError::numerical("Riccati equation", "innovation covariance became singular")
        })?;
        let apc = a * &p * c.transpose();
        let next = a * &p * a.transpose() - &apc * si * apc.transpose() + q;
        let change = (&next - &p).amax();
        p = next;
        if change <= 1e-15 * p.amax().max(1.0) {
            let s = check(p, it);
            if s.residual <= 1e-8 {
                return Ok(s);
            }
            return Err(HpaError::numerical(
                "Riccati equation",
                format!("residual {:.1e} after {it} iterations", s.residual),
            ));
        }
    }
    Err(HpaError::numerical(
        "Riccati equation",
        "the Riccati recursion did not converge (is the design model detectable?)",
    ))
}

/// The steady-state Kalman filter with its estimate.
#[derive(Debug, Clone)]
pub struct Kalman {
    /// Augmented transition [Ad 0; 0 1].
    pub a: DMatrix<f64>,
    /// Augmented dose input [Bd; 0] [per mg].
    pub b: DVector<f64>,
    /// Augmented output row [c 1].
    pub c: DVector<f64>,
    /// Measurement-update gain M.
    pub gain: DVector<f64>,
    /// Solution of the DARE (a-priori covariance).
    pub dare: DareSolution,
    /// Current estimate z = [δx; d].
    pub z: DVector<f64>,
}

impl Kalman {
    /// The filter for `design`, estimate at zero deviation and zero disturbance.
    pub fn new(design: &DesignModel, cfg: &EstimatorConfig) -> Result<Self> {
        for (name, v) in [
            ("process variance", cfg.process_var),
            ("disturbance variance", cfg.disturbance_var),
            ("measurement variance", cfg.measurement_var),
        ] {
            if !v.is_finite() || v < 0.0 {
                return Err(HpaError::input(
                    name,
                    format!("{v}; expected a finite number >= 0"),
                ));
            }
        }
        if cfg.measurement_var <= 0.0 {
            return Err(HpaError::input(
                "measurement variance",
                "0; expected a number > 0",
            ));
        }
        let n = design.n();
        let na = n + 1;
        let mut a = DMatrix::zeros(na, na);
        a.view_mut((0, 0), (n, n)).copy_from(&design.ad);
        a[(n, n)] = 1.0;
        let mut b = DVector::zeros(na);
        b.rows_mut(0, n).copy_from(&design.bd);
        let mut c = DVector::zeros(na);
        c.rows_mut(0, n).copy_from(&design.c);
        c[n] = 1.0;
        let mut q = DMatrix::zeros(na, na);
        for i in 0..n {
            q[(i, i)] = cfg.process_var;
        }
        q[(n, n)] = cfg.disturbance_var;
        let r = DMatrix::from_element(1, 1, cfg.measurement_var);
        let crow = c.transpose();
        let dare = solve_filter_dare(&a, &DMatrix::from_row_slice(1, na, c.as_slice()), &q, &r)?;
        let pc = &dare.p * &c;
        let s = (crow * &pc)[(0, 0)] + cfg.measurement_var;
        let gain = pc / s;
        Ok(Kalman {
            a,
            b,
            c,
            gain,
            dare,
            z: DVector::zeros(na),
        })
    }

    /// Predicted output ŷ = [c 1]·z (deviation of cortisol from the operating point).
    pub fn output(&self) -> f64 {
        self.c.dot(&self.z)
    }

    /// Measurement update with the measured cortisol deviation `y_dev` [µg/dL].
    pub fn measurement_update(&mut self, y_dev: f64) {
        let innov = y_dev - self.output();
        self.z += &self.gain * innov;
    }

    /// Time update with the dose given at this sample and the known term `w` of the design
    /// states (from [`DesignModel::known_input`]).
    pub fn time_update(&mut self, dose_mg: f64, w: &DVector<f64>) {
        let mut z = &self.a * &self.z + &self.b * dose_mg;
        z.rows_mut(0, w.len()).add_assign(w);
        self.z = z;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::linearize::linearize_untreated;
    use crate::dosing::DoseModel;
    use crate::patient::{Patient, Preset};

    #[test]
    fn dare_residual_is_tiny_and_matches_the_riccati_recursion() {
        for preset in [Preset::Primary, Preset::Secondary] {
            for dm in [DoseModel::Bolus, DoseModel::Oral] {
                for process_var in [0.0, 0.05] {
                    let d = linearize_untreated(&Patient::preset(preset), dm, 60.0).unwrap();
                    let cfg = EstimatorConfig {
                        process_var,
                        ..EstimatorConfig::default()
                    };
                    let k = Kalman::new(&d, &cfg).unwrap();
                    assert!(
                        k.dare.residual < 1e-10,
                        "{preset:?} {dm:?}: {}",
                        k.dare.residual
                    );
                    // Independent: iterate the Riccati difference equation for a long time.
                    let na = k.a.nrows();
                    let mut q = DMatrix::identity(na, na) * process_var;
                    q[(na - 1, na - 1)] = 1.0;
                    let c = DMatrix::from_row_slice(1, na, k.c.as_slice());
                    let mut p = q.clone();
                    for _ in 0..5_000 {
                        let s = (&c * &p * c.transpose())[(0, 0)] + 1.0;
                        let apc = &k.a * &p * c.transpose();
                        p = &k.a * &p * k.a.transpose() - &apc * apc.transpose() / s + &q;
                    }
                    let err = (&p - &k.dare.p).amax();
                    assert!(
                        err < 1e-8 * p.amax().max(1.0),
                        "{preset:?} {dm:?} {process_var}: {err}"
                    );
                    // Without plant noise only the disturbance is uncertain: P = diag(0, φ) with
                    // φ = (1 + √5)/2 solving φ = φ − φ²/(φ + 1) + 1.
                    if process_var == 0.0 {
                        let phi = (1.0 + 5f64.sqrt()) / 2.0;
                        assert!((k.dare.p[(na - 1, na - 1)] - phi).abs() < 1e-12);
                    }
                }
            }
        }
    }

    #[test]
    fn filter_on_the_linear_plant_converges_to_true_state_and_disturbance() {
        let d = linearize_untreated(&Patient::preset(Preset::Secondary), DoseModel::Oral, 60.0)
            .unwrap();
        let mut k = Kalman::new(&d, &EstimatorConfig::default()).unwrap();
        let n = d.n();
        // True linear plant with a constant output disturbance of 2.5 µg/dL and a non-zero start.
        let mut x = DVector::from_vec(vec![0.3, -0.05, 1.5, 4.0]);
        let dist = 2.5;
        let w = DVector::zeros(n);
        for step in 0..24 * 20 {
            let y = d.c.dot(&x) + dist;
            k.measurement_update(y);
            let dose = if step % 6 == 0 { 5.0 } else { 0.0 };
            x = &d.ad * &x + &d.bd * dose;
            k.time_update(dose, &w);
        }
        let y = d.c.dot(&x) + dist;
        k.measurement_update(y);
        for i in 0..n {
            assert!(
                (k.z[i] - x[i]).abs() < 1e-6 * (1.0 + x[i].abs()),
                "state {i}: {} vs {}",
                k.z[i],
                x[i]
            );
        }
        assert!((k.z[n] - dist).abs() < 1e-6, "disturbance {}", k.z[n]);
    }
}
