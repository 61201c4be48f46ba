//! The ports of each kind of process, built from the run's service names.

use super::cleanup::cleanup_dead_nodes;
use super::config::{node, RunName};
use super::{iox, IpcError};
use crate::msg::WireBody;
use crate::msg::{
    monotonic_ns, LeaderMsg, LeaderRequest, NeighbourhoodHeader, RefusalMsg, TorqueMsg, LEADER_ID,
};
use flock::body::Body;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::{EventCreateError, EventOpenError};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeCreateError, PublishSubscribeOpenError,
};
use iceoryx2::service::port_factory::{event, publish_subscribe};
use std::time::{Duration, Instant};

mod serving;
#[cfg(test)]
mod tests;

pub type NbService = publish_subscribe::PortFactory<ipc::Service, [WireBody], NeighbourhoodHeader>;
pub type TorqueService = publish_subscribe::PortFactory<ipc::Service, TorqueMsg, ()>;
pub type LeaderRequestService = publish_subscribe::PortFactory<ipc::Service, LeaderRequest, ()>;
pub type LeaderStateService = publish_subscribe::PortFactory<ipc::Service, LeaderMsg, ()>;
pub type EventService = event::PortFactory<ipc::Service>;
pub type RefusalService = publish_subscribe::PortFactory<ipc::Service, RefusalMsg, ()>;

/// How many refused processes may report at once.
const REFUSERS: usize = 16;

/// Ports per endpoint leave room for a restarted process while its dead
/// predecessor has not been cleaned up yet.
const SPARE: usize = 4;

fn sname(s: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(s).map_err(iox(format!("service name {s}")))
}

/// An iceoryx2 error of creating a service, told apart by its variant
/// (never by its text).
trait CreateError: std::fmt::Debug {
    /// The service exists already (the remains of a dead world).
    fn already_exists(&self) -> bool;
}

impl CreateError for PublishSubscribeCreateError {
    fn already_exists(&self) -> bool {
        matches!(self, PublishSubscribeCreateError::AlreadyExists)
    }
}

impl CreateError for EventCreateError {
    fn already_exists(&self) -> bool {
        matches!(self, EventCreateError::AlreadyExists)
    }
}

/// Creates the service `name`, replacing a stale one a killed world left
/// behind (iceoryx2 #1584) and retrying while a clean-up runs elsewhere
/// (#1578).
fn create_with_retry<T, E: CreateError>(
    node: &Node<ipc::Service>,
    run: &RunName,
    name: &str,
    pattern: MessagingPattern,
    mut make: impl FnMut(&ServiceName) -> Result<T, E>,
) -> Result<T, IpcError> {
    let service = sname(name)?;
    let mut last = String::new();
    for attempt in 0..20 {
        match make(&service) {
            Ok(s) => return Ok(s),
            Err(e) => {
                if e.already_exists() {
                    cleanup_dead_nodes(run);
                    // SAFETY: only the world creates these services, and the
                    // registry guarantees one live world per run name; what
                    // exists now is the remains of a dead one.
                    let _ = unsafe { node.force_remove_service(&service, pattern) };
                }
                last = format!("{e:?}");
                std::thread::sleep(Duration::from_millis(5 * (attempt + 1)));
            }
        }
    }
    Err(IpcError::Iceoryx {
        what: format!("creating service {name}"),
        detail: last,
    })
}

/// A service of plain messages with one publisher, created by the world.
fn plain_service<T: std::fmt::Debug + ZeroCopySend>(
    node: &Node<ipc::Service>,
    run: &RunName,
    name: &str,
    buffer: usize,
) -> Result<publish_subscribe::PortFactory<ipc::Service, T, ()>, IpcError> {
    create_with_retry(node, run, name, MessagingPattern::PublishSubscribe, |n| {
        node.service_builder(n)
            .publish_subscribe::<T>()
            // one live publisher: a second process for the same end is refused
            .max_publishers(1)
            .max_subscribers(SPARE)
            .max_nodes(2 * SPARE)
            .subscriber_max_buffer_size(buffer)
            .history_size(0)
            .enable_safe_overflow(true)
            .create()
    })
}

/// A wake-up event service between the world and one process.
fn wake_service(
    node: &Node<ipc::Service>,
    run: &RunName,
    name: &str,
) -> Result<EventService, IpcError> {
    create_with_retry(node, run, name, MessagingPattern::Event, |n| {
        node.service_builder(n)
            .event()
            .max_notifiers(SPARE)
            .max_listeners(SPARE)
            .max_nodes(2 * SPARE)
            .create()
    })
}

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
        let ready = create_with_retry(&node, run, &ready_name, MessagingPattern::Event, |n| {
            node.service_builder(n)
                .event()
                .max_notifiers(SPARE * senders)
                .max_listeners(SPARE)
                .max_nodes(SPARE * senders + SPARE)
                .event_id_max_value(dead_event.max(255))
                .notifier_dead_event(EventId::new(dead_event))
                .create()
        })?;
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
        let refusals = create_with_retry(
            &node,
            run,
            &rf_name,
            MessagingPattern::PublishSubscribe,
            |n| {
                node.service_builder(n)
                    .publish_subscribe::<RefusalMsg>()
                    .max_publishers(REFUSERS)
                    .max_subscribers(SPARE)
                    .max_nodes(REFUSERS + SPARE)
                    .subscriber_max_buffer_size(REFUSERS)
                    .history_size(0)
                    .enable_safe_overflow(true)
                    .create()
            },
        )?;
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
    pub fn drain_refusals(&self, mut f: impl FnMut(RefusalMsg)) -> Result<(), IpcError> {
        while let Some(s) = self
            .refusals_sub
            .receive()
            .map_err(iox("receiving a refusal"))?
        {
            f(*s.payload());
        }
        Ok(())
    }

    fn agent_link(
        node: &Node<ipc::Service>,
        run: &RunName,
        pid: u32,
        id: u32,
        max_neighbours: usize,
    ) -> Result<AgentLink, IpcError> {
        let nb_name = run.world_service(pid, &format!("nbhd/{id}"));
        let nbhd = create_with_retry(
            node,
            run,
            &nb_name,
            MessagingPattern::PublishSubscribe,
            |n| {
                node.service_builder(n)
                    .publish_subscribe::<[WireBody]>()
                    .user_header::<NeighbourhoodHeader>()
                    .max_publishers(1)
                    .max_subscribers(SPARE)
                    .max_nodes(2 * SPARE)
                    .subscriber_max_buffer_size(2)
                    .history_size(0)
                    .enable_safe_overflow(true)
                    .create()
            },
        )?;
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
    /// (no later: see [`super::wait`]); calls `f(sender id)` for each.
    pub fn wait_ready_until(&self, deadline_ns: u64, f: impl FnMut(usize)) -> Result<(), IpcError> {
        super::wait::wait_until(&self.ready_listener, deadline_ns, f, "waiting for torques")
            .map(|_| ())
    }

    /// Takes whatever is pending without waiting.
    pub fn poll_ready(&self, mut f: impl FnMut(usize)) -> Result<(), IpcError> {
        self.ready_listener
            .try_wait(|a| f(a.id.as_value()))
            .map_err(iox("polling for torques"))?;
        Ok(())
    }

    /// Every torque agent `a` has sent since the last call, oldest first.
    pub fn drain_torques(&self, a: usize, mut f: impl FnMut(TorqueMsg)) -> Result<(), IpcError> {
        while let Some(s) = self.agents[a]
            .torque_sub
            .receive()
            .map_err(iox("receiving a torque"))?
        {
            f(*s.payload());
        }
        Ok(())
    }

    pub fn send_leader_request(&self, req: LeaderRequest) -> Result<(), IpcError> {
        let l = self.leader.as_ref().expect("a leader link");
        l.request_pub
            .send_copy(req)
            .map_err(iox("send of a leader request"))?;
        l.wake_notifier
            .notify()
            .map_err(iox("wake-up of the leader"))?;
        Ok(())
    }

    pub fn drain_leader(&self, mut f: impl FnMut(LeaderMsg)) -> Result<(), IpcError> {
        let l = self.leader.as_ref().expect("a leader link");
        while let Some(s) = l.state_sub.receive().map_err(iox("receiving the leader"))? {
            f(*s.payload());
        }
        Ok(())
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

pub use super::wait::wait_events;

/// Opens a service that the world creates, waiting while it does not exist
/// yet; refuses at once a service of another message layout.
fn open_retry<T, E: std::fmt::Debug>(
    run: &RunName,
    name: &str,
    deadline: Instant,
    stop: &dyn Fn() -> bool,
    mut open: impl FnMut() -> Result<T, E>,
    classify: impl Fn(&E) -> Retry,
) -> Result<T, IpcError> {
    loop {
        match open() {
            Ok(s) => return Ok(s),
            Err(e) => match classify(&e) {
                Retry::Incompatible => {
                    return Err(IpcError::IncompatibleLayout {
                        run: run.to_string(),
                        detail: format!("{name}: {e:?}"),
                    })
                }
                Retry::Again if Instant::now() < deadline => {
                    if stop() {
                        return Err(IpcError::Interrupted);
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
                Retry::Again => {
                    return Err(IpcError::Timeout {
                        secs: 0.0,
                        what: format!(
                            "no world of run `{run}` appeared ({name}: {e:?}); is the world running with --run {run}?"
                        ),
                    })
                }
                Retry::Fatal => {
                    return Err(IpcError::Iceoryx {
                        what: format!("opening {name}"),
                        detail: format!("{e:?}"),
                    })
                }
            },
        }
    }
}

enum Retry {
    Again,
    Incompatible,
    Fatal,
}

fn classify_pubsub(e: &PublishSubscribeOpenError) -> Retry {
    use PublishSubscribeOpenError as E;
    match e {
        E::IncompatibleTypes
        | E::IncompatibleAttributes
        | E::IncompatibleMessagingPattern
        | E::IncompatibleOverflowBehavior => Retry::Incompatible,
        E::DoesNotExist
        | E::ServiceInCorruptedState
        | E::IsMarkedForDestruction
        | E::HangsInCreation
        | E::InsufficientPermissions
        | E::Interrupt => Retry::Again,
        _ => Retry::Fatal,
    }
}

fn classify_event(e: &EventOpenError) -> Retry {
    use EventOpenError as E;
    match e {
        E::IncompatibleMessagingPattern
        | E::IncompatibleAttributes
        | E::IncompatibleDeadline
        | E::IncompatibleNotifierCreatedEvent
        | E::IncompatibleNotifierDroppedEvent
        | E::IncompatibleNotifierDeadEvent => Retry::Incompatible,
        // the remaining variants (marked for destruction, hangs in
        // creation, sizes of a world still setting up, …) pass while the
        // world sets up or cleans up
        _ => Retry::Again,
    }
}

/// Every port of an agent process.
pub struct AgentPorts {
    id: u32,
    nbhd_sub: Subscriber<ipc::Service, [WireBody], NeighbourhoodHeader>,
    wake_listener: Listener<ipc::Service>,
    ready_notifier: Notifier<ipc::Service>,
    torque_pub: Publisher<ipc::Service, TorqueMsg, ()>,
    #[allow(dead_code)] // held: the service lives as long as its ports
    torque: TorqueService,
    #[allow(dead_code)] // held: the service lives as long as its ports
    node: Node<ipc::Service>,
}

impl AgentPorts {
    /// Opens the agent's services (waiting up to `wait` for the world) and
    /// creates its ports, the torque publisher last: once it exists, the
    /// world counts the agent as present. A live agent with the same id
    /// makes this fail with a clear message.
    pub fn open(
        run: &RunName,
        world_pid: u32,
        id: u32,
        wait: Duration,
        stop: &dyn Fn() -> bool,
    ) -> Result<Self, IpcError> {
        let node = node(run, &format!("agent-{id}"))?;
        let deadline = Instant::now() + wait;
        let nb_name = run.world_service(world_pid, &format!("nbhd/{id}"));
        let nb = sname(&nb_name)?;
        let nbhd: NbService = open_retry(
            run,
            &nb_name,
            deadline,
            stop,
            || {
                node.service_builder(&nb)
                    .publish_subscribe::<[WireBody]>()
                    .user_header::<NeighbourhoodHeader>()
                    .open()
            },
            classify_pubsub,
        )?;
        let wk_name = run.world_service(world_pid, &format!("wake/{id}"));
        let wk = sname(&wk_name)?;
        let wake: EventService = open_retry(
            run,
            &wk_name,
            deadline,
            stop,
            || node.service_builder(&wk).event().open(),
            classify_event,
        )?;
        let rd_name = run.world_service(world_pid, "ready");
        let rd = sname(&rd_name)?;
        let ready: EventService = open_retry(
            run,
            &rd_name,
            deadline,
            stop,
            || node.service_builder(&rd).event().open(),
            classify_event,
        )?;
        let tq_name = run.world_service(world_pid, &format!("torque/{id}"));
        let tq = sname(&tq_name)?;
        let torque: TorqueService = open_retry(
            run,
            &tq_name,
            deadline,
            stop,
            || {
                node.service_builder(&tq)
                    .publish_subscribe::<TorqueMsg>()
                    .open()
            },
            classify_pubsub,
        )?;
        let nbhd_sub = nbhd
            .subscriber_builder()
            .create()
            .map_err(iox(format!("subscriber of {nb_name}")))?;
        let wake_listener = wake
            .listener_builder()
            .create()
            .map_err(iox(format!("listener of {wk_name}")))?;
        let ready_notifier = ready
            .notifier_builder()
            .default_event_id(EventId::new(id as usize))
            .create()
            .map_err(iox("ready notifier"))?;
        let torque_pub = match claim(run, &format!("agent-{id}"), || {
            torque.publisher_builder().create()
        }) {
            Some(p) => p,
            None => {
                report_refusal(run, world_pid, id, crate::msg::refusal::ID_TAKEN);
                return Err(IpcError::Refused(format!(
                    "robot {id} of run `{run}` already has a live agent; stop it first (or use another id)"
                )));
            }
        };
        Ok(AgentPorts {
            id,
            nbhd_sub,
            wake_listener,
            ready_notifier,
            torque_pub,
            torque,
            node,
        })
    }
}

/// How long a process taking over a robot (or the leader) keeps trying
/// while the only other holder of the slot is a dead node.
const CLAIM_PATIENCE: Duration = Duration::from_secs(3);

/// Creates the single publisher that makes this process `who` (`agent-<id>`
/// or `leader`). The slot may still be held by a killed predecessor whose
/// resources nobody has cleaned up yet (iceoryx2 #601, #1584), or whose
/// clean-up the world is doing right now (#1578): while no *live* node other
/// than this one has the name, clean up and retry with a growing pause.
/// `None`: another live process holds it.
fn claim<T, E>(run: &RunName, who: &str, mut create: impl FnMut() -> Result<T, E>) -> Option<T> {
    let name = run.node_name(who);
    let end = std::time::Instant::now() + CLAIM_PATIENCE;
    let mut pause = Duration::from_millis(5);
    loop {
        if let Ok(p) = create() {
            return Some(p);
        }
        // this process's own node has the name too
        let others = crate::cleanup::live_nodes(run)
            .iter()
            .filter(|n| **n == name)
            .count()
            .saturating_sub(1);
        if others > 0 || std::time::Instant::now() >= end {
            return None;
        }
        cleanup_dead_nodes(run);
        std::thread::sleep(pause);
        pause = (pause * 2).min(Duration::from_millis(200));
    }
}

/// Tells the world of `world_pid` that a process claiming robot `id` was
/// refused (best effort: a world that is gone or full hears nothing).
pub fn report_refusal(run: &RunName, world_pid: u32, id: u32, reason: u32) {
    let Ok(node) = node(run, &format!("refused-{id}")) else {
        return;
    };
    let Ok(name) = sname(&run.world_service(world_pid, "refused")) else {
        return;
    };
    let Ok(svc) = node
        .service_builder(&name)
        .publish_subscribe::<RefusalMsg>()
        .open()
    else {
        return;
    };
    if let Ok(p) = svc.publisher_builder().create() {
        let sent = p.send_copy(RefusalMsg {
            id,
            pid: std::process::id(),
            reason,
            _pad: 0,
            t_publish_ns: monotonic_ns(),
        });
        if matches!(sent, Ok(n) if n > 0) {
            // the sample lives in this publisher's memory: give the world,
            // which reads refusals every step, the time to take it
            std::thread::sleep(Duration::from_millis(300));
        }
    }
}

/// Every port of the leader process.
pub struct LeaderPorts {
    request_sub: Subscriber<ipc::Service, LeaderRequest, ()>,
    wake_listener: Listener<ipc::Service>,
    ready_notifier: Notifier<ipc::Service>,
    state_pub: Publisher<ipc::Service, LeaderMsg, ()>,
    #[allow(dead_code)] // held: the service lives as long as its ports
    node: Node<ipc::Service>,
}

impl LeaderPorts {
    pub fn open(
        run: &RunName,
        world_pid: u32,
        wait: Duration,
        stop: &dyn Fn() -> bool,
    ) -> Result<Self, IpcError> {
        let node = node(run, "leader")?;
        let deadline = Instant::now() + wait;
        let names = ["leader/request", "leader/wake", "ready", "leader/state"]
            .map(|s| run.world_service(world_pid, s));
        let sn: Vec<ServiceName> = names.iter().map(|n| sname(n)).collect::<Result<_, _>>()?;
        let request: LeaderRequestService = open_retry(
            run,
            &names[0],
            deadline,
            stop,
            || {
                node.service_builder(&sn[0])
                    .publish_subscribe::<LeaderRequest>()
                    .open()
            },
            classify_pubsub,
        )?;
        let wake: EventService = open_retry(
            run,
            &names[1],
            deadline,
            stop,
            || node.service_builder(&sn[1]).event().open(),
            classify_event,
        )?;
        let ready: EventService = open_retry(
            run,
            &names[2],
            deadline,
            stop,
            || node.service_builder(&sn[2]).event().open(),
            classify_event,
        )?;
        let state: LeaderStateService = open_retry(
            run,
            &names[3],
            deadline,
            stop,
            || {
                node.service_builder(&sn[3])
                    .publish_subscribe::<LeaderMsg>()
                    .open()
            },
            classify_pubsub,
        )?;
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
