//! A bare iceoryx2 ping-pong between two processes, woken by events as
//! the flock is: the floor of the round trip on this machine.

use anyhow::Result;
use flock_transport::{self as fipc, RunName};
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

type EventFactory = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;
type PingService =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, u64, ()>;

/// An iceoryx2 error (their types print only with `Debug`).
fn dbg_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("{e:?}")
}

/// One end of the ping-pong: it sends on one pair of services (data and
/// wake-up) and receives on the other.
pub struct End {
    publ: iceoryx2::port::publisher::Publisher<ipc::Service, u64, ()>,
    sub: iceoryx2::port::subscriber::Subscriber<ipc::Service, u64, ()>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    listener: iceoryx2::port::listener::Listener<ipc::Service>,
    /// The services, kept alive as long as the ports.
    services: (PingService, PingService, EventFactory, EventFactory),
}

impl End {
    /// The pinging end creates the services; the echo end opens them
    /// (retrying for up to 10 s while they do not exist yet).
    pub fn new(node: &Node<ipc::Service>, run: &RunName, pinger: bool) -> Result<End> {
        let svc = |n: &str| ServiceName::new(&run.service(n)).map_err(dbg_err);
        let pubsub = |n: &str| -> Result<PingService> {
            let b = node.service_builder(&svc(n)?).publish_subscribe::<u64>();
            if pinger {
                b.create().map_err(dbg_err)
            } else {
                b.open().map_err(dbg_err)
            }
        };
        let event = |n: &str| -> Result<EventFactory> {
            let b = node.service_builder(&svc(n)?).event();
            if pinger {
                b.create().map_err(dbg_err)
            } else {
                b.open().map_err(dbg_err)
            }
        };
        let deadline = Instant::now() + Duration::from_secs(10);
        let (ping, pong, wping, wpong) = loop {
            match (|| {
                Ok::<_, anyhow::Error>((
                    pubsub("ping")?,
                    pubsub("pong")?,
                    event("wake-ping")?,
                    event("wake-pong")?,
                ))
            })() {
                Ok(s) => break s,
                Err(e) if Instant::now() > deadline => return Err(e),
                Err(_) => std::thread::sleep(Duration::from_millis(10)),
            }
        };
        let (out, inp, wout, winp) = if pinger {
            (&ping, &pong, &wping, &wpong)
        } else {
            (&pong, &ping, &wpong, &wping)
        };
        Ok(End {
            publ: out.publisher_builder().create().map_err(dbg_err)?,
            sub: inp.subscriber_builder().create().map_err(dbg_err)?,
            notifier: wout.notifier_builder().create().map_err(dbg_err)?,
            listener: winp.listener_builder().create().map_err(dbg_err)?,
            services: (ping, pong, wping, wpong),
        })
    }

    /// Sends `v` and wakes the other end.
    pub fn send(&self, v: u64) -> Result<()> {
        self.publ.send_copy(v).map_err(dbg_err)?;
        self.notifier.notify().map_err(dbg_err)?;
        Ok(())
    }

    /// Waits up to `timeout` and takes what arrived.
    pub fn receive(&self, timeout: Duration, mut f: impl FnMut(u64)) -> Result<()> {
        fipc::ports::wait_events(&self.listener, timeout, |_| {}, "ping-pong")?;
        while let Some(s) = self.sub.receive().map_err(dbg_err)? {
            f(*s.payload());
        }
        Ok(())
    }

    /// Whether the other end has its ports up.
    pub fn peer_present(&self) -> bool {
        self.services.0.dynamic_config().number_of_subscribers() > 0
            && self.services.1.dynamic_config().number_of_publishers() > 0
    }
}

/// The echo process: answers every ping, until told 0.
pub fn echo(run: &str) -> Result<()> {
    let run = RunName::new(run)?;
    let node = fipc::node(&run, "echo")?;
    let end = End::new(&node, &run, false)?;
    let mut last = Instant::now();
    loop {
        let mut got = Vec::new();
        end.receive(Duration::from_millis(100), |v| got.push(v))?;
        for v in got {
            if v == 0 {
                return Ok(());
            }
            end.send(v)?;
            last = Instant::now();
        }
        if last.elapsed() > Duration::from_secs(5) {
            return Ok(()); // the measuring side is gone
        }
    }
}
