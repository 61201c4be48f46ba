//! Obstacles and the β-agents they induce (SPEC §2, thesis §7), static or
//! moving on a path.

use crate::body::Body;
use crate::model::RobotState;
use serde::{Deserialize, Serialize};

/// A disc obstacle with centre O_k and radius r_k. `centre` is where it
/// is at t = 0; without a `path` it stays there.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Obstacle {
    #[serde(with = "crate::scenario::xy")]
    pub centre: [f64; 2],
    pub radius: f64,
    /// How its centre moves (none: static).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<ObstaclePath>,
}

/// The path of a moving obstacle's centre, closed form in t (the leader's
/// profiles are written the same way, [`crate::leader`]): the state at any
/// t without integrating, so every process and every RK4 stage agrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ObstaclePath {
    /// A straight line at constant speed, written as the leader's constant
    /// profile is (θ, v): O(t) = O(0) + v t (cos θ, sin θ).
    Line {
        /// Heading θ \[rad\].
        theta: f64,
        /// Speed v \[m/s\] (negative: backwards along θ).
        v: f64,
    },
    /// A circle about `around` through O(0), at the angular rate `omega`
    /// ω \[rad/s\] (positive: counter-clockwise): O(t) = c + R(ω t)(O(0) − c).
    /// Its radius ‖O(0) − c‖ and phase atan2 of O(0) − c follow from the
    /// obstacle's `centre`, so the position at t = 0 is written once.
    Circle {
        /// The circle's centre c \[m\].
        #[serde(with = "crate::scenario::xy")]
        around: [f64; 2],
        omega: f64,
    },
}

/// An obstacle at one instant: where its centre is and how it moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc {
    pub centre: [f64; 2],
    pub radius: f64,
    /// Ȯ \[m/s\] (zero for a static obstacle).
    pub velocity: [f64; 2],
}

impl Obstacle {
    /// A static disc.
    pub fn fixed(centre: [f64; 2], radius: f64) -> Self {
        Obstacle {
            centre,
            radius,
            path: None,
        }
    }

    /// The obstacle at time t: O(t) and Ȯ(t) from its path, exactly. A
    /// static obstacle (and any path at t = 0) is at `centre` to the bit.
    pub fn at(&self, t: f64) -> Disc {
        let (centre, velocity) = match self.path {
            None => (self.centre, [0.0, 0.0]),
            Some(p) => p.at(self.centre, t),
        };
        Disc {
            centre,
            radius: self.radius,
            velocity,
        }
    }

    /// Whether it moves at all.
    pub fn moves(&self) -> bool {
        self.path.is_some()
    }
}

impl ObstaclePath {
    /// (O(t), Ȯ(t)) from the start O(0) = `start`.
    pub fn at(&self, start: [f64; 2], t: f64) -> ([f64; 2], [f64; 2]) {
        match *self {
            ObstaclePath::Line { .. } => {
                let v = self.velocity();
                ([start[0] + v[0] * t, start[1] + v[1] * t], v)
            }
            ObstaclePath::Circle {
                around: c,
                omega: rate,
            } => {
                let r = [start[0] - c[0], start[1] - c[1]];
                let phi = rate * t;
                let (s, co) = phi.sin_cos();
                // R(φ) r − r with cos φ − 1 = −2 sin²(φ/2): no cancellation
                // for small φ, and exactly O(0) at φ = 0
                let h = (0.5 * phi).sin();
                let cm1 = -2.0 * h * h;
                let p = [
                    start[0] + (cm1 * r[0] - s * r[1]),
                    start[1] + (s * r[0] + cm1 * r[1]),
                ];
                // Ȯ = ω J R(φ) r, J the rotation by +π/2
                let rot = [co * r[0] - s * r[1], s * r[0] + co * r[1]];
                (p, [-rate * rot[1], rate * rot[0]])
            }
        }
    }

    /// A line's velocity v (cos θ, sin θ) \[m/s\] (None for a circle,
    /// whose velocity turns).
    pub fn line_velocity(&self) -> Option<[f64; 2]> {
        match *self {
            ObstaclePath::Line { .. } => Some(self.velocity()),
            ObstaclePath::Circle { .. } => None,
        }
    }

    /// A line's constant velocity (zero for a circle: see [`Self::at`]).
    fn velocity(&self) -> [f64; 2] {
        match *self {
            ObstaclePath::Line { theta, v } => {
                let (s, c) = theta.sin_cos();
                [v * c, v * s]
            }
            ObstaclePath::Circle { .. } => [0.0, 0.0],
        }
    }

    /// The circle's radius ‖O(0) − c‖ and phase atan2(O(0) − c) \[rad\]
    /// (None for a line).
    pub fn circle(&self, start: [f64; 2]) -> Option<(f64, f64)> {
        match *self {
            ObstaclePath::Line { .. } => None,
            ObstaclePath::Circle { around: c, .. } => {
                let r = [start[0] - c[0], start[1] - c[1]];
                Some((r[0].hypot(r[1]), r[1].atan2(r[0])))
            }
        }
    }
}

/// How the β-agent's velocity is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BetaVelocity {
    /// **[decision]** A kinematic virtual robot moving along the surface: its
    /// velocity is the tangential projection `w = (I − n nᵀ) ṗ_i`; on a
    /// moving disc `w = Ȯ + (I − n nᵀ)(ṗ_i − Ȯ)` (the surface's own motion
    /// plus the robot's tangential motion relative to it).
    #[default]
    Tangential,
    /// Olfati-Saber's β-agent: `w = μ (I − n nᵀ) ṗ_i`, μ = r_k/‖p_i − O_k‖;
    /// on a moving disc `w = Ȯ + μ (I − n nᵀ)(ṗ_i − Ȯ)`, the exact time
    /// derivative of the projection p̂.
    Scaled,
}

/// Planar velocity ṗ of the centre of mass, from (4-7).
pub fn com_velocity(s: &RobotState, d: f64) -> [f64; 2] {
    let (sin, cos) = s.theta.sin_cos();
    [s.v * cos - d * s.omega * sin, s.v * sin + d * s.omega * cos]
}

impl Disc {
    /// A disc at rest.
    pub fn fixed(centre: [f64; 2], radius: f64) -> Self {
        Disc {
            centre,
            radius,
            velocity: [0.0, 0.0],
        }
    }

    /// Distance from a point to the obstacle surface (negative inside).
    pub fn clearance(&self, p: [f64; 2]) -> f64 {
        crate::grid::dist(p, self.centre) - self.radius
    }

    /// The β-agent induced for robot `s` (Fig. 7-2):
    /// `p̂ = O + r n`, n = (p − O)/‖p − O‖, with velocity w read per `mode`;
    /// `v̂ = ‖w‖`, `θ̂ = atan2(w_y, w_x)` (θ_i when ‖w‖ < 1e-9), `ω̂ = ω_i`.
    ///
    /// For a moving disc, differentiating p̂ gives
    /// `dp̂/dt = Ȯ + (r/ρ)(I − n nᵀ)(ṗ − Ȯ)`, ρ = ‖p − O‖ (ṅ = (I − n nᵀ)(ṗ − Ȯ)/ρ):
    /// the `scaled` reading is that derivative, the `tangential` one drops
    /// μ = r/ρ as it does for a static disc. A disc at rest (Ȯ = 0)
    /// computes exactly what it always did, to the bit.
    pub fn beta_agent(&self, s: &RobotState, d: f64, mode: BetaVelocity) -> Body {
        let rel = [s.x - self.centre[0], s.y - self.centre[1]];
        let dist = (rel[0] * rel[0] + rel[1] * rel[1]).sqrt();
        // at the centre itself the normal is undefined: take the heading
        let n = if dist > 0.0 {
            [rel[0] / dist, rel[1] / dist]
        } else {
            [s.theta.cos(), s.theta.sin()]
        };
        let p_hat = [
            self.centre[0] + self.radius * n[0],
            self.centre[1] + self.radius * n[1],
        ];
        let pd = com_velocity(s, d);
        let ov = self.velocity;
        let moving = ov != [0.0, 0.0];
        // the robot's velocity relative to the disc
        let q = if moving {
            [pd[0] - ov[0], pd[1] - ov[1]]
        } else {
            pd
        };
        let dot = n[0] * q[0] + n[1] * q[1];
        let mut w = [q[0] - dot * n[0], q[1] - dot * n[1]];
        if mode == BetaVelocity::Scaled && dist > 0.0 {
            let mu = self.radius / dist;
            w = [mu * w[0], mu * w[1]];
        }
        if moving {
            w = [w[0] + ov[0], w[1] + ov[1]];
        }
        let speed = (w[0] * w[0] + w[1] * w[1]).sqrt();
        let theta = if speed < 1e-9 {
            s.theta
        } else {
            w[1].atan2(w[0])
        };
        Body {
            p: p_hat,
            theta,
            v: speed,
            omega: s.omega,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_and_tangential_velocity() {
        let o = Disc::fixed([13.0, 10.0], 0.4);
        // robot 2 m to the left of the centre, heading up the y axis at 1 m/s
        let s = RobotState {
            x: 11.0,
            y: 10.0,
            theta: std::f64::consts::FRAC_PI_2,
            v: 1.0,
            ..Default::default()
        };
        let b = o.beta_agent(&s, 0.2, BetaVelocity::Tangential);
        assert!((b.p[0] - 12.6).abs() < 1e-12 && (b.p[1] - 10.0).abs() < 1e-12);
        assert!((b.v - 1.0).abs() < 1e-12);
        assert!((b.theta - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((o.clearance(s.p()) - 1.6).abs() < 1e-12);
        let sc = o.beta_agent(&s, 0.2, BetaVelocity::Scaled);
        assert!((sc.v - 0.2).abs() < 1e-12);

        // heading straight at the obstacle: no tangential motion, θ̂ = θ_i
        let s2 = RobotState {
            x: 11.0,
            y: 10.0,
            theta: 0.0,
            v: 1.0,
            omega: 0.5,
            ..Default::default()
        };
        let b2 = o.beta_agent(&s2, 0.0, BetaVelocity::Tangential);
        assert!(b2.v < 1e-12);
        assert_eq!(b2.theta, 0.0);
        assert_eq!(b2.omega, 0.5);
    }

    #[test]
    fn beta_velocity_is_orthogonal_to_the_normal() {
        let o = Disc::fixed([0.0, 0.0], 1.0);
        for k in 0..20 {
            let a = k as f64 * 0.31;
            let s = RobotState {
                x: 2.0 * a.cos(),
                y: 2.0 * a.sin(),
                theta: 1.7 * a,
                v: 0.8,
                omega: -0.4,
                ..Default::default()
            };
            let b = o.beta_agent(&s, 0.2, BetaVelocity::Tangential);
            let w = [b.v * b.theta.cos(), b.v * b.theta.sin()];
            let n = [a.cos(), a.sin()];
            assert!((w[0] * n[0] + w[1] * n[1]).abs() < 1e-12);
            assert!(((b.p[0].powi(2) + b.p[1].powi(2)).sqrt() - 1.0).abs() < 1e-12);
        }
    }

    fn circle_obstacle() -> Obstacle {
        Obstacle {
            centre: [3.0, 1.0],
            radius: 0.5,
            path: Some(ObstaclePath::Circle {
                around: [1.0, 1.0],
                omega: 0.25,
            }),
        }
    }

    #[test]
    fn a_path_gives_the_position_and_velocity_at_t() {
        let line = Obstacle {
            centre: [13.0, 10.0],
            radius: 0.4,
            path: Some(ObstaclePath::Line {
                theta: -std::f64::consts::FRAC_PI_2,
                v: 0.3,
            }),
        };
        assert_eq!(line.at(0.0).centre, [13.0, 10.0]);
        let l = line.at(10.0);
        assert!((l.centre[0] - 13.0).abs() < 1e-12 && (l.centre[1] - 7.0).abs() < 1e-12);
        assert!(l.velocity[0].abs() < 1e-12 && (l.velocity[1] + 0.3).abs() < 1e-12);
        assert_eq!(line.path.unwrap().line_velocity(), Some(l.velocity));
        assert_eq!(l.radius, 0.4);

        // radius 2 about (1, 1), phase 0, a quarter turn after π/(2·0.25) s
        let c = circle_obstacle();
        assert_eq!(c.at(0.0).centre, [3.0, 1.0]);
        assert_eq!(c.path.unwrap().circle(c.centre), Some((2.0, 0.0)));
        let q = c.at(std::f64::consts::PI / 0.5);
        assert!((q.centre[0] - 1.0).abs() < 1e-12 && (q.centre[1] - 3.0).abs() < 1e-12);
        // moving at ω ρ = 0.5 m/s towards −x there (counter-clockwise)
        assert!((q.velocity[0] + 0.5).abs() < 1e-12 && q.velocity[1].abs() < 1e-12);
        for k in 0..50 {
            let t = k as f64 * 0.7;
            let o = c.at(t).centre;
            assert!(((o[0] - 1.0).hypot(o[1] - 1.0) - 2.0).abs() < 1e-12);
            // the velocity is the derivative of the position
            let h = 1e-5;
            let (a, b) = (c.at(t - h).centre, c.at(t + h).centre);
            let fd = [(b[0] - a[0]) / (2.0 * h), (b[1] - a[1]) / (2.0 * h)];
            let v = c.at(t).velocity;
            assert!((fd[0] - v[0]).abs() < 1e-8 && (fd[1] - v[1]).abs() < 1e-8);
        }
        // a negative rate turns clockwise
        let cw = Obstacle {
            path: Some(ObstaclePath::Circle {
                around: [1.0, 1.0],
                omega: -0.25,
            }),
            ..c
        };
        assert!(cw.at(1.0).centre[1] < 1.0);
        // static: where it is, at rest
        let s = Obstacle::fixed([2.0, -1.0], 0.3).at(123.0);
        assert_eq!((s.centre, s.velocity), ([2.0, -1.0], [0.0, 0.0]));
    }

    #[test]
    fn a_moving_discs_beta_agent_moves_as_the_projection_does() {
        // a robot driving straight (ω = 0: p(t) = p0 + v t̂ t exactly) past an
        // obstacle on a circle; p̂(t) the projection of p(t) on the disc at t
        let c = circle_obstacle();
        let robot = |t: f64| RobotState {
            x: -1.0 + 0.6 * t * 0.3f64.cos(),
            y: 2.5 + 0.6 * t * 0.3f64.sin(),
            theta: 0.3,
            v: 0.6,
            ..Default::default()
        };
        let proj = |t: f64| c.at(t).beta_agent(&robot(t), 0.2, BetaVelocity::Scaled).p;
        let h = 1e-5;
        for k in 0..30 {
            let t = k as f64 * 0.5;
            let (a, b) = (proj(t - h), proj(t + h));
            let fd = [(b[0] - a[0]) / (2.0 * h), (b[1] - a[1]) / (2.0 * h)];
            let disc = c.at(t);
            let sc = disc.beta_agent(&robot(t), 0.2, BetaVelocity::Scaled);
            let w = [sc.v * sc.theta.cos(), sc.v * sc.theta.sin()];
            assert!(
                (fd[0] - w[0]).abs() < 1e-7 && (fd[1] - w[1]).abs() < 1e-7,
                "t = {t}: fd {fd:?} vs w {w:?}"
            );
            // the tangential reading: the same normal part (the surface's
            // own normal motion n·Ȯ), the robot's unscaled tangential part
            let tg = disc.beta_agent(&robot(t), 0.2, BetaVelocity::Tangential);
            let wt = [tg.v * tg.theta.cos(), tg.v * tg.theta.sin()];
            let p = robot(t).p();
            let rho = (p[0] - disc.centre[0]).hypot(p[1] - disc.centre[1]);
            let n = [(p[0] - disc.centre[0]) / rho, (p[1] - disc.centre[1]) / rho];
            let nn = |v: [f64; 2]| v[0] * n[0] + v[1] * n[1];
            assert!((nn(wt) - nn(fd)).abs() < 1e-7);
            assert!((nn(wt) - nn(disc.velocity)).abs() < 1e-12);
            let rel = [
                0.6 * 0.3f64.cos() - disc.velocity[0],
                0.6 * 0.3f64.sin() - disc.velocity[1],
            ];
            let tan = [-n[1], n[0]];
            let dt = |v: [f64; 2]| v[0] * tan[0] + v[1] * tan[1];
            assert!((dt(wt) - dt(disc.velocity) - dt(rel)).abs() < 1e-12);
        }
        // the static disc's velocity is left as it was (no Ȯ term)
        let moving = Disc {
            velocity: [0.0, 0.4],
            ..Disc::fixed([0.0, 0.0], 1.0)
        };
        let s = robot(0.0);
        let b0 = Disc::fixed([0.0, 0.0], 1.0).beta_agent(&s, 0.2, BetaVelocity::Tangential);
        let b1 = moving.beta_agent(&s, 0.2, BetaVelocity::Tangential);
        assert_eq!(b0.p, b1.p);
        assert!(b0.v != b1.v);
    }
}
