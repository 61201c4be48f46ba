//! The world's ends of the run's services: one [`AgentLink`] per robot, a
//! [`LeaderLink`], the ready listener and the refusals.

use super::services::{
    neighbourhood_service, plain_service, ready_service, refusal_service, wake_service,
};
use super::{drain, publish_and_notify, wait_events};
use super::{
    EventService, LeaderRequestService, LeaderStateService, NbService, RefusalService,
    TorqueService,
};
use crate::cleanup::cleanup_dead_nodes;
use crate::config::{node, RunName};
use crate::msg::{LeaderMsg, LeaderRequest, NeighbourhoodHeader, RefusalMsg, TorqueMsg, WireBody};
use crate::{iox, IpcError};
use flock::body::Body;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::time::Duration;

/// The world's end of one agent.
pub struct AgentLink {
    id: u32,
    #[allow(dead_code)] // held: the service lives as long as its ports
    nbhd: NbService,
    nbhd_pub: Publisher<ipc::Service, [WireBody], NeighbourhoodHeader>,
    #[allow(dead_code)] // held: the service lives as long as its ports
    wake: EventService,
    wake_notifier: Notifier<ipc::Service>,
    torque: TorqueService,
    torque_sub: Subscriber<ipc::Service, TorqueMsg, ()>,
}

impl AgentLink {
    /// The agent's ports are all there (it creates its torque publisher last).
    pub fn present(&self) -> bool {
        self.torque.dynamic_config().number_of_publishers() > 0
    }
}

/// The world's end of the leader.
pub struct LeaderLink {
    #[allow(dead_code)] // held: the service lives as long as its ports
    request: LeaderRequestService,
    request_pub: Publisher<ipc::Service, LeaderRequest, ()>,
    #[allow(dead_code)] // held: the service lives as long as its ports
    wake: EventService,
    wake_notifier: Notifier<ipc::Service>,
    state: LeaderStateService,
    state_sub: Subscriber<ipc::Service, LeaderMsg, ()>,
}

impl LeaderLink {
    pub fn present(&self) -> bool {
        self.state.dynamic_config().number_of_publishers() > 0
    }
}

/// Every port of the world process.
pub struct WorldPorts {
    run: RunName,
    #[allow(dead_code)] // held: the service lives as long as its ports
    ready: EventService,
    ready_listener: Listener<ipc::Service>,
    agents: Vec<AgentLink>,
    leader: Option<LeaderLink>,
    /// Event id that the ready service sends when a dead notifier is cleaned up.
    dead_event: usize,
    #[allow(dead_code)] // held: the service lives as long as its ports
    refusals: RefusalService,
    refusals_sub: Subscriber<ipc::Service, RefusalMsg, ()>,
    #[allow(dead_code)] // held: the service lives as long as its ports
    node: Node<ipc::Service>,
}

impl WorldPorts {
    /// Creates every service of the run, sized for these robot ids and
    /// neighbourhoods of up to `max_neighbours` bodies.
    pub fn create(
        run: &RunName,
        ids: &[u32],
        with_leader: bool,
        max_neighbours: usize,
    ) -> Result<Self, IpcError> {
        cleanup_dead_nodes(run);
        let node = node(run, "world")?;
        let pid = std::process::id();
        let n = ids.len();
        let max_id = ids.iter().copied().max().unwrap_or(0) as usize;
        let dead_event = max_id + 1;
        let senders = n + 1;
        let ready_name = run.world_service(pid, "ready");
        let ready = ready_service(&node, run, &ready_name, senders, dead_event)?;
        let ready_listener = ready
            .listener_builder()
            .create()
            .map_err(iox("world ready listener"))?;
        let mut agents = Vec::with_capacity(n);
        for &id in ids {
            agents.push(Self::agent_link(&node, run, pid, id, max_neighbours)?);
        }
        let leader = if with_leader {
            Some(Self::leader_link(&node, run, pid)?)
        } else {
            None
        };
        let rf_name = run.world_service(pid, "refused");
        let refusals = refusal_service(&node, run, &rf_name)?;
        let refusals_sub = refusals
            .subscriber_builder()
            .create()
            .map_err(iox("refusal subscriber"))?;
        Ok(WorldPorts {
            run: run.clone(),
            ready,
            ready_listener,
            agents,
            leader,
            dead_event,
            refusals,
            refusals_sub,
            node,
        })
    }

    /// Refusals reported since the last call.
    pub fn drain_refusals(&self, f: impl FnMut(RefusalMsg)) -> Result<(), IpcError> {
        drain(&self.refusals_sub, "receiving a refusal", f)
    }

    fn agent_link(
        node: &Node<ipc::Service>,
        run: &RunName,
        pid: u32,
        id: u32,
        max_neighbours: usize,
    ) -> Result<AgentLink, IpcError> {
        let nb_name = run.world_service(pid, &format!("nbhd/{id}"));
        let nbhd = neighbourhood_service(node, run, &nb_name)?;
        let nbhd_pub = nbhd
            .publisher_builder()
            .initial_max_slice_len(max_neighbours.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(iox(format!("publisher of {nb_name}")))?;
        let wake_name = run.world_service(pid, &format!("wake/{id}"));
        let wake = wake_service(node, run, &wake_name)?;
        let wake_notifier = wake
            .notifier_builder()
            .create()
            .map_err(iox(format!("notifier of {wake_name}")))?;
        let tq_name = run.world_service(pid, &format!("torque/{id}"));
        let torque: TorqueService = plain_service(node, run, &tq_name, 4)?;
        let torque_sub = torque
            .subscriber_builder()
            .create()
            .map_err(iox(format!("subscriber of {tq_name}")))?;
        Ok(AgentLink {
            id,
            nbhd,
            nbhd_pub,
            wake,
            wake_notifier,
            torque,
            torque_sub,
        })
    }

    fn leader_link(
        node: &Node<ipc::Service>,
        run: &RunName,
        pid: u32,
    ) -> Result<LeaderLink, IpcError> {
        let rq_name = run.world_service(pid, "leader/request");
        let request: LeaderRequestService = plain_service(node, run, &rq_name, 4)?;
        let request_pub = request
            .publisher_builder()
            .create()
            .map_err(iox("leader request publisher"))?;
        let wk_name = run.world_service(pid, "leader/wake");
        let wake = wake_service(node, run, &wk_name)?;
        let wake_notifier = wake
            .notifier_builder()
            .create()
            .map_err(iox("leader wake notifier"))?;
        let st_name = run.world_service(pid, "leader/state");
        let state: LeaderStateService = plain_service(node, run, &st_name, 4)?;
        let state_sub = state
            .subscriber_builder()
            .create()
            .map_err(iox("leader state subscriber"))?;
        Ok(LeaderLink {
            request,
            request_pub,
            wake,
            wake_notifier,
            state,
            state_sub,
        })
    }

    /// Publishes robot `a`'s neighbourhood and wakes its agent.
    pub fn send_neighbourhood(
        &self,
        a: usize,
        header: NeighbourhoodHeader,
        bodies: &[Body],
    ) -> Result<(), IpcError> {
        let link = &self.agents[a];
        let mut s = link
            .nbhd_pub
            .loan_slice_uninit(bodies.len())
            .map_err(iox("loan of a neighbourhood"))?;
        *s.user_header_mut() = header;
        s.write_from_fn(|i| WireBody::from(bodies[i]))
            .send()
            .map_err(iox("send of a neighbourhood"))?;
        link.wake_notifier
            .notify()
            .map_err(iox("wake-up of an agent"))?;
        Ok(())
    }

    /// Waits up to `timeout` for ready events; calls `f(sender id)` for each.
    /// A signal ends the wait early (the caller looks at its stop flag).
    pub fn wait_ready(&self, timeout: Duration, mut f: impl FnMut(usize)) -> Result<(), IpcError> {
        wait_events(&self.ready_listener, timeout, &mut f, "waiting for torques")
    }

    /// Waits for ready events until CLOCK_MONOTONIC reaches `deadline_ns`
    /// (no later: see [`crate::wait`]); calls `f(sender id)` for each.
    pub fn wait_ready_until(&self, deadline_ns: u64, f: impl FnMut(usize)) -> Result<(), IpcError> {
        crate::wait::wait_until(&self.ready_listener, deadline_ns, f, "waiting for torques")
            .map(|_| ())
    }

    /// The ready listener's descriptor, for a process that waits on it and
    /// on other sources at once ([`crate::wait::wait_readable`]; take the
    /// pending events with [`WorldPorts::poll_ready`] first).
    pub fn ready_fd(&self) -> i32 {
        // SAFETY: only handed out to be polled; the listener keeps it open
        // as long as these ports live.
        unsafe { self.ready_listener.file_descriptor().native_handle() }
    }

    /// Takes whatever is pending without waiting.
    pub fn poll_ready(&self, mut f: impl FnMut(usize)) -> Result<(), IpcError> {
        self.ready_listener
            .try_wait(|a| f(a.id.as_value()))
            .map_err(iox("polling for torques"))?;
        Ok(())
    }

    /// Every torque agent `a` has sent since the last call, oldest first.
    pub fn drain_torques(&self, a: usize, f: impl FnMut(TorqueMsg)) -> Result<(), IpcError> {
        drain(&self.agents[a].torque_sub, "receiving a torque", f)
    }

    pub fn send_leader_request(&self, req: LeaderRequest) -> Result<(), IpcError> {
        let l = self.leader.as_ref().expect("a leader link");
        publish_and_notify(
            &l.request_pub,
            &l.wake_notifier,
            req,
            ["send of a leader request", "wake-up of the leader"],
        )
    }

    pub fn drain_leader(&self, f: impl FnMut(LeaderMsg)) -> Result<(), IpcError> {
        let l = self.leader.as_ref().expect("a leader link");
        drain(&l.state_sub, "receiving the leader", f)
    }

    /// Ids of the robots whose agents are not all there yet.
    pub fn missing_agents(&self) -> Vec<u32> {
        self.agents
            .iter()
            .filter(|a| !a.present())
            .map(|a| a.id)
            .collect()
    }

    pub fn leader_present(&self) -> bool {
        self.leader.as_ref().is_none_or(|l| l.present())
    }

    /// The run these ports serve.
    pub fn run(&self) -> &RunName {
        &self.run
    }

    /// The ready event id that means "a dead notifier was cleaned up".
    pub fn dead_event(&self) -> usize {
        self.dead_event
    }

    /// The run has a leader process (its scenario has a `[leader]`).
    pub fn has_leader(&self) -> bool {
        self.leader.is_some()
    }

    /// All of agent `a`'s ports are there (`a` indexes the ids given to
    /// [`WorldPorts::create`]).
    pub fn agent_present(&self, a: usize) -> bool {
        self.agents[a].present()
    }

    /// The robot id of agent `a`.
    pub fn agent_id(&self, a: usize) -> u32 {
        self.agents[a].id
    }
}
