//! Liveness of the processes of a multi-process run: which agents (and the
//! leader) are gone (their pid, or for one that never told it, the run's
//! node list), what the world does with a robot whose agent is lost (the
//! lost policy), and how a restarted agent takes its robot back.

use super::{LostPolicy, MultiProcess, FULL_CHECK_EVERY};
use crate::engine::World;
use anyhow::Result;
use flock::model::{brake_torque, Torque};
use flock_transport::cleanup::cleanup_dead_nodes;
use flock_transport::registry::pid_alive;
use std::time::Instant;

impl MultiProcess {
    /// Starts removing what dead processes left in shared memory, off the
    /// world's loop (it takes milliseconds).
    pub(super) fn clean_in_background(&mut self) {
        if self.cleaner.as_ref().is_some_and(|h| !h.is_finished()) {
            return;
        }
        if let Some(h) = self.cleaner.take() {
            let _ = h.join();
        }
        let run = self.opts.run.clone();
        self.cleaner = Some(std::thread::spawn(move || cleanup_dead_nodes(&run)));
    }

    pub(super) fn lose_agent(&mut self, w: &World, a: usize, why: &str) {
        self.agents[a].alive = false;
        let id = self.agents[a].id;
        let policy = format!("{:?}", self.opts.lost).to_lowercase();
        self.event(w, "agent_lost", Some(id), format!("{why}; robot {policy}"));
    }

    /// Marks the agents (and the leader) whose process is gone. The cheap
    /// check looks at the pids they reported; the full one (at most every
    /// [`FULL_CHECK_EVERY`]) lists the run's nodes and removes what dead ones
    /// left, for processes that died before saying who they are. It takes
    /// milliseconds, inside the world's step, so it runs only when some
    /// process the world waits for has not told its pid: a loss seen by its
    /// pid must not cost the other agents their next deadline.
    pub(super) fn check_liveness(&mut self, w: &World, want_full: bool) {
        let mut lost = Vec::new();
        for (a, ag) in self.agents.iter().enumerate() {
            if ag.alive && !ag.answered && ag.pid.is_some_and(|p| !pid_alive(p)) {
                lost.push(a);
            }
        }
        let unknown = self
            .agents
            .iter()
            .any(|ag| ag.alive && !ag.answered && ag.pid.is_none())
            || (self.ports.has_leader() && self.leader_alive && self.leader_pid.is_none());
        let full = want_full && unknown && self.last_full_check.elapsed() >= FULL_CHECK_EVERY;
        if full {
            self.last_full_check = Instant::now();
            let dead = cleanup_dead_nodes(&self.opts.run);
            for (a, ag) in self.agents.iter().enumerate() {
                if ag.alive && !ag.answered && !lost.contains(&a) {
                    let named = dead
                        .iter()
                        .any(|n| n.ends_with(&format!("/agent-{}", ag.id)));
                    if named || !self.ports.agent_present(a) {
                        lost.push(a);
                    }
                }
            }
        }
        let any = !lost.is_empty();
        for a in lost {
            self.lose_agent(w, a, "controller gone");
        }
        let leader_dead = self.leader_pid.is_some_and(|p| !pid_alive(p))
            || (full && !self.ports.leader_present());
        if self.ports.has_leader() && self.leader_alive && leader_dead {
            self.leader_alive = false;
            self.event(
                w,
                "leader_lost",
                None,
                "extrapolating the leader from its last state".into(),
            );
        }
        if any || leader_dead {
            self.clean_in_background();
        }
    }

    /// A lost agent that said hello again (a restarted process) takes its
    /// robot back now.
    pub(super) fn take_back(&mut self, w: &mut World) -> Result<()> {
        for a in 0..self.agents.len() {
            if self.agents[a].alive {
                continue;
            }
            let mut pid = None;
            self.ports.drain_torques(a, |m| pid = Some(m.pid))?;
            if !w.active[self.agents[a].robot] {
                // a restarted agent of a removed robot: nothing to control;
                // say so once per process instead of ignoring it silently
                if let Some(p) = pid.filter(|&p| pid_alive(p) && self.agents[a].pid != Some(p)) {
                    self.agents[a].pid = Some(p);
                    self.refused_claims += 1;
                    let id = self.agents[a].id;
                    self.event(
                        w,
                        "claim_refused",
                        Some(id),
                        format!("robot {id} was removed from the world (lost policy remove); pid {p} ignored"),
                    );
                }
                continue;
            }
            if let Some(p) = pid.filter(|&p| pid_alive(p)) {
                let ag = &mut self.agents[a];
                ag.alive = true;
                ag.pid = Some(p);
                ag.consecutive_misses = 0;
                ag.silent_steps = 0;
                let (id, robot) = (ag.id, ag.robot);
                // controlled again: no longer an obstacle, links form anew
                w.as_obstacle[robot] = false;
                self.event(w, "agent_rejoined", Some(id), format!("pid {p}"));
            }
        }
        Ok(())
    }

    pub(super) fn lost_torque(&self, w: &World, i: usize) -> Torque {
        match self.opts.lost {
            LostPolicy::Brake | LostPolicy::Obstacle => {
                brake_torque(&w.robots[i], self.opts.brake_time, &w.scenario.params)
            }
            LostPolicy::Coast | LostPolicy::Remove => [0.0, 0.0],
        }
    }
}
