//! The leader's state at a step: the leader process's own when it came in
//! time, else (late, lost, unresponsive or never heard of) the scenario's
//! profile at t_k. The leader process is stateless, its answer for step k
//! is the profile at t_k (`flock::leader::LeaderProfile::state_at`), and
//! that is what the in-process engine uses: so a leader passed over costs
//! lockstep nothing against in-process, and a piecewise leader (segments,
//! waypoints) keeps turning where its plan turns instead of going straight
//! on, with no jump when its process answers again. Only without a profile
//! (not a run's case: a leader process implies one) is its last state
//! extrapolated by its own kinematics.

use flock::body::Body;
use flock::leader::advance;

/// Where the leader's state of a step came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum LeaderAt {
    /// The leader process's state for this very step.
    InTime(Body),
    /// The scenario's profile at this step (a miss).
    Planned(Body),
    /// No profile: its state of an earlier step, advanced to this one (a
    /// miss).
    Extrapolated(Body),
    /// Neither a state nor a profile (a miss): the world keeps the
    /// leader's previous state.
    Unknown,
}

/// The leader at step `k` (time `t_k`) from the last state received,
/// `last = (its step, its time, the state)`, and `planned`, the
/// scenario's profile at t_k; `d` is the look-ahead distance of the
/// robots' kinematics.
pub(super) fn leader_at(
    last: Option<(u64, f64, Body)>,
    k: u64,
    t_k: f64,
    d: f64,
    planned: Option<Body>,
) -> LeaderAt {
    match (last, planned) {
        (Some((s, _, b)), _) if s == k => LeaderAt::InTime(b),
        (_, Some(p)) => LeaderAt::Planned(p),
        (Some((_, t_s, b)), None) => LeaderAt::Extrapolated(advance(b, t_k - t_s, d)),
        (None, None) => LeaderAt::Unknown,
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
        let planned = Some(body(9.0, 0.5));
        assert_eq!(
            leader_at(Some((4, 0.4, b)), 4, 0.4, 0.05, planned),
            LeaderAt::InTime(b)
        );
    }

    #[test]
    fn a_late_or_lost_leader_follows_the_scenarios_profile() {
        let (b, p) = (body(1.0, 0.5), body(9.0, 0.5));
        let at = leader_at(Some((2, 0.2, b)), 6, 0.6, 0.05, Some(p));
        assert_eq!(at, LeaderAt::Planned(p), "not its last state advanced");
        assert_eq!(leader_at(None, 6, 0.6, 0.05, Some(p)), LeaderAt::Planned(p));
    }

    #[test]
    fn without_a_profile_the_leader_is_extrapolated_by_its_own_kinematics() {
        let b = body(1.0, 0.5);
        let at = leader_at(Some((2, 0.2, b)), 6, 0.6, 0.05, None);
        let LeaderAt::Extrapolated(e) = at else {
            panic!("not extrapolated: {at:?}")
        };
        assert_eq!(e, advance(b, 0.6 - 0.2, 0.05));
        // straight ahead at 0.5 m/s for 0.4 s
        assert!((e.p[0] - 1.2).abs() < 1e-9, "{e:?}");
        assert_eq!(leader_at(None, 6, 0.6, 0.05, None), LeaderAt::Unknown);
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
