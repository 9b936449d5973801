//! `trial.json`: every setting of a run, so that `hpa trial merge` can check that shards belong
//! together and rebuild the unsharded summary and report.

use anyhow::{Context, Result, bail};
use hpa_core::dosing::format_clock;
use hpa_core::trial::{TRIAL_ATOL, TRIAL_RTOL};
use serde::{Deserialize, Serialize};

use super::TrialSpec;

/// One drawn parameter of the population.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DrawnParameter {
    pub name: String,
    pub median: f64,
    pub cv: f64,
    pub min: Option<f64>,
    pub max: Option<f64>,
}

/// The settings of a trial run (one shard or all patients).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub population: String,
    pub base_preset: String,
    pub medians: Vec<(String, f64)>,
    pub drawn: Vec<DrawnParameter>,
    pub patients: u64,
    pub seed: u64,
    pub policies: Vec<String>,
    pub days: u32,
    pub reference: String,
    pub dose_model: String,
    pub max_dose_mg: f64,
    pub daily_max_mg: f64,
    pub dose_step_mg: f64,
    pub dose_times: Option<String>,
    pub sample_clock: Option<Vec<String>>,
    pub rtol: f64,
    pub atol: f64,
    /// `K/N`.
    pub shard: String,
    /// Patients `first_patient..end_patient` of 1..=patients are in this folder.
    pub first_patient: u64,
    pub end_patient: u64,
}

impl Manifest {
    /// The manifest of a run.
    pub fn of(spec: &TrialSpec) -> Self {
        let (first, end) = spec.shard.range(spec.patients);
        let pop = &spec.population;
        Manifest {
            population: pop.name.clone(),
            base_preset: pop.base.name().to_string(),
            medians: pop
                .medians
                .iter()
                .map(|(k, v)| (k.to_string(), *v))
                .collect(),
            drawn: pop
                .varied
                .iter()
                .map(|v| DrawnParameter {
                    name: v.name.to_string(),
                    median: v.median,
                    cv: v.cv,
                    min: v.min,
                    max: v.max,
                })
                .collect(),
            patients: spec.patients,
            seed: spec.seed,
            policies: spec.policies.iter().map(|p| p.name.clone()).collect(),
            days: spec.days,
            reference: spec.reference_label.clone(),
            dose_model: spec.dose_model.name().to_string(),
            max_dose_mg: spec.limits.max_dose_mg,
            daily_max_mg: spec.limits.daily_max_mg,
            dose_step_mg: spec.limits.dose_step_mg,
            dose_times: spec.dose_times.clone(),
            sample_clock: spec
                .sample_clock_min
                .as_ref()
                .map(|v| v.iter().map(|t| format_clock(*t)).collect()),
            rtol: TRIAL_RTOL,
            atol: TRIAL_ATOL,
            shard: format!("{}/{}", spec.shard.index, spec.shard.count),
            first_patient: first,
            end_patient: end,
        }
    }

    /// Shard index and count from `shard`.
    pub fn shard_numbers(&self) -> Result<(u64, u64)> {
        let (k, n) = self
            .shard
            .split_once('/')
            .with_context(|| format!("shard `{}` is not K/N", self.shard))?;
        Ok((k.parse()?, n.parse()?))
    }

    /// The same trial with the shard fields of the whole (1/1, every patient).
    pub fn whole(&self) -> Self {
        Manifest {
            shard: "1/1".into(),
            first_patient: 1,
            end_patient: self.patients + 1,
            ..self.clone()
        }
    }

    /// Read `trial.json` in `dir`.
    pub fn read(dir: &std::path::Path) -> Result<Self> {
        let path = dir.join("trial.json");
        let text = std::fs::read_to_string(&path).with_context(|| {
            format!(
                "{}: cannot read (not the output folder of hpa trial?)",
                path.display()
            )
        })?;
        let m: Manifest = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a trial manifest", path.display()))?;
        if m.end_patient < m.first_patient || m.end_patient > m.patients + 1 {
            bail!("{}: patient range is inconsistent", path.display());
        }
        Ok(m)
    }

    /// The JSON text written to `trial.json`.
    pub fn to_text(&self) -> Result<String> {
        Ok(serde_json::to_string_pretty(self)? + "\n")
    }
}
