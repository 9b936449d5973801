//! The application layer shared by the command line and the web API: a patient from a preset
//! and overrides, the parsing of days, dose models, clock lists, initial states and regimens,
//! the MPC settings from a preset and a front end's overrides (one serde view of them), and
//! numbers as a person reads them.
//!
//! Errors are the library's typed [`hpa_core::HpaError`]: a bad setting is
//! [`hpa_core::HpaError::InvalidSetting`] with a [`hpa_core::Setting`], which each front end
//! spells its own way (`--dose-times` on the command line, `dose_times` in JSON).

pub mod numbers;
pub mod parse;
pub mod patient;
pub mod settings;
