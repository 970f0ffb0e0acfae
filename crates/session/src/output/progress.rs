//! Progress of a long run: a bar on a terminal (scans/s, ETA), plain log lines otherwise.

use std::io::IsTerminal as _;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

/// Reports scans processed out of a total (0: unknown, e.g. a shared-memory stream: then
/// the count and rate only, no ETA).
pub struct Progress {
    bar: Option<ProgressBar>,
    total: u64,
    started: Instant,
    last_line: Instant,
    quiet: bool,
}

/// Seconds between plain log lines.
const LINE_EVERY: Duration = Duration::from_secs(5);

impl Progress {
    /// A bar when stderr is a terminal (and not `quiet`), otherwise log lines every 5 s;
    /// `total` 0 means unknown (a spinner with the count and rate).
    pub fn new(total: usize, quiet: bool) -> Self {
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let (bar, template) = if total == 0 {
                (
                    ProgressBar::new_spinner(),
                    "{spinner} {pos} scans  {per_sec}  {msg}",
                )
            } else {
                (
                    ProgressBar::new(total as u64),
                    "{bar:40} {pos}/{len} scans  {per_sec}  ETA {eta}  {msg}",
                )
            };
            if let Ok(style) = ProgressStyle::with_template(template) {
                bar.set_style(style);
            }
            bar
        });
        Progress {
            bar,
            total: total as u64,
            started: Instant::now(),
            last_line: Instant::now(),
            quiet,
        }
    }

    /// Sets the count of scans handled and a short status message.
    pub fn update(&mut self, done: usize, message: impl FnOnce() -> String) {
        if let Some(bar) = &self.bar {
            bar.set_position(done as u64);
            if done % 8 == 0 {
                bar.set_message(message());
            }
        } else if !self.quiet && self.last_line.elapsed() >= LINE_EVERY {
            self.last_line = Instant::now();
            let rate = done as f64 / self.started.elapsed().as_secs_f64().max(1e-9);
            if self.total == 0 {
                eprintln!("{done} scans, {rate:.1} scans/s, {}", message());
            } else {
                let left = (self.total as f64 - done as f64).max(0.0) / rate.max(1e-9);
                eprintln!(
                    "{done}/{} scans, {rate:.1} scans/s, ETA {left:.0} s, {}",
                    self.total,
                    message()
                );
            }
        }
    }

    /// Prints a line without breaking the bar.
    pub fn println(&self, line: &str) {
        match &self.bar {
            Some(bar) => bar.println(line),
            None => eprintln!("{line}"),
        }
    }

    /// Removes the bar.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}
