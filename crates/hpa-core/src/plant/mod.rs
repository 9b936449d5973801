//! The plant: the simulated patient. An event-restarted, error-controlled integrator of a
//! patient's model under doses ([`simulate`]), the same stepped sample by sample as a closed
//! loop drives it ([`stepping`]), and the simulated assay that measures it ([`sensor`]) with
//! seeded noise ([`noise`]), a continuous interstitial sensor with lag, noise and dropouts
//! ([`interstitial`]), and the periodic steady state of a daily regimen
//! ([`steady_state`]).

pub(crate) mod dopri5;
pub mod interstitial;
pub mod noise;
pub mod sensor;
pub mod simulate;
pub mod steady_state;
pub mod stepping;
