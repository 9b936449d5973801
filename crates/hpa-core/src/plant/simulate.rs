//! The simulator: error-controlled integration of a patient with dose events.
//!
//! The plant state is the three hormones plus the gut compartment G [mg] of the oral dose model
//! (G stays 0 under the bolus model), the absorption depot into which a modified-release
//! formulation or a pump releases ([`crate::formulation`]). Integration restarts at every dose
//! event and release breakpoint, so a dose is a clean jump, a release rate is constant over each
//! integration, and the adaptive step never straddles either; samples between events come from
//! the method's dense output.

use differential_equations::control::ControlFlag;
use differential_equations::interpolate::Interpolation;
use differential_equations::prelude::{
    DiagonallyImplicitRungeKutta, ExplicitRungeKutta, IVP, Matrix, ODE,
};
use differential_equations::solout::Solout;
use differential_equations::solution::Solution;
use differential_equations::status::Status;

use crate::dosing::{DoseEvent, DoseModel, validate_events};
use crate::error::{HpaError, Result, num, num4};
use crate::formulation::DepotInput;
use crate::model::circadian::DAY_MIN;
use crate::model::{CORTISOL, State};
use crate::patient::{Patient, Prepared};
use crate::plant::dopri5;

/// Integration method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// Dormand–Prince 5(4), the ode45 method, with 4th-order dense output (hpa's own,
    /// `plant/dopri5.rs`).
    #[default]
    Dopri5,
    /// Dormand–Prince 8(5,3) with 7th-order dense output (used for reference solutions).
    Dop853,
    /// Kvaerno 7(4,5), an L-stable, stiffly accurate ESDIRK method for stiff parameter sets; it
    /// uses the model's analytic Jacobian. (Radau5 and BDF of differential-equations 0.7.0 were
    /// evaluated and rejected: 1e-4 and 3e-3 relative error against a tight reference here.)
    Kvaerno745,
}

impl std::str::FromStr for Method {
    type Err = HpaError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "dopri5" => Ok(Method::Dopri5),
            "dop853" => Ok(Method::Dop853),
            "kvaerno745" | "stiff" => Ok(Method::Kvaerno745),
            _ => Err(HpaError::input(
                "method",
                format!("`{s}`; expected dopri5, dop853 or kvaerno745 (alias stiff)"),
            )),
        }
    }
}

/// Integration settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOptions {
    pub method: Method,
    /// Relative tolerance per step.
    pub rtol: f64,
    /// Absolute tolerance per step [units of each state].
    pub atol: f64,
}

impl Default for SimOptions {
    /// Dopri5 at rtol 1e-10, atol 1e-12: trajectories within 1e-6 relative of a tight solve.
    fn default() -> Self {
        SimOptions {
            method: Method::Dopri5,
            rtol: 1e-10,
            atol: 1e-12,
        }
    }
}

/// State of the simulated patient: hormones and gut content.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantState {
    /// `[CRH pg/mL, ACTH pg/mL, cortisol µg/dL]`.
    pub x: State,
    /// Hydrocortisone not yet absorbed [mg] (oral dose model).
    pub gut_mg: f64,
}

impl PlantState {
    /// Hormones `x` with an empty gut.
    pub fn new(x: State) -> Self {
        PlantState { x, gut_mg: 0.0 }
    }
}

/// Accepted integrator steps between two checks of the current cancellation token
/// ([`crate::cancel`]): a check reads the clock, a step of this model costs about as much.
const STEPS_PER_CANCEL_CHECK: u32 = 16;

/// The sample times of an integration (ascending, inside its interval) and where it writes
/// its states at them, in order.
pub(crate) trait Samples {
    fn times_min(&self) -> &[f64];
    fn push(&mut self, s: PlantState);
}

/// The states at `times_min`, as a list.
struct States<'a> {
    times_min: &'a [f64],
    states: Vec<PlantState>,
}

impl Samples for States<'_> {
    fn times_min(&self) -> &[f64] {
        self.times_min
    }
    fn push(&mut self, s: PlantState) {
        self.states.push(s);
    }
}

/// Rows of a trajectory at `times_min` (no dose), written as they are integrated: a minute
/// record without a copy through a list of states.
pub(crate) struct Rows<'a> {
    trajectory: &'a mut Trajectory,
    times_min: &'a [f64],
    next: usize,
}

impl<'a> Rows<'a> {
    pub(crate) fn new(trajectory: &'a mut Trajectory, times_min: &'a [f64]) -> Self {
        Rows {
            trajectory,
            times_min,
            next: 0,
        }
    }
}

impl Samples for Rows<'_> {
    fn times_min(&self) -> &[f64] {
        self.times_min
    }
    #[inline(always)]
    fn push(&mut self, s: PlantState) {
        self.trajectory.push(self.times_min[self.next], s, 0.0);
        self.next += 1;
    }
}

/// What an integration recorded: how many states it wrote to `samples` and whether all were
/// finite, the last state reached and its time [min], and the length of the last accepted
/// step that the interval's end did not cut short [min] (0 while there is none).
struct Recorded<'s, S> {
    samples: &'s mut S,
    written: usize,
    finite: bool,
    reached: (f64, [f64; 4]),
    full_step_min: f64,
    /// The rates of change at `reached`, when the method hands them on.
    rate_end: Option<[f64; 4]>,
}

/// The output at the sample times (ascending, inside the interval), written straight into
/// [`Recorded`] from the method's dense output (the solver's own solution stays empty), and a
/// check of the current cancellation token every [`STEPS_PER_CANCEL_CHECK`] accepted steps
/// that ends the integration when it is cancelled.
struct CheckedOutput<'a, 's, S> {
    recorded: &'a mut Recorded<'s, S>,
    steps: u32,
    t_end_min: f64,
}

impl<S: Samples> CheckedOutput<'_, '_, S> {
    /// At the start (`t_prev == t_curr`, the start) and after each accepted step to `t_curr`
    /// ending at `y_curr`: the samples up to `t_curr` from `interpolate` (the step's dense
    /// output), and every [`STEPS_PER_CANCEL_CHECK`] calls a check of the cancellation token.
    /// False ends the integration (cancelled, or the dense output refused a time).
    fn record(
        &mut self,
        t_prev: f64,
        t_curr: f64,
        y_curr: &[f64; 4],
        mut interpolate: impl FnMut(f64) -> Option<[f64; 4]>,
    ) -> bool {
        self.steps += 1;
        let rec = &mut *self.recorded;
        rec.reached = (t_curr, *y_curr);
        if t_prev < t_curr && t_curr < self.t_end_min {
            rec.full_step_min = t_curr - t_prev;
        }
        if self.steps.is_multiple_of(STEPS_PER_CANCEL_CHECK) && crate::cancel::is_cancelled() {
            return false;
        }
        while let Some(&t) = rec.samples.times_min().get(rec.written)
            && t <= t_curr
        {
            let y = if t == t_curr {
                *y_curr
            } else {
                match interpolate(t) {
                    Some(y) => y,
                    // Ends the integration short of its samples: an error below.
                    None => return false,
                }
            };
            // Without a branch per hormone.
            rec.finite &= y[0].is_finite() & y[1].is_finite() & y[2].is_finite();
            rec.samples.push(plant_state(&y));
            rec.written += 1;
        }
        true
    }
}

impl<S: Samples> Solout<f64, [f64; 4]> for CheckedOutput<'_, '_, S> {
    fn solout<I>(
        &mut self,
        t_curr: f64,
        t_prev: f64,
        y_curr: &[f64; 4],
        _y_prev: &[f64; 4],
        interpolator: &mut I,
        _solution: &mut Solution<f64, [f64; 4]>,
    ) -> ControlFlag<f64, [f64; 4]>
    where
        I: Interpolation<f64, [f64; 4]> + ?Sized,
    {
        if self.record(t_prev, t_curr, y_curr, |t| interpolator.interpolate(t).ok()) {
            ControlFlag::Continue
        } else {
            ControlFlag::Terminate
        }
    }
}

/// The integrator's state vector `[CRH, ACTH, cortisol, gut]` as a plant state.
fn plant_state(y: &[f64; 4]) -> PlantState {
    PlantState {
        x: [y[0], y[1], y[2]],
        gut_mg: y[3],
    }
}

/// A plant state as the integrator's state vector `[CRH, ACTH, cortisol, gut]`.
fn packed(s: &PlantState) -> [f64; 4] {
    [s.x[0], s.x[1], s.x[2], s.gut_mg]
}

/// How the integrator takes its first step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum FirstStep {
    /// Estimated from the derivatives at the start (Hairer's rule; two right-hand sides).
    Estimated,
    /// The last full step of the integration before [min] (cut to the interval; a length that
    /// is not finite and positive is estimated instead), when one run is integrated piece by
    /// piece without a jump between the pieces.
    Length(f64),
    /// [`Self::Length`], with the rates of change at the start: the last stage of the
    /// integration before, when the start is its end bit for bit under the same right-hand side
    /// (Dopri5 then does not evaluate it again; the other methods do).
    Continued { step_min: f64, rate: [f64; 4] },
}

/// What the next piece of a run takes from an integration: its last accepted step that the
/// interval's end did not cut short [min] (when every step was cut short, the step it started
/// with) and, from Dopri5, the rates of change at its end (its last stage).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Continuation {
    pub step_min: f64,
    /// d/dt of `[CRH, ACTH, cortisol, gut]` [pg/mL/min, pg/mL/min, µg/dL/min, mg/min].
    pub rate: Option<[f64; 4]>,
}

/// A patient with a dose model: what the simulator integrates.
#[derive(Debug, Clone)]
pub struct Plant<'a> {
    pub patient: &'a Patient,
    pub dose_model: DoseModel,
    pub options: SimOptions,
}

/// A plant driven by a constant release into its depot over one integration: what the solver
/// integrates, dG/dt = F·r − ka·G.
struct Driven<'p, 'a> {
    plant: &'p Plant<'a>,
    /// Release r into the depot [mg/min] (0 without a modified-release input).
    release_mg_per_min: f64,
    /// The patient with its binding equation derived once per integration.
    patient: Prepared<'a>,
    /// The start of the drive's day at the integration's start
    /// ([`crate::model::circadian::Circadian::day_start`]).
    day_start_min: f64,
}

impl Driven<'_, '_> {
    /// d/dt of `[CRH, ACTH, cortisol, gut]` at `t` [min].
    fn rate(&self, t: f64, y: &[f64; 4]) -> [f64; 4] {
        let plant = self.plant;
        let dose = &plant.patient.dose;
        let u = plant.dose_model.input_rate(dose, y[3]);
        let drive = plant.patient.circadian.value_from(self.day_start_min, t);
        let f = self.patient.rhs_at(&[y[0], y[1], y[2]], drive, u);
        let released = dose.F * self.release_mg_per_min;
        [f[0], f[1], f[2], released - dose.ka * y[3]]
    }
}

impl ODE<f64, [f64; 4]> for Driven<'_, '_> {
    fn diff(&self, t: f64, y: &[f64; 4], dydt: &mut [f64; 4]) {
        *dydt = self.rate(t, y);
    }

    fn jacobian(&self, t: f64, y: &[f64; 4], j: &mut Matrix<f64>) {
        let plant = self.plant;
        let x = [y[0], y[1], y[2]];
        let u = plant.dose_model.input_rate(&plant.patient.dose, y[3]);
        let jm = plant
            .patient
            .jacobian_at(&x, plant.patient.circadian.value(t), u);
        for r in 0..4 {
            for c in 0..4 {
                j[(r, c)] = if r < 3 && c < 3 { jm[r][c] } else { 0.0 };
            }
        }
        let ka = plant.patient.dose.ka;
        j[(3, 3)] = -ka;
        if plant.dose_model.has_gut() {
            j[(CORTISOL, 3)] =
                plant.patient.dose.kappa * ka * plant.patient.input_sensitivity(y[CORTISOL]);
        }
    }
}

impl<'a> Plant<'a> {
    /// A plant with default integration settings.
    pub fn new(patient: &'a Patient, dose_model: DoseModel) -> Self {
        Plant {
            patient,
            dose_model,
            options: SimOptions::default(),
        }
    }

    /// Apply a dose of `dose_mg` to the state (bolus: cortisol jumps, by the patient's kinetics;
    /// oral: gut fills).
    pub fn apply_dose(&self, s: &mut PlantState, dose_mg: f64) {
        if self.dose_model.has_gut() {
            s.gut_mg += self.dose_model.jump(&self.patient.dose, dose_mg).1;
        } else {
            s.x[CORTISOL] = self.patient.cortisol_after_bolus(s.x[CORTISOL], dose_mg);
        }
    }

    /// Integrate from `(t0_min, s0)` to `t1_min` without doses. Returns the states at
    /// `sample_times` (each in `[t0, t1]`, ascending) and the state at `t1`. Stops with
    /// [`HpaError::Cancelled`] when the current cancellation token ([`crate::cancel`]) is
    /// cancelled, before or during the integration.
    pub fn advance(
        &self,
        s0: PlantState,
        t0_min: f64,
        t1_min: f64,
        sample_times: &[f64],
    ) -> Result<(Vec<PlantState>, PlantState)> {
        self.advance_released(s0, t0_min, t1_min, sample_times, 0.0)
    }

    /// As [`Plant::advance`], with hydrocortisone released into the depot at the constant
    /// `release_mg_per_min` [mg/min] throughout (a modified-release formulation or a pump).
    pub fn advance_released(
        &self,
        s0: PlantState,
        t0_min: f64,
        t1_min: f64,
        sample_times: &[f64],
        release_mg_per_min: f64,
    ) -> Result<(Vec<PlantState>, PlantState)> {
        let mut states = States {
            times_min: sample_times,
            states: Vec::with_capacity(sample_times.len()),
        };
        let first = FirstStep::Estimated;
        let (end, _) =
            self.advance_into(s0, t0_min, t1_min, &mut states, release_mg_per_min, first)?;
        Ok((states.states, end))
    }

    /// As [`Plant::advance_released`], the integrator's first step chosen by `first`, and the
    /// states at the sample times written to `samples` as they are integrated (all of them, or
    /// an error); the state at the end, and what the next integration of the run can continue
    /// with.
    pub(crate) fn advance_into<S: Samples>(
        &self,
        s0: PlantState,
        t0_min: f64,
        t1_min: f64,
        samples: &mut S,
        release_mg_per_min: f64,
        first: FirstStep,
    ) -> Result<(PlantState, Option<Continuation>)> {
        crate::cancel::check()?;
        let n_samples = samples.times_min().len();
        if t1_min <= t0_min {
            check_sample_times(samples.times_min(), t0_min, t0_min)?;
            for _ in 0..n_samples {
                samples.push(s0);
            }
            return Ok((s0, None));
        }
        check_sample_times(samples.times_min(), t0_min, t1_min)?;
        let mut recorded = Recorded {
            samples,
            written: 0,
            finite: true,
            reached: (t0_min, packed(&s0)),
            full_step_min: 0.0,
            rate_end: None,
        };
        let (given, rate0) = match first {
            FirstStep::Estimated => (None, None),
            FirstStep::Length(h) => (Some(h), None),
            FirstStep::Continued { step_min, rate } => (Some(step_min), Some(rate)),
        };
        let given = given.filter(|h| h.is_finite() && *h > 0.0);
        // 0 asks the integrator to estimate the first step itself.
        let h0 = given.map_or(0.0, |h| h.min(t1_min - t0_min));
        let output = CheckedOutput {
            recorded: &mut recorded,
            steps: 0,
            t_end_min: t1_min,
        };
        let interrupted =
            self.integrate(output, s0, t0_min, t1_min, release_mg_per_min, h0, rate0)?;
        if interrupted {
            crate::cancel::check()?;
        }
        let Recorded {
            written,
            finite,
            reached: (t_reached, y_end),
            full_step_min,
            rate_end,
            ..
        } = recorded;
        if written != n_samples || (t_reached - t1_min).abs() > 1e-9 * t1_min.abs().max(1.0) {
            return Err(HpaError::numerical(
                "ODE integration",
                format!(
                    "expected {n_samples} output points on [{t0_min}, {t1_min}] min and its end, \
                     got {written} and the end at t = {t_reached} min",
                ),
            ));
        }
        let end = plant_state(&y_end);
        if !(finite && end.x.iter().all(|v| v.is_finite())) {
            return Err(non_finite(t0_min, t1_min));
        }
        let step_min = Some(full_step_min).filter(|h| *h > 0.0).or(given);
        let next = step_min.map(|step_min| Continuation {
            step_min,
            rate: rate_end,
        });
        Ok((end, next))
    }

    /// One run of the configured method over `[t0_min, t1_min]` from `s0`, first step `h0_min`
    /// (0: estimated), the rates of change at the start `rate0` when known; its output to
    /// `output`; true when the output ended it early.
    #[allow(clippy::too_many_arguments)]
    fn integrate<S: Samples>(
        &self,
        mut output: CheckedOutput<'_, '_, S>,
        s0: PlantState,
        t0_min: f64,
        t1_min: f64,
        release_mg_per_min: f64,
        h0_min: f64,
        rate0: Option<[f64; 4]>,
    ) -> Result<bool> {
        let y0 = packed(&s0);
        let o = self.options;
        let driven = Driven {
            plant: self,
            release_mg_per_min,
            patient: self.patient.prepared(),
            day_start_min: self.patient.circadian.day_start(t0_min),
        };
        let failed = |f: Failed| integration_error(f, t0_min, t1_min, &s0);
        let solution = match o.method {
            Method::Dopri5 => {
                let tol = dopri5::Tolerances {
                    rtol: o.rtol,
                    atol: o.atol,
                };
                let flow = |s: &dopri5::Accepted<4>| {
                    output.recorded.rate_end = Some(s.rate);
                    if output.record(s.t_prev, s.t, &s.y, |t| Some(s.at(t))) {
                        dopri5::Flow::Continue
                    } else {
                        dopri5::Flow::Stop
                    }
                };
                let rate = |t: f64, y: &[f64; 4]| driven.rate(t, y);
                let ended = dopri5::integrate(rate, t0_min, t1_min, y0, rate0, h0_min, tol, flow);
                return ended
                    .map(|e| e == dopri5::Ended::Stopped)
                    .map_err(|f| failed(f.into()));
            }
            Method::Dop853 => IVP::ode(&driven, t0_min, t1_min, y0)
                .solout(output)
                .method(
                    ExplicitRungeKutta::dop853()
                        .rtol(o.rtol)
                        .atol(o.atol)
                        .h0(h0_min),
                )
                .solve(),
            Method::Kvaerno745 => IVP::ode(&driven, t0_min, t1_min, y0)
                .solout(output)
                .method(
                    DiagonallyImplicitRungeKutta::kvaerno745()
                        .rtol(o.rtol)
                        .atol(o.atol)
                        .h0(h0_min),
                )
                .solve(),
        };
        let solution = solution.map_err(|e| failed((&e).into()))?;
        Ok(matches!(solution.status, Status::Interrupted))
    }
}

/// Sample times of an integration over `[t0_min, t1_min]`: ascending and inside it (the output
/// is written in order from the dense output, which holds only inside the interval).
fn check_sample_times(times: &[f64], t0_min: f64, t1_min: f64) -> Result<()> {
    // Ascending (NaN is not), so inside when the first and the last are.
    let inside = |t: Option<&f64>| t.is_none_or(|t| (t0_min..=t1_min).contains(t));
    if times.is_sorted() && inside(times.first()) && inside(times.last()) {
        return Ok(());
    }
    Err(HpaError::input(
        "sample times",
        format!(
            "{} times; expected ascending times within [{}, {}] min",
            times.len(),
            num(t0_min),
            num(t1_min)
        ),
    ))
}

/// The states of `plant` from `x0` at t = 0 at the instants `times_min` (any order, each in
/// `[0, ∞)`), under `doses`. A sample at the instant of a dose is taken **before** that dose (a
/// clinic's pre-dose sample; the closed loop measures the same way), unlike [`simulate`], whose
/// rows show the state after it. Integration stops at the last sample.
pub fn states_at(
    plant: &Plant,
    x0: PlantState,
    doses: &[DoseEvent],
    times_min: &[f64],
) -> Result<Vec<PlantState>> {
    let mut order: Vec<usize> = (0..times_min.len()).collect();
    order.sort_by(|&a, &b| times_min[a].total_cmp(&times_min[b]));
    let sorted: Vec<f64> = order.iter().map(|&i| times_min[i]).collect();
    let Some(&t_last) = sorted.last() else {
        return Ok(Vec::new());
    };
    if !(sorted[0] >= 0.0 && t_last.is_finite()) {
        return Err(HpaError::input(
            "sample times",
            format!("{} .. {t_last} min; expected finite times >= 0", sorted[0]),
        ));
    }
    let doses = validate_events(
        &doses
            .iter()
            .copied()
            .filter(|d| d.t_min <= t_last)
            .collect::<Vec<_>>(),
        t_last,
    )?;
    let mut out = vec![x0; sorted.len()];
    let (mut state, mut t) = (x0, 0.0);
    let (mut k, mut d) = (0usize, 0usize);
    loop {
        // Samples at this instant see the state before its doses.
        while k < sorted.len() && sorted[k] <= t {
            out[k] = state;
            k += 1;
        }
        while d < doses.len() && doses[d].t_min <= t {
            plant.apply_dose(&mut state, doses[d].dose_mg);
            d += 1;
        }
        if k == sorted.len() {
            break;
        }
        let t_next = doses
            .get(d)
            .map_or(t_last, |e| e.t_min.min(t_last))
            .min(t + DAY_MIN);
        let inside: Vec<f64> = sorted[k..]
            .iter()
            .copied()
            .take_while(|&s| s < t_next)
            .collect();
        let (states, end) = plant.advance(state, t, t_next, &inside)?;
        for s in states {
            out[k] = s;
            k += 1;
        }
        state = end;
        t = t_next;
    }
    let mut result = vec![x0; sorted.len()];
    for (slot, &i) in order.iter().enumerate() {
        result[i] = out[slot];
    }
    Ok(result)
}

/// The state left the finite numbers on `[t0_min, t1_min]`.
fn non_finite(t0_min: f64, t1_min: f64) -> HpaError {
    HpaError::numerical(
        "ODE integration",
        format!(
            "the state became non-finite between t = {} and {} min: a parameter is probably far \
             outside its physiological range — check the patient's parameter values",
            num(t0_min),
            num(t1_min)
        ),
    )
}

/// Why an integration failed, whichever integrator ran it.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Failed {
    /// No first step could be taken.
    Start,
    /// The step budget ran out near `t` [min].
    MaxSteps { t: f64 },
    /// The step size collapsed (or stiffness was detected) near `t` [min].
    StepSize { t: f64 },
    /// The state became non-finite.
    NonFinite,
    /// Anything else.
    Other,
}

impl From<dopri5::Failure> for Failed {
    fn from(f: dopri5::Failure) -> Self {
        match f {
            dopri5::Failure::MaxSteps { t } => Failed::MaxSteps { t },
            dopri5::Failure::StepCollapsed { t } => Failed::StepSize { t },
            dopri5::Failure::NonFinite { .. } => Failed::NonFinite,
            dopri5::Failure::NoFirstStep => Failed::Start,
        }
    }
}

impl<Y> From<&differential_equations::error::Error<f64, Y>> for Failed
where
    Y: differential_equations::traits::State<f64>,
{
    fn from(e: &differential_equations::error::Error<f64, Y>) -> Self {
        use differential_equations::error::Error as E;
        match e {
            E::BadInput { .. } => Failed::Start,
            E::MaxSteps { t, .. } => Failed::MaxSteps { t: *t },
            E::StepSize { t, .. } | E::Stiffness { t, .. } => Failed::StepSize { t: *t },
            _ => Failed::Other,
        }
    }
}

/// The integrator's failure in the patient's terms: where it failed, the likely cause and what to
/// change, instead of the solver's own advice (its options are not hpa's).
fn integration_error(e: Failed, t0_min: f64, t1_min: f64, s0: &PlantState) -> HpaError {
    if e == Failed::NonFinite {
        return non_finite(t0_min, t1_min);
    }
    let span = format!("between t = {} and {} min", num(t0_min), num(t1_min));
    let state = format!(
        "CRH {} pg/mL, ACTH {} pg/mL, cortisol {} µg/dL",
        num4(s0.x[0]),
        num4(s0.x[1]),
        num4(s0.x[2])
    );
    let detail = match e {
        Failed::Start => format!(
            "the rates of change are too large to take a first step {span} (state {state}); a \
             rate or gain parameter (k0, k1, k2, w1–w3, a0–a5, Nc, kappa, ka) is probably far \
             outside its physiological range — check the patient's parameter values"
        ),
        Failed::MaxSteps { t } => format!(
            "more than 10 000 steps {span} without reaching its end (stopped near t = {t:?} min): \
             the equations change too fast at these parameters; try the stiff method \
             (kvaerno745), or bring rate parameters closer to their presets"
        ),
        Failed::StepSize { t } => format!(
            "the step size collapsed near t = {t:?} min ({span}): the equations are stiff at \
             these parameters; try the stiff method (kvaerno745), or bring rate parameters \
             closer to their presets"
        ),
        Failed::NonFinite | Failed::Other => format!(
            "the integrator stopped {span} (state {state}); check the patient's parameter values"
        ),
    };
    HpaError::numerical("simulation", detail)
}

/// A sampled trajectory: one row per sample.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trajectory {
    /// Sample times [min from 00:00 of day 1].
    pub t_min: Vec<f64>,
    /// Hormones at each sample (after any dose at that instant).
    pub x: Vec<State>,
    /// Gut content at each sample [mg].
    pub gut_mg: Vec<f64>,
    /// Dose taken at the sample's instant [mg] (0 otherwise).
    pub dose_mg: Vec<f64>,
}

impl Trajectory {
    /// Cortisol at `t_min`, interpolated linearly between samples (the first or last sample
    /// outside them) [µg/dL].
    pub fn cortisol_at(&self, t_min: f64) -> f64 {
        let t = &self.t_min;
        let i = t.partition_point(|&s| s <= t_min);
        if i == 0 {
            return self.x[0][CORTISOL];
        }
        if i >= t.len() {
            return self.x[t.len() - 1][CORTISOL];
        }
        let (t0, t1) = (t[i - 1], t[i]);
        let w = if t1 > t0 {
            (t_min - t0) / (t1 - t0)
        } else {
            0.0
        };
        self.x[i - 1][CORTISOL] * (1.0 - w) + self.x[i][CORTISOL] * w
    }

    /// `f` (a reference, the circadian drive) at every sample time.
    pub fn sample(&self, f: impl Fn(f64) -> f64) -> Vec<f64> {
        self.t_min.iter().map(|&t| f(t)).collect()
    }

    /// C(t) of `patient` at every sample time (seed eq. 4): a function of time, not of the
    /// run, so it is computed where it is shown rather than at every integrated minute.
    pub fn circadian(&self, patient: &Patient) -> Vec<f64> {
        self.sample(|t| patient.circadian.value(t))
    }

    /// A trajectory with room for `samples` rows.
    pub fn with_capacity(samples: usize) -> Self {
        Trajectory {
            t_min: Vec::with_capacity(samples),
            x: Vec::with_capacity(samples),
            gut_mg: Vec::with_capacity(samples),
            dose_mg: Vec::with_capacity(samples),
        }
    }

    /// Keep the first `rows` samples.
    pub(crate) fn truncate(&mut self, rows: usize) {
        self.t_min.truncate(rows);
        self.x.truncate(rows);
        self.gut_mg.truncate(rows);
        self.dose_mg.truncate(rows);
    }

    /// Append the sample at `t_min`: state `s` and the dose taken then [mg].
    #[inline]
    pub fn push(&mut self, t_min: f64, s: PlantState, dose_mg: f64) {
        self.t_min.push(t_min);
        self.x.push(s.x);
        self.gut_mg.push(s.gut_mg);
        self.dose_mg.push(dose_mg);
    }
}

/// Largest number of samples a single simulation may produce (about 2 years at 1-minute steps).
pub const MAX_SAMPLES: usize = 1_100_000;

/// Sample times 0, M, 2M, … and the end `t_end_min` inclusive.
pub fn sample_grid(t_end_min: f64, sample_min: f64) -> Result<Vec<f64>> {
    if !(t_end_min.is_finite() && t_end_min > 0.0) {
        return Err(HpaError::input(
            "duration",
            format!("{t_end_min} min; expected a positive length"),
        ));
    }
    if !(sample_min.is_finite() && sample_min > 0.0) {
        return Err(HpaError::input(
            "sample interval",
            format!("{sample_min} min; expected a number > 0"),
        ));
    }
    // Count in f64 first: for a tiny interval the ratio is huge or infinite, and `as usize`
    // would saturate to usize::MAX (then n + 1 overflows and the grid cannot be allocated).
    let n_f = (t_end_min / sample_min - 1e-9).ceil();
    if n_f + 1.0 > MAX_SAMPLES as f64 {
        return Err(HpaError::input(
            "sample interval",
            format!(
                "{sample_min} min gives {:.0} samples over {t_end_min} min; at most {MAX_SAMPLES} are allowed",
                n_f + 1.0
            ),
        ));
    }
    let n = n_f as usize;
    let mut grid: Vec<f64> = (0..n).map(|i| i as f64 * sample_min).collect();
    grid.push(t_end_min);
    Ok(grid)
}

/// Simulate `plant` from `x0` at t = 0 to `t_end_min`, with `doses`, sampled every `sample_min`.
pub fn simulate(
    plant: &Plant,
    x0: PlantState,
    doses: &[DoseEvent],
    t_end_min: f64,
    sample_min: f64,
) -> Result<Trajectory> {
    let doses = validate_events(doses, t_end_min)?;
    simulate_input(plant, x0, &DepotInput::doses(doses), t_end_min, sample_min)
}

/// Simulate `plant` from `x0` at t = 0 to `t_end_min` under `input` (its jumps, and its
/// release blocks into the depot, each a stop of the integrator), sampled every `sample_min`.
/// The trajectory's dose column shows `input`'s intakes. Release blocks need a dose model with
/// a depot (`oral`).
pub fn simulate_input(
    plant: &Plant,
    x0: PlantState,
    input: &DepotInput,
    t_end_min: f64,
    sample_min: f64,
) -> Result<Trajectory> {
    let grid = sample_grid(t_end_min, sample_min)?;
    input.check(t_end_min, plant.dose_model)?;
    let mut out = Trajectory::with_capacity(grid.len());
    let mut state = x0;
    let mut t = 0.0;
    let mut next_sample = 0usize;
    let (mut next_jump, mut next_intake) = (0usize, 0usize);
    loop {
        // Take every dose at this instant (they add up), then record samples at this instant.
        while next_jump < input.jumps.len() && input.jumps[next_jump].t_min <= t {
            plant.apply_dose(&mut state, input.jumps[next_jump].dose_mg);
            next_jump += 1;
        }
        let mut dose_now = 0.0;
        while next_intake < input.intakes.len() && input.intakes[next_intake].t_min <= t {
            dose_now += input.intakes[next_intake].dose_mg;
            next_intake += 1;
        }
        while next_sample < grid.len() && grid[next_sample] <= t {
            let shown = if grid[next_sample] == t {
                dose_now
            } else {
                0.0
            };
            out.push(grid[next_sample], state, shown);
            next_sample += 1;
        }
        if next_sample == grid.len() {
            break;
        }
        // Up to the next dose or release breakpoint, the end, or one day on: the solver's step
        // budget is per integration, so long dose-free stretches go in day-long pieces.
        let t_next = input
            .next_breakpoint_after(t)
            .map_or(t_end_min, |b| b.min(t_end_min))
            .min(t + DAY_MIN);
        let inside = grid[next_sample..].partition_point(|&g| g < t_next);
        let release = input.release_at(t);
        let first = FirstStep::Estimated;
        let mut rows = Rows::new(&mut out, &grid[next_sample..next_sample + inside]);
        let (end, _) = plant.advance_into(state, t, t_next, &mut rows, release, first)?;
        next_sample += inside;
        state = end;
        t = t_next;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::patient::Preset;

    /// A treated state with hydrocortisone still in the gut.
    const START: PlantState = PlantState {
        x: [20.0, 30.0, 8.0],
        gut_mg: 5.0,
    };

    /// Samples at the start, inside, twice at one time and at the end come back at their times
    /// (against the same integration sampled by its end points alone); unordered samples or
    /// samples outside the interval are refused, naming what was expected.
    #[test]
    fn samples_are_the_states_at_their_times_and_bad_ones_are_refused() {
        let patient = Patient::preset(Preset::PrimaryHc);
        let plant = Plant::new(&patient, DoseModel::Oral);
        let s0 = START;
        let times = [100.0, 100.0, 130.0, 130.0, 175.5, 220.0];
        let (states, end) = plant.advance(s0, 100.0, 220.0, &times).unwrap();
        assert_eq!(states.len(), times.len());
        assert_eq!((states[0], states[1]), (s0, s0));
        assert_eq!(states[2], states[3]);
        assert_eq!(states[5], end);
        for (i, &t) in times.iter().enumerate().skip(1) {
            // Integrated to t alone, then on to the end: the dense output's sample agrees.
            let (_, at) = plant.advance(s0, 100.0, t, &[]).unwrap();
            for k in 0..3 {
                let rel = (states[i].x[k] - at.x[k]).abs() / at.x[k].abs();
                assert!(
                    rel < 1e-8,
                    "t {t}, state {k}: {} vs {}",
                    states[i].x[k],
                    at.x[k]
                );
            }
        }
        for bad in [&[130.0, 120.0][..], &[99.0], &[221.0], &[f64::NAN]] {
            let e = plant
                .advance(s0, 100.0, 220.0, bad)
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("sample times") && e.contains("ascending"),
                "{bad:?}: {e}"
            );
        }
    }

    /// The next piece starts from the last full step; an interval shorter than any step hands
    /// on the step it was given, and a length that is not a step is estimated instead.
    #[test]
    fn the_last_full_step_is_handed_on_and_a_short_interval_keeps_the_one_given() {
        let patient = Patient::preset(Preset::PrimaryHc);
        let plant = Plant::new(&patient, DoseModel::Oral);
        let s0 = START;
        let run = |t1: f64, first: FirstStep| {
            let mut none = States {
                times_min: &[],
                states: Vec::new(),
            };
            plant
                .advance_into(s0, 0.0, t1, &mut none, 0.0, first)
                .unwrap()
        };
        let long = run(600.0, FirstStep::Estimated).1.unwrap().step_min;
        assert!(long > 0.0 && long < 600.0, "{long}");
        // From the handed-on step the same interval ends where the estimated start ended.
        let again = run(600.0, FirstStep::Length(long));
        let fresh = run(600.0, FirstStep::Estimated);
        for k in 0..3 {
            let rel = (again.0.x[k] - fresh.0.x[k]).abs() / fresh.0.x[k];
            assert!(rel < 1e-8, "state {k}: {rel:e}");
        }
        let short = run(1e-3, FirstStep::Length(long));
        assert_eq!(short.1.map(|c| c.step_min), Some(long));
        for bad in [f64::NAN, 0.0, -5.0, f64::INFINITY] {
            let r = run(60.0, FirstStep::Length(bad));
            let step = r.1.map(|c| c.step_min);
            assert!(step.is_some_and(|h| h.is_finite() && h > 0.0), "{bad}");
        }
    }

    /// The rates handed on are the right-hand side at the end, bit for bit, and a piece that
    /// starts with them ends exactly where one that evaluates them itself does.
    #[test]
    fn a_piece_continued_with_the_rates_handed_on_is_the_same_piece() {
        let patient = Patient::preset(Preset::PrimaryHc);
        let plant = Plant::new(&patient, DoseModel::Oral);
        let minutes: Vec<f64> = (61..120).map(f64::from).collect();
        let run = |s0: PlantState, t0: f64, t1: f64, times: &[f64], first: FirstStep| {
            let mut states = States {
                times_min: times,
                states: Vec::new(),
            };
            let (end, next) = plant
                .advance_into(s0, t0, t1, &mut states, 0.0, first)
                .unwrap();
            (end, next.unwrap(), states.states)
        };
        let (mid, c, _) = run(START, 0.0, 60.0, &[], FirstStep::Estimated);
        let driven = Driven {
            plant: &plant,
            release_mg_per_min: 0.0,
            patient: patient.prepared(),
            day_start_min: patient.circadian.day_start(60.0),
        };
        let rate = c.rate.expect("Dopri5 hands on its last stage");
        assert_eq!(
            rate.map(f64::to_bits),
            driven.rate(60.0, &packed(&mid)).map(f64::to_bits)
        );
        let length = run(mid, 60.0, 120.0, &minutes, FirstStep::Length(c.step_min));
        let continued = run(
            mid,
            60.0,
            120.0,
            &minutes,
            FirstStep::Continued {
                step_min: c.step_min,
                rate,
            },
        );
        assert_eq!(continued, length);
        assert_eq!(continued.2.len(), minutes.len());
    }
}
