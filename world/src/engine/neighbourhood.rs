//! Step 1's second half: every robot's neighbourhood at t_k from the links,
//! the leader, the obstacles' β-agents and the lost robots' β-agents.
//!
//! Without `[communication]` each robot's neighbourhood depends only on the
//! world at t_k, so big flocks build them on every core, in chunks of robots
//! appended in robot order: the same neighbourhoods, in the same order, as
//! the serial loop. The channel (dropout, delay, noise) draws from its
//! random stream robot by robot, so with it the loop stays serial.

use super::{leader_in_range, lost_robot_beta, obstacles_at, NeighbourKind, Neighbourhoods};
use super::{World, PARALLEL_FROM};
use flock::beta::Disc;
use flock::body::Body;
use flock::channel::Sender;
use flock::grid::dist;

/// Robots per chunk when the neighbourhoods are built in parallel.
const CHUNK: usize = 512;

impl Neighbourhoods {
    fn reset(&mut self) {
        self.offsets.clear();
        self.bodies.clear();
        self.kinds.clear();
        self.offsets.push(0);
    }

    /// Appends `part`'s neighbourhoods after this one's.
    fn append(&mut self, part: &Neighbourhoods) {
        let base = self.bodies.len();
        self.bodies.extend_from_slice(&part.bodies);
        self.kinds.extend_from_slice(&part.kinds);
        self.offsets
            .extend(part.offsets[1..].iter().map(|&o| base + o));
    }
}

impl World {
    pub(super) fn build_neighbourhoods(&mut self) {
        let mut nb = std::mem::take(&mut self.nb);
        let mut channel = self.channel.take();
        nb.reset();
        let sc = &self.scenario;
        let n = self.robots.len();
        let lost: Vec<usize> = (0..n)
            .filter(|&l| self.active[l] && self.as_obstacle[l])
            .collect();
        // every obstacle where it is at t_k, once per step
        let discs = obstacles_at(sc, sc.time(self.k));
        let k = self.k;
        match channel.as_mut() {
            Some(c) => {
                c.record(k, self.robots.iter().map(Body::of_robot), self.leader);
                // what robot i receives of sender s, whose true body is `truth`
                let mut receive = |i: usize, s: Sender, _truth: Body| c.receive(k, i as u32, s);
                for i in 0..n {
                    self.neighbourhood_of(i, &discs, &lost, &mut receive, &mut nb);
                }
            }
            None if n >= PARALLEL_FROM => {
                use rayon::prelude::*;
                let parts: Vec<Neighbourhoods> = (0..n.div_ceil(CHUNK))
                    .into_par_iter()
                    .map(|c| {
                        let mut part = Neighbourhoods::default();
                        part.reset();
                        for i in c * CHUNK..n.min((c + 1) * CHUNK) {
                            let mut truth = |_: usize, _: Sender, b: Body| Some(b);
                            self.neighbourhood_of(i, &discs, &lost, &mut truth, &mut part);
                        }
                        part
                    })
                    .collect();
                for p in &parts {
                    nb.append(p);
                }
            }
            None => {
                let mut truth = |_: usize, _: Sender, b: Body| Some(b);
                for i in 0..n {
                    self.neighbourhood_of(i, &discs, &lost, &mut truth, &mut nb);
                }
            }
        }
        self.nb = nb;
        self.channel = channel;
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
        nb: &mut Neighbourhoods,
    ) {
        let sc = &self.scenario;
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
        serial.reset();
        for i in 0..w.n() {
            let mut truth = |_: usize, _: Sender, b: Body| Some(b);
            w.neighbourhood_of(i, &discs, &lost, &mut truth, &mut serial);
        }
        let nb = w.neighbourhoods();
        assert_eq!(nb.offsets, serial.offsets);
        assert_eq!(nb.bodies, serial.bodies);
        assert_eq!(nb.kinds, serial.kinds);
        // every kind of neighbour is there
        for kind in [
            |k: &NeighbourKind| matches!(k, NeighbourKind::Robot(_)),
            |k: &NeighbourKind| matches!(k, NeighbourKind::Leader),
            |k: &NeighbourKind| matches!(k, NeighbourKind::Beta(_)),
            |k: &NeighbourKind| matches!(k, NeighbourKind::LostRobot(_)),
        ] {
            assert!(nb.kinds.iter().any(kind));
        }
    }
}
