//! `--time-limit SECONDS`: a command runs on its own thread while the main thread waits; past
//! the limit the command's unfinished outputs are removed ([`crate::io::output::abandon`], which
//! first lets a commit in progress finish) and hpa exits with an error. Every numerical method
//! of hpa is bounded on its own; this is the bound on the whole run.

use std::sync::mpsc;
use std::time::Duration;

use anyhow::{Context, Result, bail};

/// Longest `--time-limit` accepted [s] (one week).
pub const MAX_TIME_LIMIT_S: f64 = 7.0 * 24.0 * 3600.0;

/// Check a `--time-limit` value.
pub fn check(seconds: f64) -> Result<Duration> {
    if !(seconds.is_finite() && seconds > 0.0 && seconds <= MAX_TIME_LIMIT_S) {
        bail!(
            "--time-limit {seconds}: expected a number of seconds > 0 and at most {MAX_TIME_LIMIT_S} \
             (one week)"
        );
    }
    Ok(Duration::from_secs_f64(seconds))
}

/// Run `f` with at most `seconds` of wall time. On time-out this removes the pending outputs and
/// exits the process with status 1 (the command's thread cannot be stopped otherwise).
pub fn run_within(seconds: f64, f: impl FnOnce() -> Result<()> + Send + 'static) -> Result<()> {
    let limit = check(seconds)?;
    let (tx, rx) = mpsc::channel();
    std::thread::Builder::new()
        .name("hpa-command".into())
        .stack_size(8 << 20)
        .spawn(move || {
            let _ = tx.send(f());
        })
        .context("cannot start the command's thread")?;
    match rx.recv_timeout(limit) {
        Ok(result) => result,
        Err(mpsc::RecvTimeoutError::Disconnected) => {
            bail!("internal error: the command stopped without a result (a bug in hpa)")
        }
        Err(mpsc::RecvTimeoutError::Timeout) => {
            crate::io::output::abandon();
            eprintln!(
                "hpa: error: the command ran longer than --time-limit {seconds} s and was \
                 stopped; nothing was written. Ask for fewer days or coarser samples, or raise \
                 --time-limit"
            );
            std::process::exit(1);
        }
    }
}
