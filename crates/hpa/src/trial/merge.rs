//! `hpa trial merge DIR… --out DIR`: join shards 1/N … N/N into the files the unsharded run
//! writes, byte for byte. Rows are copied in shard order (= patient order); the summary, report
//! and figures are rebuilt from the joined rows and histograms.

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use super::aggregate::{Aggregate, BIN_UG_DL, BINS, RowMetrics, profile_clocks};
use super::files::write_profile_counts;
use super::manifest::Manifest;
use super::report;
use super::with_staging;

/// Check that `dirs` are the shards 1/N … N/N of one trial; return them in shard order.
fn shards(dirs: &[PathBuf]) -> Result<(Manifest, Vec<PathBuf>)> {
    let mut found = Vec::new();
    for d in dirs {
        let m = Manifest::read(d)?;
        let (k, n) = m.shard_numbers()?;
        found.push((k, n, m, d.clone()));
    }
    let whole = found[0].2.whole();
    let n = found[0].1;
    for (k, nk, m, d) in &found {
        if m.whole() != whole {
            bail!(
                "{}: shard {k}/{nk} has other settings than {} (not the same trial)",
                d.display(),
                found[0].3.display()
            );
        }
        if *nk != n {
            bail!(
                "{}: shard {k}/{nk}, but {} is of {n} shards",
                d.display(),
                found[0].3.display()
            );
        }
    }
    found.sort_by_key(|f| f.0);
    let ks: Vec<u64> = found.iter().map(|f| f.0).collect();
    let expected: Vec<u64> = (1..=n).collect();
    if ks != expected {
        bail!("expected shards 1/{n} … {n}/{n} once each; got shards {ks:?}");
    }
    let mut next = 1;
    for (k, _, m, d) in &found {
        if m.first_patient != next {
            bail!(
                "{}: shard {k}/{n} starts at patient {}, expected {next}",
                d.display(),
                m.first_patient
            );
        }
        next = m.end_patient;
    }
    Ok((whole, found.into_iter().map(|f| f.3).collect()))
}

/// Append `name` of every shard to `out`: the first shard's header once, then every body.
fn concat(shards: &[PathBuf], name: &str, out: &Path) -> Result<()> {
    let mut w = BufWriter::new(File::create(out.join(name))?);
    let mut header: Option<String> = None;
    for d in shards {
        let path = d.join(name);
        let mut r = BufReader::new(
            File::open(&path).with_context(|| format!("cannot read {}", path.display()))?,
        );
        let mut h = String::new();
        r.read_line(&mut h)?;
        match &header {
            None => {
                w.write_all(h.as_bytes())?;
                header = Some(h);
            }
            Some(first) if *first != h => {
                bail!("{}: header differs from the first shard's", path.display())
            }
            Some(_) => {}
        }
        std::io::copy(&mut r.by_ref(), &mut w)?;
    }
    w.flush()?;
    Ok(())
}

/// The aggregate of a joined patients.csv.
fn aggregate_rows(path: &Path, m: &Manifest, agg: &mut Aggregate) -> Result<()> {
    let mut rdr =
        csv::Reader::from_path(path).with_context(|| format!("cannot read {}", path.display()))?;
    let headers = rdr.headers()?.clone();
    let col = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("{}: no column {name}", path.display()))
    };
    let (cp, cr, ct, cb, cd, cv, cs) = (
        col("policy")?,
        col("rmse_ug_dl")?,
        col("time_in_range")?,
        col("time_below_3")?,
        col("mean_daily_mg")?,
        col("limit_violations")?,
        col("status")?,
    );
    for (i, rec) in rdr.records().enumerate() {
        let rec = rec.with_context(|| format!("{}, row {}", path.display(), i + 2))?;
        let p = m
            .policies
            .iter()
            .position(|n| n == &rec[cp])
            .with_context(|| format!("{}, row {}: unknown policy", path.display(), i + 2))?;
        let num = |c: usize| -> Result<f64> {
            rec[c].parse().with_context(|| {
                format!(
                    "{}, row {}: `{}` is not a number",
                    path.display(),
                    i + 2,
                    &rec[c]
                )
            })
        };
        let row = if &rec[cs] == "ok" {
            Some(RowMetrics {
                rmse_ug_dl: num(cr)?,
                time_in_range: num(ct)?,
                time_below_3: num(cb)?,
                mean_daily_mg: num(cd)?,
                limit_violations: rec[cv].parse()?,
            })
        } else {
            None
        };
        agg.add_row(p, row);
    }
    Ok(())
}

/// Add a shard's profile_counts.csv to the aggregate.
fn aggregate_profile(path: &Path, m: &Manifest, agg: &mut Aggregate) -> Result<()> {
    let clocks = profile_clocks();
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    for (i, line) in text.lines().enumerate().skip(1) {
        let bad = || format!("{}, line {}: malformed", path.display(), i + 1);
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 4 {
            bail!(bad());
        }
        let p = m
            .policies
            .iter()
            .position(|n| n == f[0])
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
    let (m, dirs) = shards(dirs)?;
    with_staging(out, |tmp| {
        std::fs::write(tmp.join("trial.json"), m.to_text()?)?;
        let mut names = vec!["patients.csv", "doses.csv"];
        if m.sample_clock.is_some() {
            names.push("samples.csv");
        }
        for n in names {
            concat(&dirs, n, tmp)?;
        }
        let mut agg = Aggregate::new(m.policies.len());
        aggregate_rows(&tmp.join("patients.csv"), &m, &mut agg)?;
        for d in &dirs {
            aggregate_profile(&d.join("profile_counts.csv"), &m, &mut agg)?;
        }
        write_profile_counts(tmp, &m, &agg)?;
        report::finish(&m, &agg, tmp)?;
        eprintln!(
            "hpa trial merge: {} shards, {} patients",
            dirs.len(),
            m.patients
        );
        Ok(())
    })
}
