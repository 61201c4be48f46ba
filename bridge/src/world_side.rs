//! The bridge on the world's host: for every robot whose controller says
//! hello on another host, it takes the robot's place on the world's
//! services (as an agent would: `agent-<id>` node, the one torque
//! publisher) and relays between them and Zenoh.
//!
//! Which robots are remote is decided by the hellos (the remote bridges'
//! liveliness tokens `flock/<run>/agent/<id>/<zid>`), not by configuration.
//! Liveness across hosts relies on Zenoh, not on pids: a token that goes
//! (the agent died, its bridge died, the link was lost for a lease) makes
//! this bridge tell the world the robot's controller is gone
//! ([`GONE_STEP`]); its torques carry this bridge's pid, so that the world
//! sees at once when this bridge itself dies.

use crate::frame::{self, Outbound, Upstream};
use crate::inbox::Inbox;
use crate::keys;
use crate::run_info::RunInfo;
use crate::{zerr, BridgeError, Log};
use flock::body::Body;
use flock_transport::msg::{gone, monotonic_ns, TorqueMsg, GONE_STEP, HELLO_STEP};
use flock_transport::ports::AgentPorts;
use flock_transport::registry::{self, own_pid, WorldRecord};
use flock_transport::wait::wait_readable;
use flock_transport::{signal, RunName};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::sample::SampleKind;
use zenoh::Wait;

mod leader;

/// What Zenoh's threads hand over.
enum Inbound {
    /// A remote controller of robot `id` said hello (its token appeared).
    Appeared { id: u32, owner: String },
    /// Its token went.
    Vanished { id: u32, owner: String },
    /// A frame of the remote bridge `owner` for robot `id`, taken at `t_ns`.
    Up {
        id: u32,
        owner: String,
        bytes: Vec<u8>,
        t_ns: u64,
    },
    /// The leader process behind bridge `owner` appeared (`true`) or its
    /// token went.
    Leader { owner: String, there: bool },
    /// A frame of the leader behind bridge `owner`.
    LeaderUp { owner: String, bytes: Vec<u8> },
}

/// One robot this bridge holds on the world's services.
struct Claim {
    ports: AgentPorts,
    /// The remote bridge whose agent controls it now (`None`: gone; the
    /// ports are kept for a while so that the world reads the gone
    /// message, then dropped).
    owner: Option<String>,
    since_gone: Option<Instant>,
    nbhd_pub: zenoh::pubsub::Publisher<'static>,
}

/// How long a robot whose remote controller went keeps its ports here (the
/// world must take the gone message out of them first), unless it comes
/// back.
const GONE_GRACE: Duration = Duration::from_secs(2);

/// What this side holds of Zenoh while it relays.
struct Keys {
    _queryable: zenoh::query::Queryable<()>,
    _token: zenoh::liveliness::LivelinessToken,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

/// How often the world's liveness is looked at.
const WORLD_CHECK: Duration = Duration::from_millis(200);

pub struct WorldSide {
    run: RunName,
    world: WorldRecord,
    session: zenoh::Session,
    inbox: Arc<Inbox<Inbound>>,
    claims: BTreeMap<u32, Claim>,
    refused: BTreeMap<u32, String>,
    /// The leader, when it is on another host.
    leader: Option<leader::LeaderClaim>,
    leader_request_pub: Option<zenoh::pubsub::Publisher<'static>>,
    /// How long a robot's services may take to appear (the --wait).
    patience: Duration,
    /// Held: one world-side bridge per run and host ([`one_per_run`]).
    _only: std::os::unix::net::UnixListener,
    log: Log,
}

/// An abstract socket named after the run, bound while this bridge lives:
/// a second `bridge world` of the same run on this host is refused (it
/// would fight the first for every robot). The kernel lets it go when the
/// process ends, however it ends; no file is left.
fn one_per_run(run: &RunName) -> Result<std::os::unix::net::UnixListener, BridgeError> {
    use std::os::linux::net::SocketAddrExt;
    let name = format!("flocksim-bridge-world/{run}");
    let addr = std::os::unix::net::SocketAddr::from_abstract_name(name.as_bytes())
        .map_err(BridgeError::os("naming the bridge's lock"))?;
    std::os::unix::net::UnixListener::bind_addr(&addr).map_err(|e| {
        if e.kind() == std::io::ErrorKind::AddrInUse {
            BridgeError::Refused(format!(
                "a world-side bridge of run `{run}` is already running on this host; stop it first"
            ))
        } else {
            BridgeError::Os {
                what: "taking the bridge's lock",
                source: e,
            }
        }
    })
}

impl WorldSide {
    /// Waits up to `wait` for the run's world on this host, then opens the
    /// run's keys on `session`.
    pub fn start(
        run: &RunName,
        session: zenoh::Session,
        wait: Duration,
        log: Log,
    ) -> Result<Self, BridgeError> {
        let only = one_per_run(run)?;
        log(&format!(
            "waiting for the world of run `{run}` (up to {:.0} s)",
            wait.as_secs_f64()
        ));
        let world = registry::wait_for_world(run, wait, &signal::requested)?;
        Ok(Self {
            run: run.clone(),
            world,
            session,
            inbox: Arc::new(Inbox::new().map_err(BridgeError::os("an eventfd"))?),
            claims: BTreeMap::new(),
            refused: BTreeMap::new(),
            leader: None,
            leader_request_pub: None,
            patience: wait,
            _only: only,
            log,
        })
    }

    /// Relays until the world is gone (or a signal): declares the run's
    /// keys, then waits on the claimed robots' wake-ups and on Zenoh.
    pub fn serve(mut self) -> Result<(), BridgeError> {
        let run = self.run.clone();
        let _keys = self.open_keys()?;
        if self.world.leader {
            self.leader_request_pub = Some(
                self.session
                    .declare_publisher(keys::leader_request(&run))
                    .congestion_control(zenoh::qos::CongestionControl::Block)
                    .express(true)
                    .wait()
                    .map_err(zerr("declaring the leader's request publisher"))?,
            );
        }
        (self.log)(&format!(
            "relaying run `{}` (world pid {}, robots {}) for agents on other hosts",
            run,
            self.world.pid,
            self.world.robots.len()
        ));
        let outcome = self.relay();
        let _ = self.session.put(keys::end(&run), "end").wait();
        outcome
    }

    /// The run's description (a queryable), this bridge's token, and the
    /// subscriptions to the remote agents (and leader) and what they send.
    fn open_keys(&self) -> Result<Keys, BridgeError> {
        let run = &self.run;
        let info = serde_json::to_string(&RunInfo::of(&self.world)).expect("serialises");
        let queryable = self
            .session
            .declare_queryable(keys::world(run))
            .callback(move |q| {
                let _ = q.reply(q.key_expr().clone(), info.clone()).wait();
            })
            .wait()
            .map_err(zerr("declaring the run's description"))?;
        let token = self
            .session
            .liveliness()
            .declare_token(keys::world_bridge(run))
            .wait()
            .map_err(zerr("declaring this bridge's liveliness"))?;
        let inbox = self.inbox.clone();
        let agents = self
            .session
            .liveliness()
            .declare_subscriber(keys::agents(run))
            .history(true)
            .callback(move |s| {
                if let Some((id, Some(owner))) = keys::id_of(s.key_expr().as_str()) {
                    let owner = owner.to_string();
                    inbox.push(match s.kind() {
                        SampleKind::Put => Inbound::Appeared { id, owner },
                        SampleKind::Delete => Inbound::Vanished { id, owner },
                    });
                }
            })
            .wait()
            .map_err(zerr("subscribing to the remote agents"))?;
        let inbox = self.inbox.clone();
        let torques = self
            .session
            .declare_subscriber(keys::torques(run))
            .callback(move |s| {
                let t_ns = monotonic_ns();
                if let Some((id, Some(owner))) = keys::id_of(s.key_expr().as_str()) {
                    inbox.push(Inbound::Up {
                        id,
                        owner: owner.to_string(),
                        bytes: s.payload().to_bytes().into_owned(),
                        t_ns,
                    });
                }
            })
            .wait()
            .map_err(zerr("subscribing to the torques"))?;
        let mut subscribers = vec![agents, torques];
        if self.world.leader {
            subscribers.extend(self.leader_keys()?);
        }
        Ok(Keys {
            _queryable: queryable,
            _token: token,
            _subscribers: subscribers,
        })
    }

    fn relay(&mut self) -> Result<(), BridgeError> {
        let mut bodies: Vec<Body> = Vec::new();
        let mut frame_buf = Vec::new();
        let mut last_check = Instant::now();
        loop {
            if signal::requested() {
                (self.log)("stopped by a signal");
                return Ok(());
            }
            if last_check.elapsed() >= WORLD_CHECK {
                last_check = Instant::now();
                if registry::live_world_pid(&self.run) != Some(self.world.pid) {
                    (self.log)(&format!(
                        "the world of run `{}` is gone; the bridge ends",
                        self.run
                    ));
                    return Ok(());
                }
                self.drop_departed();
            }
            let leader_fd = self.leader.as_ref().map(|l| l.ports.wake_fd());
            let mut fds = vec![self.inbox.fd(), leader_fd.unwrap_or(-1)];
            let ids: Vec<u32> = self.claims.keys().copied().collect();
            fds.extend(ids.iter().map(|id| self.claims[id].ports.wake_fd()));
            let ready = wait_readable(&fds, WORLD_CHECK.as_nanos() as u64)
                .map_err(BridgeError::os("waiting for wake-ups"))?;
            if ready[0] {
                for m in self.inbox.take() {
                    self.inbound(m)?;
                }
            }
            if ready[1] {
                self.forward_leader_request(&mut frame_buf)?;
            }
            for (k, id) in ids.iter().enumerate() {
                if ready[k + 2] {
                    self.forward_neighbourhood(*id, &mut bodies, &mut frame_buf)?;
                }
            }
        }
    }

    /// The newest neighbourhood of robot `id` to its remote agent.
    fn forward_neighbourhood(
        &mut self,
        id: u32,
        bodies: &mut Vec<Body>,
        buf: &mut Vec<u8>,
    ) -> Result<(), BridgeError> {
        let Some(c) = self.claims.get(&id) else {
            return Ok(());
        };
        c.ports.wait_wake(Duration::ZERO)?;
        let t_in_ns = monotonic_ns();
        let Some(h) = c.ports.newest_neighbourhood(bodies)? else {
            return Ok(());
        };
        if c.owner.is_none() {
            return Ok(());
        }
        let stamps = Outbound {
            t_in_ns,
            t_out_ns: monotonic_ns(),
        };
        frame::encode_neighbourhood(buf, stamps, &h, bodies);
        c.nbhd_pub
            .put(buf.as_slice())
            .wait()
            .map_err(zerr("sending a neighbourhood"))
    }

    fn inbound(&mut self, m: Inbound) -> Result<(), BridgeError> {
        match m {
            Inbound::Appeared { id, owner } => self.appeared(id, owner),
            Inbound::Vanished { id, owner } => {
                self.gone(id, &owner, gone::LINK);
                Ok(())
            }
            Inbound::Leader { owner, there } => self.leader_token(owner, there),
            Inbound::LeaderUp { owner, bytes } => self.leader_up(&owner, &bytes),
            Inbound::Up {
                id,
                owner,
                bytes,
                t_ns,
            } => {
                match frame::decode_upstream(&bytes) {
                    Ok(Upstream::Gone { reason }) => self.gone(id, &owner, reason),
                    Ok(Upstream::Torque { msg, echo, held_ns }) => {
                        self.torque(id, &owner, msg, echo, held_ns, t_ns)?
                    }
                    Ok(Upstream::Leader(_)) => {}
                    Err(e) => (self.log)(&format!("robot {id}: a frame from {owner} refused: {e}")),
                }
                Ok(())
            }
        }
    }

    /// A remote controller of robot `id` is there: take the robot on the
    /// world's services (or take it back), and say hello for it.
    fn appeared(&mut self, id: u32, owner: String) -> Result<(), BridgeError> {
        if !self.world.robots.contains(&id) {
            (self.log)(&format!(
                "a controller of robot {id} on bridge {owner}: run `{}` has no robot {id}; ignored",
                self.run
            ));
            return Ok(());
        }
        if let Some(c) = self.claims.get_mut(&id) {
            match &c.owner {
                Some(o) if *o != owner => {
                    (self.log)(&format!(
                        "robot {id} is controlled behind bridge {o} already; the one behind {owner} is ignored"
                    ));
                    return Ok(());
                }
                _ => {}
            }
            c.owner = Some(owner);
            c.since_gone = None;
            c.ports.send_hello()?;
            return Ok(());
        }
        let stop = || signal::requested();
        // the world registers its run before it creates the services: at
        // its start-up (nothing to relay yet) they may take a while; later
        // they are there at once
        match AgentPorts::open(&self.run, self.world.pid, id, self.patience, &stop) {
            Ok(ports) => {
                let nbhd_pub = self
                    .session
                    .declare_publisher(keys::nbhd(&self.run, id))
                    .congestion_control(zenoh::qos::CongestionControl::Block)
                    .express(true)
                    .wait()
                    .map_err(zerr("declaring a neighbourhood publisher"))?;
                ports.send_hello()?;
                // a wake-up before the first wait would be missed otherwise
                ports.wait_wake(Duration::ZERO)?;
                (self.log)(&format!(
                    "robot {id}: controlled on another host (bridge {owner})"
                ));
                self.refused.remove(&id);
                self.claims.insert(
                    id,
                    Claim {
                        ports,
                        owner: Some(owner),
                        since_gone: None,
                        nbhd_pub,
                    },
                );
            }
            Err(e) => {
                if self.refused.insert(id, owner.clone()).is_none() {
                    (self.log)(&format!("robot {id} (bridge {owner}) refused: {e}"));
                }
            }
        }
        Ok(())
    }

    /// The controller of robot `id` behind `owner` is gone: tell the world.
    fn gone(&mut self, id: u32, owner: &str, reason: u32) {
        let Some(c) = self.claims.get_mut(&id) else {
            return;
        };
        if c.owner.as_deref() != Some(owner) {
            return;
        }
        c.owner = None;
        c.since_gone = Some(Instant::now());
        let msg = TorqueMsg {
            step: GONE_STEP,
            sender: id,
            pid: own_pid(),
            bridged: reason,
            t_publish_ns: monotonic_ns(),
            ..Default::default()
        };
        if let Err(e) = c.ports.send_torque(msg) {
            (self.log)(&format!(
                "robot {id}: telling the world its controller is gone failed: {e}"
            ));
        }
        (self.log)(&format!("robot {id}: {}", gone::describe(reason)));
    }

    /// A torque (or hello) of robot `id`'s remote agent, to the world: this
    /// bridge's pid, the hops timed (`t_ns`: when it came).
    fn torque(
        &mut self,
        id: u32,
        owner: &str,
        mut msg: TorqueMsg,
        echo: Outbound,
        held_ns: u64,
        t_ns: u64,
    ) -> Result<(), BridgeError> {
        let Some(c) = self.claims.get(&id) else {
            return Ok(());
        };
        if c.owner.as_deref() != Some(owner) || msg.sender != id {
            return Ok(());
        }
        msg.pid = own_pid();
        if msg.step != HELLO_STEP {
            retime(&mut msg, echo, held_ns, t_ns);
            msg.hops.t_bridge_receive_ns = t_ns;
        }
        c.ports.send_torque(msg)?;
        Ok(())
    }

    /// Robots whose remote controller went long enough ago give their
    /// place on the world's services back (a local agent may take it).
    fn drop_departed(&mut self) {
        self.claims
            .retain(|_, c| c.since_gone.is_none_or(|t| t.elapsed() <= GONE_GRACE));
    }
}

/// The hops of a bridged torque, and its agent's two instants on the
/// world's clock: the bridges' round trip is what the world side waited
/// (`t_ns − echo.t_out_ns`) less what the remote side held, and each
/// direction is given half of it.
fn retime(msg: &mut TorqueMsg, echo: Outbound, held_ns: u64, t_ns: u64) {
    let h = &mut msg.hops;
    h.world_to_bridge = echo.t_in_ns.saturating_sub(msg.t_world_publish_ns);
    h.bridges_round_trip = t_ns.saturating_sub(echo.t_out_ns).saturating_sub(held_ns);
    let compute = msg.t_publish_ns.saturating_sub(msg.t_receive_ns);
    msg.t_receive_ns = echo.t_out_ns + h.bridges_round_trip / 2 + h.bridge_to_agent;
    msg.t_publish_ns = msg.t_receive_ns + compute;
    msg.bridged = 1;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bridged_torque_is_timed_on_the_worlds_clock() {
        // world publishes at 1000, this bridge takes it at 1010 and sends
        // at 1012; the remote side holds it 50 (its hops 5 in, 7 out, the
        // agent computes 30 on its own clock); back here at 1262
        let mut msg = TorqueMsg {
            step: 3,
            t_world_publish_ns: 1000,
            t_receive_ns: 900_000,
            t_publish_ns: 900_030,
            ..Default::default()
        };
        msg.hops.bridge_to_agent = 5;
        msg.hops.agent_to_bridge = 7;
        let echo = Outbound {
            t_in_ns: 1010,
            t_out_ns: 1012,
        };
        retime(&mut msg, echo, 50, 1262);
        assert_eq!(msg.hops.world_to_bridge, 10);
        assert_eq!(msg.hops.bridges_round_trip, 200);
        assert_eq!(msg.t_receive_ns, 1012 + 100 + 5);
        assert_eq!(
            msg.t_publish_ns - msg.t_receive_ns,
            30,
            "the agent's compute kept"
        );
        assert_eq!(msg.bridged, 1);
        assert_eq!((msg.hops.bridge_to_agent, msg.hops.agent_to_bridge), (5, 7));
    }
}
