//! What the controller reports besides doses: typed events, rendered to text (`Display`) only
//! by the front ends that show them.

use std::fmt;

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
    },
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
    /// The design's verdict as an event, if the reference cannot be sustained.
    pub fn infeasible_reference(f: &Feasibility) -> Option<Event> {
        (!f.feasible).then_some(Event::InfeasibleReference {
            reference_mean_ug_dl: f.reference_mean_ug_dl,
            highest_ug_dl: f.highest_sustainable_ug_dl,
            deliverable_daily_mg: f.deliverable_daily_mg,
        })
    }
}

impl fmt::Display for Event {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Event::InfeasibleReference {
                reference_mean_ug_dl: r,
                highest_ug_dl: h,
                deliverable_daily_mg: d,
            } => write!(
                f,
                "infeasible reference: its daily mean {r:.2} µg/dL cannot be sustained under {d} mg/day; the highest sustainable daily-mean cortisol is about {h:.2} µg/dL (equilibrium of the circadian-averaged model with {d} mg/day spread evenly)"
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
