//! File formats: parameter files, dose files, reference files, CSV/JSON output written
//! atomically.

pub mod doses;
pub mod output;
pub mod params;
pub mod population;
pub mod reference;
pub mod table;
