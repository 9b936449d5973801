//! What a patient took and what was measured, as every edge hands it over: doses and
//! measurements on a day (from 1) at a clock time. Each entry is checked here, so a dose on a
//! day outside the run or a cortisol value implausible for its unit is refused the same way
//! whether it came from a CSV file, a JSON list or Python rows; the error names the entry.

use hpa_core::assay::MeasurementKind;
use hpa_core::dosing::{DoseEvent, check_dose_mg};
use hpa_core::model::circadian::DAY_MIN;
use hpa_core::patient::Patient;

use super::error::{Error, Field, Result, core_detail};
use crate::io::measurements::{CortisolUnit, MeasuredCortisol, check_series_unit, cortisol_value};

/// A dose on `day` (from 1) at `clock_min` [min after midnight].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DayDose {
    pub day: u32,
    pub clock_min: f64,
    pub dose_mg: f64,
}

/// A measured cortisol `value` in `unit` on `day` (from 1) at `clock_min`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasuredValue {
    pub day: u32,
    pub clock_min: f64,
    pub value: f64,
    pub unit: CortisolUnit,
    /// Reported below the assay's limit of quantification, `value` being the limit (censored).
    pub below_loq: bool,
}

fn day_entry(field: Field, index: usize, day: u32, days: u32, what: &str) -> Result<()> {
    if day == 0 || day > days {
        return Err(Error::entry(
            field,
            index,
            Some("day"),
            format!("day {day} lies outside {what}: expected a day from 1 to {days}"),
        ));
    }
    Ok(())
}

/// The doses of `field` as events of a run of `days` days. A dose at 00:00 of day `days + 1`
/// (the run's last instant) is inside the run.
pub fn dose_events(field: Field, doses: &[DayDose], days: u32) -> Result<Vec<DoseEvent>> {
    doses
        .iter()
        .enumerate()
        .map(|(i, d)| {
            let t_min = f64::from(d.day.max(1) - 1) * DAY_MIN + d.clock_min;
            let at_end = d.day == days + 1 && d.clock_min == 0.0;
            if !at_end {
                day_entry(
                    field,
                    i,
                    d.day,
                    days,
                    &format!("the {days} days of the run"),
                )?;
            }
            let dose_mg = check_dose_mg("dose", d.dose_mg)
                .map_err(|e| Error::entry(field, i, Some("dose_mg"), core_detail(e)))?;
            Ok(DoseEvent { t_min, dose_mg })
        })
        .collect()
}

/// The regimen's doses `regimen` and the one-off doses `doses` of `field` (a `days`-day run),
/// unless a one-off dose falls on the minute of a regimen dose: a list that repeats the
/// regimen's doses (the history written out, then the regimen given as well) would double every
/// dose unseen, so such a dose is refused, naming it. An extra dose at that time is written as
/// the day's total in the list, without the regimen.
pub fn regimen_and_one_off(
    mut regimen: Vec<DoseEvent>,
    field: Field,
    doses: &[DayDose],
    days: u32,
) -> Result<Vec<DoseEvent>> {
    let extra = dose_events(field, doses, days)?;
    if let Some((i, e)) = extra
        .iter()
        .enumerate()
        .find(|(_, e)| regimen.iter().any(|r| (r.t_min - e.t_min).abs() < 0.5))
    {
        let day = (e.t_min / DAY_MIN).floor();
        return Err(Error::entry(
            field,
            i,
            Some("time"),
            format!(
                "the dose on day {} at {} falls at the time of a dose of the regimen; both would \
                 be taken, a double dose. Give each dose once: leave the regimen out when the \
                 doses list every dose taken, or leave this dose out of the list (an extra dose \
                 at that time: write the day's total there and drop the regimen)",
                day + 1.0,
                hpa_core::dosing::format_clock(e.t_min - day * DAY_MIN)
            ),
        ));
    }
    regimen.extend(extra);
    Ok(regimen)
}

/// Measured values as µg/dL, each checked for its unit (positive, plausible for the unit), all
/// in one unit, the series plausible for it (a nmol/L series that never reaches 40 looks like
/// µg/dL), every day within the `days` of the history. In the order given.
pub fn measurements(values: &[MeasuredValue], days: u32) -> Result<Vec<MeasuredCortisol>> {
    let Some(unit) = values.first().map(|v| v.unit) else {
        return Ok(vec![]);
    };
    let mut out = Vec::with_capacity(values.len());
    for (i, m) in values.iter().enumerate() {
        day_entry(
            Field::Measurements,
            i,
            m.day,
            days,
            &format!("the {days}-day history"),
        )?;
        if m.unit != unit {
            return Err(Error::entry(
                Field::Measurements,
                i,
                Some(m.unit.column()),
                "every measurement must be in the same unit",
            ));
        }
        let ug_dl = cortisol_value("", unit, m.value).map_err(|e| {
            Error::entry(Field::Measurements, i, Some(unit.column()), unlocated(&e))
        })?;
        out.push(MeasuredCortisol {
            day: m.day,
            clock_min: m.clock_min,
            t_min: f64::from(m.day - 1) * DAY_MIN + m.clock_min,
            cortisol_ug_dl: ug_dl,
            below_loq: m.below_loq,
            kind: unit.kind(),
        });
    }
    let written: Vec<f64> = values
        .iter()
        .filter(|v| !v.below_loq)
        .map(|v| v.value)
        .collect();
    check_series_unit("", unit, &written)
        .map_err(|e| Error::setting(Field::Measurements, unlocated(&e)))?;
    Ok(out)
}

/// A message of the file parsers' checks, which begin with where the value was (given empty).
fn unlocated(e: &anyhow::Error) -> String {
    let m = e.to_string();
    m.strip_prefix(": ").unwrap_or(&m).to_string()
}

/// `measured` as the serum total cortisol of `patient` at which each sample reads its value
/// (free or salivary cortisol through the patient's binding, [`MeasurementKind::total_of`]), for
/// the uses that follow total cortisol (the controller's state, a regimen's prediction); a free
/// or salivary value of a patient with linear kinetics is an error naming the entry.
pub fn as_total(measured: &[MeasuredCortisol], patient: &Patient) -> Result<Vec<MeasuredCortisol>> {
    measured
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let total = m
                .kind
                .total_of(patient, m.cortisol_ug_dl)
                .map_err(|e| Error::entry(Field::Measurements, i, None, core_detail(e)))?;
            Ok(MeasuredCortisol {
                cortisol_ug_dl: total,
                kind: MeasurementKind::SerumTotal,
                ..m.clone()
            })
        })
        .collect()
}

/// Check that every measurement lies within the `days` of a history (they may come from a file
/// read for any number of days).
pub fn check_measured_days(measured: &[MeasuredCortisol], days: u32) -> Result<()> {
    for (i, m) in measured.iter().enumerate() {
        if m.day > days {
            return Err(Error::entry(
                Field::Measurements,
                i,
                Some("day"),
                format!(
                    "day {} lies outside the {days}-day dose history; give more days or check \
                     the day",
                    m.day
                ),
            ));
        }
    }
    Ok(())
}

/// `measured` sorted by time (stable: equal times keep their order).
pub fn by_time(measured: &[MeasuredCortisol]) -> Vec<MeasuredCortisol> {
    let mut v = measured.to_vec();
    v.sort_by(|a, b| a.t_min.total_cmp(&b.t_min));
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_bad_entry_is_named_by_its_index_and_column() {
        let d = |day, dose_mg| DayDose {
            day,
            clock_min: 480.0,
            dose_mg,
        };
        let e = dose_events(Field::Doses, &[d(1, 5.0), d(3, 5.0)], 2).unwrap_err();
        assert!(
            matches!(
                &e,
                Error::Entry {
                    index: 1,
                    column: Some("day"),
                    ..
                }
            ),
            "{e:?}"
        );
        let e = dose_events(Field::Doses, &[d(1, 1e6)], 2).unwrap_err();
        assert!(
            matches!(
                &e,
                Error::Entry {
                    column: Some("dose_mg"),
                    ..
                }
            ),
            "{e:?}"
        );
        let end = DayDose {
            day: 3,
            clock_min: 0.0,
            dose_mg: 5.0,
        };
        assert_eq!(
            dose_events(Field::Doses, &[end], 2).unwrap()[0].t_min,
            2.0 * DAY_MIN
        );
        let m = |value, unit| MeasuredValue {
            day: 1,
            clock_min: 540.0,
            value,
            unit,
            below_loq: false,
        };
        let ok = measurements(&[m(551.8, CortisolUnit::NmolL)], 1).unwrap();
        assert!((ok[0].cortisol_ug_dl - 20.0).abs() < 1e-12);
        let e = measurements(
            &[m(4.0, CortisolUnit::UgDl), m(-1.0, CortisolUnit::UgDl)],
            1,
        )
        .unwrap_err();
        assert!(
            matches!(&e, Error::Entry { index: 1, column: Some("cortisol_ug_dl"), detail, .. }
                if detail.starts_with("cortisol -1")),
            "{e:?}"
        );
        let e = measurements(
            &[m(4.0, CortisolUnit::UgDl), m(110.0, CortisolUnit::NmolL)],
            1,
        )
        .unwrap_err();
        assert!(matches!(&e, Error::Entry { index: 1, .. }), "{e:?}");
        let e = measurements(
            &[m(18.0, CortisolUnit::NmolL), m(9.0, CortisolUnit::NmolL)],
            1,
        )
        .unwrap_err();
        assert!(e.to_string().contains("cortisol_ug_dl"), "{e}");
    }

    #[test]
    fn a_one_off_dose_at_a_regimen_doses_minute_is_refused_and_named() {
        let regimen = hpa_core::dosing::Regimen::parse("08:00=10,14:00=5,20:00=5")
            .unwrap()
            .events(2);
        let d = |day, clock_min| DayDose {
            day,
            clock_min,
            dose_mg: 5.0,
        };
        let e = regimen_and_one_off(
            regimen.clone(),
            Field::Doses,
            &[d(1, 540.0), d(2, 1200.0)],
            2,
        )
        .unwrap_err();
        assert!(
            matches!(&e, Error::Entry { index: 1, column: Some("time"), detail, .. }
                if detail.contains("day 2 at 20:00") && detail.contains("double dose")),
            "{e:?}"
        );
        // A dose at its own time adds to the regimen.
        let all = regimen_and_one_off(regimen, Field::Doses, &[d(2, 660.0)], 2).unwrap();
        assert_eq!(all.len(), 7);
    }

    #[test]
    fn a_censored_value_keeps_its_limit_and_stays_out_of_the_unit_check() {
        let m = |value, below_loq| MeasuredValue {
            day: 1,
            clock_min: 540.0,
            value,
            unit: CortisolUnit::NmolL,
            below_loq,
        };
        let v = measurements(&[m(14.0, true), m(300.0, false)], 1).unwrap();
        assert!(v[0].below_loq && !v[1].below_loq);
        assert!((v[0].cortisol_ug_dl - 14.0 / 27.59).abs() < 1e-12);
    }
}
