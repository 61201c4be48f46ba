//! Step 1's second half: every robot's neighbourhood at t_k from the links,
//! the leader, the obstacles' β-agents and the lost robots' β-agents.
//!
//! Without `[communication]` each robot's neighbourhood depends only on the
//! world at t_k, so big flocks build them on every core, a part of
//! [`PART`] robots at a time: the same neighbourhoods, in the same order,
//! as the serial loop. The channel (dropout, delay, noise) draws from its
//! random stream robot by robot, so with it the loop stays serial.

use super::{leader_in_range, lost_robot_beta, obstacles_at, NeighbourKind};
use super::{World, PARALLEL_FROM};
use flock::beta::Disc;
use flock::body::Body;
use flock::channel::{Channel, Sender};
use flock::grid::dist;
use flock::links::Links;
use flock::model::RobotState;
use flock::scenario::Scenario;

/// Robots per part of [`Neighbourhoods`] (the unit of the parallel build).
const PART: usize = 512;

/// Every robot's neighbourhood at one step, stored flat in parts of
/// [`PART`] robots (robot i in part i / PART), each kept with its
/// allocations from step to step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Neighbourhoods {
    parts: Vec<Part>,
}

/// The neighbourhoods of [`PART`] consecutive robots.
#[derive(Debug, Clone, Default, PartialEq)]
struct Part {
    offsets: Vec<usize>,
    bodies: Vec<Body>,
    kinds: Vec<NeighbourKind>,
}

impl Part {
    fn reset(&mut self) {
        self.offsets.clear();
        self.bodies.clear();
        self.kinds.clear();
        self.offsets.push(0);
    }
}

impl Neighbourhoods {
    /// Robot i's part and its place in it.
    fn at(&self, i: usize) -> (&Part, usize) {
        (&self.parts[i / PART], i % PART)
    }
    pub fn bodies(&self, i: usize) -> &[Body] {
        let (p, r) = self.at(i);
        &p.bodies[p.offsets[r]..p.offsets[r + 1]]
    }
    pub fn kinds(&self, i: usize) -> &[NeighbourKind] {
        let (p, r) = self.at(i);
        &p.kinds[p.offsets[r]..p.offsets[r + 1]]
    }
    /// How many of robot i's first neighbours are linked robots.
    pub fn links(&self, i: usize) -> usize {
        self.kinds(i)
            .iter()
            .take_while(|k| matches!(k, NeighbourKind::Robot(_)))
            .count()
    }
    /// How many of robot i's last neighbours act by repulsion only: the
    /// lost robots' β-agents, and the obstacles' too when `obstacles` is set.
    pub fn repulsive(&self, i: usize, obstacles: bool) -> usize {
        self.kinds(i)
            .iter()
            .rev()
            .take_while(|k| match k {
                NeighbourKind::LostRobot(_) => true,
                NeighbourKind::Beta(_) => obstacles,
                _ => false,
            })
            .count()
    }
    pub fn max_len(&self) -> usize {
        self.parts
            .iter()
            .flat_map(|p| p.offsets.windows(2).map(|w| w[1] - w[0]))
            .max()
            .unwrap_or(0)
    }

    /// Empty parts for `n` robots.
    fn reset(&mut self, n: usize) {
        self.parts.resize_with(n.div_ceil(PART), Part::default);
        for p in &mut self.parts {
            p.reset();
        }
    }
}

/// What the neighbourhoods are built from: the world at t_k, its links
/// updated.
pub(super) struct Sensed<'a> {
    pub sc: &'a Scenario,
    pub k: u64,
    pub robots: &'a [RobotState],
    pub active: &'a [bool],
    pub as_obstacle: &'a [bool],
    pub links: &'a Links,
    pub leader: Option<Body>,
}

impl World {
    /// The world at t_k as the neighbourhoods see it.
    #[cfg(test)]
    fn sensed(&self) -> Sensed<'_> {
        Sensed {
            sc: &self.scenario,
            k: self.k,
            robots: &self.robots,
            active: &self.active,
            as_obstacle: &self.as_obstacle,
            links: &self.links,
            leader: self.leader,
        }
    }
}

impl Sensed<'_> {
    /// Every robot's neighbourhood into `nb`, each neighbour through the
    /// `[communication]` channel when there is one.
    pub(super) fn build(&self, nb: &mut Neighbourhoods, channel: Option<&mut Channel>) {
        let (sc, k) = (self.sc, self.k);
        let n = self.robots.len();
        nb.reset(n);
        let lost: Vec<usize> = (0..n)
            .filter(|&l| self.active[l] && self.as_obstacle[l])
            .collect();
        // every obstacle where it is at t_k, once per step
        let discs = obstacles_at(sc, sc.time(k));
        let mut truth = |_: usize, _: Sender, b: Body| Some(b);
        match channel {
            Some(c) => {
                c.record(k, self.robots.iter().map(Body::of_robot), self.leader);
                // what robot i receives of sender s, whose true body is `truth`
                let mut receive = |i: usize, s: Sender, _truth: Body| c.receive(k, i as u32, s);
                self.in_turn(&discs, &lost, &mut receive, nb);
            }
            None if n >= PARALLEL_FROM => {
                use rayon::prelude::*;
                nb.parts.par_iter_mut().enumerate().for_each(|(c, part)| {
                    let mut truth = |_: usize, _: Sender, b: Body| Some(b);
                    for i in c * PART..n.min((c + 1) * PART) {
                        self.neighbourhood_of(i, &discs, &lost, &mut truth, part);
                    }
                });
            }
            None => self.in_turn(&discs, &lost, &mut truth, nb),
        }
    }

    /// Every robot's neighbourhood into `nb` (reset), robot after robot.
    fn in_turn(
        &self,
        discs: &[Disc],
        lost: &[usize],
        receive: &mut impl FnMut(usize, Sender, Body) -> Option<Body>,
        nb: &mut Neighbourhoods,
    ) {
        for i in 0..self.robots.len() {
            self.neighbourhood_of(i, discs, lost, receive, &mut nb.parts[i / PART]);
        }
    }

    /// Appends robot i's neighbourhood to `nb` (empty for a robot out of
    /// the world or seen as an obstacle); `receive` gives what robot i
    /// receives of a sender whose true body is the third argument.
    fn neighbourhood_of(
        &self,
        i: usize,
        discs: &[Disc],
        lost: &[usize],
        receive: &mut impl FnMut(usize, Sender, Body) -> Option<Body>,
        nb: &mut Part,
    ) {
        let sc = self.sc;
        if self.active[i] && !self.as_obstacle[i] {
            let me = &self.robots[i];
            // order: linked robots by index, the leader, the β-agents;
            // who is linked, and whether the leader is in range, are the
            // world's truth, what robot i has of them is the channel's
            for &j in self.links.neighbours(i) {
                let truth = Body::of_robot(&self.robots[j as usize]);
                if let Some(b) = receive(i, Sender::Robot(j), truth) {
                    nb.bodies.push(b);
                    nb.kinds.push(NeighbourKind::Robot(j));
                }
            }
            if let Some(l) = leader_in_range(sc, me, self.leader) {
                if let Some(b) = receive(i, Sender::Leader, l) {
                    nb.bodies.push(b);
                    nb.kinds.push(NeighbourKind::Leader);
                }
            }
            for (k, o) in discs.iter().enumerate() {
                let b = o.beta_agent(me, sc.params_of(i).d, sc.reading.beta_velocity);
                if dist(me.p(), b.p) < sc.r_s {
                    nb.bodies.push(b);
                    nb.kinds.push(NeighbourKind::Beta(k as u32));
                }
            }
            for &l in lost {
                let b = lost_robot_beta(sc, self.robots[l].p(), me, i);
                if dist(me.p(), b.p) < sc.r_s {
                    nb.bodies.push(b);
                    nb.kinds.push(NeighbourKind::LostRobot(l as u32));
                }
            }
        }
        nb.offsets.push(nb.bodies.len());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::{lattice_toml, LatticeOptions};

    /// The parallel build gives the neighbourhoods of the serial loop, in
    /// the same order, for a flock with a leader, obstacles and lost robots.
    #[test]
    fn a_big_flocks_parallel_neighbourhoods_are_the_serial_ones() {
        let text = lattice_toml(&LatticeOptions {
            n: 1200,
            spacing: 2.4,
            jitter: 0.3,
            seed: 3,
            algorithm: flock::Algorithm::Obstacle,
            obstacles: 6,
            duration: 1.0,
            name: None,
        });
        let sc = flock::Scenario::from_str(&text, std::path::Path::new("t.toml")).unwrap();
        let mut w = World::new(sc);
        for l in [5, 600, 1100] {
            w.as_obstacle[l] = true;
        }
        w.active[7] = false;
        // robot 10 at obstacle 0's edge, the leader at robot 20
        let d0 = obstacles_at(&w.scenario, 0.0)[0];
        w.robots[10].x = d0.centre[0] + d0.radius + 0.5;
        w.robots[10].y = d0.centre[1];
        let mut l = Body::of_robot(&w.robots[20]);
        l.p[0] += 0.3;
        w.set_leader(l);
        w.sense(|_, _, _| {});
        assert!(w.n() >= PARALLEL_FROM && w.channel.is_none());
        let discs = obstacles_at(&w.scenario, w.scenario.time(w.k));
        let lost = [5, 600, 1100];
        let mut serial = Neighbourhoods::default();
        serial.reset(w.n());
        let mut truth = |_: usize, _: Sender, b: Body| Some(b);
        w.sensed().in_turn(&discs, &lost, &mut truth, &mut serial);
        assert_eq!(w.neighbourhoods(), &serial);
        let nb = w.neighbourhoods();
        let kinds: Vec<NeighbourKind> = (0..w.n()).flat_map(|i| nb.kinds(i).to_vec()).collect();
        // every kind of neighbour is there
        for kind in [
            |k: &NeighbourKind| matches!(k, NeighbourKind::Robot(_)),
            |k: &NeighbourKind| matches!(k, NeighbourKind::Leader),
            |k: &NeighbourKind| matches!(k, NeighbourKind::Beta(_)),
            |k: &NeighbourKind| matches!(k, NeighbourKind::LostRobot(_)),
        ] {
            assert!(kinds.iter().any(kind));
        }
    }
}
