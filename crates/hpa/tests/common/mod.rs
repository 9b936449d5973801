//! Helpers shared by the command-line tests: run the built `hpa` binary and read its stderr.

use std::process::{Command, Output};

/// Run `hpa` with `args` and collect its output.
pub fn hpa(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hpa"))
        .args(args)
        .output()
        .expect("run hpa")
}

/// The standard error of a run, as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}
