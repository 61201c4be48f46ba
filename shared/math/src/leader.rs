//! The virtual leader (6-3): a kinematic agent with a robot's kinematics.

use crate::body::Body;
use serde::{Deserialize, Serialize};

/// The leader's start and a constant pseudo-velocity: the whole reference
/// of a constant-velocity leader, and the start of every other profile.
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

/// One piece of a piecewise-constant profile: (v, ω) held until `until`
/// (absolute time \[s\]; `f64::INFINITY` for an open last segment, which
/// JSON writes as `null`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Segment {
    pub until: f64,
    pub v: f64,
    pub omega: f64,
}

/// A piecewise-constant pseudo-velocity: segment i holds (v_i, ω_i) over
/// [until_{i−1}, until_i) (until_{−1} = 0); after the last finite segment
/// the leader rests (v = ω = 0) where it stopped.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Piecewise {
    /// p_0(0) \[m\] and θ_0(0) \[rad\].
    pub p: [f64; 2],
    pub theta: f64,
    /// At least one, `until` strictly increasing.
    pub segments: Vec<Segment>,
}

/// The leader's motion: a constant v_p,0 (also a circle: ω = v / r), or
/// piecewise-constant (also waypoints, planned into segments).
/// Serialized (summary.json `leader_profile`) with its `kind`.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum LeaderProfile {
    Constant(LeaderSpec),
    Piecewise(Piecewise),
}

impl LeaderProfile {
    /// The leader's state at time t, exactly (closed form of (4-7) for a
    /// constant (v, ω), composed by [`advance`] over the finished
    /// segments), with the robots' offset d between A and C. Its (v, ω)
    /// are the present segment's. Stateless, so a restarted leader process
    /// resynchronises to any step.
    pub fn state_at(&self, t: f64, d: f64) -> Body {
        match self {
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
            LeaderProfile::Piecewise(pw) => pw.state_at(t, d),
        }
    }

    /// The state at t = 0 as a [`LeaderSpec`] (start and first velocity).
    pub fn start(&self) -> LeaderSpec {
        match self {
            LeaderProfile::Constant(s) => *s,
            LeaderProfile::Piecewise(pw) => LeaderSpec {
                p: pw.p,
                theta: pw.theta,
                v: pw.segments.first().map_or(0.0, |s| s.v),
                omega: pw.segments.first().map_or(0.0, |s| s.omega),
            },
        }
    }

    /// What kind of profile, as summary.json names it.
    pub fn kind(&self) -> &'static str {
        match self {
            LeaderProfile::Constant(_) => "constant",
            LeaderProfile::Piecewise(_) => "piecewise",
        }
    }
}

impl Piecewise {
    /// See [`LeaderProfile::state_at`]: the body at the start of the present
    /// segment (the finished ones advanced through exactly, in order), then
    /// advanced for the time since that segment began.
    pub fn state_at(&self, t: f64, d: f64) -> Body {
        let mut b = Body {
            p: self.p,
            theta: self.theta,
            v: 0.0,
            omega: 0.0,
        };
        let mut from = 0.0;
        for s in &self.segments {
            b.v = s.v;
            b.omega = s.omega;
            if t < s.until {
                return advance(b, t - from, d);
            }
            b = advance(b, s.until - from, d);
            from = s.until;
        }
        // past the last segment: at rest where it ended
        Body {
            v: 0.0,
            omega: 0.0,
            ..b
        }
    }
}

/// Plans waypoints into segments: at each waypoint w_i (heading θ_i) turn
/// in place about the axle midpoint A_i = w_i − d t̂(θ_i) with ω = ±`turn_rate`
/// (the shorter way) until the heading is the bearing of w_{i+1} from A_i, then
/// drive straight at `speed` until C = A + d t̂ is on w_{i+1}
/// (a distance |w_{i+1} − A_i| − d): so the centre of mass C, the leader's
/// p, passes through every waypoint exactly (up to rounding). Needs
/// |w_{i+1} − w_i| > 2d (then that distance is positive). Returns the
/// profile starting at w_0 with heading `theta`.
pub fn plan_waypoints(
    points: &[[f64; 2]],
    theta: f64,
    speed: f64,
    turn_rate: f64,
    d: f64,
) -> Piecewise {
    let mut segments = Vec::with_capacity(2 * points.len());
    let mut t = 0.0;
    let mut heading = theta;
    for w in points.windows(2) {
        let a = [w[0][0] - d * heading.cos(), w[0][1] - d * heading.sin()];
        let (dx, dy) = (w[1][0] - a[0], w[1][1] - a[1]);
        let bearing = dy.atan2(dx);
        let turn = crate::angle::wrap(bearing - heading);
        if turn != 0.0 {
            t += turn.abs() / turn_rate;
            segments.push(Segment {
                until: t,
                v: 0.0,
                omega: turn_rate.copysign(turn),
            });
        }
        let run = dx.hypot(dy) - d;
        t += run / speed;
        segments.push(Segment {
            until: t,
            v: speed,
            omega: 0.0,
        });
        heading = bearing;
    }
    Piecewise {
        p: points[0],
        theta,
        segments,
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

    fn zigzag() -> LeaderProfile {
        let seg = |until, v, omega| Segment { until, v, omega };
        LeaderProfile::Piecewise(Piecewise {
            p: [1.0, -0.5],
            theta: 0.4,
            segments: vec![
                seg(1.5, 2.0, 0.0),
                seg(2.75, 1.0, 1.2),
                seg(4.0, 2.5, -0.7),
                seg(f64::INFINITY, 0.5, 0.3),
            ],
        })
    }

    /// (4-7) for a kinematic body with (v, ω) given by the profile at t,
    /// integrated by RK4 with step h: ṗ_A = v t̂(θ), θ̇ = ω, C = A + d t̂.
    fn rk4_kinematics(pr: &LeaderProfile, t_end: f64, h: f64, d: f64) -> Body {
        let b0 = pr.state_at(0.0, d);
        let mut a = [b0.p[0] - d * b0.theta.cos(), b0.p[1] - d * b0.theta.sin()];
        let mut th = b0.theta;
        let n = (t_end / h).round() as usize;
        let f = |t: f64, th: f64| {
            let b = pr.state_at(t, d);
            [b.v * th.cos(), b.v * th.sin(), b.omega]
        };
        for k in 0..n {
            // (v, ω) of the segment this step lies in: stages at its midpoint
            // never straddle a boundary when h divides the segments
            let t = k as f64 * h;
            let tm = t + 0.5 * h;
            let k1 = f(tm, th);
            let k2 = f(tm, th + 0.5 * h * k1[2]);
            let k3 = f(tm, th + 0.5 * h * k2[2]);
            let k4 = f(tm, th + h * k3[2]);
            for i in 0..2 {
                a[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            th += h / 6.0 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]);
        }
        Body {
            p: [a[0] + d * th.cos(), a[1] + d * th.sin()],
            theta: th,
            v: 0.0,
            omega: 0.0,
        }
    }

    #[test]
    fn piecewise_equals_integrating_the_kinematics() {
        let pr = zigzag();
        let d = 0.2;
        for t_end in [1.0, 2.0, 3.5, 5.0] {
            let want = rk4_kinematics(&pr, t_end, 1e-3, d);
            let got = pr.state_at(t_end, d);
            for i in 0..2 {
                assert!(
                    (got.p[i] - want.p[i]).abs() < 1e-9,
                    "t = {t_end}: {got:?} vs {want:?}"
                );
            }
            assert!((got.theta - want.theta).abs() < 1e-9, "t = {t_end}");
        }
        // and not the first segment's constant motion
        let c = LeaderProfile::Constant(pr.start()).state_at(5.0, d);
        assert!(crate::grid::dist(c.p, pr.state_at(5.0, d).p) > 1.0);
    }

    #[test]
    fn piecewise_is_continuous_and_reports_the_present_segment() {
        let pr = zigzag();
        let d = 0.2;
        let LeaderProfile::Piecewise(pw) = &pr else {
            unreachable!()
        };
        for s in &pw.segments[..3] {
            let (before, after) = (pr.state_at(s.until - 1e-9, d), pr.state_at(s.until, d));
            assert!(crate::grid::dist(before.p, after.p) < 1e-8, "{s:?}");
            assert!((before.theta - after.theta).abs() < 1e-8, "{s:?}");
            // the velocity is the segment's: before the boundary this one,
            // from it on the next
            assert_eq!((before.v, before.omega), (s.v, s.omega));
            assert_ne!((after.v, after.omega), (s.v, s.omega));
        }
        assert_eq!(pr.state_at(0.0, d).p, [1.0, -0.5]);
        // a finished profile rests where it ended
        let mut ended = pw.clone();
        ended.segments.pop();
        let ended = LeaderProfile::Piecewise(ended);
        let (e, later) = (ended.state_at(4.0, d), ended.state_at(9.0, d));
        assert_eq!(e.p, later.p);
        assert_eq!((later.v, later.omega), (0.0, 0.0));
    }

    #[test]
    fn a_waypoint_plan_passes_through_every_waypoint() {
        let pts = [
            [0.0, 0.0],
            [10.0, 0.0],
            [10.0, 8.0],
            [2.0, 3.0],
            [6.0, -4.0],
        ];
        let d = 0.2;
        for theta in [0.0, 2.5, -1.0] {
            let pw = plan_waypoints(&pts, theta, 2.0, 1.5, d);
            let pr = LeaderProfile::Piecewise(pw.clone());
            // the end of each straight leg is on the next waypoint
            let ends: Vec<f64> = pw
                .segments
                .iter()
                .filter(|s| s.v != 0.0)
                .map(|s| s.until)
                .collect();
            assert_eq!(ends.len(), pts.len() - 1);
            for (t, w) in ends.iter().zip(&pts[1..]) {
                let b = pr.state_at(*t, d);
                assert!(
                    crate::grid::dist(b.p, *w) < 1e-9,
                    "θ0 {theta}: {b:?} vs {w:?}"
                );
            }
            // turns are in place at the turn rate, legs at the speed
            for s in &pw.segments {
                assert!(s.v == 2.0 && s.omega == 0.0 || s.v == 0.0 && s.omega.abs() == 1.5);
            }
            assert_eq!(pr.state_at(0.0, d).p, pts[0]);
        }
    }
}
