//! Reading the posterior back from a `fit.json` written by `hpa fit` (or the answer of
//! `/api/fit`): per parameter the `estimate`, `rse_percent` (= 100 × sd of ln θ) and the
//! search bounds of its `prior`, the `correlation` object, and what the fit was of: `patient`
//! (the preset), `dose_model`, `kinetics` (`linear` or `binding`; a file without it was fitted
//! with linear kinetics, the only ones before binding), `cbg_nmol_l` (the binding patient's CBG,
//! `null` under linear kinetics) and `params` (every parameter of the fitted patient that
//! differs from its preset).
//!
//! A posterior is only used for the patient it describes: [`check_against`] refuses a fit.json
//! of another preset, another dose model, other kinetics or CBG, or whose estimates or
//! parameters differ from the planned patient's, naming what differs. The file itself must be well formed: no duplicate
//! keys (a JSON reader would silently keep one of them), a symmetric correlation matrix with a
//! unit diagonal that is positive definite, standard errors and estimates that a fit can give.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

use anyhow::{Context, Result, bail};
use hpa_core::dosing::DoseModel;
use hpa_core::fit::{FitResult, Posterior, half_life_min};
use hpa_core::num;
use hpa_core::patient::Patient;
use nalgebra::DMatrix;
use serde::de::{self, Deserializer, MapAccess, SeqAccess, Visitor};
use serde_json::{Map, Value, json};

use super::measurements::MeasuredCortisol;
use crate::app::numbers::round_sig;

/// Largest relative standard error accepted [%]: the widest prior (cv 100) has sd(ln θ) ≈ 3.
pub const MAX_RSE_PERCENT: f64 = 500.0;
/// Relative difference within which a recorded value equals the planned patient's (fit.json
/// keeps every digit; the tolerance allows a copy rounded to 7 significant digits).
pub const SAME_VALUE_REL: f64 = 1e-6;
/// Tolerance of the correlation matrix's symmetry and unit diagonal.
pub const CORRELATION_TOL: f64 = 1e-6;

/// What a fit.json holds.
#[derive(Debug, Clone, PartialEq)]
pub struct FitRecord {
    pub posterior: Posterior,
    /// The estimates as written, in the order of the posterior's names.
    pub estimates: Vec<f64>,
    /// The preset fitted (`primary-hc`).
    pub patient: String,
    pub dose_model: DoseModel,
    /// `linear` or `binding`.
    pub kinetics: String,
    /// The binding patient's CBG [nmol/L].
    pub cbg_nmol_l: Option<f64>,
    /// Every parameter of the fitted patient that differs from its preset (and every fitted
    /// one), when the file records them.
    pub params: Option<BTreeMap<String, f64>>,
    /// Where the record was read from (a path, `posterior`), for messages.
    pub source: String,
}

/// A JSON value read with duplicate keys refused.
struct Strict(Value);

impl<'de> serde::Deserialize<'de> for Strict {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        d.deserialize_any(StrictVisitor).map(Strict)
    }
}

struct StrictVisitor;

impl<'de> Visitor<'de> for StrictVisitor {
    type Value = Value;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a JSON value")
    }
    fn visit_bool<E>(self, v: bool) -> std::result::Result<Value, E> {
        Ok(Value::Bool(v))
    }
    fn visit_i64<E>(self, v: i64) -> std::result::Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_u64<E>(self, v: u64) -> std::result::Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_f64<E>(self, v: f64) -> std::result::Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_str<E>(self, v: &str) -> std::result::Result<Value, E> {
        Ok(Value::String(v.to_string()))
    }
    fn visit_string<E>(self, v: String) -> std::result::Result<Value, E> {
        Ok(Value::String(v))
    }
    fn visit_unit<E>(self) -> std::result::Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> std::result::Result<Value, A::Error> {
        let mut v = Vec::new();
        while let Some(Strict(x)) = seq.next_element()? {
            v.push(x);
        }
        Ok(Value::Array(v))
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> std::result::Result<Value, A::Error> {
        let mut m = Map::new();
        while let Some(k) = map.next_key::<String>()? {
            let Strict(v) = map.next_value()?;
            if m.insert(k.clone(), v).is_some() {
                return Err(de::Error::custom(format!(
                    "the key `{k}` appears twice in one object"
                )));
            }
        }
        Ok(Value::Object(m))
    }
}

/// Parse JSON text, refusing duplicate keys.
pub fn parse_strict(text: &str) -> serde_json::Result<Value> {
    serde_json::from_str::<Strict>(text).map(|s| s.0)
}

/// The fit record in the fit.json text `text` (named `source` in messages).
pub fn parse_fit(text: &str, source: &str) -> Result<FitRecord> {
    let v = parse_strict(text).with_context(|| format!("{source}: not a valid JSON file"))?;
    let params = v["parameters"].as_object().with_context(|| {
        format!("{source}: no `parameters` object (is this a fit.json of hpa fit?)")
    })?;
    if params.is_empty() {
        bail!("{source}: `parameters` is empty");
    }
    let names: Vec<String> = params.keys().cloned().collect();
    let number = |x: &Value, what: &str| -> Result<f64> {
        x.as_f64()
            .filter(|v| v.is_finite())
            .with_context(|| format!("{source}: {what} is missing or not a number"))
    };
    let mut est = Vec::new();
    let mut sd = Vec::new();
    for n in &names {
        let e = number(&params[n]["estimate"], &format!("parameters.{n}.estimate"))?;
        let rse = number(
            &params[n]["rse_percent"],
            &format!("parameters.{n}.rse_percent"),
        )?;
        if !(rse > 0.0 && rse <= MAX_RSE_PERCENT) {
            bail!(
                "{source}: parameters.{n}.rse_percent = {}; a fit gives a relative standard \
                 error above 0 and at most {MAX_RSE_PERCENT} %",
                num(rse)
            );
        }
        let prior = &params[n]["prior"];
        let bound = |key: &str| prior.get(key).and_then(Value::as_f64);
        let outside = match (bound("lower"), bound("upper")) {
            (Some(lo), _) if e < lo => Some(("lower", lo)),
            (_, Some(hi)) if e > hi => Some(("upper", hi)),
            _ => None,
        };
        if let Some((key, b)) = outside {
            bail!(
                "{source}: parameters.{n}.estimate = {} lies outside its search range \
                 (prior.{key} = {}): not the result of a fit",
                num(e),
                num(b)
            );
        }
        est.push(e);
        sd.push(rse / 100.0);
    }
    let corr = correlation(&v, &names, source)?;
    let text_of = |key: &str| -> Result<String> {
        v[key].as_str().map(str::to_string).with_context(|| {
            format!(
                "{source}: no `{key}`: a fit.json must say which patient preset and dose model \
                 it was fitted with (`\"patient\": \"primary-hc\"`, `\"dose_model\": \"oral\"`; \
                 hpa fit writes both)"
            )
        })
    };
    let patient = text_of("patient")?;
    let dose_model: DoseModel = text_of("dose_model")?
        .parse()
        .map_err(|e| anyhow::anyhow!("{source}: dose_model: {e}"))?;
    let kinetics = match v.get("kinetics") {
        None | Some(Value::Null) => "linear".to_string(),
        Some(Value::String(k)) if k == "linear" || k == "binding" => k.clone(),
        Some(k) => bail!("{source}: kinetics = {k}; expected \"linear\" or \"binding\""),
    };
    let cbg_nmol_l = match v.get("cbg_nmol_l") {
        None | Some(Value::Null) => None,
        Some(x) => Some(number(x, "cbg_nmol_l")?),
    };
    let recorded = match v.get("params") {
        None | Some(Value::Null) => None,
        Some(Value::Object(m)) => Some(
            m.iter()
                .map(|(k, x)| Ok((k.clone(), number(x, &format!("params.{k}"))?)))
                .collect::<Result<BTreeMap<_, _>>>()?,
        ),
        Some(_) => bail!("{source}: `params` must be an object of parameter values"),
    };
    let posterior =
        Posterior::from_summary(names, &est, &sd, &corr).with_context(|| source.to_string())?;
    let estimates = est;
    if posterior.covariance.clone().cholesky().is_none() {
        bail!(
            "{source}: the correlation matrix is not positive definite (no distribution has \
             these correlations)"
        );
    }
    Ok(FitRecord {
        posterior,
        estimates,
        patient,
        dose_model,
        kinetics,
        cbg_nmol_l,
        params: recorded,
        source: source.to_string(),
    })
}

/// The correlation matrix of `names` from `v["correlation"]`: every pair a number in [−1, 1],
/// symmetric, with a unit diagonal.
fn correlation(v: &Value, names: &[String], source: &str) -> Result<DMatrix<f64>> {
    let n = names.len();
    let mut corr = DMatrix::zeros(n, n);
    for i in 0..n {
        for j in 0..n {
            let c = v["correlation"][&names[i]][&names[j]]
                .as_f64()
                .filter(|c| c.is_finite() && c.abs() <= 1.0 + CORRELATION_TOL);
            corr[(i, j)] = c.with_context(|| {
                format!(
                    "{source}: `correlation` must hold a number in [-1, 1] for every pair of \
                     parameters (missing or bad: {}.{})",
                    names[i], names[j]
                )
            })?;
        }
    }
    for i in 0..n {
        if (corr[(i, i)] - 1.0).abs() > CORRELATION_TOL {
            bail!(
                "{source}: correlation.{0}.{0} = {1}; a parameter's correlation with itself is 1",
                names[i],
                num(corr[(i, i)])
            );
        }
        for j in 0..i {
            if (corr[(i, j)] - corr[(j, i)]).abs() > CORRELATION_TOL {
                bail!(
                    "{source}: the correlation is not symmetric: {a}.{b} = {} but {b}.{a} = {}",
                    num(corr[(i, j)]),
                    num(corr[(j, i)]),
                    a = names[i],
                    b = names[j]
                );
            }
        }
    }
    Ok(corr)
}

/// Whether two values agree to [`SAME_VALUE_REL`].
fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= SAME_VALUE_REL * a.abs().max(b.abs())
}

/// Refuse `record` (from `source`) for a plan on `patient` with `dose_model` unless it describes
/// that patient: the same preset and dose model, estimates equal to the patient's values, and
/// (when recorded) every other parameter of the fitted patient as the planned one has it.
pub fn check_against(
    record: &FitRecord,
    patient: &Patient,
    dose_model: DoseModel,
    source: &str,
) -> Result<()> {
    let planned = patient.preset.name();
    if record.patient != planned {
        bail!(
            "{source} is a fit of a `{}` patient, but the plan is for `{planned}`: plan with \
             --patient {} --params patient.toml from the same fit",
            record.patient,
            record.patient
        );
    }
    if record.dose_model != dose_model {
        bail!(
            "{source} was fitted with the {} dose model, but the plan uses the {} dose model: \
             plan with --dose-model {} (the fitted kappa and ka mean something else under the \
             other model)",
            record.dose_model.name(),
            dose_model.name(),
            record.dose_model.name()
        );
    }
    check_kinetics(record, patient, source)?;
    let value_of = |name: &str| {
        patient
            .specs()
            .iter()
            .find(|s| s.name == name)
            .map(|s| s.value)
    };
    let recorded = (record.posterior.names.iter())
        .zip(&record.estimates)
        .map(|(n, v)| (n.clone(), *v, "estimate"))
        .chain(
            record
                .params
                .iter()
                .flatten()
                .map(|(n, v)| (n.clone(), *v, "parameter")),
        );
    for (name, value, what) in recorded {
        let Some(planned_value) = value_of(&name) else {
            bail!("{source}: the {planned} patient has no parameter `{name}`");
        };
        if !same(value, planned_value) {
            bail!(
                "{source} does not describe the planned patient: its {what} {name} = {} but the \
                 planned patient has {name} = {}; plan with the patient.toml of the same fit \
                 (--params), or fit again",
                num(value),
                num(planned_value)
            );
        }
    }
    Ok(())
}

/// Refuse `record` unless it was fitted with `patient`'s kinetics and CBG.
fn check_kinetics(record: &FitRecord, patient: &Patient, source: &str) -> Result<()> {
    let planned = patient.kinetics.name();
    if record.kinetics != planned {
        bail!(
            "{source} was fitted with {} kinetics, but the plan's patient has {planned} \
             kinetics: plan with --kinetics {} (the fitted parameters mean something else under \
             the other kinetics)",
            record.kinetics,
            record.kinetics
        );
    }
    let cbg = patient.kinetics.binding_params().map(|b| b.cbg);
    if let (Some(fitted), Some(planned)) = (record.cbg_nmol_l, cbg)
        && !same(fitted, planned)
    {
        bail!(
            "{source} was fitted at CBG {} nmol/L, but the plan's patient has CBG {} nmol/L: \
             plan with --cbg-nmol-l {} (or the patient.toml of the same fit)",
            num(fitted),
            num(planned),
            num(fitted)
        );
    }
    Ok(())
}

/// The posterior of the fit.json text `text` (named `source`), checked for a plan on `patient`
/// with `dose_model`.
pub fn parse_posterior_for(
    text: &str,
    source: &str,
    patient: &Patient,
    dose_model: DoseModel,
) -> Result<Posterior> {
    let record = parse_fit(text, source)?;
    check_against(&record, patient, dose_model, source)?;
    Ok(record.posterior)
}

/// The fit record of a fit.json file.
pub fn read_fit(path: &Path) -> Result<FitRecord> {
    let text = super::input::read_text(path, "fit file")?;
    parse_fit(&text, &path.display().to_string())
}

/// Read the posterior of a fit.json file, checked for a plan on `patient` with `dose_model`.
pub fn read_posterior_for(
    path: &Path,
    patient: &Patient,
    dose_model: DoseModel,
) -> Result<Posterior> {
    let text = super::input::read_text(path, "fit file")?;
    parse_posterior_for(&text, &path.display().to_string(), patient, dose_model)
}

/// The parameters of `fitted` that a `--params` file must hold: every one that differs from its
/// preset, and every fitted one, as `(name, value, unit)`.
pub fn fitted_params(
    fitted: &Patient,
    fitted_names: &[String],
) -> Vec<(&'static str, f64, &'static str)> {
    let preset = Patient::preset(fitted.preset);
    fitted
        .specs()
        .iter()
        .zip(preset.specs())
        .filter(|(spec, base)| {
            spec.value != base.value || fitted_names.iter().any(|n| n == spec.name)
        })
        .map(|(spec, _)| (spec.name, spec.value, spec.unit))
        .collect()
}

/// Significant digits of the derived numbers of fit.json (standard errors, intervals,
/// correlations, predictions): as a person reads them, without float noise. Estimates and the
/// fitted patient's parameters keep every digit (they are the patient.toml values).
const DIGITS: i32 = 6;

/// `fit.json` as a JSON value: the fit `r` of the measurements `measured`.
pub fn fit_json(r: &FitResult, measured: &[MeasuredCortisol]) -> Value {
    let d = |x: f64| round_sig(x, DIGITS);
    let mut params = Map::new();
    for e in &r.estimates {
        let (lo, hi) = e.ci95();
        let p = &e.prior;
        params.insert(
            p.name.clone(),
            json!({
                "estimate": e.estimate,
                "se": d(e.se()),
                "rse_percent": d(e.rse_percent()),
                "ci95": [d(lo), d(hi)],
                "prior": {"median": p.median, "cv": p.cv, "lower": p.lower, "upper": p.upper},
            }),
        );
    }
    // Symmetric with a unit diagonal, as the correlation of a covariance is in exact arithmetic.
    let c = &r.correlation;
    let mut corr = Map::new();
    for (i, a) in r.estimates.iter().enumerate() {
        let mut row = Map::new();
        for (j, b) in r.estimates.iter().enumerate() {
            let v = if i == j {
                1.0
            } else {
                d(0.5 * (c[(i, j)] + c[(j, i)]))
            };
            row.insert(b.prior.name.clone(), json!(v));
        }
        corr.insert(a.prior.name.clone(), Value::Object(row));
    }
    let residuals: Vec<Value> = measured
        .iter()
        .zip(&r.residuals)
        .map(|(m, x)| {
            let mut row = json!({
                "day": m.day,
                "time": m.clock(),
                "t_min": x.t_min,
                "measured_ug_dl": x.measured_ug_dl,
                "predicted_ug_dl": d(x.predicted_ug_dl),
                "population_ug_dl": d(x.population_ug_dl),
            });
            if m.below_loq {
                row["below_loq"] = json!(true);
            }
            row
        })
        .collect();
    let names: Vec<String> = r.estimates.iter().map(|e| e.prior.name.clone()).collect();
    let fitted: BTreeMap<&str, f64> = fitted_params(&r.patient, &names)
        .into_iter()
        .map(|(n, v, _)| (n, v))
        .collect();
    json!({
        "patient": r.patient.preset.name(),
        "dose_model": r.dose_model.name(),
        "kinetics": r.patient.kinetics.name(),
        "cbg_nmol_l": r.patient.kinetics.binding_params().map(|b| b.cbg),
        "params": fitted,
        "parameters": params,
        "half_life_min": half_life_min(&r.patient).map(d),
        "correlation": corr,
        "objective": d(r.objective),
        "rmse_ug_dl": d(r.rmse_ug_dl),
        "n_measurements": r.residuals.len(),
        "n_below_loq": measured.iter().filter(|m| m.below_loq).count(),
        "converged": r.converged,
        "warnings": r.warnings.iter().map(|w| w.to_string()).collect::<Vec<_>>(),
        "residuals": residuals,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use hpa_core::patient::Preset;

    const GOOD: &str = r#"{"patient": "primary", "dose_model": "bolus",
        "parameters": {"kappa": {"estimate": 2.0, "rse_percent": 10.0},
                       "w3": {"estimate": 0.007, "rse_percent": 5.0,
                              "prior": {"median": 0.001871, "cv": 1.5, "lower": 1.871e-5, "upper": 0.1871}}},
        "correlation": {"kappa": {"kappa": 1.0, "w3": 0.5},
                        "w3": {"kappa": 0.5, "w3": 1.0}},
        "params": {"kappa": 2.0, "w3": 0.007}}"#;

    fn planned() -> Patient {
        let mut p = Patient::preset(Preset::Primary);
        p.set_param("kappa", 2.0).unwrap();
        p.set_param("w3", 0.007).unwrap();
        p
    }

    #[test]
    fn the_posterior_comes_back_from_estimates_rse_and_correlations() {
        let p = parse_posterior_for(GOOD, "f.json", &planned(), DoseModel::Bolus).unwrap();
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
            let e = format!("{:#}", parse_fit(bad, "f.json").unwrap_err());
            assert!(e.contains("f.json") && e.contains(needle), "{bad}: {e}");
        }
    }

    #[test]
    fn a_fit_json_of_another_patient_or_dose_model_or_with_absurd_values_is_refused() {
        let p = planned();
        let bolus = DoseModel::Bolus;
        let check = |text: &str, patient: &Patient, dm| {
            format!(
                "{:#}",
                parse_posterior_for(text, "f.json", patient, dm).unwrap_err()
            )
        };
        // Another preset, another dose model.
        let e = check(GOOD, &Patient::preset(Preset::Secondary), bolus);
        assert!(
            e.contains("`primary` patient") && e.contains("`secondary`"),
            "{e}"
        );
        let e = check(GOOD, &p, DoseModel::Oral);
        assert!(
            e.contains("bolus dose model") && e.contains("--dose-model bolus"),
            "{e}"
        );
        // A stale fit: kappa 100 (and 1e300) against the planned 2.0.
        for k in ["100.0", "1e300"] {
            let stale = GOOD.replace("\"estimate\": 2.0", &format!("\"estimate\": {k}"));
            let e = check(&stale, &p, bolus);
            assert!(
                e.contains("kappa") && e.contains("planned patient has kappa = 2"),
                "{e}"
            );
        }
        // Another patient behind the same estimates: a recorded parameter differs.
        let other = GOOD.replace("\"params\": {", "\"params\": {\"k0\": 50.0, ");
        let e = check(&other, &p, bolus);
        assert!(e.contains("k0 = 50") && e.contains("k0 = 43.809"), "{e}");
        // Asymmetric or non-unit correlations, duplicate keys, absurd spreads and estimates.
        for (bad, needle) in [
            (
                GOOD.replace("\"w3\": {\"kappa\": 0.5", "\"w3\": {\"kappa\": -0.5"),
                "not symmetric",
            ),
            (
                GOOD.replace(
                    "{\"kappa\": 1.0, \"w3\": 0.5}",
                    "{\"kappa\": 0.9, \"w3\": 0.5}",
                ),
                "with itself is 1",
            ),
            (
                GOOD.replace(
                    "\"dose_model\": \"bolus\",",
                    "\"dose_model\": \"bolus\", \"dose_model\": \"oral\",",
                ),
                "`dose_model` appears twice",
            ),
            (
                GOOD.replace(
                    "\"kappa\": 2.0, \"w3\"",
                    "\"kappa\": 2.0, \"kappa\": 9.0, \"w3\"",
                ),
                "`kappa` appears twice",
            ),
            (
                GOOD.replace("\"rse_percent\": 10.0", "\"rse_percent\": 1e300"),
                "rse_percent",
            ),
            (
                GOOD.replace("\"rse_percent\": 10.0", "\"rse_percent\": -3"),
                "rse_percent",
            ),
            (
                GOOD.replace("\"estimate\": 0.007", "\"estimate\": 0.5"),
                "outside its search range",
            ),
            (
                GOOD.replace("\"patient\": \"primary\",", ""),
                "no `patient`",
            ),
            (
                GOOD.replace("\"dose_model\": \"bolus\",", ""),
                "no `dose_model`",
            ),
        ] {
            let e = check(&bad, &p, bolus);
            assert!(e.contains("f.json") && e.contains(needle), "{bad}: {e}");
        }
        // Three parameters correlated ±0.9 pairwise cannot all hold: not positive definite.
        let three = r#"{"patient": "primary", "dose_model": "bolus",
            "parameters": {"a": {"estimate": 1, "rse_percent": 5}, "b": {"estimate": 1, "rse_percent": 5},
                           "c": {"estimate": 1, "rse_percent": 5}},
            "correlation": {"a": {"a": 1, "b": 0.9, "c": -0.9}, "b": {"a": 0.9, "b": 1, "c": 0.9},
                            "c": {"a": -0.9, "b": 0.9, "c": 1}}}"#;
        let e = format!("{:#}", parse_fit(three, "f.json").unwrap_err());
        assert!(e.contains("not positive definite"), "{e}");
    }
}
