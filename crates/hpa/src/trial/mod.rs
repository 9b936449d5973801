//! `hpa trial`: the runner (parallel, in patient order), the streamed CSV files, the summary,
//! the report and figures, and the merge of shards. The science is `hpa_core::trial` and
//! `hpa_core::population`; this module is I/O and bookkeeping.

pub mod aggregate;
pub mod files;
pub mod manifest;
pub mod merge;
pub mod progress;
pub mod report;
pub mod runner;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use hpa_core::control::reference::Reference;
use hpa_core::dosing::DoseModel;
use hpa_core::population::Population;
use hpa_core::trial::{Limits, Policy};

/// A policy and the name it was given on the command line.
#[derive(Debug, Clone)]
pub struct NamedPolicy {
    pub name: String,
    pub policy: Policy,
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

/// A fully checked trial.
#[derive(Debug, Clone)]
pub struct TrialSpec {
    pub population: Population,
    pub patients: u64,
    pub seed: u64,
    pub policies: Vec<NamedPolicy>,
    pub days: u32,
    pub reference: Reference,
    pub reference_label: String,
    pub dose_model: DoseModel,
    pub limits: Limits,
    pub dose_times: Option<String>,
    pub sample_clock_min: Option<Vec<f64>>,
    pub shard: Shard,
}

/// Refuse an output folder that exists and is not empty (a command never overwrites what it did
/// not write); the files go to a temporary sibling renamed into place at the end.
pub fn staging_dir(out: &Path) -> Result<PathBuf> {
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
    let name = out
        .file_name()
        .with_context(|| format!("--out {}: has no folder name", out.display()))?;
    Ok(parent.join(format!(
        ".{}.tmp-{}",
        name.to_string_lossy(),
        std::process::id()
    )))
}

/// Run `f` writing into a fresh staging folder for `out`, then move it into place; on error the
/// staging folder is removed and `out` is untouched.
pub fn with_staging(out: &Path, f: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let tmp = staging_dir(out)?;
    std::fs::create_dir(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
    let result = f(&tmp).and_then(|()| {
        std::fs::rename(&tmp, out)
            .with_context(|| format!("cannot move the results into {}", out.display()))
    });
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    result
}

/// Run the trial `spec` into `out` with `threads` workers.
pub fn run(spec: &TrialSpec, out: &Path, threads: Option<usize>) -> Result<()> {
    let manifest = manifest::Manifest::of(spec);
    with_staging(out, |dir| {
        let agg = runner::run(spec, &manifest, dir, threads)?;
        report::finish(&manifest, &agg, dir)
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
