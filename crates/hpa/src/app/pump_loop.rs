//! The pump loop workflow: the patient's planned pump program (or a given one) corrected each
//! sample of a continuous interstitial sensor ([`hpa_core::pump_loop`]), run on the patient's
//! own model from the untreated equilibrium, beside the open-loop program; the plan row is the
//! formulations workflow's for the pump.

use hpa_core::HpaError;
use hpa_core::control::zone::Zone;
use hpa_core::dosing::parse_clock;
use hpa_core::formulation::{Formulation, PumpProgram};
use hpa_core::model::circadian::DAY_MIN;
use hpa_core::num;
use hpa_core::plant::interstitial::{Outage, SensorSettings};
use hpa_core::pump_loop::{
    LoopLaw, PumpLimits, PumpLoopResult, PumpLoopSetup, WINDOW_BELOW_PROGRAM, run_pump_loop,
};
use serde_json::json;

use super::error::{Error, Field, Result};
use super::formulations::{FormulationsRequest, FormulationsResult, compare_formulations};
use super::parse::{self, Initial};

/// The sensors a pump loop reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorKind {
    /// A continuous interstitial (microdialysis-like) sensor.
    Interstitial,
}

/// `interstitial`.
pub fn sensor_kind(text: &str) -> Result<SensorKind> {
    match text.trim() {
        "interstitial" => Ok(SensorKind::Interstitial),
        t => Err(Error::setting(
            Field::Sensor,
            format!("`{t}`; expected interstitial"),
        )),
    }
}

/// What the pump loop runs: the formulations request of the pump, the sensor and the limits.
#[derive(Debug, Clone, PartialEq)]
pub struct PumpLoopRequest {
    /// The patient, goal and rules of the plan (its formulations: the pump alone).
    pub plan: FormulationsRequest,
    /// The formulation asked for (only the pump runs a loop).
    pub formulation: Formulation,
    pub days: u32,
    /// The programmed basal; `None`: the planned program.
    pub program: Option<PumpProgram>,
    pub sensor: SensorSettings,
    /// The rolling window's length [h].
    pub window_h: f64,
    pub limits: PumpLimits,
}

impl PumpLoopRequest {
    /// The pump loop of `plan`'s patient under the defaults.
    pub fn new(plan: FormulationsRequest) -> Self {
        PumpLoopRequest {
            plan,
            formulation: Formulation::Pump,
            days: super::plan::DEFAULT_DAYS,
            program: None,
            sensor: SensorSettings::default(),
            window_h: PumpLimits::default().window_min / 60.0,
            limits: PumpLimits::default(),
        }
    }
}

/// The plan row and the loop's run.
#[derive(Debug, Clone)]
pub struct PumpLoopOutcome {
    /// The pump's plan (what `--formulation pump` alone gives).
    pub plan: FormulationsResult,
    /// Whether the program run is the planned one (else the request's).
    pub planned: bool,
    pub run: PumpLoopResult,
    pub zone: Zone,
}

/// Run the pump loop of `req`.
pub fn pump_loop(req: &PumpLoopRequest) -> Result<PumpLoopOutcome> {
    if req.formulation != Formulation::Pump {
        return Err(Error::setting(
            Field::Sensor,
            format!(
                "interstitial with the {} formulation: only the pump adjusts its delivery to a \
                 sensor; use --formulation pump",
                req.formulation.name()
            ),
        ));
    }
    if !(1..=hpa_core::closed_loop::MAX_DAYS).contains(&req.days) {
        return Err(Error::setting(
            Field::Days,
            format!(
                "{}: expected 1 to {}",
                req.days,
                hpa_core::closed_loop::MAX_DAYS
            ),
        ));
    }
    check_sensor(&req.sensor)?;
    let limits = limits(req)?;
    let mut plan_req = req.plan.clone();
    plan_req.formulations = vec![Formulation::Pump];
    let plan = compare_formulations(&plan_req)?;
    let planned_program = plan
        .rows
        .first()
        .and_then(|r| r.plan.pump.clone())
        .ok_or_else(|| {
            Error::setting(
                Field::Formulation,
                "pump: the planner returned no pump program to run the loop on".to_string(),
            )
        })?;
    let patient = &plan.patient;
    let x0 = parse::initial_state(patient, Initial::Equilibrium)
        .map_err(|e| req.plan.patient.blame(e))?;
    let zone = plan.zone.clone();
    let setup = PumpLoopSetup {
        plant: patient,
        model: patient,
        x0,
        model_x0: x0,
        zone: &zone,
        program: req.program.clone().unwrap_or(planned_program),
        limits,
        law: LoopLaw::default(),
        sensor: req.sensor.clone(),
        days: req.days,
    };
    let run = run_pump_loop(&setup).map_err(|e| match e {
        HpaError::InvalidInput { what, detail } if what == WINDOW_BELOW_PROGRAM => {
            Error::setting(Field::WindowMaxMg, detail)
        }
        e => req.plan.patient.explain(e),
    })?;
    Ok(PumpLoopOutcome {
        planned: req.program.is_none(),
        plan,
        run,
        zone,
    })
}

impl PumpLoopOutcome {
    /// The run's record: sensor, limits and program, the counts the limits are checked by
    /// (recounted from the delivered record), the fallbacks by cause, and the clinical measures
    /// of the loop and of the open-loop program (from day 2 on).
    pub fn record(&self, req: &PumpLoopRequest) -> serde_json::Value {
        use hpa_core::pump_loop::{Mode, PumpLoopEvent};
        let r = &self.run;
        let s = &req.sensor;
        let mut by_cause = serde_json::Map::new();
        for x in &r.samples {
            if let Mode::Fallback(c) = x.decision.mode {
                let v = by_cause.entry(c.name()).or_insert(json!(0.0));
                *v = json!(v.as_f64().unwrap_or(0.0) + r.sample_min);
            }
        }
        let held = |day: bool| {
            r.events
                .iter()
                .filter(|e| match e {
                    PumpLoopEvent::WindowLimited { .. } => !day,
                    PumpLoopEvent::DayLimited { .. } => day,
                    _ => false,
                })
                .count()
        };
        let delivered: f64 = r.samples.iter().map(|x| x.decision.delivered_mg()).sum();
        let clinical = |c: &hpa_core::metrics::ClinicalMetrics| {
            json!({
                "waking_time_below_3": c.waking_time_below_3,
                "time_below_zone": c.time_below_zone,
                "time_above_zone": c.time_above_zone,
                "min_waking_cortisol_ug_dl": c.min_waking_cortisol_ug_dl,
            })
        };
        let notes: Vec<String> = r
            .events
            .iter()
            .filter(|e| {
                matches!(
                    e,
                    PumpLoopEvent::ProgramClipped { .. } | PumpLoopEvent::Fallback { .. }
                )
            })
            .map(|e| e.to_string())
            .collect();
        json!({
            "patient": self.plan.patient.preset.name(),
            "days": req.days,
            "sensor": sensor_record(s),
            "limits": limits_record(&r.limits),
            "program": {
                "source": if self.planned { "planned" } else { "rates" },
                "daily_mg": r.program.daily_total_mg(),
                "blocks": r.program.blocks.iter().map(|b| json!({
                    "start_min": b.start_min, "end_min": b.end_min, "mg_per_h": b.rate_mg_per_h,
                })).collect::<Vec<_>>(),
            },
            "samples": r.samples.len(),
            "minutes_above_max_rate": r.minutes_above_max_rate(),
            "window_violations": r.window_violations(),
            "window_limited_samples": held(false),
            "day_limited_samples": held(true),
            "fallback_minutes": r.fallback_minutes(),
            "fallback_minutes_by_cause": by_cause,
            "delivered_mg_per_day": delivered / f64::from(req.days),
            "loop": clinical(&r.clinical),
            "open_loop": clinical(&r.open_loop_clinical),
            "notes": notes,
        })
    }
}

/// The sensor's settings as recorded.
fn sensor_record(s: &SensorSettings) -> serde_json::Value {
    json!({
        "kind": "interstitial",
        "sensor_min": s.sample_min,
        "lag_min": s.lag_min,
        "noise_cv": s.noise_cv,
        "dropout_p": s.dropout_p,
        "outages": s.outages.iter().map(|o| json!({
            "t0_min": o.t0_min, "t1_min": o.t1_min, "daily": o.daily,
        })).collect::<Vec<_>>(),
        "seed": s.seed,
    })
}

/// The pump's limits as recorded.
fn limits_record(l: &PumpLimits) -> serde_json::Value {
    json!({
        "max_rate_mg_per_h": l.max_rate_mg_per_h,
        "window_h": l.window_min / 60.0,
        "window_max_mg": l.window_max_mg,
        "daily_mg": l.daily_mg,
        "max_daily_change_mg": l.max_daily_change_mg,
        "stale_min": l.stale_min,
        "rate_step_mg_per_h": hpa_core::formulation::strengths::PUMP_RATE_STEP_MG_PER_H,
    })
}

/// The sensor's settings, each refused by its own field.
fn check_sensor(s: &SensorSettings) -> Result<()> {
    let one = |field: Field, s: SensorSettings| {
        s.check()
            .map_err(|e| Error::setting(field, super::error::core_detail(e)))
    };
    let d = SensorSettings::default();
    one(
        Field::SensorMin,
        SensorSettings {
            sample_min: s.sample_min,
            ..d.clone()
        },
    )?;
    one(
        Field::SensorLagMin,
        SensorSettings {
            lag_min: s.lag_min,
            ..d.clone()
        },
    )?;
    one(
        Field::SensorNoiseCv,
        SensorSettings {
            noise_cv: s.noise_cv,
            ..d.clone()
        },
    )?;
    one(
        Field::SensorDropout,
        SensorSettings {
            dropout_p: s.dropout_p,
            ..d.clone()
        },
    )?;
    one(
        Field::SensorOutage,
        SensorSettings {
            outages: s.outages.clone(),
            ..d
        },
    )
}

/// The limits with the window in minutes, each refused by its own field.
fn limits(req: &PumpLoopRequest) -> Result<PumpLimits> {
    let w = req.window_h * 60.0;
    let l = PumpLimits {
        window_min: w,
        ..req.limits
    };
    let ts = req.sensor.sample_min;
    let d = PumpLimits::default();
    let one = |field: Field, x: PumpLimits| {
        x.check(ts)
            .map_err(|e| Error::setting(field, super::error::core_detail(e)))
    };
    one(
        Field::MaxRateMgPerH,
        PumpLimits {
            max_rate_mg_per_h: l.max_rate_mg_per_h,
            window_min: d.window_min.max(ts),
            stale_min: d.stale_min.max(ts),
            ..d
        },
    )?;
    if !(req.window_h.is_finite() && (w / ts).fract() == 0.0 && w >= ts && w <= 7.0 * DAY_MIN) {
        return Err(Error::setting(
            Field::WindowH,
            format!(
                "{}: expected hours from one sample interval to 168 that make a whole number of \
                 {} min samples",
                num(req.window_h),
                num(ts)
            ),
        ));
    }
    one(
        Field::WindowMaxMg,
        PumpLimits {
            window_max_mg: l.window_max_mg,
            window_min: w,
            stale_min: d.stale_min.max(ts),
            ..d
        },
    )?;
    one(
        Field::StaleMin,
        PumpLimits {
            stale_min: l.stale_min,
            window_min: w,
            ..d
        },
    )?;
    Ok(l)
}

/// Outages `HH:MM-HH:MM` (every day) or `D@HH:MM-HH:MM` (day D from 1), comma-separated; an
/// end of 24:00 is the day's end.
pub fn outages(text: &str) -> Result<Vec<Outage>> {
    text.split(',')
        .filter(|s| !s.trim().is_empty())
        .enumerate()
        .map(|(i, s)| outage(s).map_err(|d| Error::entry(Field::SensorOutage, i, None, d)))
        .collect()
}

fn outage(spec: &str) -> std::result::Result<Outage, String> {
    let spec = spec.trim();
    let bad = |why: &str| {
        format!("`{spec}`: {why}; expected HH:MM-HH:MM (every day) or D@HH:MM-HH:MM (day D)")
    };
    let (day, window) = match spec.split_once('@') {
        Some((d, w)) => {
            let d: u32 = d
                .trim()
                .parse()
                .map_err(|_| bad("the day is not a whole number"))?;
            if d == 0 {
                return Err(bad("days count from 1"));
            }
            (Some(d), w)
        }
        None => (None, spec),
    };
    let (a, b) = window.split_once('-').ok_or_else(|| bad("no `-`"))?;
    let start = parse_clock(a).map_err(|_| bad("the start is not HH:MM"))?;
    let end = match b.trim() {
        "24:00" => DAY_MIN,
        b => parse_clock(b).map_err(|_| bad("the end is not HH:MM"))?,
    };
    if start >= end {
        return Err(bad("the start is not before the end"));
    }
    Ok(match day {
        Some(d) => {
            let day0 = f64::from(d - 1) * DAY_MIN;
            Outage {
                t0_min: day0 + start,
                t1_min: day0 + end,
                daily: false,
            }
        }
        None => Outage {
            t0_min: start,
            t1_min: end,
            daily: true,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outages_parse_by_day_or_every_day_and_refuse_by_entry() {
        let o = outages("00:00-06:00, 2@22:00-24:00").unwrap();
        assert_eq!(
            o,
            vec![
                Outage {
                    t0_min: 0.0,
                    t1_min: 360.0,
                    daily: true
                },
                Outage {
                    t0_min: 2760.0,
                    t1_min: 2880.0,
                    daily: false
                }
            ]
        );
        for bad in ["06:00-00:00", "0@00:00-01:00", "x@00:00-01:00", "00:00"] {
            let e = outages(&format!("01:00-02:00,{bad}")).unwrap_err();
            assert!(
                matches!(
                    &e,
                    Error::Entry {
                        field: Field::SensorOutage,
                        index: 1,
                        ..
                    }
                ),
                "{e:?}"
            );
        }
    }
}
