//! Formulations of hydrocortisone and the subcutaneous pump, as inputs to the absorption depot.
//!
//! Every formulation releases hydrocortisone into one depot G [mg] that the plant already
//! carries (the `oral` dose model: dG/dt = F·r(t) − ka·G, u = kappa·ka·G). An intake of D mg
//! releases a share `immediate_fraction` of D at once and the rest at a constant rate over
//! `[t + lag, t + lag + duration)` (zero-order release); a pump releases its programmed rate.
//! The release r(t) is a known, piecewise-constant input ([`DepotInput`]); the integrator stops
//! at each of its breakpoints ([`crate::plant::simulate::simulate_input`]), so there is one
//! implementation of the plant's equations for every formulation.
//!
//! Oral formulations release into the gut and keep the patient's own ka and F; the pump
//! releases into a subcutaneous depot with its own absorption ([`subcutaneous`]). The constants
//! are fitted to published single-dose profiles by `examples/fit_formulations.rs`; the numbers
//! and their sources are in docs/formulations.md.

use crate::dosing::{DoseEvent, DoseModel, Regimen, check_dose_mg, format_clock, validate_events};
use crate::error::{HpaError, Result, num};
use crate::kinetics::NMOL_L_PER_UG_DL;
use crate::model::CORTISOL;
use crate::model::circadian::DAY_MIN;
use crate::patient::{DoseParams, Patient};
use crate::plant::simulate::Trajectory;

/// How one intake of a formulation is released into the depot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReleaseProfile {
    /// Share of the dose released at intake [-].
    pub immediate_fraction: f64,
    /// Delay from intake to the start of the slow release [min].
    pub lag_min: f64,
    /// Length of the zero-order slow release [min] (0 when the whole dose is immediate).
    pub duration_min: f64,
}

/// Plenadren (dual release): an immediate-release coat and an extended-release core released
/// at a constant rate from intake; fitted to Johannsson et al. 2009 (20 mg: peak 431 nmol/L,
/// above 200 nmol/L for about 6 h, below 50 nmol/L at 18–24 h) on the `primary-hc` patient.
pub const PLENADREN: ReleaseProfile = ReleaseProfile {
    immediate_fraction: 0.75,
    lag_min: 0.0,
    duration_min: 960.0,
};

/// Efmody (delayed and sustained release): nothing at intake, then a constant release after a
/// lag; fitted to Whitaker et al. 2014 (20 mg at 23:00: the rise between 02:00 and 04:00,
/// Debono 2009, and the peak about 8 h after the dose) on the `primary-hc` patient.
pub const EFMODY: ReleaseProfile = ReleaseProfile {
    immediate_fraction: 0.0,
    lag_min: 210.0,
    duration_min: 260.0,
};

/// Absorption from the subcutaneous depot of the pump.
pub mod subcutaneous {
    /// Absorption rate from the subcutaneous depot [1/min]: fitted so that a 100 mg s.c. bolus
    /// peaks at 91 min on the `primary-hc` patient (published 91 ± 34 min, Cmax 97 ± 28 µg/dL;
    /// docs/formulations.md).
    pub const KA_PER_MIN: f64 = 0.0183;
    /// Bioavailability of s.c. hydrocortisone [-]: 1, the most there can be; the model's 100 mg
    /// bolus then peaks at 66 µg/dL, 1.1 SD below the published 97 µg/dL.
    pub const F: f64 = 1.0;
}

/// Whole-tablet (capsule) strengths, the pump's rate resolution and limits.
pub mod strengths {
    /// Immediate-release tablets [mg] (scored: halves of 2.5, 5 and 10 mg).
    pub const IR_MG: [f64; 3] = [5.0, 10.0, 20.0];
    /// Plenadren tablets [mg] (not to be split: the core is the modified release).
    pub const PLENADREN_MG: [f64; 2] = [5.0, 20.0];
    /// Efmody capsules [mg].
    pub const EFMODY_MG: [f64; 3] = [5.0, 10.0, 20.0];
    /// Pump rate resolution [mg/h]: the step the programs are set in (an assumption, not a
    /// device's specification; docs/formulations.md).
    pub const PUMP_RATE_STEP_MG_PER_H: f64 = 0.1;
    /// Highest block rate taken as a replacement program [mg/h]: 5 mg/h for a day is 120 mg,
    /// four times the 30 mg/day most replacement stays under and above the stress dose of
    /// 100 mg/day; above it the rate is an input error.
    pub const PUMP_MAX_RATE_MG_PER_H: f64 = 5.0;
}

/// A way of giving hydrocortisone.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Formulation {
    /// Immediate-release tablets (the `oral` dose model).
    Ir,
    /// Plenadren dual-release tablets ([`PLENADREN`]).
    Plenadren,
    /// Efmody delayed- and sustained-release capsules ([`EFMODY`]).
    Efmody,
    /// Continuous subcutaneous infusion by pump, with boluses ([`PumpProgram`]).
    Pump,
}

impl std::str::FromStr for Formulation {
    type Err = HpaError;
    fn from_str(s: &str) -> Result<Self> {
        Formulation::ALL
            .into_iter()
            .find(|f| f.name() == s.trim())
            .ok_or_else(|| {
                HpaError::input(
                    "formulation",
                    format!("`{s}`; expected ir, plenadren, efmody or pump"),
                )
            })
    }
}

impl Formulation {
    /// Every formulation.
    pub const ALL: [Formulation; 4] = [
        Formulation::Ir,
        Formulation::Plenadren,
        Formulation::Efmody,
        Formulation::Pump,
    ];

    /// The name used in inputs and outputs.
    pub fn name(self) -> &'static str {
        match self {
            Formulation::Ir => "ir",
            Formulation::Plenadren => "plenadren",
            Formulation::Efmody => "efmody",
            Formulation::Pump => "pump",
        }
    }

    /// How an intake is released (the pump's boluses are released at once).
    pub fn release(self) -> ReleaseProfile {
        match self {
            Formulation::Ir | Formulation::Pump => ReleaseProfile {
                immediate_fraction: 1.0,
                lag_min: 0.0,
                duration_min: 0.0,
            },
            Formulation::Plenadren => PLENADREN,
            Formulation::Efmody => EFMODY,
        }
    }

    /// The depot's absorption: the patient's oral `ka` and `F` for tablets and capsules, the
    /// subcutaneous ones for the pump; kappa stays the patient's.
    pub fn depot(self, oral: &DoseParams) -> DoseParams {
        match self {
            Formulation::Pump => DoseParams {
                kappa: oral.kappa,
                ka: subcutaneous::KA_PER_MIN,
                F: subcutaneous::F,
            },
            _ => oral.clone(),
        }
    }

    /// `patient` with this formulation's depot absorption ([`Formulation::depot`]).
    pub fn on_depot(self, patient: &Patient) -> Patient {
        let mut p = patient.clone();
        p.dose = self.depot(&patient.dose);
        p
    }

    /// Whole-unit strengths [mg] (none for the pump, which is programmed by rate).
    pub fn strengths_mg(self) -> &'static [f64] {
        match self {
            Formulation::Ir => &strengths::IR_MG,
            Formulation::Plenadren => &strengths::PLENADREN_MG,
            Formulation::Efmody => &strengths::EFMODY_MG,
            Formulation::Pump => &[],
        }
    }

    /// Whether `dose_mg` is made of whole units of this form (a multiple of its dose step).
    pub fn is_whole_units(self, dose_mg: f64) -> bool {
        let n = dose_mg / self.dose_step_mg();
        (n - n.round()).abs() <= 1e-9
    }

    /// Smallest step of a dose made of whole units [mg]: 2.5 (halved IR tablets), 5 (Plenadren,
    /// Efmody); for the pump its bolus step, 0.5 mg.
    pub fn dose_step_mg(self) -> f64 {
        match self {
            Formulation::Ir => 2.5,
            Formulation::Plenadren | Formulation::Efmody => 5.0,
            Formulation::Pump => 0.5,
        }
    }

    /// The usual clock times of intake [min after midnight]: IR 07:00, 12:00, 16:00
    /// (Bornstein et al. 2016: on waking, early afternoon, late afternoon); Plenadren on waking
    /// (07:00); Efmody at bedtime and on waking (23:00, 07:00); the pump none (its blocks).
    pub fn usual_times_min(self) -> &'static [f64] {
        match self {
            Formulation::Ir => &[420.0, 720.0, 960.0],
            Formulation::Plenadren => &[420.0],
            Formulation::Efmody => &[420.0, 1380.0],
            Formulation::Pump => &[],
        }
    }

    /// The depot input of `intakes` of this formulation (the pump's boluses included).
    pub fn depot_input(self, intakes: &[DoseEvent]) -> DepotInput {
        self.release().depot_input(intakes)
    }
}

impl ReleaseProfile {
    /// The depot input of `intakes` released by this profile.
    pub fn depot_input(&self, intakes: &[DoseEvent]) -> DepotInput {
        let mut input = DepotInput::default();
        for e in intakes {
            input.intakes.push(*e);
            let now_mg = self.immediate_fraction * e.dose_mg;
            input.jumps.push(DoseEvent {
                t_min: e.t_min,
                dose_mg: now_mg,
            });
            let slow_mg = e.dose_mg - now_mg;
            if slow_mg > 0.0 && self.duration_min > 0.0 {
                input.blocks.push(ReleaseBlock {
                    t0_min: e.t_min + self.lag_min,
                    t1_min: e.t_min + self.lag_min + self.duration_min,
                    rate_mg_per_min: slow_mg / self.duration_min,
                });
            }
        }
        input.sort();
        input
    }
}

/// A constant release into the depot over `[t0_min, t1_min)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReleaseBlock {
    /// Start [min from 00:00 of day 1].
    pub t0_min: f64,
    /// End [min], after the start.
    pub t1_min: f64,
    /// Release [mg/min of hydrocortisone, before bioavailability].
    pub rate_mg_per_min: f64,
}

/// What enters the depot: amounts at instants and constant releases over intervals, with the
/// intakes a patient takes (shown as doses; for immediate release they are the jumps).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DepotInput {
    /// What the patient takes, by time [mg] (the trajectory's dose column).
    pub intakes: Vec<DoseEvent>,
    /// Amounts released at an instant [mg], by time.
    pub jumps: Vec<DoseEvent>,
    /// Constant releases, by start.
    pub blocks: Vec<ReleaseBlock>,
}

impl DepotInput {
    /// Immediate-release doses: each intake is a jump.
    pub fn doses(doses: Vec<DoseEvent>) -> Self {
        DepotInput {
            intakes: doses.clone(),
            jumps: doses,
            blocks: vec![],
        }
    }

    /// This input and `other` together.
    pub fn merged(mut self, other: DepotInput) -> Self {
        self.intakes.extend(other.intakes);
        self.jumps.extend(other.jumps);
        self.blocks.extend(other.blocks);
        self.sort();
        self
    }

    fn sort(&mut self) {
        self.intakes.sort_by(|a, b| a.t_min.total_cmp(&b.t_min));
        self.jumps.sort_by(|a, b| a.t_min.total_cmp(&b.t_min));
        self.blocks.sort_by(|a, b| a.t0_min.total_cmp(&b.t0_min));
    }

    /// Check the input for a run over `[0, t_end_min]` under `dose_model`: jumps and intakes as
    /// dose events, blocks finite, non-empty and of rate ≥ 0, and a depot to release into.
    pub fn check(&self, t_end_min: f64, dose_model: DoseModel) -> Result<()> {
        validate_events(&self.jumps, t_end_min)?;
        validate_events(&self.intakes, t_end_min)?;
        for b in &self.blocks {
            if !(b.t0_min.is_finite()
                && b.t1_min.is_finite()
                && b.t0_min >= 0.0
                && b.t1_min > b.t0_min
                && b.rate_mg_per_min.is_finite()
                && b.rate_mg_per_min >= 0.0)
            {
                return Err(HpaError::input(
                    "release",
                    format!(
                        "block {}–{} min at {} mg/min; expected 0 <= start < end and a rate >= 0",
                        num(b.t0_min),
                        num(b.t1_min),
                        num(b.rate_mg_per_min)
                    ),
                ));
            }
        }
        if !self.blocks.is_empty() && !dose_model.has_gut() {
            return Err(HpaError::input(
                "dose model",
                format!(
                    "{}: a modified release or a pump needs the oral dose model's depot",
                    dose_model.name()
                ),
            ));
        }
        Ok(())
    }

    /// The release into the depot on `[t, next breakpoint)` [mg/min]: the sum of the blocks
    /// running at `t_min`.
    pub fn release_at(&self, t_min: f64) -> f64 {
        self.blocks
            .iter()
            .filter(|b| b.t0_min <= t_min && t_min < b.t1_min)
            .map(|b| b.rate_mg_per_min)
            .sum()
    }

    /// The first jump or block boundary after `t_min`, if any.
    pub fn next_breakpoint_after(&self, t_min: f64) -> Option<f64> {
        let jumps = self.jumps.iter().map(|e| e.t_min);
        let edges = self.blocks.iter().flat_map(|b| [b.t0_min, b.t1_min]);
        jumps
            .chain(edges)
            .filter(|&t| t > t_min)
            .min_by(f64::total_cmp)
    }

    /// Hydrocortisone released over `[0, t_end_min]` [mg, before bioavailability].
    pub fn released_mg(&self, t_end_min: f64) -> f64 {
        let jumps: f64 = self
            .jumps
            .iter()
            .filter(|e| e.t_min <= t_end_min)
            .map(|e| e.dose_mg)
            .sum();
        let blocks: f64 = self
            .blocks
            .iter()
            .map(|b| b.rate_mg_per_min * (b.t1_min.min(t_end_min) - b.t0_min).max(0.0))
            .sum();
        jumps + blocks
    }
}

/// One block of a pump's daily program.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PumpBlock {
    /// Start [min after midnight].
    pub start_min: f64,
    /// End [min after midnight], after the start; at most 1440 (24:00).
    pub end_min: f64,
    /// Infusion rate [mg/h].
    pub rate_mg_per_h: f64,
}

/// A pump's daily program: piecewise-constant infusion blocks and boluses, the same every day.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PumpProgram {
    /// Blocks, by start, not overlapping; hours outside every block infuse nothing.
    pub blocks: Vec<PumpBlock>,
    /// Boluses `(clock time [min after midnight], dose [mg])`.
    pub boluses: Vec<(f64, f64)>,
}

impl PumpProgram {
    /// Check and sort a program: each block within 00:00–24:00 with start before end, blocks
    /// not overlapping, rates finite, ≥ 0, at most [`strengths::PUMP_MAX_RATE_MG_PER_H`] and
    /// on the pump's resolution; boluses as doses. Errors name the block.
    pub fn new(mut blocks: Vec<PumpBlock>, boluses: Vec<(f64, f64)>) -> Result<Self> {
        let name = |b: &PumpBlock| {
            format!(
                "block {}–{} at {} mg/h",
                format_clock(b.start_min),
                if b.end_min >= DAY_MIN {
                    "24:00".to_string()
                } else {
                    format_clock(b.end_min)
                },
                num(b.rate_mg_per_h)
            )
        };
        for b in &blocks {
            let bad = |why: String| HpaError::input("pump program", format!("{}: {why}", name(b)));
            if !(b.start_min >= 0.0 && b.end_min <= DAY_MIN && b.start_min < b.end_min) {
                return Err(bad(
                    "expected a start before its end within 00:00–24:00".into()
                ));
            }
            let max = strengths::PUMP_MAX_RATE_MG_PER_H;
            if !(b.rate_mg_per_h.is_finite() && (0.0..=max).contains(&b.rate_mg_per_h)) {
                return Err(bad(format!(
                    "the rate must be from 0 to {max} mg/h (a negative rate cannot be \
                     infused; above {max} mg/h is not a replacement program)"
                )));
            }
            let steps = b.rate_mg_per_h / strengths::PUMP_RATE_STEP_MG_PER_H;
            if (steps - steps.round()).abs() > 1e-6 {
                return Err(bad(format!(
                    "the rate is not a multiple of the pump's resolution of {} mg/h",
                    strengths::PUMP_RATE_STEP_MG_PER_H
                )));
            }
        }
        blocks.sort_by(|a, b| a.start_min.total_cmp(&b.start_min));
        for w in blocks.windows(2) {
            if w[1].start_min < w[0].end_min {
                return Err(HpaError::input(
                    "pump program",
                    format!("{} overlaps {}", name(&w[1]), name(&w[0])),
                ));
            }
        }
        for &(t, mg) in &boluses {
            check_dose_mg(&format!("pump bolus at {}", format_clock(t)), mg)?;
        }
        Ok(PumpProgram { blocks, boluses })
    }

    /// The program of about 10 mg/m²/day for 1.8 m² (18 mg/day) in the blocks of Hindmarsh &
    /// Geertsma 2017 (00–02, 02–04, 04–08, 08–12, 12–16, 16–19, 19–24 h), split by the
    /// production shares they give (00–06 h 30 %, 06–12 h 35 %, 12–18 h 20 %, 18–24 h 15 %)
    /// and rounded to 0.1 mg/h.
    pub fn standard() -> Self {
        let blocks = [
            (0.0, 120.0, 0.2),
            (120.0, 240.0, 0.9),
            (240.0, 480.0, 1.6),
            (480.0, 720.0, 0.8),
            (720.0, 960.0, 0.6),
            (960.0, 1140.0, 0.6),
            (1140.0, 1440.0, 0.4),
        ]
        .map(|(start_min, end_min, rate_mg_per_h)| PumpBlock {
            start_min,
            end_min,
            rate_mg_per_h,
        });
        PumpProgram::new(blocks.to_vec(), vec![]).expect("the standard program is valid")
    }

    /// Infused and bolused per day [mg].
    pub fn daily_total_mg(&self) -> f64 {
        let infused: f64 = self
            .blocks
            .iter()
            .map(|b| b.rate_mg_per_h * (b.end_min - b.start_min) / 60.0)
            .sum();
        infused + self.boluses.iter().map(|b| b.1).sum::<f64>()
    }

    /// The depot input of the program on days 1..=days (boluses are intakes).
    pub fn depot_input(&self, days: u32) -> DepotInput {
        let boluses = Regimen {
            items: self.boluses.clone(),
        }
        .events(days);
        let mut input = Formulation::Pump.depot_input(&boluses);
        for d in 0..days {
            let day0 = f64::from(d) * DAY_MIN;
            input.blocks.extend(
                self.blocks
                    .iter()
                    .filter(|b| b.rate_mg_per_h > 0.0)
                    .map(|b| ReleaseBlock {
                        t0_min: day0 + b.start_min,
                        t1_min: day0 + b.end_min,
                        rate_mg_per_min: b.rate_mg_per_h / 60.0,
                    }),
            );
        }
        input.sort();
        input
    }
}

/// 200 nmol/L, the level whose time above it Johannsson et al. 2009 report for Plenadren.
pub const PROFILE_THRESHOLD_NMOL_L: f64 = 200.0;

/// The single-dose measures of a cortisol profile after an intake, in the units of the
/// publications (nmol/L, min after the intake).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DoseProfile {
    /// Highest cortisol after the intake [nmol/L].
    pub peak_nmol_l: f64,
    /// When it is reached [min after the intake].
    pub t_peak_min: f64,
    /// First time above [`PROFILE_THRESHOLD_NMOL_L`] [min after the intake], if ever.
    pub first_above_min: Option<f64>,
    /// Time above [`PROFILE_THRESHOLD_NMOL_L`] [h].
    pub above_h: f64,
    /// Highest cortisol 18–24 h after the intake [nmol/L].
    pub max_18_24h_nmol_l: f64,
    /// Area under cortisol over 24 h from the intake [h·nmol/L].
    pub auc_24h_nmol_h_l: f64,
}

/// The measures of `tr`'s cortisol over the 24 h from an intake at `t_intake_min` (rectangle
/// rule on its samples; a 1-min grid is accurate to about a minute).
pub fn dose_profile(tr: &Trajectory, t_intake_min: f64) -> DoseProfile {
    let mut p = DoseProfile {
        peak_nmol_l: f64::NEG_INFINITY,
        t_peak_min: 0.0,
        first_above_min: None,
        above_h: 0.0,
        max_18_24h_nmol_l: f64::NEG_INFINITY,
        auc_24h_nmol_h_l: 0.0,
    };
    for i in 0..tr.t_min.len().saturating_sub(1) {
        let since = tr.t_min[i] - t_intake_min;
        if !(0.0..DAY_MIN).contains(&since) {
            continue;
        }
        let c = tr.x[i][CORTISOL] * NMOL_L_PER_UG_DL;
        let dt_h = (tr.t_min[i + 1] - tr.t_min[i]) / 60.0;
        if c > p.peak_nmol_l {
            p.peak_nmol_l = c;
            p.t_peak_min = since;
        }
        if c > PROFILE_THRESHOLD_NMOL_L {
            p.first_above_min.get_or_insert(since);
            p.above_h += dt_h;
        }
        if since >= 18.0 * 60.0 {
            p.max_18_24h_nmol_l = p.max_18_24h_nmol_l.max(c);
        }
        p.auc_24h_nmol_h_l += c * dt_h;
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block(start: &str, end_min: f64, rate: f64) -> PumpBlock {
        PumpBlock {
            start_min: crate::dosing::parse_clock(start).unwrap(),
            end_min,
            rate_mg_per_h: rate,
        }
    }

    #[test]
    fn bad_pump_programs_name_the_block() {
        for (blocks, needle) in [
            (
                vec![block("00:00", 600.0, 1.0), block("08:00", 900.0, 1.0)],
                "overlaps",
            ),
            (vec![block("08:00", 600.0, -0.5)], "negative"),
            (vec![block("08:00", 600.0, 12.0)], "12 mg/h"),
            (vec![block("08:00", 600.0, 0.25)], "resolution"),
            (vec![block("10:00", 600.0, 1.0)], "before its end"),
        ] {
            let e = PumpProgram::new(blocks, vec![]).unwrap_err().to_string();
            assert!(e.contains(needle) && e.contains("block"), "{e}");
        }
    }

    #[test]
    fn the_standard_program_is_18_mg_a_day_and_its_input_releases_it() {
        let p = PumpProgram::standard();
        assert!((p.daily_total_mg() - 18.0).abs() < 1e-9);
        let input = p.depot_input(3);
        assert!((input.released_mg(3.0 * DAY_MIN) - 54.0).abs() < 1e-9);
        assert!((input.release_at(300.0) - 1.6 / 60.0).abs() < 1e-15);
        assert_eq!(input.next_breakpoint_after(300.0), Some(480.0));
    }

    #[test]
    fn a_modified_release_intake_releases_its_whole_dose() {
        for f in Formulation::ALL {
            let input = f.depot_input(&[DoseEvent {
                t_min: 600.0,
                dose_mg: 20.0,
            }]);
            assert!(
                (input.released_mg(5.0 * DAY_MIN) - 20.0).abs() < 1e-12,
                "{f:?}"
            );
            assert_eq!(f.name().parse::<Formulation>().unwrap(), f);
        }
        assert!("tablet".parse::<Formulation>().is_err());
    }
}
