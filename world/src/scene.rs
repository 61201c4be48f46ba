//! What a person looks at in one step of a run: every robot's pose and
//! status, the links, the leader, the β-agents and the flock's metrics —
//! one [`Frame`], built from the live [`World`] (the live view, the MCAP
//! log of a run) or from a finished run's files ([`crate::output::recorded`]).

use crate::engine::{NeighbourKind, World};
use crate::report::{Event, StepMetrics};
use flock::model::Torque;
use serde::Serialize;
use std::collections::BTreeMap;

/// What became of a robot's controller, as its events tell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Controlled by its agent from the start.
    #[default]
    Active,
    /// Its agent is gone or unresponsive: the lost policy applies (braked,
    /// coasting, or an obstacle to the others).
    Lost,
    /// Its agent came back after a loss.
    Rejoined,
    /// Taken out of the world (lost policy `remove`).
    Removed,
}

/// Every robot's [`Status`], kept up to date from the run's events.
#[derive(Debug, Clone, Default)]
pub struct StatusBook {
    status: BTreeMap<u32, Status>,
    misses: BTreeMap<u32, u64>,
}

impl StatusBook {
    /// Takes one event of the run into account.
    pub fn event(&mut self, kind: &str, robot: Option<u32>) {
        let Some(id) = robot else { return };
        let s = match kind {
            "agent_lost" | "agent_unresponsive" => Status::Lost,
            "agent_rejoined" => Status::Rejoined,
            "robot_removed" => Status::Removed,
            "deadline_miss" => {
                *self.misses.entry(id).or_default() += 1;
                return;
            }
            _ => return,
        };
        self.status.insert(id, s);
    }

    /// [`StatusBook::event`] for each of `events`.
    pub fn events(&mut self, events: &[Event]) {
        for e in events {
            self.event(&e.kind, e.robot);
        }
    }

    pub fn of(&self, id: u32) -> Status {
        self.status.get(&id).copied().unwrap_or_default()
    }

    /// Deadline misses per robot so far (robots with none are left out).
    pub fn misses(&self) -> &BTreeMap<u32, u64> {
        &self.misses
    }
}

/// One robot in a [`Frame`].
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RobotView {
    pub id: u32,
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub v: f64,
    pub omega: f64,
    /// Wheel torques (τ_R, τ_L), when known (the view leaves them out).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tau: Option<[f64; 2]>,
    pub status: Status,
}

/// The flock's figures at a step, for the plots beside the drawing.
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Default)]
pub struct MetricsView {
    /// Relative connectivity C(t).
    pub connectivity: f64,
    pub err_v: f64,
    pub err_omega: f64,
    pub err_theta: f64,
}

impl From<&StepMetrics> for MetricsView {
    fn from(m: &StepMetrics) -> Self {
        MetricsView {
            connectivity: m.connectivity,
            err_v: m.err_v,
            err_omega: m.err_omega,
            err_theta: m.err_theta,
        }
    }
}

/// Everything drawn of one step.
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct Frame {
    pub k: u64,
    pub t: f64,
    /// The robots still in the world, in scenario order.
    pub robots: Vec<RobotView>,
    /// The leader's (x, y, θ), when the scenario has one.
    pub leader: Option<[f64; 3]>,
    /// Linked robot pairs, by id.
    pub links: Vec<[u32; 2]>,
    /// The β-agents the robots see now (positions on the obstacles).
    pub betas: Vec<[f64; 2]>,
    /// Every obstacle where it is now, (x, y, r) (moving ones on their
    /// paths); none in a scenario without obstacles.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub obstacles: Vec<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub metrics: Option<MetricsView>,
    /// Deadline misses so far per robot id (multi-process runs).
    pub misses: BTreeMap<u32, u64>,
}

impl Frame {
    /// The frame of the world's state at t_k (after sensing: the links and
    /// neighbourhoods of step k).
    pub fn of_world(
        w: &World,
        torques: Option<&[Torque]>,
        book: &StatusBook,
        m: Option<&StepMetrics>,
    ) -> Self {
        let ids = &w.scenario.ids;
        let robots = (0..w.n())
            .filter(|&i| w.active[i])
            .map(|i| {
                let s = &w.robots[i];
                RobotView {
                    id: ids[i],
                    x: s.x,
                    y: s.y,
                    theta: s.theta,
                    v: s.v,
                    omega: s.omega,
                    tau: torques.map(|t| t[i]),
                    status: book.of(ids[i]),
                }
            })
            .collect();
        let links = w.links.edges().map(|(i, j)| [ids[i], ids[j]]).collect();
        Frame {
            k: w.k,
            t: w.t(),
            robots,
            leader: w.leader.map(|l| [l.p[0], l.p[1], l.theta]),
            links,
            betas: betas_of_world(w),
            obstacles: w
                .obstacles_now()
                .iter()
                .map(|o| [o.centre[0], o.centre[1], o.radius])
                .collect(),
            metrics: m.map(MetricsView::from),
            misses: book.misses().clone(),
        }
    }
}

/// The β-agents in the members' neighbourhoods (each obstacle point once
/// per robot that sees it).
fn betas_of_world(w: &World) -> Vec<[f64; 2]> {
    let nb = w.neighbourhoods();
    let mut out = Vec::new();
    if nb.max_len() == 0 {
        return out;
    }
    for i in (0..w.n()).filter(|&i| w.member(i)) {
        for (b, k) in nb.bodies(i).iter().zip(nb.kinds(i)) {
            if matches!(k, NeighbourKind::Beta(_)) {
                out.push(b.p);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn events_set_the_status_and_count_misses() {
        let mut b = StatusBook::default();
        b.event("deadline_miss", Some(3));
        b.event("deadline_miss", Some(3));
        assert_eq!(b.of(3), Status::Active);
        b.event("agent_lost", Some(3));
        assert_eq!(b.of(3), Status::Lost);
        b.event("agent_rejoined", Some(3));
        assert_eq!(b.of(3), Status::Rejoined);
        b.event("robot_removed", Some(4));
        assert_eq!(b.of(4), Status::Removed);
        b.event("leader_lost", None);
        assert_eq!(b.misses().get(&3), Some(&2));
    }

    #[test]
    fn a_world_frame_has_every_robot_and_the_links() {
        let sc = flock_transport::load_scenario(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/thesis-ch7.toml"),
        )
        .unwrap();
        let mut w = World::new(sc);
        w.sense(|_, _, _| {});
        let f = Frame::of_world(&w, None, &StatusBook::default(), None);
        assert_eq!(f.robots.len(), 10);
        assert_eq!(f.links.len(), w.links.edge_count());
        assert!(f.leader.is_some());
        assert!(f.robots.iter().all(|r| r.tau.is_none()));
    }
}
