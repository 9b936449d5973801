//! What the controller reports besides doses: typed events, rendered to text (`Display`) only
//! by the front ends that show them.

use std::fmt;

use super::quantize::Quantize;
use super::settings::ControllerSettings;
use crate::design::feasibility::Feasibility;
use crate::dosing::format_clock;
use crate::error::HpaError;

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
    /// An `exact` search hit its node cap and `round` decided (reported the first time only).
    ExactCapped {
        day: u32,
        clock_min: f64,
        /// The cap [nodes].
        max_nodes: usize,
    },
}

impl Event {
    /// What the design must report: that no dose can be given, that the reference cannot be
    /// sustained.
    pub fn of_design(f: &Feasibility, s: &ControllerSettings) -> Vec<Event> {
        let mut v = vec![];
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

impl fmt::Display for Event {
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
                write!(
                    f,
                    "infeasible reference: its daily mean {r:.2} µg/dL cannot be sustained under {d} mg/day"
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
                    "; the highest sustainable daily-mean cortisol is about {h:.2} µg/dL (equilibrium of the circadian-averaged model with {d} mg/day spread evenly)"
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
                "day {day} {}: {error}; fallback: repeated the previous day's {fallback_mg} mg at this time, within the limits",
                format_clock(*clock_min)
            ),
            Event::ExactCapped {
                day,
                clock_min,
                max_nodes,
            } => write!(
                f,
                "exact quantization exceeded {max_nodes} nodes (first at day {day} {}); `round` decided there",
                format_clock(*clock_min)
            ),
        }
    }
}
