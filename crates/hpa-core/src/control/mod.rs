//! The controller (seed section 4.2): the cortisol goal ([`reference`]), the Kalman filter that
//! estimates the state from measurements ([`estimator`]), the MPC's settings and presets
//! ([`mpc::MpcConfig`]), the QP built from the design model's prediction ([`mpc`]), its solver
//! ([`qp`]) and dose quantization ([`quantize`]).

pub mod estimator;
pub mod mpc;
pub mod qp;
pub mod quantize;
pub mod reference;

pub use mpc::{MpcConfig, OperatingPointChoice};
pub use quantize::Quantize;
