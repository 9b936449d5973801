//! Parsing of the inputs the command line and the web API share: days, dose models, clock
//! lists, initial states, regimens, quantization and integration methods. Each error names its
//! [`Setting`].

use hpa_core::design::equilibrium::equilibrium;
use hpa_core::dosing::{DoseModel, Regimen, parse_clock};
use hpa_core::model::circadian::DAY_MIN;
use hpa_core::patient::Patient;
use hpa_core::plant::simulate::{Method, PlantState};
use hpa_core::{HpaError, Result, Setting, num};

/// Check a number of days against 1..=`max_days`; the run's length [min].
pub fn days(days: u32, max_days: u32) -> Result<f64> {
    if days == 0 || days > max_days {
        return Err(HpaError::setting(
            Setting::Days,
            format!("{days}: expected a whole number of days from 1 to {max_days}"),
        ));
    }
    Ok(f64::from(days) * DAY_MIN)
}

/// `bolus` or `oral`.
pub fn dose_model(text: &str) -> Result<DoseModel> {
    text.trim()
        .parse()
        .map_err(|e: HpaError| e.at(Setting::DoseModel))
}

/// `round`, `exact` or `none`.
pub fn quantize(text: &str) -> Result<hpa_core::control::Quantize> {
    text.trim()
        .parse()
        .map_err(|e: HpaError| e.at(Setting::Quantize))
}

/// `dopri5`, `dop853` or `kvaerno745` (`stiff`).
pub fn method(text: &str) -> Result<Method> {
    text.trim()
        .parse()
        .map_err(|e: HpaError| e.at(Setting::Method))
}

/// A daily regimen: `hc20`, `hc25`, `none` or `HH:MM=mg,…`.
pub fn regimen(text: &str) -> Result<Regimen> {
    Regimen::parse(text).map_err(|e| e.at(Setting::Regimen))
}

/// Clock times `HH:MM` of `setting`, in the order given, each as minutes after midnight.
pub fn clock_list<S: AsRef<str>>(setting: Setting, items: &[S]) -> Result<Vec<f64>> {
    items
        .iter()
        .map(|s| parse_clock(s.as_ref().trim()).map_err(|e| e.at(setting)))
        .collect()
}

/// Split a comma-separated list (`08:00,14:00`).
pub fn comma_list(text: &str) -> Vec<&str> {
    text.split(',').map(str::trim).collect()
}

/// Largest initial concentration accepted [pg/mL or µg/dL].
pub const MAX_INITIAL: f64 = 1e4;

/// The initial state: the equilibrium of the circadian-averaged, untreated patient, or
/// CRH, ACTH and cortisol given.
pub fn initial_state(patient: &Patient, given: Option<[f64; 3]>) -> Result<PlantState> {
    match given {
        None => Ok(PlantState::new(equilibrium(patient)?.state)),
        Some(x) => {
            if let Some((v, name)) = x
                .iter()
                .zip(["CRH", "ACTH", "cortisol"])
                .find(|(v, _)| !(v.is_finite() && (0.0..=MAX_INITIAL).contains(*v)))
            {
                return Err(HpaError::setting(
                    Setting::Initial,
                    format!(
                        "{name} = {}; expected a concentration from 0 to {}",
                        num(*v),
                        num(MAX_INITIAL)
                    ),
                ));
            }
            Ok(PlantState::new(x))
        }
    }
}

/// Text `equilibrium` or `X1,X2,X3` as an initial state to give to [`initial_state`].
pub fn initial_text(text: &str) -> Result<Option<[f64; 3]>> {
    if text.trim() == "equilibrium" {
        return Ok(None);
    }
    let parts = comma_list(text);
    if parts.len() != 3 {
        return Err(HpaError::setting(
            Setting::Initial,
            format!("`{text}`: expected `equilibrium` or three numbers CRH,ACTH,cortisol"),
        ));
    }
    let mut x = [0.0; 3];
    for (i, (p, name)) in parts.iter().zip(["CRH", "ACTH", "cortisol"]).enumerate() {
        x[i] = p.parse().map_err(|_| {
            HpaError::setting(
                Setting::Initial,
                format!("`{text}`: {name} `{p}` is not a number"),
            )
        })?;
    }
    Ok(Some(x))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setting_of(e: HpaError) -> Setting {
        match e {
            HpaError::InvalidSetting { setting, .. } => setting,
            e => panic!("not a setting error: {e}"),
        }
    }

    #[test]
    fn every_parser_names_its_setting() {
        assert_eq!(setting_of(days(0, 14).unwrap_err()), Setting::Days);
        assert_eq!(days(2, 14).unwrap(), 2880.0);
        assert_eq!(
            setting_of(dose_model("iv").unwrap_err()),
            Setting::DoseModel
        );
        assert_eq!(setting_of(quantize("up").unwrap_err()), Setting::Quantize);
        assert_eq!(setting_of(method("euler").unwrap_err()), Setting::Method);
        assert_eq!(setting_of(regimen("8am").unwrap_err()), Setting::Regimen);
        let e = clock_list(Setting::DoseTimes, &["08:00", "8pm"]).unwrap_err();
        assert!(e.to_string().contains("`8pm`"), "{e}");
        assert_eq!(setting_of(e), Setting::DoseTimes);
        assert_eq!(
            clock_list(Setting::MeasureTimes, &comma_list("08:00, 14:30")).unwrap(),
            [480.0, 870.0]
        );
        assert_eq!(
            setting_of(initial_text("1,2").unwrap_err()),
            Setting::Initial
        );
        assert_eq!(initial_text("1,2,3").unwrap(), Some([1.0, 2.0, 3.0]));
        let p = Patient::preset(hpa_core::patient::Preset::Primary);
        let e = initial_state(&p, Some([1.0, 2.0, -3.0])).unwrap_err();
        assert!(e.to_string().contains("cortisol"), "{e}");
    }
}
