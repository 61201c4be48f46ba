//! The leader process's ports: the world's requests in, its state out.

use super::open::{claim, Opener};
use super::{EventService, LeaderRequestService, LeaderStateService};
use crate::config::{node, RunName};
use crate::msg::{LeaderMsg, LeaderRequest, LEADER_ID};
use crate::{iox, IpcError};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// Every port of the leader process.
pub struct LeaderPorts {
    pub(super) request_sub: Subscriber<ipc::Service, LeaderRequest, ()>,
    pub(super) wake_listener: Listener<ipc::Service>,
    pub(super) ready_notifier: Notifier<ipc::Service>,
    pub(super) state_pub: Publisher<ipc::Service, LeaderMsg, ()>,
    #[allow(dead_code)] // held: the service lives as long as its ports
    pub(super) node: Node<ipc::Service>,
}

impl LeaderPorts {
    pub fn open(
        run: &RunName,
        world_pid: u32,
        wait: Duration,
        stop: &dyn Fn() -> bool,
    ) -> Result<Self, IpcError> {
        let node = node(run, "leader")?;
        let open = Opener {
            node: &node,
            run,
            deadline: Instant::now() + wait,
            wait,
            stop,
        };
        let name = |s: &str| run.world_service(world_pid, s);
        let request: LeaderRequestService = open.plain(&name("leader/request"))?;
        let wake: EventService = open.event(&name("leader/wake"))?;
        let ready: EventService = open.event(&name("ready"))?;
        let state: LeaderStateService = open.plain(&name("leader/state"))?;
        let request_sub = request
            .subscriber_builder()
            .create()
            .map_err(iox("leader request subscriber"))?;
        let wake_listener = wake
            .listener_builder()
            .create()
            .map_err(iox("leader wake listener"))?;
        let ready_notifier = ready
            .notifier_builder()
            .default_event_id(EventId::new(LEADER_ID as usize))
            .create()
            .map_err(iox("leader ready notifier"))?;
        let state_pub =
            claim(run, "leader", || state.publisher_builder().create()).ok_or_else(|| {
                IpcError::Refused(format!("run `{run}` already has a live leader process"))
            })?;
        Ok(LeaderPorts {
            request_sub,
            wake_listener,
            ready_notifier,
            state_pub,
            node,
        })
    }
}
