//! Clinical plausibility of what a physician types: the patient's two key numbers (cortisol
//! half-life and rise per 10 mg), the daily total of the regimen the patient takes now, and a
//! fitted patient against the published kinetics. A value outside the physical bounds is
//! refused at its field; a fit outside the published range is reported with its likely causes,
//! so an edge can ask for an explicit acknowledgement before planning on it.

use hpa_core::num;

use super::error::{Error, Field, Result};

/// Cortisol half-life a typed patient may have [h]: from half an hour to twelve hours (the
/// paper's presets have 6.2 h, hydrocortisone in people 1.2–2.1 h).
pub const HALF_LIFE_BOUNDS_H: (f64, f64) = (0.5, 12.0);
/// Rise per 10 mg a typed patient may have [µg/dL] (10 × kappa): the paper's 10, hydrocortisone's
/// 25 (a 40-L volume); 2 and 50 are volumes of 200 L and 8 L.
pub const RISE_PER_10_MG_BOUNDS_UG_DL: (f64, f64) = (2.0, 50.0);
/// Published half-life of hydrocortisone in people [h] (docs/facts.md).
pub const PUBLISHED_HALF_LIFE_H: (f64, f64) = (1.2, 2.1);
/// 99 % range of the population's rise per 10 mg [µg/dL]: 25 µg/dL with a log-normal CV of 30 %
/// (Mah et al. 2004), ± 2.576 σ.
pub const POPULATION_RISE_99_UG_DL: (f64, f64) = (11.5, 54.5);
/// A regimen the patient takes now above this daily total [mg/day] needs confirming:
/// replacement rarely exceeds 30 mg/day.
pub const CONFIRM_ABOVE_MG_PER_DAY: f64 = 40.0;

fn half_life_h(w3_per_min: f64) -> f64 {
    std::f64::consts::LN_2 / w3_per_min / 60.0
}

fn refuse(key: &str, message: String) -> Error {
    Error::Parameter {
        key: key.to_string(),
        message,
    }
}

/// The overrides `w3` and `kappa` of a typed patient, each within its bounds.
pub fn check_key_overrides(overrides: &[(String, f64)]) -> Result<()> {
    for (key, v) in overrides {
        match key.as_str() {
            "w3" => check_w3(*v)?,
            "kappa" => check_kappa(*v)?,
            _ => {}
        }
    }
    Ok(())
}

fn check_w3(w3: f64) -> Result<()> {
    let (lo, hi) = HALF_LIFE_BOUNDS_H;
    if !(w3.is_finite() && w3 > 0.0) {
        return Err(refuse(
            "w3",
            format!(
                "w3 = {}: the cortisol half-life must be a positive number of hours, from {lo} to {hi} h",
                num(w3)
            ),
        ));
    }
    let h = half_life_h(w3);
    if !(lo..=hi).contains(&h) {
        return Err(refuse(
            "w3",
            format!(
                "a cortisol half-life of {} h (w3 = {} /min) is outside {lo}–{hi} h \
                 (hydrocortisone in people: 1.2–2.1 h)",
                num((h * 100.0).round() / 100.0),
                num(w3)
            ),
        ));
    }
    Ok(())
}

fn check_kappa(kappa: f64) -> Result<()> {
    let (lo, hi) = RISE_PER_10_MG_BOUNDS_UG_DL;
    let range = format!("{lo}–{hi} µg/dL");
    if !(kappa.is_finite() && kappa > 0.0) {
        return Err(refuse(
            "kappa",
            format!(
                "kappa = {}: the rise per 10 mg must be a positive number, from {range}",
                num(kappa)
            ),
        ));
    }
    let rise = 10.0 * kappa;
    if !(lo..=hi).contains(&rise) {
        return Err(refuse(
            "kappa",
            format!(
                "a rise per 10 mg of {} µg/dL (kappa = {}) is outside {range}: measured peaks \
                 after a 10 mg tablet are 14–22 µg/dL",
                num((rise * 10.0).round() / 10.0),
                num(kappa)
            ),
        ));
    }
    Ok(())
}

/// The regimen the patient takes now, `daily_mg` a day: above
/// [`CONFIRM_ABOVE_MG_PER_DAY`] only when `confirmed`.
pub fn check_current_daily(field: Field, daily_mg: f64, confirmed: bool) -> Result<()> {
    if daily_mg > CONFIRM_ABOVE_MG_PER_DAY && !confirmed {
        return Err(Error::setting(
            field,
            format!(
                "{} mg/day is above {CONFIRM_ABOVE_MG_PER_DAY} mg/day, more than any replacement \
                 regimen (rarely above 30 mg/day): check the doses, or confirm that the patient \
                 takes them",
                num(daily_mg)
            ),
        ));
    }
    Ok(())
}

/// 99 % range of a binding patient's free-cortisol parameter `name` (`cl_free` [L/h], `v_free`
/// [L]) in the `primary-hc` population: its median × exp(± 2.576 σ), the CVs calibrated on Mah
/// et al. 2004 (docs/facts.md).
fn population_99(name: &str) -> Option<(f64, f64)> {
    let p =
        hpa_core::population::Population::builtin("primary-hc", hpa_core::dosing::DoseModel::Oral)
            .ok()?;
    let v = p.varied.iter().find(|v| v.name == name)?;
    let z = 2.576 * v.sigma();
    Some((v.median * (-z).exp(), v.median * z.exp()))
}

/// Why a fitted patient (its fitted parameters by name) is implausible: one sentence per
/// quantity outside its published or population range, empty when all lie inside.
pub fn fit_implausible(fitted: &[(&str, f64)]) -> Vec<String> {
    let get = |k: &str| fitted.iter().find(|(n, _)| *n == k).map(|(_, v)| *v);
    let mut out = fit_implausible_linear(get("w3"), get("kappa"));
    for (name, what, unit) in [
        ("cl_free", "free-cortisol clearance", "L/h"),
        ("v_free", "free-cortisol volume", "L"),
    ] {
        if let (Some(v), Some((lo, hi))) = (get(name), population_99(name))
            && !(lo..=hi).contains(&v)
        {
            out.push(format!(
                "The fitted {what}, {} {unit}, is outside the 99 % range of the population \
                 ({}–{} {unit}); likely causes: the sample times, the day numbering (days count \
                 on the regimen from its first day), the assay, or the cortisol unit.",
                num((v * 10.0).round() / 10.0),
                num(lo.round()),
                num(hi.round())
            ));
        }
    }
    out
}

/// [`fit_implausible`] for the linear kinetics' `w3` [1/min] and `kappa` [µg/dL per mg].
fn fit_implausible_linear(w3: Option<f64>, kappa: Option<f64>) -> Vec<String> {
    let causes = "likely causes: the sample times, the day numbering (days count on the regimen \
                  from its first day), the assay, or the cortisol unit";
    let mut out = Vec::new();
    if let Some(w3) = w3 {
        let h = half_life_h(w3);
        let (lo, hi) = PUBLISHED_HALF_LIFE_H;
        if !(lo..=hi).contains(&h) {
            out.push(format!(
                "The fitted cortisol half-life, {} h, is outside the published {lo}–{hi} h of \
                 hydrocortisone; {causes}.",
                num((h * 100.0).round() / 100.0)
            ));
        }
    }
    if let Some(kappa) = kappa {
        let rise = 10.0 * kappa;
        let (lo, hi) = POPULATION_RISE_99_UG_DL;
        if !(lo..=hi).contains(&rise) {
            out.push(format!(
                "The fitted rise per 10 mg, {} µg/dL, is outside the 99 % range of the population \
                 ({lo}–{hi} µg/dL); {causes}.",
                num((rise * 10.0).round() / 10.0)
            ));
        }
    }
    out
}

/// A plan on a fitted patient (`fitted`: the fitted parameters by name) outside the published
/// range only when the physician `acknowledged` it; the error at `field` says why.
pub fn check_fit_acknowledged(
    field: Field,
    fitted: &[(&str, f64)],
    acknowledged: bool,
) -> Result<()> {
    let reasons = fit_implausible(fitted);
    if reasons.is_empty() || acknowledged {
        return Ok(());
    }
    Err(Error::setting(
        field,
        format!(
            "{} Plan on this fit only when you have checked them and acknowledge it",
            reasons.join(" ")
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn typed_half_life_and_rise_are_bounded() {
        let w3 = |h: f64| std::f64::consts::LN_2 / (h * 60.0);
        assert!(check_key_overrides(&[("w3".into(), w3(1.6)), ("kappa".into(), 2.5)]).is_ok());
        for (k, v) in [
            ("w3", 0.0),
            ("w3", w3(30.0)),
            ("w3", w3(0.2)),
            ("kappa", -0.5),
            ("kappa", 6.1),
        ] {
            let e = check_key_overrides(&[(k.into(), v)]).unwrap_err();
            assert!(
                matches!(e, Error::Parameter { ref key, .. } if key == k),
                "{k}={v}: {e}"
            );
        }
        let e = check_key_overrides(&[("w3".into(), w3(30.0))]).unwrap_err();
        assert!(e.to_string().contains("half-life of 30 h"), "{e}");
        assert!(check_key_overrides(&[("k0".into(), 1e9)]).is_ok());
    }

    #[test]
    fn a_high_current_regimen_needs_confirming() {
        assert!(check_current_daily(Field::StartRegimen, 40.0, false).is_ok());
        let e = check_current_daily(Field::StartRegimen, 110.0, false).unwrap_err();
        assert!(
            e.to_string().contains("110 mg/day is above 40 mg/day"),
            "{e}"
        );
        assert!(check_current_daily(Field::StartRegimen, 110.0, true).is_ok());
    }

    #[test]
    fn a_fit_outside_the_published_range_is_named() {
        let w3 = |h: f64| std::f64::consts::LN_2 / (h * 60.0);
        assert!(fit_implausible(&[("w3", w3(1.6)), ("kappa", 2.0)]).is_empty());
        let v = fit_implausible(&[("w3", w3(6.66)), ("kappa", 55.0)]);
        assert_eq!(v.len(), 2);
        assert!(
            v[0].contains("6.66 h") && v[0].contains("day numbering"),
            "{v:?}"
        );
        assert!(v[1].contains("550 µg/dL"), "{v:?}");
        let f = Field::Posterior;
        assert!(check_fit_acknowledged(f, &[("w3", w3(1.6)), ("kappa", 2.0)], false).is_ok());
        let e = check_fit_acknowledged(f, &[("w3", w3(6.66))], false).unwrap_err();
        assert!(e.to_string().contains("acknowledge"), "{e}");
        assert!(check_fit_acknowledged(f, &[("w3", w3(6.66))], true).is_ok());
    }

    #[test]
    fn a_binding_fit_outside_the_population_is_named() {
        let (cl_lo, cl_hi) = population_99("cl_free").unwrap();
        let (v_lo, v_hi) = population_99("v_free").unwrap();
        assert!(cl_lo < cl_hi && v_lo < v_hi);
        let typical = [
            ("cl_free", (cl_lo * cl_hi).sqrt()),
            ("v_free", (v_lo * v_hi).sqrt()),
        ];
        assert!(fit_implausible(&typical).is_empty());
        let v = fit_implausible(&[("cl_free", 1.5 * cl_hi), ("v_free", (v_lo * v_hi).sqrt())]);
        assert_eq!(v.len(), 1, "{v:?}");
        assert!(v[0].contains("free-cortisol clearance"), "{v:?}");
        let v = fit_implausible(&[("v_free", 0.5 * v_lo)]);
        assert!(
            v.len() == 1 && v[0].contains("free-cortisol volume"),
            "{v:?}"
        );
    }
}
