//! One module per subcommand: its arguments (clap) and its `run`.

pub mod controller_args;
pub mod equilibrium;
pub mod fit;
pub mod flags;
pub mod linearize;
pub mod mpc;
pub mod next;
pub mod patient_args;
pub mod posterior;
pub mod reproduce;
pub mod simulate;
pub mod time_limit;
