//! What a clinic knows of a patient: a cortisol day curve drawn after a week on a start regimen,
//! read by an assay with proportional error and a lower limit of quantification, and the
//! patient fitted to it by [`crate::fit::fit`] (the fit of `hpa fit`), its priors centred on the
//! population's typical patient. An in-silico trial designs its controllers on that fit when
//! they are to know what a clinic knows.

use crate::design::equilibrium::equilibrium;
use crate::dosing::{DoseModel, Regimen};
use crate::error::{HpaError, Result};
use crate::fit::prior::default_free_for;
use crate::fit::{FIT_OPTIONS, FitResult, FitSettings, Observation, Prior, Problem, Start};
use crate::kinetics::NMOL_L_PER_UG_DL;
use crate::model::CORTISOL;
use crate::model::circadian::DAY_MIN;
use crate::patient::Patient;
use crate::plant::noise::{GaussianNoise, stream_seed};
use crate::plant::simulate::{Plant, PlantState, SimOptions, states_at};

/// Days on the start regimen before the day curve (the curve is drawn on the last of them).
pub const DEFAULT_WEEK_DAYS: u32 = 7;
/// The clinic's 7-point day curve [min after midnight]: 08:00 before the morning dose, 09:00,
/// 10:00, 12:00, 14:00 before the midday dose, 16:00, 20:00 before the evening dose.
pub const DEFAULT_DAY_CURVE_MIN: [f64; 7] = [480.0, 540.0, 600.0, 720.0, 840.0, 960.0, 1200.0];
/// Proportional error of the clinic's assay (0.10 = 10 %).
pub const DEFAULT_ASSAY_CV: f64 = 0.10;
/// The assay's lower limit of quantification [nmol/L]: values below it are reported as `<14`.
pub const DEFAULT_LOQ_NMOL_L: f64 = 14.0;
/// Stream of the day-curve assay noise among a seed's streams (apart from the draws').
const DAY_CURVE_STREAM: u64 = 0xDA7C_0E5E_0000_0001;
/// Stream of the assay noise of the day curves measured during a trial run (apart from the
/// day curve before it and from the draws').
const RUN_CURVES_STREAM: u64 = 0xDA7C_0E5E_0000_0002;

/// Stream of the posterior draws a trial's clinical design plans over (apart from the day
/// curves').
const POSTERIOR_STREAM: u64 = 0xDA7C_0E5E_0000_0003;

/// How the clinic draws and reads a day curve.
#[derive(Debug, Clone, PartialEq)]
pub struct DayCurvePlan {
    /// The regimen the patient is on before and during the day curve.
    pub regimen: Regimen,
    /// Days on the regimen, from the untreated state; the curve is drawn on the last day.
    pub days: u32,
    /// Clock times of the samples [min after midnight], each taken before a dose at that time.
    pub clock_min: Vec<f64>,
    /// Proportional assay error (log-normal, σ² = ln(1 + cv²)).
    pub assay_cv: f64,
    /// Values below this are censored [µg/dL].
    pub loq_ug_dl: f64,
}

impl DayCurvePlan {
    /// A week of hc20, the 7-point curve, cv 10 %, LOQ 14 nmol/L.
    pub fn clinic_default() -> Self {
        DayCurvePlan {
            regimen: Regimen::hc20(),
            days: DEFAULT_WEEK_DAYS,
            clock_min: DEFAULT_DAY_CURVE_MIN.to_vec(),
            assay_cv: DEFAULT_ASSAY_CV,
            loq_ug_dl: DEFAULT_LOQ_NMOL_L / NMOL_L_PER_UG_DL,
        }
    }

    /// Check the plan: at least one day, clock times in 00:00–23:59 without repeats, an assay cv
    /// the fit accepts, a limit ≥ 0.
    pub fn validate(&self) -> Result<()> {
        if self.days == 0 || self.days > crate::control::settings::MAX_DAYS {
            return Err(HpaError::input(
                "day-curve days",
                format!(
                    "{}; expected 1 to {}",
                    self.days,
                    crate::control::settings::MAX_DAYS
                ),
            ));
        }
        if self.clock_min.is_empty() {
            return Err(HpaError::input(
                "day curve",
                "no sample time; expected clock times HH:MM,…",
            ));
        }
        for (i, &t) in self.clock_min.iter().enumerate() {
            if !(t.is_finite() && (0.0..DAY_MIN).contains(&t)) {
                return Err(HpaError::input(
                    "day curve",
                    format!("{t} min; expected clock times 00:00–23:59"),
                ));
            }
            if self.clock_min[..i].contains(&t) {
                return Err(HpaError::input(
                    "day curve",
                    format!("{} is given twice", crate::dosing::format_clock(t)),
                ));
            }
        }
        crate::fit::check_assay_cv(self.assay_cv)?;
        if !(self.loq_ug_dl.is_finite() && self.loq_ug_dl >= 0.0) {
            return Err(HpaError::input(
                "assay LOQ",
                format!(
                    "{} nmol/L; expected a number >= 0",
                    self.loq_ug_dl * NMOL_L_PER_UG_DL
                ),
            ));
        }
        Ok(())
    }

    /// The times of the day curves drawn during a run of `days` days, one every `every_days`
    /// days (days N, 2N, … up to `days`), at the plan's clock times [min from 00:00 of day 1 of
    /// the run], in time order.
    pub fn run_times_min(&self, every_days: u32, days: u32) -> Vec<f64> {
        let mut clock = self.clock_min.clone();
        clock.sort_by(f64::total_cmp);
        (1..)
            .map(|k| k * every_days.max(1))
            .take_while(|&d| d <= days)
            .flat_map(|d| clock.iter().map(move |c| f64::from(d - 1) * DAY_MIN + c))
            .collect()
    }

    /// The assay of the day curves drawn during a run (its error from stream `stream` of `seed`,
    /// apart from the day curve before the run's).
    pub fn run_assay(&self, seed: u64, stream: u64) -> ClinicAssay {
        self.assay(seed ^ RUN_CURVES_STREAM, stream)
    }

    /// Sample times from 00:00 of day 1 [min], in time order.
    pub fn times_min(&self) -> Vec<f64> {
        let day0 = f64::from(self.days - 1) * DAY_MIN;
        let mut t: Vec<f64> = self.clock_min.iter().map(|c| day0 + c).collect();
        t.sort_by(f64::total_cmp);
        t
    }
}

/// The day curve of `patient` (the truth) under `plan`, as the lab reports it: the patient's
/// doses as taken (late doses, if the patient has them) from its untreated equilibrium, read by
/// its clinic assay (if any), times e^(σ·z) with z standard normal from stream `stream` of
/// `seed`, and censored below the limit.
pub fn draw_day_curve(
    patient: &Patient,
    dose_model: DoseModel,
    plan: &DayCurvePlan,
    seed: u64,
    stream: u64,
    sim: SimOptions,
) -> Result<Vec<Observation>> {
    let times = plan.times_min();
    let t_end = f64::from(plan.days) * DAY_MIN;
    let taken = patient.clinic.taken(&plan.regimen.events(plan.days), t_end);
    let plant = Plant {
        patient,
        dose_model,
        options: sim,
    };
    let x0 = PlantState::new(equilibrium(patient)?.state);
    let states = states_at(&plant, x0, &taken, &times)?;
    let mut assay = plan.assay(seed ^ DAY_CURVE_STREAM, stream);
    Ok(times
        .iter()
        .zip(&states)
        .map(|(&t, s)| assay.read(patient, t, s.x[CORTISOL]))
        .collect())
}

/// The clinic's assay of a [`DayCurvePlan`]: the patient's clinic assay (if any), times a seeded
/// log-normal error, censored below the limit. The day curve before a trial and the day curves
/// measured during it read through it.
#[derive(Debug, Clone)]
pub struct ClinicAssay {
    sigma: f64,
    loq_ug_dl: f64,
    z: GaussianNoise,
}

impl DayCurvePlan {
    /// The plan's assay, its error from stream `stream` of `seed`.
    pub fn assay(&self, seed: u64, stream: u64) -> ClinicAssay {
        ClinicAssay {
            sigma: (1.0 + self.assay_cv * self.assay_cv).ln().sqrt(),
            loq_ug_dl: self.loq_ug_dl,
            z: GaussianNoise::new(stream_seed(seed, stream), 1.0),
        }
    }
}

impl ClinicAssay {
    /// What the lab reports at `t_min` for `patient`'s true serum cortisol `serum_ug_dl`: its
    /// clinic assay's value times e^(σ·z), or `<` the limit below it.
    pub fn read(&mut self, patient: &Patient, t_min: f64, serum_ug_dl: f64) -> Observation {
        let read = patient.clinic.read_ug_dl(serum_ug_dl) * (self.sigma * self.z.sample()).exp();
        if read < self.loq_ug_dl || read <= 0.0 {
            Observation::below(t_min, self.loq_ug_dl.max(f64::MIN_POSITIVE))
        } else {
            Observation::measured(t_min, read)
        }
    }
}

/// Where the fit's history starts: each candidate patient's untreated equilibrium (as `hpa fit`
/// by default); the truth's day curve starts from its own.
fn fit_start() -> Start {
    Start::UntreatedEquilibrium
}

/// The fit of the day curve `observations` as `hpa fit` poses it: the typical patient's every
/// parameter but the default free ones (w3 and kappa; under the oral model ka too; under binding
/// kinetics cl_free and v_free), their default priors around the typical patient's values, the
/// plan's regimen as the history from the untreated equilibrium, the plan's assay cv.
pub fn day_curve_problem(
    typical: &Patient,
    dose_model: DoseModel,
    plan: &DayCurvePlan,
    observations: Vec<Observation>,
) -> Result<Problem> {
    let priors = default_free_for(&typical.kinetics, dose_model)
        .into_iter()
        .map(|name| Prior::default_for(typical, name))
        .collect::<Result<Vec<_>>>()?;
    let mut patient = typical.clone();
    patient.clinic = Default::default();
    Ok(Problem {
        patient,
        dose_model,
        start: fit_start(),
        doses: plan.regimen.events(plan.days),
        observations,
        priors,
        assay_cv: plan.assay_cv,
        options: FIT_OPTIONS,
    })
}

/// Draw `truth`'s day curve (noise stream `stream` of `seed`) and fit it around `typical`:
/// what a clinic would know of the patient.
pub fn fit_day_curve(
    truth: &Patient,
    typical: &Patient,
    dose_model: DoseModel,
    plan: &DayCurvePlan,
    (seed, stream): (u64, u64),
    sim: SimOptions,
) -> Result<FitResult> {
    let obs = draw_day_curve(truth, dose_model, plan, seed, stream, sim)?;
    let problem = day_curve_problem(typical, dose_model, plan, obs)?;
    crate::fit::fit(&problem, &FitSettings::default())
}

/// `n` draws of `fit`'s Laplace posterior around its patient, from stream `stream` (a trial's
/// patient number) of `seed`: the patients the clinical design keeps its risk limit over.
pub fn posterior_draws(
    fit: &FitResult,
    n: usize,
    (seed, stream): (u64, u64),
) -> Result<Vec<Patient>> {
    fit.posterior().draws(
        &fit.patient,
        n,
        stream_seed(seed ^ POSTERIOR_STREAM, stream),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::patient::Preset;

    #[test]
    fn the_curve_is_the_truth_times_seeded_noise_and_censored_below_the_limit() {
        let p = Patient::preset(Preset::PrimaryHc);
        let plan = DayCurvePlan::clinic_default();
        plan.validate().unwrap();
        let sim = FIT_OPTIONS;
        let exact = DayCurvePlan {
            assay_cv: 0.005,
            ..plan.clone()
        };
        let a = draw_day_curve(&p, DoseModel::Bolus, &plan, 1, 3, sim).unwrap();
        let b = draw_day_curve(&p, DoseModel::Bolus, &plan, 1, 3, sim).unwrap();
        let c = draw_day_curve(&p, DoseModel::Bolus, &plan, 1, 4, sim).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_eq!(a.len(), 7);
        assert_eq!(a[0].t_min, 6.0 * DAY_MIN + 480.0);
        // Near-exact readings are the truth sampled before the doses, with the same seeds.
        let near = draw_day_curve(&p, DoseModel::Bolus, &exact, 1, 3, sim).unwrap();
        let plant = Plant::new(&p, DoseModel::Bolus);
        let x0 = PlantState::new(equilibrium(&p).unwrap().state);
        let t: Vec<f64> = near.iter().map(|o| o.t_min).collect();
        let truth = states_at(&plant, x0, &plan.regimen.events(7), &t).unwrap();
        for (o, s) in near.iter().zip(&truth) {
            let c = s.x[CORTISOL];
            if o.below_loq {
                // The 08:00 trough of this patient is below 14 nmol/L: reported `<` the limit.
                assert_eq!(o.cortisol_ug_dl, plan.loq_ug_dl);
                assert!(c < 1.03 * plan.loq_ug_dl, "{c} at {}", o.t_min);
            } else {
                let r = o.cortisol_ug_dl / c;
                assert!((r - 1.0).abs() < 0.03, "{r} at {}", o.t_min);
            }
        }
        assert!(near.iter().filter(|o| !o.below_loq).count() >= 5);
        // A limit above every value censors them all at the limit.
        let high = DayCurvePlan {
            loq_ug_dl: 1e3,
            ..plan.clone()
        };
        let all = draw_day_curve(&p, DoseModel::Bolus, &high, 1, 3, sim).unwrap();
        assert!(all.iter().all(|o| o.below_loq && o.cortisol_ug_dl == 1e3));
    }

    #[test]
    fn bad_plans_are_refused() {
        let ok = DayCurvePlan::clinic_default();
        for bad in [
            DayCurvePlan {
                days: 0,
                ..ok.clone()
            },
            DayCurvePlan {
                clock_min: vec![],
                ..ok.clone()
            },
            DayCurvePlan {
                clock_min: vec![480.0, 480.0],
                ..ok.clone()
            },
            DayCurvePlan {
                clock_min: vec![1440.0],
                ..ok.clone()
            },
            DayCurvePlan {
                assay_cv: 0.0,
                ..ok.clone()
            },
            DayCurvePlan {
                loq_ug_dl: -1.0,
                ..ok.clone()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }
}
