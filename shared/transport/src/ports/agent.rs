//! An agent process's ports: its neighbourhoods in, its torques out.

use super::open::{claim, report_refusal, Opener};
use super::{EventService, NbService, TorqueService};
use crate::config::{node, RunName};
use crate::msg::{NeighbourhoodHeader, TorqueMsg, WireBody};
use crate::{iox, IpcError};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// Every port of an agent process.
pub struct AgentPorts {
    pub(super) id: u32,
    pub(super) nbhd_sub: Subscriber<ipc::Service, [WireBody], NeighbourhoodHeader>,
    pub(super) wake_listener: Listener<ipc::Service>,
    pub(super) ready_notifier: Notifier<ipc::Service>,
    pub(super) torque_pub: Publisher<ipc::Service, TorqueMsg, ()>,
    #[allow(dead_code)] // held: the service lives as long as its ports
    pub(super) torque: TorqueService,
    #[allow(dead_code)] // held: the service lives as long as its ports
    pub(super) node: Node<ipc::Service>,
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
        let open = Opener {
            node: &node,
            run,
            deadline: Instant::now() + wait,
            wait,
            stop,
        };
        let nb_name = run.world_service(world_pid, &format!("nbhd/{id}"));
        let nbhd: NbService = open.neighbourhoods(&nb_name)?;
        let wk_name = run.world_service(world_pid, &format!("wake/{id}"));
        let wake: EventService = open.event(&wk_name)?;
        let ready: EventService = open.event(&run.world_service(world_pid, "ready"))?;
        let tq_name = run.world_service(world_pid, &format!("torque/{id}"));
        let torque: TorqueService = open.plain(&tq_name)?;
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
