//! HPA-axis models behind one small trait.
//!
//! A model is an autonomous right-hand side f(x, C) of the three hormones given the circadian
//! drive C, with its analytic Jacobian ∂f/∂x and its parameter table. The circadian drive itself
//! ([`crate::model::circadian`]) and the cortisol replacement input (added to the cortisol equation by
//! the simulator, seed eq. 3) are outside the model, so a new model is one new file here.

mod bangsgaard;
pub mod circadian;
mod seed;

pub use bangsgaard::Bangsgaard2017;
pub use seed::SeedModel;

use crate::error::Result;
use crate::params::ParamSpec;

/// The hormones: `[CRH (pg/mL), ACTH (pg/mL), cortisol (µg/dL)]`.
pub type State = [f64; 3];
/// A 3×3 matrix, row = equation, column = state.
pub type Mat3 = [[f64; 3]; 3];

/// Index of CRH in [`State`].
pub const CRH: usize = 0;
/// Index of ACTH in [`State`].
pub const ACTH: usize = 1;
/// Index of cortisol in [`State`].
pub const CORTISOL: usize = 2;

/// An HPA-axis model: dx/dt = f(x, C(t)) (+ u in the cortisol equation, added by the simulator).
pub trait HpaModel: std::fmt::Debug + Send + Sync {
    /// Short name of the model structure (for messages).
    fn name(&self) -> &'static str;
    /// Right-hand side f(x, C) [units of x per min].
    fn rhs(&self, x: &State, circadian: f64) -> State;
    /// Analytic Jacobian ∂f/∂x at (x, C), row = equation.
    fn jacobian(&self, x: &State, circadian: f64) -> Mat3;
    /// Parameter table with current values.
    fn specs(&self) -> Vec<ParamSpec>;
    /// Every value the model's equations read, when [`Self::specs`] lists them all: the key
    /// under which a thread keeps the model's equilibria
    /// ([`crate::design::equilibrium::equilibrium_with_input`]). `None` (the default): its
    /// equilibria are solved every time.
    fn equilibrium_key(&self) -> Option<Vec<f64>> {
        None
    }
    /// Set a parameter by name; `Ok(false)` if the model has no such parameter.
    fn set(&mut self, key: &str, value: f64) -> Result<bool>;
    /// A starting point for Newton's method near the physiological equilibrium.
    fn equilibrium_guess(&self) -> State;
    /// `[CRH, ACTH]` at which the ACTH and cortisol equations balance (f2 = f3 = 0) for a given
    /// cortisol level and constant cortisol input `u` [µg/dL/min], or `None` if no positive
    /// balance exists. This reduces the equilibrium to one scalar equation in cortisol, so it can
    /// be bracketed rather than guessed.
    fn balance_at_cortisol(&self, cortisol: f64, circadian: f64, u: f64) -> Option<[f64; 2]>;
    /// A copy behind a new box.
    fn boxed_clone(&self) -> Box<dyn HpaModel>;
    /// The name and value [1/min] of the linear elimination of the cortisol equation, if it is
    /// secretion minus w·cortisol (binding kinetics replace that elimination,
    /// [`crate::kinetics`]); `None` if the model does not split it so.
    fn cortisol_elimination(&self) -> Option<(&'static str, f64)> {
        None
    }
}

impl Clone for Box<dyn HpaModel> {
    fn clone(&self) -> Self {
        self.boxed_clone()
    }
}

/// Hill function x^n / (x^n + c^n) and its derivative in x, for x >= 0 (0 for x <= 0), written
/// as 1 / (1 + (c/x)^n) ([`hill_ratio`]) so that x^n cannot overflow for large n.
pub(crate) fn hill_and_derivative(x: f64, c: f64, n: f64) -> (f64, f64) {
    if x <= 0.0 {
        return (0.0, 0.0);
    }
    let r = hill_ratio(x, c, n);
    let h = 1.0 / (1.0 + r);
    // d/dx [1/(1+r)] with dr/dx = -n r / x  →  n r / (x (1+r)^2) = n / (x (1+r) (1+1/r)),
    // written so that r = ∞ (x far below c, large n) and r = 0 give 0 instead of ∞/∞ = NaN.
    let dh = n / (x * (1.0 + r) * (1.0 + r.recip()));
    (h, dh)
}

/// (c/x)^n, the Hill function's 1/h − 1 (∞ for x <= 0, where h is 0), for the models and the
/// circadian drive: integer exponents (all of the seed's and Table 1's) by multiplication,
/// several times faster than `powf` and the trial's hot spot.
pub(crate) fn hill_ratio(x: f64, c: f64, n: f64) -> f64 {
    if x <= 0.0 {
        return f64::INFINITY;
    }
    let q = c / x;
    if n == 1.0 {
        q
    } else if (0.0..=64.0).contains(&n) && f64::from(n as i32) == n {
        int_pow(q, n as u32)
    } else {
        q.powf(n)
    }
}

/// q^n by repeated squaring, inline (`powi` calls a library routine; this is the integrator's
/// innermost loop). The same products as `powi`'s, to rounding. The exponents up to 6 (all of
/// the seed's and Table 1's) are the squaring's own product trees, written out: bit for bit
/// the loop's, without its branches.
fn int_pow(q: f64, n: u32) -> f64 {
    let q2 = q * q;
    match n {
        0 => 1.0,
        1 => q,
        2 => q2,
        3 => q * q2,
        4 => q2 * q2,
        5 => q * (q2 * q2),
        6 => q2 * (q2 * q2),
        _ => squaring(q, n),
    }
}

/// q^n by the squaring loop.
fn squaring(q: f64, n: u32) -> f64 {
    let (mut acc, mut base, mut e) = (1.0, q, n);
    while e > 0 {
        if e & 1 == 1 {
            acc *= base;
        }
        base *= base;
        e >>= 1;
    }
    acc
}

#[cfg(test)]
mod tests {
    use super::{hill_and_derivative, int_pow, squaring};

    #[test]
    fn the_written_out_powers_are_the_squaring_loops_bit_for_bit() {
        for n in 0..=8u32 {
            for q in [1e-3, 0.37, 1.0, 1.42, 3.9, 250.0, 1.0 / 3.0, 7.77e40] {
                assert_eq!(int_pow(q, n).to_bits(), squaring(q, n).to_bits(), "{q}^{n}");
            }
        }
    }

    #[test]
    fn the_inline_integer_power_is_powf_to_rounding() {
        for n in 0..=64u32 {
            for q in [1e-3, 0.37, 1.0, 1.42, 3.9, 250.0] {
                let (a, b) = (int_pow(q, n), q.powf(f64::from(n)));
                assert!((a - b).abs() <= 1e-13 * b.abs(), "{q}^{n}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn hill_derivative_is_finite_and_matches_a_difference_quotient_for_steep_exponents() {
        for n in [1.0, 5.0, 20.0, 1000.0] {
            for x in [1e-6, 0.05, 1.0, 1.42, 3.0, 1e4] {
                let (h, dh) = hill_and_derivative(x, 1.42, n);
                assert!(h.is_finite() && dh.is_finite() && dh >= 0.0, "n {n}, x {x}");
                let step = 1e-6 * x;
                let fd = (hill_and_derivative(x + step, 1.42, n).0
                    - hill_and_derivative(x - step, 1.42, n).0)
                    / (2.0 * step);
                assert!(
                    (dh - fd).abs() <= 1e-5 * dh.abs().max(1e-12),
                    "n {n}, x {x}: {dh} vs {fd}"
                );
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod test_support {
    use super::*;

    /// Central finite-difference Jacobian of a model, for checking analytic Jacobians.
    pub fn fd_jacobian(m: &dyn HpaModel, x: &State, c: f64) -> Mat3 {
        let mut j = [[0.0; 3]; 3];
        for col in 0..3 {
            let h = 1e-6 * x[col].abs().max(1e-3);
            let mut xp = *x;
            let mut xm = *x;
            xp[col] += h;
            xm[col] -= h;
            let fp = m.rhs(&xp, c);
            let fm = m.rhs(&xm, c);
            for row in 0..3 {
                j[row][col] = (fp[row] - fm[row]) / (2.0 * h);
            }
        }
        j
    }

    /// Assert analytic and finite-difference Jacobians agree (relative to the row scale).
    pub fn assert_jacobian_matches(m: &dyn HpaModel, x: &State, c: f64) {
        let a = m.jacobian(x, c);
        let f = fd_jacobian(m, x, c);
        for row in 0..3 {
            let scale = a[row]
                .iter()
                .chain(f[row].iter())
                .fold(0.0f64, |s, v| s.max(v.abs()));
            for col in 0..3 {
                let err = (a[row][col] - f[row][col]).abs();
                assert!(
                    err <= 1e-6 * scale.max(1e-12),
                    "{} J[{row}][{col}] analytic {} vs fd {} at {x:?}",
                    m.name(),
                    a[row][col],
                    f[row][col]
                );
            }
        }
    }
}

#[cfg(test)]
mod hill_tests {
    use super::hill_and_derivative;

    #[test]
    fn integer_exponents_agree_with_powf() {
        for n in [1.0, 2.0, 5.0, 6.0, 40.0] {
            for i in 0..200 {
                let x = 1e-3 * 1.1f64.powi(i);
                let (h, dh) = hill_and_derivative(x, 1.42, n);
                let r = (1.42 / x).powf(n);
                let (h0, dh0) = (1.0 / (1.0 + r), n * r / (x * (1.0 + r) * (1.0 + r)));
                assert!(
                    (h - h0).abs() <= 1e-13 * h0.max(1e-300),
                    "n {n} x {x}: {h} vs {h0}"
                );
                assert!(
                    (dh - dh0).abs() <= 1e-12 * dh0.abs().max(1e-300),
                    "n {n} x {x}"
                );
            }
        }
    }
}
