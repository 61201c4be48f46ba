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
    /// Starts listing the run's nodes and removing what dead processes left
    /// in shared memory, in a thread of its own at the lowest priority: it
    /// takes milliseconds of CPU (tens on a busy machine), and at normal
    /// priority it took them from the world's own thread on a two-core
    /// machine, which then started the step after a loss up to 9 ms late and
    /// cost every other agent that step. Its result is taken by
    /// [`MultiProcess::take_listing`].
    pub(super) fn clean_in_background(&mut self) {
        if self.cleaner.as_ref().is_some_and(|h| !h.is_finished()) {
            return;
        }
        if let Some(Ok(dead)) = self.cleaner.take().map(|h| h.join()) {
            // finished: what it found still counts
            self.dead_nodes.get_or_insert_with(Vec::new).extend(dead);
        }
        let run = self.opts.run.clone();
        self.cleaner = Some(std::thread::spawn(move || {
            lowest_priority();
            cleanup_dead_nodes(&run)
        }));
    }

    pub(super) fn lose_agent(&mut self, w: &World, a: usize, why: &str) {
        self.agents[a].alive = false;
        let id = self.agents[a].id;
        let policy = format!("{:?}", self.opts.lost).to_lowercase();
        self.event(w, "agent_lost", Some(id), format!("{why}; robot {policy}"));
    }

    /// Marks the agents (and the leader) whose process is gone. The check
    /// inside the step looks at the pids they reported (microseconds). For
    /// processes that never told their pid (`want_full`, at most every
    /// [`FULL_CHECK_EVERY`]) the run's nodes are listed in the background
    /// ([`MultiProcess::clean_in_background`]): the listing costs
    /// milliseconds and must not cost the other agents their deadline; its
    /// result counts once it is in ([`MultiProcess::take_listing`], at the
    /// next step or the next stall check).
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
        let any = !lost.is_empty();
        for a in lost {
            self.lose_agent(w, a, "controller gone");
        }
        let leader_dead = self.leader_pid.is_some_and(|p| !pid_alive(p));
        if self.ports.has_leader() && self.leader_alive && leader_dead {
            self.lose_leader(w);
        }
        if full {
            self.last_full_check = Instant::now();
        }
        if any || leader_dead || full {
            self.clean_in_background();
        }
        self.take_listing(w);
    }

    /// Takes the result of a finished background listing: an agent (or the
    /// leader) that never told its pid is gone when its node is among the
    /// dead ones or its ports are no longer there. (One that told its pid
    /// is judged by it: a restarted agent shares its dead predecessor's name.)
    pub(super) fn take_listing(&mut self, w: &World) {
        if self.cleaner.as_ref().is_some_and(|h| h.is_finished()) {
            if let Some(Ok(dead)) = self.cleaner.take().map(|h| h.join()) {
                self.dead_nodes.get_or_insert_with(Vec::new).extend(dead);
            }
        }
        let Some(dead) = self.dead_nodes.take() else {
            return; // no listing done since the last one was taken
        };
        let mut lost = Vec::new();
        for (a, ag) in self.agents.iter().enumerate() {
            if ag.alive && ag.pid.is_none() {
                let named = dead
                    .iter()
                    .any(|n| n.ends_with(&format!("/agent-{}", ag.id)));
                if named || !self.ports.agent_present(a) {
                    lost.push(a);
                }
            }
        }
        for a in lost {
            self.lose_agent(w, a, "controller gone");
        }
        let unknown_leader = self.ports.has_leader() && self.leader_pid.is_none();
        if unknown_leader && self.leader_alive && !self.ports.leader_present() {
            self.lose_leader(w);
        }
    }

    fn lose_leader(&mut self, w: &World) {
        self.leader_alive = false;
        self.event(
            w,
            "leader_lost",
            None,
            "extrapolating the leader from its last state".into(),
        );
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

/// Lowers the calling thread to nice 19: it runs when the world's own
/// thread and the agents do not need the CPU. (Not SCHED_IDLE: on a machine
/// kept busy by others, that could starve a clean-up that a restarted
/// agent waits for.) Best effort: if it fails, the thread runs as before.
fn lowest_priority() {
    // SAFETY: gettid and setpriority on this thread only (Linux: a tid
    // names one thread for PRIO_PROCESS).
    unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, 19);
    }
}
