//! A progress bar for a run on standard error: simulated time against the
//! run's duration, the real-time factor (simulated seconds per wall
//! second), and, for multi-process runs, the live agents and the deadline
//! misses (set by the caller).
//!
//! It draws nothing when standard error is not a terminal (or `TERM` is
//! `dumb`), nor with `quiet`; it redraws at most 10 times a second.

use crate::engine::World;
use crate::run::Progress;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::time::{Duration, Instant};

/// Least time between two redraws.
const EVERY: Duration = Duration::from_millis(100);

/// The progress bar of a run; give it to [`crate::run::run`] as its
/// [`Progress`].
pub struct Bar {
    bar: ProgressBar,
    /// Wall time and simulated time of the first step seen.
    start: Option<(Instant, f64)>,
    last_draw: Option<Instant>,
    agents: Option<(usize, usize)>,
    misses: u64,
    finished: bool,
}

impl Bar {
    /// A bar on standard error; `quiet` (`--quiet`) hides it, and so does
    /// a standard error that is not a terminal.
    pub fn new(quiet: bool) -> Self {
        let target = if quiet {
            ProgressDrawTarget::hidden()
        } else {
            ProgressDrawTarget::stderr_with_hz(10)
        };
        Self::with_target(target)
    }

    /// A bar on any indicatif target (tests, a `MultiProgress`, …).
    pub fn with_target(target: ProgressDrawTarget) -> Self {
        let bar = ProgressBar::with_draw_target(None, target);
        let style = ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_bar} {percent:>3}% {msg} (ETA {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
        bar.set_style(style);
        Self {
            bar,
            start: None,
            last_draw: None,
            agents: None,
            misses: 0,
            finished: false,
        }
    }

    /// Whether nothing is drawn.
    pub fn is_hidden(&self) -> bool {
        self.bar.is_hidden()
    }

    /// The agents alive now, of all started (multi-process runs).
    pub fn set_agents(&mut self, live: usize, total: usize) {
        self.agents = Some((live, total));
    }

    /// Counts `n` more deadline misses.
    pub fn add_misses(&mut self, n: u64) {
        self.misses += n;
    }

    /// Sets the deadline misses counted so far (for a caller that keeps a
    /// running total).
    pub fn set_misses(&mut self, total: u64) {
        self.misses = total;
    }

    /// Deadline misses counted so far.
    pub fn misses(&self) -> u64 {
        self.misses
    }

    /// Draws the last state and leaves the bar on the terminal.
    pub fn finish(&mut self) {
        if !self.finished {
            self.finished = true;
            self.bar.finish();
        }
    }

    /// Removes the bar from the terminal (before printing a summary, …).
    pub fn clear(&mut self) {
        self.finished = true;
        self.bar.finish_and_clear();
    }

    /// The text after the bar.
    fn status(&self, t: f64, total: f64, now: Instant) -> String {
        use std::fmt::Write;
        let mut s = format!("t {t:.2}/{total:.2} s");
        if let Some((w0, t0)) = self.start {
            let wall = now.duration_since(w0).as_secs_f64();
            if wall > 0.0 && t > t0 {
                let f = (t - t0) / wall;
                if f >= 10.0 {
                    write!(s, " | {f:.0}x real time").ok();
                } else {
                    write!(s, " | {f:.2}x real time").ok();
                }
            }
        }
        if let Some((live, all)) = self.agents {
            write!(s, " | agents {live}/{all}").ok();
        }
        if self.agents.is_some() || self.misses > 0 {
            write!(s, " | misses {}", self.misses).ok();
        }
        s
    }
}

impl Progress for Bar {
    fn step(&mut self, w: &World) {
        if self.finished {
            return;
        }
        let now = Instant::now();
        let t = w.t();
        if self.start.is_none() {
            self.start = Some((now, t));
            self.bar.set_length(w.scenario.steps);
        }
        let last = w.k >= w.scenario.steps;
        if !last
            && self
                .last_draw
                .is_some_and(|d| now.duration_since(d) < EVERY)
        {
            return;
        }
        self.last_draw = Some(now);
        if self.bar.is_hidden() {
            if last {
                self.finished = true;
            }
            return;
        }
        let total = w.scenario.time(w.scenario.steps);
        self.bar.set_position(w.k.min(w.scenario.steps));
        self.bar.set_message(self.status(t, total, now));
        if last {
            self.finish();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_status_shows_time_rate_agents_and_misses() {
        let mut b = Bar::new(true);
        assert!(b.is_hidden());
        let t0 = Instant::now();
        b.start = Some((t0, 0.0));
        let s = b.status(5.0, 20.0, t0 + Duration::from_secs(2));
        assert_eq!(s, "t 5.00/20.00 s | 2.50x real time");
        b.set_agents(9, 10);
        b.add_misses(3);
        b.add_misses(1);
        let s = b.status(5.0, 20.0, t0 + Duration::from_millis(100));
        assert_eq!(s, "t 5.00/20.00 s | 50x real time | agents 9/10 | misses 4");
        assert_eq!(b.misses(), 4);
        b.set_misses(7);
        assert_eq!(b.misses(), 7);
    }
}
