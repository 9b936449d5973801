//! `hpa equilibrium`: the equilibrium of the circadian-averaged, untreated patient, its
//! Jacobian and eigenvalues.

use anyhow::{Context, Result, bail};
use hpa_core::design::equilibrium::{eigenvalues, equilibrium};
use hpa_core::patient::Patient;
use serde_json::json;

use super::patient_args::PatientArgs;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub patient: PatientArgs,
    /// Print one JSON object (the only output format).
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: Args) -> Result<()> {
    if !a.json {
        bail!("hpa equilibrium prints JSON only: add --json");
    }
    let patient = a.patient.build()?;
    let out = equilibrium_json(&patient).map_err(|e| a.patient.explain(e))?;
    let text = serde_json::to_string_pretty(&out)? + "\n";
    use std::io::Write;
    std::io::stdout()
        .lock()
        .write_all(text.as_bytes())
        .context("cannot write to stdout")?;
    Ok(())
}

/// What `hpa equilibrium --json` prints for `patient`.
pub fn equilibrium_json(patient: &Patient) -> hpa_core::Result<serde_json::Value> {
    let eq = equilibrium(patient)?;
    let ev: Vec<_> = eigenvalues(&eq.jacobian)?
        .into_iter()
        .map(|(re, im)| json!({"re": re, "im": im}))
        .collect();
    Ok(json!({
        "patient": patient.preset.name(),
        "state": {"crh": eq.state[0], "acth": eq.state[1], "cortisol": eq.state[2]},
        "circadian_mean": eq.circadian_mean,
        "jacobian": eq.jacobian,
        "eigenvalues": ev,
        "residual": eq.residual,
        "positive_roots_found": eq.roots_found,
    }))
}
