//! Population files for `hpa trial --population FILE.toml`:
//!
//! ```toml
//! base = "primary"   # a preset
//! kinetics = "linear" # optional: linear or binding; default: the preset's (binding for -hc)
//! [median]           # optional; default: the preset's values
//! w3 = 0.00538
//! [cv]               # log-normal CV per parameter; parameters not listed stay fixed
//! w3 = 0.35
//! [min]              # optional truncation of drawn parameters
//! w3 = 0.002
//! [max]
//! w3 = 0.02
//! ```
//!
//! Unknown keys and tables, non-numbers, CVs < 0 are errors naming the file and the key.

use std::path::Path;

use anyhow::{Context, Result, bail};
use hpa_core::patient::Preset;
use hpa_core::population::{Population, PopulationSpec};

use crate::app::patient::parse_kinetics;

/// Parse the text of a population file (named `source` in messages).
pub fn parse_population_toml(text: &str, source: &str) -> Result<Population> {
    let table: toml::Table = text
        .parse()
        .with_context(|| format!("{source}: not a valid TOML file"))?;
    let mut base = None;
    let mut kinetics = None;
    let mut spec = PopulationSpec::default();
    for (key, value) in &table {
        match (key.as_str(), value) {
            ("base", toml::Value::String(s)) => {
                base = Some(
                    s.parse::<Preset>()
                        .with_context(|| format!("{source}: base"))?,
                )
            }
            ("base", other) => bail!(
                "{source}: `base` must be a preset name in quotes, found {}",
                other.type_str()
            ),
            ("kinetics", toml::Value::String(s)) => {
                kinetics = Some(
                    parse_kinetics(s)
                        .map_err(|e| anyhow::anyhow!("{source}: kinetics: {e}"))?
                        .kinetics(),
                )
            }
            ("median" | "cv" | "min" | "max", toml::Value::Table(t)) => {
                let list = numbers(t, key, source)?;
                match key.as_str() {
                    "median" => spec.median = list,
                    "cv" => spec.cv = list,
                    "min" => spec.min = list,
                    _ => spec.max = list,
                }
            }
            ("median" | "cv" | "min" | "max", other) => {
                bail!(
                    "{source}: `{key}` must be a table [{key}], found {}",
                    other.type_str()
                )
            }
            _ => {
                bail!(
                    "{source}: unknown key `{key}`; expected base, kinetics, [median], [cv], \
                     [min], [max]"
                )
            }
        }
    }
    let base = base.with_context(|| format!("{source}: missing `base = \"PRESET\"`"))?;
    let kinetics = kinetics.unwrap_or_else(|| base.default_kinetics());
    Population::from_spec_with(source, base, kinetics, &spec).with_context(|| source.to_string())
}

fn numbers(t: &toml::Table, table: &str, source: &str) -> Result<Vec<(String, f64)>> {
    t.iter()
        .map(|(k, v)| match v {
            toml::Value::Float(f) => Ok((k.clone(), *f)),
            toml::Value::Integer(i) => Ok((k.clone(), *i as f64)),
            other => bail!(
                "{source}: [{table}] `{k}` must be a number, found {}",
                other.type_str()
            ),
        })
        .collect()
}

/// The population of the TOML file at `path`, named after the file, and the SHA-256 of the
/// bytes it was read from (one read).
pub fn read_population_file(path: &Path) -> Result<(Population, String)> {
    let bytes = super::input::read_bytes(path, "population file")?;
    let sha = super::trace::sha256_hex(&bytes);
    let text = String::from_utf8(bytes)
        .with_context(|| format!("population file {}: not a UTF-8 text file", path.display()))?;
    let mut p = parse_population_toml(&text, &path.display().to_string())?;
    p.name = path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    Ok((p, sha))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_sets_base_medians_cvs_and_bounds() {
        let p = parse_population_toml(
            "base = \"primary\"\n[median]\nw3 = 0.00538\n[cv]\nw3 = 0.35\nkappa = 0.3\n[max]\nw3 = 0.02\n",
            "f",
        )
        .unwrap();
        assert_eq!(p.drawn_names(), ["w3", "kappa"]);
        assert_eq!(p.varied[0].median, 0.00538);
        assert_eq!(p.varied[0].max, Some(0.02));
        assert_eq!(p.varied[1].median, 1.0);
        // The -hc presets bind cortisol unless the file says linear.
        let hc = "base = \"primary-hc\"\n[cv]\nw3 = 0.4\n";
        let e = format!("{:#}", parse_population_toml(hc, "f").unwrap_err());
        assert!(e.contains("w3"), "{e}");
        let p = parse_population_toml(&format!("kinetics = \"linear\"\n{hc}"), "f").unwrap();
        assert_eq!(p.kinetics.name(), "linear");
        let p = parse_population_toml("base = \"primary-hc\"\n[cv]\ncl_free = 0.4\n", "f").unwrap();
        assert_eq!(
            (p.kinetics.name(), p.drawn_names()),
            ("binding", vec!["cl_free"])
        );
    }

    #[test]
    fn bad_files_name_the_key() {
        let e = |t: &str| format!("{:#}", parse_population_toml(t, "f.toml").unwrap_err());
        assert!(e("base = \"primary\"\nfoo = 1\n").contains("unknown key `foo`"));
        assert!(e("base = \"primary\"\n[cv]\nw9 = 0.1\n").contains("`w9`"));
        assert!(e("base = \"primary\"\n[cv]\nw3 = -0.1\n").contains("≥ 0"));
        assert!(e("base = \"primary\"\n[cv]\nw3 = \"a\"\n").contains("must be a number"));
        assert!(e("[cv]\nw3 = 0.1\n").contains("missing `base"));
        assert!(e("base = \"tertiary\"\n").contains("tertiary"));
        assert!(e("base = \"primary\"\nkinetics = \"bound\"\n").contains("kinetics"));
    }
}
