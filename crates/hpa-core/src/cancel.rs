//! Cooperative cancellation: a token that a caller cancels, or whose deadline passes, and that
//! the long-running numerics check as they go: the integrator after every few accepted steps
//! ([`crate::plant::simulate::Plant::advance`]), the fit at every iteration of its search and
//! between the posterior draws. A computation that sees it cancelled stops with
//! [`HpaError::Cancelled`] within one integrator step or one search iteration.
//!
//! A token reaches the numerics as the *current* token of the thread that runs them: wrap the
//! work in [`Cancel::run`] and every check inside it (at any depth of calls) sees that token, so
//! the signatures of the science stay as they are. Work handed to other threads inside `run`
//! (none in hpa-core does this; the trial's workers do) must install the token there too
//! ([`current`]). Outside any `run` nothing is
//! ever cancelled and a check costs one thread-local read.

use std::cell::RefCell;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crate::error::{HpaError, Result};

/// A cancellation token: cheap to clone (clones share one state), cancelled by [`Cancel::cancel`]
/// on any clone, by its deadline passing, or by the cancellation of its parent.
#[derive(Debug, Clone, Default)]
pub struct Cancel {
    inner: Arc<Inner>,
}

#[derive(Debug, Default)]
struct Inner {
    cancelled: AtomicBool,
    deadline: Option<Instant>,
    parent: Option<Cancel>,
}

impl Cancel {
    /// A token that is cancelled only by [`Cancel::cancel`].
    pub fn new() -> Self {
        Cancel::default()
    }

    /// A token that is also cancelled from `deadline` on.
    pub fn with_deadline(deadline: Instant) -> Self {
        Cancel {
            inner: Arc::new(Inner {
                deadline: Some(deadline),
                ..Inner::default()
            }),
        }
    }

    /// A new token cancelled with this one (and on its own by `cancel` or by `deadline`): the
    /// per-request token of a server whose own token stops everything at shutdown.
    pub fn child(&self, deadline: Option<Instant>) -> Self {
        Cancel {
            inner: Arc::new(Inner {
                cancelled: AtomicBool::new(false),
                deadline,
                parent: Some(self.clone()),
            }),
        }
    }

    /// Cancel this token and every child of it.
    pub fn cancel(&self) {
        self.inner.cancelled.store(true, Ordering::Relaxed);
    }

    /// Whether it is cancelled: by [`Cancel::cancel`], its deadline or its parent.
    pub fn is_cancelled(&self) -> bool {
        let i = &self.inner;
        i.cancelled.load(Ordering::Relaxed)
            || i.deadline.is_some_and(|d| Instant::now() >= d)
            || i.parent.as_ref().is_some_and(Cancel::is_cancelled)
    }

    /// `Err(HpaError::Cancelled)` once cancelled.
    pub fn check(&self) -> Result<()> {
        if self.is_cancelled() {
            Err(HpaError::Cancelled)
        } else {
            Ok(())
        }
    }

    /// Run `f` with this token as the current thread's token (restoring the previous one after,
    /// also if `f` panics): every [`check`] inside `f` sees it.
    pub fn run<T>(&self, f: impl FnOnce() -> T) -> T {
        struct Restore(Option<Cancel>);
        impl Drop for Restore {
            fn drop(&mut self) {
                CURRENT.with(|c| *c.borrow_mut() = self.0.take());
            }
        }
        let _restore = Restore(CURRENT.with(|c| c.borrow_mut().replace(self.clone())));
        f()
    }
}

thread_local! {
    static CURRENT: RefCell<Option<Cancel>> = const { RefCell::new(None) };
}

/// The current thread's token (see [`Cancel::run`]), for work handed to other threads to run
/// under.
pub fn current() -> Option<Cancel> {
    CURRENT.with(|c| c.borrow().clone())
}

/// `Err(HpaError::Cancelled)` if the current thread's token (see [`Cancel::run`]) is cancelled.
pub fn check() -> Result<()> {
    CURRENT.with(|c| c.borrow().as_ref().map_or(Ok(()), Cancel::check))
}

/// Whether the current thread's token is cancelled.
pub fn is_cancelled() -> bool {
    check().is_err()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn tokens_cancel_by_call_deadline_and_parent_and_only_inside_run() {
        let t = Cancel::new();
        assert!(t.check().is_ok());
        t.run(|| assert!(check().is_ok()));
        t.clone().cancel();
        assert_eq!(t.check(), Err(HpaError::Cancelled));
        assert_eq!(t.run(check), Err(HpaError::Cancelled));
        // Outside `run` the current token is restored (none here).
        assert!(check().is_ok());
        let past = Cancel::with_deadline(Instant::now());
        assert!(past.is_cancelled());
        let parent = Cancel::new();
        let child = parent.child(Some(Instant::now() + Duration::from_secs(3600)));
        assert!(!child.is_cancelled());
        parent.cancel();
        assert!(child.is_cancelled());
        // A panic inside `run` restores the previous token.
        let r = std::panic::catch_unwind(|| t.run(|| panic!("boom")));
        assert!(r.is_err());
        assert!(check().is_ok());
    }

    #[test]
    fn the_integrator_stops_within_a_step_when_cancelled() {
        use crate::design::equilibrium::equilibrium;
        use crate::dosing::{DoseModel, Regimen};
        use crate::patient::{Patient, Preset};
        use crate::plant::simulate::{Plant, PlantState, simulate};
        let p = Patient::preset(Preset::Primary);
        let plant = Plant::new(&p, DoseModel::Bolus);
        let x0 = PlantState::new(equilibrium(&p).unwrap().state);
        let doses = Regimen::hc20().events(700);
        // Two years at 1-minute samples take seconds; cancelled from another thread after
        // 30 ms, the run ends with Cancelled instead of a trajectory.
        let token = Cancel::new();
        let canceller = {
            let t = token.clone();
            std::thread::spawn(move || {
                std::thread::sleep(Duration::from_millis(30));
                t.cancel();
            })
        };
        let r = token.run(|| simulate(&plant, x0, &doses, 700.0 * 1440.0, 1.0));
        canceller.join().unwrap();
        assert_eq!(r.unwrap_err(), HpaError::Cancelled);
        // A deadline works the same way, and a day's run under a live token is untouched.
        let r = Cancel::with_deadline(Instant::now() + Duration::from_millis(30))
            .run(|| simulate(&plant, x0, &doses, 700.0 * 1440.0, 1.0));
        assert_eq!(r.unwrap_err(), HpaError::Cancelled);
        let day = Regimen::hc20().events(1);
        let a = Cancel::new()
            .run(|| simulate(&plant, x0, &day, 1440.0, 5.0))
            .unwrap();
        let b = simulate(&plant, x0, &day, 1440.0, 5.0).unwrap();
        assert_eq!(a, b);
    }
}
