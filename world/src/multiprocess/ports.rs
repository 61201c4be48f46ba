//! The ports the world's multi-process side uses, as a trait: the
//! iceoryx2 ports of the run ([`WorldPorts`]) in a run, a fake in-memory
//! transport in the unit tests (`fake`), so that the collection of the
//! answers and the liveness of the processes are tested without shared
//! memory or processes.

use flock::body::Body;
use flock_transport::cleanup::cleanup_dead_nodes;
use flock_transport::msg::{LeaderMsg, LeaderRequest, NeighbourhoodHeader, RefusalMsg, TorqueMsg};
use flock_transport::ports::WorldPorts;
use flock_transport::registry::{pid_alive, set_batch_scheduling};
use flock_transport::IpcError;
use std::time::Duration;

/// What the world does with the run's processes: `a` indexes the robots
/// (the scenario's order), ready events carry the sender's id (a robot id,
/// or `LEADER_ID`).
pub(crate) trait Ports {
    /// Publishes robot `a`'s neighbourhood and wakes its agent.
    fn send_neighbourhood(
        &self,
        a: usize,
        header: NeighbourhoodHeader,
        bodies: &[Body],
    ) -> Result<(), IpcError>;
    /// Every message agent `a` sent since the last call, oldest first.
    fn drain_torques(&self, a: usize, f: &mut dyn FnMut(TorqueMsg)) -> Result<(), IpcError>;
    fn send_leader_request(&self, req: LeaderRequest) -> Result<(), IpcError>;
    fn drain_leader(&self, f: &mut dyn FnMut(LeaderMsg)) -> Result<(), IpcError>;
    /// Refusals of claims reported since the last call.
    fn drain_refusals(&self, f: &mut dyn FnMut(RefusalMsg)) -> Result<(), IpcError>;
    /// Waits up to `timeout` for ready events, `f(sender id)` for each.
    fn wait_ready(&self, timeout: Duration, f: &mut dyn FnMut(usize)) -> Result<(), IpcError>;
    /// Waits for ready events until CLOCK_MONOTONIC reaches `deadline_ns`.
    fn wait_ready_until(&self, deadline_ns: u64, f: &mut dyn FnMut(usize)) -> Result<(), IpcError>;
    /// Ids of the robots whose agents are not all there yet.
    fn missing_agents(&self) -> Vec<u32>;
    /// All of agent `a`'s ports are there.
    fn agent_present(&self, a: usize) -> bool;
    /// The leader's ports are there (true without a leader).
    fn leader_present(&self) -> bool;
    /// The run has a leader process.
    fn has_leader(&self) -> bool;
    /// Whether the process `pid` is alive (`kill(pid, 0)`).
    fn pid_alive(&self, pid: u32) -> bool;
    /// Puts agent process `pid` in the batch scheduling class
    /// ([`Options::batch_agents`](super::Options::batch_agents)); a process
    /// gone or not ours is left as it is.
    fn schedule_batch(&self, pid: u32);
    /// The run's dead nodes, whose shared memory this removes.
    fn dead_nodes(&self) -> Vec<String>;
}

impl Ports for WorldPorts {
    fn send_neighbourhood(
        &self,
        a: usize,
        header: NeighbourhoodHeader,
        bodies: &[Body],
    ) -> Result<(), IpcError> {
        WorldPorts::send_neighbourhood(self, a, header, bodies)
    }
    fn drain_torques(&self, a: usize, f: &mut dyn FnMut(TorqueMsg)) -> Result<(), IpcError> {
        WorldPorts::drain_torques(self, a, f)
    }
    fn send_leader_request(&self, req: LeaderRequest) -> Result<(), IpcError> {
        WorldPorts::send_leader_request(self, req)
    }
    fn drain_leader(&self, f: &mut dyn FnMut(LeaderMsg)) -> Result<(), IpcError> {
        WorldPorts::drain_leader(self, f)
    }
    fn drain_refusals(&self, f: &mut dyn FnMut(RefusalMsg)) -> Result<(), IpcError> {
        WorldPorts::drain_refusals(self, f)
    }
    fn wait_ready(&self, timeout: Duration, f: &mut dyn FnMut(usize)) -> Result<(), IpcError> {
        WorldPorts::wait_ready(self, timeout, f)
    }
    fn wait_ready_until(&self, deadline_ns: u64, f: &mut dyn FnMut(usize)) -> Result<(), IpcError> {
        WorldPorts::wait_ready_until(self, deadline_ns, f)
    }
    fn missing_agents(&self) -> Vec<u32> {
        WorldPorts::missing_agents(self)
    }
    fn agent_present(&self, a: usize) -> bool {
        WorldPorts::agent_present(self, a)
    }
    fn leader_present(&self) -> bool {
        WorldPorts::leader_present(self)
    }
    fn has_leader(&self) -> bool {
        WorldPorts::has_leader(self)
    }
    fn pid_alive(&self, pid: u32) -> bool {
        pid_alive(pid)
    }
    fn schedule_batch(&self, pid: u32) {
        // ESRCH (gone) or EPERM (another user's): it runs as it was
        let _ = set_batch_scheduling(pid);
    }
    fn dead_nodes(&self) -> Vec<String> {
        cleanup_dead_nodes(self.run())
    }
}
