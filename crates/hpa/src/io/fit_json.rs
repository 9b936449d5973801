//! Reading the posterior back from a `fit.json` written by `hpa fit`: per parameter the
//! `estimate` and `rse_percent` (= 100 × sd of ln θ), and the `correlation` object.

use std::path::Path;

use anyhow::{Context, Result, bail};
use hpa_core::fit::Posterior;
use nalgebra::DMatrix;
use serde_json::Value;

/// The Laplace posterior stored in the fit.json text `text` (named `source` in messages).
pub fn parse_posterior(text: &str, source: &str) -> Result<Posterior> {
    let v: Value =
        serde_json::from_str(text).with_context(|| format!("{source}: not a valid JSON file"))?;
    let params = v["parameters"].as_object().with_context(|| {
        format!("{source}: no `parameters` object (is this a fit.json of hpa fit?)")
    })?;
    if params.is_empty() {
        bail!("{source}: `parameters` is empty");
    }
    let names: Vec<String> = params.keys().cloned().collect();
    let num = |x: &Value, what: &str| -> Result<f64> {
        x.as_f64()
            .with_context(|| format!("{source}: {what} is missing or not a number"))
    };
    let mut est = Vec::new();
    let mut sd = Vec::new();
    for n in &names {
        est.push(num(
            &params[n]["estimate"],
            &format!("parameters.{n}.estimate"),
        )?);
        sd.push(
            num(
                &params[n]["rse_percent"],
                &format!("parameters.{n}.rse_percent"),
            )? / 100.0,
        );
    }
    let corr = DMatrix::from_fn(names.len(), names.len(), |i, j| {
        v["correlation"][&names[i]][&names[j]]
            .as_f64()
            .unwrap_or(f64::NAN)
    });
    if corr
        .iter()
        .any(|c| !(c.is_finite() && c.abs() <= 1.0 + 1e-9))
    {
        bail!("{source}: `correlation` must hold a number in [-1, 1] for every pair of parameters");
    }
    Posterior::from_summary(names, &est, &sd, &corr).with_context(|| source.to_string())
}

/// Read the posterior of a fit.json file.
pub fn read_posterior(path: &Path) -> Result<Posterior> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read fit file {}", path.display()))?;
    parse_posterior(&text, &path.display().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_posterior_comes_back_from_estimates_rse_and_correlations() {
        let text = r#"{"parameters": {"kappa": {"estimate": 2.0, "rse_percent": 10.0},
                                      "w3": {"estimate": 0.007, "rse_percent": 5.0}},
                       "correlation": {"kappa": {"kappa": 1.0, "w3": 0.5},
                                       "w3": {"kappa": 0.5, "w3": 1.0}}}"#;
        let p = parse_posterior(text, "f.json").unwrap();
        assert_eq!(p.names, ["kappa", "w3"]);
        assert!((p.phi[1] - 0.007f64.ln()).abs() < 1e-15);
        assert!((p.covariance[(0, 1)] - 0.5 * 0.1 * 0.05).abs() < 1e-15);
        for (bad, needle) in [
            ("{}", "no `parameters`"),
            ("nope", "not a valid JSON"),
            (r#"{"parameters": {"w3": {"estimate": 1}}}"#, "rse_percent"),
            (
                r#"{"parameters": {"w3": {"estimate": 1, "rse_percent": 5}}, "correlation": {}}"#,
                "correlation",
            ),
        ] {
            let e = format!("{:#}", parse_posterior(bad, "f.json").unwrap_err());
            assert!(e.contains("f.json") && e.contains(needle), "{bad}: {e}");
        }
    }
}
