//! What the world applies to a robot whose fresh command did not come in
//! time for its step (a realtime deadline miss, a rejected answer): the
//! previous torque, held (zero-order hold), but never held past the
//! safeguard's limits.
//!
//! The law's own limits (docs/model.md §9) assume its torque is held for one
//! step h from the state it was computed at. A torque held for a second or a
//! fifth step, from a state it was not computed for, can take a robot far
//! past its top speed: at the start of a thesis run the law demands up to
//! 1,700 m/s², and five such steps in a row turned a robot at 145 rad/s
//! (seen in a realtime ch. 5 run on a loaded machine, the agents starved at
//! start-up). So the world limits the held torque the way the law limits its
//! own: the pseudo-acceleration it gives at the robot's present state is
//! clamped by [`Safeguard::limit`] (acceleration, top speed, top yaw rate).
//! A torque within the limits is held unchanged, to the bit; with the
//! safeguard off (the thesis's law) every torque is held as it is.

use crate::model::{acceleration_of_torque, computed_torque, RobotState, Torque};
use crate::params::RobotParams;
use crate::safeguard::Safeguard;

/// The torque to hold for a robot in state `s` whose last applied torque
/// is `tau`: `tau` itself, unless the pseudo-acceleration it gives now
/// breaks the safeguard's limits; then the computed torque of the limited
/// one.
pub fn held_torque(tau: Torque, s: &RobotState, p: &RobotParams, sg: &Safeguard) -> Torque {
    let u = acceleration_of_torque(tau, s.v, s.omega, p);
    let (limited, changed) = sg.limit(u, s.v, s.omega);
    if changed && limited.iter().all(|x| x.is_finite()) {
        computed_torque(limited, s.v, s.omega, p)
    } else {
        tau
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::rk4_step;

    fn guard() -> Safeguard {
        Safeguard {
            max_acceleration: 3000.0,
            max_velocity: [10.0, 30.0],
            h: 0.01,
            ..Safeguard::OFF
        }
    }

    #[test]
    fn computed_torque_and_its_inverse_agree() {
        let p = RobotParams::default();
        for (u, v, w) in [([1.0, -2.0], 0.5, 0.3), ([300.0, 40.0], -2.0, 7.0)] {
            let back = acceleration_of_torque(computed_torque(u, v, w, &p), v, w, &p);
            for k in 0..2 {
                assert!(
                    (back[k] - u[k]).abs() <= 1e-9 * u[k].abs().max(1.0),
                    "{back:?} {u:?}"
                );
            }
        }
    }

    #[test]
    fn a_torque_within_the_limits_is_held_to_the_bit_and_off_holds_anything() {
        let p = RobotParams::default();
        let s = RobotState {
            v: 1.0,
            omega: 0.5,
            ..Default::default()
        };
        let tau = computed_torque([20.0, -5.0], s.v, s.omega, &p);
        assert_eq!(held_torque(tau, &s, &p, &guard()), tau);
        let big = computed_torque([1e5, 1e5], s.v, s.omega, &p);
        assert_eq!(held_torque(big, &s, &p, &Safeguard::OFF), big);
    }

    #[test]
    fn a_held_torque_never_takes_the_robot_past_its_top_yaw_rate() {
        // the law's torque for 1500 rad/s² at rest, held step after step:
        // unlimited, five steps take ω to ~45 rad/s; held by the world,
        // ω stops at the safeguard's 30 rad/s
        let p = RobotParams::default();
        let tau = computed_torque([0.0, 1500.0], 0.0, 0.0, &p);
        let (mut free, mut held) = (RobotState::default(), RobotState::default());
        let mut applied = tau;
        let mut top = 0.0f64;
        for _ in 0..5 {
            free = rk4_step(&free, tau, 0.01, &p);
            applied = held_torque(applied, &held, &p, &guard());
            held = rk4_step(&held, applied, 0.01, &p);
            top = top.max(held.omega);
        }
        assert!(free.omega > 40.0, "{}", free.omega);
        // (within the step the exact model's coupling terms move u a little)
        assert!(top <= 30.0 && top > 29.0, "{top}");
    }
}
