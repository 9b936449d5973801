//! Dormand–Prince 5(4), the method of ode45, as Hairer's DOPRI5 code takes it (Hairer, Nørsett
//! & Wanner, *Solving Ordinary Differential Equations I*, 2nd ed., §II.4–II.6): seven stages,
//! the last at the step's end and reused as the next step's first (FSAL: six right-hand sides a
//! step), the embedded 4th-order error estimate, the 4th-order dense output of Dormand and
//! Prince (`contd5`), Hairer's initial step (`hinit`) and his step-size control with β = 0
//! (h_new = h·0.9·err^(−1/5), within 0.2–10 times h; his PI variant, β = 0.04, took 7 % more
//! steps on the trial's patients, whose steps sit near the stability limit that CRH's decay,
//! 0.127/min, sets at about 25 min).
//!
//! The simulator's default method. It is written here rather than taken from
//! differential-equations 0.7.0, whose Dop853 and Kvaerno745 the simulator still uses, because
//! that crate's Dormand–Prince evaluates the right-hand side at the step's end a second time
//! (seven a step, not six: as many accepted steps cost 14 % more evaluations on the trial's
//! patients) and estimates the first step with one evaluation more, and a trial integrates
//! every hour. Checked against exact solutions (tests below) and against that crate's Dop853
//! at rtol 1e-13 over six days of every preset (`tests/simulation.rs`).

/// Largest number of step attempts (accepted or rejected) in one integration.
pub(crate) const MAX_STEPS: u32 = 10_000;

// The Butcher tableau (c, a), the 5th-order weights (a7j), the error weights e = b − b̂ and the
// dense-output weights d of Hairer's DOPRI5.
const C2: f64 = 0.2;
const C3: f64 = 0.3;
const C4: f64 = 0.8;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 0.2;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

// Step-size control: safety factor and the bounds 0.2 ≤ h_new/h ≤ 10.
const SAFE: f64 = 0.9;
const GROW_MAX: f64 = 10.0;
const SHRINK_MAX: f64 = 0.2;

/// Tolerances of the error per step: component i is held to `atol + rtol·|y_i|`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Tolerances {
    pub rtol: f64,
    pub atol: f64,
}

/// An accepted step from `t_prev` to `t` ending at `y`, with its dense output and f(t, y) (the
/// step's last stage); at the start of an integration, the start itself (`t_prev == t`, no
/// dense output needed).
#[derive(Debug, Clone)]
pub(crate) struct Accepted<const N: usize> {
    pub t_prev: f64,
    pub t: f64,
    pub y: [f64; N],
    pub rate: [f64; N],
    h: f64,
    cont: [[f64; N]; 5],
}

impl<const N: usize> Accepted<N> {
    /// The dense output at `t` in `[t_prev, t]` (4th order; exact at both ends to rounding).
    #[inline]
    pub fn at(&self, t: f64) -> [f64; N] {
        if self.h == 0.0 {
            return self.y;
        }
        let s = (t - self.t_prev) / self.h;
        let s1 = 1.0 - s;
        let c = &self.cont;
        std::array::from_fn(|i| {
            c[0][i] + s * (c[1][i] + s1 * (c[2][i] + s * (c[3][i] + s1 * c[4][i])))
        })
    }
}

/// What the observer asks after a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Flow {
    Continue,
    Stop,
}

/// How an integration ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Ended {
    /// At the interval's end.
    Reached,
    /// Where the observer asked to stop.
    Stopped,
}

/// Why an integration failed, and near which time [min].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Failure {
    /// [`MAX_STEPS`] step attempts without reaching the end.
    MaxSteps { t: f64 },
    /// The step fell below the resolution of time.
    StepCollapsed { t: f64 },
    /// A stage or the error estimate was not finite.
    NonFinite { t: f64 },
    /// The rates at the start are too large for a first step (its estimate is not positive).
    NoFirstStep,
}

/// Integrate y′ = f(t, y) from `(t0, y0)` to `t1 > t0`, first step `h0` (0 or not finite:
/// estimated), steps held to `tol`; `f0` is f(t0, y0) when the caller has it (the last stage
/// of the integration that ended there), else it is evaluated. `observe` sees the start, then
/// every accepted step in order, and may stop the integration.
#[allow(clippy::too_many_arguments)]
pub(crate) fn integrate<const N: usize>(
    f: impl Fn(f64, &[f64; N]) -> [f64; N],
    t0: f64,
    t1: f64,
    y0: [f64; N],
    f0: Option<[f64; N]>,
    h0: f64,
    tol: Tolerances,
    mut observe: impl FnMut(&Accepted<N>) -> Flow,
) -> Result<Ended, Failure> {
    debug_assert!(t1 > t0, "an interval [{t0}, {t1}] that is not ascending");
    let mut k1 = f0.unwrap_or_else(|| f(t0, &y0));
    let mut step = Accepted {
        t_prev: t0,
        t: t0,
        y: y0,
        rate: k1,
        h: 0.0,
        cont: [[0.0; N]; 5],
    };
    if observe(&step) == Flow::Stop {
        return Ok(Ended::Stopped);
    }
    let span = t1 - t0;
    let mut h = if h0.is_finite() && h0 > 0.0 {
        h0.min(span)
    } else {
        initial_step(&f, t0, &y0, &k1, span, tol)
    };
    if h.is_nan() || h <= 0.0 {
        return Err(Failure::NoFirstStep);
    }
    let mut rejected = false;
    for _ in 0..MAX_STEPS {
        let t = step.t;
        // Stretch the last step by up to 1 % rather than leave a sliver (Hairer's rule). The
        // last step is taken however short (an interval of a few ulps of t); another step below
        // the resolution of t means the step size collapsed.
        let last = t + 1.01 * h >= t1;
        if last {
            h = t1 - t;
        } else if 0.1 * h <= t.abs() * f64::EPSILON {
            return Err(Failure::StepCollapsed { t });
        }
        let (y1, k, err) = attempt(&f, t, &step.y, &k1, h, tol);
        if !err.is_finite() {
            return Err(Failure::NonFinite { t });
        }
        // h_new/h = 0.9·err^(−1/5), within [0.2, 10]; no growth right after a rejection.
        let fac = (err.powf(0.2) / SAFE).clamp(1.0 / GROW_MAX, 1.0 / SHRINK_MAX);
        if err <= 1.0 {
            let h_new = if rejected { h.min(h / fac) } else { h / fac };
            rejected = false;
            step.cont = dense(&step.y, &y1, &k, h);
            step.t_prev = t;
            step.t = if last { t1 } else { t + h };
            step.y = y1;
            step.h = h;
            k1 = k[6];
            step.rate = k1;
            if observe(&step) == Flow::Stop {
                return Ok(Ended::Stopped);
            }
            if last {
                return Ok(Ended::Reached);
            }
            h = h_new;
        } else {
            h /= fac;
            rejected = true;
        }
    }
    Err(Failure::MaxSteps { t: step.t })
}

/// One step of length `h` from `(t, y)` with `k1 = f(t, y)`: the new state, the seven stages
/// (the last is f at the new state) and the error norm (≤ 1 accepts).
fn attempt<const N: usize>(
    f: &impl Fn(f64, &[f64; N]) -> [f64; N],
    t: f64,
    y: &[f64; N],
    k1: &[f64; N],
    h: f64,
    tol: Tolerances,
) -> ([f64; N], [[f64; N]; 7], f64) {
    // y + h·Σ a_j·k_j, component by component.
    macro_rules! stage {
        ($a0:expr, $k0:expr $(; $a:expr, $k:expr)*) => {
            std::array::from_fn(|i| y[i] + h * ($a0 * $k0[i] $(+ $a * $k[i])*))
        };
    }
    let k2 = f(t + C2 * h, &stage!(A21, k1));
    let k3 = f(t + C3 * h, &stage!(A31, k1; A32, k2));
    let k4 = f(t + C4 * h, &stage!(A41, k1; A42, k2; A43, k3));
    let k5 = f(t + C5 * h, &stage!(A51, k1; A52, k2; A53, k3; A54, k4));
    let k6 = f(t + h, &stage!(A61, k1; A62, k2; A63, k3; A64, k4; A65, k5));
    let y1: [f64; N] = stage!(A71, k1; A73, k3; A74, k4; A75, k5; A76, k6);
    let k7 = f(t + h, &y1);
    let mut sum = 0.0;
    for i in 0..N {
        let e = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
        let scale = tol.atol + tol.rtol * y[i].abs().max(y1[i].abs());
        sum += (e / scale) * (e / scale);
    }
    let err = (sum / N as f64).sqrt();
    (y1, [*k1, k2, k3, k4, k5, k6, k7], err)
}

/// The dense output's coefficients of a step from `y0` to `y1` of length `h` (`contd5`).
fn dense<const N: usize>(y0: &[f64; N], y1: &[f64; N], k: &[[f64; N]; 7], h: f64) -> [[f64; N]; 5] {
    let mut c = [[0.0; N]; 5];
    for i in 0..N {
        let ydiff = y1[i] - y0[i];
        let bspl = h * k[0][i] - ydiff;
        c[0][i] = y0[i];
        c[1][i] = ydiff;
        c[2][i] = bspl;
        c[3][i] = ydiff - h * k[6][i] - bspl;
        c[4][i] = h
            * (D1 * k[0][i]
                + D3 * k[2][i]
                + D4 * k[3][i]
                + D5 * k[4][i]
                + D6 * k[5][i]
                + D7 * k[6][i]);
    }
    c
}

/// Hairer's initial step for a method of order 5: one explicit Euler step to estimate the
/// second derivative, then the step whose error term would be 0.01, at most 100 times the
/// first guess and the interval `span` (one right-hand side besides `f0 = f(t0, y0)`).
fn initial_step<const N: usize>(
    f: &impl Fn(f64, &[f64; N]) -> [f64; N],
    t0: f64,
    y0: &[f64; N],
    f0: &[f64; N],
    span: f64,
    tol: Tolerances,
) -> f64 {
    let scale: [f64; N] = std::array::from_fn(|i| tol.atol + tol.rtol * y0[i].abs());
    let norm2 = |v: &dyn Fn(usize) -> f64| (0..N).map(|i| (v(i) / scale[i]).powi(2)).sum::<f64>();
    let (dnf, dny) = (norm2(&|i| f0[i]), norm2(&|i| y0[i]));
    let guess = if dnf <= 1e-10 || dny <= 1e-10 {
        1e-6
    } else {
        0.01 * (dny / dnf).sqrt()
    }
    .min(span);
    let y1: [f64; N] = std::array::from_fn(|i| y0[i] + guess * f0[i]);
    let f1 = f(t0 + guess, &y1);
    let der2 = norm2(&|i| f1[i] - f0[i]).sqrt() / guess;
    let der12 = dnf.sqrt().max(der2);
    let h1 = if der12 <= 1e-15 {
        (guess * 1e-3).max(1e-6)
    } else {
        (0.01 / der12).powf(0.2)
    };
    (100.0 * guess).min(h1).min(span)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;

    const TIGHT: Tolerances = Tolerances {
        rtol: 1e-10,
        atol: 1e-12,
    };

    /// Integrates and keeps every accepted step.
    fn steps<const N: usize>(
        f: impl Fn(f64, &[f64; N]) -> [f64; N],
        t1: f64,
        y0: [f64; N],
        tol: Tolerances,
    ) -> Vec<Accepted<N>> {
        let mut out = Vec::new();
        let ended = integrate(f, 0.0, t1, y0, None, 0.0, tol, |s| {
            out.push(s.clone());
            Flow::Continue
        });
        assert_eq!(ended, Ok(Ended::Reached));
        out
    }

    /// A damped oscillator with a decay, y = (e^{-t/10} cos t, e^{-t/10} sin t, e^{-2t}).
    fn oscillator(_t: f64, y: &[f64; 3]) -> [f64; 3] {
        [-0.1 * y[0] - y[1], y[0] - 0.1 * y[1], -2.0 * y[2]]
    }
    fn exact(t: f64) -> [f64; 3] {
        let d = (-0.1 * t).exp();
        [d * t.cos(), d * t.sin(), (-2.0 * t).exp()]
    }

    #[test]
    fn the_end_and_the_dense_output_match_the_exact_solution() {
        let s = steps(oscillator, 20.0, [1.0, 0.0, 1.0], TIGHT);
        let last = s.last().unwrap();
        assert_eq!(last.t, 20.0, "the last step ends exactly at the end");
        for st in s.iter().skip(1) {
            for j in 0..=4 {
                let t = st.t_prev + (st.t - st.t_prev) * f64::from(j) / 4.0;
                let (got, want) = (st.at(t), exact(t));
                for i in 0..3 {
                    // A 4th-order interpolant of a 5th-order solution at rtol 1e-10.
                    assert!(
                        (got[i] - want[i]).abs() < 2e-8,
                        "t {t} i {i}: {got:?} {want:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_time_dependent_equation_is_integrated_at_its_stage_times() {
        // y1' = cos t, y2' = −2t·y2: y = (sin t, e^{−t²}); a wrong node c_i shows here.
        let f = |t: f64, y: &[f64; 2]| [t.cos(), -2.0 * t * y[1]];
        let s = steps(f, 3.0, [0.0, 1.0], TIGHT);
        for st in &s {
            let want = [st.t.sin(), (-st.t * st.t).exp()];
            for i in 0..2 {
                assert!((st.y[i] - want[i]).abs() < 1e-9, "t {} i {i}", st.t);
            }
        }
    }

    #[test]
    fn an_interval_of_a_few_ulps_is_taken_in_one_step() {
        for (t0, span) in [(480.0, 1e-13), (1e5, 1e-10), (0.0, 1e-300)] {
            let mut last = None;
            let ended = integrate(
                oscillator,
                t0,
                t0 + span,
                [1.0, 0.0, 1.0],
                None,
                0.0,
                TIGHT,
                |s| {
                    last = Some((s.t, s.y));
                    Flow::Continue
                },
            );
            assert_eq!(ended, Ok(Ended::Reached), "{t0} + {span}");
            let (t, y) = last.unwrap();
            assert_eq!(t, t0 + span);
            assert!((y[0] - 1.0).abs() < 1e-9, "{y:?}");
        }
    }

    #[test]
    fn the_global_error_follows_the_tolerance() {
        // At each tolerance the error at the end is within a small multiple of it, and it falls
        // with the tolerance (a method of the wrong order or a wrong tableau does not).
        let mut errs = Vec::new();
        for rtol in [1e-4, 1e-6, 1e-8, 1e-10] {
            let tol = Tolerances {
                rtol,
                atol: rtol * 1e-3,
            };
            let end = steps(oscillator, 10.0, [1.0, 0.0, 1.0], tol)
                .last()
                .unwrap()
                .y;
            let want = exact(10.0);
            let err = (0..2).map(|i| (end[i] - want[i]).abs()).fold(0.0, f64::max);
            assert!(err < 50.0 * rtol, "rtol {rtol}: error {err}");
            errs.push(err);
        }
        assert!(errs.windows(2).all(|w| w[1] < w[0] / 10.0), "{errs:?}");
    }

    #[test]
    fn one_step_is_fifth_order_and_its_interpolant_fourth() {
        // y' = y on one step of length h (a huge tolerance accepts it): the end's error falls as
        // h^6 and the midpoint's as h^5.
        let one = |h: f64| {
            let mut got = None;
            let loose = Tolerances {
                rtol: 1e9,
                atol: 1e9,
            };
            integrate(
                |_, y: &[f64; 1]| *y,
                0.0,
                h,
                [1.0],
                None,
                h,
                loose,
                |s| {
                    if s.t > 0.0 {
                        got = Some(s.clone());
                    }
                    Flow::Continue
                },
            )
            .unwrap();
            let s = got.unwrap();
            (
                (s.y[0] - h.exp()).abs(),
                (s.at(h / 2.0)[0] - (h / 2.0).exp()).abs(),
            )
        };
        let (end1, mid1) = one(0.2);
        let (end2, mid2) = one(0.1);
        let order = |a: f64, b: f64| (a / b).log2();
        assert!(
            (order(end1, end2) - 6.0).abs() < 0.3,
            "{}",
            order(end1, end2)
        );
        assert!(
            (order(mid1, mid2) - 5.0).abs() < 0.3,
            "{}",
            order(mid1, mid2)
        );
    }

    #[test]
    fn an_accepted_step_costs_six_right_hand_sides() {
        let calls = Cell::new(0u32);
        let (mut accepted, mut rejected_free) = (0u32, true);
        let f = |t: f64, y: &[f64; 3]| {
            calls.set(calls.get() + 1);
            oscillator(t, y)
        };
        integrate(f, 0.0, 20.0, [1.0, 0.0, 1.0], None, 0.0, TIGHT, |s| {
            accepted += u32::from(s.t > s.t_prev);
            Flow::Continue
        })
        .unwrap();
        // f0, one for the first step's estimate, then six a step (rejected ones too).
        let extra = calls.get() - 2 - 6 * accepted;
        rejected_free &= extra.is_multiple_of(6);
        assert!(rejected_free, "{} calls, {accepted} steps", calls.get());
        assert!(
            extra <= 6 * accepted / 10,
            "{} rejected of {accepted}",
            extra / 6
        );
    }

    #[test]
    fn given_rates_at_the_start_save_one_evaluation_and_change_nothing() {
        let calls = Cell::new(0u32);
        let f = |t: f64, y: &[f64; 3]| {
            calls.set(calls.get() + 1);
            oscillator(t, y)
        };
        let run = |f0: Option<[f64; 3]>| {
            calls.set(0);
            let mut seen = Vec::new();
            let ended = integrate(f, 0.0, 20.0, [1.0, 0.0, 1.0], f0, 0.5, TIGHT, |s| {
                seen.push((s.t, s.y, s.rate));
                Flow::Continue
            });
            assert_eq!(ended, Ok(Ended::Reached));
            (seen, calls.get())
        };
        let (own, own_calls) = run(None);
        let (given, given_calls) = run(Some(oscillator(0.0, &[1.0, 0.0, 1.0])));
        assert_eq!(given, own);
        assert_eq!(given_calls + 1, own_calls);
        // Each step's rates are f at its end.
        for (t, y, rate) in &own {
            assert_eq!(*rate, oscillator(*t, y));
        }
    }

    #[test]
    fn a_given_first_step_is_taken_and_the_observer_can_stop() {
        let mut seen = Vec::new();
        let tol = Tolerances {
            rtol: 1e-3,
            atol: 1e-6,
        };
        let ended = integrate(
            oscillator,
            0.0,
            20.0,
            [1.0, 0.0, 1.0],
            None,
            0.25,
            tol,
            |s| {
                seen.push((s.t_prev, s.t));
                if seen.len() == 3 {
                    Flow::Stop
                } else {
                    Flow::Continue
                }
            },
        );
        assert_eq!(ended, Ok(Ended::Stopped));
        assert_eq!(seen[0], (0.0, 0.0), "the start is shown first");
        assert_eq!(seen[1], (0.0, 0.25));
        assert_eq!(seen.len(), 3);
    }

    #[test]
    fn failures_are_named() {
        let nan = integrate(
            |t, y: &[f64; 1]| if t > 1.0 { [f64::NAN] } else { [-y[0]] },
            0.0,
            5.0,
            [1.0],
            None,
            0.0,
            TIGHT,
            |_| Flow::Continue,
        );
        assert!(matches!(nan, Err(Failure::NonFinite { t }) if t > 0.5 && t <= 1.0));
        let huge = integrate(
            |_, y: &[f64; 1]| [1e300 * y[0]],
            0.0,
            1.0,
            [1e10],
            None,
            0.0,
            TIGHT,
            |_| Flow::Continue,
        );
        assert_eq!(huge, Err(Failure::NoFirstStep));
        // A very stiff decay: the explicit method's step is held near 3.3e-6 by stability.
        let stiff = integrate(
            |_, y: &[f64; 1]| [-1e6 * (y[0] - 1.0)],
            0.0,
            1.0,
            [0.0],
            None,
            0.0,
            TIGHT,
            |_| Flow::Continue,
        );
        assert!(matches!(stiff, Err(Failure::MaxSteps { t }) if t > 0.0 && t < 0.1));
        // A blow-up in finite time (y' = y², y(0) = 1, at t = 1): the step collapses or the
        // state overflows before the end.
        let blow = integrate(
            |_, y: &[f64; 1]| [y[0] * y[0]],
            0.0,
            2.0,
            [1.0],
            None,
            0.0,
            TIGHT,
            |_| Flow::Continue,
        );
        assert!(
            matches!(blow, Err(Failure::StepCollapsed { t } | Failure::NonFinite { t } | Failure::MaxSteps { t }) if (0.99..=1.0).contains(&t)),
            "{blow:?}"
        );
    }
}
