//! The start-up exchange: step 0 of a run, lockstep or realtime, has no
//! deadline. The run does not start before every agent that is there (and
//! the leader) has answered once: an agent slow at its first answer
//! (first-touch page faults, a loaded machine) would otherwise miss step 0
//! and its robot start uncontrolled. The wait is bounded by the start-up
//! timeout and ends early for a process that is gone (its pid, or for one
//! that never told it, the run's node list, which only here may cost its
//! milliseconds). Once step 0 is over the periods count from its end
//! ([`super::pacing`]).

use super::{MultiProcess, Options, Ports};
use crate::engine::World;
use anyhow::{bail, Result};
use std::time::{Duration, Instant};

/// The node listing behind a check of the processes that never told their
/// pid costs milliseconds: at most this often (during start-up only).
pub(super) const LISTING_EVERY: Duration = Duration::from_millis(200);

impl MultiProcess {
    /// This exchange is the run's first: step 0, the start-up exchange.
    pub(super) fn starting(&self) -> bool {
        self.counters.steps == 0
    }

    /// How long the world waits for the answers of this step when nothing
    /// else ends the wait: the start-up timeout at step 0, else (lockstep)
    /// the answer timeout. Realtime steps after step 0 end at their
    /// deadline first.
    pub(super) fn patience(&self) -> Duration {
        if self.starting() {
            self.opts.startup_timeout
        } else {
            self.opts.answer_timeout
        }
    }

    /// A stop was asked for (SIGINT, SIGTERM) while the start-up exchange
    /// waits: it ends at once, the run stops after step 0, as after any
    /// step (later steps are bounded by their deadline or answer timeout).
    pub(super) fn interrupted(&self) -> bool {
        self.starting() && flock_transport::signal::requested()
    }

    /// During start-up only: an agent (or the leader) that has not told its
    /// pid yet is gone when its node is among the run's dead ones or its
    /// ports are no longer there. The listing also removes what the dead
    /// nodes left in shared memory.
    pub(super) fn check_unknown_pids(&mut self, w: &World) {
        let unknown_agent = self
            .roster
            .agents
            .iter()
            .any(|ag| ag.alive && !ag.answered && ag.pid.is_none());
        let unknown_leader =
            self.ports.has_leader() && self.leader.alive && self.leader.pid.is_none();
        if !self.starting()
            || !(unknown_agent || unknown_leader)
            || self
                .last_listing
                .is_some_and(|t| t.elapsed() < LISTING_EVERY)
        {
            return;
        }
        self.last_listing = Some(Instant::now());
        let dead = self.ports.dead_nodes();
        let mut lost = Vec::new();
        for (a, ag) in self.roster.agents.iter().enumerate() {
            if ag.alive && !ag.answered && ag.pid.is_none() {
                let suffix = format!("/agent-{}", ag.id);
                if dead.iter().any(|n| n.ends_with(&suffix)) || !self.ports.agent_present(a) {
                    lost.push(a);
                }
            }
        }
        for a in lost {
            self.lose_agent(w, a, "controller gone before its first answer");
        }
        let gone = dead.iter().any(|n| n.ends_with("/leader")) || !self.ports.leader_present();
        if unknown_leader && gone {
            self.lose_leader(w);
        }
    }

    /// The end of the start-up exchange: an agent that is alive but gave no
    /// answer within the start-up timeout is unresponsive at once (the lost
    /// policy applies until it answers, as for one stopped later): its
    /// robot is not left to a torque nobody computed.
    pub(super) fn end_startup(&mut self, w: &World) {
        if !self.starting() || self.interrupted() {
            return;
        }
        let silent: Vec<usize> = (0..self.roster.agents.len())
            .filter(|&a| {
                let ag = &self.roster.agents[a];
                ag.alive && w.active[ag.robot] && !ag.answered
            })
            .collect();
        let s = self.opts.startup_timeout.as_secs_f64();
        for a in silent {
            self.unresponsive(w, a, &format!("no first answer within {s:.0} s"));
        }
    }
}

/// Warns when the open-file limit (raised as far as allowed) is too low
/// for `n` agents' ports.
pub(super) fn warn_open_files(n: usize) {
    match flock_transport::config::raise_nofile_limit() {
        Ok((_, after)) if (after as usize) < 16 * n + 64 => eprintln!(
            "warning: only {after} open files allowed; {n} agents need about {} (raise `ulimit -n`)",
            16 * n + 64
        ),
        Ok(_) => {}
        Err(e) => eprintln!("warning: cannot raise the open-file limit: {e}"),
    }
}

/// Waits until every agent's ports and the leader's are there, at most the
/// start-up timeout (an error saying whom to start), or a stop.
pub(super) fn wait_for_processes(
    ports: &dyn Ports,
    opts: &Options,
    stop: &dyn Fn() -> bool,
) -> Result<()> {
    let t = Instant::now();
    loop {
        let missing = ports.missing_agents();
        let leader_ok = ports.leader_present();
        if missing.is_empty() && leader_ok {
            return Ok(());
        }
        if stop() {
            bail!("interrupted while waiting for the agents");
        }
        if t.elapsed() > opts.startup_timeout {
            let mut what = Vec::new();
            if !missing.is_empty() {
                what.push(format!("the agents of robots {}", list(&missing)));
            }
            if !leader_ok {
                what.push("the leader".to_string());
            }
            bail!(
                "after {:.0} s still waiting for {} of run `{}`: start them with `agent --run {} --id <i>` (and `leader --run {} --scenario …`), or use scripts/spawn.sh",
                opts.startup_timeout.as_secs_f64(),
                what.join(" and "),
                opts.run,
                opts.run,
                opts.run
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn list(ids: &[u32]) -> String {
    ids.iter()
        .map(|i| i.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}
