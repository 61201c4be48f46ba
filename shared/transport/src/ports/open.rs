//! A process's side of the run's services: open what the world created
//! (waiting while it sets up, refusing one of another layout at once) and
//! claim the single publisher that makes it the robot's (or the leader's)
//! process.

use super::{sname, EventService, NbService};
use crate::cleanup::cleanup_dead_nodes;
use crate::config::{node, RunName};
use crate::msg::{monotonic_ns, NeighbourhoodHeader, RefusalMsg, WireBody};
use crate::IpcError;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::EventOpenError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use iceoryx2::service::port_factory::publish_subscribe;
use std::time::{Duration, Instant};

/// Opens a service that the world creates, waiting while it does not exist
/// yet; refuses at once a service of another message layout.
fn open_retry<T, E: std::fmt::Debug>(
    at: &Opener,
    name: &str,
    mut open: impl FnMut() -> Result<T, E>,
    classify: impl Fn(&E) -> Retry,
) -> Result<T, IpcError> {
    let Opener {
        run,
        deadline,
        wait,
        stop,
        ..
    } = *at;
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
                        secs: wait.as_secs_f64(),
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

pub(super) enum Retry {
    Again,
    Incompatible,
    Fatal,
}

pub(super) fn classify_pubsub(e: &PublishSubscribeOpenError) -> Retry {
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

pub(super) fn classify_event(e: &EventOpenError) -> Retry {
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

/// How long a process taking over a robot (or the leader) keeps trying
/// while the only other holder of the slot is a dead node.
const CLAIM_PATIENCE: Duration = Duration::from_secs(3);

/// Creates the single publisher that makes this process `who` (`agent-<id>`
/// or `leader`). The slot may still be held by a killed predecessor whose
/// resources nobody has cleaned up yet (iceoryx2 #601, #1584), or whose
/// clean-up the world is doing right now (#1578): while no *live* node other
/// than this one has the name, clean up and retry with a growing pause.
/// `None`: another live process holds it.
pub(super) fn claim<T, E>(
    run: &RunName,
    who: &str,
    mut create: impl FnMut() -> Result<T, E>,
) -> Option<T> {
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

/// Opens the services a world created, all before one deadline.
pub(super) struct Opener<'a> {
    pub node: &'a Node<ipc::Service>,
    pub run: &'a RunName,
    pub deadline: Instant,
    /// The whole wait that `deadline` ends (for messages).
    pub wait: Duration,
    pub stop: &'a dyn Fn() -> bool,
}

impl Opener<'_> {
    /// An event service (a wake-up, the ready event).
    pub fn event(&self, name: &str) -> Result<EventService, IpcError> {
        let sn = sname(name)?;
        let open = || self.node.service_builder(&sn).event().open();
        open_retry(self, name, open, classify_event)
    }

    /// A service of plain messages (torques, the leader's requests and state).
    pub fn plain<T: std::fmt::Debug + ZeroCopySend>(
        &self,
        name: &str,
    ) -> Result<publish_subscribe::PortFactory<ipc::Service, T, ()>, IpcError> {
        let sn = sname(name)?;
        let open = || {
            self.node
                .service_builder(&sn)
                .publish_subscribe::<T>()
                .open()
        };
        open_retry(self, name, open, classify_pubsub)
    }

    /// An agent's neighbourhoods (bodies under a header).
    pub fn neighbourhoods(&self, name: &str) -> Result<NbService, IpcError> {
        let sn = sname(name)?;
        let open = || {
            self.node
                .service_builder(&sn)
                .publish_subscribe::<[WireBody]>()
                .user_header::<NeighbourhoodHeader>()
                .open()
        };
        open_retry(self, name, open, classify_pubsub)
    }
}
