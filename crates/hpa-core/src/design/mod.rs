//! Controller design from the patient model: the equilibrium of the circadian-averaged model
//! ([`equilibrium`]), the linear, sampled design model around an operating point
//! ([`linearize`]), and whether the limits can sustain a reference ([`feasibility`]).

pub mod equilibrium;
pub mod feasibility;
pub mod linearize;
