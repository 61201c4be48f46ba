//! The roster of a multi-process run: one [`Agent`] per robot (its process,
//! whether it answered this step, its misses and silences), the ready
//! events not looked at yet, and what the run registry says about which
//! process is which robot's (for the scripts, which kill by pid).

use super::MultiProcess;
use flock_transport::registry;
use flock_transport::RunName;
use std::collections::BTreeMap;

/// The world's view of the agent process of one robot.
pub(super) struct Agent {
    pub id: u32,
    /// Index of the robot in the world.
    pub robot: usize,
    pub alive: bool,
    /// The agent process's pid, from its messages.
    pub pid: Option<u32>,
    /// Whether this step's torque is in hand.
    pub answered: bool,
    /// When this step's neighbourhood went out (monotonic ns).
    pub sent_ns: Option<u64>,
    pub misses: u64,
    pub consecutive_misses: u64,
    /// Whether any message of the agent came during this step (a late or
    /// rejected answer too).
    pub heard: bool,
    /// Steps in a row during which nothing at all came from it.
    pub silent_steps: u64,
    /// Whether a torque of this agent was ever applied.
    pub controlled: bool,
}

impl Agent {
    fn new(id: u32, robot: usize) -> Self {
        Agent {
            id,
            robot,
            alive: true,
            pid: None,
            answered: false,
            sent_ns: None,
            misses: 0,
            consecutive_misses: 0,
            heard: false,
            silent_steps: 0,
            controlled: false,
        }
    }
}

/// Every agent of the run, in the scenario's order of the robots.
pub(super) struct Roster {
    pub agents: Vec<Agent>,
    /// Event id (robot id) → index in `agents`.
    pub by_event: BTreeMap<usize, usize>,
    /// Ready events taken in and not looked at yet (carried to the next
    /// wait of the step).
    pub signalled: Vec<usize>,
}

impl Roster {
    /// One live agent per robot id, none heard of yet.
    pub fn new(ids: &[u32]) -> Self {
        Roster {
            agents: ids
                .iter()
                .enumerate()
                .map(|(i, &id)| Agent::new(id, i))
                .collect(),
            by_event: ids
                .iter()
                .enumerate()
                .map(|(a, &id)| (id as usize, a))
                .collect(),
            signalled: Vec::new(),
        }
    }
}

/// The run's entry in the registry: released when the world ends, and the
/// pids last written to it.
pub(super) struct Registry {
    /// `None` where no registry is claimed (the unit tests' fake runs).
    pub guard: Option<RegistryGuard>,
    pub known_pids: registry::KnownPids,
}

/// Releases the run's registry entry when dropped.
pub(super) struct RegistryGuard(pub RunName);

impl Drop for RegistryGuard {
    fn drop(&mut self) {
        registry::release(&self.0);
    }
}

impl MultiProcess {
    /// Tells the scripts (through the registry) which process is which
    /// robot's, when that changed: they kill by these pids, not by name.
    pub(super) fn publish_pids(&mut self) {
        let Some(RegistryGuard(run)) = &self.registry.guard else {
            return;
        };
        let now = registry::KnownPids {
            leader: self.leader.pid,
            agents: self
                .roster
                .agents
                .iter()
                .filter_map(|a| a.pid.map(|p| (a.id, p)))
                .collect(),
        };
        if now != self.registry.known_pids {
            if let Err(e) = registry::write_pids(run, &now) {
                eprintln!("warning: {e}");
            }
            self.registry.known_pids = now;
        }
    }
}
