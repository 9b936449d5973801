//! The application layer: one function per workflow, each with a typed request and a typed
//! result, shared by every edge. The command line (`src/cli`) parses flags into these
//! requests, the web API ([`crate::web`]) parses JSON into them, Python (crates/hpa-py) builds
//! them from keywords; none of them computes anything itself.
//!
//! | workflow | function | request → result |
//! |---|---|---|
//! | simulate | [`simulate::simulate`] | [`simulate::SimulateRequest`] → [`simulate::SimulateResult`] |
//! | plan (MPC in closed loop) | [`plan::plan`] | [`plan::PlanRequest`] → [`plan::PlanResult`] |
//! | next doses from a history | [`next::next`] | [`next::NextRequest`] → [`next::NextResult`] |
//! | fit | [`fit::fit`] | [`fit::FitRequest`] → [`fit::FitOutcome`] |
//! | posterior evaluation | [`posterior::evaluate`] | [`posterior::PosteriorRequest`] → `PosteriorEvaluation` |
//! | a stepping controller for an own plant | [`controller::design`] | patient, goal, [`settings::ControllerInput`] → [`controller::Design`] |
//! | a pump loop on a continuous sensor | [`pump_loop::pump_loop`] | [`pump_loop::PumpLoopRequest`] → [`pump_loop::PumpLoopOutcome`] |
//! | compare regimens | [`compare::compare`] | [`compare::CompareRequest`] → [`compare::CompareResult`] |
//! | trial | [`trial::run`], [`trial::run_in_memory`] | [`trial::TrialRequest`] → files, [`trial::TrialRecord`] |
//!
//! Units are in the field names (`t_min`, `dose_mg`, `cortisol_ug_dl`, clock times in minutes
//! after midnight). Defaults live here (`DEFAULT_DAYS`, [`patient::default_dose_model`], …), so
//! an edge fills in only what its user gave. Errors are typed ([`error::Error`]): the input at
//! fault is a [`error::Field`] (with the entry of a list), which each edge spells its own way.
//! Every workflow takes the edge's [`settings::Bounds`] (the web's are tighter).

pub mod clinical;
pub mod compare;
pub mod controller;
pub mod error;
pub mod fit;
pub mod formulation;
pub mod formulations;
pub mod history;
pub mod next;
pub mod numbers;
pub mod parse;
pub mod patient;
pub mod plan;
pub mod plausible;
pub mod posterior;
pub mod pump_loop;
pub mod reference;
pub mod settings;
pub mod simulate;
pub mod start;
pub mod trial;

pub use error::{Error, Field, Result};
