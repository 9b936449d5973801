//! The warnings of the page, in clinical words with their reason: a goal out of reach, limits
//! reached, optimizer fallbacks, low cortisol outside the night-time dip, daily totals outside
//! the guideline, a sharp cut from the current dose, a model that misses the measurements.

use std::collections::BTreeMap;

use hpa_core::closed_loop::ClosedLoopResult;
use hpa_core::control::ControllerSettings;
use hpa_core::dosing::{Regimen, format_clock};
use hpa_core::metrics::NORMAL_CORTISOL_UG_DL;
use hpa_core::model::circadian::DAY_MIN;
use hpa_core::plant::simulate::Trajectory;

use crate::app::compare::{MISMATCH_WARN_UG_DL, MeasurementComparison};
use crate::app::numbers::round_sig;
use crate::app::reference::Goal;

/// Days as text with runs collapsed: [1, 2, 3, 5] → "1–3, 5".
pub fn days_text(days: &[u32]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < days.len() {
        let mut j = i;
        while j + 1 < days.len() && days[j + 1] == days[j] + 1 {
            j += 1;
        }
        parts.push(match j - i {
            0 => days[i].to_string(),
            1 => format!("{}, {}", days[i], days[j]),
            _ => format!("{}–{}", days[i], days[j]),
        });
        i = j + 1;
    }
    parts.join(", ")
}

/// "day 3" or "days 2–6": [`days_text`] with its noun.
pub fn days_phrase(days: &[u32]) -> String {
    let noun = if days.len() == 1 { "day" } else { "days" };
    format!("{noun} {}", days_text(days))
}

/// Whether `v` reached the limit `limit` (a limit of 0 is none).
pub fn is_at(v: f64, limit: f64) -> bool {
    limit > 0.0 && v >= limit - 1e-9
}

/// The warnings of a closed loop, in the order the page shows them; the controller's own notes
/// last (each once).
pub fn for_plan(
    res: &ClosedLoopResult,
    cfg: &ControllerSettings,
    goal: &Goal,
    patient_edited: bool,
) -> Vec<String> {
    let mut w = Vec::new();
    if !res.feasible {
        w.push(format!(
            "Goal not reachable: its daily mean of {} µg/dL cannot be sustained with at most {} mg \
             a day; the highest sustainable daily-mean cortisol is about {:.1} µg/dL. Lower the \
             goal or, if clinically justified, raise the daily maximum.",
            goal.daily_mean_ug_dl, res.deliverable_daily_mg, res.highest_sustainable_ug_dl
        ));
    }
    w.extend(limits_reached(res, cfg));
    let fallbacks = res.decisions.iter().filter(|d| d.fallback).count();
    if fallbacks > 0 {
        w.push(format!(
            "The optimizer failed {fallbacks} time(s); those doses come from the safe fallback \
             (the dose of the same time the day before, within every limit)."
        ));
    }
    let [lo, hi] = NORMAL_CORTISOL_UG_DL;
    w.extend(low_outside_night_warning(&res.trajectory));
    w.extend(daily_total_warnings(&res.daily_totals_mg));
    if res.metrics.max_cortisol_ug_dl > hi {
        w.push(format!(
            "Predicted cortisol peaks at {:.1} µg/dL, above the normal range ({lo}–{hi} µg/dL): \
             the dose before that peak may be larger than needed.",
            res.metrics.max_cortisol_ug_dl
        ));
    }
    if patient_edited {
        w.push(
            "The patient's parameters were edited: the schedule is only as good as those values."
                .to_string(),
        );
    }
    for n in res.notes() {
        if !w.contains(&n) {
            w.push(n);
        }
    }
    w
}

/// The per-dose and daily maxima where the plan reached them.
fn limits_reached(res: &ClosedLoopResult, cfg: &ControllerSettings) -> Vec<String> {
    let mut w = Vec::new();
    let mut at_dose: BTreeMap<String, Vec<u32>> = BTreeMap::new();
    for d in res
        .decisions
        .iter()
        .filter(|d| is_at(d.dose_mg, cfg.max_dose_mg))
    {
        at_dose
            .entry(format_clock(d.clock_min))
            .or_default()
            .push(d.day);
    }
    if !at_dose.is_empty() {
        let places: Vec<String> = at_dose
            .iter()
            .map(|(clock, days)| format!("{clock} on {}", days_phrase(days)))
            .collect();
        w.push(format!(
            "Per-dose limit of {} mg reached at {}: the limit is binding there.",
            cfg.max_dose_mg,
            places.join("; ")
        ));
    }
    let at_day: Vec<u32> = res
        .daily_totals_mg
        .iter()
        .enumerate()
        .filter(|(_, t)| is_at(**t, cfg.daily_max_mg))
        .map(|(i, _)| i as u32 + 1)
        .collect();
    if !at_day.is_empty() {
        w.push(format!(
            "Daily maximum of {} mg reached on {}: the plan would have given more; the limit \
             holds because higher replacement doses are associated with higher mortality.",
            cfg.daily_max_mg,
            days_phrase(&at_day)
        ));
    }
    w
}

/// The usual daily replacement of hydrocortisone [mg/day] (Endocrine Society guideline,
/// Bornstein 2016: 15–25 mg/day in two or three doses).
pub const USUAL_DAILY_MG: [f64; 2] = [15.0, 25.0];
/// The normal night-time dip `[from, to)` in clock minutes, 19:30–04:00: the hours in which the
/// healthy profile ([`hpa_core::control::reference::healthy_ug_dl`]) is itself below 3 µg/dL.
pub const NIGHT_DIP_MIN: [f64; 2] = [1170.0, 240.0];

/// End of the early morning [min after midnight, 08:00]: a low that starts before it lies before
/// the first tablet of the day has been absorbed.
const EARLY_MORNING_END_MIN: f64 = 480.0;

fn in_night_dip(t_min: f64) -> bool {
    let c = t_min.rem_euclid(DAY_MIN);
    !(NIGHT_DIP_MIN[1]..NIGHT_DIP_MIN[0]).contains(&c)
}

/// Shortest stretch of low cortisol worth a warning [min] (shorter ones are the edges of a dip).
pub const LOW_MIN_MINUTES: usize = 15;

/// Runs of `true` clock minutes at least [`LOW_MIN_MINUTES`] long, as `[from, to)`.
fn clock_runs(minutes: &[bool]) -> Vec<(usize, usize)> {
    let mut runs = Vec::new();
    let mut i = 0;
    while i < minutes.len() {
        if !minutes[i] {
            i += 1;
            continue;
        }
        let j = (i..minutes.len())
            .find(|&j| !minutes[j])
            .unwrap_or(minutes.len());
        if j - i >= LOW_MIN_MINUTES {
            runs.push((i, j));
        }
        i = j;
    }
    runs
}

/// Predicted cortisol below the normal range's lower limit outside the night-time dip, from day 2
/// (or day 1 of a one-day plan), for at least 15 minutes: which threshold, at which clock times,
/// on which days, how low.
pub fn low_outside_night_warning(tr: &Trajectory) -> Option<String> {
    let lo = NORMAL_CORTISOL_UG_DL[0];
    let from = if tr.t_min.last().copied().unwrap_or(0.0) > DAY_MIN {
        DAY_MIN
    } else {
        0.0
    };
    let clock = |t: f64| (t.rem_euclid(DAY_MIN) as usize).min(DAY_MIN as usize - 1);
    let low: Vec<(f64, f64)> = tr
        .t_min
        .iter()
        .zip(&tr.x)
        .filter(|(t, x)| **t >= from && x[2] < lo && !in_night_dip(**t))
        .map(|(t, x)| (*t, x[2]))
        .collect();
    let mut minutes = vec![false; DAY_MIN as usize];
    for &(t, _) in &low {
        minutes[clock(t)] = true;
    }
    let runs = clock_runs(&minutes);
    let kept = |t: f64| runs.iter().any(|&(a, b)| (a..b).contains(&clock(t)));
    let mut days: Vec<u32> = low
        .iter()
        .filter(|(t, _)| kept(*t))
        .map(|(t, _)| (t / DAY_MIN).floor() as u32 + 1)
        .collect();
    days.dedup();
    let (t_low, c_low) = low
        .iter()
        .copied()
        .filter(|(t, _)| kept(*t))
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    let ranges: Vec<String> = runs
        .iter()
        .map(|&(a, b)| format!("{}–{}", format_clock(a as f64), format_clock(b as f64)))
        .collect();
    // A run that starts before 08:00 is the early morning before the first tablet's absorption,
    // which a later dose cannot reach.
    let early = runs
        .iter()
        .any(|&(a, _)| (a as f64) < EARLY_MORNING_END_MIN);
    let advice = if early {
        "Low cortisol in the early morning is felt on waking as tiredness, nausea or headache; \
         immediate-release tablets taken on waking cannot cover the hours before them (an \
         earlier first dose, or a modified-release form, can)."
    } else {
        "Low cortisol in the daytime is felt as tiredness, nausea or dizziness; consider moving \
         a dose closer to that time or adding one."
    };
    Some(format!(
        "Predicted cortisol falls below {lo} µg/dL (the lower limit of the normal range) outside \
         the normal night-time dip ({}–{}, when healthy cortisol is that low too): at {} on {}, \
         lowest {:.1} µg/dL at {} on day {}. {advice}",
        format_clock(NIGHT_DIP_MIN[0]),
        format_clock(NIGHT_DIP_MIN[1]),
        ranges.join(", "),
        days_phrase(&days),
        c_low,
        format_clock(t_low),
        (t_low / DAY_MIN).floor() as u32 + 1
    ))
}

/// Daily totals outside the usual replacement of 15–25 mg/day, with why it matters.
pub fn daily_total_warnings(totals: &[f64]) -> Vec<String> {
    let [lo, hi] = USUAL_DAILY_MG;
    let days_where = |f: &dyn Fn(f64) -> bool| -> Vec<u32> {
        (1..=totals.len() as u32)
            .filter(|d| f(totals[*d as usize - 1]))
            .collect()
    };
    let range = |days: &[u32]| {
        let v: Vec<f64> = days.iter().map(|d| totals[*d as usize - 1]).collect();
        let (a, b) = (
            v.iter().cloned().fold(f64::MAX, f64::min),
            v.iter().cloned().fold(f64::MIN, f64::max),
        );
        if a == b {
            format!("{a} mg")
        } else {
            format!("{a}–{b} mg")
        }
    };
    let mut w = Vec::new();
    let below = days_where(&|t| t < lo - 1e-9);
    if !below.is_empty() {
        w.push(format!(
            "The daily total is {} on {}, below the usual replacement of {lo}–{hi} mg/day \
             (Endocrine Society guideline): too little hydrocortisone risks tiredness, weight \
             loss and adrenal crisis. Check the goal and the patient's parameters before lowering \
             the dose.",
            range(&below),
            days_phrase(&below)
        ));
    }
    let above = days_where(&|t| t > hi + 1e-9);
    if !above.is_empty() {
        w.push(format!(
            "The daily total is {} on {}, above the usual replacement of {lo}–{hi} mg/day \
             (Endocrine Society guideline): long-term over-replacement is associated with weight \
             gain, bone loss, diabetes and higher mortality.",
            range(&above),
            days_phrase(&above)
        ));
    }
    w
}

/// The plan's mean daily total (from day 2 when there is one) more than a third below what the
/// patient takes now.
pub fn below_current_warning(totals: &[f64], current: &Regimen) -> Option<String> {
    let now = current.daily_total_mg();
    let planned = if totals.len() > 1 {
        &totals[1..]
    } else {
        totals
    };
    let mean = planned.iter().sum::<f64>() / planned.len().max(1) as f64;
    (now > 0.0 && mean < now * 2.0 / 3.0).then(|| {
        format!(
            "The plan gives {} mg/day on average, more than a third below the {} mg/day the \
             patient takes now: a sudden cut of hydrocortisone can bring on symptoms of adrenal \
             insufficiency or a crisis. Reduce gradually, if at all, and follow the patient's \
             symptoms.",
            round_sig(mean, 3),
            round_sig(now, 4)
        )
    })
}

/// The warning for a measurement mismatch, if it is large.
pub fn mismatch(c: &MeasurementComparison) -> Option<String> {
    (c.rmse_ug_dl > MISMATCH_WARN_UG_DL).then(|| {
        format!(
            "The measured cortisol differs from the model's prediction ({}) by {} µg/dL RMS \
             (measured minus predicted on average {} µg/dL): the model may not fit this patient; \
             check the measurements, or fit the patient to them (POST /api/fit, \
             `hpa fit`) and plan from the fitted patient.",
            c.compared_with, c.rmse_ug_dl, c.mean_difference_ug_dl
        )
    })
}
