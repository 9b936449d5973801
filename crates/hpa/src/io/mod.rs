//! File formats: parameter files, dose files, reference files, CSV/JSON output written
//! atomically.

pub mod doses;
pub mod fit_json;
pub mod measurements;
pub mod output;
pub mod params;
pub mod reference;
pub mod table;
