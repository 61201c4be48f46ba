//! The ports of each kind of process, built from the run's service names:
//! the world creates every service ([`services`]) and holds its ends of
//! them ([`world`]); an agent and the leader open what the world created
//! and claim their slot ([`open`], [`agent`], [`leader`]); what they do
//! with their ports in the serve loop is in [`serving`].

use super::{iox, IpcError};
use crate::msg::WireBody;
use crate::msg::{LeaderMsg, LeaderRequest, NeighbourhoodHeader, RefusalMsg, TorqueMsg};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};

mod agent;
mod leader;
mod open;
mod services;
mod serving;
#[cfg(test)]
mod tests;
mod world;

pub use super::wait::wait_events;
pub use agent::AgentPorts;
pub use leader::LeaderPorts;
pub use open::report_refusal;
pub use world::{AgentLink, LeaderLink, WorldPorts};

pub type NbService = publish_subscribe::PortFactory<ipc::Service, [WireBody], NeighbourhoodHeader>;
pub type TorqueService = publish_subscribe::PortFactory<ipc::Service, TorqueMsg, ()>;
pub type LeaderRequestService = publish_subscribe::PortFactory<ipc::Service, LeaderRequest, ()>;
pub type LeaderStateService = publish_subscribe::PortFactory<ipc::Service, LeaderMsg, ()>;
pub type EventService = event::PortFactory<ipc::Service>;
pub type RefusalService = publish_subscribe::PortFactory<ipc::Service, RefusalMsg, ()>;

fn sname(s: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(s).map_err(iox(format!("service name {s}")))
}

/// Every sample waiting on `sub`, oldest first, to `f`.
fn drain<T: std::fmt::Debug + ZeroCopySend + Copy>(
    sub: &Subscriber<ipc::Service, T, ()>,
    what: &'static str,
    mut f: impl FnMut(T),
) -> Result<(), IpcError> {
    while let Some(s) = sub.receive().map_err(iox(what))? {
        f(*s.payload());
    }
    Ok(())
}

/// Publishes `msg` and tells its reader (`what`: the two steps, for errors).
fn publish_and_notify<T: std::fmt::Debug + ZeroCopySend + Copy>(
    publisher: &Publisher<ipc::Service, T, ()>,
    notifier: &Notifier<ipc::Service>,
    msg: T,
    what: [&'static str; 2],
) -> Result<(), IpcError> {
    publisher.send_copy(msg).map_err(iox(what[0]))?;
    notifier.notify().map_err(iox(what[1]))?;
    Ok(())
}
