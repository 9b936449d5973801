//! Equilibrium of the circadian-averaged model: f(x, C̄) + u·e3 = 0 with C̄ the daily mean of
//! C(t) (seed section 4.1: "the circadian rhythm function is averaged"), by bracketing the
//! roots of the reduced scalar equation in cortisol (the other two hormones balance their own
//! equations) and polishing each by Newton's method with the analytic Jacobian.

use nalgebra::{Matrix3, Vector3};

use crate::error::{HpaError, Result};
use crate::model::{Mat3, State};
use crate::patient::Patient;

/// A found equilibrium.
#[derive(Debug, Clone, PartialEq)]
pub struct Equilibrium {
    /// `[CRH, ACTH, cortisol]` at equilibrium.
    pub state: State,
    /// The daily mean of C(t) used.
    pub circadian_mean: f64,
    /// Jacobian ∂f/∂x at the equilibrium (row = equation; [`Patient::jacobian_at`]).
    pub jacobian: Mat3,
    /// Max-norm of f at the returned state [units per min].
    pub residual: f64,
    /// How many positive roots the bracketing found (1 for every preset).
    pub roots_found: usize,
}

fn mat(j: &Mat3) -> Matrix3<f64> {
    Matrix3::from_fn(|r, c| j[r][c])
}

/// Residual f(x, C̄) + u·e3 of the averaged model with a constant cortisol input `u`
/// [µg/dL/min] (the callers take its max-norm).
fn residual(patient: &Patient, x: &State, c_mean: f64, u: f64) -> Vector3<f64> {
    let f = patient.rhs_at(x, c_mean, u);
    Vector3::new(f[0], f[1], f[2])
}

/// Damped Newton from `x0` with a backtracking line search on the max-norm of f that keeps every
/// concentration positive. `None` if it does not converge.
fn newton(patient: &Patient, x0: State, c_mean: f64, u: f64) -> Option<State> {
    let mut x = Vector3::from(x0);
    let mut f = residual(patient, &x.into(), c_mean, u);
    if !f.iter().all(|v| v.is_finite()) {
        return None;
    }
    for _ in 0..100 {
        if f.amax() == 0.0 {
            return Some(x.into());
        }
        let j = mat(&patient.jacobian_at(&x.into(), c_mean, u));
        if !j.iter().all(|v| v.is_finite()) {
            return None;
        }
        let step = j.lu().solve(&(-f))?;
        let mut lambda = 1.0;
        loop {
            let trial = x + step * lambda;
            if trial.iter().all(|v| *v > 0.0 && v.is_finite()) {
                let ft = residual(patient, &trial.into(), c_mean, u);
                if ft.amax() <= f.amax() * (1.0 - 1e-4 * lambda) {
                    x = trial;
                    f = ft;
                    break;
                }
            }
            lambda *= 0.5;
            if lambda < 1e-10 {
                return None;
            }
        }
        if (step * lambda).component_div(&x).amax() < 1e-14 {
            return Some(x.into());
        }
    }
    None
}

/// Positive cortisol roots of the reduced equation g(x3) = f1(CRH(x3), ACTH(x3), x3), where
/// CRH and ACTH balance the other two equations ([`Patient::balance_at_cortisol`]): sign changes
/// on a log grid of cortisol from 1e-6 to 1e4 µg/dL, refined by bisection.
fn reduced_roots(patient: &Patient, c_mean: f64, u: f64) -> Vec<State> {
    let prepared = patient.prepared();
    let point = |x3: f64| {
        prepared
            .balance_at_cortisol(x3, c_mean, u)
            .map(|[x1, x2]| [x1, x2, x3])
    };
    // The CRH equation, which neither the kinetics nor the input touch.
    let g = |x3: f64| point(x3).map(|x| patient.model.rhs(&x, c_mean)[0]);
    const N: usize = 4000;
    // The grid is the same for every call: computed once (the `powf`s were a tenth of a trial).
    static GRID: std::sync::OnceLock<Vec<f64>> = std::sync::OnceLock::new();
    let table = GRID.get_or_init(|| {
        (0..=N)
            .map(|i| 1e-6 * 1e10f64.powf(i as f64 / N as f64))
            .collect()
    });
    let grid = |i: usize| table[i];
    let mut roots = Vec::new();
    let mut prev: Option<(f64, f64)> = None;
    let mut last_invalid: Option<f64> = None;
    for i in 0..=N {
        let x = grid(i);
        let Some(gx) = g(x) else {
            prev = None;
            last_invalid = Some(x);
            continue;
        };
        // Entering the domain (e.g. cortisol > u/w3 with an input): start from its edge, where
        // a root can sit closer than one grid step (primary AI at 30 mg/day).
        if prev.is_none()
            && let Some(xi) = last_invalid
        {
            let edge = domain_edge(&g, xi, x);
            prev = g(edge).map(|ge| (edge, ge));
        }
        if let Some((xp, gp)) = prev
            && (gx == 0.0 || gp.signum() != gx.signum())
            && let Some(root) = bisect(&g, xp, x, gp).and_then(point)
        {
            roots.push(root);
        }
        prev = Some((x, gx));
    }
    roots
}

/// The smallest point of `(invalid, valid]` where `g` is defined, to rounding.
fn domain_edge(g: &impl Fn(f64) -> Option<f64>, mut invalid: f64, mut valid: f64) -> f64 {
    for _ in 0..200 {
        let mid = 0.5 * (invalid + valid);
        if mid <= invalid || mid >= valid {
            break;
        }
        if g(mid).is_some() {
            valid = mid;
        } else {
            invalid = mid;
        }
    }
    valid
}

/// Bisection of `g` on `[a, b]` with `g(a) = ga` and a sign change; `None` if `g` is undefined
/// inside.
fn bisect(g: &impl Fn(f64) -> Option<f64>, mut a: f64, mut b: f64, ga: f64) -> Option<f64> {
    for _ in 0..200 {
        let mid = 0.5 * (a + b);
        if g(mid)?.signum() == ga.signum() {
            a = mid;
        } else {
            b = mid;
        }
    }
    Some(0.5 * (a + b))
}

/// The physiological equilibrium of the circadian-averaged patient with constant cortisol
/// input `u_ug_dl_per_min` (0 for the untreated patient).
pub fn equilibrium_with_input(patient: &Patient, u_ug_dl_per_min: f64) -> Result<Equilibrium> {
    let Some(key) = EquilibriumKey::of(patient, u_ug_dl_per_min) else {
        return solve_equilibrium(patient, u_ug_dl_per_min);
    };
    if let Some(e) = RECENT.with_borrow(|recent| {
        recent
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, e)| e.clone())
    }) {
        return Ok(e);
    }
    let e = solve_equilibrium(patient, u_ug_dl_per_min)?;
    RECENT.with_borrow_mut(|recent| {
        if recent.len() == RECENT_CAPACITY {
            recent.pop_front();
        }
        recent.push_back((key, e.clone()));
    });
    Ok(e)
}

/// How many equilibria [`RECENT`] keeps.
const RECENT_CAPACITY: usize = 32;

thread_local! {
    /// The equilibria last solved on this thread, by what they depend on: a fit asks again for
    /// the same patient whenever only a dose parameter (ka, F) moves, as in its design points
    /// and its difference quotients in ka. A pure function's results, so the cache changes no
    /// number.
    static RECENT: std::cell::RefCell<std::collections::VecDeque<(EquilibriumKey, Equilibrium)>> =
        const { std::cell::RefCell::new(std::collections::VecDeque::new()) };
}

/// Everything [`solve_equilibrium`] reads of a patient: the model (its name and
/// [`crate::model::HpaModel::equilibrium_key`]), the circadian drive, the kinetics, kappa (the
/// binding volume 1000/kappa) and the input, bit for bit; not ka or F, which the averaged model
/// with a constant input never sees.
#[derive(Debug, Clone, PartialEq)]
struct EquilibriumKey {
    model: &'static str,
    bits: Vec<u64>,
}

impl EquilibriumKey {
    /// `None` for a model that does not say what its equations read.
    fn of(patient: &Patient, u_ug_dl_per_min: f64) -> Option<Self> {
        let model = patient.model.equilibrium_key()?;
        let bits = [u_ug_dl_per_min, patient.dose.kappa]
            .into_iter()
            .chain(model)
            .chain(patient.circadian.specs().iter().map(|s| s.value))
            .chain(patient.kinetics.specs().iter().map(|s| s.value))
            .map(f64::to_bits)
            .collect();
        Some(EquilibriumKey {
            model: patient.model.name(),
            bits,
        })
    }
}

/// [`equilibrium_with_input`] without the cache.
fn solve_equilibrium(patient: &Patient, u_ug_dl_per_min: f64) -> Result<Equilibrium> {
    let c_mean = patient.circadian.daily_mean();
    // Bracketed roots of the reduced scalar equation, polished by Newton on the full system;
    // Newton from the model's guess if the reduction finds none.
    let mut candidates: Vec<State> = reduced_roots(patient, c_mean, u_ug_dl_per_min)
        .into_iter()
        .map(|x| newton(patient, x, c_mean, u_ug_dl_per_min).unwrap_or(x))
        .collect();
    let roots_found = candidates.len();
    if candidates.is_empty()
        && let Some(x) = newton(
            patient,
            patient.model.equilibrium_guess(),
            c_mean,
            u_ug_dl_per_min,
        )
    {
        candidates.push(x);
    }
    // Only finite candidates with a finite Jacobian: a decomposition of a NaN matrix may never
    // end.
    candidates.retain(|x| {
        x.iter().all(|v| *v > 0.0 && v.is_finite())
            && finite_mat(&patient.jacobian_at(x, c_mean, u_ug_dl_per_min))
            && residual(patient, x, c_mean, u_ug_dl_per_min)
                .iter()
                .all(|v| v.is_finite())
    });
    // Prefer a stable root, then the lowest cortisol.
    let stable = |x: &State| {
        eigenvalues(&patient.jacobian_at(x, c_mean, u_ug_dl_per_min))
            .is_ok_and(|ev| ev.iter().all(|e| e.0 < 0.0))
    };
    candidates.sort_by(|a, b| stable(b).cmp(&stable(a)).then(a[2].total_cmp(&b[2])));
    if let Some(&x) = candidates.first() {
        return Ok(Equilibrium {
            state: x,
            circadian_mean: c_mean,
            jacobian: patient.jacobian_at(&x, c_mean, u_ug_dl_per_min),
            residual: residual(patient, &x, c_mean, u_ug_dl_per_min).amax(),
            roots_found,
        });
    }
    Err(HpaError::numerical(
        "equilibrium",
        format!(
            "no positive equilibrium of the {} patient (input {u_ug_dl_per_min} µg/dL/min): the \
             reduced equation has no root for cortisol in [1e-6, 1e4] µg/dL and Newton from the \
             model's guess failed; with these parameters the model may grow without bound \
             (e.g. psi < 1 in the seed model lets CRH production grow with cortisol)",
            patient.preset.name()
        ),
    ))
}

/// The untreated (u = 0) equilibrium of the circadian-averaged patient.
pub fn equilibrium(patient: &Patient) -> Result<Equilibrium> {
    equilibrium_with_input(patient, 0.0)
}

fn finite_mat(j: &Mat3) -> bool {
    j.iter().flatten().all(|v| v.is_finite())
}

/// Eigenvalues of a 3×3 matrix as `(re, im)` pairs, sorted by real part. A matrix with a
/// non-finite entry is an error: the QR iteration would never converge on it.
pub fn eigenvalues(j: &Mat3) -> Result<Vec<(f64, f64)>> {
    if !finite_mat(j) {
        return Err(HpaError::numerical(
            "eigenvalues",
            format!("the Jacobian {j:?} has a non-finite entry"),
        ));
    }
    // Scaled to max-norm 1 so that the iteration cannot overflow into NaN on huge entries.
    let m = mat(j);
    let scale = m.amax();
    if scale == 0.0 {
        return Ok(vec![(0.0, 0.0); 3]);
    }
    let mut ev: Vec<(f64, f64)> = (m / scale)
        .complex_eigenvalues()
        .iter()
        .map(|z| (z.re * scale, z.im * scale))
        .collect();
    ev.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    Ok(ev)
}
