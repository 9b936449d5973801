//! File formats: parameter files, dose files, reference files, CSV/JSON output written
//! atomically, and the trace of a run (version, parameters, parameter file's hash).

pub mod doses;
pub mod fit_json;
pub mod input;
#[allow(dead_code)] // `hpa next` reads only part of it
pub mod measurements;
pub mod output;
pub mod params;
pub mod population;
pub mod prior;
pub mod pump;
pub mod reference;
pub mod table;
pub mod trace;

/// Write one line to standard error, ignoring a closed or failing stream (`eprintln!` would
/// panic): a message that cannot be shown must neither stop a command nor leave its outputs
/// half made.
#[macro_export]
macro_rules! note {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}
