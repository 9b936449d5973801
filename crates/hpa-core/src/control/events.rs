//! What the controller reports besides doses: typed events, rendered to text (`Display`) only
//! by the front ends that show them.

use std::fmt;

use super::clinical::stops::{HardStop, Override};
use super::quantize::Quantize;
use super::settings::ControllerSettings;
use crate::design::feasibility::Feasibility;
use crate::dosing::{GUIDELINE_DAILY_MG, format_clock};
use crate::error::HpaError;
use crate::error::{num, num_mg};

/// Something a user of a recommendation must be told.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// The reference's daily mean is above the highest daily-mean cortisol the limits can
    /// sustain (found once, at design).
    InfeasibleReference {
        /// Daily mean of the reference [µg/dL].
        reference_mean_ug_dl: f64,
        /// Highest sustainable daily-mean cortisol [µg/dL].
        highest_ug_dl: f64,
        /// Most that can be given per day under every limit [mg].
        deliverable_daily_mg: f64,
        /// The daily maximum [mg] (above the deliverable amount when the dosing times and the
        /// per-dose maximum cannot reach it).
        daily_max_mg: f64,
        /// Dosing times per day and the per-dose maximum [mg].
        doses_per_day: usize,
        max_dose_mg: f64,
        /// Dose step [mg] (`None` when doses are not quantized).
        dose_step_mg: Option<f64>,
    },
    /// The limits let no dose be given at all (a per-dose or daily maximum of 0).
    NoDosePossible { max_dose_mg: f64, daily_max_mg: f64 },
    /// The QP of a decision failed; the fallback (the previous day's dose at this clock time,
    /// within the limits) decided.
    QpFailed {
        /// Calendar day, from 1.
        day: u32,
        /// Clock time [min after midnight].
        clock_min: f64,
        /// The solver's error.
        error: HpaError,
        /// The previous day's dose the fallback repeated, before the final guard [mg].
        fallback_mg: f64,
    },
    /// The doses taken so far leave today's minimum out of reach under the maxima (which win).
    DailyMinimumUnreachable {
        day: u32,
        daily_min_mg: f64,
        /// Taken that day before the decision [mg].
        given_mg: f64,
    },
    /// Days without any dose although the limits allow doses and the reference lies above the
    /// untreated patient (the quantizer rounded every small optimum to 0).
    NoDoseDays {
        /// Calendar days from 1.
        days: Vec<u32>,
        /// Largest continuous optimum of those days' decisions [mg].
        largest_continuous_mg: f64,
        /// Dose step [mg].
        dose_step_mg: f64,
        /// The quantization that gave the zeros (the advice depends on it).
        quantize: Quantize,
        /// The clinical design (whose daily minimum plans no such day unless set to 0).
        clinical: bool,
    },
    /// Days whose total lies outside the guideline's 15–25 mg/day (Bornstein et al. 2016).
    OutsideGuideline {
        /// (calendar day from 1, total [mg]) of each such day.
        days: Vec<(u32, f64)>,
    },
    /// An `exact` search hit its node cap and `round` decided (reported the first time only).
    ExactCapped {
        day: u32,
        clock_min: f64,
        /// The cap [nodes].
        max_nodes: usize,
    },
    /// A hard stop set beyond the guideline by an explicit override (found at design).
    HardStopOverridden(Override),
    /// A dosing time after the latest dose the bedtime rule allows: never dosed (at design).
    DoseTimeAfterBedtimeLimit {
        clock_min: f64,
        /// Latest clock time of a dose [min].
        latest_min: f64,
    },
    /// The clinical design gave the current regimen's dose (within the maxima) because no
    /// plan met every hard stop, planning failed, or the final guard changed a planned dose.
    ClinicalFallback {
        day: u32,
        clock_min: f64,
        /// The dose given [mg].
        dose_mg: f64,
        /// The hard stops in conflict: relaxing any one of them alone admits a plan (empty
        /// when planning failed).
        broken: Vec<HardStop>,
        cause: FallbackCause,
    },
    /// No plan within the limits keeps the posterior risk at the limit; the lowest-risk plans
    /// were used (reported the first time only).
    RiskLimitUnreachable {
        day: u32,
        clock_min: f64,
        /// The fewest draws below 3 µg/dL any plan had, of `draws`.
        least_low_draws: usize,
        draws: usize,
        limit: f64,
    },
    /// The achieved posterior risk of the whole run on the planning draws: the share of draws
    /// with any waking cortisol below 3 µg/dL from day 2 on.
    PosteriorRisk {
        low_draws: usize,
        draws: usize,
        limit: f64,
        /// Whether the 95 % upper bound of the share is within the limit.
        met: bool,
    },
    /// A stretch of planned doses without any dose (`hpa next`): the whole plan, or at least
    /// a day's dosing times in a row.
    NoDosePlanned {
        /// First and last opportunity of the stretch [min].
        from_t_min: f64,
        to_t_min: f64,
        opportunities: usize,
    },
}

/// Why the clinical design fell back to the current regimen.
#[derive(Debug, Clone, PartialEq)]
pub enum FallbackCause {
    /// No plan of whole steps meets every hard stop after the doses taken.
    NoPlan,
    /// Planning failed (the patient could not be simulated).
    PlanningFailed(HpaError),
    /// The final guard changed the planned dose.
    GuardChanged,
}

impl Event {
    /// The days of `daily_totals_mg` without any dose, when the limits allow doses and the
    /// reference lies above the untreated patient: not a silent plan. `continuous` holds
    /// (day from 1, the QP's continuous dose [mg]) of each decision.
    pub fn no_dose_days(
        daily_totals_mg: &[f64],
        continuous: &[(u32, f64)],
        f: &Feasibility,
        s: &ControllerSettings,
    ) -> Option<Event> {
        if f.deliverable_daily_mg <= 0.0 || f.reference_mean_ug_dl <= f.untreated_ug_dl {
            return None;
        }
        let days: Vec<u32> = (0..daily_totals_mg.len())
            .filter(|&d| daily_totals_mg[d] == 0.0)
            .map(|d| d as u32 + 1)
            .collect();
        let largest = continuous
            .iter()
            .filter(|(d, c)| days.contains(d) && c.is_finite())
            .fold(0.0f64, |m, (_, c)| m.max(*c));
        (!days.is_empty()).then_some(Event::NoDoseDays {
            days,
            largest_continuous_mg: largest,
            dose_step_mg: s.dose_step_mg,
            quantize: s.quantize,
            clinical: s.clinical.is_some(),
        })
    }

    /// The stretches of `planned` (in time order) without any dose: the whole plan when it
    /// gives nothing, else every run of at least `per_day` opportunities in a row. Nothing when
    /// the limits let no dose be given (that is said at design).
    pub fn no_dose_planned(planned: &[(f64, f64)], per_day: usize, f: &Feasibility) -> Vec<Event> {
        if f.deliverable_daily_mg <= 0.0 || planned.is_empty() {
            return vec![];
        }
        let mut out = vec![];
        let mut i = 0;
        while i < planned.len() {
            if planned[i].1 > 0.0 {
                i += 1;
                continue;
            }
            let j = (i..planned.len())
                .find(|&j| planned[j].1 > 0.0)
                .unwrap_or(planned.len());
            let whole = i == 0 && j == planned.len();
            if whole || j - i >= per_day.max(1) {
                out.push(Event::NoDosePlanned {
                    from_t_min: planned[i].0,
                    to_t_min: planned[j - 1].0,
                    opportunities: j - i,
                });
            }
            i = j;
        }
        out
    }

    /// The days of `daily_totals_mg` (day 1 first) outside the guideline's range, if any.
    pub fn outside_guideline(daily_totals_mg: &[f64]) -> Option<Event> {
        let [lo, hi] = GUIDELINE_DAILY_MG;
        let days: Vec<(u32, f64)> = daily_totals_mg
            .iter()
            .enumerate()
            .filter(|(_, t)| **t < lo - 1e-9 || **t > hi + 1e-9)
            .map(|(i, t)| (i as u32 + 1, *t))
            .collect();
        (!days.is_empty()).then_some(Event::OutsideGuideline { days })
    }

    /// What the design must report: overrides of the guideline, dosing times the bedtime rule
    /// blocks, that no dose can be given, that the reference cannot be sustained.
    pub fn of_design(f: &Feasibility, s: &ControllerSettings) -> Vec<Event> {
        let mut v: Vec<Event> = s
            .overrides()
            .into_iter()
            .map(Event::HardStopOverridden)
            .collect();
        if s.clinical.is_some() {
            let latest = s.day_rules().latest_dose_min;
            let mut times = s.dose_times_min.clone();
            times.sort_by(f64::total_cmp);
            v.extend(
                times
                    .into_iter()
                    .filter(|&t| t > latest + 1e-9)
                    .map(|clock_min| Event::DoseTimeAfterBedtimeLimit {
                        clock_min,
                        latest_min: latest,
                    }),
            );
        }
        if f.deliverable_daily_mg <= 0.0 {
            v.push(Event::NoDosePossible {
                max_dose_mg: s.max_dose_mg,
                daily_max_mg: s.daily_max_mg,
            });
        }
        if !f.feasible {
            v.push(Event::InfeasibleReference {
                reference_mean_ug_dl: f.reference_mean_ug_dl,
                highest_ug_dl: f.highest_sustainable_ug_dl,
                deliverable_daily_mg: f.deliverable_daily_mg,
                daily_max_mg: s.daily_max_mg,
                doses_per_day: s.dose_times_min.len(),
                max_dose_mg: s.max_dose_mg,
                dose_step_mg: (s.quantize != Quantize::None).then_some(s.dose_step_mg),
            });
        }
        v
    }
}

/// `day N HH:MM` of an absolute time [min].
fn day_clock(t_min: f64) -> String {
    let day = (t_min / crate::model::circadian::DAY_MIN).floor();
    format!(
        "day {} {}",
        day + 1.0,
        format_clock(t_min - day * crate::model::circadian::DAY_MIN)
    )
}

impl fmt::Display for Event {
    /// One arm per event: the wording users read (long only because there are several).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Event::InfeasibleReference {
                reference_mean_ug_dl: r,
                highest_ug_dl: h,
                deliverable_daily_mg: d,
                daily_max_mg,
                doses_per_day,
                max_dose_mg,
                dose_step_mg,
            } => {
                let dd = num_mg(*d);
                write!(
                    f,
                    "infeasible reference: its daily mean {r:.2} µg/dL cannot be sustained under {dd} mg/day"
                )?;
                if d < daily_max_mg {
                    let steps = dose_step_mg.map_or(String::new(), |q| format!(" in {q}-mg steps"));
                    write!(
                        f,
                        " (the most {doses_per_day} dosing time(s) of at most {max_dose_mg} mg each can give{steps}, below the daily maximum of {daily_max_mg} mg)"
                    )?;
                }
                write!(
                    f,
                    "; the highest sustainable daily-mean cortisol is about {h:.2} µg/dL (equilibrium of the circadian-averaged model with {dd} mg/day spread evenly)"
                )
            }
            Event::NoDosePossible {
                max_dose_mg,
                daily_max_mg,
            } => write!(
                f,
                "NO DOSE CAN BE GIVEN: the per-dose maximum is {max_dose_mg} mg and the daily maximum {daily_max_mg} mg, so every recommended dose is 0 mg whatever the cortisol"
            ),
            Event::QpFailed {
                day,
                clock_min,
                error,
                fallback_mg,
            } => write!(
                f,
                "day {day} {}: {error}; fallback: repeated the previous day's {} mg at this time, within the limits",
                format_clock(*clock_min),
                num_mg(*fallback_mg)
            ),
            Event::DailyMinimumUnreachable {
                day,
                daily_min_mg,
                given_mg,
            } => write!(
                f,
                "day {day}: the daily minimum of {daily_min_mg} mg cannot be reached with {} mg taken so far and the per-dose and daily maxima; the maxima are kept",
                num_mg(*given_mg)
            ),
            Event::NoDoseDays {
                days,
                largest_continuous_mg,
                dose_step_mg,
                quantize,
                clinical,
            } => {
                let list: Vec<String> = days.iter().map(u32::to_string).collect();
                if *clinical {
                    return write!(
                        f,
                        "NO DOSE on day {} although the goal lies above the untreated patient: no dose was taken that day, or the daily minimum allowed none",
                        list.join(", ")
                    );
                }
                let advice = match quantize {
                    Quantize::Round => {
                        "`exact` quantization or a smaller step can dose".to_string()
                    }
                    _ => format!(
                        "the best plan in {dose_step_mg}-mg steps gives none, as the model predicts cortisol at or above the goal without it (a high reading is kept for ever by this design's estimator): check the measurements, or use the clinical preset, whose hard stops never plan a day without hydrocortisone"
                    ),
                };
                write!(
                    f,
                    "NO DOSE on day {} although the goal lies above the untreated patient: every optimal dose (at most {} mg) was rounded to 0 in {dose_step_mg}-mg steps; {advice}",
                    list.join(", "),
                    num((largest_continuous_mg * 1e3).round() / 1e3)
                )
            }
            Event::OutsideGuideline { days } => {
                let [lo, hi] = GUIDELINE_DAILY_MG;
                let list: Vec<String> = days
                    .iter()
                    .map(|(d, t)| format!("day {d} {} mg", num_mg(*t)))
                    .collect();
                if days.iter().any(|(_, t)| *t < lo - 1e-9) {
                    write!(f, "DAILY TOTAL BELOW THE GUIDELINE: ")?;
                }
                write!(
                    f,
                    "daily total outside the guideline's {lo}–{hi} mg/day of hydrocortisone (Endocrine Society, Bornstein et al. 2016): {}",
                    list.join(", ")
                )
            }
            Event::ExactCapped {
                day,
                clock_min,
                max_nodes,
            } => write!(
                f,
                "exact quantization exceeded {max_nodes} nodes (first at day {day} {}); `round` decided there",
                format_clock(*clock_min)
            ),
            Event::HardStopOverridden(o) => write!(f, "{o}"),
            Event::DoseTimeAfterBedtimeLimit {
                clock_min,
                latest_min,
            } => write!(
                f,
                "NO DOSE at {}: it is later than {}, the last dosing time the bedtime rule allows; move it earlier or override `last-dose-before-bed`",
                format_clock(*clock_min),
                format_clock(*latest_min)
            ),
            Event::ClinicalFallback {
                day,
                clock_min,
                dose_mg,
                broken,
                cause,
            } => {
                let why = match cause {
                    FallbackCause::NoPlan => {
                        "no plan of whole dose steps meets every hard stop after the doses taken"
                            .to_string()
                    }
                    FallbackCause::PlanningFailed(e) => format!("planning failed: {e}"),
                    FallbackCause::GuardChanged => {
                        "the final guard changed the planned dose".to_string()
                    }
                };
                write!(
                    f,
                    "FALLBACK TO THE CURRENT REGIMEN on day {day} {}: {why}; given {} mg (the current regimen's dose there, within the maxima)",
                    format_clock(*clock_min),
                    num(*dose_mg)
                )?;
                if !broken.is_empty() {
                    let names: Vec<&str> = broken.iter().map(|b| b.name()).collect();
                    write!(f, "; in conflict: {}", names.join(", "))?;
                }
                Ok(())
            }
            Event::RiskLimitUnreachable {
                day,
                clock_min,
                least_low_draws,
                draws,
                limit,
            } => write!(
                f,
                "RISK LIMIT NOT MET (first at day {day} {}): no plan within the limits keeps the share of posterior draws with waking cortisol below 3 µg/dL at {} (the lowest: {least_low_draws} of {draws} draws); the lowest-risk plans are given",
                format_clock(*clock_min),
                num(*limit)
            ),
            Event::PosteriorRisk {
                low_draws,
                draws,
                limit,
                met,
            } => write!(
                f,
                "{}posterior risk: {low_draws} of {draws} planning draws have waking cortisol below 3 µg/dL from day 2 on (limit {})",
                if *met { "" } else { "RISK LIMIT NOT MET: " },
                num(*limit)
            ),
            Event::NoDosePlanned {
                from_t_min,
                to_t_min,
                opportunities,
            } => write!(
                f,
                "NO DOSE from {} to {} ({opportunities} dosing time(s) in a row without hydrocortisone)",
                day_clock(*from_t_min),
                day_clock(*to_t_min)
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_no_dose_note_advises_exact_only_where_rounding_gave_the_zeros() {
        let note = |quantize| {
            Event::NoDoseDays {
                days: vec![2, 3],
                largest_continuous_mg: 1.2374,
                dose_step_mg: 5.0,
                quantize,
                clinical: false,
            }
            .to_string()
        };
        let round = note(Quantize::Round);
        assert!(round.starts_with("NO DOSE on day 2, 3") && round.contains("at most 1.237 mg"));
        assert!(
            round.contains("`exact` quantization or a smaller step can dose"),
            "{round}"
        );
        let exact = note(Quantize::Exact);
        assert!(!exact.contains("`exact` quantization"), "{exact}");
        assert!(exact.contains("clinical preset"), "{exact}");
    }
}
