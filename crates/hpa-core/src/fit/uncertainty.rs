//! Uncertainty at the MAP estimate (Laplace approximation): the posterior of φ = ln θ is taken as
//! N(φ̂, Σ) with Σ = H⁻¹ and H the Gauss–Newton Hessian of ½|r|², JᵀJ (the second-derivative
//! term Σ rᵢ ∇²rᵢ is dropped; the tests compare with a finite-difference Hessian and with an
//! exactly linear-Gaussian case). Then per parameter: sd of ln θ, se = θ̂·sd (delta method),
//! rse = 100·sd %, the log-normal 95 % interval θ̂·e^(±1.96 sd), and the correlations. Posterior
//! draws are φ̂ + L z with Σ = L Lᵀ and z from the seeded generator of [`crate::plant::noise`].

use nalgebra::{DMatrix, DVector};

use crate::error::{HpaError, Result};
use crate::plant::noise::GaussianNoise;

/// z of a two-sided 95 % normal interval.
pub const Z95: f64 = 1.959_963_984_540_054;

/// Σ = (JᵀJ)⁻¹ from the Jacobian of the weighted residuals (data and prior rows).
pub fn laplace_covariance(jacobian: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let h = jacobian.transpose() * jacobian;
    h.cholesky().map(|c| c.inverse()).ok_or_else(|| {
        HpaError::numerical("Laplace covariance", "the Hessian is not positive definite")
    })
}

/// Correlation matrix of a covariance matrix.
pub fn correlation(cov: &DMatrix<f64>) -> DMatrix<f64> {
    let sd: Vec<f64> = (0..cov.nrows()).map(|i| cov[(i, i)].sqrt()).collect();
    DMatrix::from_fn(cov.nrows(), cov.ncols(), |i, j| {
        cov[(i, j)] / (sd[i] * sd[j])
    })
}

/// Covariance from standard deviations and a correlation matrix.
pub fn covariance_from(sd: &[f64], corr: &DMatrix<f64>) -> DMatrix<f64> {
    DMatrix::from_fn(sd.len(), sd.len(), |i, j| corr[(i, j)] * sd[i] * sd[j])
}

/// `n` draws of N(mean, cov), reproducible with `seed`; each is clamped to `[lo, hi]`.
pub fn posterior_draws(
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
    lo: &DVector<f64>,
    hi: &DVector<f64>,
    n: usize,
    seed: u64,
) -> Result<Vec<DVector<f64>>> {
    let l = cov.clone().cholesky().map(|c| c.l()).ok_or_else(|| {
        HpaError::numerical("posterior draws", "the covariance is not positive definite")
    })?;
    let mut g = GaussianNoise::new(seed, 1.0);
    Ok((0..n)
        .map(|_| {
            let z = DVector::from_fn(mean.len(), |_, _| g.sample());
            (mean + &l * z).zip_zip_map(lo, hi, |v, a, b| v.clamp(a, b))
        })
        .collect())
}

/// The q-quantile (0 ≤ q ≤ 1) of `values` by linear interpolation between order statistics.
pub fn quantile(values: &mut [f64], q: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    let pos = q.clamp(0.0, 1.0) * (values.len() - 1) as f64;
    let (i, frac) = (pos.floor() as usize, pos.fract());
    if i + 1 < values.len() {
        values[i] + frac * (values[i + 1] - values[i])
    } else {
        values[i]
    }
}

/// Pointwise 5 %, 50 % and 95 % quantiles of curves sampled on one grid (`curves[draw][t]`).
pub fn band(curves: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let n_t = curves.first().map_or(0, Vec::len);
    let mut out = (
        Vec::with_capacity(n_t),
        Vec::with_capacity(n_t),
        Vec::with_capacity(n_t),
    );
    let mut col = Vec::with_capacity(curves.len());
    for t in 0..n_t {
        col.clear();
        col.extend(curves.iter().map(|c| c[t]));
        out.0.push(quantile(&mut col, 0.05));
        out.1.push(quantile(&mut col, 0.50));
        out.2.push(quantile(&mut col, 0.95));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_reproduce_the_covariance_and_the_seed() {
        let cov = DMatrix::from_row_slice(2, 2, &[0.04, -0.018, -0.018, 0.09]);
        let mean = DVector::from_vec(vec![1.0, -2.0]);
        let big = DVector::from_element(2, 1e9);
        let d = posterior_draws(&mean, &cov, &-&big, &big, 40_000, 7).unwrap();
        let n = d.len() as f64;
        let m: DVector<f64> = d.iter().fold(DVector::zeros(2), |a, x| a + x) / n;
        let c: DMatrix<f64> = d.iter().fold(DMatrix::zeros(2, 2), |a, x| {
            a + (x - &m) * (x - &m).transpose()
        }) / n;
        assert!((m - &mean).amax() < 0.01);
        assert!((c - &cov).amax() < 0.003);
        let again = posterior_draws(&mean, &cov, &-&big, &big, 3, 7).unwrap();
        assert_eq!(again[2], d[2]);
        let r = correlation(&cov);
        assert!((r[(0, 1)] + 0.3).abs() < 1e-12);
        assert!((covariance_from(&[0.2, 0.3], &r) - cov).amax() < 1e-15);
    }

    #[test]
    fn quantiles_interpolate_order_statistics() {
        let mut v: Vec<f64> = (0..=100).rev().map(f64::from).collect();
        assert_eq!(quantile(&mut v, 0.05), 5.0);
        assert_eq!(quantile(&mut v, 0.5), 50.0);
        let (lo, mid, hi) = band(&[vec![1.0, 10.0], vec![3.0, 30.0], vec![2.0, 20.0]]);
        assert_eq!(mid, vec![2.0, 20.0]);
        assert!((lo[0] - 1.1).abs() < 1e-12 && (hi[1] - 29.0).abs() < 1e-12);
    }
}
