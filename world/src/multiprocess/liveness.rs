//! Liveness of the processes of a multi-process run: which agents (and the
//! leader) are gone (their pid; during start-up, for one that never told
//! it, the run's node list: [`super::startup`]), what the world does with a
//! robot whose agent is lost (the lost policy), and how a restarted agent
//! takes its robot back.
//!
//! Nothing here cleans up shared memory while the run goes: the listing
//! and clean-up of dead nodes map and unmap shared memory in the world's
//! own address space, and even in a thread of its own at nice 19 it made
//! the step after a loss start late. What a dead agent (or leader) left is
//! removed by the process that takes its place (its claim of the robot,
//! before its hello: `flock_transport::ports`), and by the world at the end
//! of the run ([`super::finish`]).

use super::{LostPolicy, MultiProcess};
use crate::engine::World;
use anyhow::Result;
use flock::model::{brake_torque, Torque};
use flock_transport::msg::GONE_STEP;

impl MultiProcess {
    pub(super) fn lose_agent(&mut self, w: &World, a: usize, why: &str) {
        self.roster.agents[a].alive = false;
        let id = self.roster.agents[a].id;
        let policy = format!("{:?}", self.opts.lost).to_lowercase();
        self.event(w, "agent_lost", Some(id), format!("{why}; robot {policy}"));
    }

    /// Marks the agents (and the leader) whose process is gone, by the pids
    /// they reported (`kill(pid, 0)`: microseconds, so it may run inside a
    /// step). During start-up, those that never told their pid are looked
    /// for in the run's node list too ([`MultiProcess::check_unknown_pids`]).
    pub(super) fn check_liveness(&mut self, w: &World) {
        let mut lost = Vec::new();
        for (a, ag) in self.roster.agents.iter().enumerate() {
            if ag.alive && !ag.answered && ag.pid.is_some_and(|p| !self.ports.pid_alive(p)) {
                lost.push(a);
            }
        }
        for a in lost {
            self.lose_agent(w, a, "controller gone");
        }
        let leader_dead = self.leader.pid.is_some_and(|p| !self.ports.pid_alive(p));
        if self.ports.has_leader() && self.leader.alive && leader_dead {
            self.lose_leader(w);
        }
        self.check_unknown_pids(w);
    }

    pub(super) fn lose_leader(&mut self, w: &World) {
        self.leader.alive = false;
        self.event(
            w,
            "leader_lost",
            None,
            "the leader follows the scenario's profile".into(),
        );
    }

    /// Agent `a`'s process is `p` (from its latest message); a process seen
    /// for the first time goes into the batch class if the run says so.
    pub(super) fn note_pid(&mut self, a: usize, p: u32) {
        let ag = &mut self.roster.agents[a];
        if ag.pid != Some(p) {
            ag.pid = Some(p);
            if self.opts.batch_agents {
                self.ports.schedule_batch(p);
            }
        }
    }

    /// A lost agent that said hello again (a restarted process) takes its
    /// robot back now.
    pub(super) fn take_back(&mut self, w: &mut World) -> Result<()> {
        for a in 0..self.roster.agents.len() {
            if self.roster.agents[a].alive {
                continue;
            }
            // the last sign of life (a gone message from a bridge is none,
            // and one after a hello cancels it)
            let mut pid = None;
            let mut gone = None;
            self.ports.drain_torques(a, &mut |m| {
                if m.step == GONE_STEP {
                    (pid, gone) = (None, Some(flock_transport::msg::gone::describe(m.bridged)));
                } else {
                    (pid, gone) = (Some(m.pid), None);
                }
            })?;
            if let Some(why) = gone.filter(|_| w.active[self.roster.agents[a].robot]) {
                // silent first (unresponsive: a link cut shows as silence
                // before its lease runs out), now known to be gone
                self.lose_agent(w, a, why);
                continue;
            }
            if !w.active[self.roster.agents[a].robot] {
                // a restarted agent of a removed robot: nothing to control;
                // say so once per process instead of ignoring it silently
                if let Some(p) =
                    pid.filter(|&p| self.ports.pid_alive(p) && self.roster.agents[a].pid != Some(p))
                {
                    self.roster.agents[a].pid = Some(p);
                    self.counters.refused_claims += 1;
                    let id = self.roster.agents[a].id;
                    self.event(
                        w,
                        "claim_refused",
                        Some(id),
                        format!("robot {id} was removed from the world (lost policy remove); pid {p} ignored"),
                    );
                }
                continue;
            }
            if let Some(p) = pid.filter(|&p| self.ports.pid_alive(p)) {
                self.note_pid(a, p);
                let ag = &mut self.roster.agents[a];
                ag.alive = true;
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
            LostPolicy::Brake | LostPolicy::Obstacle => brake_torque(
                &w.robots[i],
                self.opts.brake_time,
                &w.scenario.law_of(i).params,
            ),
            LostPolicy::Coast | LostPolicy::Remove => [0.0, 0.0],
        }
    }
}
