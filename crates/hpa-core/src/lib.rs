//! # hpa-core: the science of hpa
//!
//! A library without I/O for simulating the hypothalamus–pituitary–adrenal axis of patients with
//! adrenal insufficiency (AI) and for recommending hydrocortisone doses by model predictive
//! control. The modules follow the data flow:
//!
//! patient model ([`model`], its cortisol [`kinetics`], [`patient`]) → dose events ([`dosing`])
//! and formulations ([`formulation`]) → plant, the simulated patient ([`plant`]) → controller
//! design: equilibrium and linearization ([`design`]) → controller: settings, estimator,
//! reference, QP, quantizer, the stepping controller ([`control`]), plans within a formulation
//! ([`formulation_plan`]) → closed loop: plant, sensor and controller composed
//! ([`closed_loop`]) → metrics ([`metrics`]). Individual fitting of a patient to measured
//! cortisol ([`fit`]) sits beside the controller: it reads the plant and writes a patient.
//!
//! Units: CRH and ACTH in pg/mL, cortisol in µg/dL, time in minutes from 00:00 of day 1, doses
//! in mg of hydrocortisone. Equation numbers refer to Joshi et al., "Model Predictive Controller
//! to Regulate Cortisol Levels in Individuals With Adrenal Insufficiency" (the seed paper).

pub mod assay;
pub mod cancel;
pub mod clinic;
pub mod closed_loop;
pub mod control;
pub mod day_curve;
pub mod design;
pub mod dosing;
pub mod error;
pub mod fit;
pub mod formulation;
pub mod formulation_plan;
pub mod formulation_trial;
pub mod kinetics;
pub mod metrics;
pub mod model;
pub(crate) mod params;
pub mod patient;
pub mod plant;
pub mod population;
pub mod pump_loop;
pub mod trial;

pub use cancel::Cancel;
pub use closed_loop::{ClosedLoopResult, DoseDecision, SolverStats, run_closed_loop};
pub use control::{Controller, ControllerPreset, ControllerSettings, Scenario};
pub use error::{HpaError, Result, Setting, num};
pub use params::{Domain, ParamSpec};
