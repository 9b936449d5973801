//! Controller design from the patient model: the equilibrium of the circadian-averaged model
//! ([`equilibrium`]) and the linear, sampled design model around an operating point
//! ([`linearize`]).

pub mod equilibrium;
pub mod linearize;
