//! Text as typed values, for every edge: days, dose models, clock lists, initial states,
//! regimens, quantization, integration methods, controller presets and shards. Each error names
//! its [`Field`], so the command line, the web API and Python parse the same way and name the
//! input their own way.

use hpa_core::control::clinical::stops::HardStop;
use hpa_core::control::zone::ClockWindow;
use hpa_core::control::{ControllerPreset, Quantize};
use hpa_core::design::equilibrium::equilibrium;
use hpa_core::dosing::{DoseModel, Regimen, check_dose_mg, parse_clock};
use hpa_core::formulation::Formulation;
use hpa_core::model::circadian::DAY_MIN;
use hpa_core::patient::Patient;
use hpa_core::plant::simulate::{Method, PlantState};
use hpa_core::{HpaError, num};

use super::error::{Error, Field, Result, core_detail};

/// A whole number in text, with messages of their own for a negative value (the command line's
/// numeric flags read `-1` as a value) and for one too large to hold; the flag's own check
/// states its range.
pub fn whole<T: std::str::FromStr>(s: &str) -> std::result::Result<T, String> {
    let t = s.trim();
    t.parse::<T>().map_err(|_| {
        let digits = |d: &str| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit());
        if t.strip_prefix('-').is_some_and(digits) {
            format!("`{s}` is negative; expected a whole number")
        } else if digits(t) {
            format!("`{s}` is far too large")
        } else {
            format!("`{s}` is not a whole number")
        }
    })
}

/// Check a number of days against 1..=`max_days`; the run's length [min].
pub fn days(days: u32, max_days: u32) -> Result<f64> {
    if days == 0 || days > max_days {
        return Err(Error::setting(
            Field::Days,
            format!("{days}: expected a whole number of days from 1 to {max_days}"),
        ));
    }
    Ok(f64::from(days) * DAY_MIN)
}

fn parsed<T: std::str::FromStr<Err = HpaError>>(field: Field, text: &str) -> Result<T> {
    text.trim().parse().map_err(|e| Error::at(field, e))
}

/// `bolus` or `oral`.
pub fn dose_model(text: &str) -> Result<DoseModel> {
    parsed(Field::DoseModel, text)
}

/// `ir`, `plenadren`, `efmody` or `pump`.
pub fn formulation(text: &str) -> Result<Formulation> {
    parsed(Field::Formulation, text)
}

/// `round`, `exact` or `none`.
pub fn quantize(text: &str) -> Result<Quantize> {
    parsed(Field::Quantize, text)
}

/// `dopri5`, `dop853` or `kvaerno745` (`stiff`).
pub fn method(text: &str) -> Result<Method> {
    parsed(Field::Method, text)
}

/// Waking hours `HH:MM-HH:MM` (the end may be 24:00).
pub fn waking(text: &str) -> Result<ClockWindow> {
    ClockWindow::parse(text).map_err(|e| Error::at(Field::Waking, e))
}

/// A bedtime `HH:MM` [min after midnight].
pub fn bedtime(text: &str) -> Result<f64> {
    hpa_core::dosing::parse_clock(text).map_err(|e| Error::at(Field::Bedtime, e))
}

/// `on` or `off` (also `true`/`false`, `yes`/`no`) of `field`.
pub fn on_off(field: Field, text: &str) -> Result<bool> {
    match text.trim().to_ascii_lowercase().as_str() {
        "on" | "true" | "yes" => Ok(true),
        "off" | "false" | "no" => Ok(false),
        other => Err(Error::setting(
            field,
            format!("`{other}`; expected on or off"),
        )),
    }
}

/// `--largest-first on|off`.
pub fn largest_first(text: &str) -> Result<bool> {
    on_off(Field::LargestFirst, text)
}

/// Hard stops overridden, `daily-max,min-doses-per-day,…` (each named once or more).
pub fn overrides(text: &str) -> Result<Vec<HardStop>> {
    comma_list(text)
        .iter()
        .map(|s| {
            s.parse::<HardStop>()
                .map_err(|e| Error::at(Field::Override, e))
        })
        .collect()
}

/// `clinical`, `recommended` or `paper`.
pub fn controller_preset(text: &str) -> Result<ControllerPreset> {
    parsed(Field::Preset, text)
}

/// A daily regimen of `field`: `hc20`, `hc25`, `none` or `HH:MM=mg,…`.
pub fn regimen_of(field: Field, text: &str) -> Result<Regimen> {
    Regimen::parse(text).map_err(|e| Error::at(field, e))
}

/// A daily regimen: `hc20`, `hc25`, `none` or `HH:MM=mg,…`.
pub fn regimen(text: &str) -> Result<Regimen> {
    regimen_of(Field::Regimen, text)
}

/// Clock times `HH:MM` of `field`, in the order given, each as minutes after midnight.
pub fn clock_list<S: AsRef<str>>(field: Field, items: &[S]) -> Result<Vec<f64>> {
    items
        .iter()
        .map(|s| parse_clock(s.as_ref().trim()).map_err(|e| Error::at(field, e)))
        .collect()
}

/// Clock times of `field` sorted, a time listed twice refused.
pub fn sorted_clock_list<S: AsRef<str>>(field: Field, items: &[S]) -> Result<Vec<f64>> {
    let mut v = clock_list(field, items)?;
    v.sort_by(f64::total_cmp);
    if v.windows(2).any(|w| w[0] == w[1]) {
        let text: Vec<&str> = items.iter().map(AsRef::as_ref).collect();
        return Err(Error::setting(
            field,
            format!("`{}`: a clock time is listed twice", text.join(",")),
        ));
    }
    Ok(v)
}

/// The clock time `text` of entry `index` of `field`.
pub fn entry_clock(field: Field, index: usize, text: &str) -> Result<f64> {
    parse_clock(text).map_err(|e| Error::entry(field, index, Some("clock"), core_detail(e)))
}

/// A daily regimen of `field` from (clock [min after midnight], dose [mg]) entries, each dose
/// checked, sorted by time.
pub fn regimen_entries(field: Field, items: &[(f64, f64)]) -> Result<Regimen> {
    let mut v = Vec::with_capacity(items.len());
    for (i, &(t, mg)) in items.iter().enumerate() {
        let mg = check_dose_mg("dose", mg)
            .map_err(|e| Error::entry(field, i, Some("dose_mg"), core_detail(e)))?;
        v.push((t, mg));
    }
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(Regimen { items: v })
}

/// Split a comma-separated list (`08:00,14:00`).
pub fn comma_list(text: &str) -> Vec<&str> {
    text.split(',').map(str::trim).collect()
}

/// Largest initial concentration accepted [pg/mL or µg/dL].
pub const MAX_INITIAL: f64 = 1e4;

/// The initial state of a simulation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Initial {
    /// The equilibrium of the circadian-averaged, untreated patient.
    #[default]
    Equilibrium,
    /// CRH [pg/mL], ACTH [pg/mL], cortisol [µg/dL].
    State([f64; 3]),
}

/// Check a given initial state: every concentration in 0..=[`MAX_INITIAL`].
pub fn check_initial(x: [f64; 3]) -> Result<[f64; 3]> {
    if let Some((v, name)) = x
        .iter()
        .zip(["CRH", "ACTH", "cortisol"])
        .find(|(v, _)| !(v.is_finite() && (0.0..=MAX_INITIAL).contains(*v)))
    {
        return Err(Error::setting(
            Field::Initial,
            format!(
                "{name} = {}; expected a concentration from 0 to {}",
                num(*v),
                num(MAX_INITIAL)
            ),
        ));
    }
    Ok(x)
}

/// The plant state of `initial` for `patient`.
pub fn initial_state(patient: &Patient, initial: Initial) -> Result<PlantState> {
    match initial {
        Initial::Equilibrium => Ok(PlantState::new(equilibrium(patient)?.state)),
        Initial::State(x) => Ok(PlantState::new(check_initial(x)?)),
    }
}

/// Text `equilibrium` or `X1,X2,X3` as an initial state.
pub fn initial(text: &str) -> Result<Initial> {
    if text.trim() == "equilibrium" {
        return Ok(Initial::Equilibrium);
    }
    let parts = comma_list(text);
    if parts.len() != 3 {
        return Err(Error::setting(
            Field::Initial,
            format!("`{text}`: expected `equilibrium` or three numbers CRH,ACTH,cortisol"),
        ));
    }
    let mut x = [0.0; 3];
    for (i, (p, name)) in parts.iter().zip(["CRH", "ACTH", "cortisol"]).enumerate() {
        x[i] = p.parse().map_err(|_| {
            Error::setting(
                Field::Initial,
                format!("`{text}`: {name} `{p}` is not a number"),
            )
        })?;
    }
    Ok(Initial::State(check_initial(x)?))
}

/// `DAY,HH:MM` (day from 1 to `max_days`) as minutes from 00:00 of day 1.
pub fn day_clock(field: Field, text: &str, max_days: u32) -> Result<f64> {
    let bad = || {
        Error::setting(
            field,
            format!("`{text}`: expected DAY,HH:MM with the day from 1 (e.g. 3,08:00)"),
        )
    };
    let (day, clock) = text.split_once(',').ok_or_else(bad)?;
    let day: u32 = day
        .trim()
        .parse()
        .ok()
        .filter(|d| (1..=max_days).contains(d))
        .ok_or_else(bad)?;
    let clock = parse_clock(clock.trim()).map_err(|_| bad())?;
    Ok(f64::from(day - 1) * DAY_MIN + clock)
}

#[cfg(test)]
mod tests {
    #[test]
    fn whole_numbers_say_what_is_wrong_with_them() {
        assert_eq!(whole::<u64>(" 42 "), Ok(42));
        for (s, says) in [
            ("-1", "`-1` is negative; expected a whole number"),
            (
                "99999999999999999999",
                "`99999999999999999999` is far too large",
            ),
            ("1.5", "`1.5` is not a whole number"),
            ("-x", "`-x` is not a whole number"),
            ("", "`` is not a whole number"),
        ] {
            assert_eq!(whole::<u64>(s).unwrap_err(), says);
        }
    }

    use super::*;

    fn field_of(e: Error) -> Field {
        match e {
            Error::Setting { field, .. } => field,
            e => panic!("not a setting error: {e}"),
        }
    }

    #[test]
    fn every_parser_names_its_field() {
        assert_eq!(field_of(days(0, 14).unwrap_err()), Field::Days);
        assert_eq!(days(2, 14).unwrap(), 2880.0);
        assert_eq!(field_of(dose_model("iv").unwrap_err()), Field::DoseModel);
        assert_eq!(field_of(quantize("up").unwrap_err()), Field::Quantize);
        assert_eq!(field_of(method("euler").unwrap_err()), Field::Method);
        assert_eq!(field_of(regimen("8am").unwrap_err()), Field::Regimen);
        assert_eq!(
            field_of(regimen_of(Field::StartRegimen, "8am").unwrap_err()),
            Field::StartRegimen
        );
        assert_eq!(
            field_of(controller_preset("best").unwrap_err()),
            Field::Preset
        );
        let e = clock_list(Field::DoseTimes, &["08:00", "8pm"]).unwrap_err();
        assert!(e.to_string().contains("`8pm`"), "{e}");
        assert_eq!(field_of(e), Field::DoseTimes);
        assert_eq!(
            clock_list(Field::MeasureTimes, &comma_list("08:00, 14:30")).unwrap(),
            [480.0, 870.0]
        );
        let e = sorted_clock_list(Field::SampleClock, &["14:00", "08:00", "14:00"]).unwrap_err();
        assert!(e.to_string().contains("twice"), "{e}");
        assert_eq!(field_of(initial("1,2").unwrap_err()), Field::Initial);
        assert_eq!(initial("1,2,3").unwrap(), Initial::State([1.0, 2.0, 3.0]));
        let e = initial("1,2,-3").unwrap_err();
        assert!(e.to_string().contains("cortisol"), "{e}");
        assert_eq!(
            day_clock(Field::Now, "3,08:00", 30).unwrap(),
            2.0 * 1440.0 + 480.0
        );
        assert_eq!(
            field_of(day_clock(Field::Now, "0,08:00", 30).unwrap_err()),
            Field::Now
        );
    }
}
