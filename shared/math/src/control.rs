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
pub use crate::safeguard::{LookaheadLinks, Safeguard};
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
    /// How many of the neighbours, at the start of the list, are linked
    /// robots: the look-ahead potential acts on those links only.
    pub links: usize,
}

/// Desired pseudo-acceleration u_i = [u_1i, u_2i] = v̇_p,i, (5-5)/(6-4)/(7-3),
/// with the safeguard's β-agent and degree rules but without its clamp;
/// the second value says whether those rules changed anything.
fn demanded(law: &Law, view: &View, (sin, cos): (f64, f64)) -> ([f64; 2], bool) {
    let me = view.own;
    let sg = &law.safeguard;
    let t = [cos, sin];
    let n = [-sin, cos];
    let mut g = [0.0, 0.0];
    let (mut cv, mut cw, mut cth, mut degree) = (0.0, 0.0, 0.0, 0.0);
    let mut acted = false;
    let len = view.neighbours.len();
    let first_repulsive = len - view.repulsive.min(len);
    let links = view.links.min(first_repulsive);
    for (j, nb) in view.neighbours.iter().enumerate() {
        let p_ij = [me.p[0] - nb.p[0], me.p[1] - nb.p[1]];
        let grad = if j >= first_repulsive {
            let (grad, attracting) = law.apf.repulsive_gradient(p_ij);
            acted |= attracting;
            grad
        } else if sg.lookahead_margin > 0.0 && j < links {
            let (grad, ahead) = lookahead_gradient(law, &me, (sin, cos), nb, p_ij);
            if ahead
                && sg.lookahead_links == LookaheadLinks::Lone
                && closes_a_triangle(law, &view.neighbours[..links], j)
            {
                // a link in a triangle may break without splitting the
                // flock: the law as it is
                law.apf.gradient(p_ij)
            } else {
                acted |= ahead;
                grad
            }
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

/// The look-ahead potential (docs/model.md §9): when a robot or leader
/// neighbour moving apart (in the potential's attracting part) would come
/// within `lookahead_margin` of the potential's bound (R_s) after one held
/// step h, ∂φ/∂p_i is taken at that margin, in the direction the pair will
/// have: a link that would jump over the barrier within one sample is
/// pulled by the barrier's value just inside it. The gradient at t_k
/// otherwise (the law as it is). Whether the look-ahead acted. `heading`:
/// (sin θ_i, cos θ_i).
fn lookahead_gradient(
    law: &Law,
    me: &Body,
    heading: (f64, f64),
    nb: &Body,
    p_ij: [f64; 2],
) -> ([f64; 2], bool) {
    let d = law.params.d;
    let h = law.safeguard.h;
    let cap = law.apf.bound_distance() - law.safeguard.lookahead_margin;
    // a pair that cannot reach the cap within one held step whatever its
    // headings (|ṗ| ≤ |v| + d |ω| for each end, and a margin far above the
    // rounding of what follows) gets the law as it is, as below, without
    // the sines and cosines of the neighbour's heading
    let now2 = p_ij[0] * p_ij[0] + p_ij[1] * p_ij[1];
    let reach = h * (me.v.abs() + nb.v.abs() + d.abs() * (me.omega.abs() + nb.omega.abs()));
    if h > 0.0 && (now2.sqrt() + reach) * (1.0 + 1e-9) + 1e-9 <= cap {
        return (law.apf.gradient(p_ij), false);
    }
    let (a, b) = (me.com_velocity_at(d, heading), nb.com_velocity(d));
    let mut q = [p_ij[0] + h * (a[0] - b[0]), p_ij[1] + h * (a[1] - b[1])];
    let (now, next) = (p_ij[0].hypot(p_ij[1]), q[0].hypot(q[1]));
    // only a pair that is moving apart where the potential already pulls
    // (beyond its minimum): the barrier's side of it
    if next <= now || h <= 0.0 || law.apf.dphi(law.apf.argument(p_ij)) <= 0.0 {
        return (law.apf.gradient(p_ij), false);
    }
    if next <= cap {
        // the step stays clear of the barrier: the law as it is
        return (law.apf.gradient(p_ij), false);
    }
    q = [q[0] * cap / next, q[1] * cap / next];
    let g = law.apf.gradient(q);
    if g[0].is_finite() && g[1].is_finite() {
        (g, true)
    } else {
        (law.apf.gradient(p_ij), false)
    }
}

/// Whether the link to linked neighbour `j` closes a triangle robot i can
/// see: another linked neighbour k lies within R_s (the potential's bound)
/// of j ([`LookaheadLinks::Lone`]).
fn closes_a_triangle(law: &Law, linked: &[Body], j: usize) -> bool {
    let r = law.apf.bound_distance();
    let pj = linked[j].p;
    linked
        .iter()
        .enumerate()
        .any(|(k, nb)| k != j && (nb.p[0] - pj[0]).hypot(nb.p[1] - pj[1]) < r)
}

/// Pseudo-acceleration u_i = v̇_p,i that robot i is driven with:
/// (5-5)/(6-4)/(7-3) under the safeguard (with [`Safeguard::OFF`], the
/// thesis's law itself).
pub fn acceleration(law: &Law, view: &View) -> [f64; 2] {
    limited(law, view, view.own.theta.sin_cos()).0
}

/// u_i after the safeguard's limits, u_i as demanded, and whether any part
/// of the safeguard acted.
fn limited(law: &Law, view: &View, heading: (f64, f64)) -> ([f64; 2], [f64; 2], bool) {
    let (u_demanded, acted) = demanded(law, view, heading);
    let (u, clamped) = law.safeguard.limit(u_demanded, view.own.v, view.own.omega);
    (u, u_demanded, acted || clamped)
}

/// The whole command of robot i: torques τ_i = B̃⁻¹ (M̃ u_i + Ṽ(ω_i) v_p,i),
/// (5-2), with u_i from [`acceleration`], and what the law demanded.
pub fn command(law: &Law, view: &View) -> Command {
    command_at(law, view, view.own.theta.sin_cos())
}

/// [`command`] with `heading` = (sin θ_i, cos θ_i) of the robot's own
/// heading given (the caller needs them for the dynamics at the same
/// state): the same bits.
pub fn command_at(law: &Law, view: &View, heading: (f64, f64)) -> Command {
    let (u, u_demanded, safeguarded) = limited(law, view, heading);
    Command {
        tau: computed_torque(u, view.own.v, view.own.omega, &law.params),
        u_demanded,
        safeguarded,
    }
}

/// Wheel torques τ_i = B̃⁻¹ (M̃ u_i + Ṽ(ω_i) v_p,i), (5-2) with u_i from
/// [`acceleration`].
pub fn torque(law: &Law, view: &View) -> Torque {
    command(law, view).tau
}

/// [`torque`] with (sin θ_i, cos θ_i) given, as [`command_at`].
pub fn torque_at(law: &Law, view: &View, heading: (f64, f64)) -> Torque {
    command_at(law, view, heading).tau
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
            links: 0,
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
            links: 0,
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
            links: 0,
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
            links: 0,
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
    fn the_look_ahead_acts_on_a_lone_link_and_leaves_a_link_in_a_triangle_alone() {
        // R_s = 3: neighbour j 1 cm inside it, moving away at 2 m/s, so one
        // held step (h = 10 ms) would take the pair 1 cm past R_s
        let j = Body {
            p: [2.99, 0.0],
            v: 2.0,
            ..Default::default()
        };
        // k: linked, at rest, within R_s of j (i, j, k is a triangle)
        let k = Body {
            p: [1.5, 0.2],
            ..Default::default()
        };
        let with = |margin: f64, links: LookaheadLinks| {
            let mut l = law();
            l.safeguard.h = 0.01;
            l.safeguard.lookahead_margin = margin;
            l.safeguard.lookahead_links = links;
            l
        };
        let u = |l: &Law, nbs: &[Body]| {
            let v = View {
                own: Body::default(),
                neighbours: nbs,
                leader_broadcast: None,
                repulsive: 0,
                links: nbs.len(),
            };
            (acceleration(l, &v), command(l, &v).safeguarded)
        };
        let plain = with(0.0, LookaheadLinks::All);
        let (all, lone) = (
            with(0.001, LookaheadLinks::All),
            with(0.001, LookaheadLinks::Lone),
        );
        // alone with j: the link is lone, both modes pull by the barrier's
        // value 1 mm inside R_s (harder than at t_k, towards j: +x)
        let (u0, acted0) = u(&plain, &[j]);
        let (ua, acted_a) = u(&all, &[j]);
        assert!(!acted0 && acted_a);
        assert!(ua[0] > u0[0], "{ua:?} against {u0:?}");
        assert_eq!(u(&lone, &[j]), (ua, true));
        // with k closing the triangle: `all` still acts, `lone` is the law
        // as it is, to the bit
        let (t0, _) = u(&plain, &[j, k]);
        let (ta, acted_ta) = u(&all, &[j, k]);
        assert!(acted_ta && ta != t0);
        assert_eq!(u(&lone, &[j, k]), (t0, false));
        // k beyond R_s of j: no triangle, `lone` acts again
        let far_k = Body {
            p: [-0.5, 0.0],
            ..Default::default()
        };
        assert_eq!(u(&lone, &[j, far_k]), u(&all, &[j, far_k]));
        assert!(u(&lone, &[j, far_k]).1);
    }

    #[test]
    fn the_clamp_bounds_what_the_pole_demands_and_says_so() {
        let nb = near_r_s();
        let v = View {
            own: Body::default(),
            neighbours: &nb,
            leader_broadcast: None,
            repulsive: 0,
            links: 0,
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
        assert_eq!(
            c.u_demanded, free.u_demanded,
            "the demand is reported unclamped"
        );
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
                links: 0,
            };
            command(&l, &v)
        };
        // far: APF-2 attracts (u_1 > 0 towards the neighbour at +x); repulsive-only drops it
        assert!(at(0, &nb).u_demanded[0] > 0.0);
        let c = at(1, &nb);
        assert_eq!(c.u_demanded, [0.0, 0.0]);
        assert!(
            c.safeguarded,
            "dropping an attraction is the safeguard acting"
        );
        // close: the repulsion is kept whole
        let close = [Body {
            p: [0.5, 0.0],
            ..Default::default()
        }];
        assert!(at(1, &close).u_demanded[0] < 0.0);
        assert_eq!(at(1, &close).u_demanded, at(0, &close).u_demanded);
    }

    /// Φ(p_i) = Σ_j φ(p_i − p_j) written out here from Definitions 4-6 (not
    /// with the crate's potential code), for a finite difference.
    fn phi_sum_independent(apf2: bool, p_i: [f64; 2], others: &[Body]) -> f64 {
        let eps = 0.2f64;
        let sigma = |x: f64| ((1.0 + eps * x * x).sqrt() - 1.0) / eps;
        others
            .iter()
            .map(|b| {
                let x = (p_i[0] - b.p[0]).hypot(p_i[1] - b.p[1]);
                if apf2 {
                    // φ(s) = 1/s² − ln(R_σ² − s²), s = ‖p_ij‖_σ, R_σ = ‖3‖_σ
                    let (s, rs) = (sigma(x), sigma(3.0));
                    1.0 / (s * s) - (rs * rs - s * s).ln()
                } else {
                    // Definition 5, Euclidean: r = 2L + r_t = 0.45, R = R_s = 3, c = R²/Q
                    let (r, big_r) = (2.0 * 0.2 + 0.05, 3.0);
                    let c = big_r * big_r / 20000.0;
                    let (a, b) = (x * x - r * r, big_r * big_r - x * x);
                    a / (b + c) + b / (a + c)
                }
            })
            .sum()
    }

    /// −γ_φ ∇_{p_i}Φ projected on the heading t and the normal n, by
    /// central differences of [`phi_sum_independent`].
    fn fd_potential_term(apf2: bool, own: &Body, others: &[Body], gamma_phi: f64) -> [f64; 2] {
        let h = 1e-6;
        let f =
            |dx: f64, dy: f64| phi_sum_independent(apf2, [own.p[0] + dx, own.p[1] + dy], others);
        let g = [
            (f(h, 0.0) - f(-h, 0.0)) / (2.0 * h),
            (f(0.0, h) - f(0.0, -h)) / (2.0 * h),
        ];
        let (sin, cos) = own.theta.sin_cos();
        [
            -gamma_phi * (g[0] * cos + g[1] * sin),
            -gamma_phi * (-g[0] * sin + g[1] * cos),
        ]
    }

    #[test]
    fn the_potential_term_is_minus_gamma_phi_times_the_gradient_of_phi() {
        // neighbours off the APF-1 minimum (x₀ = √((R² + r²)/2) ≈ 2.145 m):
        // one too close (1.5 m), one too far (2.55 m), one at 2.9 m; all with
        // the robot's own v, ω, θ, so the consensus terms vanish and u is the
        // potential term alone
        let own = Body {
            p: [0.4, -0.2],
            theta: 0.7,
            v: 0.3,
            omega: 0.1,
        };
        let at = |dx: f64, dy: f64| Body {
            p: [own.p[0] + dx, own.p[1] + dy],
            ..own
        };
        let nb = [at(1.2, 0.9), at(-2.3, 1.1), at(0.5, -2.8566)];
        for apf2 in [false, true] {
            for gamma_phi in [1.0, 1.7, 0.25] {
                let mut l = if apf2 {
                    apf2_law(Safeguard::OFF)
                } else {
                    law()
                };
                l.gains.gamma_phi = gamma_phi;
                let v = View {
                    own,
                    neighbours: &nb,
                    leader_broadcast: None,
                    repulsive: 0,
                    links: nb.len(),
                };
                let u = acceleration(&l, &v);
                let want = fd_potential_term(apf2, &own, &nb, gamma_phi);
                for k in 0..2 {
                    assert!(
                        (u[k] - want[k]).abs() <= 1e-6 * want[k].abs().max(1.0),
                        "APF-2 {apf2}, γ_φ {gamma_phi}: u {u:?}, finite difference {want:?}"
                    );
                }
                assert!(want[0].abs() > 0.1 && want[1].abs() > 0.1, "{want:?}");
            }
        }
    }

    #[test]
    fn the_potential_pushes_a_too_close_neighbour_away_and_pulls_a_far_one() {
        // the robot heads along +x; one neighbour straight ahead, at rest like it
        let l = law();
        let u_at = |d: f64| {
            let nb = [Body {
                p: [d, 0.0],
                ..Default::default()
            }];
            let v = View {
                own: Body::default(),
                neighbours: &nb,
                leader_broadcast: None,
                repulsive: 0,
                links: 1,
            };
            (
                acceleration(&l, &v),
                fd_potential_term(false, &Body::default(), &nb, 1.0),
            )
        };
        let x0 = l.apf.apf1_minimum().unwrap();
        assert!((x0 - ((9.0f64 + 0.45 * 0.45) / 2.0).sqrt()).abs() < 1e-12);
        for d in [0.6, 1.0, 2.0] {
            let (u, fd) = u_at(d);
            assert!(u[0] < 0.0, "{d} m ahead is too close: back off, {u:?}");
            assert!(
                u[1].abs() < 1e-9,
                "no turn for a neighbour straight ahead: {u:?}"
            );
            assert!(
                (u[0] - fd[0]).abs() <= 1e-6 * fd[0].abs().max(1.0),
                "{u:?} {fd:?}"
            );
        }
        for d in [2.3, 2.8, 2.99] {
            let (u, fd) = u_at(d);
            assert!(u[0] > 0.0, "{d} m ahead is too far: close up, {u:?}");
            assert!(
                (u[0] - fd[0]).abs() <= 1e-6 * fd[0].abs().max(1.0),
                "{u:?} {fd:?}"
            );
        }
        // at the minimum itself the potential is flat
        let (u, _) = u_at(x0);
        assert!(u[0].abs() < 1e-9, "{u:?}");
        // the term grows as the neighbour nears the barrier at R_s
        assert!(u_at(2.99).0[0] > 10.0 * u_at(2.3).0[0]);
        // a neighbour to the left (+y) that is too far turns the robot left
        let nb = [Body {
            p: [0.0, 2.8],
            ..Default::default()
        }];
        let v = View {
            own: Body::default(),
            neighbours: &nb,
            leader_broadcast: None,
            repulsive: 0,
            links: 1,
        };
        let u = acceleration(&l, &v);
        assert!(u[1] > 0.0 && u[0].abs() < 1e-9, "{u:?}");
    }

    /// The look-ahead gradient as it was written before its shortcut for
    /// pairs that cannot reach the cap (the reference of the next test).
    fn lookahead_unpruned(law: &Law, me: &Body, nb: &Body, p_ij: [f64; 2]) -> ([f64; 2], bool) {
        let (d, h) = (law.params.d, law.safeguard.h);
        let (a, b) = (me.com_velocity(d), nb.com_velocity(d));
        let mut q = [p_ij[0] + h * (a[0] - b[0]), p_ij[1] + h * (a[1] - b[1])];
        let (now, next) = (p_ij[0].hypot(p_ij[1]), q[0].hypot(q[1]));
        if next <= now || h <= 0.0 || law.apf.dphi(law.apf.argument(p_ij)) <= 0.0 {
            return (law.apf.gradient(p_ij), false);
        }
        let cap = law.apf.bound_distance() - law.safeguard.lookahead_margin;
        if next <= cap {
            return (law.apf.gradient(p_ij), false);
        }
        q = [q[0] * cap / next, q[1] * cap / next];
        let g = law.apf.gradient(q);
        if g[0].is_finite() && g[1].is_finite() {
            (g, true)
        } else {
            (law.apf.gradient(p_ij), false)
        }
    }

    #[test]
    fn the_look_ahead_shortcut_changes_no_bit() {
        let mut rng = crate::random::SplitMix64::new(99);
        let mut acted = 0;
        for case in 0..20_000 {
            let mut l = if case % 2 == 0 {
                law()
            } else {
                apf2_law(Safeguard::OFF)
            };
            l.safeguard.h = [0.01, 0.05, 0.0][case % 3];
            l.safeguard.lookahead_margin = [0.001, 0.05][case % 2];
            let body = |rng: &mut crate::random::SplitMix64, p: [f64; 2]| Body {
                p,
                theta: rng.heading(),
                v: rng.symmetric(3.0),
                omega: rng.symmetric(4.0),
            };
            let me = body(&mut rng, [0.0, 0.0]);
            // distances up to R_s, many near it where the look-ahead acts
            let r = if case % 4 == 0 {
                3.0 * rng.next_f64()
            } else {
                3.0 - 0.1 * rng.next_f64()
            };
            let a = rng.heading();
            let nb = body(&mut rng, [r * a.cos(), r * a.sin()]);
            let p_ij = [me.p[0] - nb.p[0], me.p[1] - nb.p[1]];
            let got = lookahead_gradient(&l, &me, me.theta.sin_cos(), &nb, p_ij);
            let want = lookahead_unpruned(&l, &me, &nb, p_ij);
            assert_eq!(
                (got.0.map(f64::to_bits), got.1),
                (want.0.map(f64::to_bits), want.1),
                "case {case}"
            );
            acted += got.1 as u32;
        }
        assert!(acted > 100, "the look-ahead acted in {acted} cases only");
    }
}
