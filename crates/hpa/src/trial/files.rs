//! The streamed CSV files of a trial: `patients.csv`, `doses.csv`, `samples.csv`, and the
//! last-day histogram `profile_counts.csv`. Numbers are written in Rust's shortest round-trip
//! form, so reading them back gives the same values bit for bit. Every file is hashed as it is
//! written ([`FileDigest`], recorded in summary.json), so that a merge can tell a shard's files
//! are the ones its run wrote.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use anyhow::{Context, Result};
use hpa_core::dosing::format_clock;
use hpa_core::num;
use hpa_core::trial::PatientRun;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::aggregate::{Aggregate, BIN_UG_DL, profile_clocks};
use super::manifest::Manifest;
use super::metrics::{METRICS, N_METRICS, values};

/// The metric columns of patients.csv after the drawn parameters: [`METRICS`], then
/// `limit_violations` and `status`.
pub const METRIC_COLUMNS: [&str; N_METRICS + 2] = {
    let mut c = [""; N_METRICS + 2];
    let mut i = 0;
    while i < N_METRICS {
        c[i] = METRICS[i].key;
        i += 1;
    }
    c[N_METRICS] = "limit_violations";
    c[N_METRICS + 1] = "status";
    c
};

/// What a written file holds: data rows (without the header), size and SHA-256 (lowercase hex).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileDigest {
    pub rows: u64,
    pub bytes: u64,
    pub sha256: String,
}

/// A writer that hashes and counts what passes through it.
pub struct Digester<W: Write> {
    inner: W,
    hasher: Sha256,
    bytes: u64,
}

impl<W: Write> Digester<W> {
    pub fn new(inner: W) -> Self {
        Digester {
            inner,
            hasher: Sha256::new(),
            bytes: 0,
        }
    }

    /// Flush, and the digest of everything written, with `rows` data rows.
    pub fn finish(mut self, rows: u64) -> Result<FileDigest> {
        self.inner.flush()?;
        Ok(FileDigest {
            rows,
            bytes: self.bytes,
            sha256: format!("{:x}", self.hasher.finalize()),
        })
    }
}

impl<W: Write> Write for Digester<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.hasher.update(&buf[..n]);
        self.bytes += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// A CSV file being written: hashed, with its data rows counted.
pub struct CsvFile {
    writer: csv::Writer<Digester<BufWriter<File>>>,
    rows: u64,
}

impl CsvFile {
    /// Create `dir/name` and write its header.
    pub fn create<I: AsRef<[u8]>>(
        dir: &Path,
        name: &str,
        header: impl IntoIterator<Item = I>,
    ) -> Result<Self> {
        let path = dir.join(name);
        let f = File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
        let mut writer = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(Digester::new(BufWriter::with_capacity(1 << 16, f)));
        writer.write_record(header)?;
        Ok(CsvFile { writer, rows: 0 })
    }

    /// One data row.
    pub fn row<I: AsRef<[u8]>>(&mut self, fields: impl IntoIterator<Item = I>) -> Result<()> {
        self.writer.write_record(fields)?;
        self.rows += 1;
        Ok(())
    }

    /// Flush and the file's digest.
    pub fn finish(self) -> Result<FileDigest> {
        let rows = self.rows;
        let digester = self
            .writer
            .into_inner()
            .map_err(|e| anyhow::anyhow!("cannot write a trial file: {}", e.error()))?;
        digester.finish(rows)
    }
}

/// One patient under every policy.
#[derive(Debug, Clone)]
pub struct PatientResult {
    /// Patient number (from 1).
    pub number: u64,
    /// Drawn parameter values, or why the draw failed.
    pub drawn: Result<Vec<f64>, String>,
    /// One run per policy, or why it failed.
    pub runs: Vec<Result<PatientRun, String>>,
    /// The fitted values of the free parameters (in [`Manifest::fit_parameters`] order), when
    /// the controllers were designed on a fit that succeeded.
    pub fitted: Option<Vec<f64>>,
}

/// patients.csv header for a manifest.
pub fn patients_header(m: &Manifest) -> Vec<String> {
    let mut h = vec!["patient".to_string(), "policy".to_string()];
    h.extend(m.drawn.iter().map(|d| d.name.clone()));
    h.extend(m.fit_parameters.iter().map(|n| format!("fit_{n}")));
    h.extend(METRIC_COLUMNS.iter().map(|s| s.to_string()));
    h
}

pub const DOSES_HEADER: &str = "patient,policy,day,clock,dose_mg";
pub const SAMPLES_HEADER: &str = "patient,policy,day,clock,cortisol_ug_dl";

/// The open output files of a run.
pub struct TrialFiles {
    patients: CsvFile,
    doses: CsvFile,
    samples: Option<CsvFile>,
    policies: Vec<String>,
    n_drawn: usize,
    n_fitted: usize,
}

impl TrialFiles {
    /// Create the files in `dir` and write their headers.
    pub fn create(dir: &Path, m: &Manifest) -> Result<Self> {
        let patients = CsvFile::create(dir, "patients.csv", patients_header(m))?;
        let doses = CsvFile::create(dir, "doses.csv", DOSES_HEADER.split(','))?;
        let samples = match m.sample_clock {
            Some(_) => Some(CsvFile::create(
                dir,
                "samples.csv",
                SAMPLES_HEADER.split(','),
            )?),
            None => None,
        };
        Ok(TrialFiles {
            patients,
            doses,
            samples,
            policies: m.policies.clone(),
            n_drawn: m.drawn.len(),
            n_fitted: m.fit_parameters.len(),
        })
    }

    /// Write one patient's rows (every policy, in order).
    pub fn write(&mut self, r: &PatientResult) -> Result<()> {
        let id = r.number.to_string();
        for (name, run) in self.policies.iter().zip(&r.runs) {
            let mut row = vec![id.clone(), name.clone()];
            match &r.drawn {
                Ok(v) => row.extend(v.iter().map(|x| num(*x))),
                Err(_) => row.extend((0..self.n_drawn).map(|_| String::new())),
            }
            match &r.fitted {
                Some(v) => row.extend(v.iter().map(|x| num(*x))),
                None => row.extend((0..self.n_fitted).map(|_| String::new())),
            }
            match run {
                Ok(run) => {
                    row.extend(values(&run.metrics).iter().map(|x| num(*x)));
                    row.push(run.metrics.limit_violations.to_string());
                    row.push("ok".into());
                    write_doses(&mut self.doses, self.samples.as_mut(), &id, name, run)?;
                }
                Err(why) => {
                    row.extend((0..METRIC_COLUMNS.len() - 1).map(|_| String::new()));
                    row.push(format!("failed: {why}"));
                }
            }
            self.patients.row(&row)?;
        }
        Ok(())
    }

    /// Flush every file; their names and digests.
    pub fn finish(self) -> Result<Vec<(String, FileDigest)>> {
        let mut out = vec![
            ("patients.csv".to_string(), self.patients.finish()?),
            ("doses.csv".to_string(), self.doses.finish()?),
        ];
        if let Some(s) = self.samples {
            out.push(("samples.csv".to_string(), s.finish()?));
        }
        Ok(out)
    }
}

/// A run's rows of doses.csv and samples.csv.
fn write_doses(
    doses: &mut CsvFile,
    samples: Option<&mut CsvFile>,
    id: &str,
    name: &str,
    run: &PatientRun,
) -> Result<()> {
    for d in &run.doses {
        doses.row([
            id,
            name,
            &d.day.to_string(),
            &format_clock(d.clock_min),
            &num(d.dose_mg),
        ])?;
    }
    if let Some(s) = samples {
        for x in &run.samples {
            s.row([
                id,
                name,
                &x.day.to_string(),
                &format_clock(x.clock_min),
                &num(x.cortisol_ug_dl),
            ])?;
        }
    }
    Ok(())
}

/// The header of profile_counts.csv.
pub const PROFILE_HEADER: &str = "policy,clock_min,cortisol_bin_ug_dl,count";

/// profile_counts.csv: `policy,clock_min,cortisol_bin_ug_dl,count`, non-empty bins only (a
/// policy name with a comma, such as `regimen:08:00=10,20:00=5`, is quoted).
pub fn write_profile_counts(dir: &Path, m: &Manifest, agg: &Aggregate) -> Result<FileDigest> {
    let mut w = CsvFile::create(dir, "profile_counts.csv", PROFILE_HEADER.split(','))?;
    let clocks = profile_clocks();
    for (name, a) in m.policies.iter().zip(&agg.policies) {
        for (clock, row) in clocks.iter().zip(&a.profile) {
            for (b, &c) in row.iter().enumerate() {
                if c > 0 {
                    w.row([
                        name.as_str(),
                        &clock.to_string(),
                        &format!("{:.1}", b as f64 * BIN_UG_DL),
                        &c.to_string(),
                    ])?;
                }
            }
        }
    }
    w.finish()
}
