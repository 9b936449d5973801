//! CSV tables in and out: reading a file whose header must match exactly, and writing a
//! trajectory as `t_min,crh,acth,cortisol,<column>,dose_mg`.

use anyhow::{Context, Result, bail};
use hpa_core::plant::simulate::Trajectory;

/// A CSV reader over `text` (named `source` in messages) whose header must be `expected`; a
/// `time` column may also be called `clock` (the name `hpa mpc` writes in doses.csv).
pub fn reader_with_header<'a>(
    text: &'a str,
    source: &str,
    expected: &[&str],
) -> Result<csv::Reader<&'a [u8]>> {
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let headers = rdr
        .headers()
        .with_context(|| format!("{source}: cannot read the CSV header"))?;
    let same = |got: &str, want: &str| got == want || (want == "time" && got == "clock");
    if headers.len() != expected.len() || !headers.iter().zip(expected).all(|(g, w)| same(g, w)) {
        let alias = if expected.contains(&"time") {
            " (`clock` may replace `time`)"
        } else {
            ""
        };
        bail!(
            "{source}: header is `{}`; expected `{}`{alias}",
            headers.iter().collect::<Vec<_>>().join(","),
            expected.join(",")
        );
    }
    Ok(rdr)
}

/// The CSV text of a trajectory with one extra column `name` (e.g. `circadian` or `reference`)
/// between cortisol and the dose: one row per sample.
pub fn trajectory_csv(tr: &Trajectory, name: &str, column: &[f64]) -> String {
    let mut s = String::with_capacity(tr.t_min.len() * 80);
    s.push_str(&format!("t_min,crh,acth,cortisol,{name},dose_mg\n"));
    for i in 0..tr.t_min.len() {
        let x = tr.x[i];
        s.push_str(&format!(
            "{},{},{},{},{},{}\n",
            tr.t_min[i], x[0], x[1], x[2], column[i], tr.dose_mg[i]
        ));
    }
    s
}
