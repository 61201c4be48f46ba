//! The leader process on this host: its hello is announced with a token
//! (`flock/<run>/leader/<zid>`), its states go to the world's bridge, the
//! world's requests come to it, and its death is said in a "gone" frame.

use super::{Inbound, RemoteSide};
use crate::frame::{self, Upstream};
use crate::keys;
use crate::{zerr, BridgeError};
use flock_transport::msg::{gone, LeaderMsg, HELLO_STEP};
use flock_transport::registry::pid_alive;
use zenoh::pubsub::Publisher;
use zenoh::Wait;

impl RemoteSide {
    /// The subscription to the world's requests, and the leader's state
    /// publisher.
    pub(super) fn leader_keys(
        &self,
    ) -> Result<(zenoh::pubsub::Subscriber<()>, Publisher<'static>), BridgeError> {
        let inbox = self.inbox.clone();
        let sub = self
            .session
            .declare_subscriber(keys::leader_request(&self.run))
            .callback(move |s| {
                inbox.push(Inbound::LeaderRequest(s.payload().to_bytes().into_owned()))
            })
            .wait()
            .map_err(zerr("subscribing to the leader's requests"))?;
        let publisher = self
            .session
            .declare_publisher(keys::leader_state(&self.run, &self.zid))
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .express(true)
            .wait()
            .map_err(zerr("declaring the leader's state publisher"))?;
        Ok((sub, publisher))
    }

    /// A request of the world, to the leader here (if there is one).
    pub(super) fn leader_request(&mut self, bytes: &[u8]) -> Result<(), BridgeError> {
        if self.leader.pid.is_none() {
            return Ok(());
        }
        match frame::decode_leader_request(bytes) {
            Ok(r) => self.ports.send_leader_request(r)?,
            Err(e) => (self.log)(&format!("a leader request refused: {e}")),
        }
        Ok(())
    }

    /// What the leader sent: a hello announces it, states go to the world.
    pub(super) fn leader_upstream(
        &mut self,
        publisher: &Publisher<'static>,
        buf: &mut Vec<u8>,
    ) -> Result<(), BridgeError> {
        let mut msgs: Vec<LeaderMsg> = Vec::new();
        self.ports.drain_leader(|m| msgs.push(m))?;
        for m in msgs {
            if m.step == HELLO_STEP {
                self.leader_hello(m.pid)?;
            }
            frame::encode_upstream(buf, &Upstream::Leader(m));
            if let Err(e) = publisher.put(buf.as_slice()).wait() {
                (self.log)(&format!("the leader's state not sent: {e}"));
            }
        }
        Ok(())
    }

    fn leader_hello(&mut self, pid: u32) -> Result<(), BridgeError> {
        let l = &mut self.leader;
        l.pid = Some(pid);
        if l.stale {
            if let Some(t) = l.token.take() {
                let _ = t.undeclare().wait();
            }
            l.stale = false;
        }
        if l.token.is_none() {
            l.token = Some(
                self.session
                    .liveliness()
                    .declare_token(keys::leader(&self.run, &self.zid))
                    .wait()
                    .map_err(zerr("announcing the leader"))?,
            );
            (self.log)(&format!("the leader: pid {pid} here, announced"));
        }
        Ok(())
    }

    /// The leader here gone: a "gone" frame (its token is renewed by the
    /// next leader's hello).
    pub(super) fn check_leader_pid(&mut self, publisher: &Publisher<'static>, buf: &mut Vec<u8>) {
        let Some(pid) = self.leader.pid.filter(|&p| !pid_alive(p)) else {
            return;
        };
        frame::encode_upstream(
            buf,
            &Upstream::Gone {
                reason: gone::AGENT,
            },
        );
        let _ = publisher.put(buf.as_slice()).wait();
        self.leader.pid = None;
        self.leader.stale = true;
        (self.log)(&format!("the leader: pid {pid} gone"));
    }
}
