//! The closed loop of the virtual assistant: the nonlinear patient (the plant) under the MPC.
//!
//! Timing, at each sample k (t_k = k·Ts): (1) measure cortisol from the plant, before any dose at
//! t_k (if t_k is a measurement time; with optional seeded assay noise); (2) measurement update of
//! the Kalman filter; (3) if t_k is a dosing time, solve the MPC and quantize, else no dose;
//! (4) give the dose to the nonlinear plant ([`Plant::apply_dose`]) and integrate it to t_{k+1}
//! ([`Plant::advance`], recording every minute); (5) time update of the estimate with that dose.
//!
//! Safety: whatever the inputs, every dose is clamped at the end to [0, min(max per dose, what is
//! left of the day's allowance)] and, unless quantization is `none`, lowered to a multiple of q.
//! If a QP fails, the fallback repeats the dose given at the same clock time the day before
//! (0 on day 1), through the same guard, and says so in the notes.

use nalgebra::DVector;

use crate::control::estimator::Kalman;
use crate::control::mpc::{
    HorizonData, MpcConfig, MpcProblem, OperatingPointChoice, build_problem,
};
use crate::control::qp::QpSolution;
use crate::control::quantize::{Quantize, exact_search, floor_to_step, round_dose};
use crate::control::reference::Reference;
use crate::design::equilibrium::equilibrium_with_input;
use crate::design::linearize::{
    DesignModel, linearize_at, linearize_untreated, treated_operating_point,
};
use crate::dosing::{DoseModel, format_clock};
use crate::error::{HpaError, Result};
use crate::metrics::{Metrics, metrics};
use crate::model::CORTISOL;
use crate::model::circadian::DAY_MIN;
use crate::patient::Patient;
use crate::plant::noise::GaussianNoise;
use crate::plant::simulate::{Plant, PlantState, SimOptions, Trajectory};

/// Longest closed loop accepted [days].
pub const MAX_DAYS: u32 = 730;

/// One dosing opportunity and what the controller decided.
#[derive(Debug, Clone, PartialEq)]
pub struct DoseDecision {
    /// Calendar day, from 1.
    pub day: u32,
    /// Clock time [min after midnight].
    pub clock_min: f64,
    /// Absolute time [min].
    pub t_min: f64,
    /// Dose given [mg].
    pub dose_mg: f64,
    /// The QP's optimal first dose before quantization [mg] (NaN if the QP failed).
    pub continuous_mg: f64,
    /// True if the QP failed and the fallback decided.
    pub fallback: bool,
}

/// A cortisol measurement the filter used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    pub t_min: f64,
    /// Measured value, noise included [µg/dL].
    pub cortisol_ug_dl: f64,
}

/// The filter's estimate at a sample, after the measurement update (before the dose).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub t_min: f64,
    /// Estimated cortisol, c·x̂ + x_op,3 + d̂ [µg/dL] (what the controller believes it measured).
    pub cortisol_ug_dl: f64,
    /// Estimated output disturbance d̂ [µg/dL].
    pub disturbance_ug_dl: f64,
}

/// Solver statistics of a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SolverStats {
    /// QPs solved (one per dosing opportunity).
    pub solves: usize,
    /// QPs that failed (status not solved).
    pub failures: usize,
    /// Decisions made by the fallback.
    pub fallbacks: usize,
    /// Interior-point iterations, summed.
    pub iterations: u64,
    /// Clarabel's solve time, summed [s].
    pub solve_time_s: f64,
    /// Nodes visited by `exact` searches, summed.
    pub exact_nodes: usize,
    /// `exact` searches that hit the node cap (then `round` decided).
    pub exact_capped: usize,
    /// Relative residual of the Kalman DARE.
    pub dare_residual: f64,
    /// Iterations of the DARE solver.
    pub dare_iterations: usize,
}

/// The record of one closed-loop run: what every output (CSV, JSON, plots, web) reads.
#[derive(Debug, Clone)]
pub struct ClosedLoopResult {
    /// 1-minute samples; `dose_mg` = dose given at that minute.
    pub trajectory: Trajectory,
    /// Reference at each trajectory sample [µg/dL].
    pub reference_ug_dl: Vec<f64>,
    /// One per dosing opportunity.
    pub decisions: Vec<DoseDecision>,
    /// Dose given per calendar day [mg], day 1 first.
    pub daily_totals_mg: Vec<f64>,
    /// False if the reference cannot be sustained under the daily limit (see `notes`).
    pub feasible: bool,
    pub notes: Vec<String>,
    pub solver: SolverStats,
    /// Tracking metrics from t ≥ 1440 min.
    pub metrics: Metrics,
    /// Highest daily-mean cortisol sustainable under the daily maximum [µg/dL] (see
    /// [`highest_sustainable_cortisol`]).
    pub highest_sustainable_ug_dl: f64,
    /// Measurements used by the filter.
    pub measurements: Vec<Measurement>,
    /// The filter's estimate at every sample (after any measurement update).
    pub estimates: Vec<Estimate>,
    /// Operating point of the design model `[CRH, ACTH, cortisol]`.
    pub operating_point: [f64; 3],
    /// The configuration that ran.
    pub config: MpcConfig,
}

/// Average cortisol input rate [µg/dL/min] of `daily_mg` per day under the dose model.
fn input_rate(patient: &Patient, dose_model: DoseModel, daily_mg: f64) -> f64 {
    let f = match dose_model {
        DoseModel::Bolus => 1.0,
        DoseModel::Oral => patient.dose.F,
    };
    patient.dose.kappa * f * daily_mg / DAY_MIN
}

/// Highest sustainable daily-mean cortisol [µg/dL]: the equilibrium of the circadian-averaged
/// model when the daily maximum is spread evenly over the day as a constant input
/// (kappa·F·daily_max/1440 µg/dL/min). Any schedule of doses with that daily total gives about
/// the same daily mean at its periodic steady state (exactly so for the linear cortisol
/// elimination of eq. 3 when the endogenous production is small, as in primary AI).
pub fn highest_sustainable_cortisol(
    patient: &Patient,
    dose_model: DoseModel,
    daily_max_mg: f64,
) -> Result<f64> {
    Ok(
        equilibrium_with_input(patient, input_rate(patient, dose_model, daily_max_mg))?.state
            [CORTISOL],
    )
}

/// How the closed loop simulates the patient.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ClosedLoopOptions {
    /// Integration settings of the simulated patient.
    pub sim: SimOptions,
}

/// Run the closed loop for `days` days.
pub fn run_closed_loop(
    patient: &Patient,
    cfg: &MpcConfig,
    reference: &Reference,
    days: u32,
) -> Result<ClosedLoopResult> {
    run_closed_loop_with(patient, cfg, reference, days, ClosedLoopOptions::default())
}

/// Run the closed loop for `days` days with the given simulation options.
pub fn run_closed_loop_with(
    patient: &Patient,
    cfg: &MpcConfig,
    reference: &Reference,
    days: u32,
    options: ClosedLoopOptions,
) -> Result<ClosedLoopResult> {
    cfg.validate()?;
    if days == 0 || days > MAX_DAYS {
        return Err(HpaError::input(
            "days",
            format!("{days}; expected a whole number of days from 1 to {MAX_DAYS}"),
        ));
    }
    let ts = cfg.ts_min;
    let per_day = (DAY_MIN / ts).round() as usize;
    let n_steps = days as usize * per_day;
    let ts_i = ts as usize;
    let mut notes = Vec::new();

    // Design model.
    let design: DesignModel = match cfg.operating_point {
        OperatingPointChoice::Untreated => linearize_untreated(patient, cfg.dose_model, ts)?,
        OperatingPointChoice::ReferenceMean => {
            let u_max = input_rate(patient, cfg.dose_model, cfg.daily_max_mg);
            let (x, u) = treated_operating_point(patient, reference.daily_mean(), u_max)?;
            linearize_at(patient, x, u, cfg.dose_model, ts)?
        }
    };
    let x_op_c = design.x_op[CORTISOL];
    let mut kal = Kalman::new(&design, &cfg.estimator)?;
    let known: Vec<DVector<f64>> = (0..per_day)
        .map(|s| {
            design.known_input(
                patient,
                s as f64 * ts,
                cfg.affine_term,
                cfg.circadian_feedforward,
            )
        })
        .collect();
    let slot = |t: f64| ((t / ts).round() as usize) % per_day;
    let mut is_dose = vec![false; per_day];
    for &t in &cfg.dose_times_min {
        is_dose[slot(t)] = true;
    }
    let mut is_meas = vec![cfg.measurement_times_min.is_none(); per_day];
    if let Some(m) = &cfg.measurement_times_min {
        for &t in m {
            is_meas[slot(t)] = true;
        }
    }

    // Feasibility.
    let highest = highest_sustainable_cortisol(patient, cfg.dose_model, cfg.daily_max_mg)?;
    let r_mean = reference.daily_mean();
    let feasible = r_mean <= highest + 1e-9;
    if !feasible {
        notes.push(format!(
            "infeasible reference: its daily mean {r_mean:.2} µg/dL cannot be sustained under {} mg/day; the highest sustainable daily-mean cortisol is about {highest:.2} µg/dL (equilibrium of the circadian-averaged model with {} mg/day spread evenly)",
            cfg.daily_max_mg, cfg.daily_max_mg
        ));
    }

    let plant = Plant {
        patient,
        dose_model: cfg.dose_model,
        options: options.sim,
    };
    let x0 = match cfg.initial_state {
        Some(x) => x,
        None => equilibrium_with_input(patient, 0.0)?.state,
    };
    let mut state = PlantState::new(x0);
    let mut noise = GaussianNoise::new(cfg.noise_seed, cfg.assay_noise_sd_ug_dl);
    let mut traj = Trajectory::default();
    let n_min = n_steps * ts_i + 1;
    for v in [
        &mut traj.t_min,
        &mut traj.gut_mg,
        &mut traj.circadian,
        &mut traj.dose_mg,
    ] {
        v.reserve(n_min);
    }
    traj.x.reserve(n_min);
    let mut decisions = Vec::new();
    let mut measurements = Vec::new();
    let mut estimates = Vec::with_capacity(n_steps);
    let mut daily = vec![0.0; days as usize];
    let mut stats = SolverStats {
        dare_residual: kal.dare.residual,
        dare_iterations: kal.dare.iterations,
        ..Default::default()
    };

    for k in 0..n_steps {
        let t_k = (k * ts_i) as f64;
        let day = k / per_day;
        let s = k % per_day;
        // (1)–(2) measure before the dose, measurement update.
        if is_meas[s] {
            let y = state.x[CORTISOL]
                + if cfg.assay_noise_sd_ug_dl > 0.0 {
                    noise.sample()
                } else {
                    0.0
                };
            measurements.push(Measurement {
                t_min: t_k,
                cortisol_ug_dl: y,
            });
            kal.measurement_update(y - x_op_c);
        }
        estimates.push(Estimate {
            t_min: t_k,
            cortisol_ug_dl: kal.output() + x_op_c,
            disturbance_ug_dl: kal.z[kal.z.len() - 1],
        });
        // (3) decide.
        let mut dose = 0.0;
        if is_dose[s] {
            let np = cfg.horizon;
            let mut h = HorizonData {
                known: (0..np).map(|i| &known[(k + i) % per_day]).collect(),
                r_dev: (1..=np)
                    .map(|j| reference.value(t_k + (j * ts_i) as f64) - x_op_c)
                    .collect(),
                opportunity_offsets: vec![],
                opportunity_days: vec![],
                current_day: day,
                given_today_mg: daily[day],
            };
            for i in 0..np {
                if is_dose[(k + i) % per_day] {
                    h.opportunity_offsets.push(i);
                    h.opportunity_days.push((k + i) / per_day);
                }
            }
            let problem = build_problem(&kal, cfg, &h);
            let limit = cfg
                .max_dose_mg
                .min(remaining_allowance_mg(cfg.daily_max_mg, daily[day]));
            let clock = t_k % DAY_MIN;
            stats.solves += 1;
            let yesterday = decisions
                .iter()
                .rev()
                .find(|d: &&DoseDecision| d.day as usize == day && d.clock_min == clock)
                .map_or(0.0, |d| d.dose_mg);
            let ctx = DecisionContext {
                limit_mg: limit,
                yesterday_mg: yesterday,
                label: format!("day {} {}", day + 1, format_clock(clock)),
            };
            let solved = problem.qp.solve();
            let (raw, continuous, fallback) =
                decide(cfg, &problem, solved, &ctx, &mut stats, &mut notes);
            dose = guard(raw, limit, cfg);
            decisions.push(DoseDecision {
                day: day as u32 + 1,
                clock_min: clock,
                t_min: t_k,
                dose_mg: dose,
                continuous_mg: continuous,
                fallback,
            });
        }
        // (4) dose and integrate to t_{k+1}, recording every minute.
        plant.apply_dose(&mut state, dose);
        daily[day] += dose;
        traj.push(patient, t_k, state, dose);
        let inside: Vec<f64> = (1..ts_i).map(|m| t_k + m as f64).collect();
        let (states, end) = plant.advance(state, t_k, t_k + ts, &inside)?;
        for (t, s) in inside.iter().zip(states) {
            traj.push(patient, *t, s, 0.0);
        }
        state = end;
        // (5) time update.
        kal.time_update(dose, &known[s]);
        if !kal.z.iter().all(|v| v.is_finite()) {
            return Err(HpaError::numerical(
                "Kalman filter",
                format!("non-finite estimate at t = {t_k} min"),
            ));
        }
    }
    traj.push(patient, (n_steps * ts_i) as f64, state, 0.0);
    let reference_ug_dl: Vec<f64> = traj.t_min.iter().map(|&t| reference.value(t)).collect();
    let m = metrics(&traj, &reference_ug_dl);
    Ok(ClosedLoopResult {
        trajectory: traj,
        reference_ug_dl,
        decisions,
        daily_totals_mg: daily,
        feasible,
        notes,
        solver: stats,
        metrics: m,
        highest_sustainable_ug_dl: highest,
        measurements,
        estimates,
        operating_point: design.x_op,
        config: cfg.clone(),
    })
}

/// What a decision needs besides the QP.
struct DecisionContext {
    /// min(max per dose, what is left of the day's allowance) [mg].
    limit_mg: f64,
    /// Dose given at the same clock time the day before [mg] (0 on day 1).
    yesterday_mg: f64,
    /// `day N HH:MM` for notes.
    label: String,
}

/// Turn the QP's outcome into a dose before the final guard: (dose, continuous optimum, fallback).
/// A failed QP → the previous day's dose at this clock time (the guard then fits it to the limits).
fn decide(
    cfg: &MpcConfig,
    problem: &MpcProblem,
    solved: Result<QpSolution>,
    ctx: &DecisionContext,
    stats: &mut SolverStats,
    notes: &mut Vec<String>,
) -> (f64, f64, bool) {
    let sol = match solved {
        Ok(sol) => sol,
        Err(e) => {
            stats.failures += 1;
            stats.fallbacks += 1;
            notes.push(format!(
                "{}: {e}; fallback: repeated the previous day's {} mg at this time, within the limits",
                ctx.label, ctx.yesterday_mg
            ));
            return (ctx.yesterday_mg, f64::NAN, true);
        }
    };
    stats.iterations += u64::from(sol.iterations);
    stats.solve_time_s += sol.solve_time_s;
    let c = sol.v[0];
    let q = cfg.dose_step_mg;
    let d = match cfg.quantize {
        Quantize::None => c,
        Quantize::Round => round_dose(c, q, ctx.limit_mg),
        Quantize::Exact => {
            match exact_search(&problem.qp, q, &problem.upper, cfg.max_exact_nodes) {
                Some(r) => {
                    stats.exact_nodes += r.nodes;
                    r.v[0]
                }
                None => {
                    stats.exact_capped += 1;
                    if stats.exact_capped == 1 {
                        notes.push(format!(
                        "exact quantization exceeded {} nodes (first at {}); `round` decided there",
                        cfg.max_exact_nodes, ctx.label
                    ));
                    }
                    round_dose(c, q, ctx.limit_mg)
                }
            }
        }
    };
    (d, c, false)
}

/// What is left of the day's allowance [mg]: the largest r ≥ 0 with `given_mg + r ≤ daily_max_mg`
/// in floating point, so that a dose up to r keeps the day's running total (accumulated by
/// addition, as in the closed loop) within the maximum. With a step such as 0.1 mg,
/// `daily_max − given` alone can round so that `given + (daily_max − given)` exceeds the maximum
/// by an ulp (a day total of 30.000000000000004 mg under a 30-mg limit).
fn remaining_allowance_mg(daily_max_mg: f64, given_mg: f64) -> f64 {
    let mut r = (daily_max_mg - given_mg).max(0.0);
    while r > 0.0 && given_mg + r > daily_max_mg {
        // The next float below r (r is positive and finite here).
        r = f64::from_bits(r.to_bits() - 1);
    }
    r
}

/// The final guard: a dose in [0, limit], a multiple of q unless quantization is `none` (to
/// rounding: the multiple is capped at `limit` itself when the two differ by an ulp).
fn guard(dose: f64, limit: f64, cfg: &MpcConfig) -> f64 {
    let limit = limit.max(0.0);
    let d = if dose.is_finite() {
        dose.clamp(0.0, limit)
    } else {
        0.0
    };
    match cfg.quantize {
        Quantize::None => d,
        _ => floor_to_step(d, cfg.dose_step_mg)
            .min(floor_to_step(limit, cfg.dose_step_mg))
            .min(limit),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::qp::Qp;
    use crate::patient::Preset;
    use nalgebra::{DMatrix, DVector};

    fn tiny_problem() -> MpcProblem {
        MpcProblem {
            qp: Qp {
                h: DMatrix::identity(1, 1),
                g: DVector::from_element(1, -100.0),
                a: DMatrix::from_element(1, 1, 1.0),
                b: DVector::from_element(1, 15.0),
            },
            blocking: vec![0],
            opportunity_offsets: vec![0],
            upper: vec![15.0],
        }
    }

    #[test]
    fn failed_qp_falls_back_to_yesterday_within_the_limits_and_says_so() {
        let cfg = MpcConfig::paper();
        let mut stats = SolverStats::default();
        let mut notes = vec![];
        let ctx = DecisionContext {
            limit_mg: 7.0,
            yesterday_mg: 15.0,
            label: "day 2 08:00".into(),
        };
        let failed = Err(HpaError::numerical(
            "QP (Clarabel)",
            "status NumericalError",
        ));
        let (raw, cont, fb) = decide(&cfg, &tiny_problem(), failed, &ctx, &mut stats, &mut notes);
        assert!(fb && cont.is_nan() && raw == 15.0);
        assert_eq!(guard(raw, ctx.limit_mg, &cfg), 5.0);
        assert_eq!((stats.failures, stats.fallbacks), (1, 1));
        assert!(
            notes[0].contains("day 2 08:00") && notes[0].contains("fallback"),
            "{notes:?}"
        );
    }

    #[test]
    fn guard_keeps_every_limit_whatever_the_raw_dose() {
        for q in [Quantize::Round, Quantize::Exact, Quantize::None] {
            let cfg = MpcConfig {
                quantize: q,
                ..MpcConfig::paper()
            };
            for raw in [
                f64::NAN,
                f64::INFINITY,
                f64::NEG_INFINITY,
                -3.0,
                0.0,
                4.9,
                7.5,
                14.99,
                15.0,
                1e9,
            ] {
                for limit in [-1.0, 0.0, 3.0, 12.0, 15.0] {
                    let d = guard(raw, limit, &cfg);
                    assert!(
                        d.is_finite() && d >= 0.0 && d <= limit.max(0.0),
                        "{q:?} {raw} {limit} → {d}"
                    );
                    if q != Quantize::None {
                        assert_eq!(d % 5.0, 0.0, "{raw} {limit} → {d}");
                    }
                }
            }
        }
    }

    #[test]
    fn day_totals_stay_within_the_maximum_with_a_decimal_dose_step() {
        // 0.1 mg is not a binary fraction: before the allowance was computed in floating point,
        // these runs had day totals of 30.000000000000004 mg and 29.900000000000002 mg.
        for (preset, r, max_dose, daily_max) in [
            (Preset::Primary, 15.0, 15.0, 30.0),
            (Preset::Secondary, 10.0, 15.0, 30.0),
            (Preset::Primary, 15.0, 13.3, 29.9),
        ] {
            for quantize in [Quantize::Round, Quantize::Exact] {
                let cfg = MpcConfig {
                    quantize,
                    dose_step_mg: 0.1,
                    max_dose_mg: max_dose,
                    daily_max_mg: daily_max,
                    max_exact_nodes: 20_000,
                    ..MpcConfig::recommended()
                };
                let res =
                    run_closed_loop(&Patient::preset(preset), &cfg, &Reference::Constant(r), 3)
                        .unwrap();
                for (day, total) in res.daily_totals_mg.iter().enumerate() {
                    assert!(
                        *total <= daily_max,
                        "{preset:?} {quantize:?} day {}: {total:?} > {daily_max}",
                        day + 1
                    );
                }
                for d in &res.decisions {
                    let k = d.dose_mg / 0.1;
                    assert!(
                        d.dose_mg <= max_dose && (k - k.round()).abs() < 1e-9,
                        "{d:?}"
                    );
                }
                // The limit is reached, not given away to rounding.
                assert!(
                    res.daily_totals_mg.iter().any(|t| daily_max - t < 1e-9),
                    "{:?}",
                    res.daily_totals_mg
                );
            }
        }
    }

    #[test]
    fn remaining_allowance_never_lets_the_sum_pass_the_maximum() {
        assert_eq!(remaining_allowance_mg(30.0, 10.0), 20.0);
        assert_eq!(remaining_allowance_mg(30.0, 35.0), 0.0);
        let given = 0.1 + 0.2; // 0.30000000000000004
        let r = remaining_allowance_mg(30.0, given);
        assert!(given + r <= 30.0 && 30.0 - (given + r) < 1e-14, "{r:?}");
        // Every running total of tenths that has not passed 30 mg.
        let mut given = 0.0;
        while given <= 30.0 {
            let r = remaining_allowance_mg(30.0, given);
            assert!(given + r <= 30.0 && r >= 0.0, "{given:?} + {r:?}");
            given += 0.1;
        }
    }

    #[test]
    fn recommended_beats_paper_in_the_six_seed_cases() {
        for preset in [Preset::Primary, Preset::Secondary] {
            let p = Patient::preset(preset);
            for r in [
                Reference::Constant(10.0),
                Reference::Constant(15.0),
                Reference::Sin,
            ] {
                let a = run_closed_loop(&p, &MpcConfig::paper(), &r, 6).unwrap();
                let b = run_closed_loop(&p, &MpcConfig::recommended(), &r, 6).unwrap();
                assert!(
                    b.metrics.rmse_ug_dl < a.metrics.rmse_ug_dl,
                    "{preset:?} {r:?}: recommended {} vs paper {}",
                    b.metrics.rmse_ug_dl,
                    a.metrics.rmse_ug_dl
                );
                for res in [&a, &b] {
                    assert!(res.daily_totals_mg.iter().all(|d| *d <= 30.0));
                    assert!(
                        res.decisions
                            .iter()
                            .all(|d| d.dose_mg <= 15.0 && d.dose_mg % 5.0 == 0.0)
                    );
                    assert_eq!(res.solver.fallbacks, 0);
                }
            }
        }
    }

    #[test]
    fn unsustainable_reference_is_reported_with_the_highest_level() {
        let p = Patient::preset(Preset::Primary);
        let r = run_closed_loop(&p, &MpcConfig::paper(), &Reference::Constant(15.0), 6).unwrap();
        assert!(!r.feasible);
        // 30 mg/day as a constant input: about 11.1 µg/dL at equilibrium; the run itself gives
        // 30 mg every day and its mean over days 2–6 (from the nonlinear plant) is close to it.
        assert!(
            (r.highest_sustainable_ug_dl - 11.14).abs() < 0.05,
            "{}",
            r.highest_sustainable_ug_dl
        );
        assert!(
            (r.metrics.mean_cortisol_ug_dl - r.highest_sustainable_ug_dl).abs() < 0.1,
            "{} vs {} ({:?})",
            r.metrics.mean_cortisol_ug_dl,
            r.highest_sustainable_ug_dl,
            r.daily_totals_mg
        );
        assert!(
            r.notes
                .iter()
                .any(|n| n.contains("infeasible") && n.contains("11.1")),
            "{:?}",
            r.notes
        );
        let ok = run_closed_loop(&p, &MpcConfig::paper(), &Reference::Constant(10.0), 2).unwrap();
        assert!(ok.feasible && ok.notes.is_empty());
    }

    #[test]
    fn timing_convention_doses_only_at_dosing_samples_and_measures_before_them() {
        let p = Patient::preset(Preset::Secondary);
        let cfg = MpcConfig {
            assay_noise_sd_ug_dl: 0.0,
            ..MpcConfig::recommended()
        };
        let r = run_closed_loop(&p, &cfg, &Reference::Sin, 2).unwrap();
        assert_eq!(r.trajectory.t_min.len(), 2 * 1440 + 1);
        assert_eq!(r.decisions.len(), 6);
        assert_eq!(r.measurements.len(), 48);
        assert_eq!(r.estimates.len(), 48);
        // The filtered estimate follows the measurements: within 0.5 µg/dL on day 2.
        for (e, m) in r.estimates.iter().zip(&r.measurements).skip(24) {
            assert!(
                (e.cortisol_ug_dl - m.cortisol_ug_dl).abs() < 0.5,
                "{e:?} {m:?}"
            );
        }
        for (i, t) in r.trajectory.t_min.iter().enumerate() {
            assert_eq!(*t, i as f64);
            if r.trajectory.dose_mg[i] > 0.0 {
                assert!(
                    [480.0, 840.0, 1200.0].contains(&(t % 1440.0)),
                    "dose at {t}"
                );
            }
        }
        // The measurement at a dosing time is the cortisol before the dose (the minute before
        // it, continued by the dynamics), not after the jump.
        for d in r.decisions.iter().filter(|d| d.dose_mg > 0.0) {
            let m = r.measurements.iter().find(|m| m.t_min == d.t_min).unwrap();
            let i = d.t_min as usize;
            let after = r.trajectory.x[i][CORTISOL];
            assert!((after - m.cortisol_ug_dl - p.dose.kappa * d.dose_mg).abs() < 1e-9);
        }
    }
}
