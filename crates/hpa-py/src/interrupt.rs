//! Long calls that Ctrl-C stops. Python raises KeyboardInterrupt only when the main thread
//! runs Python, which it does not while a call computes; so the call computes on a thread of
//! its own, under a cancellation token, while the caller's thread (GIL released) looks for a
//! pending signal every [`POLL`]. On one the token is cancelled, the computation stops within an
//! integrator step or a fit's iteration (`hpa_core::cancel`), and the signal's exception is
//! raised: Ctrl-C, or a notebook's "interrupt kernel", stops a trial, a fit or a simulation in
//! well under a second.

use std::sync::mpsc;
use std::time::Duration;

use hpa_core::cancel::Cancel;
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;

/// How often a waiting call looks for a pending signal.
const POLL: Duration = Duration::from_millis(50);

/// Run `f` as described above; its value, or the exception of a signal (KeyboardInterrupt)
/// once `f` has stopped.
pub fn interruptible<T: Send>(py: Python<'_>, f: impl FnOnce() -> T + Send) -> PyResult<T> {
    let token = Cancel::new();
    std::thread::scope(|s| {
        let (tx, mut rx) = mpsc::channel();
        let under = token.clone();
        // The stack of the command line's command thread.
        std::thread::Builder::new()
            .name("hpa-call".into())
            .stack_size(8 << 20)
            .spawn_scoped(s, move || {
                let _ = tx.send(under.run(f));
            })
            .map_err(|e| PyRuntimeError::new_err(format!("cannot start a thread: {e}")))?;
        loop {
            // The receiver goes into the GIL-free closure and comes back (it is not `Sync`).
            let (got, back) = py.detach(move || (rx.recv_timeout(POLL), rx));
            rx = back;
            match got {
                Ok(value) => return Ok(value),
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    if let Err(e) = py.check_signals() {
                        token.cancel();
                        let _ = py.detach(move || rx.recv());
                        return Err(e);
                    }
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(PyRuntimeError::new_err(
                        "internal error: the computation stopped without a result (a bug in hpa)",
                    ));
                }
            }
        }
    })
}
