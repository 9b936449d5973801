//! `hpa reproduce`: every experiment and figure of the seed paper, with a report.

use std::path::PathBuf;

use anyhow::Result;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output folder (replaced if it holds an earlier report; must otherwise be new or empty).
    #[arg(long, default_value = "results", value_name = "DIR")]
    pub out: PathBuf,
    /// No progress lines on stderr.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(a: Args) -> Result<()> {
    crate::reproduce::run(&a.out, a.quiet)
}
