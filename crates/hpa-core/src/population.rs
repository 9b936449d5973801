//! Virtual patient populations for in-silico trials: a preset's parameters with log-normal
//! inter-individual variability, parameter = median · exp(σ·z), σ = sqrt(ln(1 + CV²)),
//! z ~ N(0, 1), optionally truncated to [min, max] by redrawing.
//!
//! Patient i of seed s is drawn from its own counter-based stream ([`stream_seed`]`(s, i)`), so a
//! patient is the same whatever the number of patients, threads or shards. The built-in numbers
//! and their sources are in docs/facts.md.

use crate::clinic::{ClinicReality, ResidualSecretion};
use crate::dosing::DoseModel;
use crate::error::{HpaError, Result};
use crate::kinetics::Kinetics;
use crate::patient::{Patient, Preset};
use crate::plant::noise::{GaussianNoise, stream_seed};

/// CV of the seed's feedback gains k0, k1, k2: an assumption (no published spread exists).
pub const CV_FEEDBACK_GAINS: f64 = 0.30;
/// CV of the cortisol elimination w3: oral clearance 0.08–0.36 L/h/kg read as a 95 % range.
pub const CV_W3: f64 = 0.40;
/// CV of the dose gain kappa: between-patient CV of Cmax on fixed doses, 31 % (Mah 2004).
pub const CV_KAPPA: f64 = 0.30;
/// CV of the absorption rate ka: time to peak 1.2 ± 0.4 h.
pub const CV_KA: f64 = 0.33;
/// CV of the bioavailability F: range 0.89–1.14 read as a 95 % range.
pub const CV_F: f64 = 0.06;
/// Binding kinetics: CV of the free-cortisol clearance cl_free, calibrated so that the
/// population's AUC after a fixed 10 mg has Mah et al. 2004's CV of 50 % (docs/facts.md).
pub const CV_CL_FREE: f64 = 0.58;
/// Binding kinetics: CV of the free-cortisol volume v_free, calibrated so that Cmax after a
/// fixed 10 mg has Mah et al. 2004's CV of 31 %.
pub const CV_V_FREE: f64 = 0.50;
/// Binding kinetics: CV of CBG, about 12 % (Melin et al. 2019).
pub const CV_CBG: f64 = 0.12;
/// Stream offset of the clinic components' draws (so that turning them on or off leaves every
/// drawn parameter as it was).
const CLINIC_STREAM: u64 = 0xC11C_0000_0000_0001;
/// Redraws allowed per parameter before a truncated draw is given up.
pub const MAX_REDRAWS: usize = 1000;

/// The variability of one drawn parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Variability {
    /// Parameter name, as in the patient's parameter table.
    pub name: &'static str,
    /// Median (the value with z = 0).
    pub median: f64,
    /// Coefficient of variation of the log-normal distribution (≥ 0).
    pub cv: f64,
    /// Truncation: draws below `min` or above `max` are redrawn.
    pub min: Option<f64>,
    pub max: Option<f64>,
}

impl Variability {
    /// σ of ln(parameter): sqrt(ln(1 + CV²)).
    pub fn sigma(&self) -> f64 {
        (1.0 + self.cv * self.cv).ln().sqrt()
    }

    fn admits(&self, v: f64) -> bool {
        self.min.is_none_or(|lo| v >= lo) && self.max.is_none_or(|hi| v <= hi)
    }
}

/// A population: a preset, medians and the drawn parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Population {
    /// Name shown in outputs (a built-in name or the file's).
    pub name: String,
    /// The preset every patient starts from.
    pub base: Preset,
    /// Medians that replace the preset's values (drawn or not).
    pub medians: Vec<(&'static str, f64)>,
    /// Drawn parameters, in the order of the patient's parameter table.
    pub varied: Vec<Variability>,
    /// The kinetics every patient has (the preset's by default).
    pub kinetics: Kinetics,
    /// The clinic components (all off by default; [`crate::clinic`]).
    pub clinic: ClinicReality,
}

/// A population's parameter tables as read from a file: key → value.
#[derive(Debug, Clone, Default)]
pub struct PopulationSpec {
    pub median: Vec<(String, f64)>,
    pub cv: Vec<(String, f64)>,
    pub min: Vec<(String, f64)>,
    pub max: Vec<(String, f64)>,
}

impl Population {
    /// Names of the built-in populations.
    pub const BUILTIN: [&'static str; 4] = ["primary", "secondary", "primary-hc", "secondary-hc"];

    /// A built-in population: the preset of the same name with its own kinetics
    /// ([`Self::builtin_with`]).
    pub fn builtin(name: &str, dose_model: DoseModel) -> Result<Self> {
        let base: Preset = name.parse()?;
        Self::builtin_with(name, dose_model, base.default_kinetics())
    }

    /// A built-in population with `kinetics`: the preset of the same name with CVs of k0, k1, k2
    /// (0.30), then under linear kinetics w3 (0.40) and kappa (0.30), under binding kinetics
    /// cl_free (0.58), v_free (0.50) and cbg (0.12), and under the oral dose model ka (0.33) and
    /// F (0.06, F ≤ 1.5).
    pub fn builtin_with(name: &str, dose_model: DoseModel, kinetics: Kinetics) -> Result<Self> {
        if !Self::BUILTIN.contains(&name) {
            return Err(HpaError::input(
                "population",
                format!(
                    "`{name}`; expected one of {} or a FILE.toml",
                    Self::BUILTIN.join(", ")
                ),
            ));
        }
        let base: Preset = name.parse()?;
        let mut spec = PopulationSpec::default();
        for k in ["k0", "k1", "k2"] {
            spec.cv.push((k.into(), CV_FEEDBACK_GAINS));
        }
        let kinetic: [(&str, f64); 3] = match kinetics {
            Kinetics::Linear => [("w3", CV_W3), ("kappa", CV_KAPPA), ("", 0.0)],
            Kinetics::Binding(_) => [
                ("cl_free", CV_CL_FREE),
                ("v_free", CV_V_FREE),
                ("cbg", CV_CBG),
            ],
        };
        for (k, cv) in kinetic.into_iter().filter(|(k, _)| !k.is_empty()) {
            spec.cv.push((k.into(), cv));
        }
        if dose_model == DoseModel::Oral {
            spec.cv.push(("ka".into(), CV_KA));
            spec.cv.push(("F".into(), CV_F));
            spec.max.push(("F".into(), 1.5));
        }
        Self::from_spec_with(name, base, kinetics, &spec)
    }

    /// A population from a preset (with its own kinetics) and parameter tables
    /// ([`Self::from_spec_with`]).
    pub fn from_spec(name: &str, base: Preset, spec: &PopulationSpec) -> Result<Self> {
        Self::from_spec_with(name, base, base.default_kinetics(), spec)
    }

    /// The same population with the clinic components `clinic` (residual secretion needs
    /// binding kinetics; late doses need valid numbers).
    pub fn with_clinic(mut self, clinic: ClinicReality) -> Result<Self> {
        if clinic.residual.is_some() {
            ResidualSecretion::r_endo_mg_day(&self.kinetics, 15.0)?;
        }
        if let Some(l) = clinic.late_doses {
            l.validate()?;
        }
        self.clinic = clinic;
        Ok(self)
    }

    /// A population from a preset with `kinetics` and parameter tables. Every key must be a
    /// parameter of the patient, CVs finite and ≥ 0, bounds only for drawn parameters with
    /// min < max and the median inside them.
    pub fn from_spec_with(
        name: &str,
        base: Preset,
        kinetics: Kinetics,
        spec: &PopulationSpec,
    ) -> Result<Self> {
        let mut patient = Patient::preset(base).with_kinetics(kinetics.clone())?;
        let mut medians = Vec::new();
        for (k, v) in &spec.median {
            patient
                .set_param(k, *v)
                .map_err(|e| HpaError::input("population [median]", e.to_string()))?;
            medians.push((canonical(&patient, k), *v));
        }
        let value = |k: &str| {
            patient
                .specs()
                .iter()
                .find(|s| s.name == k)
                .map(|s| s.value)
        };
        let mut varied = Vec::new();
        for (k, cv) in &spec.cv {
            let median = value(k).ok_or_else(|| unknown(&patient, "[cv]", k))?;
            if !(cv.is_finite() && *cv >= 0.0) {
                return Err(HpaError::input(
                    "population [cv]",
                    format!("`{k}` = {cv}; expected a coefficient of variation ≥ 0"),
                ));
            }
            if varied.iter().any(|v: &Variability| v.name == k) {
                return Err(HpaError::input(
                    "population [cv]",
                    format!("`{k}` is listed twice"),
                ));
            }
            varied.push(Variability {
                name: canonical(&patient, k),
                median,
                cv: *cv,
                min: None,
                max: None,
            });
        }
        for (table, list, is_min) in [("[min]", &spec.min, true), ("[max]", &spec.max, false)] {
            for (k, b) in list {
                let v = varied.iter_mut().find(|v| v.name == k).ok_or_else(|| {
                    HpaError::input(
                        format!("population {table}"),
                        format!("`{k}` has no [cv] entry; only drawn parameters can be bounded"),
                    )
                })?;
                if !b.is_finite() {
                    return Err(HpaError::input(
                        format!("population {table}"),
                        format!("`{k}` = {b}; expected a finite number"),
                    ));
                }
                if is_min {
                    v.min = Some(*b)
                } else {
                    v.max = Some(*b)
                }
            }
        }
        for v in &varied {
            if !v.admits(v.median) {
                return Err(HpaError::input(
                    "population bounds",
                    format!(
                        "`{}`: the median {} lies outside [{}, {}]",
                        v.name,
                        v.median,
                        v.min.map_or("-inf".into(), |x| x.to_string()),
                        v.max.map_or("inf".into(), |x| x.to_string())
                    ),
                ));
            }
        }
        let order: Vec<&str> = patient.specs().iter().map(|s| s.name).collect();
        varied.sort_by_key(|v| order.iter().position(|n| *n == v.name));
        Ok(Population {
            name: name.to_string(),
            base,
            medians,
            varied,
            kinetics,
            clinic: ClinicReality::default(),
        })
    }

    /// Names of the drawn parameters, in draw order (the columns of a trial's patients table).
    pub fn drawn_names(&self) -> Vec<&'static str> {
        self.varied.iter().map(|v| v.name).collect()
    }

    /// The population's typical patient: the base preset with the population's kinetics, its
    /// medians, and every drawn parameter at its median (no clinic components: what a
    /// controller designed for "the population" assumes).
    pub fn typical(&self) -> Result<Patient> {
        let mut patient = Patient::preset(self.base).with_kinetics(self.kinetics.clone())?;
        for (k, v) in &self.medians {
            patient.set_param(k, *v)?;
        }
        for v in &self.varied {
            patient.set_param(v.name, v.median)?;
        }
        Ok(patient)
    }

    /// Patient `index` of `seed`: the patient and its drawn values (in [`Self::drawn_names`]
    /// order). Depends on (seed, index) alone.
    pub fn draw(&self, seed: u64, index: u64) -> Result<(Patient, Vec<f64>)> {
        let mut patient = Patient::preset(self.base).with_kinetics(self.kinetics.clone())?;
        for (k, v) in &self.medians {
            patient.set_param(k, *v)?;
        }
        let mut z = GaussianNoise::new(stream_seed(seed, index), 1.0);
        let mut drawn = Vec::with_capacity(self.varied.len());
        for v in &self.varied {
            let sigma = v.sigma();
            let x = (0..MAX_REDRAWS)
                .map(|_| v.median * (sigma * z.sample()).exp())
                .find(|x| v.admits(*x))
                .ok_or_else(|| {
                    HpaError::input(
                        "population bounds",
                        format!(
                            "`{}`: no draw inside the bounds in {MAX_REDRAWS} tries",
                            v.name
                        ),
                    )
                })?;
            patient.set_param(v.name, x)?;
            drawn.push(x);
        }
        self.draw_clinic(&mut patient, seed, index)?;
        Ok((patient, drawn))
    }

    /// The clinic components of patient `index` of `seed`, from streams of their own.
    fn draw_clinic(&self, patient: &mut Patient, seed: u64, index: u64) -> Result<()> {
        let stream = stream_seed(seed ^ CLINIC_STREAM, index);
        if let Some(r) = self.clinic.residual {
            let mut z = GaussianNoise::new(stream, 1.0);
            let sigma = (1.0 + r.cv * r.cv).ln().sqrt();
            let baseline = r.median_baseline_nmol_l * (sigma * z.sample()).exp();
            let r_endo = ResidualSecretion::r_endo_mg_day(&patient.kinetics, baseline)?;
            patient.set_param("r_endo", r_endo)?;
        }
        patient.clinic.late_doses = self.clinic.late_doses.map(|l| (l, stream));
        patient.clinic.assay = self.clinic.assay;
        Ok(())
    }
}

/// The parameter table's own `&'static str` for a key known to exist.
fn canonical(patient: &Patient, key: &str) -> &'static str {
    patient
        .specs()
        .iter()
        .find(|s| s.name == key)
        .map(|s| s.name)
        .expect("key checked by the caller")
}

fn unknown(patient: &Patient, table: &str, key: &str) -> HpaError {
    let valid: Vec<&str> = patient.specs().iter().map(|s| s.name).collect();
    HpaError::input(
        format!("population {table}"),
        format!(
            "`{key}` is not a parameter of {}; expected one of {}",
            patient.preset.name(),
            valid.join(", ")
        ),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(cv: &[(&str, f64)]) -> PopulationSpec {
        PopulationSpec {
            cv: cv.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
            ..Default::default()
        }
    }

    #[test]
    fn log_normal_draws_have_the_asked_median_and_cv() {
        let pop = Population::from_spec("t", Preset::Primary, &spec(&[("w3", 0.4)])).unwrap();
        let mut xs: Vec<f64> = (0..20_000).map(|i| pop.draw(3, i).unwrap().1[0]).collect();
        let n = xs.len() as f64;
        let m = xs.iter().sum::<f64>() / n;
        let sd = (xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n).sqrt();
        xs.sort_by(f64::total_cmp);
        let median = xs[xs.len() / 2];
        // Analytic log-normal: median = m0, mean = m0·sqrt(1 + CV²), CV of the draws = CV.
        let m0 = 0.001871;
        assert!((median / m0 - 1.0).abs() < 0.02, "median {median}");
        assert!((m / (m0 * 1.16f64.sqrt()) - 1.0).abs() < 0.02, "mean {m}");
        assert!((sd / m - 0.4).abs() < 0.02, "cv {}", sd / m);
    }

    #[test]
    fn a_patient_depends_on_seed_and_index_alone() {
        let pop =
            Population::builtin_with("primary-hc", DoseModel::Oral, Kinetics::Linear).unwrap();
        assert_eq!(
            pop.drawn_names(),
            ["k0", "k1", "k2", "w3", "kappa", "ka", "F"]
        );
        // The -hc populations bind cortisol by default.
        let bound = Population::builtin("primary-hc", DoseModel::Oral).unwrap();
        assert_eq!(bound.kinetics, Kinetics::binding());
        let a = pop.draw(11, 57).unwrap().1;
        let _ = pop.draw(11, 3).unwrap();
        assert_eq!(pop.draw(11, 57).unwrap().1, a);
        assert_ne!(pop.draw(12, 57).unwrap().1, a);
        assert_ne!(pop.draw(11, 58).unwrap().1, a);
        let (p, v) = pop.draw(11, 57).unwrap();
        let w3 = p.specs().iter().find(|s| s.name == "w3").unwrap().value;
        assert_eq!(w3, v[3]);
    }

    #[test]
    fn truncation_keeps_draws_inside_the_bounds() {
        let mut s = spec(&[("kappa", 1.0)]);
        s.min.push(("kappa".into(), 0.8));
        s.max.push(("kappa".into(), 1.1));
        let pop = Population::from_spec("t", Preset::Secondary, &s).unwrap();
        for i in 0..2000 {
            let k = pop.draw(1, i).unwrap().1[0];
            assert!((0.8..=1.1).contains(&k), "{k}");
        }
    }

    #[test]
    fn bad_specs_are_errors_naming_the_key() {
        let e = |s: PopulationSpec| {
            Population::from_spec("t", Preset::Primary, &s)
                .unwrap_err()
                .to_string()
        };
        assert!(e(spec(&[("k9", 0.1)])).contains("`k9`"));
        assert!(e(spec(&[("w3", -0.1)])).contains("≥ 0"));
        assert!(e(spec(&[("w3", f64::NAN)])).contains("`w3`"));
        let mut s = spec(&[("w3", 0.1)]);
        s.min.push(("kappa".into(), 0.5));
        assert!(e(s).contains("`kappa` has no [cv] entry"));
        let mut s = spec(&[("w3", 0.1)]);
        s.min.push(("w3".into(), 0.01));
        assert!(e(s).contains("median"));
        let s = PopulationSpec {
            median: vec![("psi".into(), 2.0)],
            ..Default::default()
        };
        assert!(e(s).contains("psi"));
        assert!(
            Population::builtin("tertiary", DoseModel::Bolus)
                .unwrap_err()
                .to_string()
                .contains("primary-hc")
        );
    }
}
