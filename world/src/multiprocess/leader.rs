//! The leader's state at a step: the leader process's own when it came in
//! time, else extrapolated from its last state by its own kinematics, else
//! (never heard of) the scenario's profile.

use flock::body::Body;
use flock::leader::advance;

/// Where the leader's state of a step came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum LeaderAt {
    /// The leader process's state for this very step.
    InTime(Body),
    /// Its state of an earlier step, advanced to this one (a miss).
    Extrapolated(Body),
    /// Nothing ever came: the caller uses the scenario's profile (a miss).
    Unknown,
}

/// The leader at step `k` (time `t_k`) from the last state received,
/// `last = (its step, its time, the state)`; `d` is the look-ahead
/// distance of the robots' kinematics.
pub(super) fn leader_at(last: Option<(u64, f64, Body)>, k: u64, t_k: f64, d: f64) -> LeaderAt {
    match last {
        Some((s, _, b)) if s == k => LeaderAt::InTime(b),
        Some((_, t_s, b)) => LeaderAt::Extrapolated(advance(b, t_k - t_s, d)),
        None => LeaderAt::Unknown,
    }
}

/// Steps in a row for which a live leader's state did not come, and
/// whether that many make it unresponsive (stopped or hung: extrapolated
/// from then on until it answers again).
#[derive(Debug, Default)]
pub(super) struct Silence {
    streak: u64,
}

impl Silence {
    /// One step: whether its state came in time. True when the leader
    /// has just become unresponsive (`after` steps without a state).
    pub fn step(&mut self, in_time: bool, after: u64) -> bool {
        if in_time {
            self.streak = 0;
            return false;
        }
        self.streak += 1;
        if self.streak >= after {
            self.streak = 0;
            return true;
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn body(x: f64, v: f64) -> Body {
        Body {
            p: [x, 0.0],
            theta: 0.0,
            v,
            omega: 0.0,
        }
    }

    #[test]
    fn the_state_of_this_step_is_used_as_it_came() {
        let b = body(1.0, 0.5);
        assert_eq!(
            leader_at(Some((4, 0.4, b)), 4, 0.4, 0.05),
            LeaderAt::InTime(b)
        );
    }

    #[test]
    fn the_leaders_loss_is_extrapolated_by_its_own_kinematics() {
        let b = body(1.0, 0.5);
        let at = leader_at(Some((2, 0.2, b)), 6, 0.6, 0.05);
        let LeaderAt::Extrapolated(e) = at else {
            panic!("not extrapolated: {at:?}")
        };
        assert_eq!(e, advance(b, 0.6 - 0.2, 0.05));
        // straight ahead at 0.5 m/s for 0.4 s
        assert!((e.p[0] - 1.2).abs() < 1e-9, "{e:?}");
        assert_eq!(leader_at(None, 6, 0.6, 0.05), LeaderAt::Unknown);
    }

    #[test]
    fn k_steps_without_a_state_make_the_leader_unresponsive() {
        let mut s = Silence::default();
        assert!(!s.step(false, 3));
        assert!(!s.step(false, 3));
        assert!(!s.step(true, 3), "a state in time resets the count");
        assert!(!s.step(false, 3));
        assert!(!s.step(false, 3));
        assert!(s.step(false, 3), "the third silent step in a row");
        assert!(!s.step(false, 3), "counted again from zero");
    }
}
