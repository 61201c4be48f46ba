//! Obstacles and the β-agents they induce (SPEC §2, thesis §7).

use crate::body::Body;
use crate::model::RobotState;
use serde::{Deserialize, Serialize};

/// A disc obstacle with centre O_k and radius r_k.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Obstacle {
    #[serde(with = "crate::scenario::xy")]
    pub centre: [f64; 2],
    pub radius: f64,
}

/// How the β-agent's velocity is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BetaVelocity {
    /// **[decision]** A kinematic virtual robot moving along the surface: its
    /// velocity is the tangential projection `w = (I − n nᵀ) ṗ_i`.
    #[default]
    Tangential,
    /// Olfati-Saber's β-agent: `w = μ (I − n nᵀ) ṗ_i`, μ = r_k/‖p_i − O_k‖.
    Scaled,
}

/// Planar velocity ṗ of the centre of mass, from (4-7).
pub fn com_velocity(s: &RobotState, d: f64) -> [f64; 2] {
    let (sin, cos) = s.theta.sin_cos();
    [s.v * cos - d * s.omega * sin, s.v * sin + d * s.omega * cos]
}

impl Obstacle {
    /// Distance from a point to the obstacle surface (negative inside).
    pub fn clearance(&self, p: [f64; 2]) -> f64 {
        crate::grid::dist(p, self.centre) - self.radius
    }

    /// The β-agent induced for robot `s`:
    /// `p̂ = O + r (p − O)/‖p − O‖`, with velocity read per `mode`;
    /// `v̂ = ‖w‖`, `θ̂ = atan2(w_y, w_x)` (θ_i when ‖w‖ < 1e-9), `ω̂ = ω_i`.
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
        let dot = n[0] * pd[0] + n[1] * pd[1];
        let mut w = [pd[0] - dot * n[0], pd[1] - dot * n[1]];
        if mode == BetaVelocity::Scaled && dist > 0.0 {
            let mu = self.radius / dist;
            w = [mu * w[0], mu * w[1]];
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
        let o = Obstacle {
            centre: [13.0, 10.0],
            radius: 0.4,
        };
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
        let o = Obstacle {
            centre: [0.0, 0.0],
            radius: 1.0,
        };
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
}
