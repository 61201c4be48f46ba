//! Sending the neighbourhoods of a step: each live agent's, within the
//! dispatch window ([`crate::dispatch`]).

use super::MultiProcess;
use crate::engine::World;
use anyhow::Result;
use flock::body::Body;
use flock_transport::msg::{command, monotonic_ns, NeighbourhoodHeader, WORLD_ID};

impl MultiProcess {
    /// Sends agent `a` the neighbourhood of its robot at t_k.
    fn send_neighbourhood(
        &mut self,
        w: &World,
        a: usize,
        broadcast: Option<[f64; 2]>,
    ) -> Result<()> {
        let ag = &mut self.roster.agents[a];
        let i = ag.robot;
        let bodies = w.neighbourhoods().bodies(i);
        let t_pub = monotonic_ns();
        ag.sent_ns = Some(t_pub);
        let header = NeighbourhoodHeader {
            step: w.k,
            sender: WORLD_ID,
            robot: ag.id,
            command: command::STEP,
            count: bodies.len() as u32,
            t_publish_ns: t_pub,
            t: w.t(),
            own: Body::of_robot(&w.robots[i]).into(),
            leader_broadcast: broadcast.unwrap_or([0.0, 0.0]),
            has_leader_broadcast: broadcast.is_some() as u32,
            repulsive: w.repulsive(i) as u32,
            links: w.neighbourhoods().links(i) as u32,
            spin_us: self.opts.spin_us(),
            law: *self.laws.get(i).unwrap_or(&self.law),
        };
        self.ports.send_neighbourhood(a, header, bodies)?;
        Ok(())
    }

    /// Sends neighbourhoods from `order[*next..]` while the dispatch window
    /// has room (every one of them once `all` is set). Returns when the
    /// first exchange still holding a place expires, if any.
    pub(super) fn dispatch(
        &mut self,
        w: &World,
        order: &[usize],
        next: &mut usize,
        all: bool,
        broadcast: Option<[f64; 2]>,
    ) -> Result<Option<u64>> {
        while *next < order.len() {
            let free = if all {
                usize::MAX
            } else {
                let sent = order[..*next].iter().filter_map(|&a| {
                    let ag = &self.roster.agents[a];
                    ag.sent_ns.filter(|_| ag.alive && !ag.answered)
                });
                let room = self.opts.window.room(monotonic_ns(), sent);
                if room.free == 0 {
                    return Ok(room.frees_at);
                }
                room.free
            };
            let end = order.len().min(next.saturating_add(free));
            for &a in &order[*next..end] {
                if self.roster.agents[a].alive && w.active[self.roster.agents[a].robot] {
                    self.send_neighbourhood(w, a, broadcast)?;
                }
            }
            *next = end;
        }
        Ok(None)
    }
}
