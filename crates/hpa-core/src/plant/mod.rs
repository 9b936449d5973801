//! The plant: the simulated patient. An event-restarted, error-controlled integrator of a
//! patient's model under doses ([`simulate`]) and a seeded assay-noise source for simulated
//! measurements ([`noise`]), and the periodic steady state of a daily regimen
//! ([`steady_state`]).

pub mod noise;
pub mod simulate;
pub mod steady_state;
