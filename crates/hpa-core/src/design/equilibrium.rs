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

/// Points of the log grid of cortisol the reduced equation is scanned on (1e-6 to 1e4 µg/dL,
/// 400 a decade: neighbours 0.58 % apart).
const SCAN_POINTS: usize = 4000;
/// Every how many grid points the scan looks first ([`scan_roots`]): 40 a decade.
const SCAN_STRIDE: usize = 10;

/// Positive cortisol roots of the reduced equation g(x3) = f1(CRH(x3), ACTH(x3), x3), where
/// CRH and ACTH balance the other two equations ([`Patient::balance_at_cortisol`]): sign changes
/// on a log grid of cortisol from 1e-6 to 1e4 µg/dL, refined by bisection.
fn reduced_roots(patient: &Patient, c_mean: f64, u: f64) -> Vec<State> {
    reduced_roots_scanned(patient, c_mean, u, SCAN_STRIDE)
}

/// [`reduced_roots`] with the scan looking at every `stride`-th point first ([`scan_roots`]).
fn reduced_roots_scanned(patient: &Patient, c_mean: f64, u: f64, stride: usize) -> Vec<State> {
    let prepared = patient.prepared();
    let point = |x3: f64| {
        prepared
            .balance_at_cortisol(x3, c_mean, u)
            .map(|[x1, x2]| [x1, x2, x3])
    };
    // The CRH equation, which neither the kinetics nor the input touch.
    let g = |x3: f64| point(x3).map(|x| patient.model.rhs(&x, c_mean)[0]);
    scan_roots(&g, stride)
        .into_iter()
        .filter_map(point)
        .collect()
}

/// The log grid of [`SCAN_POINTS`] + 1 cortisol values [µg/dL], the same for every call:
/// computed once (the `powf`s were a tenth of a trial).
fn scan_grid() -> &'static [f64] {
    static GRID: std::sync::OnceLock<Vec<f64>> = std::sync::OnceLock::new();
    GRID.get_or_init(|| {
        (0..=SCAN_POINTS)
            .map(|i| 1e-6 * 1e10f64.powf(i as f64 / SCAN_POINTS as f64))
            .collect()
    })
}

/// The roots of `g` (undefined where `None`) at its sign changes between neighbours of
/// [`scan_grid`], each refined by bisection; where `g` enters its domain, from the domain's
/// edge. Looks at every `stride`-th point first and at the points between two of them only
/// when `g` is defined at one and not the other, zero at one, or changes sign between them:
/// the roots of the scan of every point (`stride` 1) unless, strictly between two looked-at
/// points, `g` changes sign twice (two roots within 6 % of each other at `stride` 10; the full
/// scan misses those within 0.58 %), touches zero, is NaN, or has a hole in its domain (or a
/// piece of it inside an undefined stretch). The built-in models' domain is one interval
/// (cortisol above u/w3 under an input).
fn scan_roots(g: &impl Fn(f64) -> Option<f64>, stride: usize) -> Vec<f64> {
    let grid = scan_grid();
    let mut scan = Scan::default();
    scan.visit(g, grid[0], g(grid[0]));
    let mut coarse = (0, g(grid[0]));
    while coarse.0 < SCAN_POINTS {
        let i = (coarse.0 + stride).min(SCAN_POINTS);
        let gi = g(grid[i]);
        let plain = |v: Option<f64>| v.filter(|v| *v != 0.0).map(f64::signum);
        if plain(coarse.1).is_some() && plain(coarse.1) == plain(gi) {
            // One sign at both ends, as it would be at every point between them.
            scan.prev = Some((grid[i], gi.expect("g is defined at i")));
        } else if coarse.1.is_none() && gi.is_none() {
            // Undefined at both ends, as it would be at every point between them.
            scan.prev = None;
            scan.last_invalid = Some(grid[i]);
        } else {
            for j in coarse.0 + 1..i {
                scan.visit(g, grid[j], g(grid[j]));
            }
            scan.visit(g, grid[i], gi);
        }
        coarse = (i, gi);
    }
    scan.roots
}

/// The state of [`scan_roots`] along the grid.
#[derive(Default)]
struct Scan {
    /// The last point where `g` was defined, if the point after it was too.
    prev: Option<(f64, f64)>,
    /// The last point where `g` was undefined.
    last_invalid: Option<f64>,
    roots: Vec<f64>,
}

impl Scan {
    /// The scan's step to `x`, where `g` is `gx`.
    fn visit(&mut self, g: &impl Fn(f64) -> Option<f64>, x: f64, gx: Option<f64>) {
        let Some(gx) = gx else {
            self.prev = None;
            self.last_invalid = Some(x);
            return;
        };
        // Entering the domain (e.g. cortisol > u/w3 with an input): start from its edge, where
        // a root can sit closer than one grid step (primary AI at 30 mg/day).
        if self.prev.is_none()
            && let Some(xi) = self.last_invalid
        {
            let edge = domain_edge(g, xi, x);
            self.prev = g(edge).map(|ge| (edge, ge));
        }
        if let Some((xp, gp)) = self.prev
            && (gx == 0.0 || gp.signum() != gx.signum())
            && let Some(root) = bisect(g, xp, x, gp)
        {
            self.roots.push(root);
        }
        self.prev = Some((x, gx));
    }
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
        if mid <= a || mid >= b {
            // Neighbouring doubles: every further halving leaves the midpoint where it is.
            break;
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dosing::DoseModel;
    use crate::population::Population;

    #[test]
    fn the_strided_scan_finds_the_roots_of_the_scan_of_every_point() {
        // Drawn patients of every built-in population, untreated and with constant inputs up
        // to 40 mg/day (bolus-equivalent, kappa = 1), where the domain edge moves up.
        let mut compared = 0;
        for name in Population::BUILTIN {
            let pop = Population::builtin(name, DoseModel::Bolus).unwrap();
            for i in 1..=25 {
                let (p, _) = pop.draw(3, i).unwrap();
                let c_mean = p.circadian.daily_mean();
                for mg_day in [0.0, 5.0, 20.0, 40.0] {
                    let u = mg_day / 1440.0;
                    let strided = reduced_roots_scanned(&p, c_mean, u, SCAN_STRIDE);
                    let every = reduced_roots_scanned(&p, c_mean, u, 1);
                    assert_eq!(strided, every, "{name} patient {i}, {mg_day} mg/day");
                    compared += usize::from(!every.is_empty());
                }
            }
        }
        assert!(compared > 100, "{compared}");
    }

    #[test]
    fn roots_more_than_a_stride_apart_and_at_a_domain_edge_are_found_as_by_every_point() {
        // Three roots 10 % and 5x apart; undefined below 0.5, a root 1e-5 above that edge.
        let cubic = |x: f64| Some((x - 1.0) * (x - 1.1) * (x - 5.0));
        let edged = |x: f64| (x > 0.5).then_some((x - 0.500_01) * (x - 2.0));
        for (g, roots) in [
            (&cubic as &dyn Fn(f64) -> Option<f64>, vec![1.0, 1.1, 5.0]),
            (&edged, vec![0.500_01, 2.0]),
        ] {
            let calls = std::cell::Cell::new(0usize);
            let g = |x: f64| {
                calls.set(calls.get() + 1);
                g(x)
            };
            let strided = scan_roots(&g, SCAN_STRIDE);
            let strided_calls = calls.replace(0);
            assert_eq!(strided, scan_roots(&g, 1));
            assert_eq!(strided.len(), roots.len(), "{strided:?}");
            for (r, want) in strided.iter().zip(&roots) {
                assert!((r - want).abs() <= 1e-12 * want, "{strided:?}");
            }
            // Blocks of one sign and undefined blocks are passed over: under a fifth of the
            // full scan's evaluations (with its bisections).
            assert!(
                5 * strided_calls < calls.get(),
                "{strided_calls} of {}",
                calls.get()
            );
        }
    }

    #[test]
    fn bisection_ends_on_neighbouring_doubles_where_two_hundred_halvings_end() {
        // The same end as the plain 200 halvings, for signs that reach either side, and for a
        // root exactly at b (0.5 − x on [0, 0.5]: g(b) = +0 has the sign of g(a)).
        let plain = |g: &dyn Fn(f64) -> f64, mut a: f64, mut b: f64| {
            let ga = g(a);
            for _ in 0..200 {
                let mid = 0.5 * (a + b);
                if g(mid).signum() == ga.signum() {
                    a = mid;
                } else {
                    b = mid;
                }
            }
            0.5 * (a + b)
        };
        let gs: [&dyn Fn(f64) -> f64; 4] =
            [&|x| x - 0.3, &|x| 0.3 - x, &|x| x * x - 2.0, &|x| 0.5 - x];
        for g in gs {
            for (a, b) in [
                (0.0, 1.0),
                (0.1, 0.300_000_000_000_000_04),
                (1.0, 2.0),
                (0.0, 0.5),
            ] {
                if g(a).signum() == g(b).signum() {
                    continue;
                }
                let got = bisect(&|x| Some(g(x)), a, b, g(a)).unwrap();
                assert_eq!(got, plain(g, a, b), "[{a}, {b}]");
            }
        }
    }
}
