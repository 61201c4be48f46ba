//! The pace of the steps: lockstep starts a step as soon as the last one is
//! done; realtime starts step k at `t0 + k·period` (absolute, no drift) and
//! keeps count of the steps that began late. Step 0 is the start-up
//! exchange, without a deadline ([`super::startup`]): however long it took,
//! the periods count from its end, `t0` being when step 1 is asked for, so
//! that step 1 comes one period after step 0 ended (counted from a step 0
//! that overran, steps 1, 2, … would all begin late, back to back).

use flock_transport::msg::{monotonic_ns, sleep_until_ns};

/// When the steps began, and how late (realtime).
#[derive(Debug, Default)]
pub(super) struct Pacing {
    /// When the periods begin: the end of step 0 (monotonic ns).
    t0_ns: Option<u64>,
    /// When this step was due to begin (monotonic ns).
    pub step_start_ns: u64,
    /// Steps that began more than one period after their time.
    pub late_starts: u64,
    pub max_jitter_ns: u64,
    late_streak: u64,
    pub max_late_streak: u64,
    /// How late this step began \[ns\] (realtime).
    pub start_late_ns: Option<u64>,
}

impl Pacing {
    /// Lockstep: step k begins now.
    pub fn begin_now(&mut self) {
        self.step_start_ns = monotonic_ns();
    }

    /// Realtime: waits for step k's time (`t0 + k·period`, `t0` when step 1
    /// is asked for: the end of step 0) and records how late the step
    /// began. Step 0 begins at once.
    pub fn begin_at(&mut self, k: u64, period_ns: u64) {
        let mut now = monotonic_ns();
        // step 0 (no deadline), or the first step after it: the periods
        // count from here
        let t0 = match self.t0_ns {
            Some(t0) if k > 1 => t0,
            _ => *self.t0_ns.insert(now),
        };
        let target = t0 + k * period_ns;
        while now < target {
            sleep_until_ns(target);
            now = monotonic_ns();
        }
        self.record(target, now - target, period_ns);
    }

    /// A step due at `target` began `late` ns after it.
    fn record(&mut self, target: u64, late: u64, period_ns: u64) {
        self.max_jitter_ns = self.max_jitter_ns.max(late);
        if late > period_ns {
            self.late_starts += 1;
            self.late_streak += 1;
            self.max_late_streak = self.max_late_streak.max(self.late_streak);
        } else {
            self.late_streak = 0;
        }
        self.start_late_ns = Some(late);
        self.step_start_ns = target;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_is_late_only_past_one_period_and_streaks_count_in_a_row() {
        let mut p = Pacing::default();
        let period = 10;
        for (k, late) in [0, 11, 12, 3, 20, 10].into_iter().enumerate() {
            p.record(k as u64 * period, late, period);
        }
        assert_eq!(
            p.late_starts, 3,
            "11, 12 and 20 are past the period; 10 is not"
        );
        assert_eq!(p.max_late_streak, 2, "11, 12 in a row, then 20 alone");
        assert_eq!(p.max_jitter_ns, 20);
        assert_eq!(p.start_late_ns, Some(10));
        assert_eq!(
            p.step_start_ns, 50,
            "the step's own time, not when it began"
        );
    }

    #[test]
    fn realtime_steps_begin_at_their_absolute_time() {
        let mut p = Pacing::default();
        let period = 2_000_000; // 2 ms
        p.begin_at(0, period);
        p.begin_at(1, period);
        let t1 = p.step_start_ns;
        p.begin_at(4, period);
        assert_eq!(p.step_start_ns, t1 + 3 * period, "no drift: t0 + k·period");
        assert!(monotonic_ns() >= t1 + 3 * period, "it waited for that time");
    }

    #[test]
    fn step_1_comes_one_period_after_a_step_0_that_overran() {
        let mut p = Pacing::default();
        let period = 2_000_000; // 2 ms
        p.begin_at(0, period);
        let t0 = p.step_start_ns;
        // step 0 (the start-up exchange) takes ten periods
        sleep_until_ns(t0 + 10 * period);
        let end0 = monotonic_ns();
        p.begin_at(1, period);
        // (the step's own time: how late it began is the machine's)
        assert!(
            p.step_start_ns >= end0 + period,
            "a period after step 0 ended"
        );
        let t1 = p.step_start_ns;
        p.begin_at(2, period);
        assert_eq!(
            p.step_start_ns,
            t1 + period,
            "and the periods count from there"
        );
    }
}
