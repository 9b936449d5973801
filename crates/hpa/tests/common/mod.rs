//! Helpers shared by the command-line tests: run the built `hpa` binary, read its stderr and
//! the CSV files it writes.

#![allow(dead_code)] // each test file uses its own subset

use std::path::Path;
use std::process::{Command, Output};

/// The built `hpa` binary as a command to add arguments to.
pub fn command() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hpa"))
}

/// Run `hpa` with `args` and collect its output.
pub fn hpa(args: &[&str]) -> Output {
    command().args(args).output().expect("run hpa")
}

/// The standard error of a run, as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A CSV text as its header fields and rows of fields (no quoting: hpa writes none).
pub fn csv_rows(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut lines = text.lines();
    let split = |l: &str| l.split(',').map(str::to_string).collect::<Vec<_>>();
    let header = split(lines.next().expect("a header line"));
    (header, lines.map(split).collect())
}

/// A CSV file as its header and rows of numbers (NaN where a field is not a number).
pub fn csv_numbers(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).expect("read the CSV file");
    let (header, rows) = csv_rows(&text);
    let rows = rows
        .iter()
        .map(|r| r.iter().map(|v| v.parse().unwrap_or(f64::NAN)).collect())
        .collect();
    (header, rows)
}

/// Run `hpa` with `args`, killing it after `limit_s` seconds; `None` if it had to be killed.
pub fn hpa_within(args: &[&str], limit_s: f64) -> Option<Output> {
    use std::time::{Duration, Instant};
    let mut child = Command::new(env!("CARGO_BIN_EXE_hpa"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run hpa");
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs_f64(limit_s) {
        if child.try_wait().expect("wait for hpa").is_some() {
            return Some(child.wait_with_output().expect("collect hpa's output"));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
    None
}
