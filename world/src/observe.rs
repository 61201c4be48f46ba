//! The metrics of SPEC §7 at every step, and the run's summary.

use crate::engine::{Divergence, NeighbourKind, World};
use flock::angle::wrap;
use flock::body::Body;
use flock::metrics::{
    adjacency_rank_connectivity, cohesive_radius, components, flock_consensus, leader_consensus,
    relative_connectivity, ConnectivityMeasure, ConsensusErrors, SettleTime,
};
use flock::sigma::sigma_norm;

pub use crate::report::{DemandReport, Event, Peak, ProcessReport, Stamp, StepMetrics, Summary};

/// Consensus tolerance of the summary (SPEC: every error below 0.01).
pub const CONSENSUS_TOL: f64 = 0.01;

/// What [`Observer::flock_metrics`] finds of one step.
struct FlockMetrics {
    g0_kept: bool,
    radius: f64,
    fc: ConsensusErrors,
    lc: Option<ConsensusErrors>,
    min_distance: f64,
    min_clear: f64,
    onsets: u64,
}

/// Accumulates the per-step metrics into the summary.
#[derive(Debug)]
pub struct Observer {
    pair_min: f64,
    pair_collisions: Vec<(u32, u32)>,
    colliding: Vec<(u32, u32)>,
    pub summary: Summary,
    flock_settle: SettleTime,
    leader_settle: SettleTime,
}

impl Observer {
    pub fn new(world: &World, mode: &str) -> Self {
        let sc = &world.scenario;
        Observer {
            pair_min: f64::INFINITY,
            pair_collisions: Vec::new(),
            colliding: Vec::new(),
            flock_settle: SettleTime::default(),
            leader_settle: SettleTime::default(),
            summary: Summary {
                scenario: sc.name.clone(),
                algorithm: sc.algorithm.number(),
                mode: mode.to_string(),
                robots: world.n(),
                leader_profile: sc.leader.clone(),
                communication: sc
                    .communication
                    .as_ref()
                    .map(crate::report::CommunicationReport::of),
                obstacle_paths: crate::report::ObstacleMotion::of(&sc.obstacles),
                robot_model: sc.robot_model.clone(),
                steps_logged: 0,
                t_end: 0.0,
                completed: false,
                min_connectivity: f64::INFINITY,
                g0_edges: 0,
                g0_kept: true,
                min_pair_distance: None,
                min_obstacle_clearance: None,
                min_obstacle_clearance_t: None,
                collisions: 0,
                collision_steps: 0,
                max_cohesive_radius: 0.0,
                final_consensus: None,
                final_leader_consensus: None,
                consensus_time: None,
                leader_consensus_time: None,
                non_finite: false,
                diverged: None,
                wall_seconds: 0.0,
                demand: DemandReport::default(),
                events: Default::default(),
                processes: None,
            },
        }
    }

    /// Takes one robot pair closer than R_s (called from [`World::sense`]).
    pub fn pair(&mut self, i: usize, j: usize, d: f64, collision_distance: f64) {
        if d < self.pair_min {
            self.pair_min = d;
        }
        if d < collision_distance {
            self.pair_collisions.push((i as u32, j as u32));
        }
    }

    /// The metrics of the step just sensed; folds them into the summary.
    pub fn observe(&mut self, w: &World) -> StepMetrics {
        let n = w.n();
        // the flock: robots in the world and not seen as obstacles
        let member: Vec<bool> = (0..n).map(|i| w.member(i)).collect();
        let act: Vec<usize> = (0..n).filter(|&i| member[i]).collect();
        // three independent parts, each computed as in one thread (the
        // same bits): big flocks run them side by side
        let comps = || connectivity(w, &member, &act);
        let rest = |o: &mut Self| o.flock_metrics(w, &act);
        let ((connectivity, comps), (flock, lyapunov)) = if n >= crate::engine::PARALLEL_FROM {
            rayon::join(comps, || rayon::join(|| rest(self), || lyapunov(w)))
        } else {
            (comps(), (rest(self), lyapunov(w)))
        };
        let FlockMetrics {
            g0_kept,
            radius,
            fc,
            lc,
            min_distance,
            min_clear,
            onsets,
        } = flock;
        let collisions = self.colliding.len();

        let m = StepMetrics {
            t: Stamp::new(w.t(), w.scenario.step),
            connectivity,
            components: comps,
            edges: w.links.edge_count(),
            g0_kept,
            cohesive_radius: radius,
            err_v: fc.v,
            err_omega: fc.omega,
            err_theta: fc.theta,
            leader_err_v: lc.map(|e| e.v),
            leader_err_omega: lc.map(|e| e.omega),
            leader_err_theta: lc.map(|e| e.theta),
            min_distance: min_distance.is_finite().then_some(min_distance),
            min_clearance: min_clear.is_finite().then_some(min_clear),
            collisions,
            lyapunov,
        };
        self.pair_min = f64::INFINITY;
        self.fold(w, &m, onsets, fc, lc);
        m
    }

    /// The metrics of the flock's states and of its contacts (the
    /// colliding set becomes this step's).
    fn flock_metrics(&mut self, w: &World, act: &[usize]) -> FlockMetrics {
        let g0_kept = w
            .initial_edges
            .iter()
            .all(|&(i, j)| w.links.are_linked(i, j));
        let bodies: Vec<Body> = act.iter().map(|&i| Body::of_robot(&w.robots[i])).collect();
        let radius = cohesive_radius(bodies.iter().map(|b| b.p));
        let fc = flock_consensus(bodies.iter());
        let lc = w.leader.map(|l| leader_consensus(bodies.iter(), &l));
        let min_distance = self.min_distance(w, act);
        let (min_clear, onsets) = self.contacts(w, act);
        FlockMetrics {
            g0_kept,
            radius,
            fc,
            lc,
            min_distance,
            min_clear,
            onsets,
        }
    }

    /// The minimum distance between robots of the flock: the pairs within
    /// R_s came from [`Observer::pair`]; when there were none, search
    /// exhaustively while that is cheap.
    fn min_distance(&self, w: &World, act: &[usize]) -> f64 {
        let mut min_distance = self.pair_min;
        if !min_distance.is_finite() && act.len() >= 2 && act.len() <= 2000 {
            for (a, &i) in act.iter().enumerate() {
                for &j in &act[a + 1..] {
                    min_distance =
                        min_distance.min(flock::grid::dist(w.robots[i].p(), w.robots[j].p()));
                }
            }
        }
        min_distance
    }

    /// The contacts of this step (robot pairs from [`Observer::pair`], robots
    /// on obstacles) become the colliding set; returns the minimum obstacle
    /// clearance and the number of contacts that began at this step.
    fn contacts(&mut self, w: &World, act: &[usize]) -> (f64, u64) {
        let sc = &w.scenario;
        let (n, r_b) = (w.n(), sc.params.body_radius());
        let mut min_clear = f64::INFINITY;
        let mut now: Vec<(u32, u32)> = std::mem::take(&mut self.pair_collisions);
        // the obstacles where they are at t_k
        let discs = w.obstacles_now();
        for &i in act {
            for (k, o) in discs.iter().enumerate() {
                let c = o.clearance(w.robots[i].p());
                min_clear = min_clear.min(c);
                if c < r_b {
                    // obstacle k as node n + k
                    now.push((i as u32, (n + k) as u32));
                }
            }
        }
        now.sort_unstable();
        let onsets = now
            .iter()
            .filter(|p| self.colliding.binary_search(p).is_err())
            .count() as u64;
        self.colliding = now;
        (min_clear, onsets)
    }

    /// Folds a step's metrics into the summary (`onsets`: contacts that
    /// began at this step).
    fn fold(
        &mut self,
        w: &World,
        m: &StepMetrics,
        onsets: u64,
        fc: ConsensusErrors,
        lc: Option<ConsensusErrors>,
    ) {
        let s = &mut self.summary;
        s.steps_logged += 1;
        s.t_end = m.t.0;
        s.min_connectivity = s.min_connectivity.min(m.connectivity);
        s.g0_edges = w.initial_edges.len();
        s.g0_kept &= m.g0_kept;
        if let Some(d) = m.min_distance {
            s.min_pair_distance = Some(s.min_pair_distance.map_or(d, |x: f64| x.min(d)));
        }
        if let Some(c) = m.min_clearance {
            if s.min_obstacle_clearance.is_none_or(|x| c < x) {
                s.min_obstacle_clearance = Some(c);
                s.min_obstacle_clearance_t = Some(m.t.0);
            }
        }
        s.collisions += onsets;
        if m.collisions > 0 {
            s.collision_steps += 1;
        }
        s.max_cohesive_radius = s.max_cohesive_radius.max(m.cohesive_radius);
        s.final_consensus = Some(fc);
        s.final_leader_consensus = lc;
        self.flock_settle
            .observe(m.t.0, fc.all_below(CONSENSUS_TOL));
        s.consensus_time = self.flock_settle.time();
        if let Some(e) = lc {
            self.leader_settle
                .observe(m.t.0, e.all_below(CONSENSUS_TOL));
            s.leader_consensus_time = self.leader_settle.time();
        }
    }

    /// Folds the step's demands and applied torques into the report
    /// (after the controllers, before integration).
    pub fn commands(&mut self, w: &World, torques: &[flock::model::Torque]) {
        let t = w.t();
        let r = &mut self.summary.demand;
        let mut acted = false;
        for (i, &tau) in torques.iter().enumerate() {
            if !w.active[i] {
                continue;
            }
            let id = w.scenario.ids[i];
            Peak::fold(&mut r.peak_torque, tau[0].abs().max(tau[1].abs()), id, t);
            let d = w.demand[i];
            if d.fresh {
                Peak::fold(
                    &mut r.peak_acceleration,
                    d.u[0].abs().max(d.u[1].abs()),
                    id,
                    t,
                );
                if d.safeguarded {
                    r.safeguard_robot_steps += 1;
                    acted = true;
                }
            }
        }
        r.safeguard_steps += acted as u64;
    }

    pub fn diverged(&mut self, d: Divergence) {
        self.summary.non_finite |= d.bound.is_none();
        self.summary.diverged = Some(d);
    }
}

/// C(t) of the flock (SPEC §7, by the scenario's measure) and its number
/// of components. A robot lost at this step is no member, though its links
/// of t_k are still there: they go at the next sensing.
fn connectivity(w: &World, member: &[bool], act: &[usize]) -> (f64, usize) {
    let sc = &w.scenario;
    let flock_edges = || w.links.edges().filter(|&(i, j)| member[i] && member[j]);
    let comps = components(w.n(), member, flock_edges());
    let connectivity = match sc.reading.connectivity {
        ConnectivityMeasure::Laplacian => relative_connectivity(act.len(), comps),
        ConnectivityMeasure::Adjacency => {
            let idx: std::collections::HashMap<usize, usize> =
                act.iter().enumerate().map(|(a, &i)| (i, a)).collect();
            let e: Vec<(usize, usize, f64)> = flock_edges()
                .map(|(i, j)| {
                    let pij = [w.robots[i].x - w.robots[j].x, w.robots[i].y - w.robots[j].y];
                    (idx[&i], idx[&j], sigma_norm(pij, sc.epsilon))
                })
                .collect();
            adjacency_rank_connectivity(act.len(), &e)
        }
    };
    (connectivity, comps)
}

/// V(t) = Σ_links φ + Σ_i Σ_{leader, β-agents} φ + ½ Σ_i |ṽ_p,i|² +
/// ½ γ_θ θ̃ᵀ H θ̃, with ṽ, θ̃ relative to the leader where there is one
/// ((5-8), (6-9), (D-2)).
pub fn lyapunov(w: &World) -> f64 {
    let sc = &w.scenario;
    let law = &sc.law;
    let nb = w.neighbourhoods();
    let (v0, om0, th0) = w
        .leader
        .map_or((0.0, 0.0, 0.0), |l| (l.v, l.omega, l.theta));
    let dth = |a: f64| if law.heading_wrap { wrap(a) } else { a };
    // robot i's share: its pairs with higher-indexed robots, its leader and
    // β-agent terms, its kinetic term
    let term = |i: usize| -> f64 {
        if !w.member(i) {
            return 0.0;
        }
        let me = &w.robots[i];
        let mut v = 0.0;
        // the true states (not what robot i received through
        // `[communication]`): its links and the leader from the world, in
        // the neighbourhood's order, then the β-agents
        let links = w.links.neighbours(i).iter().filter(|&&j| j as usize > i);
        let robots = links.map(|&j| (w.robots[j as usize].p(), Some(w.robots[j as usize].theta)));
        let leader = crate::engine::leader_in_range(sc, me, w.leader).map(|l| (l.p, Some(th0)));
        let betas = nb.bodies(i).iter().zip(nb.kinds(i)).filter_map(|(b, k)| {
            matches!(k, NeighbourKind::Beta(_) | NeighbourKind::LostRobot(_)).then_some((b.p, None))
        });
        for (p, th) in robots.chain(leader).chain(betas) {
            let pij = [me.x - p[0], me.y - p[1]];
            v += law.apf.phi_of(pij);
            if let Some(th) = th {
                let a = sigma_norm(pij, law.epsilon);
                v += 0.5 * law.gains.gamma_theta * a * dth(me.theta - th).powi(2);
            }
        }
        v + 0.5 * ((me.v - v0).powi(2) + (me.omega - om0).powi(2))
    };
    // the same sum in the same order either way
    if w.n() >= crate::engine::PARALLEL_FROM {
        use rayon::prelude::*;
        let terms: Vec<f64> = (0..w.n()).into_par_iter().map(term).collect();
        terms.iter().sum()
    } else {
        (0..w.n()).map(term).sum()
    }
}
