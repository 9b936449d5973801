//! Parameter override files: flat TOML, `key = number`, keys named as in the paper.

use std::path::Path;

use anyhow::{Context, Result, bail};
use hpa_core::patient::Patient;

/// Apply overrides from the TOML text `text` (named `source` in messages) to `patient`.
pub fn apply_params_toml(patient: &mut Patient, text: &str, source: &str) -> Result<()> {
    let table: toml::Table = text
        .parse()
        .with_context(|| format!("{source}: not a valid TOML file"))?;
    for (key, value) in &table {
        let v = match value {
            toml::Value::Float(f) => *f,
            toml::Value::Integer(i) => *i as f64,
            other => bail!(
                "{source}: parameter `{key}` must be a number, found {}",
                other.type_str()
            ),
        };
        patient
            .set_param(key, v)
            .with_context(|| source.to_string())?;
    }
    Ok(())
}

/// Apply overrides from the TOML file at `path`.
pub fn apply_params_file(patient: &mut Patient, path: &Path) -> Result<()> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read parameter file {}", path.display()))?;
    apply_params_toml(patient, &text, &path.display().to_string())
}
