//! Equilibrium of the circadian-averaged model: f(x, C̄) + u·e3 = 0 with C̄ the daily mean of
//! C(t) (seed section 4.1: "the circadian rhythm function is averaged"), by Newton's method with
//! the analytic Jacobian and a backtracking line search that keeps every concentration positive.

use nalgebra::{Matrix3, Vector3};

use crate::error::{HpaError, Result};
use crate::model::{CORTISOL, Mat3, State};
use crate::patient::Patient;

/// A found equilibrium.
#[derive(Debug, Clone, PartialEq)]
pub struct Equilibrium {
    /// `[CRH, ACTH, cortisol]` at equilibrium.
    pub state: State,
    /// The daily mean of C(t) used.
    pub circadian_mean: f64,
    /// Jacobian ∂f/∂x at the equilibrium (row = equation).
    pub jacobian: Mat3,
    /// Max-norm of f at the returned state [units per min].
    pub residual: f64,
    /// Newton iterations used.
    pub iterations: usize,
}

fn mat(j: &Mat3) -> Matrix3<f64> {
    Matrix3::from_fn(|r, c| j[r][c])
}

/// Max-norm of the residual of the averaged model with a constant cortisol input `u`.
fn residual(patient: &Patient, x: &State, c_mean: f64, u: f64) -> Vector3<f64> {
    let mut f = patient.model.rhs(x, c_mean);
    f[CORTISOL] += u;
    Vector3::new(f[0], f[1], f[2])
}

/// Newton from `x0`; `None` if it does not converge to a positive root.
fn newton(patient: &Patient, x0: State, c_mean: f64, u: f64) -> Option<(State, usize)> {
    let mut x = Vector3::from(x0);
    let mut f = residual(patient, &x.into(), c_mean, u);
    for it in 0..200 {
        let j = mat(&patient.model.jacobian(&x.into(), c_mean));
        let step = j.lu().solve(&(-f))?;
        let mut lambda = 1.0;
        loop {
            let trial = x + step * lambda;
            if trial.iter().all(|v| *v > 0.0 && v.is_finite()) {
                let ft = residual(patient, &trial.into(), c_mean, u);
                if ft.amax() < f.amax() * (1.0 - 1e-4 * lambda) || ft.amax() < 1e-15 {
                    let converged =
                        (trial - x).component_div(&trial).amax() < 1e-15 || ft.amax() == 0.0;
                    x = trial;
                    f = ft;
                    if converged {
                        return Some((x.into(), it + 1));
                    }
                    break;
                }
            }
            lambda *= 0.5;
            if lambda < 1e-12 {
                // No decrease possible: converged to rounding level or stuck.
                let scale = patient
                    .model
                    .rhs(&x.into(), c_mean)
                    .iter()
                    .fold(1e-300f64, |s, v| s.max(v.abs()));
                return (f.amax() < 1e-11 * scale.max(1.0)).then_some((x.into(), it + 1));
            }
        }
    }
    None
}

/// The physiological equilibrium of the circadian-averaged patient with constant cortisol
/// input `u_ug_dl_per_min` (0 for the untreated patient).
pub fn equilibrium_with_input(patient: &Patient, u_ug_dl_per_min: f64) -> Result<Equilibrium> {
    let c_mean = patient.circadian.daily_mean();
    let g = patient.model.equilibrium_guess();
    // Newton from the model's guess, then from scaled guesses (cortisol spans decades).
    let mut starts = vec![g];
    for s in [10.0, 0.1, 100.0, 0.01, 1000.0] {
        starts.push([g[0] * s, g[1] * s, g[2] * s]);
        starts.push([g[0], g[1], g[2] * s]);
    }
    for x0 in starts {
        if let Some((x, iterations)) = newton(patient, x0, c_mean, u_ug_dl_per_min) {
            let r = residual(patient, &x, c_mean, u_ug_dl_per_min).amax();
            return Ok(Equilibrium {
                state: x,
                circadian_mean: c_mean,
                jacobian: patient.model.jacobian(&x, c_mean),
                residual: r,
                iterations,
            });
        }
    }
    Err(HpaError::numerical(
        "equilibrium (Newton)",
        format!(
            "no positive equilibrium found for the {} patient from 11 starting points",
            patient.preset.name()
        ),
    ))
}

/// The untreated (u = 0) equilibrium of the circadian-averaged patient.
pub fn equilibrium(patient: &Patient) -> Result<Equilibrium> {
    equilibrium_with_input(patient, 0.0)
}

/// Eigenvalues of a 3×3 matrix as `(re, im)` pairs, sorted by real part.
pub fn eigenvalues(j: &Mat3) -> Vec<(f64, f64)> {
    let mut ev: Vec<(f64, f64)> = mat(j)
        .complex_eigenvalues()
        .iter()
        .map(|z| (z.re, z.im))
        .collect();
    ev.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    ev
}
