//! Metrics of a flock (SPEC §7, thesis §5-3 after Olfati-Saber), as pure
//! functions of a configuration, and their accumulation over a run.

use crate::angle::{circular_mean, wrap};
use crate::body::Body;
use serde::{Deserialize, Serialize};

/// How the relative connectivity C(t) is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ConnectivityMeasure {
    /// **[decision]** `rank(L)/(N − 1)` = (N − components)/(N − 1).
    #[default]
    Laplacian,
    /// The literal §5-3 formula `rank(A)/(N − 1)` with the weighted adjacency
    /// matrix (O(N³); meant for the thesis's 10 robots). Can exceed 1.
    Adjacency,
}

/// Number of connected components of the graph on `n` nodes (those with
/// `active[i]`) with the given edges.
pub fn components(n: usize, active: &[bool], edges: impl Iterator<Item = (usize, usize)>) -> usize {
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    let mut comps = active.iter().filter(|&&a| a).count();
    for (i, j) in edges {
        let (a, b) = (find(&mut parent, i as u32), find(&mut parent, j as u32));
        if a != b {
            parent[a as usize] = b;
            comps -= 1;
        }
    }
    comps
}

/// C(t) = rank(L)/(N − 1) = (N − components)/(N − 1); 1 for a single robot.
pub fn relative_connectivity(n_active: usize, components: usize) -> f64 {
    if n_active <= 1 {
        1.0
    } else {
        (n_active - components) as f64 / (n_active - 1) as f64
    }
}

/// The literal reading: rank of the weighted adjacency matrix over N − 1.
pub fn adjacency_rank_connectivity(n: usize, weighted_edges: &[(usize, usize, f64)]) -> f64 {
    if n <= 1 {
        return 1.0;
    }
    let mut a = nalgebra::DMatrix::<f64>::zeros(n, n);
    for &(i, j, w) in weighted_edges {
        a[(i, j)] = w;
        a[(j, i)] = w;
    }
    let rank = a.rank(1e-9);
    rank as f64 / (n - 1) as f64
}

/// Cohesive radius R(t) = max_i ‖p_i − p_c‖, p_c the mean position.
pub fn cohesive_radius(points: impl Iterator<Item = [f64; 2]> + Clone) -> f64 {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
    for p in points.clone() {
        sx += p[0];
        sy += p[1];
        n += 1;
    }
    if n == 0 {
        return 0.0;
    }
    let c = [sx / n as f64, sy / n as f64];
    points.map(|p| crate::grid::dist(p, c)).fold(0.0, f64::max)
}

/// Consensus errors (max over robots) of speed, yaw rate and heading.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConsensusErrors {
    pub v: f64,
    pub omega: f64,
    pub theta: f64,
}

impl ConsensusErrors {
    pub fn max(&self) -> f64 {
        self.v.max(self.omega).max(self.theta)
    }
    pub fn all_below(&self, tol: f64) -> bool {
        self.v < tol && self.omega < tol && self.theta < tol
    }
}

/// Errors against the flock's own means: max_i |v_i − v̄|, max_i |ω_i − ω̄|,
/// max_i |wrap(θ_i − θ̄)| with θ̄ the circular mean.
pub fn flock_consensus<'a>(bodies: impl Iterator<Item = &'a Body> + Clone) -> ConsensusErrors {
    let n = bodies.clone().count().max(1) as f64;
    let vbar = bodies.clone().map(|b| b.v).sum::<f64>() / n;
    let wbar = bodies.clone().map(|b| b.omega).sum::<f64>() / n;
    let tbar = circular_mean(bodies.clone().map(|b| b.theta));
    against(bodies, vbar, wbar, tbar)
}

/// Errors against a reference (the leader's v, ω, θ).
pub fn leader_consensus<'a>(
    bodies: impl Iterator<Item = &'a Body> + Clone,
    leader: &Body,
) -> ConsensusErrors {
    against(bodies, leader.v, leader.omega, leader.theta)
}

fn against<'a>(bodies: impl Iterator<Item = &'a Body>, v: f64, w: f64, th: f64) -> ConsensusErrors {
    let mut e = ConsensusErrors {
        v: 0.0,
        omega: 0.0,
        theta: 0.0,
    };
    for b in bodies {
        e.v = e.v.max((b.v - v).abs());
        e.omega = e.omega.max((b.omega - w).abs());
        e.theta = e.theta.max(wrap(b.theta - th).abs());
    }
    e
}

/// Tracks the first time after which a condition holds at every later step.
#[derive(Debug, Clone, Copy, Default)]
pub struct SettleTime {
    since: Option<f64>,
}

impl SettleTime {
    pub fn observe(&mut self, t: f64, holds: bool) {
        if !holds {
            self.since = None;
        } else if self.since.is_none() {
            self.since = Some(t);
        }
    }
    /// The time from which the condition has held up to the last observation.
    pub fn time(&self) -> Option<f64> {
        self.since
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn connectivity_of_two_components() {
        // 0-1-2 and 3-4: two components among 5
        let active = vec![true; 5];
        let e = [(0, 1), (1, 2), (3, 4)];
        let c = components(5, &active, e.iter().copied());
        assert_eq!(c, 2);
        assert!((relative_connectivity(5, c) - 3.0 / 4.0).abs() < 1e-15);
        // joined: connected
        let e2 = [(0, 1), (1, 2), (3, 4), (2, 3)];
        assert_eq!(components(5, &active, e2.iter().copied()), 1);
        assert_eq!(relative_connectivity(5, 1), 1.0);
        // an inactive robot does not count
        let act = vec![true, true, true, false, false];
        assert_eq!(components(5, &act, e[..2].iter().copied()), 1);
    }

    #[test]
    fn relative_connectivity_of_hand_computed_graphs() {
        // C = rank(L)/(N − 1) = (N − components)/(N − 1), components counted
        // by hand for each drawing
        let all = |n| vec![true; n];
        type Case<'a> = (usize, &'a [(usize, usize)], usize);
        let cases: &[Case] = &[
            // no edge: every robot alone
            (4, &[], 4),
            // a path 0-1-2-3
            (4, &[(0, 1), (1, 2), (2, 3)], 1),
            // a triangle 0-1-2 and an isolated 3
            (4, &[(0, 1), (1, 2), (2, 0)], 2),
            // two pairs and an isolated 4, with repeated and reversed edges
            (5, &[(0, 1), (1, 0), (2, 3), (3, 2), (0, 1)], 3),
            // a star around 5
            (6, &[(5, 0), (5, 1), (5, 2), (5, 3), (5, 4)], 1),
            // cycle 0-1-2-3-0 plus a self-loop on 4
            (5, &[(0, 1), (1, 2), (2, 3), (3, 0), (4, 4)], 2),
        ];
        for &(n, e, comps) in cases {
            let c = components(n, &all(n), e.iter().copied());
            assert_eq!(c, comps, "{n} nodes, edges {e:?}");
        }
        let c = |n: usize, e: &[(usize, usize)]| {
            relative_connectivity(n, components(n, &all(n), e.iter().copied()))
        };
        assert_eq!(c(4, &[]), 0.0);
        assert_eq!(c(4, &[(0, 1), (1, 2), (2, 3)]), 1.0);
        assert!((c(4, &[(0, 1), (1, 2), (2, 0)]) - 2.0 / 3.0).abs() < 1e-15);
        assert!((c(5, &[(0, 1), (2, 3)]) - 2.0 / 4.0).abs() < 1e-15);
        // a single robot, or none, is connected by definition
        assert_eq!(relative_connectivity(1, 1), 1.0);
        assert_eq!(relative_connectivity(0, 0), 1.0);
        // inactive robots (frozen agents) are neither nodes nor components:
        // 0-1 and 3-4 with 2 inactive are two components among 4
        let act = [true, true, false, true, true];
        assert_eq!(components(5, &act, [(0, 1), (3, 4)].into_iter()), 2);
        assert!((relative_connectivity(4, 2) - 2.0 / 3.0).abs() < 1e-15);
    }

    #[test]
    fn adjacency_rank_connectivity_of_hand_computed_graphs() {
        // the literal rank(A)/(N − 1), ranks of A worked out by hand:
        // - path 0-1-2 (weights a, b): A = [[0,a,0],[a,0,b],[0,b,0]] has rows
        //   1 and 3 parallel, so rank 2: C = 2/2 = 1
        let c = adjacency_rank_connectivity(3, &[(0, 1, 0.5), (1, 2, 1.2)]);
        assert!((c - 1.0).abs() < 1e-12, "{c}");
        // - two disjoint edges 0-1, 2-3: A is block diagonal of two
        //   [[0,w],[w,0]] blocks, each of rank 2: rank 4, C = 4/3 > 1
        let c = adjacency_rank_connectivity(4, &[(0, 1, 0.3), (2, 3, 0.7)]);
        assert!((c - 4.0 / 3.0).abs() < 1e-12, "{c}");
        // (the Laplacian reading says 2 components: C = 2/3)
        let comps = components(4, &[true; 4], [(0, 1), (2, 3)].into_iter());
        assert!((relative_connectivity(4, comps) - 2.0 / 3.0).abs() < 1e-15);
        // - triangle with equal weights: A = w(J − I), eigenvalues 2w, −w,
        //   −w: rank 3, C = 3/2
        let c = adjacency_rank_connectivity(3, &[(0, 1, 0.4), (1, 2, 0.4), (2, 0, 0.4)]);
        assert!((c - 1.5).abs() < 1e-12, "{c}");
        // - path 0-1-2 and 3-4 (the earlier drawing): rank 2 + 2 = 4, C = 1
        let e = [(0, 1, 0.5), (1, 2, 1.2), (3, 4, 0.9)];
        let c = adjacency_rank_connectivity(5, &e);
        assert!((c - 1.0).abs() < 1e-12, "{c}");
        // - no edge: A = 0, rank 0
        assert_eq!(adjacency_rank_connectivity(3, &[]), 0.0);
        assert_eq!(adjacency_rank_connectivity(1, &[]), 1.0);
    }

    #[test]
    fn cohesive_radius_of_a_square() {
        let pts = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];
        let r = cohesive_radius(pts.iter().copied());
        assert!((r - 2f64.sqrt()).abs() < 1e-15);
        let pts = [[0.0, 0.0], [4.0, 0.0], [1.0, 0.0], [1.0, 0.0]];
        assert!((cohesive_radius(pts.iter().copied()) - 2.5).abs() < 1e-15);
    }

    #[test]
    fn consensus_errors() {
        let b = |v, w, th| Body {
            p: [0.0, 0.0],
            theta: th,
            v,
            omega: w,
        };
        let flock = [b(1.0, 0.1, 3.1), b(3.0, -0.1, -3.1)];
        let e = flock_consensus(flock.iter());
        assert!((e.v - 1.0).abs() < 1e-15);
        assert!((e.omega - 0.1).abs() < 1e-15);
        // headings either side of the cut are close: error ~0.04, not ~3
        assert!(e.theta < 0.05, "{e:?}");
        let l = b(2.0, 0.0, 3.0);
        let el = leader_consensus(flock.iter(), &l);
        assert!((el.v - 1.0).abs() < 1e-15);
        assert!((el.theta - (2.0 * std::f64::consts::PI - 6.1)).abs() < 1e-12);
    }

    #[test]
    fn settle_time_resets_on_violation() {
        let mut s = SettleTime::default();
        s.observe(0.0, false);
        s.observe(1.0, true);
        s.observe(2.0, false);
        s.observe(3.0, true);
        s.observe(4.0, true);
        assert_eq!(s.time(), Some(3.0));
        let mut n = SettleTime::default();
        n.observe(0.0, true);
        n.observe(1.0, false);
        assert_eq!(n.time(), None);
    }
}
