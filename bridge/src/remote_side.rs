//! The bridge on another host: it asks the world's bridge what the run is,
//! then offers the very services the world offers (created by this
//! process, registered as the run's world on this host), so that `agent`
//! runs here unchanged. Each agent that says hello is announced with a
//! liveliness token; its torques go to the world's bridge, its
//! neighbourhoods come from it.
//!
//! Liveness of the agents here is this host's business (their pids); what
//! crosses to the world is the token (gone with this process or with the
//! link) and an explicit "gone" frame when an agent's pid is seen dead (its
//! token is then renewed by the next agent's hello).

use crate::frame::{self, Outbound, Upstream};
use crate::inbox::Inbox;
use crate::keys;
use crate::run_info::RunInfo;
use crate::{zerr, BridgeError, Log};
use flock::body::Body;
use flock_transport::msg::{gone, monotonic_ns, TorqueMsg, HELLO_STEP, LEADER_ID};
use flock_transport::ports::WorldPorts;
use flock_transport::registry::{self, pid_alive, WorldRecord};
use flock_transport::wait::wait_readable;
use flock_transport::{signal, RunName};
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::sample::SampleKind;
use zenoh::Wait;

mod leader;

enum Inbound {
    /// A neighbourhood frame for robot `id`, taken at `t_ns`.
    Nbhd { id: u32, bytes: Vec<u8>, t_ns: u64 },
    /// A request of the world to the leader.
    LeaderRequest(Vec<u8>),
    /// The world's bridge is there (`true`) or its token went.
    WorldBridge(bool),
    /// The run is over.
    End,
}

/// One robot of the run, as this host sees it.
#[derive(Default)]
struct Robot {
    /// The pid of its agent here (from its hello), while alive.
    pid: Option<u32>,
    token: Option<zenoh::liveliness::LivelinessToken>,
    /// The token is a dead agent's (it was said gone in a frame).
    stale: bool,
    /// The neighbourhood it was last given: its step, the world side's
    /// stamps, and when it came out of Zenoh here.
    last: Option<(u64, Outbound, u64)>,
}

/// What this side holds of Zenoh while it serves.
struct Keys {
    /// Held: a subscriber listens as long as it lives.
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    torques: Vec<zenoh::pubsub::Publisher<'static>>,
    /// The leader's states (when the run has a leader).
    leader_state: Option<zenoh::pubsub::Publisher<'static>>,
}

/// How often the pids of the agents here are looked at (each look reads
/// /proc for every agent: at 20 ms it was most of an idle bridge's CPU
/// with 100 agents, BENCHMARKS.md).
const PID_CHECK: Duration = Duration::from_millis(100);

pub struct RemoteSide {
    run: RunName,
    info: RunInfo,
    session: zenoh::Session,
    zid: String,
    ports: WorldPorts,
    robots: Vec<Robot>,
    /// The leader process here, if it is here.
    leader: Robot,
    inbox: Arc<Inbox<Inbound>>,
    log: Log,
}

impl RemoteSide {
    /// Asks for the run's description until the world's bridge answers
    /// (at most `wait`), then creates the run's services here and registers
    /// this process as the run's world on this host.
    pub fn start(
        run: &RunName,
        session: zenoh::Session,
        wait: Duration,
        reach: &str,
        log: Log,
    ) -> Result<Self, BridgeError> {
        let info = ask_run_info(run, &session, wait, reach, &log)?;
        info.compatibility().map_err(BridgeError::Refused)?;
        let ports = WorldPorts::create(run, &info.robots, info.leader, info.robots.len().max(1))?;
        let rec = WorldRecord::with_path(
            run,
            info.robots.clone(),
            info.leader,
            &info.mode,
            &info.scenario,
            "",
        );
        registry::claim(&rec).map_err(|e| match e {
            flock_transport::IpcError::Refused(m) => BridgeError::Refused(format!(
                "{m} (the run's world, or another remote bridge of it, runs on this host: one remote bridge per host, none on the world's host)"
            )),
            e => e.into(),
        })?;
        let zid = session.zid().to_string();
        let robots = info.robots.iter().map(|_| Robot::default()).collect();
        Ok(Self {
            run: run.clone(),
            info,
            session,
            zid,
            ports,
            robots,
            leader: Robot::default(),
            inbox: Arc::new(Inbox::new().map_err(BridgeError::os("an eventfd"))?),
            log,
        })
    }

    /// Serves the agents here until the run is over or a signal comes; the
    /// registry entry is released at the end.
    pub fn serve(mut self) -> Result<(), BridgeError> {
        let out = self.serve_inner();
        registry::release(&self.run);
        out
    }

    /// The run's keys this side listens to, and its torque publishers (one
    /// per robot, in the run's order).
    fn open_keys(&self) -> Result<Keys, BridgeError> {
        let run = &self.run;
        let inbox = self.inbox.clone();
        let nbhds = self
            .session
            .declare_subscriber(keys::nbhds(run))
            .callback(move |s| {
                let t_ns = monotonic_ns();
                if let Some((id, None)) = keys::id_of(s.key_expr().as_str()) {
                    inbox.push(Inbound::Nbhd {
                        id,
                        bytes: s.payload().to_bytes().into_owned(),
                        t_ns,
                    });
                }
            })
            .wait()
            .map_err(zerr("subscribing to the neighbourhoods"))?;
        let inbox = self.inbox.clone();
        let world = self
            .session
            .liveliness()
            .declare_subscriber(keys::world_bridge(run))
            .history(true)
            .callback(move |s| inbox.push(Inbound::WorldBridge(s.kind() == SampleKind::Put)))
            .wait()
            .map_err(zerr("watching the world's bridge"))?;
        let inbox = self.inbox.clone();
        let end = self
            .session
            .declare_subscriber(keys::end(run))
            .callback(move |_| inbox.push(Inbound::End))
            .wait()
            .map_err(zerr("watching for the end of the run"))?;
        let torques = self
            .info
            .robots
            .iter()
            .map(|&id| {
                self.session
                    .declare_publisher(keys::torque(run, id, &self.zid))
                    .congestion_control(zenoh::qos::CongestionControl::Block)
                    .express(true)
                    .wait()
                    .map_err(zerr("declaring a torque publisher"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut subscribers = vec![nbhds, world, end];
        let mut leader_state = None;
        if self.info.leader {
            let (sub, publisher) = self.leader_keys()?;
            subscribers.push(sub);
            leader_state = Some(publisher);
        }
        Ok(Keys {
            _subscribers: subscribers,
            torques,
            leader_state,
        })
    }

    fn serve_inner(&mut self) -> Result<(), BridgeError> {
        let run = self.run.clone();
        let keys = self.open_keys()?;
        let torque_pubs = &keys.torques;
        (self.log)(&format!(
            "offering run `{}` ({} robots) on this host; start agents with `agent --run {} --id <i> --wait`",
            run,
            self.info.robots.len(),
            run
        ));
        let mut bodies = Vec::new();
        let mut buf = Vec::new();
        let mut last_pids = Instant::now();
        // take what is pending before the first wait (see flock_transport::wait)
        let mut ready = vec![true, true];
        loop {
            if signal::requested() {
                (self.log)("stopped by a signal");
                return Ok(());
            }
            if ready[0] {
                for m in self.inbox.take() {
                    match m {
                        Inbound::Nbhd { id, bytes, t_ns } => {
                            self.neighbourhood(id, &bytes, t_ns, &mut bodies)?
                        }
                        Inbound::LeaderRequest(bytes) => self.leader_request(&bytes)?,
                        Inbound::WorldBridge(true) => (self.log)("the world's bridge is there"),
                        Inbound::WorldBridge(false) => (self.log)(
                            "the world's bridge is out of reach (gone, or the link lost); waiting for it",
                        ),
                        Inbound::End => {
                            (self.log)("the run is over; the bridge ends");
                            return Ok(());
                        }
                    }
                }
            }
            if ready[1] {
                let mut ids = Vec::new();
                self.ports.poll_ready(|id| ids.push(id))?;
                ids.sort_unstable();
                ids.dedup();
                for id in ids {
                    if let Some(a) = self.index(id as u32) {
                        self.upstream(a, &torque_pubs[a], &mut buf)?;
                    } else if id == LEADER_ID as usize {
                        if let Some(p) = &keys.leader_state {
                            self.leader_upstream(p, &mut buf)?;
                        }
                    }
                }
            }
            if last_pids.elapsed() >= PID_CHECK {
                last_pids = Instant::now();
                self.check_pids(torque_pubs, &mut buf);
                if let Some(p) = &keys.leader_state {
                    self.check_leader_pid(p, &mut buf);
                }
            }
            let fds = [self.inbox.fd(), self.ports.ready_fd()];
            ready = wait_readable(&fds, PID_CHECK.as_nanos() as u64)
                .map_err(BridgeError::os("waiting for messages"))?;
        }
    }

    fn index(&self, id: u32) -> Option<usize> {
        self.info.robots.iter().position(|&r| r == id)
    }

    /// A neighbourhood from the world, to robot `id`'s agent here.
    fn neighbourhood(
        &mut self,
        id: u32,
        bytes: &[u8],
        t_ns: u64,
        bodies: &mut Vec<Body>,
    ) -> Result<(), BridgeError> {
        let Some(a) = self.index(id) else {
            return Ok(());
        };
        if self.robots[a].pid.is_none() {
            return Ok(()); // another host's agent, or none yet
        }
        match frame::decode_neighbourhood(bytes, bodies) {
            Ok((stamps, h)) => {
                self.ports.send_neighbourhood(a, h, bodies)?;
                self.robots[a].last = Some((h.step, stamps, t_ns));
            }
            Err(e) => (self.log)(&format!("robot {id}: a neighbourhood refused: {e}")),
        }
        Ok(())
    }

    /// What agent `a` sent, to the world's bridge; a hello announces it.
    fn upstream(
        &mut self,
        a: usize,
        publisher: &zenoh::pubsub::Publisher<'static>,
        buf: &mut Vec<u8>,
    ) -> Result<(), BridgeError> {
        let mut msgs: Vec<TorqueMsg> = Vec::new();
        self.ports.drain_torques(a, |m| msgs.push(m))?;
        for mut m in msgs {
            let t_in = monotonic_ns();
            let id = self.info.robots[a];
            if m.step == HELLO_STEP {
                self.hello(a, m.pid)?;
                continue;
            }
            let r = &self.robots[a];
            let (echo, held_ns) = match r.last {
                Some((step, echo, t_took)) if step == m.step => {
                    m.hops.bridge_to_agent = m.t_receive_ns.saturating_sub(t_took);
                    m.hops.agent_to_bridge = t_in.saturating_sub(m.t_publish_ns);
                    (echo, monotonic_ns().saturating_sub(t_took))
                }
                _ => (Outbound::default(), 0),
            };
            frame::encode_upstream(
                buf,
                &Upstream::Torque {
                    msg: m,
                    echo,
                    held_ns,
                },
            );
            if let Err(e) = publisher.put(buf.as_slice()).wait() {
                (self.log)(&format!("robot {id}: a torque not sent: {e}"));
            }
        }
        Ok(())
    }

    /// Agent `a` said hello with `pid`: announce it (once per process).
    fn hello(&mut self, a: usize, pid: u32) -> Result<(), BridgeError> {
        let id = self.info.robots[a];
        let r = &mut self.robots[a];
        r.pid = Some(pid);
        if r.stale {
            // the previous agent's token: gone now, so that the new one is
            // announced anew
            if let Some(t) = r.token.take() {
                let _ = t.undeclare().wait();
            }
            r.stale = false;
        }
        if r.token.is_none() {
            let t = self
                .session
                .liveliness()
                .declare_token(keys::agent(&self.run, id, &self.zid))
                .wait()
                .map_err(zerr("announcing an agent"))?;
            r.token = Some(t);
            (self.log)(&format!("robot {id}: agent pid {pid} here, announced"));
        }
        Ok(())
    }

    /// An agent here whose pid is gone: a "gone" frame, then its token goes.
    fn check_pids(&mut self, pubs: &[zenoh::pubsub::Publisher<'static>], buf: &mut Vec<u8>) {
        let gone_frame = Upstream::Gone {
            reason: gone::AGENT,
        };
        for ((r, publisher), &id) in self.robots.iter_mut().zip(pubs).zip(&self.info.robots) {
            let Some(pid) = r.pid else {
                continue;
            };
            if pid_alive(pid) {
                continue;
            }
            frame::encode_upstream(buf, &gone_frame);
            let _ = publisher.put(buf.as_slice()).wait();
            r.pid = None;
            r.last = None;
            // the token stays until a new agent says hello: gone as it
            // goes, it could overtake the frame and say "link lost"
            r.stale = true;
            (self.log)(&format!("robot {id}: agent pid {pid} gone"));
        }
    }
}

/// The run's description from the world's bridge, asked again every
/// half second until `wait` is over.
fn ask_run_info(
    run: &RunName,
    session: &zenoh::Session,
    wait: Duration,
    reach: &str,
    log: &Log,
) -> Result<RunInfo, BridgeError> {
    let t0 = Instant::now();
    let mut said = false;
    loop {
        let replies = session
            .get(keys::world(run))
            .timeout(Duration::from_millis(500))
            .wait()
            .map_err(zerr("asking for the run"))?;
        while let Ok(reply) = replies.recv() {
            if let Ok(sample) = reply.result() {
                let text = sample
                    .payload()
                    .try_to_string()
                    .map_err(|e| BridgeError::Refused(e.to_string()))?;
                return serde_json::from_str(&text).map_err(|e| {
                    BridgeError::Refused(format!(
                        "the world's bridge answered something unreadable: {e}"
                    ))
                });
            }
        }
        if signal::requested() {
            return Err(BridgeError::Interrupted);
        }
        if t0.elapsed() >= wait {
            return Err(BridgeError::Unreachable(format!(
                "no bridge of run `{run}` answered within {:.0} s ({reach}): start `bridge world --run {run} --listen …` \
                 on the world's host, and check the address, the port and the firewall",
                wait.as_secs_f64()
            )));
        }
        if !said {
            (log)(&format!(
                "waiting for the world's bridge of run `{run}` ({reach})"
            ));
            said = true;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}
