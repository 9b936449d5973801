//! `--time-limit SECONDS` and the stopping signals: a command runs on its own thread while the
//! main thread waits for it, for the time limit and for a signal. Past the limit, on a signal or
//! if the command panics, its unfinished outputs are removed ([`crate::io::output::abandon`],
//! which first lets a commit in progress finish) and hpa exits with an error: status 1 past the
//! limit, 128 + the signal's number on SIGHUP (129), SIGINT (130), SIGQUIT (131) or SIGTERM
//! (143), 101 on a panic. Every numerical method of hpa is bounded on its own; this is the
//! bound on the whole run.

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

/// What ended the wait for a command.
enum Event {
    Done(Result<()>),
    /// The command panicked (a bug in hpa; the panic's message is already on stderr).
    Panicked,
    /// A signal's name and the exit status it gives.
    Signal(&'static str, i32),
}

/// Run `f` with at most `seconds` of wall time (`None`: no limit), stopped by SIGHUP, SIGINT,
/// SIGQUIT or SIGTERM. On time-out, a signal or a panic this removes the pending outputs and
/// exits the process (the command's thread cannot be stopped otherwise).
pub fn run_within(
    seconds: Option<f64>,
    f: impl FnOnce() -> Result<()> + Send + 'static,
) -> Result<()> {
    let limit = seconds.map(check).transpose()?;
    let (tx, rx) = mpsc::channel();
    stop_on_signals(tx.clone())?;
    std::thread::Builder::new()
        .name("hpa-command".into())
        .stack_size(8 << 20)
        .spawn(move || {
            let event = match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
                Ok(result) => Event::Done(result),
                Err(_) => Event::Panicked,
            };
            let _ = tx.send(event);
        })
        .context("cannot start the command's thread")?;
    let event = match limit {
        Some(limit) => rx.recv_timeout(limit).map_err(|e| match e {
            mpsc::RecvTimeoutError::Timeout => true,
            mpsc::RecvTimeoutError::Disconnected => false,
        }),
        None => rx.recv().map_err(|_| false),
    };
    let why = match event {
        Ok(Event::Done(result)) => return result,
        Err(false) => {
            bail!("internal error: the command stopped without a result (a bug in hpa)")
        }
        Err(true) => format!(
            "the command ran longer than --time-limit {} s and was stopped",
            seconds.unwrap_or_default()
        ),
        Ok(Event::Signal(name, _)) => format!("the command was stopped by {name}"),
        Ok(Event::Panicked) => "internal error: the command panicked (a bug in hpa)".into(),
    };
    if crate::io::output::abandon() {
        crate::note!("hpa: error: {why} after it had written its outputs");
    } else {
        crate::note!(
            "hpa: error: {why}; its unfinished outputs were removed and nothing was written{}",
            if matches!(event, Err(true)) {
                ". Ask for fewer days or coarser samples, or raise --time-limit"
            } else {
                ""
            }
        );
    }
    std::process::exit(match event {
        Ok(Event::Signal(_, status)) => status,
        Ok(Event::Panicked) => 101,
        _ => 1,
    });
}

/// Send an [`Event::Signal`] on SIGHUP (a closed terminal or session), SIGINT, SIGQUIT or
/// SIGTERM (Ctrl-C elsewhere). Returns once the handlers are installed, so that a signal sent as
/// soon as the command starts is caught.
fn stop_on_signals(tx: mpsc::Sender<Event>) -> Result<()> {
    let (ready_tx, ready_rx) = mpsc::channel::<std::io::Result<()>>();
    std::thread::Builder::new()
        .name("hpa-signals".into())
        .spawn(move || {
            let rt = match tokio::runtime::Builder::new_current_thread()
                .enable_io()
                .build()
            {
                Ok(rt) => rt,
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                    return;
                }
            };
            rt.block_on(async move {
                #[cfg(unix)]
                {
                    use tokio::signal::unix::{SignalKind, signal};
                    let handlers = (|| {
                        Ok::<_, std::io::Error>((
                            signal(SignalKind::hangup())?,
                            signal(SignalKind::interrupt())?,
                            signal(SignalKind::quit())?,
                            signal(SignalKind::terminate())?,
                        ))
                    })();
                    let (mut hup, mut int, mut quit, mut term) = match handlers {
                        Ok(h) => h,
                        Err(e) => {
                            let _ = ready_tx.send(Err(e));
                            return;
                        }
                    };
                    let _ = ready_tx.send(Ok(()));
                    let event = tokio::select! {
                        _ = hup.recv() => Event::Signal("SIGHUP", 129),
                        _ = int.recv() => Event::Signal("SIGINT", 130),
                        _ = quit.recv() => Event::Signal("SIGQUIT", 131),
                        _ = term.recv() => Event::Signal("SIGTERM", 143),
                    };
                    let _ = tx.send(event);
                }
                #[cfg(not(unix))]
                {
                    let _ = ready_tx.send(Ok(()));
                    if tokio::signal::ctrl_c().await.is_ok() {
                        let _ = tx.send(Event::Signal("Ctrl-C", 130));
                    }
                }
            });
        })
        .context("cannot start the signal thread")?;
    ready_rx
        .recv()
        .context("the signal thread stopped")?
        .context("cannot install the SIGHUP, SIGINT, SIGQUIT and SIGTERM handlers")
}
