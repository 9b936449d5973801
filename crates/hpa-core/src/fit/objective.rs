//! The fitting problem and its objective, in φ = ln θ of the free parameters:
//!
//! J(φ) = Σᵢ ((ln yᵢ − ln fᵢ(φ)) / σ)² + Σⱼ ((φⱼ − ln mⱼ) / ωⱼ)²,   σ² = ln(1 + cv_assay²),
//!
//! −2 log posterior up to a constant for a proportional (log-normal) assay error yᵢ = fᵢ·e^εᵢ and
//! the log-normal priors of [`super::prior`]. A value below the limit of quantification
//! contributes −2 ln Φ((ln LOQ − ln fᵢ)/σ) instead (Beal's M3, [`super::censored`]). fᵢ is the
//! simulated cortisol at the i-th
//! measurement ([`crate::plant::simulate::states_at`]: taken before a dose at the same instant).
//! The sensitivities ∂ ln f / ∂φ are finite differences: forward ones ([`FD_STEP_FORWARD`]) steer
//! the search, central ones (step [`FD_STEP`] in φ) give the Jacobian at the estimate, whose
//! accuracy is checked against Richardson-extrapolated differences of a tight 8th-order solve and
//! against an analytic case in the tests.

use nalgebra::{DMatrix, DVector};

use super::censored;
use super::prior::Prior;
use crate::assay::MeasurementKind;
use crate::design::equilibrium::equilibrium;
use crate::dosing::{DoseEvent, DoseModel};
use crate::error::{HpaError, Result};
use crate::model::CORTISOL;
use crate::patient::Patient;
use crate::plant::simulate::{Plant, PlantState, SimOptions, states_at};

/// Central-difference step in ln θ (the Jacobian at the estimate, behind the covariance). With
/// [`FIT_OPTIONS`]' rtol 1e-8 the rounding part of the error (≈ 1e-8 / h) and the truncation part
/// (≈ h²/6 · f‴) are both about 1e-5 relative.
pub const FD_STEP: f64 = 1e-3;
/// Forward-difference step in ln θ of the search's Jacobians (p simulations instead of 2p; with
/// [`SEARCH_OPTIONS`] an error of about 2e-3 relative, which only steers the search: it stops on
/// the objective itself).
pub const FD_STEP_FORWARD: f64 = 3e-4;
/// Integration settings of the search, Dopri5 at rtol 1e-4: on a week of hc20 (`primary-hc`,
/// oral doses) its predictions at a day curve are within 1e-6 relative of a tight solve, five
/// orders below the assay's error, and over 40 simulated patients its estimates lie within
/// 1e-4 in ln θ (0.2 % of their sd) of a search at rtol 1e-7, for about half the work. The
/// estimate is then evaluated with [`FIT_OPTIONS`].
pub const SEARCH_OPTIONS: SimOptions = SimOptions {
    method: crate::plant::simulate::Method::Dopri5,
    rtol: 1e-4,
    atol: 1e-6,
};
/// Integration settings of the fit's estimate, covariance and residuals: Dop853 at rtol 1e-8
/// (the data carry ≥ 1 % assay error; the predictions stay within about 1e-9 relative of a
/// tight solve), with about two thirds of Dopri5's right-hand sides at the same tolerance.
pub const FIT_OPTIONS: SimOptions = SimOptions {
    method: crate::plant::simulate::Method::Dop853,
    rtol: 1e-8,
    atol: 1e-10,
};

/// One measured cortisol value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Minutes from 00:00 of day 1 of the history.
    pub t_min: f64,
    /// Measured cortisol [µg/dL] of `kind`, > 0; with `below_loq` the limit of quantification.
    pub cortisol_ug_dl: f64,
    /// What was measured: serum total (the usual day curve), serum free or saliva (these need
    /// binding kinetics).
    pub kind: MeasurementKind,
    /// The assay reported "below `cortisol_ug_dl`" (its limit of quantification): the value is
    /// censored and enters the fit by Beal's M3 likelihood.
    pub below_loq: bool,
}

impl Observation {
    /// A quantified value [µg/dL] at `t_min`.
    pub fn measured(t_min: f64, cortisol_ug_dl: f64) -> Self {
        Observation {
            t_min,
            cortisol_ug_dl,
            kind: MeasurementKind::SerumTotal,
            below_loq: false,
        }
    }

    /// A value reported below the limit of quantification `loq_ug_dl` at `t_min`.
    pub fn below(t_min: f64, loq_ug_dl: f64) -> Self {
        Observation {
            t_min,
            cortisol_ug_dl: loq_ug_dl,
            kind: MeasurementKind::SerumTotal,
            below_loq: true,
        }
    }
}

/// ln f of predictions `f`; an error if one is not positive and finite.
fn log_of(f: &[f64]) -> Result<DVector<f64>> {
    if let Some(v) = f.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
        return Err(HpaError::numerical(
            "fit",
            format!("predicted cortisol {v} µg/dL is not positive"),
        ));
    }
    Ok(DVector::from_iterator(f.len(), f.iter().map(|v| v.ln())))
}

/// How the data rows of a Jacobian are weighted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Rows {
    /// ∂r/∂φ itself (the search's steps).
    Slope,
    /// Rows whose JᵀJ is the curvature of J in ln f (the Laplace covariance); the same as
    /// `Slope` except for censored rows.
    Information,
}

/// Where the history starts at t = 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Start {
    /// The untreated equilibrium of the circadian-averaged model of each candidate patient
    /// (recomputed as the parameters change).
    UntreatedEquilibrium,
    /// A fixed state.
    State(PlantState),
}

/// A fit: the population patient, the dose history, the measurements and the priors.
#[derive(Debug, Clone)]
pub struct Problem {
    /// The population patient (preset with any overrides): every parameter not fitted.
    pub patient: Patient,
    pub dose_model: DoseModel,
    pub start: Start,
    /// Every dose of the history.
    pub doses: Vec<DoseEvent>,
    pub observations: Vec<Observation>,
    /// One prior per free parameter, in the order of φ.
    pub priors: Vec<Prior>,
    /// Coefficient of variation of the assay (0.1 = 10 %).
    pub assay_cv: f64,
    /// Integration settings of every prediction.
    pub options: SimOptions,
}

impl Problem {
    /// σ of the log residual: sqrt(ln(1 + cv²)).
    pub fn sigma(&self) -> f64 {
        (1.0 + self.assay_cv * self.assay_cv).ln().sqrt()
    }

    /// φ at the prior medians.
    pub fn phi_median(&self) -> DVector<f64> {
        DVector::from_iterator(self.priors.len(), self.priors.iter().map(|p| p.median.ln()))
    }

    /// Lower and upper bounds of φ.
    pub fn phi_bounds(&self) -> (DVector<f64>, DVector<f64>) {
        let n = self.priors.len();
        (
            DVector::from_iterator(n, self.priors.iter().map(|p| p.lower.ln())),
            DVector::from_iterator(n, self.priors.iter().map(|p| p.upper.ln())),
        )
    }

    /// The patient with the free parameters at θ = e^φ.
    pub fn patient_at(&self, phi: &DVector<f64>) -> Result<Patient> {
        let mut p = self.patient.clone();
        for (prior, v) in self.priors.iter().zip(phi.iter()) {
            p.set_param(&prior.name, v.exp())?;
        }
        Ok(p)
    }

    /// The start state of the history for `patient`.
    pub fn start_state(&self, patient: &Patient) -> Result<PlantState> {
        match self.start {
            Start::UntreatedEquilibrium => Ok(PlantState::new(equilibrium(patient)?.state)),
            Start::State(s) => Ok(s),
        }
    }

    /// Cortisol of `patient` at each of `times_min` under the history [µg/dL].
    pub fn cortisol_at(&self, patient: &Patient, times_min: &[f64]) -> Result<Vec<f64>> {
        let mut plant = Plant::new(patient, self.dose_model);
        plant.options = self.options;
        let x0 = self.start_state(patient)?;
        Ok(states_at(&plant, x0, &self.doses, times_min)?
            .iter()
            .map(|s| s.x[CORTISOL])
            .collect())
    }

    /// Predicted cortisol at the observations for the patient at φ, each of its observation's
    /// kind [µg/dL].
    pub fn predict(&self, phi: &DVector<f64>) -> Result<Vec<f64>> {
        let patient = self.patient_at(phi)?;
        let times: Vec<f64> = self.observations.iter().map(|o| o.t_min).collect();
        self.cortisol_at(&patient, &times)?
            .iter()
            .zip(&self.observations)
            .map(|(c, o)| o.kind.of(&patient, *c))
            .collect()
    }

    /// ln f at the observations; an error if a prediction is not positive and finite.
    pub fn log_prediction(&self, phi: &DVector<f64>) -> Result<DVector<f64>> {
        log_of(&self.predict(phi)?)
    }

    /// The weighted residual vector r(φ) from the predictions `predicted` at φ (as
    /// [`Self::predict`] returns them), without simulating again.
    pub fn residuals_of(&self, phi: &DVector<f64>, predicted: &[f64]) -> Result<DVector<f64>> {
        Ok(self.residuals_from(phi, &log_of(predicted)?))
    }

    /// The weighted residual vector r(φ) (data, then priors) with J(φ) = |r|².
    pub fn residuals(&self, phi: &DVector<f64>) -> Result<DVector<f64>> {
        let lf = self.log_prediction(phi)?;
        Ok(self.residuals_from(phi, &lf))
    }

    /// Whether any observation is below the limit of quantification.
    pub fn has_censored(&self) -> bool {
        self.observations.iter().any(|o| o.below_loq)
    }

    /// z = (ln y − ln f)/σ of observation `i`: its standardized log residual, or for a censored
    /// one the standardized distance of the LOQ above the prediction.
    fn z(&self, i: usize, log_f: f64) -> f64 {
        (self.observations[i].cortisol_ug_dl.ln() - log_f) / self.sigma()
    }

    fn residuals_from(&self, phi: &DVector<f64>, log_f: &DVector<f64>) -> DVector<f64> {
        let n = self.observations.len();
        let mut r = DVector::zeros(n + self.priors.len());
        for (i, o) in self.observations.iter().enumerate() {
            let z = self.z(i, log_f[i]);
            r[i] = if o.below_loq {
                censored::residual(z)
            } else {
                z
            };
        }
        for (j, p) in self.priors.iter().enumerate() {
            r[n + j] = (phi[j] - p.median.ln()) / p.omega();
        }
        r
    }

    /// The objective J(φ) = |r(φ)|² (−2 log posterior + const).
    pub fn objective(&self, phi: &DVector<f64>) -> Result<f64> {
        Ok(self.residuals(phi)?.norm_squared())
    }

    /// ∂ ln f / ∂φ at the observations (rows) by central differences with step `h`.
    pub fn log_sensitivities(&self, phi: &DVector<f64>, h: f64) -> Result<DMatrix<f64>> {
        let n = self.observations.len();
        let mut s = DMatrix::zeros(n, phi.len());
        for j in 0..phi.len() {
            let (mut up, mut dn) = (phi.clone(), phi.clone());
            up[j] += h;
            dn[j] -= h;
            let d = (self.log_prediction(&up)? - self.log_prediction(&dn)?) / (2.0 * h);
            s.set_column(j, &d);
        }
        Ok(s)
    }

    /// ∂ ln f / ∂φ by forward differences from ln f at `phi` given as `log_f`.
    pub fn log_sensitivities_forward(
        &self,
        phi: &DVector<f64>,
        log_f: &DVector<f64>,
        h: f64,
    ) -> Result<DMatrix<f64>> {
        let mut s = DMatrix::zeros(self.observations.len(), phi.len());
        for j in 0..phi.len() {
            let mut up = phi.clone();
            up[j] += h;
            s.set_column(j, &((self.log_prediction(&up)? - log_f) / h));
        }
        Ok(s)
    }

    /// ∂r/∂φ (central differences): −(∂ ln f/∂φ)/σ over the data rows, diag(1/ω) over the prior
    /// rows.
    ///
    /// For a censored observation the row carries the curvature of its term instead of its
    /// slope, so that JᵀJ is the Laplace precision (see [`super::censored`]).
    pub fn jacobian(&self, phi: &DVector<f64>) -> Result<DMatrix<f64>> {
        let sens = self.log_sensitivities(phi, FD_STEP)?;
        let log_f = if self.has_censored() {
            self.log_prediction(phi)?
        } else {
            DVector::zeros(self.observations.len())
        };
        Ok(self.jacobian_from(&sens, &log_f, Rows::Information))
    }

    /// ∂r/∂φ by forward differences, given the residuals `r` at `phi` (the search's Jacobian).
    pub fn jacobian_forward(&self, phi: &DVector<f64>, r: &DVector<f64>) -> Result<DMatrix<f64>> {
        let s = self.sigma();
        // ln f follows from r for quantified rows; a censored row's r does not give it back.
        let log_f = if self.has_censored() {
            self.log_prediction(phi)?
        } else {
            DVector::from_iterator(
                self.observations.len(),
                self.observations
                    .iter()
                    .enumerate()
                    .map(|(i, o)| o.cortisol_ug_dl.ln() - s * r[i]),
            )
        };
        let sens = self.log_sensitivities_forward(phi, &log_f, FD_STEP_FORWARD)?;
        Ok(self.jacobian_from(&sens, &log_f, Rows::Slope))
    }

    /// The Jacobian from ∂ ln f/∂φ (`sens`) and ln f (`log_f`, read for censored rows only).
    fn jacobian_from(&self, sens: &DMatrix<f64>, log_f: &DVector<f64>, rows: Rows) -> DMatrix<f64> {
        let n = self.observations.len();
        let p = sens.ncols();
        let s = self.sigma();
        let mut jac = DMatrix::zeros(n + p, p);
        for (i, o) in self.observations.iter().enumerate() {
            // dr/d ln f: −1/σ for a quantified row; dr/dz · dz/d ln f for a censored one.
            let factor = if o.below_loq {
                let z = self.z(i, log_f[i]);
                match rows {
                    Rows::Slope => -censored::residual_slope(z) / s,
                    Rows::Information => censored::information_weight(z) / s,
                }
            } else {
                -1.0 / s
            };
            for j in 0..p {
                jac[(i, j)] = factor * sens[(i, j)];
            }
        }
        for (j, prior) in self.priors.iter().enumerate() {
            jac[(n + j, j)] = 1.0 / prior.omega();
        }
        jac
    }
}
