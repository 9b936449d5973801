//! Individual fitting: the maximum a posteriori (MAP) estimate of chosen parameters of a patient
//! from their dose history and measured cortisol (a clinic's day curve), with its Laplace
//! uncertainty and a posterior prediction band. No I/O.
//!
//! - [`prior`]: log-normal priors and bounds of the free parameters;
//! - [`objective`]: the problem, the weighted residuals (proportional assay error on the log
//!   scale, priors), finite-difference sensitivities;
//! - [`optimizer`]: a box-constrained Levenberg–Marquardt search in φ = ln θ;
//! - [`uncertainty`]: covariance from the Hessian at the MAP, correlations, posterior draws;
//! - [`posterior_plan`]: a dose schedule evaluated on posterior draws (band, risks).
//!
//! Several starts: the objective is evaluated on a 3-level design around the prior medians
//! (median, median·e^(±1.5ω) per parameter; axes only beyond 3 parameters) and, for the oral
//! model with both rates free, at the flip-flop mirror of the best point (ka and w3 swapped,
//! kappa scaled by ka/w3 to keep the curve); the search runs from the best two. The priors
//! (ka's median 0.06 /min far above w3's 0.0019 /min) make the mirror branch costly, and a fit
//! that still ends with ka < w3 is flagged.
//!
//! Values below the assay's limit of quantification are censored observations (Beal's M3,
//! [`censored`]). The search checks the current cancellation token ([`crate::cancel`]) at every
//! iteration, as the integrator does at its steps.

pub mod censored;
pub mod objective;
pub mod optimizer;
pub mod posterior_plan;
pub mod prior;
pub mod uncertainty;

use nalgebra::{DMatrix, DVector};

pub use objective::{FIT_OPTIONS, Observation, Problem, Start};
pub use prior::Prior;

use crate::error::{HpaError, Result, num, num4};
use crate::params::Domain;
use crate::patient::Patient;
use crate::plant::simulate::SimOptions;
use optimizer::{LmSettings, levenberg_marquardt};
use uncertainty::{Z95, band, correlation, laplace_covariance, posterior_draws};

/// A 95 % interval wider than this factor (hi/lo) is flagged.
pub const WIDE_INTERVAL_FACTOR: f64 = 10.0;
/// An RMS of standardized log residuals above this is a misfit far beyond the assay error.
pub const MISFIT_LIMIT: f64 = 3.0;
/// The fitted patient counts as worse than the population when its RMSE (µg/dL) is larger by
/// more than this share (the fit minimizes log-scale errors, so the linear RMSE may differ by a
/// few per cent either way).
pub const WORSE_MARGIN: f64 = 0.05;
/// An estimate this many prior sd (of ln θ) from the prior median is flagged.
pub const FAR_FROM_PRIOR_Z: f64 = 3.0;
/// Within this distance of a bound in ln θ an estimate counts as at the bound.
pub const AT_BOUND_LN: f64 = 1e-3;
/// Two estimates whose posterior correlation reaches this (in size) are not determined
/// separately: the data fix a combination of them (a clean day curve gives w3–kappa about 0.85,
/// a flat one 0.98; kappa–F is always about −0.99, only their product enters).
pub const CORRELATION_LIMIT: f64 = 0.95;
/// An estimate whose posterior sd (of ln θ) is at least this share of its prior sd is hardly
/// informed by the data: the prior, not the measurements, sets it.
pub const PRIOR_DOMINATED_SHARE: f64 = 0.8;
/// Most free parameters of one fit: each costs simulations at every step of the search (a day
/// curve determines two or three), so the bound keeps a fit's work bounded.
pub const MAX_FREE_PARAMETERS: usize = 6;
/// The assay cv accepted by a fit: no cortisol assay is more precise than 0.5 %, and below it
/// the data term swamps the priors to rounding (the Laplace Hessian loses definiteness).
pub const ASSAY_CV_RANGE: (f64, f64) = (0.005, 2.0);

/// Settings of the search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitSettings {
    pub lm: LmSettings,
    /// How many of the best design points the search starts from.
    pub starts: usize,
    /// Integration settings of the search (the ranking of the design points and the
    /// Levenberg–Marquardt steps); the estimate is then evaluated with the problem's own.
    pub search: SimOptions,
}

impl Default for FitSettings {
    fn default() -> Self {
        FitSettings {
            lm: LmSettings::default(),
            starts: 2,
            search: objective::SEARCH_OPTIONS,
        }
    }
}

/// Something the physician must know about a fit.
#[derive(Debug, Clone, PartialEq)]
pub enum FitWarning {
    /// No stopping rule was met.
    NotConverged { iterations: usize },
    /// An estimate sits at a bound of the search.
    AtBound {
        name: String,
        estimate: f64,
        bound: f64,
    },
    /// The 95 % interval spans more than [`WIDE_INTERVAL_FACTOR`].
    WideInterval { name: String, lo: f64, hi: f64 },
    /// The data are fitted far worse than the assay error allows.
    Misfit {
        rms_standardized: f64,
        assay_cv: f64,
    },
    /// The fitted patient predicts the measurements worse (RMSE, by more than [`WORSE_MARGIN`])
    /// than the population patient.
    WorseThanPopulation {
        fitted_rmse_ug_dl: f64,
        population_rmse_ug_dl: f64,
    },
    /// An estimate lies more than [`FAR_FROM_PRIOR_Z`] prior sd from the prior median (an
    /// implausible patient, or data in another unit).
    FarFromPrior {
        name: String,
        estimate: f64,
        median: f64,
        z: f64,
    },
    /// Absorption slower than elimination (the oral model's flip-flop branch; `w3` is the
    /// elimination rate, cl_free/v_free under binding kinetics).
    FlipFlop { ka: f64, w3: f64 },
    /// Two estimates correlated beyond [`CORRELATION_LIMIT`]: the data determine a combination
    /// of them, not each.
    Correlated {
        a: String,
        b: String,
        correlation: f64,
    },
    /// The posterior of an estimate is nearly its prior ([`PRIOR_DOMINATED_SHARE`]).
    PriorDominated {
        name: String,
        sd_log: f64,
        prior_sd_log: f64,
    },
}

impl std::fmt::Display for FitWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FitWarning::NotConverged { iterations } => write!(
                f,
                "the fit did not converge in {iterations} iterations; the estimates may not be the best fit"
            ),
            FitWarning::AtBound {
                name,
                estimate,
                bound,
            } => write!(
                f,
                "{name} = {} sits at the bound {} of its search range: the data push it beyond what the prior allows (check the measurements, their unit and the dose history)",
                num4(*estimate),
                num4(*bound)
            ),
            FitWarning::WideInterval { name, lo, hi } => write!(
                f,
                "the 95% interval of {name} ({} to {}) spans more than a factor {WIDE_INTERVAL_FACTOR}: the measurements hardly determine it",
                num4(*lo),
                num4(*hi)
            ),
            FitWarning::Misfit {
                rms_standardized,
                assay_cv,
            } => write!(
                f,
                "the fitted curve misses the measurements by {rms_standardized:.1} times the assay error (cv {:.0}%) RMS: the model does not describe these data (check the unit, times and doses)",
                100.0 * assay_cv
            ),
            FitWarning::WorseThanPopulation {
                fitted_rmse_ug_dl,
                population_rmse_ug_dl,
            } => write!(
                f,
                "the fitted patient predicts the measurements worse ({fitted_rmse_ug_dl:.2} µg/dL RMS) than the unfitted patient ({population_rmse_ug_dl:.2} µg/dL): the prior dominates; prefer the unfitted patient or widen the prior"
            ),
            FitWarning::FarFromPrior {
                name,
                estimate,
                median,
                z,
            } => write!(
                f,
                "{name} = {} lies {:.1} prior standard deviations {} the population's {}: an implausible patient (check the measurements' unit, times and doses)",
                num4(*estimate),
                z.abs(),
                if *z < 0.0 { "below" } else { "above" },
                num4(*median)
            ),
            FitWarning::FlipFlop { ka, w3 } => write!(
                f,
                "absorption (ka = {} /min) is slower than elimination (w3 = {} /min): the oral model's flip-flop branch; the two rates may be swapped",
                num4(*ka),
                num4(*w3)
            ),
            FitWarning::Correlated { a, b, correlation } => write!(
                f,
                "{a} and {b} are not identifiable separately from these measurements (posterior correlation {:.3}): the data fix a combination of them, not each; fix one (leave it out of the free parameters or give it a narrow prior) or measure where they differ (e.g. more samples after a dose)",
                correlation
            ),
            FitWarning::PriorDominated {
                name,
                sd_log,
                prior_sd_log,
            } => write!(
                f,
                "the measurements add little about {name}: its posterior spread is {:.0}% of the prior's, so its estimate is mostly the prior; fix it or measure more",
                100.0 * sd_log / prior_sd_log
            ),
        }
    }
}

/// One fitted parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    pub prior: Prior,
    /// MAP estimate [unit of the parameter].
    pub estimate: f64,
    /// Posterior sd of ln θ.
    pub sd_log: f64,
    /// Upper end of the parameter's domain, if it has one (F ≤ 1.5, rho ≤ 1): the interval
    /// stays below it.
    pub domain_upper: Option<f64>,
}

impl Estimate {
    /// Standard error by the delta method, θ̂·sd(ln θ).
    pub fn se(&self) -> f64 {
        self.estimate * self.sd_log
    }
    /// Relative standard error [%], 100·sd(ln θ).
    pub fn rse_percent(&self) -> f64 {
        100.0 * self.sd_log
    }
    /// The 95 % interval: θ̂·e^(±1.96 sd) on the log scale of a parameter without an upper
    /// bound; for one in (0, b] the same Laplace posterior taken to the logit scale
    /// ψ = ln(θ/(b − θ)) (sd_ψ = sd_φ · b/(b − θ̂), the delta method) and back, so the interval
    /// stays inside the domain. Both are the Wald interval of a scale on which the parameter is
    /// unbounded.
    pub fn ci95(&self) -> (f64, f64) {
        match self.domain_upper {
            Some(b) if self.estimate < b => {
                let psi = (self.estimate / (b - self.estimate)).ln();
                let sd = self.sd_log * b / (b - self.estimate);
                let back = |v: f64| b / (1.0 + (-v).exp());
                (back(psi - Z95 * sd), back(psi + Z95 * sd))
            }
            _ => {
                let w = (Z95 * self.sd_log).exp();
                (self.estimate / w, self.estimate * w)
            }
        }
    }
}

/// Measured against predicted at one observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Residual {
    pub t_min: f64,
    pub measured_ug_dl: f64,
    /// Individual prediction (the fitted patient).
    pub predicted_ug_dl: f64,
    /// Population prediction (the patient at the prior medians).
    pub population_ug_dl: f64,
}

/// A finished fit.
#[derive(Debug, Clone)]
pub struct FitResult {
    /// The dose model the patient was fitted with (a plan must use the same).
    pub dose_model: crate::dosing::DoseModel,
    pub estimates: Vec<Estimate>,
    /// MAP in φ = ln θ.
    pub phi: DVector<f64>,
    /// Posterior covariance of φ (Laplace).
    pub covariance: DMatrix<f64>,
    pub correlation: DMatrix<f64>,
    /// J(φ̂) = −2 log posterior + const.
    pub objective: f64,
    pub converged: bool,
    /// Outer iterations of the best search.
    pub iterations: usize,
    /// Searches run.
    pub starts: usize,
    /// RMS of measured − predicted over the quantified measurements [µg/dL].
    pub rmse_ug_dl: f64,
    /// The same for the population patient.
    pub population_rmse_ug_dl: f64,
    pub residuals: Vec<Residual>,
    /// The fitted patient (every parameter not fitted as in the problem's patient).
    pub patient: Patient,
    pub warnings: Vec<FitWarning>,
}

/// The cortisol elimination half-life of a patient [min]: ln 2 / w3 (linear kinetics), or the
/// free cortisol's ln 2·v_free/cl_free (binding), if the model has an elimination rate.
pub fn half_life_min(patient: &Patient) -> Option<f64> {
    patient
        .elimination_per_min()
        .map(|w| std::f64::consts::LN_2 / w)
}

/// Check the problem before fitting: priors, enough observations, positive values.
pub fn check_problem(problem: &Problem) -> Result<()> {
    let p = problem.priors.len();
    if p == 0 {
        return Err(HpaError::input(
            "free parameters",
            "none; name at least one",
        ));
    }
    if p > MAX_FREE_PARAMETERS {
        return Err(HpaError::input(
            "free parameters",
            format!(
                "{p} named; at most {MAX_FREE_PARAMETERS} can be fitted at once (a day curve \
                 determines two or three)"
            ),
        ));
    }
    for (i, a) in problem.priors.iter().enumerate() {
        if problem.priors[..i].iter().any(|b| b.name == a.name) {
            return Err(HpaError::input(
                "free parameters",
                format!("`{}` is named twice", a.name),
            ));
        }
        let domain = prior::domain_of(&problem.patient, &a.name).ok_or_else(|| {
            HpaError::input(
                "free parameters",
                format!("the patient has no parameter `{}`", a.name),
            )
        })?;
        a.validate(domain)?;
        if a.median >= a.upper || a.median <= a.lower {
            return Err(HpaError::input(
                format!("prior of `{}`", a.name),
                format!(
                    "its median {} sits at an end of its search range [{}, {}] (the parameter's \
                     domain: {}), where a log-normal prior is cut in half and the fit cannot \
                     move; give a prior whose median lies inside the range (a table [{}] with \
                     median and upper in the prior file), or leave `{}` out of the free \
                     parameters",
                    num(a.median),
                    num(a.lower),
                    num(a.upper),
                    domain.describe(),
                    a.name,
                    a.name
                ),
            ));
        }
    }
    let n = problem.observations.len();
    if n < p + 1 {
        return Err(HpaError::input(
            "measurements",
            format!(
                "{n} measurements for {p} free parameters; at least {} are needed",
                p + 1
            ),
        ));
    }
    if let Some(o) = problem
        .observations
        .iter()
        .find(|o| !(o.cortisol_ug_dl.is_finite() && o.cortisol_ug_dl > 0.0 && o.t_min >= 0.0))
    {
        return Err(HpaError::input(
            "measurements",
            format!(
                "cortisol {} µg/dL at t = {} min; expected a positive value at t >= 0",
                num(o.cortisol_ug_dl),
                num(o.t_min)
            ),
        ));
    }
    if problem.observations.iter().all(|o| o.below_loq) {
        return Err(HpaError::input(
            "measurements",
            "every value is below the limit of quantification; at least one must be measured",
        ));
    }
    if let Some(o) = problem.observations.iter().find(|o| o.kind.needs_binding()) {
        o.kind.of(&problem.patient, 1.0).map_err(|e| {
            HpaError::input(
                "measurements",
                format!("the measurement at t = {} min: {e}", o.t_min),
            )
        })?;
    }
    check_assay_cv(problem.assay_cv)
}

/// Check an assay cv against [`ASSAY_CV_RANGE`].
pub fn check_assay_cv(cv: f64) -> Result<()> {
    let (lo, hi) = ASSAY_CV_RANGE;
    if !(cv.is_finite() && cv >= lo && cv < hi) {
        return Err(HpaError::input(
            "assay cv",
            format!(
                "{}; expected a coefficient of variation from {lo} (0.5 %, the most precise \
                 assays) to below {hi}, e.g. 0.1",
                num(cv)
            ),
        ));
    }
    Ok(())
}

/// Index of a prior by parameter name.
fn index_of(problem: &Problem, name: &str) -> Option<usize> {
    problem.priors.iter().position(|p| p.name == name)
}

/// The design points of the multi-start, in φ.
fn design_points(problem: &Problem) -> Vec<DVector<f64>> {
    let m = problem.phi_median();
    let p = m.len();
    let levels = [0.0, -1.5, 1.5];
    let mut pts = Vec::new();
    if p <= 3 {
        let total = 3usize.pow(p as u32);
        for code in 0..total {
            let mut x = m.clone();
            let mut c = code;
            for j in 0..p {
                x[j] += levels[c % 3] * problem.priors[j].omega();
                c /= 3;
            }
            pts.push(x);
        }
    } else {
        pts.push(m.clone());
        for j in 0..p {
            for l in &levels[1..] {
                let mut x = m.clone();
                x[j] += l * problem.priors[j].omega();
                pts.push(x);
            }
        }
    }
    let (lo, hi) = problem.phi_bounds();
    pts.into_iter()
        .map(|x| x.zip_zip_map(&lo, &hi, |v, a, b| v.clamp(a, b)))
        .collect()
}

/// The flip-flop mirror of `x` (ka ↔ w3, kappa·ka/w3) when ka, w3 and kappa are all free.
fn flip_flop_mirror(problem: &Problem, x: &DVector<f64>) -> Option<DVector<f64>> {
    let (ika, iw3, ik) = (
        index_of(problem, "ka")?,
        index_of(problem, "w3")?,
        index_of(problem, "kappa")?,
    );
    let mut y = x.clone();
    y[ika] = x[iw3];
    y[iw3] = x[ika];
    y[ik] = x[ik] + x[ika] - x[iw3];
    let (lo, hi) = problem.phi_bounds();
    Some(y.zip_zip_map(&lo, &hi, |v, a, b| v.clamp(a, b)))
}

/// The MAP fit of `problem`.
pub fn fit(problem: &Problem, settings: &FitSettings) -> Result<FitResult> {
    check_problem(problem)?;
    let (lo, hi) = problem.phi_bounds();
    let search = Problem {
        options: settings.search,
        ..problem.clone()
    };
    // Rank the design points by the objective (a point whose simulation fails is skipped).
    let mut first_error = None;
    let mut ranked: Vec<(f64, DVector<f64>)> = Vec::new();
    for x in design_points(problem) {
        match search.objective(&x) {
            Ok(j) => ranked.push((j, x)),
            Err(HpaError::Cancelled) => return Err(HpaError::Cancelled),
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut starts: Vec<DVector<f64>> = ranked
        .iter()
        .take(settings.starts.max(1))
        .map(|r| r.1.clone())
        .collect();
    if let Some(best) = ranked.first()
        && let Some(mirror) = flip_flop_mirror(problem, &best.1)
    {
        starts.push(mirror);
    }
    if starts.is_empty() {
        let names: Vec<&str> = problem.priors.iter().map(|p| p.name.as_str()).collect();
        return Err(HpaError::numerical(
            "fit",
            format!(
                "the model could not be simulated at any starting point of {} (the prior \
                 medians and {}·e^(±1.5ω)): {}; the fixed parameters of the patient are probably \
                 far from their presets",
                names.join(", "),
                if names.len() == 1 { "its" } else { "their" },
                first_error.map_or_else(|| "no point".to_string(), |e| e.to_string())
            ),
        ));
    }
    let mut best: Option<optimizer::LmOutcome> = None;
    let mut last_err = None;
    for x0 in &starts {
        match levenberg_marquardt(
            |x| search.residuals(x),
            |x, r| search.jacobian_forward(x, r),
            x0,
            &lo,
            &hi,
            &settings.lm,
        ) {
            Ok(out) => {
                if best.as_ref().is_none_or(|b| out.cost < b.cost) {
                    best = Some(out);
                }
            }
            Err(HpaError::Cancelled) => return Err(HpaError::Cancelled),
            Err(e) => last_err = Some(e),
        }
    }
    let best = best.ok_or_else(|| last_err.expect("at least one start"))?;
    summarize(problem, best, starts.len())
}

/// Estimates, uncertainty, residuals and warnings at the search's end point.
fn summarize(problem: &Problem, best: optimizer::LmOutcome, starts: usize) -> Result<FitResult> {
    let cov = laplace_covariance(&problem.jacobian(&best.x)?)?;
    let corr = correlation(&cov);
    let estimates: Vec<Estimate> = problem
        .priors
        .iter()
        .enumerate()
        .map(|(j, p)| Estimate {
            prior: p.clone(),
            estimate: best.x[j].exp(),
            sd_log: cov[(j, j)].sqrt(),
            domain_upper: match prior::domain_of(&problem.patient, &p.name) {
                Some(Domain::Closed(_, b) | Domain::LeftOpen(_, b)) if b.is_finite() => Some(b),
                _ => None,
            },
        })
        .collect();
    let patient = problem.patient_at(&best.x)?;
    let predicted = problem.predict(&best.x)?;
    let final_residuals = problem.residuals_of(&best.x, &predicted)?;
    let population = problem.predict(&problem.phi_median())?;
    let residuals: Vec<Residual> = problem
        .observations
        .iter()
        .zip(predicted.iter().zip(&population))
        .map(|(o, (p, q))| Residual {
            t_min: o.t_min,
            measured_ug_dl: o.cortisol_ug_dl,
            predicted_ug_dl: *p,
            population_ug_dl: *q,
        })
        .collect();
    // Errors over the quantified measurements (a censored one has no measured value).
    let quantified: Vec<usize> = (0..problem.observations.len())
        .filter(|&i| !problem.observations[i].below_loq)
        .collect();
    let rms = |f: &dyn Fn(&Residual) -> f64| {
        let ss: f64 = quantified.iter().map(|&i| f(&residuals[i]).powi(2)).sum();
        (ss / quantified.len() as f64).sqrt()
    };
    let rmse = rms(&|r| r.measured_ug_dl - r.predicted_ug_dl);
    let pop_rmse = rms(&|r| r.measured_ug_dl - r.population_ug_dl);
    let rms_std = rms(&|r| (r.measured_ug_dl.ln() - r.predicted_ug_dl.ln()) / problem.sigma());

    let mut warnings = Vec::new();
    if !best.converged {
        warnings.push(FitWarning::NotConverged {
            iterations: best.iterations,
        });
    }
    for e in &estimates {
        let l = e.estimate.ln();
        for bound in [e.prior.lower, e.prior.upper] {
            if (l - bound.ln()).abs() < AT_BOUND_LN {
                warnings.push(FitWarning::AtBound {
                    name: e.prior.name.clone(),
                    estimate: e.estimate,
                    bound,
                });
            }
        }
    }
    for e in &estimates {
        let z = (e.estimate / e.prior.median).ln() / e.prior.omega();
        if z.abs() > FAR_FROM_PRIOR_Z {
            warnings.push(FitWarning::FarFromPrior {
                name: e.prior.name.clone(),
                estimate: e.estimate,
                median: e.prior.median,
                z,
            });
        }
    }
    for e in &estimates {
        let (lo, hi) = e.ci95();
        if hi / lo > WIDE_INTERVAL_FACTOR {
            warnings.push(FitWarning::WideInterval {
                name: e.prior.name.clone(),
                lo,
                hi,
            });
        }
    }
    for (i, a) in estimates.iter().enumerate() {
        for (j, b) in estimates.iter().enumerate().skip(i + 1) {
            let r = corr[(i, j)];
            if r.abs() >= CORRELATION_LIMIT {
                warnings.push(FitWarning::Correlated {
                    a: a.prior.name.clone(),
                    b: b.prior.name.clone(),
                    correlation: r,
                });
            }
        }
    }
    for e in &estimates {
        if e.sd_log >= PRIOR_DOMINATED_SHARE * e.prior.omega() {
            warnings.push(FitWarning::PriorDominated {
                name: e.prior.name.clone(),
                sd_log: e.sd_log,
                prior_sd_log: e.prior.omega(),
            });
        }
    }
    if rms_std > MISFIT_LIMIT {
        warnings.push(FitWarning::Misfit {
            rms_standardized: rms_std,
            assay_cv: problem.assay_cv,
        });
    }
    if rmse > pop_rmse * (1.0 + WORSE_MARGIN) {
        warnings.push(FitWarning::WorseThanPopulation {
            fitted_rmse_ug_dl: rmse,
            population_rmse_ug_dl: pop_rmse,
        });
    }
    if problem.dose_model == crate::dosing::DoseModel::Oral
        && let Some(w3) = patient.elimination_per_min()
        && patient.dose.ka < w3
    {
        warnings.push(FitWarning::FlipFlop {
            ka: patient.dose.ka,
            w3,
        });
    }
    Ok(FitResult {
        dose_model: problem.dose_model,
        estimates,
        phi: best.x,
        covariance: cov,
        correlation: corr,
        objective: final_residuals.norm_squared(),
        converged: best.converged,
        iterations: best.iterations,
        starts,
        rmse_ug_dl: rmse,
        population_rmse_ug_dl: pop_rmse,
        residuals,
        patient,
        warnings,
    })
}

/// The Laplace posterior of the free parameters: φ = ln θ ~ N(φ̂, Σ).
#[derive(Debug, Clone, PartialEq)]
pub struct Posterior {
    pub names: Vec<String>,
    pub phi: DVector<f64>,
    pub covariance: DMatrix<f64>,
}

impl Posterior {
    /// From estimates, sd of ln θ per parameter and the correlation matrix (as in fit.json).
    pub fn from_summary(
        names: Vec<String>,
        estimates: &[f64],
        sd_log: &[f64],
        corr: &DMatrix<f64>,
    ) -> Result<Posterior> {
        let n = names.len();
        if estimates.len() != n || sd_log.len() != n || corr.nrows() != n || corr.ncols() != n {
            return Err(HpaError::input(
                "posterior",
                "names, estimates, standard errors and correlations differ in size",
            ));
        }
        if estimates
            .iter()
            .chain(sd_log)
            .any(|v| !(v.is_finite() && *v > 0.0))
        {
            return Err(HpaError::input(
                "posterior",
                "every estimate and standard error must be a positive number",
            ));
        }
        Ok(Posterior {
            names,
            phi: DVector::from_iterator(n, estimates.iter().map(|v| v.ln())),
            covariance: uncertainty::covariance_from(sd_log, corr),
        })
    }

    /// `n` patients: `base` with the named parameters drawn from the posterior (seeded), each
    /// clamped into its parameter's domain (e.g. F ≤ 1.5).
    pub fn draws(&self, base: &Patient, n: usize, seed: u64) -> Result<Vec<Patient>> {
        let k = self.names.len();
        let mut lo = DVector::from_element(k, f64::NEG_INFINITY);
        let mut hi = DVector::from_element(k, f64::INFINITY);
        for (j, name) in self.names.iter().enumerate() {
            match prior::domain_of(base, name) {
                Some(crate::Domain::Closed(a, b) | crate::Domain::LeftOpen(a, b)) => {
                    if a > 0.0 {
                        lo[j] = a.ln();
                    }
                    hi[j] = b.ln();
                }
                Some(_) => {}
                None => {
                    return Err(HpaError::input(
                        "posterior",
                        format!("the patient has no parameter `{name}`"),
                    ));
                }
            }
        }
        posterior_draws(&self.phi, &self.covariance, &lo, &hi, n, seed)?
            .iter()
            .map(|phi| {
                let mut p = base.clone();
                for (name, v) in self.names.iter().zip(phi.iter()) {
                    p.set_param(name, v.exp())?;
                }
                Ok(p)
            })
            .collect()
    }
}

impl FitResult {
    /// The Laplace posterior of this fit.
    pub fn posterior(&self) -> Posterior {
        Posterior {
            names: self
                .estimates
                .iter()
                .map(|e| e.prior.name.clone())
                .collect(),
            phi: self.phi.clone(),
            covariance: self.covariance.clone(),
        }
    }
}

/// A pointwise 5–50–95 % band of cortisol at `times_min`, from `n` posterior draws.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    pub t_min: Vec<f64>,
    pub p05: Vec<f64>,
    pub p50: Vec<f64>,
    pub p95: Vec<f64>,
}

/// The posterior prediction band of cortisol over the history at `times_min` (draws whose
/// simulation fails are left out; an error if all fail).
pub fn prediction_band(
    problem: &Problem,
    result: &FitResult,
    times_min: &[f64],
    n: usize,
    seed: u64,
) -> Result<Band> {
    let curves: Vec<Vec<f64>> = result
        .posterior()
        .draws(&result.patient, n, seed)?
        .iter()
        .filter_map(|p| problem.cortisol_at(p, times_min).ok())
        .collect();
    crate::cancel::check()?;
    if curves.is_empty() {
        return Err(HpaError::numerical(
            "prediction band",
            "no posterior draw could be simulated",
        ));
    }
    let (p05, p50, p95) = band(&curves);
    Ok(Band {
        t_min: times_min.to_vec(),
        p05,
        p50,
        p95,
    })
}

#[cfg(test)]
mod tests;
