//! The control laws of algorithms 1, 2 and 3 (SPEC §4) as one pure function
//! from what robot i sees to its wheel torques.
//!
//! The agent process and the in-process engine both call [`torque`]; nothing
//! here does I/O or keeps state, so a lockstep multi-process run and an
//! in-process run give the same trajectory to the last bit.

use crate::angle::wrap;
use crate::body::Body;
use crate::model::{computed_torque, Torque};
use crate::params::RobotParams;
use crate::potential::Apf;
pub use crate::safeguard::Safeguard;
use crate::sigma::sigma_norm;
use serde::{Deserialize, Serialize};

/// Which of the thesis's algorithms a scenario runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Algorithm {
    /// Algorithm 1, flocking (5-5): neighbours are the linked robots.
    Flocking,
    /// Algorithm 2, virtual-leader following (6-4): linked robots and the
    /// leader while it is within R_s.
    Leader,
    /// Algorithm 3, obstacle avoidance (7-3): linked robots, the leader and
    /// the β-agents, plus the navigation term towards the broadcast p_0.
    Obstacle,
}

impl Algorithm {
    pub fn has_leader(self) -> bool {
        !matches!(self, Algorithm::Flocking)
    }
    pub fn number(self) -> u32 {
        match self {
            Algorithm::Flocking => 1,
            Algorithm::Leader => 2,
            Algorithm::Obstacle => 3,
        }
    }
}

/// Control gains γ (SPEC §4; names as in the scenario file).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    pub gamma_phi: f64,
    pub gamma_v: f64,
    pub gamma_omega: f64,
    pub gamma_theta: f64,
    #[serde(default)]
    pub gamma_rt: f64,
    #[serde(default)]
    pub gamma_rn: f64,
}

/// Everything the control law needs besides what the robot sees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Law {
    pub apf: Apf,
    pub gains: Gains,
    /// ε of the σ-norm used for the weights a_ij = ‖p_ij‖_σ.
    pub epsilon: f64,
    /// **[decision]** wrap heading differences into (−π, π]; `false` is the
    /// literal reading (raw differences).
    pub heading_wrap: bool,
    /// Multiply the navigation term by Σ_j a_ij as (7-3) prints it; the
    /// **[decision]** is `false`.
    pub navigation_degree_factor: bool,
    /// The robot's own parameters, for computed torque (5-2).
    pub params: RobotParams,
    /// The sampled-data safeguard (docs/model.md §9); [`Safeguard::OFF`]
    /// is the law as the thesis writes it.
    pub safeguard: Safeguard,
}

/// What the control law computed for one robot at one step, with what it
/// demanded before the safeguard (for the run's report).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// The wheel torques [τ_R, τ_L] to apply \[N·m\].
    pub tau: Torque,
    /// u_i as the law demanded it, before any clamp.
    pub u_demanded: [f64; 2],
    /// Whether any part of the safeguard changed the torque.
    pub safeguarded: bool,
}

/// What robot i sees at step k.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    /// Its own state.
    pub own: Body,
    /// Its neighbours (robots, leader, β-agents alike), in the world's order.
    pub neighbours: &'a [Body],
    /// The leader's broadcast position p_0 (algorithm 3 only).
    pub leader_broadcast: Option<[f64; 2]>,
    /// How many of the neighbours, at the end of the list, act by their
    /// repulsion only (β-agents the world marks so: a lost robot's always,
    /// an obstacle's under `safeguard.beta = "repulsive"`).
    pub repulsive: usize,
}

/// Desired pseudo-acceleration u_i = [u_1i, u_2i] = v̇_p,i, (5-5)/(6-4)/(7-3),
/// with the safeguard's β-agent and degree rules but without its clamp;
/// the second value says whether those rules changed anything.
fn demanded(law: &Law, view: &View) -> ([f64; 2], bool) {
    let me = view.own;
    let sg = &law.safeguard;
    let (sin, cos) = me.theta.sin_cos();
    let t = [cos, sin];
    let n = [-sin, cos];
    let mut g = [0.0, 0.0];
    let (mut cv, mut cw, mut cth, mut degree) = (0.0, 0.0, 0.0, 0.0);
    let mut acted = false;
    let first_repulsive = view.neighbours.len() - view.repulsive.min(view.neighbours.len());
    for (j, nb) in view.neighbours.iter().enumerate() {
        let p_ij = [me.p[0] - nb.p[0], me.p[1] - nb.p[1]];
        let grad = if j >= first_repulsive {
            let (grad, attracting) = law.apf.repulsive_gradient(p_ij);
            acted |= attracting;
            grad
        } else {
            law.apf.gradient(p_ij)
        };
        g[0] += grad[0];
        g[1] += grad[1];
        let a = sigma_norm(p_ij, law.epsilon);
        degree += a;
        cv += a * (me.v - nb.v);
        cw += a * (me.omega - nb.omega);
        let dth = me.theta - nb.theta;
        cth += a * if law.heading_wrap { wrap(dth) } else { dth };
    }
    if degree > sg.max_degree {
        // scale every consensus weight of robot i by the same factor
        let s = sg.max_degree / degree;
        cv *= s;
        cw *= s;
        cth *= s;
        acted = true;
    }
    let k = &law.gains;
    let mut u1 = -k.gamma_phi * (g[0] * t[0] + g[1] * t[1]) - k.gamma_v * cv;
    let mut u2 =
        -k.gamma_phi * (g[0] * n[0] + g[1] * n[1]) - k.gamma_omega * cw - k.gamma_theta * cth;
    if let Some(p0) = view.leader_broadcast {
        let f = if law.navigation_degree_factor {
            degree
        } else {
            1.0
        };
        let e = [me.p[0] - p0[0], me.p[1] - p0[1]];
        u1 -= k.gamma_rt * f * (e[0] * t[0] + e[1] * t[1]);
        u2 -= k.gamma_rn * f * (e[0] * n[0] + e[1] * n[1]);
    }
    ([u1, u2], acted)
}

/// Pseudo-acceleration u_i = v̇_p,i that robot i is driven with:
/// (5-5)/(6-4)/(7-3) under the safeguard (with [`Safeguard::OFF`], the
/// thesis's law itself).
pub fn acceleration(law: &Law, view: &View) -> [f64; 2] {
    let (u, _) = demanded(law, view);
    law.safeguard.limit(u, view.own.v, view.own.omega).0
}

/// The whole command of robot i: torques τ_i = B̃⁻¹ (M̃ u_i + Ṽ(ω_i) v_p,i),
/// (5-2), with u_i from [`acceleration`], and what the law demanded.
pub fn command(law: &Law, view: &View) -> Command {
    let (u_demanded, acted) = demanded(law, view);
    let (u, clamped) = law.safeguard.limit(u_demanded, view.own.v, view.own.omega);
    Command {
        tau: computed_torque(u, view.own.v, view.own.omega, &law.params),
        u_demanded,
        safeguarded: acted || clamped,
    }
}

/// Wheel torques τ_i = B̃⁻¹ (M̃ u_i + Ṽ(ω_i) v_p,i), (5-2) with u_i from
/// [`acceleration`].
pub fn torque(law: &Law, view: &View) -> Torque {
    command(law, view).tau
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::potential::Apf1Argument;

    fn law() -> Law {
        Law {
            apf: Apf::apf1(0.05, 20000.0, 3.0, 0.2, 0.2, Apf1Argument::Euclidean),
            gains: Gains {
                gamma_phi: 1.0,
                gamma_v: 2.0,
                gamma_omega: 2.0,
                gamma_theta: 2.0,
                gamma_rt: 15.0,
                gamma_rn: 10.0,
            },
            epsilon: 0.2,
            heading_wrap: true,
            navigation_degree_factor: false,
            params: RobotParams::default(),
            safeguard: Safeguard::OFF,
        }
    }

    #[test]
    fn alone_at_rest_nothing_happens() {
        let v = View {
            own: Body::default(),
            neighbours: &[],
            leader_broadcast: None,
            repulsive: 0,
        };
        assert_eq!(acceleration(&law(), &v), [0.0, 0.0]);
        assert_eq!(torque(&law(), &v), [0.0, 0.0]);
    }

    #[test]
    fn consensus_terms_pull_towards_the_neighbour() {
        let nb = [Body {
            p: [2.145, 0.0],
            theta: 0.5,
            v: 1.0,
            omega: 0.3,
        }];
        let v = View {
            own: Body::default(),
            neighbours: &nb,
            leader_broadcast: None,
            repulsive: 0,
        };
        let u = acceleration(&law(), &v);
        assert!(u[0] > 0.0, "speeds up towards the neighbour's speed");
        assert!(
            u[1] > 0.0,
            "turns towards the neighbour's heading and yaw rate"
        );
    }

    #[test]
    fn heading_differences_are_wrapped_unless_literal() {
        let nb = [Body {
            p: [2.145, 0.0],
            theta: -3.0,
            v: 0.0,
            omega: 0.0,
        }];
        let own = Body {
            theta: 3.0,
            ..Default::default()
        };
        let v = View {
            own,
            neighbours: &nb,
            leader_broadcast: None,
            repulsive: 0,
        };
        let mut l = law();
        l.gains.gamma_phi = 0.0;
        // wrapped: 3 − (−3) = 6 → 6 − 2π ≈ −0.28: turn left (positive)
        assert!(acceleration(&l, &v)[1] > 0.0);
        l.heading_wrap = false;
        assert!(acceleration(&l, &v)[1] < 0.0);
    }

    #[test]
    fn navigation_term_and_its_degree_factor() {
        let nb = [Body {
            p: [2.0, 0.0],
            ..Default::default()
        }];
        let own = Body::default();
        let mut l = law();
        l.gains.gamma_phi = 0.0;
        let v = View {
            own,
            neighbours: &nb,
            leader_broadcast: Some([-1.0, 0.0]),
            repulsive: 0,
        };
        let u = acceleration(&l, &v);
        assert!((u[0] - (-15.0)).abs() < 1e-12, "{u:?}");
        l.navigation_degree_factor = true;
        let deg = sigma_norm([-2.0, 0.0], 0.2);
        let u2 = acceleration(&l, &v);
        assert!((u2[0] - (-15.0 * deg)).abs() < 1e-12);
    }

    /// A law whose potential term matters: APF-2, and a neighbour near R_s
    /// where its pole is (the case the safeguard is for).
    fn apf2_law(safeguard: Safeguard) -> Law {
        let mut l = law();
        l.apf = Apf::apf2(3.0, 0.2, crate::potential::Apf2Bound::Sigma);
        l.safeguard = safeguard;
        l
    }

    fn near_r_s() -> [Body; 1] {
        [Body {
            p: [2.99999, 0.0],
            ..Default::default()
        }]
    }

    #[test]
    fn the_clamp_bounds_what_the_pole_demands_and_says_so() {
        let nb = near_r_s();
        let v = View {
            own: Body::default(),
            neighbours: &nb,
            leader_broadcast: None,
            repulsive: 0,
        };
        let free = command(&apf2_law(Safeguard::OFF), &v);
        assert!(free.u_demanded[0] > 3000.0, "{free:?}");
        assert!(!free.safeguarded);
        let sg = Safeguard {
            max_acceleration: 3000.0,
            ..Safeguard::OFF
        };
        let c = command(&apf2_law(sg), &v);
        assert!(c.safeguarded);
        assert_eq!(c.u_demanded, free.u_demanded, "the demand is reported unclamped");
        assert_eq!(acceleration(&apf2_law(sg), &v)[0], 3000.0);
        assert!(c.tau[0].abs() < free.tau[0].abs());
        // where the law demands little, the clamp changes nothing, to the bit
        let calm = [Body {
            p: [1.5, 0.3],
            v: 0.2,
            ..Default::default()
        }];
        let v2 = View {
            neighbours: &calm,
            ..v
        };
        let a = command(&apf2_law(sg), &v2);
        assert!(!a.safeguarded);
        assert_eq!(a.tau, command(&apf2_law(Safeguard::OFF), &v2).tau);
    }

    #[test]
    fn the_speed_limits_stop_one_held_step_short_of_the_top_speed() {
        let sg = Safeguard {
            max_velocity: [10.0, 30.0],
            h: 0.01,
            ..Safeguard::OFF
        };
        let (u, acted) = sg.limit([500.0, -5000.0], 9.0, -29.0);
        assert!(acted);
        assert!((9.0 + 0.01 * u[0] - 10.0).abs() < 1e-12, "{u:?}");
        assert!((-29.0 + 0.01 * u[1] + 30.0).abs() < 1e-12, "{u:?}");
        // braking from above the limit is never held back
        let (u, _) = sg.limit([-50.0, 50.0], 12.0, -31.0);
        assert_eq!(u, [-50.0, 50.0]);
        // and a NaN demand stays NaN, for the world's guard to see
        let (u, _) = sg.limit([f64::NAN, 0.0], 0.0, 0.0);
        assert!(u[0].is_nan());
    }

    #[test]
    fn repulsive_neighbours_push_but_never_pull() {
        let nb = near_r_s();
        let l = apf2_law(Safeguard::OFF);
        let at = |repulsive: usize, nb: &[Body]| {
            let v = View {
                own: Body::default(),
                neighbours: nb,
                leader_broadcast: None,
                repulsive,
            };
            command(&l, &v)
        };
        // far: APF-2 attracts (u_1 > 0 towards the neighbour at +x); repulsive-only drops it
        assert!(at(0, &nb).u_demanded[0] > 0.0);
        let c = at(1, &nb);
        assert_eq!(c.u_demanded, [0.0, 0.0]);
        assert!(c.safeguarded, "dropping an attraction is the safeguard acting");
        // close: the repulsion is kept whole
        let close = [Body {
            p: [0.5, 0.0],
            ..Default::default()
        }];
        assert!(at(1, &close).u_demanded[0] < 0.0);
        assert_eq!(at(1, &close).u_demanded, at(0, &close).u_demanded);
    }
}
