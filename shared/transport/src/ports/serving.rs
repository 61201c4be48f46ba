//! What an agent and the leader do with their ports in the serve loop
//! (`crate::serve`): say hello, wait for a wake-up, take the newest
//! request, answer. Methods, so that no caller touches an iceoryx2 port.

use super::{drain, publish_and_notify, wait_events, AgentPorts, LeaderPorts};
use crate::msg::{
    monotonic_ns, LeaderMsg, LeaderRequest, NeighbourhoodHeader, TorqueMsg, HELLO_STEP, LEADER_ID,
};
use crate::{iox, IpcError};
use flock::body::Body;
use iceoryx2::prelude::FileDescriptorBased;
use std::time::Duration;

impl AgentPorts {
    /// The robot this process serves.
    pub fn id(&self) -> u32 {
        self.id
    }

    /// Says "I am here, with this pid" (the world takes a restarted agent
    /// back on it).
    pub fn send_hello(&self) -> Result<(), IpcError> {
        self.send_torque(TorqueMsg {
            step: HELLO_STEP,
            sender: self.id,
            pid: std::process::id(),
            t_publish_ns: monotonic_ns(),
            ..Default::default()
        })
    }

    /// Waits up to `timeout` for the world's wake-up (a signal ends it early).
    pub fn wait_wake(&self, timeout: Duration) -> Result<(), IpcError> {
        wait_events(
            &self.wake_listener,
            timeout,
            |_| {},
            "waiting for a neighbourhood",
        )
    }

    /// The wake-up listener's descriptor, for a process that waits on it
    /// and on other sources at once ([`crate::wait::wait_readable`]; take
    /// the pending wake-ups with `wait_wake(Duration::ZERO)` first).
    pub fn wake_fd(&self) -> i32 {
        // SAFETY: only handed out to be polled; the listener keeps it open
        // as long as these ports live.
        unsafe { self.wake_listener.file_descriptor().native_handle() }
    }

    /// The newest neighbourhood waiting (older ones are dropped: only the
    /// newest matters): its header, its bodies copied into `bodies`.
    pub fn newest_neighbourhood(
        &self,
        bodies: &mut Vec<Body>,
    ) -> Result<Option<NeighbourhoodHeader>, IpcError> {
        let mut newest = None;
        while let Some(s) = self
            .nbhd_sub
            .receive()
            .map_err(iox("receiving a neighbourhood"))?
        {
            newest = Some(s);
        }
        Ok(newest.map(|s| {
            bodies.clear();
            bodies.extend(s.payload().iter().map(|&w| Body::from(w)));
            *s.user_header()
        }))
    }

    /// Publishes a torque and tells the world.
    pub fn send_torque(&self, msg: TorqueMsg) -> Result<(), IpcError> {
        publish_and_notify(
            &self.torque_pub,
            &self.ready_notifier,
            msg,
            ["sending a torque", "notifying the world"],
        )
    }
}

impl LeaderPorts {
    /// Says "I am here, with this pid" before the world asks anything.
    pub fn send_hello(&self) -> Result<(), IpcError> {
        self.send_state(LeaderMsg {
            step: HELLO_STEP,
            sender: LEADER_ID,
            pid: std::process::id(),
            t_publish_ns: monotonic_ns(),
            ..Default::default()
        })
    }

    /// Waits up to `timeout` for the world's wake-up (a signal ends it early).
    pub fn wait_wake(&self, timeout: Duration) -> Result<(), IpcError> {
        wait_events(
            &self.wake_listener,
            timeout,
            |_| {},
            "waiting for a request",
        )
    }

    /// The wake-up listener's descriptor (see [`AgentPorts::wake_fd`]).
    pub fn wake_fd(&self) -> i32 {
        // SAFETY: only handed out to be polled; the listener keeps it open
        // as long as these ports live.
        unsafe { self.wake_listener.file_descriptor().native_handle() }
    }

    /// The newest request waiting (older ones are dropped).
    pub fn newest_request(&self) -> Result<Option<LeaderRequest>, IpcError> {
        let mut newest = None;
        drain(&self.request_sub, "receiving a request", |r| {
            newest = Some(r)
        })?;
        Ok(newest)
    }

    /// Publishes the leader's state and tells the world.
    pub fn send_state(&self, msg: LeaderMsg) -> Result<(), IpcError> {
        publish_and_notify(
            &self.state_pub,
            &self.ready_notifier,
            msg,
            ["sending the leader's state", "notifying the world"],
        )
    }
}
