//! The pace of the steps: lockstep starts a step as soon as the last one is
//! done; realtime starts step k at `t0 + k·period` (absolute, no drift) and
//! keeps count of the steps that began late.

use flock_transport::msg::{monotonic_ns, sleep_until_ns};

/// When the steps began, and how late (realtime).
#[derive(Debug, Default)]
pub(super) struct Pacing {
    /// When step 0 began (monotonic ns).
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

    /// Realtime: waits for step k's time (`t0 + k·period`) and records how
    /// late the step began.
    pub fn begin_at(&mut self, k: u64, period_ns: u64) {
        let t0 = *self.t0_ns.get_or_insert_with(monotonic_ns);
        let target = t0 + k * period_ns;
        let mut now = monotonic_ns();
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
        let t0 = p.step_start_ns;
        p.begin_at(3, period);
        assert_eq!(p.step_start_ns, t0 + 3 * period, "no drift: t0 + k·period");
        assert!(monotonic_ns() >= t0 + 3 * period, "it waited for that time");
    }
}
