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

/// Run `hpa` with `args`, killing it after `limit_s` seconds; `None` if it had to be killed.
#[allow(dead_code)] // not every test file uses every helper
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
