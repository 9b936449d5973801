//! `hpa trial merge DIR… --out DIR`: join shards 1/N … N/N into the files the unsharded run
//! writes, byte for byte. Before anything is written it checks that the shards are one trial
//! (every setting and the provenance — hpa version, command line, population and reference
//! SHA-256 — equal, contiguous patient ranges) and that each shard's files are the ones its run
//! wrote (size and SHA-256 as its summary.json records them, one row per patient and policy in
//! order). Rows are copied in shard order (= patient order); the summary, report and figures
//! are rebuilt from the joined rows and histograms.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use super::aggregate::{Aggregate, BIN_UG_DL, BINS, RowMetrics, profile_clocks};
use super::files::{Digester, FileDigest, METRIC_COLUMNS, write_profile_counts};
use super::manifest::Manifest;
use super::metrics::{METRICS, N_METRICS};
use super::report;
use super::with_staging;

/// One shard folder, checked.
struct ShardDir {
    dir: PathBuf,
    manifest: Manifest,
    /// The digests its summary.json records.
    files: BTreeMap<String, FileDigest>,
}

/// The data files of a trial folder.
fn data_files(m: &Manifest) -> Vec<&'static str> {
    let mut names = vec!["patients.csv", "doses.csv"];
    if m.sample_clock.is_some() {
        names.push("samples.csv");
    }
    names.push("profile_counts.csv");
    names
}

/// The digests a finished shard's summary.json records.
fn recorded_digests(dir: &Path) -> Result<BTreeMap<String, FileDigest>> {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "{}: cannot read (the shard did not finish?)",
            path.display()
        )
    })?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a trial summary", path.display()))?;
    serde_json::from_value(v.get("files").cloned().unwrap_or_default()).with_context(|| {
        format!(
            "{}: no `files` record of the shard's files (not written by this hpa?)",
            path.display()
        )
    })
}

/// Check that `dirs` are the shards 1/N … N/N of one trial; return them in shard order.
fn shards(dirs: &[PathBuf]) -> Result<(Manifest, Vec<ShardDir>)> {
    let mut found = Vec::new();
    for d in dirs {
        let manifest = Manifest::read(d)?;
        let files = recorded_digests(d)?;
        found.push(ShardDir {
            dir: d.clone(),
            manifest,
            files,
        });
    }
    let first = &found[0];
    let whole = first.manifest.whole();
    let (_, n) = first.manifest.shard_numbers()?;
    for s in &found {
        let (k, nk) = s.manifest.shard_numbers()?;
        let differ = s.manifest.whole().differences(&whole);
        if !differ.is_empty() {
            bail!(
                "{}: shard {k}/{nk} differs from {} in {} (not the same trial)",
                s.dir.display(),
                first.dir.display(),
                differ.join(", ")
            );
        }
        if nk != n {
            bail!(
                "{}: shard {k}/{nk}, but {} is of {n} shards",
                s.dir.display(),
                first.dir.display()
            );
        }
    }
    found.sort_by_key(|s| s.manifest.shard_numbers().map_or(0, |(k, _)| k));
    let ks: Vec<u64> = found
        .iter()
        .map(|s| s.manifest.shard_numbers().map_or(0, |(k, _)| k))
        .collect();
    let expected: Vec<u64> = (1..=n).collect();
    if ks != expected {
        bail!("expected shards 1/{n} … {n}/{n} once each; got shards {ks:?}");
    }
    let mut next = 1;
    for s in &found {
        if s.manifest.first_patient != next {
            bail!(
                "{}: shard {} starts at patient {}, expected {next}",
                s.dir.display(),
                s.manifest.shard,
                s.manifest.first_patient
            );
        }
        next = s.manifest.end_patient;
    }
    if next != whole.patients + 1 {
        bail!(
            "the shards end at patient {}, expected {}",
            next - 1,
            whole.patients
        );
    }
    Ok((whole, found))
}

/// Append `name` of every shard to `out`: the first shard's header once, then every body; the
/// number of data rows. Each shard's file must have the size and SHA-256 its summary.json
/// records.
fn concat(shards: &[ShardDir], name: &str, out: &mut impl Write) -> Result<u64> {
    let mut header: Option<String> = None;
    let mut rows = 0;
    for s in shards {
        let path = s.dir.join(name);
        let expected = s.files.get(name).with_context(|| {
            format!(
                "{}: the shard's summary.json has no record of {name}",
                s.dir.display()
            )
        })?;
        let mut input = BufReader::new(
            File::open(&path).with_context(|| format!("cannot read {}", path.display()))?,
        );
        let mut read = Digester::new(std::io::sink());
        let mut h = String::new();
        input.read_line(&mut h)?;
        read.write_all(h.as_bytes())?;
        match &header {
            None => {
                out.write_all(h.as_bytes())?;
                header = Some(h);
            }
            Some(first) if *first != h => {
                bail!("{}: header differs from the first shard's", path.display())
            }
            Some(_) => {}
        }
        let mut buf = vec![0u8; 1 << 16];
        loop {
            let k = input.read(&mut buf)?;
            if k == 0 {
                break;
            }
            read.write_all(&buf[..k])?;
            out.write_all(&buf[..k])?;
        }
        let got = read.finish(expected.rows)?;
        if got != *expected {
            bail!(
                "{}: {} bytes with SHA-256 {}, but the shard's summary.json records {} bytes \
                 with SHA-256 {} (truncated or changed after the run)",
                path.display(),
                got.bytes,
                got.sha256,
                expected.bytes,
                expected.sha256
            );
        }
        rows += expected.rows;
    }
    Ok(rows)
}

/// Add a shard's patients.csv to the aggregate, checking that it holds one row per patient of
/// the shard's range and policy, in order.
fn aggregate_rows(s: &ShardDir, m: &Manifest, agg: &mut Aggregate) -> Result<()> {
    let path = s.dir.join("patients.csv");
    let mut rdr =
        csv::Reader::from_path(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let headers = rdr.headers()?.clone();
    let col = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("{}: no column {name}", path.display()))
    };
    let (cn, cp, cv, cs) = (
        col("patient")?,
        col("policy")?,
        col("limit_violations")?,
        col("status")?,
    );
    let metric_cols = METRICS
        .iter()
        .map(|metric| col(metric.key))
        .collect::<Result<Vec<usize>>>()?;
    let drawn_cols = m
        .drawn
        .iter()
        .map(|d| col(&d.name))
        .collect::<Result<Vec<usize>>>()?;
    debug_assert_eq!(
        headers.len(),
        2 + drawn_cols.len() + m.fit_parameters.len() + METRIC_COLUMNS.len()
    );
    let (first, end) = (s.manifest.first_patient, s.manifest.end_patient);
    let per_patient = m.policies.len() as u64;
    let expected_rows = (end - first) * per_patient;
    let mut count = 0u64;
    for rec in rdr.records() {
        let line = count + 2;
        let rec = rec.with_context(|| format!("{}, row {line}", path.display()))?;
        let bad = |what: &str| format!("{}, row {line}: {what}", path.display());
        let (patient, p) = (first + count / per_patient, (count % per_patient) as usize);
        if count >= expected_rows || rec[cn] != *patient.to_string() || rec[cp] != *m.policies[p] {
            bail!(
                "{}, row {line}: expected patient {patient} under `{}` (one row per patient \
                 {first}–{} and policy, in order)",
                path.display(),
                m.policies[p],
                end - 1
            );
        }
        let num = |c: usize| -> Result<f64> {
            rec[c]
                .parse()
                .with_context(|| bad(&format!("`{}` is not a number", &rec[c])))
        };
        if p == 0 {
            // A failed draw leaves the drawn columns empty.
            let drawn = match drawn_cols.first() {
                Some(&c) if rec[c].is_empty() => None,
                _ => Some(
                    drawn_cols
                        .iter()
                        .map(|&c| num(c))
                        .collect::<Result<Vec<f64>>>()?,
                ),
            };
            agg.add_patient(drawn.as_deref());
        }
        let row = if &rec[cs] == "ok" {
            let mut values = [0.0; N_METRICS];
            for (v, &c) in values.iter_mut().zip(&metric_cols) {
                *v = num(c)?;
            }
            Some(RowMetrics {
                values,
                limit_violations: rec[cv].parse().with_context(|| bad("limit_violations"))?,
            })
        } else {
            None
        };
        agg.add_row(p, row);
        count += 1;
    }
    if count != expected_rows {
        bail!(
            "{}: {count} rows, expected {expected_rows} ({} patients × {per_patient} policies): \
             the shard is incomplete",
            path.display(),
            end - first
        );
    }
    Ok(())
}

/// Add a shard's profile_counts.csv to the aggregate.
fn aggregate_profile(path: &Path, m: &Manifest, agg: &mut Aggregate) -> Result<()> {
    let clocks = profile_clocks();
    let mut rdr =
        csv::Reader::from_path(path).with_context(|| format!("cannot read {}", path.display()))?;
    for (i, rec) in rdr.records().enumerate() {
        let bad = || format!("{}, line {}: malformed", path.display(), i + 2);
        let f = rec.with_context(bad)?;
        if f.len() != 4 {
            bail!(bad());
        }
        let p = m
            .policies
            .iter()
            .position(|n| n == &f[0])
            .with_context(bad)?;
        let clock: f64 = f[1].parse().ok().with_context(bad)?;
        let c = clocks.iter().position(|&x| x == clock).with_context(bad)?;
        let b: f64 = f[2].parse().ok().with_context(bad)?;
        let b = (b / BIN_UG_DL).round() as usize;
        let count: u64 = f[3].parse().ok().with_context(bad)?;
        if b >= BINS {
            bail!(bad());
        }
        agg.policies[p].profile[c][b] += count;
    }
    Ok(())
}

/// Merge shard folders into `out`.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<()> {
    let (m, shards) = shards(dirs)?;
    with_staging(out, |tmp| {
        std::fs::write(tmp.join("trial.json"), m.to_text()?)?;
        let mut files = Vec::new();
        for name in data_files(&m) {
            if name == "profile_counts.csv" {
                // Checked as the others; the merged one is rebuilt from the added histograms.
                concat(&shards, name, &mut std::io::sink())?;
            } else {
                let mut w = Digester::new(BufWriter::new(File::create(tmp.join(name))?));
                let rows = concat(&shards, name, &mut w)?;
                files.push((name.to_string(), w.finish(rows)?));
            }
        }
        let mut agg = Aggregate::new(&m);
        for s in &shards {
            aggregate_rows(s, &m, &mut agg)?;
            aggregate_profile(&s.dir.join("profile_counts.csv"), &m, &mut agg)?;
        }
        files.push((
            "profile_counts.csv".into(),
            write_profile_counts(tmp, &m, &agg)?,
        ));
        report::finish(&m, &agg, &files, tmp)?;
        crate::note!(
            "hpa trial merge: {} shards, {} patients",
            shards.len(),
            m.patients
        );
        Ok(())
    })
}
