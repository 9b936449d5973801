//! `hpa trial`: the runner (parallel, in patient order), the streamed CSV files, the summary
//! with its paired comparisons, the report and figures, and the merge of shards. The science is
//! `hpa_core::trial` and `hpa_core::population`; this module is statistics, I/O and
//! bookkeeping.

pub mod aggregate;
pub mod calibration;
pub mod compare;
pub mod files;
pub mod manifest;
pub mod merge;
pub mod metrics;
pub mod progress;
pub mod report;
pub mod runner;
pub mod stats;

use std::path::Path;

use anyhow::{Context, Result, bail};
use hpa_core::control::reference::Reference;
use hpa_core::day_curve::DayCurvePlan;
use hpa_core::dosing::DoseModel;
use hpa_core::population::Population;
use hpa_core::trial::{Limits, Policy, TrialMeasure};

/// A policy and the name it was given on the command line.
#[derive(Debug, Clone)]
pub struct NamedPolicy {
    pub name: String,
    pub policy: Policy,
    /// SHA-256 of the policy's file (a pump program), when it reads one.
    pub file_sha256: Option<String>,
}

/// What the controller policies know of each patient (fixed regimens need nothing).
#[derive(Debug, Clone, PartialEq)]
pub enum Information {
    /// The patient's true parameters (an upper bound no clinic reaches).
    Oracle,
    /// The population's typical patient (its median parameters).
    Population,
    /// The patient fitted to a day curve drawn after a week on a start regimen (`start_regimen`
    /// as given: `hc20`, `hc25` or `regimen:…`).
    Fitted {
        plan: DayCurvePlan,
        start_regimen: String,
        /// The risk limit the `clinical` policy keeps over draws of each fit's posterior;
        /// `None`: designed on the fit alone.
        posterior_risk: Option<PosteriorRisk>,
    },
}

/// A risk limit over draws of each patient's fitted posterior.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosteriorRisk {
    pub draws: usize,
    /// Largest share of draws with waking cortisol below 3 µg/dL.
    pub max_low_risk: f64,
}

impl Information {
    /// `oracle`, `population`, `fitted`.
    pub fn name(&self) -> &'static str {
        match self {
            Information::Oracle => "oracle",
            Information::Population => "population",
            Information::Fitted { .. } => "fitted",
        }
    }
}

/// Shard `index` of `count` (1-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl Shard {
    /// The patients of this shard among `n`: numbers `first..end` (patients are numbered from 1).
    pub fn range(self, n: u64) -> (u64, u64) {
        let at = |k: u64| (u128::from(k) * u128::from(n) / u128::from(self.count)) as u64 + 1;
        (at(self.index - 1), at(self.index))
    }
}

/// Most patients a trial takes: the summary keeps every patient's metrics (64 bytes per
/// patient and policy, for exact percentiles and paired comparisons), so 10⁷ patients under two
/// policies need about 1.3 GB; a larger study is several trials of other seeds.
pub const MAX_PATIENTS: u64 = 10_000_000;

/// A fully checked trial.
#[derive(Debug, Clone)]
pub struct TrialSpec {
    pub population: Population,
    /// SHA-256 of the population file, when the population is a file.
    pub population_sha256: Option<String>,
    pub patients: u64,
    pub seed: u64,
    pub policies: Vec<NamedPolicy>,
    /// Index of the policy every other one is compared with.
    pub baseline: usize,
    pub days: u32,
    pub reference: Reference,
    pub reference_label: String,
    /// SHA-256 of the reference file, when the reference is a file.
    pub reference_sha256: Option<String>,
    /// The command line recorded in the outputs ([`manifest::trial_command_line`]).
    pub command_line: Vec<String>,
    pub dose_model: DoseModel,
    pub limits: Limits,
    pub dose_times: Option<String>,
    pub sample_clock_min: Option<Vec<f64>>,
    /// What the controller policies know of each patient, and what they measure in the run.
    pub information: Information,
    pub measure: TrialMeasure,
    pub shard: Shard,
}

/// The index of `--baseline` among the policies (default: the first policy).
pub fn baseline_index(policies: &[NamedPolicy], baseline: Option<&str>) -> Result<usize> {
    match baseline {
        None => Ok(0),
        Some(b) => policies.iter().position(|p| p.name == b).with_context(|| {
            format!(
                "--baseline `{b}`: not one of the policies ({}); give one of the --policy values",
                policies
                    .iter()
                    .map(|p| format!("`{}`", p.name))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }),
    }
}

/// Refuse an output folder that exists and is not empty (a command never overwrites what it did
/// not write), a link or a mount point, and one whose parent folder is missing.
pub fn check_out(out: &Path) -> Result<()> {
    crate::io::output::check_result_folder(out, "--out")?;
    if out.exists() {
        let empty = out.is_dir()
            && std::fs::read_dir(out)
                .with_context(|| format!("--out {}: cannot read the folder", out.display()))?
                .next()
                .is_none();
        if !empty {
            bail!(
                "--out {}: exists and is not an empty folder; give a new folder",
                out.display()
            );
        }
    }
    let parent = crate::io::output::parent_folder(out);
    if !parent.is_dir() {
        bail!(
            "--out {}: folder {} does not exist",
            out.display(),
            parent.display()
        );
    }
    Ok(())
}

/// Run `f` writing into a fresh staging folder for `out`, then move it into place; on error the
/// staging folder is removed and `out` is untouched. The folder is registered with
/// [`crate::io::output::abandon`], so a time limit or a signal that stops the command removes
/// it too.
pub fn with_staging(out: &Path, f: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    use crate::io::output::{create_staging_folder, forget_temp_tree, while_committing};
    let out = &crate::io::output::result_folder(out);
    check_out(out)?;
    let tmp = create_staging_folder(out, "--out")?;
    let result = f(&tmp).and_then(|()| {
        while_committing(|| {
            let moved = std::fs::rename(&tmp, out)
                .with_context(|| format!("cannot move the results into {}", out.display()));
            if moved.is_ok() {
                forget_temp_tree(&tmp);
            }
            moved
        })
    });
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
        forget_temp_tree(&tmp);
    }
    result
}

/// Run the trial `spec` into `out` with `threads` workers.
pub fn run(spec: &TrialSpec, out: &Path, threads: Option<usize>) -> Result<()> {
    let manifest = manifest::Manifest::of(spec);
    with_staging(out, |dir| {
        let (agg, files) = runner::run(spec, &manifest, dir, threads)?;
        runner::workers(threads)?.install(|| report::finish(&manifest, &agg, &files, dir))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_every_patient_once() {
        for n in [1u64, 2, 7, 10, 1001] {
            for count in 1..=n.min(9) {
                let mut next = 1;
                for index in 1..=count {
                    let (a, b) = Shard { index, count }.range(n);
                    assert_eq!(a, next);
                    assert!(b >= a);
                    next = b;
                }
                assert_eq!(next, n + 1);
            }
        }
    }
}
