//! `trial.json`: every setting of a run and where it came from (hpa version, the command line,
//! the SHA-256 of the population, reference and policy files), so that `hpa trial merge` can check that
//! shards belong together and rebuild the unsharded summary and report.

use std::ffi::OsString;

use anyhow::{Context, Result, bail};
use hpa_core::dosing::format_clock;
use hpa_core::trial::{TRIAL_ATOL, TRIAL_RTOL};
use serde::{Deserialize, Serialize};

use super::{Information, MAX_PATIENTS, PosteriorRisk, TrialSpec};
use crate::io::trace::HPA_VERSION;
use hpa_core::day_curve::DayCurvePlan;
use hpa_core::kinetics::NMOL_L_PER_UG_DL;

/// Arguments that change how a run goes but not its files (the shard is recorded on its own):
/// left out of the recorded command line, so that every shard, the unsharded run and the merge
/// of a trial record the same one.
const RUN_ONLY_FLAGS: [&str; 4] = ["--out", "--threads", "--shard", "--time-limit"];

/// The command line of a trial as recorded: `hpa` and every argument as given, without
/// `--out`, `--threads`, `--shard` and `--time-limit` (in either `--flag value` or
/// `--flag=value` form). Arguments that are not UTF-8 are written lossily.
pub fn trial_command_line(argv: impl IntoIterator<Item = OsString>) -> Vec<String> {
    let mut out = vec!["hpa".to_string()];
    let mut args = argv
        .into_iter()
        .skip(1)
        .map(|a| a.to_string_lossy().into_owned());
    while let Some(a) = args.next() {
        if RUN_ONLY_FLAGS.contains(&a.as_str()) {
            args.next();
        } else if !RUN_ONLY_FLAGS
            .iter()
            .any(|f| a.strip_prefix(f).is_some_and(|rest| rest.starts_with('=')))
        {
            out.push(a);
        }
    }
    out
}

/// One drawn parameter of the population.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DrawnParameter {
    pub name: String,
    pub median: f64,
    pub cv: f64,
    pub min: Option<f64>,
    pub max: Option<f64>,
}

/// The clinic's day curve of the `fitted` information.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DayCurveRecord {
    /// The regimen the patient is on for `days` days before and during the curve.
    pub start_regimen: String,
    pub days: u32,
    /// Sample clock times, each before a dose at that time.
    pub clock: Vec<String>,
    pub assay_cv: f64,
    pub assay_loq_nmol_l: f64,
    /// Draws of each fit's posterior the `clinical` policy plans over, and its risk limit
    /// (absent: designed on the fit alone).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub posterior_draws: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_low_risk: Option<f64>,
}

impl DayCurveRecord {
    fn of(plan: &DayCurvePlan, start_regimen: &str, risk: Option<PosteriorRisk>) -> Self {
        DayCurveRecord {
            start_regimen: start_regimen.to_string(),
            days: plan.days,
            clock: plan.clock_min.iter().map(|t| format_clock(*t)).collect(),
            assay_cv: plan.assay_cv,
            assay_loq_nmol_l: plan.loq_ug_dl * NMOL_L_PER_UG_DL,
            posterior_draws: risk.map(|r| r.draws),
            max_low_risk: risk.map(|r| r.max_low_risk),
        }
    }
}

/// A file a policy reads (`pump:FILE`) and the SHA-256 of its bytes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyFile {
    pub policy: String,
    pub sha256: String,
}

/// The settings of a trial run (one shard or all patients).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// The version of hpa that ran.
    pub hpa_version: String,
    /// [`trial_command_line`].
    pub command_line: Vec<String>,
    pub population: String,
    /// SHA-256 of the population file (`None` for a built-in population).
    pub population_sha256: Option<String>,
    pub base_preset: String,
    pub medians: Vec<(String, f64)>,
    pub drawn: Vec<DrawnParameter>,
    pub patients: u64,
    pub seed: u64,
    pub policies: Vec<String>,
    /// The policy every other one is compared with.
    pub baseline: String,
    pub days: u32,
    pub reference: String,
    /// SHA-256 of the reference file (`None` for a constant or `sin`).
    pub reference_sha256: Option<String>,
    /// SHA-256 of each file a policy reads (a pump program), by policy.
    pub policy_files: Vec<PolicyFile>,
    pub dose_model: String,
    pub max_dose_mg: f64,
    pub daily_max_mg: f64,
    pub dose_step_mg: f64,
    pub dose_times: Option<String>,
    pub sample_clock: Option<Vec<String>>,
    /// What the controller policies know of each patient: `oracle`, `population` or `fitted`.
    pub information: String,
    /// What they measure during the run: `none`, `hourly` or `day-curve-every N`.
    pub measure: String,
    /// The clinic's day curve behind `fitted` (`None` otherwise).
    pub day_curve: Option<DayCurveRecord>,
    /// The fitted parameters, written as `fit_NAME` columns of patients.csv (`fitted` only).
    pub fit_parameters: Vec<String>,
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
            hpa_version: HPA_VERSION.to_string(),
            command_line: spec.command_line.clone(),
            population: pop.name.clone(),
            population_sha256: spec.population_sha256.clone(),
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
            baseline: spec.policies[spec.baseline].name.clone(),
            days: spec.days,
            reference: spec.reference_label.clone(),
            reference_sha256: spec.reference_sha256.clone(),
            policy_files: spec
                .policies
                .iter()
                .filter_map(|p| {
                    p.file_sha256.as_ref().map(|sha| PolicyFile {
                        policy: p.name.clone(),
                        sha256: sha.clone(),
                    })
                })
                .collect(),
            dose_model: spec.dose_model.name().to_string(),
            max_dose_mg: spec.limits.max_dose_mg,
            daily_max_mg: spec.limits.daily_max_mg,
            dose_step_mg: spec.limits.dose_step_mg,
            dose_times: spec.dose_times.clone(),
            sample_clock: spec
                .sample_clock_min
                .as_ref()
                .map(|v| v.iter().map(|t| format_clock(*t)).collect()),
            information: spec.information.name().to_string(),
            measure: spec.measure.label(),
            day_curve: match &spec.information {
                Information::Fitted {
                    plan,
                    start_regimen,
                    posterior_risk,
                } => Some(DayCurveRecord::of(plan, start_regimen, *posterior_risk)),
                _ => None,
            },
            fit_parameters: super::runner::fit_parameters(spec),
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

    /// The index of the baseline policy.
    pub fn baseline_index(&self) -> usize {
        self.policies
            .iter()
            .position(|p| *p == self.baseline)
            .unwrap_or(0)
    }

    /// The fields in which `other` differs from `self`, by name.
    pub fn differences(&self, other: &Manifest) -> Vec<String> {
        let (Ok(serde_json::Value::Object(a)), Ok(serde_json::Value::Object(b))) =
            (serde_json::to_value(self), serde_json::to_value(other))
        else {
            return vec!["(unreadable)".into()];
        };
        a.iter()
            .filter(|(k, v)| b.get(*k) != Some(*v))
            .map(|(k, _)| k.clone())
            .collect()
    }

    /// Read `trial.json` in `dir`, checking that it is one this hpa can merge.
    pub fn read(dir: &std::path::Path) -> Result<Self> {
        let path = dir.join("trial.json");
        let text = std::fs::read_to_string(&path).with_context(|| {
            format!(
                "{}: cannot read (not the output folder of hpa trial?)",
                path.display()
            )
        })?;
        let value: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a trial manifest", path.display()))?;
        match value.get("hpa_version").and_then(|v| v.as_str()) {
            Some(HPA_VERSION) => {}
            Some(v) => bail!(
                "{}: written by hpa {v}; this is hpa {HPA_VERSION} — merge with the version that \
                 ran the shards",
                path.display()
            ),
            None => bail!(
                "{}: written by an earlier hpa (no hpa_version); merge with the version that \
                 ran the shards",
                path.display()
            ),
        }
        let m: Manifest = serde_json::from_value(value)
            .with_context(|| format!("{}: not a trial manifest", path.display()))?;
        if m.patients == 0 || m.patients > MAX_PATIENTS {
            bail!(
                "{}: {} patients; expected 1 to {MAX_PATIENTS}",
                path.display(),
                m.patients
            );
        }
        if m.first_patient == 0 || m.end_patient < m.first_patient || m.end_patient > m.patients + 1
        {
            bail!("{}: patient range is inconsistent", path.display());
        }
        if !m.policies.contains(&m.baseline) {
            bail!(
                "{}: baseline `{}` is not among the policies",
                path.display(),
                m.baseline
            );
        }
        Ok(m)
    }

    /// The JSON text written to `trial.json`.
    pub fn to_text(&self) -> Result<String> {
        Ok(serde_json::to_string_pretty(self)? + "\n")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(args: &[&str]) -> Vec<String> {
        trial_command_line(args.iter().map(OsString::from))
    }

    #[test]
    fn the_command_line_leaves_out_only_the_run_only_flags() {
        let typed = line(&[
            "/x/target/release/hpa",
            "--time-limit",
            "60",
            "trial",
            "--population",
            "primary-hc",
            "--shard=2/4",
            "--policy",
            "regimen:08:00=10,14:00=5",
            "--out",
            "s/2",
            "--threads",
            "1",
            "--output-note",
        ]);
        assert_eq!(
            typed,
            [
                "hpa",
                "trial",
                "--population",
                "primary-hc",
                "--policy",
                "regimen:08:00=10,14:00=5",
                "--output-note"
            ]
        );
        // The unsharded run with another folder and thread count records the same line.
        let whole = line(&[
            "hpa",
            "trial",
            "--population",
            "primary-hc",
            "--policy",
            "regimen:08:00=10,14:00=5",
            "--out=t",
            "--output-note",
        ]);
        assert_eq!(typed, whole);
    }
}
