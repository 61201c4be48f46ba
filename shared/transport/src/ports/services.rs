//! The run's services, created by the world and sized for its processes:
//! a stale service a killed world left behind is replaced.

use super::{sname, EventService, NbService};
use crate::cleanup::cleanup_dead_nodes;
use crate::config::RunName;
use crate::msg::{NeighbourhoodHeader, RefusalMsg, WireBody};
use crate::IpcError;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::EventCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeCreateError;
use iceoryx2::service::port_factory::publish_subscribe;
use std::time::Duration;

/// How many refused processes may report at once.
const REFUSERS: usize = 16;

/// Ports per endpoint leave room for a restarted process while its dead
/// predecessor has not been cleaned up yet.
const SPARE: usize = 4;

/// An iceoryx2 error of creating a service, told apart by its variant
/// (never by its text).
pub(super) trait CreateError: std::fmt::Debug {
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
pub(super) fn create_with_retry<T, E: CreateError>(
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
pub(super) fn plain_service<T: std::fmt::Debug + ZeroCopySend>(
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
pub(super) fn wake_service(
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

/// The world's ready event: every agent and the leader notify it with
/// their id (`senders` of them); `dead_event` is sent when a dead notifier
/// is cleaned up.
pub(super) fn ready_service(
    node: &Node<ipc::Service>,
    run: &RunName,
    name: &str,
    senders: usize,
    dead_event: usize,
) -> Result<EventService, IpcError> {
    create_with_retry(node, run, name, MessagingPattern::Event, |n| {
        node.service_builder(n)
            .event()
            .max_notifiers(SPARE * senders)
            .max_listeners(SPARE)
            .max_nodes(SPARE * senders + SPARE)
            .event_id_max_value(dead_event.max(255))
            .notifier_dead_event(EventId::new(dead_event))
            .create()
    })
}

/// Where refused processes report (up to [`REFUSERS`] at once).
pub(super) fn refusal_service(
    node: &Node<ipc::Service>,
    run: &RunName,
    name: &str,
) -> Result<super::RefusalService, IpcError> {
    create_with_retry(node, run, name, MessagingPattern::PublishSubscribe, |n| {
        node.service_builder(n)
            .publish_subscribe::<RefusalMsg>()
            .max_publishers(REFUSERS)
            .max_subscribers(SPARE)
            .max_nodes(REFUSERS + SPARE)
            .subscriber_max_buffer_size(REFUSERS)
            .history_size(0)
            .enable_safe_overflow(true)
            .create()
    })
}

/// One agent's neighbourhoods: a slice of bodies under a header.
pub(super) fn neighbourhood_service(
    node: &Node<ipc::Service>,
    run: &RunName,
    name: &str,
) -> Result<NbService, IpcError> {
    create_with_retry(node, run, name, MessagingPattern::PublishSubscribe, |n| {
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
    })
}
