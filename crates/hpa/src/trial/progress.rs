//! Progress on stderr: a bar on a terminal, otherwise a line every few seconds; both with
//! patients/s and an estimated time to finish.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

/// Seconds between progress lines when stderr is not a terminal.
const LINE_EVERY: Duration = Duration::from_secs(5);

/// Progress of `total` patients.
pub struct Progress {
    total: u64,
    done: u64,
    start: Instant,
    last_line: Instant,
    bar: Option<ProgressBar>,
}

impl Progress {
    /// Start counting.
    pub fn new(total: u64) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = ProgressBar::new(total);
            if let Ok(style) = ProgressStyle::with_template(
                "hpa trial [{bar:30}] {pos}/{len} patients, {per_sec}, ETA {eta}",
            ) {
                b.set_style(style.progress_chars("=> "));
            }
            b
        });
        let now = Instant::now();
        Progress {
            total,
            done: 0,
            start: now,
            last_line: now,
            bar,
        }
    }

    /// `n` more patients finished.
    pub fn add(&mut self, n: u64) {
        self.done += n;
        match &self.bar {
            Some(b) => b.set_position(self.done),
            None => {
                if self.last_line.elapsed() >= LINE_EVERY {
                    self.last_line = Instant::now();
                    crate::note!("{}", self.line());
                }
            }
        }
    }

    fn line(&self) -> String {
        let s = self.start.elapsed().as_secs_f64();
        let rate = self.done as f64 / s.max(1e-9);
        let eta = (self.total - self.done) as f64 / rate.max(1e-9);
        format!(
            "hpa trial: {}/{} patients ({:.0} %), {rate:.1} patients/s, ETA {eta:.0} s",
            self.done,
            self.total,
            100.0 * self.done as f64 / self.total.max(1) as f64
        )
    }

    /// Close the bar and print the final count and rate.
    pub fn finish(self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
        let s = self.start.elapsed().as_secs_f64();
        crate::note!(
            "hpa trial: {} patients in {s:.1} s ({:.1} patients/s)",
            self.done,
            self.done as f64 / s.max(1e-9)
        );
    }
}
