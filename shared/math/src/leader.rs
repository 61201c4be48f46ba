//! The virtual leader (6-3): a kinematic agent with a robot's kinematics.

use crate::body::Body;
use serde::{Deserialize, Serialize};

/// The leader's reference, as a scenario gives it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeaderSpec {
    /// Initial position p_0(0) of its centre of mass \[m\].
    #[serde(with = "crate::scenario::xy")]
    pub p: [f64; 2],
    /// Initial heading θ_0(0) \[rad\].
    pub theta: f64,
    /// Constant pseudo-velocity v_p,0 = (v, ω).
    pub v: f64,
    pub omega: f64,
}

/// The leader's motion. Only a constant v_p,0 exists now; the enum leaves
/// room for time-varying profiles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LeaderProfile {
    Constant(LeaderSpec),
}

impl LeaderProfile {
    /// The leader's state at time t, exactly (closed form of (4-7) for a
    /// constant (v, ω)), with the robots' offset d between A and C.
    /// Stateless, so a restarted leader process resynchronises to any step.
    pub fn state_at(&self, t: f64, d: f64) -> Body {
        match *self {
            LeaderProfile::Constant(s) => advance(
                Body {
                    p: s.p,
                    theta: s.theta,
                    v: s.v,
                    omega: s.omega,
                },
                t,
                d,
            ),
        }
    }
}

/// Moves a body with constant (v, ω) for a time t along the kinematics (4-7)
/// (exact). Used to extrapolate a leader from its last known state.
pub fn advance(b: Body, t: f64, d: f64) -> Body {
    let (s0, c0) = b.theta.sin_cos();
    // axle midpoint A = C − d t̂
    let a0 = [b.p[0] - d * c0, b.p[1] - d * s0];
    let phi = b.omega * t;
    let theta = b.theta + phi;
    let (s1, c1) = theta.sin_cos();
    let a = if phi == 0.0 {
        [a0[0] + b.v * t * c0, a0[1] + b.v * t * s0]
    } else {
        // A moves along the chord of its arc: v t sinc(φ/2) in the
        // direction θ0 + φ/2. The same as v/ω (sin θ1 − sin θ0,
        // cos θ0 − cos θ1), without that form's cancellation for small ω
        // (and its inf · 0 = NaN for a subnormal ω).
        let half = 0.5 * phi;
        let chord = b.v * t * (half.sin() / half);
        let (sm, cm) = (b.theta + half).sin_cos();
        [a0[0] + chord * cm, a0[1] + chord * sm]
    };
    Body {
        p: [a[0] + d * c1, a[1] + d * s1],
        theta,
        v: b.v,
        omega: b.omega,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{rk4_step, RobotState};
    use crate::params::RobotParams;

    #[test]
    fn closed_form_matches_the_robot_kinematics() {
        let p = RobotParams {
            m: 1.0,
            ..Default::default()
        };
        for &(v, w) in &[(3.0, -0.3), (3.0, 0.0), (0.5, 2.0)] {
            let spec = LeaderSpec {
                p: [3.5, 2.5],
                theta: 0.7,
                v,
                omega: w,
            };
            let prof = LeaderProfile::Constant(spec);
            // integrate a massless-free robot with v̇ = ω̇ = 0: use d = 0.2 but
            // make the dynamics inert by feeding the torque that holds v, ω
            let mut s = RobotState {
                x: 3.5,
                y: 2.5,
                theta: 0.7,
                v,
                omega: w,
                ..Default::default()
            };
            for _ in 0..500 {
                let tau = crate::model::computed_torque([0.0, 0.0], s.v, s.omega, &p);
                s = rk4_step(&s, tau, 0.01, &p);
            }
            let b = prof.state_at(5.0, p.d);
            assert!(
                (b.p[0] - s.x).abs() < 1e-6,
                "{v} {w}: {} vs {}",
                b.p[0],
                s.x
            );
            assert!((b.p[1] - s.y).abs() < 1e-6);
            assert!((b.theta - s.theta).abs() < 1e-9);
        }
    }

    #[test]
    fn a_tiny_yaw_rate_is_a_straight_line_not_nan() {
        let b = Body {
            p: [3.5, 2.5],
            theta: 0.7,
            v: 3.0,
            omega: 0.0,
        };
        let straight = advance(b, 2.0, 0.2);
        for w in [5e-324, 1e-300, 1e-12, -1e-9] {
            let c = advance(Body { omega: w, ..b }, 2.0, 0.2);
            assert!(c.p[0].is_finite() && c.p[1].is_finite(), "{w}: {c:?}");
            assert!((c.p[0] - straight.p[0]).abs() < 1e-6, "{w}: {c:?}");
            assert!((c.p[1] - straight.p[1]).abs() < 1e-6, "{w}: {c:?}");
        }
    }

    #[test]
    fn advance_composes() {
        let b = Body {
            p: [1.0, 2.0],
            theta: 0.3,
            v: 2.0,
            omega: 0.4,
        };
        let once = advance(b, 2.0, 0.2);
        let twice = advance(advance(b, 1.0, 0.2), 1.0, 0.2);
        assert!((once.p[0] - twice.p[0]).abs() < 1e-12);
        assert!((once.p[1] - twice.p[1]).abs() < 1e-12);
    }
}
