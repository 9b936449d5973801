//! The application layer of hpa ([`app`]: patients, parsing, settings shared by the CLI and the
//! web), command-line arguments and what each command does with them ([`cli`]), file formats
//! ([`io`]), plots ([`plot`]), the paper's reproduction ([`reproduce`]), in-silico trials
//! ([`trial`]) and the web assistant ([`web`]). The `hpa` binary (`main.rs`) and the Python package
//! (`crates/hpa-py`) are both thin edges over it; all the science is in `hpa-core`.

pub mod app;
pub mod cli;
pub mod io;
pub mod plot;
pub mod reproduce;
pub mod trial;
pub mod web;
